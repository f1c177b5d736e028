"""Full-graph benchmark: plant + planner + 2 controllers in one process, lockstep at 1 kHz.

    python bench/bench_graph.py [--seconds 3]

Prints simulated seconds per wall second with the SingleThreadedExecutor and the
EventsExecutor side by side, the bare ping-pong floor of each executor in the same run (one
JointState and two Float64 per tick, no physics), and the scenario's metrics for each run
(they must agree: the executor changes speed, not results). Target: >= 5x real time with the
faster executor.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))

import rclpy
from bench_plant import ping_pong_tick_seconds

from mm_control.runs.graph import LockstepGraph
from mm_control.runs.scenarios import chapter5_move


def run(executor: str, seconds: float) -> tuple[float, float, float]:
    graph = LockstepGraph(
        chapter5_move(seconds, hold=0.0), namespace=f"/bench_{executor}", executor=executor
    )
    try:
        result = graph.run()
    finally:
        graph.shutdown()
    return seconds / graph.wall_time, result.max_abs_error(0, seconds), float(result.m_hat[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="plant time per run [s]")
    args = ap.parse_args()
    rclpy.init()
    try:
        rows = []
        for executor in ("single", "events"):
            floor = ping_pong_tick_seconds(2000, executor)
            rtf, err, m_hat = run(executor, args.seconds)
            rows.append((executor, rtf, 1e-3 / floor, err, m_hat))
    finally:
        rclpy.try_shutdown()
    print(f"full lockstep graph, {args.seconds:g} s chapter-5 move (default controller), 1 kHz")
    print(
        f"{'executor':10s} {'graph x RT':>11s} {'floor x RT':>11s} {'graph/floor':>12s} "
        f"{'max err [deg]':>14s} {'m_hat [kg]':>11s}"
    )
    for executor, rtf, floor_rtf, err, m_hat in rows:
        print(
            f"{executor:10s} {rtf:11.2f} {floor_rtf:11.2f} {rtf / floor_rtf:12.2f} "
            f"{math.degrees(err):14.4f} {m_hat:11.4f}"
        )
    best = max(r[1] for r in rows)
    print(f"fastest: {best:.2f}x real time; target >= 5x: {'ok' if best >= 5 else 'MISS'}")
    print(f"events / single speed-up: {rows[1][1] / rows[0][1]:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
