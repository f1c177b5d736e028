"""The bag writer process (``SinkProcess``) writes the bag the recorder's own process writes,
byte for byte; it keeps what it received when the recorder's process dies; its failures are
clear errors in the recorder."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from bag_helpers import check_bag_metadata
from rclpy.qos import QoSProfile
from rosbags.highlevel import AnyReader

from mm_control.bags.repair import repair_bag
from mm_control.bags.sink import BagSink
from mm_control.bags.sink_process import BagWriterProcessError, SinkProcess
from mm_control.bags.writer import qos_from_rclpy
from mm_msgs_py import topics
from mm_msgs_py.cdr import clock_cdr, float64_cdr

ROOT = Path(__file__).resolve().parents[1]
RELIABLE = qos_from_rclpy(QoSProfile(depth=10))
FLOAT64 = "std_msgs/msg/Float64"
RECORDED = ("/a/micro", "/a/macro", "/a/estimate")
MS = 1_000_000


def _batches(use_sim_time: bool, seed: int = 3) -> list[list[tuple[int, str | None, bytes]]]:
    """400 samples of a 1 kHz graph in batches of 1-12 samples: a /clock (heard only, label
    None; or recorded) then the topics in a shuffled order, as executors deliver them."""
    rng = random.Random(seed)
    batches, batch = [], []
    wall = 1_700_000_000_000_000_000
    for k in range(400):
        wall += rng.randrange(0, 2 * MS)
        batch.append((wall, None if k % 7 else topics.CLOCK, clock_cdr(k * MS)))
        for topic in rng.sample(RECORDED, len(RECORDED)):
            wall += rng.randrange(-50_000, 400_000)  # (a reception time may go back)
            batch.append((wall, topic, float64_cdr(rng.uniform(-9.0, 9.0))))
        if rng.random() < 0.2:
            batches.append(batch)
            batch = []
    return [*batches, batch]


def _record(sink: BagSink | SinkProcess, use_sim_time: bool, one_by_one: bool) -> dict:
    sink.declare(topics.CLOCK, "rosgraph_msgs/msg/Clock", [RELIABLE])
    sink.declare(RECORDED[0], FLOAT64, [RELIABLE], add_now=True)
    for topic in RECORDED[1:]:
        sink.declare(topic, FLOAT64)  # (no QoS seen yet)
    sink.declare(RECORDED[2], FLOAT64, [RELIABLE])
    sink.declare("/a/silent", FLOAT64, [RELIABLE])  # never a message: in the bag, empty
    for batch in _batches(use_sim_time):
        if one_by_one:
            for received_ns, topic, data in batch:
                if topic is not None:
                    sink.write_now(topic, received_ns, data)
        else:
            sink.take(batch)
    return sink.close()


@pytest.mark.parametrize("use_sim_time", [True, False], ids=["sim_time", "wall_clock"])
def test_the_writer_process_writes_the_bytes_the_recorders_process_writes(tmp_path, use_sim_time):
    # chunks by size only: a chunk_period flush would cut where the wall clock says
    size_only = {"chunk_bytes": 4096, "chunk_period": 1e9}
    here = BagSink(tmp_path / "here" / "bag", use_sim_time=use_sim_time, **size_only)
    counts_here = _record(here, use_sim_time, one_by_one=False)
    there = SinkProcess(tmp_path / "there" / "bag", use_sim_time=use_sim_time, **size_only)
    counts_there = _record(there, use_sim_time, one_by_one=False)

    assert counts_there == counts_here
    assert counts_here["messages"] == 3 * 400 + 400 // 7 + 1  # (every 7th /clock recorded)
    assert counts_here["chunks"] > 1
    check_bag_metadata(tmp_path / "here" / "bag")
    assert there.message_count == counts_here["messages"]  # (after close: the final counts)
    for name in ("bag.mcap", "metadata.yaml"):
        assert (tmp_path / "there" / "bag" / name).read_bytes() == (
            tmp_path / "here" / "bag" / name
        ).read_bytes(), name
    with AnyReader([tmp_path / "there" / "bag"]) as reader:
        assert {c.topic for c in reader.connections} == {*RECORDED, topics.CLOCK, "/a/silent"}
        messages = [(c.topic, t, d) for c, t, d in reader.messages()]
    log_times = [t for _, t, _ in messages]
    assert log_times == sorted(log_times)
    if use_sim_time:  # log time = the last /clock before the message
        assert log_times[-1] == 399 * MS
    else:  # the recorder's own process writes each message as it comes: the same messages
        one_by_one = BagSink(tmp_path / "one" / "bag", use_sim_time=False, **size_only)
        assert _record(one_by_one, False, one_by_one=True) == counts_here
        with AnyReader([tmp_path / "one" / "bag"]) as reader:
            assert [(c.topic, t, d) for c, t, d in reader.messages()] == messages


def test_when_the_recorders_process_is_killed_the_writer_process_keeps_what_it_received(
    tmp_path,
):
    bag = tmp_path / "bag"
    script = textwrap.dedent(
        f"""
        import sys
        from mm_control.bags.sink_process import SinkProcess
        from mm_msgs_py.cdr import float64_cdr
        sink = SinkProcess({str(bag)!r}, use_sim_time=False, chunk_period=60.0)
        sink.declare("/a/micro", "std_msgs/msg/Float64", add_now=True)
        for k in range(1000):
            sink.take([(k * 1000, "/a/micro", float64_cdr(k))])
        assert sink.message_count == 1000  # (a round trip: all of it reached the writer)
        print("ready", flush=True)
        sys.stdin.read()
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
        text=True,
    )
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "ready\n", proc.stderr
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 20.0
    while not (bag / "metadata.yaml").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert repair_bag(bag).was_complete, "the writer closed the bag: nothing to repair"
    with AnyReader([bag]) as reader:
        values = [reader.deserialize(d, c.msgtype).data for c, _, d in reader.messages()]
    assert values == [float(k) for k in range(1000)]


def test_a_failure_in_the_writer_process_is_a_clear_error_and_keeps_what_came_before(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(BagWriterProcessError, match=r"failed: .*Error"):
        SinkProcess(blocker / "bag", use_sim_time=False)

    sink = SinkProcess(tmp_path / "bag", use_sim_time=False)
    sink.declare("/a/micro", FLOAT64, add_now=True)
    sink.take([(1000, "/a/micro", float64_cdr(1.0))])
    sink.take([(2000, "/a/undeclared", float64_cdr(2.0))])  # (returns: the pipe is one way)
    with pytest.raises(BagWriterProcessError, match="failed: KeyError: '/a/undeclared'"):
        for _ in range(200):  # (the next call after the writer answered raises)
            sink.stats()
            time.sleep(0.01)
    with pytest.raises(BagWriterProcessError):
        sink.close()
    with AnyReader([tmp_path / "bag"]) as reader:
        assert [t for _, t, _ in reader.messages()] == [1000]  # what came before is kept


def test_a_lockstep_graph_records_the_same_bag_with_either_writer(ros, namespace, tmp_path):
    from rclpy.parameter import Parameter

    from mm_control.bags.recorder_node import RecorderNode
    from mm_control.runs.graph import run_graph
    from mm_control.runs.scenarios import chapter5_move

    scenario = chapter5_move(0.6, hold=0.1)
    recorders = []
    for writer in ("own_process", "this_process", "auto"):
        params = [
            Parameter("output", value=str(tmp_path / writer / "run")),
            Parameter("use_sim_time", value=True),
            Parameter("writer", value=writer),
            Parameter("chunk_period", value=1000.0),  # (chunks by size only: not wall time)
        ]

        def recorder(params: list = params) -> RecorderNode:
            node = RecorderNode(namespace=namespace, parameter_overrides=params)
            recorders.append(node)
            return node

        run_graph(scenario, namespace=namespace, extra_nodes=[recorder])
    assert [r.writer for r in recorders] == ["own_process", "this_process", "own_process"]
    files = [(tmp_path / w / "run" / "run.mcap").read_bytes() for w in ("own_process", "auto")]
    assert files[0] == files[1] == (tmp_path / "this_process" / "run" / "run.mcap").read_bytes()
    with AnyReader([tmp_path / "own_process" / "run"]) as reader:
        feedback = [c for c in reader.connections if c.topic.endswith(topics.MOTOR_FEEDBACK)]
        assert sum(1 for _ in reader.messages(connections=feedback)) >= 700  # 1 kHz, 0.7 s


def test_a_recorder_alone_writes_its_bag_itself_and_refuses_an_unknown_writer(
    ros, namespace, tmp_path
):
    from rclpy.parameter import Parameter

    from mm_control.bags.recorder_node import RecorderNode
    from mm_msgs_py.validation import ParameterError

    alone = RecorderNode(
        namespace=namespace, parameter_overrides=[Parameter("output", value=str(tmp_path / "a"))]
    )
    try:
        assert alone.writer == "this_process" and isinstance(alone.bag, BagSink)
    finally:
        alone.destroy_node()
    with pytest.raises(ParameterError, match="writer = 'thread' must be one of auto"):
        RecorderNode(
            namespace=namespace,
            parameter_overrides=[
                Parameter("output", value=str(tmp_path / "b")),
                Parameter("writer", value="thread"),
            ],
        )
    assert not (tmp_path / "b").exists(), "nothing is created for a refused configuration"


if os.name != "posix":  # (SIGKILL, pipes)
    pytestmark = pytest.mark.skip("POSIX only")
