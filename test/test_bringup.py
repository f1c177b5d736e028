"""``mm_arm up`` as a user runs it: the graph comes up in separate processes, feedback flows,
Ctrl-C stops every process (exit 0) and leaves a readable bag; a bad parameter file stops the
graph with the reason."""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from ros_helpers import spin_until

STARTUP_TIMEOUT = 90.0  # s wall: five Python processes start on two shared cores
STOP_TIMEOUT = 20.0  # s wall: plant, planner and controllers <= 2 s each, the recorder closes


class Output:
    """The lines a process prints, read by a thread (so a full pipe never blocks it)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._read, args=(proc,), daemon=True)
        self._thread.start()

    def _read(self, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, proc: subprocess.Popen, needle: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(needle in line for line in self.lines):
                return True
            if proc.poll() is not None:
                self._thread.join(timeout=2.0)
                return any(needle in line for line in self.lines)
            time.sleep(0.05)
        return False


def mm_arm_up(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "mm_control.cli", "up", *args],
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def test_up_runs_the_graph_and_stops_cleanly_on_sigint(executor, namespace, tmp_path):
    from sensor_msgs.msg import JointState

    from mm_control.analysis import load_run
    from mm_msgs_py import topics
    from mm_msgs_py.messages import stamp_to_ns
    from mm_msgs_py.qos import qos_for

    bag = tmp_path / "bag"
    proc = mm_arm_up("--ns", namespace, "--record", str(bag), "--log-dir", str(tmp_path / "logs"))
    out = Output(proc)
    try:
        assert out.wait_for(proc, "Ctrl-C", STARTUP_TIMEOUT), out.text
        pids = [int(p) for p in re.findall(r"\bpid (\d+)", out.text)]
        assert len(pids) == 6, out.text  # (plant, planner, 2 controllers, recorder, mm_viz)
        assert f"namespace {namespace}" in out.text

        import rclpy

        node = rclpy.create_node("bringup_observer", namespace=namespace)
        executor.add_node(node)
        feedback: list[int] = []
        truth: list[int] = []
        for topic, into in ((topics.MOTOR_FEEDBACK, feedback), (topics.GROUND_TRUTH, truth)):
            node.create_subscription(
                JointState,
                topic,
                lambda msg, into=into: into.append(stamp_to_ns(msg.header.stamp)),
                qos_for(topic),
            )
        assert spin_until(executor, lambda: len(feedback) >= 200 and len(truth) >= 200, 60.0), (
            f"feedback {len(feedback)}, ground truth {len(truth)} messages\n{out.text}"
        )
        assert truth[-1] > truth[0] and all(b > a for a, b in itertools.pairwise(truth)), (
            "ground-truth stamps advance"
        )
        assert proc.poll() is None, out.text

        start = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=STOP_TIMEOUT)
        took = time.monotonic() - start
        assert code == 0, out.text
        assert took < 15.0, f"stopped in {took:.1f} s\n{out.text}"
        order = [m.group(1) for m in re.finditer(r"stopped (\w+) \(pid", out.text)]
        assert order[0] == "mm_plant" and order[-1] == "mm_recorder", order
        assert [p for p in pids if Path(f"/proc/{p}").exists()] == [], "no child is left"

        run = load_run(bag)
        assert run.message_counts.get(topics.MOTOR_FEEDBACK, 0) > 0
        assert len(run.feedback) > 0 and len(run.truth) > 0
        assert run.message_counts.get(topics.SCENE, 0) > 0, "mm_viz's scene is in the bag"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_up_with_a_bad_parameter_stops_and_names_it(namespace, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/mm_plant:\n  ros__parameters:\n    payload_mass: 99\n")
    proc = mm_arm_up("--ns", namespace, "--params-file", str(bad), "--log-dir", str(tmp_path))
    try:
        text, _ = proc.communicate(timeout=STARTUP_TIMEOUT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode not in (0, None), text
    assert "mm_plant" in text and "exited with code 2" in text, text
    assert "payload_mass" in text and "99" in text, text
    pids = [int(p) for p in re.findall(r"\(pid (\d+)\)", text)]
    assert pids and [p for p in pids if Path(f"/proc/{p}").exists()] == []
