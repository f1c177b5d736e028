"""Real time, separate processes: a controller that is stopped trips the watchdog (both
amplifiers zeroed); when it continues, the commands and the amplifiers come back."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from ros_helpers import spin_until, stop_processes  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.messages import GroundTruth  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402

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
            if status.name == "mm_plant: timing":
                self.timing = {kv.key: kv.value for kv in status.values}


def test_a_stopped_controller_trips_the_watchdog_and_its_return_clears_it(namespace):
    ns = ["--ros-args", "-r", f"__ns:={namespace}"]
    env = dict(os.environ)
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "env": env}
    procs = {
        "tracking": subprocess.Popen(
            [sys.executable, "-m", "mm_control.tracking_node", *ns], **quiet
        ),
        "balancing": subprocess.Popen(
            [sys.executable, "-m", "mm_control.balancing_node", *ns], **quiet
        ),
        "plant": subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mm_sim.plant_node",
                *ns,
                "-p",
                "mode:=realtime",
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
        trips_before = int(watcher.timing["watchdog_trips"])  # a start-up trip can happen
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
