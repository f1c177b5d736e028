"""Faults on the real ROS graph (lockstep, in-process): each injected fault, the supervisor's
answer, the reset services, run-time injection by parameter, and the analysis of a recorded
run with every fault."""

from __future__ import annotations

import bisect
import json
import math
import shlex
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

from mm_control.laws.supervisor import OK, STOPPING, ZEROED  # noqa: E402
from mm_control.runs.graph import LockstepGraph  # noqa: E402
from mm_control.runs.scenario_file import load_scenario  # noqa: E402
from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")
DEG = math.pi / 180.0
ROOT = Path(__file__).resolve().parents[1]


class Listener(Node):
    """Collects plant/faults and the tracking supervisor's verdicts."""

    def __init__(self, namespace: str) -> None:
        super().__init__("fault_listener", namespace=namespace)
        self.faults: list[tuple[str, str, float]] = []
        self.safety: list[dict[str, str]] = []
        self.create_subscription(
            DiagnosticArray, topics.FAULTS, self._on_faults, qos_for(topics.FAULTS)
        )
        self.create_subscription(
            DiagnosticArray,
            topics.TRACKING_SAFETY,
            self._on_safety,
            qos_for(topics.TRACKING_SAFETY),
        )

    def _on_faults(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            v = {kv.key: kv.value for kv in st.values}
            self.faults.append((v["kind"], st.message, float(v["at"])))

    def _on_safety(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            self.safety.append({"reason": st.message, **{kv.key: kv.value for kv in st.values}})


def graph_for(tmp_path: Path, namespace: str, events: str, duration: float = 2.5):
    text = textwrap.dedent(
        f"""
        name: fault_case
        duration: {duration}
        plant: {{payload_mass: 2.0, initial_link_angle_deg: 90, initial_nut_position: balance}}
        events:
        """
    ) + textwrap.indent(textwrap.dedent(events), "  ")
    path = tmp_path / "case.yaml"
    path.write_text(text)
    spec = load_scenario(path)
    listener = Listener(namespace)
    graph = LockstepGraph(
        spec.scenario,
        params_file=str(spec.controller_config),
        namespace=namespace,
        plant_overrides=spec.plant_overrides,
        extra_nodes=[listener],
    )
    return graph, listener


def trip_time(supervisor) -> float:
    """The plant time of a supervisor's trip, from its reason ("plant t=0.412 s: ...")."""
    return float(supervisor.reason.split("s:")[0].removeprefix("plant t="))


def run_to_end(graph: LockstepGraph):
    try:
        return graph.run(timeout=300.0)
    finally:
        graph.shutdown()


def test_a_stuck_micro_motor_mid_move_brings_a_controlled_stop_that_holds(tmp_path, namespace):
    graph, listener = graph_for(
        tmp_path,
        namespace,
        """
        - {t: 0.0, goal_deg: 60, duration: 1.0}
        - {t: 0.4, fault: stuck_motor, motor: micro, duration: 0.3}
        """,
    )
    tracking, balancing, plant = graph.tracking, graph.balancing, graph.plant
    r = run_to_end(graph)
    assert tracking.supervisor.mode == STOPPING == balancing.supervisor.mode
    assert "tracking error" in tracking.supervisor.reason
    trip = listener.safety[0]
    t_trip = trip_time(tracking.supervisor)
    assert 0.4 < t_trip < 0.7  # while the rotor is stuck
    hold = float(trip["hold_angle_deg"]) * DEG
    after = r.t > 0.9  # the rotor is free again from 0.7 s: the micro holds the stop angle
    assert np.max(np.abs(r.phi[after] - hold)) < 0.5 * DEG
    assert np.max(np.abs(r.phi_d[after] - hold)) < 1e-9  # the reference is the hold
    assert [k for k, e, _ in listener.faults] == ["stuck_motor", "stuck_motor"]
    assert not plant.plant.locked_motors[0]
    # while stopped the payload estimate is frozen at its value at the trip (the rotor is
    # stuck: the estimator's model does not hold), so the balance point does not wander
    stopped = r.t > t_trip + 0.002
    assert np.ptp(r.m_hat[stopped]) == 0.0
    # (what it is frozen at is no payload: a seized rotor answers no torque, so within 20 ms
    # of the seizure the estimate runs to a bound of the estimator -- it read 2.0 kg, the
    # true payload, only while the upper bound was 2 kg)
    assert r.m_hat[stopped][0] in (0.1, 3.0)
    assert np.all(r.m_hat[(r.t > 0.1) & (r.t < 0.4)] == pytest.approx(2.0, abs=0.05))


def test_an_encoder_dropout_mid_move_zeroes_both_commands(tmp_path, namespace):
    graph, _ = graph_for(
        tmp_path,
        namespace,
        """
        - {t: 0.0, goal_deg: 60, duration: 1.0}
        - {t: 0.3, fault: encoder_dropout, motor: micro, duration: 0.5}
        """,
        duration=1.5,
    )
    tracking = graph.tracking
    r = run_to_end(graph)
    assert tracking.supervisor.mode == ZEROED == graph.balancing.supervisor.mode
    assert "micro encoder dead" in tracking.supervisor.reason
    t_trip = trip_time(tracking.supervisor)
    assert 0.39 <= t_trip <= 0.45  # the 0.1 s window after the count froze
    later = r.t > t_trip + 0.002
    assert np.all(r.voltages[later] == 0.0)  # micro and macro commands are 0 V
    for node in (tracking, graph.balancing):  # ... and ~/state says so, not the law's last
        state = dict(zip(node.last_state.names, node.last_state.values, strict=True))
        assert state["safety_mode"] == 2 and state["voltage"] == 0.0
        assert state["t"] == pytest.approx(graph.plant.plant.time, abs=0.003)  # the last sample


def test_an_amplifier_trip_holds_until_the_reset_service_is_called(tmp_path, namespace, executor):
    graph, _ = graph_for(
        tmp_path,
        namespace,
        """
        - {t: 0.1, fault: overcurrent_trip, motor: micro}
        """,
        duration=1.5,
    )
    plant = graph.plant
    client_node = Node("reset_client", namespace=namespace)
    client = client_node.create_client(Trigger, topics.RESET_AMPLIFIER)
    graph.executor.add_node(client_node)
    try:
        while plant.plant.time < 0.5:
            graph.spin_once(0.1)
        assert plant.plant.micro_amplifier.status.tripped
        assert plant.plant.ground_truth.micro_voltage_applied == 0.0
        future = client.call_async(Trigger.Request())
        while not future.done():
            graph.spin_once(0.1)
        assert future.result().success
        assert "micro amplifier reset" in future.result().message
        t_reset = plant.plant.time
        while plant.plant.time < t_reset + 0.05:
            graph.spin_once(0.1)
        assert not plant.plant.micro_amplifier.status.tripped
        g = plant.plant.ground_truth
        assert g.micro_voltage_applied == g.micro_voltage_command  # the bridge drives again
        assert plant.plant.micro_amplifier.status.trips == 1
    finally:
        graph.executor.remove_node(client_node)
        client_node.destroy_node()
        graph.shutdown()


def test_inject_fault_by_parameter_validates_and_a_rejection_changes_nothing(tmp_path, namespace):
    graph, listener = graph_for(tmp_path, namespace, "[]\n", duration=0.6)
    plant = graph.plant
    bad = plant.set_parameters([Parameter("inject_fault", value="{kind: encoder_glitch}")])[0]
    assert not bad.successful and "non-zero count jump" in bad.reason
    bad = plant.set_parameters([Parameter("inject_fault", value="{kind: warp, motor: micro}")])
    assert not bad[0].successful and "warp" in bad[0].reason
    assert plant.faults.faults == []
    ok = plant.set_parameters(
        [Parameter("inject_fault", value="{kind: feedback_loss, probability: 0.3, duration: 0.3}")]
    )[0]
    assert ok.successful
    run_to_end(graph)
    lost = plant.faults.lost_samples
    assert 60 <= lost <= 120  # 0.3 of 300 samples
    assert plant.feedback_published + lost == plant.samples_published
    # every delivered sample was answered (the final one too: the graph delivers what is
    # queued when the plant ends), and the lost ones were stepped through, commands held
    assert graph.tracking.answered == plant.feedback_published
    assert [e for _, e, _ in listener.faults] == ["start", "end"]


def documented_param_set_values() -> dict[str, str]:
    """The value argument of each documented ``ros2 param set /mm_plant inject_fault`` command
    (config/plant.yaml's comment, docs/faults.md), as the shell hands it over."""
    out = {}
    for name in ("config/plant.yaml", "docs/faults.md"):
        for line in (ROOT / name).read_text().splitlines():
            if "ros2 param set /mm_plant inject_fault" in line:
                command = line[line.index("ros2 param set") :]
                out[name] = shlex.split(command)[-1]
    return out


def test_the_documented_ros2_param_set_commands_inject_a_fault(tmp_path, namespace):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    from rclpy.parameter import get_parameter_value

    values = documented_param_set_values()
    assert set(values) == {"config/plant.yaml", "docs/faults.md"}
    # without the inner quotes ros2 param set reads a YAML mapping: no parameter type
    assert not isinstance(
        get_parameter_value(string_value="{kind: feedback_loss}").string_value, str
    )
    graph, _ = graph_for(tmp_path, namespace, "[]\n", duration=0.3)
    try:
        plant = graph.plant
        for name, text in values.items():
            value = get_parameter_value(string_value=text)  # what ros2 param set sends
            assert isinstance(value.string_value, str), name
            msg = ParameterMsg(name="inject_fault", value=value)
            result = plant.set_parameters([Parameter.from_parameter_msg(msg)])[0]
            assert result.successful, (name, result.reason)
        assert [f.kind for f in plant.faults.faults] == ["feedback_loss", "feedback_loss"]
    finally:
        graph.shutdown()


def test_feedback_latency_in_lockstep_delays_the_answers_and_the_run_goes_on(tmp_path, namespace):
    graph, _ = graph_for(
        tmp_path,
        namespace,
        """
        - {t: 0.0, goal_deg: 80, duration: 0.8}
        - {t: 0.2, fault: feedback_latency, samples: 4, duration: 0.5}
        """,
        duration=1.2,
    )
    plant = graph.plant
    r = run_to_end(graph)
    assert plant.faults.delayed_samples == 500
    assert plant.samples_published - plant.feedback_published == 4  # the first 4 of the fault
    assert np.max(np.abs(r.phi - r.phi_d)) < 1.0 * DEG  # 4 ms late feedback: still tracking
    assert graph.tracking.supervisor.mode == OK


def test_a_payload_drop_changes_the_true_mass_and_the_payload_parameter(tmp_path, namespace):
    graph, listener = graph_for(
        tmp_path, namespace, "- {t: 0.2, fault: payload_drop, mass: 0.5}\n", duration=0.5
    )
    plant = graph.plant
    assert plant.get_parameter("payload_mass").value == pytest.approx(2.0)
    run_to_end(graph)
    assert plant.plant.ground_truth.payload_mass == pytest.approx(0.5, abs=1e-12)
    assert plant.get_parameter("payload_mass").value == pytest.approx(0.5, abs=1e-12)
    assert [e for _, e, _ in listener.faults] == ["start", "end"]  # instantaneous: 1 period


def test_mm_arm_run_reports_every_fault_and_the_response(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mm_control.cli",
            "run",
            str(ROOT / "config" / "scenarios" / "faults_demo.yaml"),
            "-o",
            str(out),
            "--no-plots",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Faults injected" in proc.stdout
    report = json.loads((out / "report.json").read_text())
    faults = {f["kind"]: f for f in report["faults"]}
    assert set(faults) == {
        "encoder_glitch",
        "back_emf_noise",
        "feedback_loss",
        "payload_drop",
        "stuck_motor",
        "encoder_dropout",
        "overcurrent_trip",
    }
    assert faults["stuck_motor"]["supervisor_mode"] == "stopping"
    assert faults["encoder_dropout"]["supervisor_mode"] == "zeroed"
    for kind in ("encoder_glitch", "back_emf_noise", "feedback_loss", "payload_drop"):
        assert faults[kind]["supervisor_mode"] == "ok"  # absorbed by the controllers
        assert faults[kind]["max_abs_error_during_deg"] < 0.5
        assert faults[kind]["recovery_time"] is not None
    assert faults["encoder_glitch"]["max_abs_error_during_deg"] < 0.1
    modes = [(s["node"], s["event"], s["mode"]) for s in report["safety"]]
    assert faults["overcurrent_trip"]["supervisor_mode"] == "stopping"  # mid-move
    # ... and with the micro amplifier off the stop cannot hold: both zeroed 0.5 s later
    assert any("controlled stop failed" in s["reason"] for s in report["safety"])
    assert modes.count(("mm_tracking_controller", "reset", "ok")) == 3
    assert report["diagnostics"]["mm_plant: micro amplifier"]["trips"] == "1"
    assert report["diagnostics"]["mm_plant: micro amplifier"]["tripped"] == "False"


def test_the_analysis_measures_lost_samples_against_the_plan_in_force(tmp_path):
    """With all feedback lost mid-move the controller answers nothing (no ~/state): the error
    there is phi against the plan the controller follows, not against its last reference."""
    from mm_control import analysis
    from mm_control.analysis.run_signals import signals

    scenario = tmp_path / "loss.yaml"
    scenario.write_text(
        textwrap.dedent(
            """
            name: loss_mid_move
            duration: 2.5
            plant: {payload_mass: 1.0, initial_link_angle_deg: 45, initial_nut_position: balance}
            events:
              - {t: 0.5, goal_deg: 100, duration: 1.2}
              - {t: 0.8, fault: feedback_loss, probability: 1.0, duration: 0.3}
            """
        )
    )
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "mm_control.cli", "run", str(scenario), "-o", str(out)]
    proc = subprocess.run([*cmd, "--no-plots"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = analysis.load_run(out / "bag")
    sig = signals(run)
    lost = (sig.t > 0.801) & (sig.t < 1.099)
    moves = [p for p in run.plans if p.is_move]
    assert len(moves) == 1 and lost.sum() > 250
    plan = moves[0].plan()
    expected = np.array([plan.sample(x).pos for x in sig.t[lost]])
    assert np.max(np.abs(sig.phi_d[lost] - expected)) < 1e-12
    (fault,) = analysis.analyze(run).faults
    true_max = np.max(np.abs(sig.phi[lost] - expected)) / DEG
    assert 0.1 < true_max < 5.0  # the arm runs on the held commands, a few degrees off
    assert fault.max_abs_error_during_deg == pytest.approx(true_max, abs=0.05)


def test_a_goal_is_refused_while_the_supervisor_holds_the_arm(tmp_path, namespace):
    graph, _ = graph_for(
        tmp_path,
        namespace,
        """
        - {t: 0.0, goal_deg: 60, duration: 1.0}
        - {t: 0.3, fault: stuck_motor, motor: micro, duration: 0.2}
        - {t: 1.2, goal_deg: 100, duration: 1.0}
        """,
        duration=1.5,
    )
    planner = graph.planner
    run_to_end(graph)
    assert any("supervisor stopped the arm" in reason for reason in planner.rejected)


def test_feedback_latency_in_real_time_delivers_samples_n_periods_late(namespace):
    """Real time (in-process, 2 ms): during a 5-sample latency each feedback sample goes out
    with the ground truth of the sample 5 periods later; the controllers go on answering."""
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from mm_control.nodes.balancing_node import BalancingNode
    from mm_control.nodes.tracking_node import TrackingNode
    from mm_msgs_py.messages import stamp_to_ns
    from mm_sim.node.plant_node import PlantNode

    period_ns = 2_000_000
    plant = PlantNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("mode", value="realtime"),
            Parameter("wait_for_peers", value=True),
            Parameter("control_period", value=period_ns * 1e-9),
            Parameter("start_delay", value=0.1),
        ],
    )
    nodes = [plant, TrackingNode(namespace=namespace), BalancingNode(namespace=namespace)]
    watcher = Node("latency_watcher", namespace=namespace)
    # The publishing tick of a feedback message is told by the DDS source timestamps, not by
    # arrival order (a busy executor may take the next tick's ground truth first): in real
    # time the plant publishes each tick's feedback just before its ground truth, from one
    # thread.
    truths: list[tuple[int, int]] = []  # (source timestamp, stamp)
    feedbacks: list[tuple[int, int]] = []

    def on_truth(msg: JointState, info) -> None:
        truths.append((info["source_timestamp"], stamp_to_ns(msg.header.stamp)))

    def on_feedback(msg: JointState, info) -> None:
        feedbacks.append((info["source_timestamp"], stamp_to_ns(msg.header.stamp)))

    watcher.create_subscription(
        JointState, topics.GROUND_TRUTH, on_truth, qos_for(topics.GROUND_TRUTH)
    )
    watcher.create_subscription(
        JointState, topics.MOTOR_FEEDBACK, on_feedback, qos_for(topics.MOTOR_FEEDBACK)
    )
    ex = SingleThreadedExecutor()
    for n in [*nodes, watcher]:
        ex.add_node(n)
    try:
        deadline = time.monotonic() + 30.0
        while plant.plant.time < 0.5 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert plant.plant.time >= 0.5
        answered = nodes[1].answered
        result = plant.set_parameters(
            [Parameter("inject_fault", value="{kind: feedback_latency, samples: 5, duration: 1}")]
        )[0]
        assert result.successful
        while plant.faults.faults and plant.plant.time < plant.faults.faults[0].end + 0.1:
            ex.spin_once(timeout_sec=0.05)
        truth_sources = [source for source, _ in truths]
        lags, sent = [], []
        for source, stamp in feedbacks:
            tick = bisect.bisect_left(truth_sources, source)  # the tick that sent it
            if tick < len(truths):
                lags.append(truths[tick][1] - stamp)
                sent.append(truths[tick][1])
        late = [i for i, lag in enumerate(lags) if lag != 0]
        assert set(lags) == {0, 5 * period_ns}  # on time, or exactly 5 periods late
        assert late == list(range(late[0], late[-1] + 1))  # one unbroken run: the fault
        # the late run spans the 1 s fault less the 5 samples on their way when it starts:
        # within the on-time ticks around it, which are more than a period apart when a late
        # tick integrated several (+-1 period: where the fault's start and end fall)
        expected_ns = 1_000_000_000 - 5 * period_ns
        assert sent[late[-1]] - sent[late[0]] <= expected_ns + period_ns
        assert sent[late[-1] + 1] - sent[late[0] - 1] >= expected_ns - period_ns
        answers = nodes[1].answered - answered
        assert answers >= 0.8 * len(late)  # the answers to the late samples went on
    finally:
        for n in [*nodes, watcher]:
            ex.remove_node(n)
            n.destroy_node()
        ex.shutdown()
