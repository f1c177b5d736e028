"""The controller nodes: parameter files, one answer per stamp, late plans, bad parameters."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from mm_control.laws.controller_config import (  # noqa: E402
    default_config,
    report_chapter5_config,
    report_chapter5_tuned_config,
)
from mm_control.laws.planner import ViaPoint, plan_cubic  # noqa: E402
from mm_control.nodes.balancing_node import BalancingNode  # noqa: E402
from mm_control.nodes.planner_node import plan_to_knots  # noqa: E402
from mm_control.nodes.tracking_node import TrackingNode  # noqa: E402
from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.messages import MotorFeedback  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402
from mm_msgs_py.units import Transmission  # noqa: E402
from mm_msgs_py.validation import ParameterError  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")
CONFIG = Path(__file__).resolve().parents[1] / "config"


def params_file(name: str) -> list[str]:
    return ["--ros-args", "--params-file", str(CONFIG / name)]


@pytest.mark.parametrize("node_class", [TrackingNode, BalancingNode])
def test_built_in_defaults_equal_controllers_yaml_and_the_best_controller(namespace, node_class):
    built_in = node_class(namespace=namespace)
    from_file = node_class(namespace=namespace + "_f", cli_args=params_file("controllers.yaml"))
    try:
        assert built_in.config == default_config()
        assert from_file.config == default_config()
    finally:
        built_in.destroy_node()
        from_file.destroy_node()


@pytest.mark.parametrize("node_class", [TrackingNode, BalancingNode])
def test_report_chapter5_tuned_yaml_is_the_tuned_variant(namespace, node_class):
    node = node_class(namespace=namespace, cli_args=params_file("report_chapter5_tuned.yaml"))
    try:
        assert node.config == report_chapter5_tuned_config()
        assert node.config.estimator.sm_relay == "centred"
        assert node.config.balancing.reference.filtered
    finally:
        node.destroy_node()


@pytest.mark.parametrize("node_class", [TrackingNode, BalancingNode])
def test_report_chapter5_yaml_is_the_reports_controller(namespace, node_class):
    node = node_class(namespace=namespace, cli_args=params_file("report_chapter5.yaml"))
    try:
        assert node.config == report_chapter5_config()
        assert node.config.estimator.kind == "sliding_mode"
        assert (node.config.tracking.gains.kp, node.config.tracking.gains.kd) == (49.0, 14.0)
        assert (node.config.balancing.gains.kp, node.config.balancing.gains.kd) == (16.0, 8.0)
        assert (node.config.tracking.gains.lam, node.config.balancing.gains.lam) == (1.0, 0.1)
        assert node.config.estimator.sm_relay == "bounds"
        assert node.config.estimator.sm_boundary_layer == 0.0
        assert not node.config.balancing.reference.filtered
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("tracking.gains.kp", -5.0, "kp"),
        ("estimator.kind", "kalman", "kind"),
        ("initial_mass_estimate", float("nan"), "initial_mass_estimate"),
        ("measurement.velocity_source", "tachometer", "velocity_source"),
        ("control_period", 0.0, "control_period"),
        ("state_decimation", 0, "state_decimation"),
    ],
)
def test_bad_parameters_are_refused_naming_the_parameter(namespace, name, value, fragment):
    with pytest.raises(ParameterError, match=fragment):
        TrackingNode(namespace=namespace, parameter_overrides=[Parameter(name, value=value)])


class FakePlant(Node):
    """Publishes feedback samples and counts the answers."""

    def __init__(self, namespace: str) -> None:
        super().__init__("fake_plant", namespace=namespace)
        self.pub = self.create_publisher(
            JointState, topics.MOTOR_FEEDBACK, qos_for(topics.MOTOR_FEEDBACK)
        )
        self.micro: list[float] = []
        self.mass: list[float] = []
        self.create_subscription(
            Float64,
            topics.MICRO_VOLTAGE_COMMAND,
            lambda m: self.micro.append(m.data),
            qos_for(topics.MICRO_VOLTAGE_COMMAND),
        )
        self.create_subscription(
            Float64,
            topics.MASS_ESTIMATE,
            lambda m: self.mass.append(m.data),
            qos_for(topics.MASS_ESTIMATE),
        )
        self.traj = self.create_publisher(
            JointTrajectory, topics.TRAJECTORY, qos_for(topics.TRAJECTORY)
        )

    def sample(self, k: int, phi: float) -> None:
        counts = Transmission().micro_counts(phi)
        self.pub.publish(MotorFeedback(k * 1_000_000, counts, 37000, 0.0, 0.0, 0.0, 0.0).to_msg())


def connected(ex, controller, plant: FakePlant):
    """Both nodes on ``ex``, the controller matched on the plant's feedback and settled."""
    ex.add_node(controller)
    ex.add_node(plant)
    assert spin_until(ex, lambda: plant.pub.get_subscription_count() > 0, 10.0)
    spin_until(ex, lambda: False, 0.3)
    return ex


def test_each_stamp_is_answered_once_and_repeats_are_ignored(namespace, executor):
    tracking = TrackingNode(namespace=namespace)
    plant = FakePlant(namespace)
    ex = connected(executor, tracking, plant)
    for k in (0, 1, 1, 2, 1, 3):  # a re-send of 1 and an out-of-order 1
        plant.sample(k, math.radians(90.0))
        spin_until(ex, lambda: False, 0.05)
    assert spin_until(ex, lambda: len(plant.micro) == 4, 5.0)
    spin_until(ex, lambda: False, 0.2)
    assert len(plant.micro) == 4 and tracking.answered == 4
    assert tracking.ignored_repeats == 2
    assert len(plant.mass) == 4 and all(0.35 <= m <= 2.0 for m in plant.mass)
    assert all(abs(v) <= 27.5 for v in plant.micro)


def test_a_sample_is_answered_only_once_the_command_topic_has_a_subscriber(namespace, executor):
    """An answer sent before the plant's command reader matched would be lost, and the plant's
    re-send of that sample ignored as answered (a lockstep plant then waits for good): the
    controller leaves samples unanswered until the command topic has a subscriber, then
    answers the re-send."""
    tracking = TrackingNode(namespace=namespace)
    feeder = Node("feedback_only", namespace=namespace)
    pub = feeder.create_publisher(
        JointState, topics.MOTOR_FEEDBACK, qos_for(topics.MOTOR_FEEDBACK)
    )
    executor.add_node(tracking)
    executor.add_node(feeder)
    counts = Transmission().micro_counts(math.radians(90.0))
    sample = MotorFeedback(5_000_000, counts, 37000, 0.0, 0.0, 0.0, 0.0).to_msg()
    try:
        assert spin_until(executor, lambda: pub.get_subscription_count() > 0, 10.0)
        pub.publish(sample)
        assert spin_until(executor, lambda: tracking.unheard_samples == 1, 5.0)
        assert tracking.answered == 0
        answers: list[float] = []
        feeder.create_subscription(
            Float64,
            topics.MICRO_VOLTAGE_COMMAND,
            lambda m: answers.append(m.data),
            qos_for(topics.MICRO_VOLTAGE_COMMAND),
        )
        assert spin_until(executor, lambda: tracking._command_pub.get_subscription_count(), 10.0)
        pub.publish(sample)  # the plant's re-send: same stamp
        assert spin_until(executor, lambda: len(answers) == 1, 5.0)
        assert tracking.answered == 1 and tracking.ignored_repeats == 0
        assert abs(answers[0]) <= 27.5
    finally:
        executor.remove_node(feeder)
        feeder.destroy_node()


def test_state_decimation_publishes_every_nth_state_and_answers_every_sample(namespace, executor):
    tracking = TrackingNode(
        namespace=namespace, parameter_overrides=[Parameter("state_decimation", value=3)]
    )
    plant = FakePlant(namespace)
    states: list[int] = []
    plant.create_subscription(
        JointState,
        "mm_tracking_controller/state",
        lambda m: states.append(m.header.stamp.nanosec),
        qos_for(topics.TRACKING_STATE),
    )
    ex = connected(executor, tracking, plant)
    for k in range(7):
        plant.sample(k, math.radians(90.0))
        spin_until(ex, lambda: False, 0.03)
    assert spin_until(ex, lambda: len(plant.micro) == 7 and len(states) == 3, 5.0)
    assert states == [0, 3_000_000, 6_000_000] and tracking.states_published == 3


def test_a_tracking_node_started_late_gets_the_latched_plan(namespace, executor):
    plant = FakePlant(namespace)
    plan = plan_cubic(0.0, math.radians(60.0), 0.0, [ViaPoint(math.radians(90.0), 3.0)])
    plant.traj.publish(plan_to_knots(plan).to_msg())
    tracking = TrackingNode(namespace=namespace)
    ex = executor
    ex.add_node(plant)
    ex.add_node(tracking)
    assert spin_until(ex, lambda: tracking.plans_received == 1, 10.0)
    assert spin_until(ex, lambda: plant.pub.get_subscription_count() > 0, 10.0)
    spin_until(ex, lambda: False, 0.3)
    plant.sample(1500, math.radians(75.0))  # t = 1.5 s: the plan's middle
    assert spin_until(ex, lambda: tracking.answered == 1, 5.0)
    assert tracking.law.state.reference == pytest.approx(math.radians(75.0), abs=1e-12)


def test_parameters_are_read_only_at_run_time(namespace):
    node = BalancingNode(namespace=namespace)
    try:
        res = node.set_parameters([Parameter("balancing.gains.kp", value=1.0)])[0]
        assert not res.successful and "read-only" in res.reason
        assert node.config.balancing.gains.kp == 400.0
    finally:
        node.destroy_node()


def test_an_encoder_glitch_is_answered_with_the_last_command_then_resynced(namespace, executor):
    tracking = TrackingNode(
        namespace=namespace, parameter_overrides=[Parameter("measurement.resync_after", value=3)]
    )
    plant = FakePlant(namespace)
    ex = connected(executor, tracking, plant)
    phi = math.radians(90.0)

    def send(k: int, counts_offset: int) -> None:
        counts = Transmission().micro_counts(phi) + counts_offset
        plant.pub.publish(MotorFeedback(k * 1_000_000, counts, 37000, 0.0, 0.0, 0.0, 0.0).to_msg())
        assert spin_until(ex, lambda: len(plant.micro) == k + 1, 5.0)

    send(0, 0)
    send(1, 0)
    before = plant.micro[-1]
    send(2, 5000)  # a glitch: 5000 counts in 1 ms is 61,000 rad/s
    assert plant.micro[-1] == before, "the glitch gets the last command, not a new one"
    assert tracking.rejected_samples == 1
    send(3, 0)  # the encoder is back: accepted
    assert tracking.rejected_samples == 1 and tracking.law.state.t == pytest.approx(0.003)
    for k in (4, 5, 6):  # the offset persists (re-homed): believed after 3 in a row
        send(k, 5000)
    assert tracking.rejected_samples == 3, "two more held, the third accepted"
    assert tracking.law.state.t == pytest.approx(0.006)
    assert all(abs(v) <= 27.5 for v in plant.micro)


def test_non_finite_feedback_is_not_shown_to_the_law(namespace, executor):
    balancing = BalancingNode(namespace=namespace)
    plant = FakePlant(namespace)
    macro: list[float] = []
    plant.create_subscription(
        Float64,
        topics.MACRO_VOLTAGE_COMMAND,
        lambda m: macro.append(m.data),
        qos_for(topics.MACRO_VOLTAGE_COMMAND),
    )
    ex = executor
    ex.add_node(balancing)
    ex.add_node(plant)
    assert spin_until(ex, lambda: plant.pub.get_subscription_count() > 0, 10.0)
    spin_until(ex, lambda: False, 0.3)
    counts = Transmission().micro_counts(math.radians(90.0))
    for k, vel in enumerate((0.0, float("nan"), 0.0)):
        plant.pub.publish(MotorFeedback(k * 1_000_000, counts, 37000, 0.0, vel, 0.0, 0.0).to_msg())
        assert spin_until(ex, lambda k=k: len(macro) == k + 1, 5.0)
    assert balancing.rejected_samples == 1
    assert macro[1] == macro[0] and all(math.isfinite(v) for v in macro)


def test_in_real_time_a_stale_backlog_is_not_answered(namespace, executor):
    """Stamps on the wall clock (real time): samples that arrive 0.15 s after their stamps,
    while the timeliest arrived at once, are skipped (max_feedback_age 0.02 s); fresh
    samples are answered again."""
    tracking = TrackingNode(namespace=namespace)
    plant = FakePlant(namespace)
    ex = connected(executor, tracking, plant)
    counts = Transmission().micro_counts(math.radians(90.0))
    last = [0]

    def send(stamp: int) -> None:
        last[0] = stamp
        plant.pub.publish(MotorFeedback(stamp, counts, 37000, 0.0, 0.0, 0.0, 0.0).to_msg())
        spin_until(ex, lambda: False, 0.01)

    def now() -> int:
        return tracking.get_clock().now().nanoseconds

    for _ in range(5):
        send(now())
    assert tracking.answered == 5 and tracking.stale_samples == 0
    old = last[0]
    spin_until(ex, lambda: False, 0.15)  # a stall: these three were due 0.15 s ago
    for k in range(1, 4):
        send(old + k * 1_000_000)
    assert tracking.stale_samples == 3 and tracking.answered == 5
    for _ in range(3):
        send(now())
    assert tracking.answered == 8 and tracking.stale_samples == 3


def test_with_sim_time_no_sample_is_ever_stale_even_before_the_first_clock(namespace, executor):
    """Lockstep with sim time: the node's clock reads 0 until /clock arrives, then jumps to the
    plant's time; the stale-backlog rule must not take that jump for a 3 s backlog."""
    from rosgraph_msgs.msg import Clock

    from mm_msgs_py.messages import ns_to_stamp

    tracking = TrackingNode(
        namespace=namespace, parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    plant = FakePlant(namespace)
    clock = plant.create_publisher(Clock, "/clock", qos_for(topics.CLOCK))
    ex = connected(executor, tracking, plant)
    counts = Transmission().micro_counts(math.radians(90.0))
    for k in range(6):
        stamp = 3_000_000_000 + k * 1_000_000
        if k >= 2:  # the clock starts only now
            msg = Clock()
            ns_to_stamp(stamp, msg.clock)
            clock.publish(msg)
        plant.pub.publish(MotorFeedback(stamp, counts, 37000, 0.0, 0.0, 0.0, 0.0).to_msg())
        assert spin_until(ex, lambda k=k: len(plant.micro) == k + 1, 5.0)
    assert tracking.stale_samples == 0 and tracking.answered == 6
