"""Score benchmark: ``mm_arm score`` on the standard suite with two controllers (the default
and the report's chapter-5 one), against the 2 min target.

    python bench/bench_score.py [--suite standard] [--jobs N]

Prints the wall time of the whole score (suite loaded, every case built and run, the table
and figures written), the cases and plant time run, the plant seconds per wall second, and
the ratio of the wall time to the 120 s target (PASS at or below 1).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from mm_control.runs.scenario_file import config_dir
from mm_control.score.command import score

TARGET_S = 120.0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="standard")
    ap.add_argument("--jobs", type=int, default=None)
    args = ap.parse_args()
    controllers = [
        str(config_dir() / "controllers.yaml"),
        str(config_dir() / "report_chapter5.yaml"),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        done = score(args.suite, controllers, Path(tmp) / "score", args.jobs, progress=False)
        wall = time.perf_counter() - t0
    t = done["timing"]
    ratio = wall / TARGET_S
    print(
        f"mm_arm score, suite {args.suite}, 2 controllers: {t['cases']} cases, "
        f"{t['sim_s']:.0f} s of plant time on {t['workers']} worker(s)"
    )
    print(
        f"  wall {wall:.1f} s ({t['sim_s'] / wall:.1f} plant s per wall s); "
        f"target {TARGET_S:.0f} s: ratio {ratio:.2f} {'PASS' if ratio <= 1 else 'MISS'}"
    )
    for s in done["scores"]:
        print(
            f"  {s.name}: pass {s.metrics['pass_fraction']:.0%}, "
            f"max error {s.metrics['max_error_deg']:.3f} deg"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
