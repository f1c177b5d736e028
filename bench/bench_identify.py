"""Benchmark: `mm_arm identify` on a 10 s emulated bag, and where the time goes.

    python bench/bench_identify.py [--scenario identification.yaml] [-j 2] [--window 0.1]

Emulates the designed experiment (config/scenarios/identification.yaml) on an arm whose ten
default fit parameters all differ from the report's (the fit is not told), cuts the bag to
what a real arm's holds, identifies it, and prints per parameter the truth, the fitted value,
its standard error, the error in per cent and in standard errors; then the timing: the cost of
one simulated second of the twin, the fit's twin runs (residuals, Jacobians) and the total,
against the target of 60 s for a 10 s bag on 2 cores; then the round trip: the scenario re-run
through the ROS graph (`mm_arm run`) on the fitted twin, the nominal one and the true physics
with another noise seed, each bag's RMS difference to the recording.
"""

from __future__ import annotations

import argparse
import itertools
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "test"))

import numpy as np  # noqa: E402
from identification_helpers import TRUE_PHYSICS, as_real_arm_bag, emulate  # noqa: E402

from mm_control.bags.measured import load_measured  # noqa: E402
from mm_control.bags.reader import load_run  # noqa: E402
from mm_control.identification.parameters import plant_with  # noqa: E402
from mm_control.identification.session import IdentifyOptions, identify  # noqa: E402
from mm_control.identification.simulate import quiet, simulate_window  # noqa: E402
from mm_control.identification.windows import count_state  # noqa: E402
from mm_sim.model.params import PlantParams  # noqa: E402

TARGET_S = 60.0
GAP = 0.05  # s left out each side of a pick or place


def payload_segments(scenario: str, duration: float) -> tuple[list, list[float]]:
    """The segments between the scenario's payload changes and their true payloads."""
    from mm_control.runs.scenario_file import load_scenario

    sc = load_scenario(ROOT / "config" / "scenarios" / scenario).scenario
    edges, payloads = [0.0], [sc.initial.payload_mass]
    for t, mass in sc.payload_changes:
        if t < duration:
            edges.append(t)
            payloads.append(mass)
    edges.append(duration)
    segments = [
        (a + (GAP if i else 0.0), b - (GAP if i < len(edges) - 2 else 0.0))
        for i, (a, b) in enumerate(itertools.pairwise(edges))
    ]
    return segments, payloads


def twin_cost(run, seconds: float = 2.0) -> float:
    """s of CPU per simulated second of the twin (friction on) on the bag's commands."""
    params = quiet(plant_with(PlantParams(), TRUE_PHYSICS))
    n = round(seconds / run.period)
    cpt = params.transmission.counts_per_turn
    x0 = [v for c in (0, 1) for v in count_state(run.counts[:, c], 0, cpt, run.period)]
    t = time.perf_counter()
    simulate_window(params, 1.0, x0, run.command[:n])
    return (time.perf_counter() - t) / seconds


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="identification.yaml")
    ap.add_argument("-j", "--jobs", type=int, default=2)
    ap.add_argument("--window", type=float, default=0.1)
    ap.add_argument("--duration", type=float, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        full = emulate(args.scenario, Path(tmp) / "emulated", duration=args.duration)
        real = as_real_arm_bag(
            full, Path(tmp) / "real", ("motors/feedback", "voltage_command", "mass_estimate")
        )
        t_emulate = time.perf_counter() - t0
        truth_cols = load_run(full).truth
        peaks = {
            name: float(np.max(np.abs(truth_cols[name])))
            for name in (
                "micro_current",
                "macro_current",
                "micro_voltage_applied",
                "macro_voltage_applied",
                "micro_rate",
                "macro_rate",
            )
        }
        link = np.degrees(truth_cols["link_angle"])
        run = load_measured(real)
        segments, payloads = payload_segments(args.scenario, run.duration)
        cost = twin_cost(run)
        t1 = time.perf_counter()
        ident = identify(
            [run], IdentifyOptions(window=args.window, jobs=args.jobs, segments=segments)
        )
        wall = time.perf_counter() - t1
        rt = round_trip(args.scenario, run, ident, Path(tmp), args.duration)
    fit = ident.fit
    truth = dict(TRUE_PHYSICS)
    for i, m in enumerate(payloads):
        truth[f"payload_mass[{i}]"] = m
    print(f"bag: {args.scenario}, {run.duration:.2f} s, emulated in {t_emulate:.1f} s")
    print(
        "experiment: link "
        f"{link.min():.1f}..{link.max():.1f} deg; peaks: "
        + ", ".join(f"{k} {v:.3g}" for k, v in peaks.items())
    )
    print(f"{'parameter':26s} {'truth':>10s} {'fitted':>10s} {'std':>9s} {'error':>8s} {'sd':>6s}")
    for label, value in fit.values.items():
        true, std = truth.get(label), fit.std[label]
        if true is None:
            print(f"{label:26s} {'?':>10s} {value:10.4g} {std:9.2g}")
            continue
        print(
            f"{label:26s} {true:10.4g} {value:10.4g} {std:9.2g} {100 * (value / true - 1):+7.2f}%"
            f" {(value - true) / std:+6.1f}"
        )
    print(
        f"residual variance {fit.residual_variance:.3f}; RMS counts {fit.rms_counts[0]:.3f} / "
        f"{fit.rms_counts[1]:.3f}; current {fit.rms_current[0] * 1e3:.2f} / "
        f"{fit.rms_current[1] * 1e3:.2f} mA; {fit.status}"
    )
    for w in fit.warnings:
        print(f"warning: {w}")
    tm = ident.timing
    print(f"twin: {cost * 1e3:.1f} ms per simulated second (one core)")
    print(
        f"fit: {tm['jacobians']} Jacobians ({tm['jacobian_runs_s']:.1f} s), "
        f"{tm['residual_evaluations']} residual runs ({tm['residual_runs_s']:.1f} s), initial "
        f"states {tm['initial_states_s']:.1f} s, {len(ident.problem.windows)} windows of "
        f"{args.window} s over {tm['simulated_s_per_evaluation']:.2f} s, -j {args.jobs}"
    )
    print(
        f"identify: {wall:.1f} s for a {run.duration:.1f} s bag (target {TARGET_S:.0f} s for "
        f"10 s: ratio {wall / TARGET_S * 10.0 / max(run.duration, 1e-9):.2f}); load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )
    twin = tm["twin_cpu_s"] if args.jobs > 1 else 0.0
    idle = tm["main_cpu_s"] + twin / args.jobs
    print(
        f"CPU: main process {tm['main_cpu_s']:.1f} s, twin runs in the workers {twin:.1f} s: "
        f"on an idle machine about {idle:.1f} s wall (ratio {idle / TARGET_S:.2f})"
    )
    for name, (d_counts, d_current, d_link) in rt.items():
        print(
            f"round trip ({name}): RMS difference to the recording: counts "
            f"{d_counts[0]:.2f} / {d_counts[1]:.2f}, current "
            f"{d_current[0] * 1e3:.2f} / {d_current[1] * 1e3:.2f} mA, link angle "
            f"{d_link:.4f} deg"
        )
    return 0


def round_trip(scenario: str, run, ident, tmp: Path, duration: float | None) -> dict:
    """The same scenario run through the ROS graph (`mm_arm run`, same seed) on the fitted
    twin (through its params file) and on the nominal one, and on the true physics with
    another seed (the noise's yardstick), compared with the recording sample by sample
    (``mm_control.identification.round_trip``): RMS differences of counts, currents, link
    angle."""
    import yaml

    from mm_control.identification.outputs import write_params_file
    from mm_control.identification.round_trip import (
        TwinCase,
        physics_of_params_file,
        round_trip,
        twin_scenario,
    )

    raw = yaml.safe_load((ROOT / "config" / "scenarios" / scenario).read_text())
    if duration is not None:
        raw["duration"] = duration
        raw["events"] = [e for e in raw.get("events") or [] if e["t"] < duration]
    raw["controller_config"] = str(ROOT / "config" / "controllers.yaml")
    arm = tmp / "arm.yaml"
    arm.write_text(yaml.safe_dump(raw, sort_keys=False))
    truth = {"link.link_length": 0.4, **TRUE_PHYSICS}
    twin_scenario(arm, truth, arm)
    write_params_file(ident, tmp / "fitted_plant.yaml")
    cases = [
        TwinCase("the fitted twin, same seed", physics_of_params_file(tmp / "fitted_plant.yaml")),
        TwinCase("the nominal twin, same seed", {}),
        TwinCase("the true physics, another seed: the noise alone", truth, raw["seed"] + 1),
    ]
    diffs = round_trip(arm, run, cases, tmp / "round_trip")
    return {
        name: (np.array(d.counts), np.array(d.current), d.link_angle_deg)
        for name, d in diffs.items()
    }


if __name__ == "__main__":
    raise SystemExit(main())
