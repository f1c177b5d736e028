"""The planner node on a real executor: goals in, latched cubic plans out."""

from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from mm_control.nodes.planner_node import PlannerNode, knots_to_plan  # noqa: E402
from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.goal_status import GoalStatus  # noqa: E402
from mm_msgs_py.messages import (  # noqa: E402
    GoalPoint,
    MotorFeedback,
    TrajectoryKnots,
    goal_msg,
    ns_to_stamp,
)
from mm_msgs_py.qos import qos_for  # noqa: E402
from mm_msgs_py.units import Transmission  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")


class FakeArm(Node):
    """Publishes feedback at a fixed link angle and plant time; sends goals; keeps plans."""

    def __init__(self, namespace: str) -> None:
        super().__init__("fake_arm", namespace=namespace)
        self.feedback = self.create_publisher(
            JointState, topics.MOTOR_FEEDBACK, qos_for(topics.MOTOR_FEEDBACK)
        )
        self.goals = self.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))
        self.plans: list[TrajectoryKnots] = []
        self.clock = self.create_publisher(Clock, topics.CLOCK, qos_for(topics.CLOCK))

    def listen(self) -> None:
        """Subscribe to the latched trajectory (possibly after it was published)."""
        self.create_subscription(
            JointTrajectory,
            topics.TRAJECTORY,
            lambda m: self.plans.append(TrajectoryKnots.from_msg(m)),
            qos_for(topics.TRAJECTORY),
        )

    def listen_status(self) -> list[GoalStatus]:
        """Subscribe to the latched goal_status; the verdicts heard, in order."""
        heard: list[GoalStatus] = []
        self.create_subscription(
            DiagnosticArray,
            topics.GOAL_STATUS,
            lambda m: heard.append(GoalStatus.from_msg(m)),
            qos_for(topics.GOAL_STATUS),
        )
        return heard

    def send_clock(self, t: float) -> None:
        msg = Clock()
        ns_to_stamp(round(t * 1e9), msg.clock)
        self.clock.publish(msg)

    def send_feedback(self, t: float, phi: float) -> None:
        self.send_clock(t)
        counts = Transmission().micro_counts(phi)
        self.feedback.publish(
            MotorFeedback(round(t * 1e9), counts, 0, 0.0, 0.0, 0.0, 0.0).to_msg()
        )


@pytest.fixture
def graph(namespace):
    planner = PlannerNode(
        namespace=namespace, parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    arm = FakeArm(namespace)
    ex = SingleThreadedExecutor()
    ex.add_node(planner)
    ex.add_node(arm)
    assert spin_until(ex, lambda: arm.goals.get_subscription_count() > 0, 10.0)
    assert spin_until(ex, lambda: arm.feedback.get_subscription_count() > 0, 10.0)
    yield planner, arm, ex
    for node in (planner, arm):
        ex.remove_node(node)
        node.destroy_node()
    ex.shutdown()


def test_first_feedback_makes_a_hold_plan_at_the_measured_angle(graph):
    planner, arm, ex = graph
    arm.send_feedback(0.25, math.radians(75.0))
    assert spin_until(ex, lambda: planner.plans_published == 1, 5.0)
    ref = planner.plan.sample(3.0)
    assert ref.pos == pytest.approx(math.radians(75.0), abs=2 * math.pi / 512 / 410)
    assert ref.vel == 0.0 and planner.plan.start_time == pytest.approx(0.25, abs=1e-12)


def test_goal_with_a_stamp_starts_at_that_time(graph):
    planner, arm, ex = graph
    arm.send_feedback(1.0, math.radians(60.0))
    assert spin_until(ex, lambda: planner.plans_published == 1, 5.0)
    goal = goal_msg([GoalPoint(math.radians(80.0), 2.0)])
    goal.header.stamp.sec = 4
    arm.goals.publish(goal)
    assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
    assert planner.plan.start_time == pytest.approx(4.0, abs=1e-12)
    assert planner.plan.sample(6.0).pos == pytest.approx(math.radians(80.0), abs=1e-12)


def test_first_goal_plans_from_the_measured_angle_and_a_late_subscriber_gets_it(graph):
    planner, arm, ex = graph
    phi0 = math.radians(60.0)
    arm.send_feedback(1.5, phi0)
    assert spin_until(ex, lambda: planner._measured_phi is not None, 5.0)
    arm.goals.publish(goal_msg([GoalPoint(math.radians(90.0), 3.0)]))
    assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
    arm.listen()  # joins after the plan was published: transient local delivers it
    assert spin_until(ex, lambda: len(arm.plans) == 1, 5.0)
    knots = arm.plans[0]
    assert knots.start_ns == 1_500_000_000, "the plan starts at the receipt (plant) time"
    assert knots.times == pytest.approx((0.0, 3.0), abs=1e-9)
    assert knots.positions[0] == pytest.approx(phi0, abs=math.pi / 512 / 410)
    assert knots.positions[1] == pytest.approx(math.radians(90.0), abs=1e-12)
    assert knots.velocities == pytest.approx((0.0, 0.0), abs=1e-12)
    plan = knots_to_plan(knots)
    mid = plan.sample(1.5 + 1.5)
    assert mid.pos == pytest.approx((knots.positions[0] + knots.positions[1]) / 2, abs=1e-12)
    # cubic with rest ends: peak speed 1.5 * distance / duration at the middle
    assert mid.vel == pytest.approx(
        1.5 * (knots.positions[1] - knots.positions[0]) / 3.0, rel=1e-9
    )


def test_goal_mid_motion_blends_without_a_jump(graph):
    planner, arm, ex = graph
    arm.send_feedback(0.0, math.radians(60.0))
    assert spin_until(ex, lambda: planner._measured_phi is not None, 5.0)
    arm.goals.publish(goal_msg([GoalPoint(math.radians(120.0), 2.0)]))
    assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
    first = planner.plan
    arm.send_feedback(1.0, math.radians(90.0))
    assert spin_until(ex, lambda: planner.now_s() == 1.0, 5.0)
    arm.goals.publish(goal_msg([GoalPoint(math.radians(40.0), 1.5)]))
    assert spin_until(ex, lambda: planner.plans_published == 3, 5.0)
    before, after = first.sample(1.0), planner.plan.sample(1.0)
    assert after.pos == pytest.approx(before.pos, abs=1e-12)
    assert after.vel == pytest.approx(before.vel, abs=1e-12)
    assert planner.plan.sample(2.5).pos == pytest.approx(math.radians(40.0), abs=1e-12)


@pytest.mark.parametrize(
    ("point", "reason"),
    [
        (GoalPoint(math.radians(160.0), 2.0), "outside the link range"),
        (GoalPoint(math.radians(20.0), 2.0), "outside the link range"),
        (GoalPoint(math.radians(90.0), 0.0), "not positive"),
        (GoalPoint(math.radians(90.0), -1.0), "not positive"),
        (GoalPoint(math.radians(140.0), 0.5), "faster than"),
    ],
)
def test_bad_goals_are_rejected_and_the_running_plan_continues(graph, point, reason):
    planner, arm, ex = graph
    heard = arm.listen_status()
    arm.send_feedback(0.0, math.radians(60.0))
    assert spin_until(ex, lambda: planner._measured_phi is not None, 5.0)
    arm.goals.publish(goal_msg([GoalPoint(math.radians(100.0), 2.0)]))
    assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
    running = planner.plan
    arm.goals.publish(goal_msg([point]))
    assert spin_until(ex, lambda: len(planner.rejected) == 1, 5.0)
    assert reason in planner.rejected[0]
    assert planner.plan is running and planner.plans_published == 2
    # ... and the sender is told, on goal_status (latched: the latest verdict at least)
    assert spin_until(ex, lambda: bool(heard) and heard[-1].sequence == 2, 5.0), heard
    assert not heard[-1].accepted and reason in heard[-1].reason


def test_every_goal_gets_a_latched_status_naming_it_with_the_plan_times(graph):
    planner, arm, ex = graph
    heard = arm.listen_status()
    arm.send_feedback(1.0, math.radians(60.0))
    assert spin_until(ex, lambda: planner.plans_published == 1, 5.0)
    goal = goal_msg([GoalPoint(math.radians(80.0), 2.0)])
    goal.header.stamp.sec, goal.header.frame_id = 4, "mine-1"
    arm.goals.publish(goal)
    assert spin_until(ex, lambda: len(heard) == 1, 5.0)
    ok = heard[0]
    assert ok.accepted and ok.reason == "accepted" and ok.goal_id == "mine-1"
    assert (ok.sequence, ok.goal_stamp_ns) == (1, 4_000_000_000)
    # plant time (lockstep, sim time: the stamps are plant time): received at the feedback's
    # 1.0 s, planned from the stamp 4 s for 2 s
    assert ok.received == pytest.approx(1.0, abs=1e-9)
    assert (ok.plan_start, ok.plan_end) == pytest.approx((4.0, 6.0), abs=1e-9)
    assert (ok.plan_start_stamp_ns, ok.plan_end_stamp_ns) == (4_000_000_000, 6_000_000_000)
    assert ok.target == pytest.approx(math.radians(80.0), abs=1e-9) and ok.segments == 1
    bad = goal_msg([GoalPoint(math.radians(170.0), 2.0)])
    bad.header.frame_id = "mine-2"
    arm.goals.publish(bad)
    assert spin_until(ex, lambda: len(heard) == 2, 5.0)
    no = heard[1]
    assert not no.accepted and "outside the link range" in no.reason
    assert (no.sequence, no.goal_stamp_ns, no.goal_id) == (2, 0, "mine-2")
    assert math.isnan(no.plan_start) and "rejected at plant t=1.000 s" in no.summary()
    late = arm.listen_status()  # joins afterwards: the latest verdict is latched
    assert spin_until(ex, lambda: len(late) == 1, 5.0)
    assert (late[0].sequence, late[0].goal_id, late[0].reason) == (2, "mine-2", no.reason)


def test_receipt_time_follows_the_plant_clock_without_sim_time(namespace, executor):
    planner = PlannerNode(namespace=namespace)  # use_sim_time false: wall-clock node clock
    arm = FakeArm(namespace)
    ex = executor
    ex.add_node(planner)
    ex.add_node(arm)
    assert spin_until(ex, lambda: arm.feedback.get_subscription_count() > 0, 10.0)
    assert spin_until(ex, lambda: arm.goals.get_subscription_count() > 0, 10.0)
    arm.send_feedback(2.0, math.radians(60.0))
    assert spin_until(ex, lambda: planner.plans_published == 1, 5.0)
    arm.goals.publish(goal_msg([GoalPoint(math.radians(90.0), 1.0)]))
    assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
    assert planner.plan.start_time == pytest.approx(2.0, abs=1e-12)


def test_planner_limits_are_typed_checked_and_read_only_at_run_time(namespace):
    from mm_msgs_py.validation import ParameterError

    planner = PlannerNode(
        namespace=namespace, parameter_overrides=[Parameter("max_speed", value=2)]
    )
    try:
        assert planner.limits.max_speed == 2.0  # `-p max_speed:=2`: a whole number is fine
        res = planner.set_parameters([Parameter("max_speed", value=-1.0)])[0]
        assert not res.successful and "read-only" in res.reason
        assert planner.get_parameter("max_speed").value == 2 and planner.limits.max_speed == 2.0
    finally:
        planner.destroy_node()
    for name, value, fragment in [
        ("max_speed", -1.0, "max_speed = -1.0 rad/s is outside"),
        ("max_speed", "abc", "max_speed must be a number"),
        ("min_angle", 2.7, "min_angle = 2.7 rad must be below max_angle"),  # (150 deg)
    ]:
        with pytest.raises(ParameterError, match=fragment):
            PlannerNode(namespace=namespace, parameter_overrides=[Parameter(name, value=value)])


def test_after_the_first_sample_the_planner_follows_its_clock_and_stops_listening(graph):
    """With sim time the node clock is plant time: the 1 kHz feedback subscription goes after
    the first sample, and a goal still starts at the plant's present time."""
    planner, arm, ex = graph
    arm.send_feedback(0.5, math.radians(60.0))
    assert spin_until(ex, lambda: planner.plans_published == 1, 5.0)
    assert spin_until(ex, lambda: arm.feedback.get_subscription_count() == 0, 5.0)
    arm.send_clock(2.25)  # the plant goes on (its feedback has no listener here now)
    assert spin_until(ex, lambda: planner.get_clock().now().nanoseconds == 2_250_000_000, 5.0)
    arm.goals.publish(goal_msg([GoalPoint(math.radians(80.0), 1.0)]))
    assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
    assert planner.plan.start_time == pytest.approx(2.25, abs=1e-12)


def test_without_sim_time_in_lockstep_the_planner_keeps_the_feedback_for_the_time(namespace):
    planner = PlannerNode(namespace=namespace)  # stamps from 0: far from its wall clock
    arm = FakeArm(namespace)
    ex = SingleThreadedExecutor()
    for node in (planner, arm):
        ex.add_node(node)
    try:
        assert spin_until(ex, lambda: arm.feedback.get_subscription_count() > 0, 10.0)
        assert spin_until(ex, lambda: arm.goals.get_subscription_count() > 0, 10.0)
        arm.send_feedback(0.5, math.radians(60.0))
        arm.send_feedback(3.0, math.radians(60.0))
        assert spin_until(ex, lambda: planner.now_s() == 3.0, 5.0)
        assert arm.feedback.get_subscription_count() == 1
        arm.goals.publish(goal_msg([GoalPoint(math.radians(80.0), 1.0)]))
        assert spin_until(ex, lambda: planner.plans_published == 2, 5.0)
        assert planner.plan.start_time == pytest.approx(3.0, abs=1e-12)
    finally:
        for node in (planner, arm):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()
