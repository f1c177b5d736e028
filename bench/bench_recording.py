"""Recording benchmark: what the recorder costs a lockstep run, and what analysis costs.

    python bench/bench_recording.py [--seconds 6] [--repeats 2]

In one run, alternating (so machine noise hits both alike): the full lockstep graph (plant +
planner + 2 controllers, either executor, default controller, pick-and-place start) without
and with ``mm_recorder`` in the same executor. Prints wall times, the overhead ratio (target:
recording adds at most 30 %), the recorder's throughput (messages written per wall second with
the full graph running), the bag writer's own cost (``BagWriter``, the recorded bag's messages
written again in the recorder's batches, ROS-free: CPU per message; in a lockstep graph it runs
in a writer process of its own, on the other core) and the analysis time per million messages
of the recorded bag (``mm_control.analysis.load_run`` + ``analyze``).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))

import rclpy
from rclpy.parameter import Parameter

from mm_control import analysis
from mm_control.bags.recorder_node import RecorderNode
from mm_control.bags.writer import BagWriter
from mm_control.runs.graph import LockstepGraph
from mm_control.runs.scenarios import pick_and_place


def run(seconds: float, bag: Path | None, tag: str, executor: str) -> tuple[float, int]:
    scenario = pick_and_place()
    scenario = type(scenario)(**{**scenario.__dict__, "duration": seconds})
    ns = f"/bench_rec_{tag}"
    extra = []
    if bag is not None:
        recorder = [Parameter("output", value=str(bag)), Parameter("use_sim_time", value=True)]
        # built by the graph, so it is on the graph's intra-process bus
        extra.append(lambda: RecorderNode(namespace=ns, parameter_overrides=recorder))
    graph = LockstepGraph(scenario, namespace=ns, extra_nodes=extra, executor=executor)
    try:
        graph.run()
    finally:
        graph.shutdown()
    written = graph.nodes[-1].bag.message_count if extra else 0
    return graph.lockstep_wall_time, written


def writer_cost(bag: Path, out: Path, batch: int = 80) -> tuple[float, float, float]:
    """``BagWriter`` writing ``bag``'s messages again (in log-time order, ``batch`` at a time:
    a 10 ms poll of the 1 kHz graph): CPU seconds per message (the whole process, its file
    thread too), and the median CPU time of the caller's thread for a batch that closes a
    chunk and for one that does not."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = {c.topic: c.msgtype for c in reader.connections}
        messages = [(t, c.topic, bytes(d)) for c, t, d in reader.messages()]
    writer = BagWriter(out)
    for topic, msgtype in conns.items():
        writer.add_topic(topic, msgtype)
    closing: list[float] = []
    other: list[float] = []
    t0 = time.process_time()  # (the topics' definitions generated: not per message)
    for i in range(0, len(messages), batch):
        chunks, b0 = writer.chunks_written, time.thread_time()
        writer.write_many(messages[i : i + batch])
        (closing if writer.chunks_written != chunks else other).append(time.thread_time() - b0)
    writer.close()
    per_message = (time.process_time() - t0) / len(messages)
    return per_message, statistics.median(closing or [math.nan]), statistics.median(other)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=6.0, help="plant time per run [s]")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--executor", default="events", choices=("events", "single"))
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="mm_bench_rec_"))
    plain, recorded, written, bags = [], [], 0, []
    rclpy.init()
    try:
        for i in range(args.repeats):
            plain.append(run(args.seconds, None, f"p{i}", args.executor)[0])
            bag = tmp / f"bag{i}"
            wall, written = run(args.seconds, bag, f"r{i}", args.executor)
            recorded.append(wall)
            bags.append(bag)
    finally:
        rclpy.try_shutdown()
    per_message, closing, other = min(writer_cost(bags[-1], tmp / f"again{i}") for i in range(3))
    t0 = time.perf_counter()
    run_data = analysis.load_run(bags[-1])
    analysis.analyze(run_data)
    t_analysis = time.perf_counter() - t0
    best_plain, best_rec = min(plain), min(recorded)
    overhead = best_rec / best_plain - 1.0
    print(
        f"lockstep graph, {args.seconds:g} s of pick-and-place, {args.executor} executor, best of "
        f"{args.repeats}"
    )
    print(f"  without recorder  {best_plain:7.3f} s wall  ({args.seconds / best_plain:5.2f}x RT)")
    print(f"  with recorder     {best_rec:7.3f} s wall  ({args.seconds / best_rec:5.2f}x RT)")
    print(
        f"  overhead          {overhead * 100:7.1f} %   target <= 30 %: "
        f"{'ok' if overhead <= 0.30 else 'MISS'}"
    )
    print(
        f"  recorder          {written} messages, {written / best_rec:8.0f} msg/s written "
        "with the full graph running"
    )
    print(
        f"  bag writer alone  {per_message * 1e6:7.2f} us CPU a message = "
        f"{1 / per_message:8.0f} msg/s of one core; a batch of 80 {other * 1e3:.2f} ms, "
        f"one that closes a chunk {closing * 1e3:.2f} ms (median, CPU)"
    )
    print(
        f"  analysis          {t_analysis:7.3f} s for {written} messages = "
        f"{t_analysis / written * 1e6:6.2f} s per million messages"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
