"""Benchmark: the fit's trust-region solvers side by side on one bag (scipy's least_squares,
"trf" with x_scale="jac": lsmr on the sparse Jacobian, exact on the dense one).

    python bench/bench_fit_methods.py [--scenario mismatch.yaml] [--duration 2.5] [-j 2]
                                      [--solvers lsmr,exact] [--segments A:B,...]

Emulates the scenario on TRUE_PHYSICS (test/identification_helpers.py; by default the case of
test_identify_recovers_the_ten_parameters_within_the_targets), cuts the bag to what a real
arm's holds, identifies it with each solver and prints per solver the Jacobians, residual
runs, CPU seconds (this process plus the workers' twin runs: on a loaded machine CPU, not
wall, is the fair measure), wall seconds and the largest error against the truth, in per cent
and in standard errors. (The figures of the Levenberg-Marquardt the fit used before are in
mm_control/identification/fit.py's docstring.)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

from identification_helpers import TRUE_PHYSICS, as_real_arm_bag, emulate  # noqa: E402

from mm_control.bags.measured import load_measured  # noqa: E402
from mm_control.identification.session import IdentifyOptions, identify  # noqa: E402
from mm_control.identification.windows import parse_span  # noqa: E402

MEASURED = ("motors/feedback", "voltage_command", "payload/mass_estimate")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="mismatch.yaml")
    ap.add_argument("--duration", type=float, default=2.5)
    ap.add_argument("--payloads", default="2.0", help="true payload per segment [kg]")
    ap.add_argument("--segments", default="", help="T0:T1,... (default: the whole bag)")
    ap.add_argument("--solvers", default="lsmr,exact")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    args = ap.parse_args()
    truth = dict(TRUE_PHYSICS)
    for i, m in enumerate(args.payloads.split(",")):
        truth[f"payload_mass[{i}]"] = float(m)
    segments = [parse_span(s) for s in args.segments.split(",") if s] or None
    with tempfile.TemporaryDirectory() as tmp:
        full = emulate(args.scenario, Path(tmp) / "emulated", duration=args.duration)
        run = load_measured(as_real_arm_bag(full, Path(tmp) / "real", MEASURED))
    for solver in args.solvers.split(","):
        options = IdentifyOptions(window=0.1, jobs=args.jobs, segments=segments, tr_solver=solver)
        t0 = time.perf_counter()
        ident = identify([run], options)
        wall = time.perf_counter() - t0
        fit, tm = ident.fit, ident.timing
        cpu = tm["main_cpu_s"] + (tm["twin_cpu_s"] if args.jobs > 1 else 0.0)
        errors = {
            label: (100 * (v / truth[label] - 1), (v - truth[label]) / fit.std[label])
            for label, v in fit.values.items()
            if label in truth
        }
        worst_pct = max(errors.items(), key=lambda kv: abs(kv[1][0]))
        worst_sd = max(errors.items(), key=lambda kv: abs(kv[1][1]))
        print(
            f"{solver:6s}: {tm['jacobians']} Jacobians, {tm['residual_evaluations']} residual "
            f"runs, CPU {cpu:.1f} s (main {tm['main_cpu_s']:.1f} + twin {tm['twin_cpu_s']:.1f})"
            f", wall {wall:.1f} s; residual variance {fit.residual_variance:.4f}, cost "
            f"{fit.cost:.2f}; largest error {worst_pct[0]} {worst_pct[1][0]:+.2f} %, "
            f"{worst_sd[0]} {worst_sd[1][1]:+.1f} std; {fit.status}",
            flush=True,
        )
        for label, (pct, sd) in errors.items():
            print(
                f"    {label:26s} truth {truth[label]:10.4g} fit {fit.values[label]:10.4g} "
                f"std {fit.std[label]:9.2g} {pct:+7.2f} % {sd:+5.1f} sd",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
