"""Real time, separate processes: a controller that is stopped trips the watchdog (both
amplifiers zeroed); when it continues, the commands and the amplifiers come back. In-process: a
stall of the plant's own process is caught up period by period, each with the watchdog and the
command of its own wall time."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until, stop_processes  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.messages import GroundTruth  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402
from mm_sim.node.plant_node import PlantNode  # noqa: E402
from mm_sim.node.scripted_demo import ScriptedCommander  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")


class Watcher(Node):
    def __init__(self, namespace: str) -> None:
        super().__init__("watcher", namespace=namespace)
        self.truth: GroundTruth | None = None
        self.timing: dict[str, str] = {}
        self.create_subscription(
            JointState, topics.GROUND_TRUTH, self._on_truth, qos_for(topics.GROUND_TRUTH)
        )
        self.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, qos_for(topics.DIAGNOSTICS)
        )

    def _on_truth(self, msg: JointState) -> None:
        self.truth = GroundTruth.from_msg(msg)

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == topics.TIMING_STATUS:
                self.timing = {kv.key: kv.value for kv in status.values}


def test_a_stopped_controller_trips_the_watchdog_and_its_return_clears_it(namespace):
    ns = ["--ros-args", "-r", f"__ns:={namespace}"]
    env = dict(os.environ)
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    procs = {
        "tracking": subprocess.Popen(
            [sys.executable, "-m", "mm_control.nodes.tracking_node", *ns], **quiet
        ),
        "balancing": subprocess.Popen(
            [sys.executable, "-m", "mm_control.nodes.balancing_node", *ns], **quiet
        ),
        "plant": subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mm_sim.node.plant_node",
                *ns,
                "-p",
                "mode:=realtime",
                "-p",
                "wait_for_peers:=true",
                "-p",
                "control_period:=0.002",
                "-p",
                "watchdog_timeout:=0.1",
            ],
            **quiet,
        ),
    }
    watcher = Watcher(namespace)
    ex = SingleThreadedExecutor()
    ex.add_node(watcher)
    try:
        assert spin_until(
            ex,
            lambda: watcher.timing.get("watchdog_active") == "False" and watcher.truth is not None,
            60.0,
        )
        spin_until(ex, lambda: False, 1.0)
        # A start-up trip can happen (a controller's first commands late): it must be over
        # before the count is taken, or the stop below would only prolong it.
        assert spin_until(ex, lambda: watcher.timing.get("watchdog_active") == "False", 10.0)
        trips_before = int(watcher.timing["watchdog_trips"])
        procs["tracking"].send_signal(signal.SIGSTOP)
        assert spin_until(ex, lambda: watcher.timing.get("watchdog_active") == "True", 10.0)
        spin_until(ex, lambda: False, 0.3)
        truth = watcher.truth
        assert truth.micro_voltage_applied == 0.0 and truth.macro_voltage_applied == 0.0
        procs["tracking"].send_signal(signal.SIGCONT)
        assert spin_until(ex, lambda: watcher.timing.get("watchdog_active") == "False", 10.0)
        assert int(watcher.timing["watchdog_trips"]) == trips_before + 1
    finally:
        procs["tracking"].send_signal(signal.SIGCONT)
        codes = stop_processes(procs)
        ex.remove_node(watcher)
        watcher.destroy_node()
        ex.shutdown()
    assert codes == {"tracking": 0, "balancing": 0, "plant": 0}


V_MICRO, V_MACRO = 5.0, 1.0  # within the current limits for the whole run (0 V in between)


def test_a_stall_of_the_plant_process_is_caught_up_with_the_watchdog_of_each_period(
    namespace, executor
):
    """The plant's process stalls 0.5 s (the executor is not spun: no tick, no command), then
    commands come back before the plant has caught up. Plant time k T is wall time
    w_k = start + k T: the periods whose w_(k+1) lies more than watchdog_timeout after the
    stall began, and before it ended, had no command then and get 0 V on both amplifiers;
    those before the stall and after the commands are back get the commands; one trip."""
    period, timeout = 0.002, 0.05
    plant = PlantNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("mode", value="realtime"),
            Parameter("wait_for_peers", value=True),
            Parameter("control_period", value=period),
            Parameter("watchdog_timeout", value=timeout),
        ],
    )
    commander = ScriptedCommander(lambda t: (V_MICRO, V_MACRO), namespace=namespace)
    periods: list[GroundTruth] = []  # every period integrated, catch-ups included
    step = plant.plant.step

    def recording_step(v_micro: float, v_macro: float) -> None:
        step(v_micro, v_macro)
        periods.append(plant.plant.ground_truth)

    plant.plant.step = recording_step
    executor.add_node(plant)
    executor.add_node(commander)

    def wall(g: GroundTruth) -> float:  # w_(k+1) of the period that ends at this sample
        return plant.stepping.start_wall + g.stamp_ns * 1e-9

    def driven(g: GroundTruth) -> bool:
        return all(
            abs(v - want) <= 1e-9
            for v, want in (
                (g.micro_voltage_applied, V_MICRO),
                (g.macro_voltage_applied, V_MACRO),
                (g.micro_voltage_command, V_MICRO),
                (g.macro_voltage_command, V_MACRO),
            )
        )

    def steady() -> bool:  # the last 0.2 s of plant time had the commands applied
        return len(periods) >= 100 and all(driven(g) for g in periods[-100:])

    assert spin_until(executor, steady, 60.0), "the commands never drove the plant steadily"
    trips_before, overruns_before = plant.stepping.watchdog_trips, plant.stepping.overruns
    stall_start = time.monotonic()
    time.sleep(0.5)  # the plant's process stalls: no tick runs and no command is taken in
    stall_end = time.monotonic()
    # then 0.2 s of plant time, from 0.1 s after the stall's end, with the commands applied
    assert spin_until(
        executor, lambda: steady() and wall(periods[-100]) >= stall_end + 0.1, 60.0
    ), "the commands did not drive the plant again after the stall"

    assert plant.stepping.overruns > overruns_before, "the stall was caught up (an overrun)"
    stamps = [g.stamp_ns for g in periods]
    assert stamps == [(k + 1) * 2_000_000 for k in range(len(stamps))], "every period, once"
    before = [g for g in periods if stall_start - 0.2 <= wall(g) <= stall_start]
    zeroed = [g for g in periods if stall_start + timeout + 2 * period <= wall(g) < stall_end]
    after = periods[-100:]
    assert len(before) >= 0.2 / period - 2
    assert all(driven(g) for g in before), "before the stall the commands were applied"
    # the stall less the watchdog timeout, every period of it, was integrated unpowered
    assert len(zeroed) >= (0.5 - timeout - 2 * period) / period - 2
    powered = [
        (round(g.stamp_ns * 1e-6), g.micro_voltage_applied, g.macro_voltage_applied)
        for g in zeroed
        if abs(g.micro_voltage_applied) > 1e-9 or abs(g.macro_voltage_applied) > 1e-9
    ]
    assert not powered, f"{len(powered)} periods of the stall powered [ms, V, V]: {powered[:5]}"
    assert all(driven(g) for g in after), "after the stall the commands were applied again"
    assert plant.stepping.watchdog_trips == trips_before + 1, "the stall was one watchdog trip"


def test_a_realtime_plant_alone_publishes_from_the_start_with_the_amplifiers_at_zero(namespace):
    """As the arm's driver: no controller anywhere, yet feedback and ground truth come at the
    plant's rate (wait_for_peers is false in real time), and the watchdog holds 0 V."""
    period = 0.002
    plant = PlantNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("mode", value="realtime"),
            Parameter("control_period", value=period),
            Parameter("initial_link_angle", value=1.5707963),
            Parameter("payload_mass", value=0.35),
            Parameter("initial_nut_position", value=0.0322066),
        ],
    )
    watcher = Watcher(namespace)
    stamps: list[int] = []
    watcher.create_subscription(
        JointState,
        topics.MOTOR_FEEDBACK,
        lambda msg: stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec),
        qos_for(topics.MOTOR_FEEDBACK),
    )
    ex = SingleThreadedExecutor()
    for node in (plant, watcher):
        ex.add_node(node)
    try:
        assert spin_until(ex, lambda: plant.started, 5.0), "started without any peer"
        assert spin_until(ex, lambda: len(stamps) > 200, 30.0), "feedback flows to a listener"
        truth = watcher.truth
        assert truth is not None
        assert truth.micro_voltage_applied == 0.0 and truth.macro_voltage_applied == 0.0
        assert plant.stepping.watchdog_active and plant.stepping.watchdog_trips == 1
        # consecutive samples one period apart in plant time (stamps are the node clock)
        steps = {round((b - a) * 1e-9 / period) for a, b in itertools.pairwise(stamps)}
        assert 1 in steps and min(steps) >= 1
    finally:
        for node in (plant, watcher):
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown()
