"""Analysis benchmark: write a synthetic bag of a long run and time its analysis.

    python bench/bench_analysis.py BAG [--cycles N] [--plots DIR]

The bag (``mm_control.bags.synth``: the in-memory closed loop written as the recorder would,
no ROS) holds N pick-and-place cycles of 11 s; prints the time of ``load_run`` and ``analyze``
per million messages, and of ``make_plots`` with --plots.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from mm_control import analysis
from mm_control.bags.synth import repeated_pick_and_place, write_run_bag


def main(argv: list[str] | None = None) -> int:
    """Write a synthetic bag and time its analysis (analysis time per million messages)."""
    ap = argparse.ArgumentParser(prog="bench/bench_analysis.py", description=main.__doc__)
    ap.add_argument("bag", help="bag directory to write (must not exist)")
    ap.add_argument("--cycles", type=int, default=1, help="pick-and-place cycles (11 s each)")
    ap.add_argument("--plots", metavar="DIR", help="also time make_plots into DIR")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    write_run_bag(args.bag, repeated_pick_and_place(args.cycles))
    t1 = time.perf_counter()
    run = analysis.load_run(args.bag)
    t2 = time.perf_counter()
    analysis.analyze(run)
    t3 = time.perf_counter()
    n = sum(run.message_counts.values())
    per_m = 1e6 / n
    print(
        f"wrote {n} messages ({len(run.truth)} samples) in {t1 - t0:.2f} s; load_run "
        f"{t2 - t1:.2f} s, analyze {t3 - t2:.2f} s: {(t3 - t1) * per_m:.2f} s per million "
        f"messages (load {(t2 - t1) * per_m:.2f} s, analyze {(t3 - t2) * per_m:.2f} s)"
    )
    if args.plots:
        from mm_control.analysis.plots import make_plots

        t4 = time.perf_counter()
        paths = make_plots(run, args.plots)
        print(f"make_plots: {len(paths)} figures in {time.perf_counter() - t4:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
