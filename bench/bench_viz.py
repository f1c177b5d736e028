"""What ``mm_viz`` costs the lockstep graph: its real-time factor with and without the scene.

    python bench/bench_viz.py [--seconds 3] [--rounds 3]

Runs ``LockstepGraph`` (plant + planner + 2 controllers, EventsExecutor, the chapter-5 move of
``--seconds`` s of plant time) in four set-ups, alternated ``--rounds`` times so a load change
on the shared machine hits all of them alike: alone; with ``mm_viz`` (30 Hz of plant time: its
scene built and encoded, no reader); with the recorder (writing a bag to a temp dir); with the
recorder and ``mm_viz`` (what ``mm_arm run`` runs). Prints every run's x real time (plant
seconds per wall second from sample 0 to the end; and per CPU second of the thread that runs
the graph, which a loaded machine's preemption does not inflate) and, per pair, the best of
each and their ratio; the target: with ``mm_viz`` >= 0.95x without (within 5 %), both pairs.
The scene instants published and the bag's message count are printed as a check that it ran.
Not a timed test: the machine is shared; the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))

TARGET_RATIO = 0.95  # with mm_viz / without
SETUPS = ("graph", "graph+viz", "graph+rec", "graph+rec+viz")


def run(setup: str, seconds: float, tmp: Path, index: int) -> dict[str, float]:
    """One LockstepGraph run in ``setup``; its x real time and what the extras did."""
    from rclpy.parameter import Parameter

    from mm_control.runs.graph import LockstepGraph
    from mm_control.runs.scenarios import chapter5_move
    from mm_sim.node.viz_node import VizNode

    ns = f"/bench_viz_{index}"
    sim_time = [Parameter("use_sim_time", value=True)]
    extra: list = []
    viz: list[VizNode] = []
    if "viz" in setup:

        def make_viz() -> VizNode:
            viz.append(VizNode(namespace=ns))
            return viz[0]

        extra.append(make_viz)
    if "rec" in setup:
        from mm_control.bags.recorder_node import RecorderNode

        bag = [Parameter("output", value=str(tmp / f"bag{index}")), *sim_time]
        extra.append(lambda: RecorderNode(namespace=ns, parameter_overrides=bag))
    graph = LockstepGraph(
        chapter5_move(seconds, hold=0.0), namespace=ns, executor="events", extra_nodes=extra
    )
    cpu0 = time.thread_time()
    try:
        graph.run()
        cpu = time.thread_time() - cpu0
    finally:
        graph.shutdown()
    recorder = [n for n in graph.nodes if hasattr(n, "bag")]
    return {
        "rtf": seconds / graph.lockstep_wall_time,
        "cpu_rtf": seconds / cpu,
        "scenes": float(viz[0].published) if viz else 0.0,
        "written": float(recorder[0].bag.message_count) if recorder else 0.0,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="plant time per run [s]")
    ap.add_argument("--rounds", type=int, default=3, help="runs of each set-up, alternated")
    ap.add_argument("--no-recorder", action="store_true", help="only the two without it")
    args = ap.parse_args()
    import rclpy

    rclpy.init()
    setups = SETUPS if not args.no_recorder else SETUPS[:2]
    best: dict[str, float] = dict.fromkeys(setups, 0.0)
    best_cpu: dict[str, float] = dict.fromkeys(setups, 0.0)
    print(f"load average {os.getloadavg()[0]:.2f}; {args.seconds:g} s of plant time a run")
    with tempfile.TemporaryDirectory(prefix="bench_viz_") as tmp:
        index = 0
        for r in range(args.rounds):
            for setup in setups:
                out = run(setup, args.seconds, Path(tmp), index)
                index += 1
                best[setup] = max(best[setup], out["rtf"])
                best_cpu[setup] = max(best_cpu[setup], out["cpu_rtf"])
                print(
                    f"round {r + 1} {setup:14s} {out['rtf']:6.2f}x real time"
                    f" ({out['cpu_rtf']:6.2f}x of its thread's CPU time)"
                    f"  scenes {out['scenes']:.0f}  bag messages {out['written']:.0f}",
                    flush=True,
                )
    rclpy.try_shutdown()
    print(f"load average {os.getloadavg()[0]:.2f}")
    ok = True
    for base in ("graph", "graph+rec")[: len(setups) // 2]:
        ratio = best[base + "+viz"] / best[base]
        cpu_ratio = best_cpu[base + "+viz"] / best_cpu[base]
        ok &= ratio >= TARGET_RATIO
        print(
            f"{base:10s} best {best[base]:6.2f}x, with mm_viz {best[base + '+viz']:6.2f}x: "
            f"ratio {ratio:.3f} (target >= {TARGET_RATIO}: "
            f"{'ok' if ratio >= TARGET_RATIO else 'MISS'}); of CPU time "
            f"{best_cpu[base]:6.2f}x / {best_cpu[base + '+viz']:6.2f}x: ratio {cpu_ratio:.3f}"
        )
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
