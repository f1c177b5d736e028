"""A controller in a process of its own, on the topic contract alone: ``mm_arm up --without
mm_tracking_controller`` leaves the shipped node out, examples/external_tracking_node.py takes
its place, and the lockstep plant runs on its commands (it steps only when both commands of a
sample are in). The physics: its PD + gravity compensation for 1 kg holds the 2 kg payload at
60 deg with the droop its gain predicts."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from ros_helpers import spin_until
from test_bringup import STARTUP_TIMEOUT, STOP_TIMEOUT, Output, mm_arm_up

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "external_tracking_node.py"


def stop(proc: subprocess.Popen) -> int | None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def test_up_without_the_tracking_controller_runs_on_an_external_node(
    executor, namespace, tmp_path
):
    import rclpy
    from sensor_msgs.msg import JointState

    from mm_msgs_py import topics
    from mm_msgs_py.messages import GroundTruth
    from mm_msgs_py.qos import qos_for

    up = mm_arm_up(
        "--ns", namespace, "--without", "mm_tracking_controller", "--log-dir", str(tmp_path)
    )
    out = Output(up)
    external = subprocess.Popen(
        [sys.executable, str(EXAMPLE), "--ros-args", "-r", f"__ns:={namespace}"],
        stdout=(tmp_path / "external.log").open("w"),
        stderr=subprocess.STDOUT,
    )
    try:
        assert out.wait_for(up, "Ctrl-C", STARTUP_TIMEOUT), out.text
        assert "mm_tracking_controller" not in out.text.split("running in")[-1], out.text
        node = rclpy.create_node("external_observer", namespace=namespace)
        executor.add_node(node)
        truth: list[GroundTruth] = []
        node.create_subscription(
            JointState,
            topics.GROUND_TRUTH,
            lambda msg: truth.append(GroundTruth.from_msg(msg)),
            qos_for(topics.GROUND_TRUTH),
        )
        # 2 s of plant time: the nut reaches 1 kg's balance point (the estimate the node sends)
        assert spin_until(
            executor, lambda: bool(truth) and truth[-1].stamp_ns >= 2_000_000_000, 120.0
        ), f"{len(truth)} ground-truth samples\n{out.text}"
        last = truth[-1]
        # K_p e = R_m/(k_i k_g) (2 - 1) g l sin(60 deg): e = 1.57 deg with K_p = 300 V/rad
        droop = math.degrees(21.0 / (0.0212 * 410) * 9.8 * 0.4 * math.sin(math.pi / 3) / 300.0)
        assert abs(math.degrees(last.link_angle) - 60.0 - droop) < 0.15 * droop, last
        assert abs(last.nut_position - 9.8 * 0.4 / (568 * 0.075)) < 2e-3, last
        assert up.poll() is None and external.poll() is None, out.text
    finally:
        assert stop(up) == 0, out.text
        stop(external)
