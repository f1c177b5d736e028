"""``mm_stack``: plant, planner, both controllers (and the recorder) as separate nodes in one
process, with their own names, parameters and topics, exactly as when run alone."""

from __future__ import annotations

import itertools
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from mm_control import analysis  # noqa: E402
from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.messages import GroundTruth  # noqa: E402
from mm_msgs_py.node_runtime import published_counts_in  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")
CONFIG = Path(__file__).resolve().parents[1] / "config"
NODES = {"mm_plant", "mm_planner", "mm_tracking_controller", "mm_balancing_controller"}


def stack(namespace: str, *own: str, ros: tuple[str, ...] = ()) -> subprocess.Popen:
    """``mm_stack OWN --ros-args`` in ``namespace`` with the shipped files, then ``ros``."""
    return subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from mm_control.cli import stack_main; sys.exit(stack_main())",
            *own,
            "--ros-args",
            "-r",
            f"__ns:={namespace}",
            "--params-file",
            str(CONFIG / "plant.yaml"),
            "--params-file",
            str(CONFIG / "controllers.yaml"),
            *ros,
        ],
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def published(stderr: str) -> dict[str, int]:
    counts = published_counts_in(stderr)
    assert counts is not None, stderr[-2000:]
    return counts


def test_the_stack_runs_a_lockstep_graph_in_one_process_and_records_it(namespace, tmp_path):
    bag = tmp_path / "bag"
    # -p reaches every node of the process; only the plant declares these
    ros = ("-p", "duration:=1.5", "-p", "initial_link_angle:=1.2")
    proc = stack(namespace, "--record", str(bag), ros=ros)
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    assert "unknown parameter" not in err  # a shared file and -p reach every node: no typo
    counts = published(err)
    ns = namespace.rstrip("/")
    assert counts[f"{ns}/{topics.GROUND_TRUTH}"] == 1501  # samples 0 .. 1500
    # each answered once, the last one too: what the nodes have sent each other when the
    # plant finishes is delivered before the stack ends (the intra-process bus)
    assert counts[f"{ns}/{topics.MICRO_VOLTAGE_COMMAND}"] == 1501
    run = analysis.load_run(bag)
    assert run.message_counts[topics.MOTOR_FEEDBACK] == 1501
    # mm_viz records with it: 30 scene instants a second of plant time (0, 1/30, ... 1.5 s)
    assert 45 <= run.message_counts.get(topics.SCENE, 0) <= 46
    # the plant's own section of config/plant.yaml applied, and the override on top of it
    assert run.truth["link_angle"][0] == pytest.approx(1.2, abs=1e-12)
    report = analysis.analyze(run)
    assert report.tracking.max_abs_error_deg < 0.5  # holding the start angle


def test_in_real_time_the_stack_shows_its_nodes_by_name_and_stops_on_sigint(namespace):
    proc = stack(namespace, ros=("-p", "mode:=realtime"))
    watcher = Node("stack_watcher", namespace=namespace)
    truth: list[GroundTruth] = []
    watcher.create_subscription(
        JointState,
        topics.GROUND_TRUTH,
        lambda m: truth.append(GroundTruth.from_msg(m)),
        qos_for(topics.GROUND_TRUTH),
    )
    ex = SingleThreadedExecutor()
    ex.add_node(watcher)
    try:

        def names() -> set[str]:
            return {n for n, ns in watcher.get_node_names_and_namespaces() if ns == namespace}

        assert spin_until(ex, lambda: names() >= NODES, 30.0), names()
        assert spin_until(ex, lambda: len(truth) > 500, 30.0), "ground truth at the plant's rate"
        # in real time the plant time follows the wall clock: 1 ms apart, stamped on it
        assert abs(truth[-1].stamp_ns * 1e-9 - watcher.get_clock().now().nanoseconds * 1e-9) < 1
        assert math.isfinite(truth[-1].link_angle)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err[-3000:]
        assert published(err)[f"{namespace.rstrip('/')}/{topics.GROUND_TRUTH}"] > 500
    finally:
        end_watch(proc, ex, watcher)


def end_watch(proc: subprocess.Popen, ex: SingleThreadedExecutor, watcher: Node) -> None:
    """Kill the stack if it still runs; take the watcher off its executor and destroy both."""
    if proc.poll() is None:
        proc.kill()
        proc.wait()
    ex.remove_node(watcher)
    watcher.destroy_node()
    ex.shutdown()


def test_in_real_time_the_stack_records_every_sample_it_publishes_in_order(namespace, tmp_path):
    """The recorder on the stack's intra-process bus writes each message as it comes (wall
    clock log times): every published sample is in the bag, per topic in order."""
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    proc = stack(namespace, "--record", str(bag), ros=("-p", "mode:=realtime"))
    watcher = Node("stack_rt_watcher", namespace=namespace)
    seen: list[int] = []
    watcher.create_subscription(
        JointState, topics.MOTOR_FEEDBACK, lambda m: seen.append(1), qos_for(topics.MOTOR_FEEDBACK)
    )
    ex = SingleThreadedExecutor()
    ex.add_node(watcher)
    try:
        assert spin_until(ex, lambda: len(seen) > 1500, 60.0), "feedback at the plant's rate"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        end_watch(proc, ex, watcher)
    assert proc.returncode == 0, err[-3000:]
    counts = published(err)
    ns = namespace.rstrip("/")
    per_sample = [topics.MOTOR_FEEDBACK, topics.GROUND_TRUTH, topics.MICRO_VOLTAGE_COMMAND]
    with AnyReader([bag]) as reader:
        for topic in per_sample:
            name = f"{ns}/{topic}"
            conns = [c for c in reader.connections if c.topic == name]
            log_times = [t for _, t, _ in reader.messages(connections=conns)]
            assert len(log_times) == counts[name] > 1500, name  # none lost
            assert all(b >= a for a, b in itertools.pairwise(log_times)), name


def test_a_namespaced_lockstep_stack_publishes_its_clock_in_its_namespace(namespace):
    """``-r __ns:=NS`` remaps ``/clock`` to ``NS/clock`` too: two namespaced stacks do not
    share one clock (the nodes on sim time would follow both plants)."""
    proc = stack(namespace, ros=("-p", "duration:=0.3"))
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    counts = published(err)
    ns = namespace.rstrip("/")
    # (samples 0 .. 300 of a 0.3 s run at 1 ms, each with its tick)
    assert counts.get(f"{ns}/clock") == counts[f"{ns}/{topics.GROUND_TRUTH}"] == 301, counts
    assert topics.CLOCK not in counts, counts


def test_the_clock_remap_follows_the_namespace_unless_the_user_remaps_it():
    from mm_control.runs.stack import with_namespaced_clock

    ns = ["--ros-args", "-r", "__ns:=/j1", "-p", "mode:=lockstep"]
    assert with_namespaced_clock(ns) == [*ns, "--ros-args", "-r", "/clock:=/j1/clock"]
    own = ["--ros-args", "-r", "__ns:=/j1", "-r", "/clock:=/elsewhere"]
    assert with_namespaced_clock(own) == own
    assert with_namespaced_clock(["--ros-args", "-p", "x:=1"]) == ["--ros-args", "-p", "x:=1"]
    with pytest.raises(ValueError, match="not a ROS namespace"):
        with_namespaced_clock(["--ros-args", "-r", "__ns:=/9bad"])
