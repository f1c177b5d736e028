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


def mm_arm_goal(namespace: str, *points: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mm_control.cli", "goal", *points, "--ns", namespace],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_two_namespaced_lockstep_joints_each_keep_their_own_clock(tmp_path):
    """Two ``mm_arm up --ns`` lockstep graphs at once, each recorded and sent a goal: each
    plant publishes its clock into its namespace and each bag holds only its own joint's clock,
    strictly increasing, every tick its plant sent (no ``/clock`` shared between the two: it
    was, and a bag held both plants' times, jumping back and forth)."""
    from rosbags.highlevel import AnyReader

    from mm_msgs_py.goal_status import GoalStatus
    from mm_msgs_py.node_runtime import published_counts_in

    tag = f"{os.getpid()}"
    joints = {f"/j1_{tag}": None, f"/j2_{tag}": None}
    procs, outs = {}, {}
    try:
        for ns in joints:
            name = ns.strip("/")
            procs[ns] = mm_arm_up(
                "--ns", ns, "--record", str(tmp_path / f"bag_{name}"),
                "--log-dir", str(tmp_path / f"logs_{name}"),
            )  # fmt: skip
            outs[ns] = Output(procs[ns])
        for ns in joints:
            assert outs[ns].wait_for(procs[ns], "Ctrl-C", STARTUP_TIMEOUT), outs[ns].text
        # a goal each (the planner's verdict comes back on goal_status), and a bad one
        for ns in joints:
            sent = mm_arm_goal(ns, "100:1", "80:2")
            assert sent.returncode == 0, sent.stdout + sent.stderr
            assert "accepted: plan from plant t=" in sent.stdout, sent.stdout
        refused = mm_arm_goal(next(iter(joints)), "175:1")
        assert refused.returncode == 1, refused.stdout + refused.stderr
        assert "rejected" in refused.stdout and "link range" in refused.stdout, refused.stdout
        time.sleep(2.0)  # (both run on: lockstep, as fast as their controllers answer)
        for ns in joints:
            assert procs[ns].poll() is None, outs[ns].text
            procs[ns].send_signal(signal.SIGINT)
        for ns in joints:
            assert procs[ns].wait(timeout=STOP_TIMEOUT) == 0, outs[ns].text
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    for ns in joints:
        name = ns.strip("/")
        plant_log = (tmp_path / f"logs_{name}" / "mm_plant.log").read_text()
        sent = published_counts_in(plant_log)
        assert sent is not None and sent.get(f"{ns}/clock", 0) > 100, plant_log[-2000:]
        with AnyReader([tmp_path / f"bag_{name}"]) as reader:
            names = {c.topic for c in reader.connections}
            assert f"{ns}/clock" in names, names
            assert "/clock" not in names and not any(
                n.endswith("/clock") and not n.startswith(ns + "/") for n in names
            ), names  # no other joint's clock, and no global one
            ticks, verdicts = [], []
            for conn, _, raw in reader.messages():
                if conn.topic == f"{ns}/clock":
                    clock = reader.deserialize(raw, conn.msgtype).clock
                    ticks.append(clock.sec * 1_000_000_000 + clock.nanosec)
                elif conn.topic == f"{ns}/goal_status":
                    verdicts.append(reader.deserialize(raw, conn.msgtype))
        assert all(b > a for a, b in itertools.pairwise(ticks)), "strictly increasing"
        steps = {b - a for a, b in itertools.pairwise(ticks)}
        assert len(steps) == 1, f"one tick a control period, none foreign: {steps}"
        period = steps.pop()
        # every tick its plant sent from the bag's first on (sample 0 at plant t = 0 unless
        # the recorder matched a moment late), up to its last
        assert 0 <= ticks[0] <= 100 * period and ticks[0] % period == 0, ticks[0]
        assert ticks[-1] == (sent[f"{ns}/clock"] - 1) * period, (ticks[-1], sent)
        assert len(ticks) == sent[f"{ns}/clock"] - ticks[0] // period
        ok = GoalStatus.from_msg(verdicts[0])  # (as rosbags reads it from the bag)
        assert ok is not None and ok.accepted and ok.goal_id.startswith("mm_arm goal"), ok
        assert ok.sequence == 1 and ok.plan_end - ok.plan_start == pytest.approx(2.0, abs=1e-6)
