"""``mm_arm sweep SWEEP.yaml [-o OUT] [-j N] [--backend process|ray] [--address ADDR] [--resume]``

Validates the sweep file and every case, runs the cases not yet in OUT (default
results/sweep_<name>_<time>) on the backend, one row per case to OUT/results.csv as each
finishes, with a progress line on stderr; then writes OUT/summary.json and the figures and
prints the counts, the pass fraction per axis value and the worst cases. Exit code 0 when
the sweep ran (failing cases are results, not errors), 2 for a bad sweep file or option,
130 after Ctrl-C (the rows written are kept: ``--resume`` goes on).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mm_control.sweeps.axes import SweepError
from mm_control.sweeps.backends import BACKENDS, make_backend
from mm_control.sweeps.engine import SweepRun, run_sweep
from mm_control.sweeps.sweep_file import load_sweep


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mm_arm sweep",
        description="Run a sweep or Monte Carlo study of a scenario in the ROS-free closed "
        "loop: one CSV row per case, a JSON summary, figures.",
    )
    ap.add_argument("sweep", help="sweep YAML (e.g. config/sweeps/payload_by_move_time.yaml)")
    ap.add_argument("-o", "--output", help="results directory (default results/sweep_NAME_TIME)")
    ap.add_argument("-j", "--jobs", type=int, help="workers (default: all cores)")
    ap.add_argument("--backend", choices=BACKENDS, default="process")
    ap.add_argument("--address", help="ray: an existing cluster's address (default: local)")
    ap.add_argument("--resume", action="store_true", help="skip the cases already in OUT")
    ap.add_argument("--limit", type=int, metavar="N", help="run at most N new cases")
    ap.add_argument("--no-plots", action="store_true", help="no figures")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    return ap


def report(run: SweepRun) -> str:
    s = run.summary
    c = s["counts"]
    lines = [
        f"sweep {s['name']}: {c['cases']} of {s['expected_cases']} cases in "
        f"{run.out_dir / 'results.csv'}"
        + (f" ({run.skipped} from before)" if run.skipped else ""),
        f"  ok {c['ok']}, failed {c['failed']}, diverged {c['diverged']}; passed {c['passed']}"
        + (f" ({100 * s['pass_fraction']:.1f} %)" if s["pass_fraction"] is not None else ""),
        f"  this run: {run.ran} cases in {run.wall_s:.1f} s on {run.workers} worker(s): "
        f"{run.throughput:.1f} s of plant time per wall second",
    ]
    for axis, values in s["pass_fraction_by_axis"].items():
        shown = ", ".join(
            f"{v}: {100 * f['fraction']:.0f} % of {f['cases']}" for v, f in values.items()
        )
        lines.append(f"  passed by {axis}: {shown}")
    worst = s["worst_cases"].get("max_error_deg") or []
    for w in worst[:3]:
        inputs = ", ".join(f"{k}={v}" for k, v in w.items() if k not in ("case_id", "index"))
        lines.append(f"  worst max error: case {w['index']} ({inputs})")
    if s["errors"]:
        msg, n = next(iter(s["errors"].items()))
        lines.append(f"  most common error ({n}x): {msg}")
    if run.figures:
        lines.append(f"  figures: {', '.join(p.name for p in run.figures)}")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        sweep = load_sweep(args.sweep)
        if args.resume and not args.output:
            raise SweepError("--resume needs -o OUT (the results to go on with)")
        if args.limit is not None and args.limit < 0:
            raise SweepError(f"--limit {args.limit}: a number >= 0")
        backend = make_backend(args.backend, args.jobs, args.address)
        stamp = time.strftime("%Y%m%d_%H%M%S")
        out = Path(args.output) if args.output else Path("results") / f"sweep_{sweep.name}_{stamp}"
        print(
            f"sweep {sweep.name}: {sweep.count} cases ({args.backend}); checking them",
            file=sys.stderr,
        )
        run = run_sweep(
            sweep,
            out,
            backend,
            resume=args.resume,
            limit=args.limit,
            progress=not args.quiet,
            plots=not args.no_plots,
        )
    except SweepError as err:
        print(f"mm_arm sweep: {err}", file=sys.stderr)
        return 2
    print(report(run))
    if run.interrupted:
        print(
            f"interrupted: the rows written are kept; go on with --resume -o {run.out_dir}",
            file=sys.stderr,
        )
        return 130
    return 0


__all__ = ["main", "parser", "report"]
