"""Sweep benchmark: the ROS-free closed loop's speed, where its period goes, and the sweep's
throughput on a process pool.

    python bench/bench_sweep.py [--cases 100] [--jobs N] [--repeats 5]

Prints, in one run:
  1. the single-case real-time factor of the ROS-free closed loop (``scenario_run.run_spec``,
     what each sweep worker runs) for the default scenarios (config/scenarios/
     default_controller.yaml, 4 s, and pick_and_place.yaml, 12 s): best of ``--repeats``,
     with PASS/MISS against 50x, next to a pure-Python baseline measured in the same run
     (bench_plant's pendulum) so a slow figure can be told from a loaded machine;
  2. where a period goes: the same loop with each part timed (plant step + sample, the
     ground-truth sample the loop records, the shared measurement, the micro and macro laws,
     the rest);
  3. a sweep of ``--cases`` sampled 5 s cases (payload, move time, noise seed) on the process
     backend with all cores: cases/s, simulated seconds per wall second, the time for 1000
     cases (measured when --cases 1000, else extrapolated: said which) against the 2 min
     target, and the ratio of the throughput to the single-case real-time factor of this run
     (about the number of cores when the pool scales); the parent's peak RSS after half and
     after all the cases (rows are streamed to disk: it stays flat).
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from mm_control.laws.measurement import MeasurementProcessor
from mm_control.runs.scenario_file import config_dir, load_scenario
from mm_control.runs.scenario_run import build_spec, run_built
from mm_control.sweeps.backends import ProcessBackend, default_jobs
from mm_control.sweeps.engine import run_sweep
from mm_control.sweeps.sweep_file import load_sweep

RT_TARGET = 50.0  # x real time, one case
SWEEP_TARGET = 120.0  # s for 1000 cases of 5 s
SCENARIOS = ("default_controller", "pick_and_place")
SWEEP = """\
name: bench_{n}
scenario: {scenario}
duration: 5.0
samples: {n}
seed: 1
random:
  payload: {{uniform: [0.35, 2.0]}}
  move_time: {{uniform: [0.75, 3.0]}}
  seed: {{integers: [0, 999]}}
"""


def _pendulum(x: float) -> float:
    """bench_plant's pure-Python baseline: four Euler steps of a pendulum."""
    v = 0.0
    for _ in range(4):
        a = -9.81 * math.sin(x) - 0.1 * v
        x, v = x + 1e-3 * v, v + 1e-3 * a
    return x


def baseline_us(n: int = 20000) -> float:
    best = math.inf
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(n // 5):
            _pendulum(0.3)
        best = min(best, (time.perf_counter() - start) / (n // 5))
    return best * 1e6


def single_case(name: str, repeats: int) -> tuple[float, float]:
    """(best, median) real-time factor of the ROS-free loop on a scenario file."""
    spec = load_scenario(config_dir() / "scenarios" / f"{name}.yaml")
    factors = []
    for _ in range(repeats):
        setup = build_spec(spec)
        start = time.perf_counter()
        run_built(spec, setup)
        factors.append(spec.scenario.duration / (time.perf_counter() - start))
    factors.sort()
    return factors[-1], factors[len(factors) // 2]


def period_split(name: str) -> dict[str, float]:
    """us per period of each part of the loop (the loop of run_closed_loop, timed by part)."""
    spec = load_scenario(config_dir() / "scenarios" / f"{name}.yaml")
    s = build_spec(spec)
    plant, micro, macro = s.plant, s.pair.micro, s.pair.macro
    micro.set_plan(s.hold)
    processor = MeasurementProcessor(s.controllers.config.measurement, s.controllers.transmission)
    dt, n = plant.period, round(spec.scenario.duration / plant.period)
    goals = list(s.goals)
    plan = s.hold
    clock = time.perf_counter
    parts = dict.fromkeys(("plant", "ground truth", "measurement", "micro law", "macro law"), 0.0)
    from mm_control.laws.planner import replan

    start = clock()
    for _ in range(n):
        t = plant.time
        if goals and goals[0][0] <= t + 1e-9:
            plan = replan(plan, t, goals.pop(0)[1])
            micro.set_plan(plan)
        a = clock()
        plant.truth_sample  # noqa: B018 - what the loop records
        b = clock()
        m = processor.update(t, dt, plant.feedback)
        c = clock()
        macro.set_mass_estimate(micro.mass_estimate)
        v_m = micro.update(t, dt, m)
        d = clock()
        v_M = macro.update(t, dt, m)
        e = clock()
        plant.step(v_m, v_M)
        f = clock()
        parts["ground truth"] += b - a
        parts["measurement"] += c - b
        parts["micro law"] += d - c
        parts["macro law"] += e - d
        parts["plant"] += f - e
    total = clock() - start
    out = {k: v / n * 1e6 for k, v in parts.items()}
    out["total"] = total / n * 1e6
    return out


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def sweep_throughput(cases: int, jobs: int) -> dict[str, float]:
    scenario = config_dir() / "scenarios" / "default_controller.yaml"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(SWEEP.format(n=cases, scenario=scenario))
        sweep = load_sweep(path)
        backend = ProcessBackend(jobs, preload=("mm_control.sweeps.worker",))
        start = time.perf_counter()  # (the wall includes checking every case and the pools)
        half = run_sweep(
            sweep, Path(tmp) / "out", backend, limit=cases // 2, progress=False, plots=False
        )
        rss_half = peak_rss_mb()
        rest = run_sweep(
            sweep, Path(tmp) / "out", backend, resume=True, progress=False, plots=False
        )
        rss_end = peak_rss_mb()
        wall = time.perf_counter() - start
    sim = half.sim_s + rest.sim_s
    return {
        "cases": half.ran + rest.ran,
        "wall": wall,
        "sim": sim,
        "rss_half": rss_half,
        "rss_end": rss_end,
        "workers": backend.workers,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description="mm_arm sweep benchmark")
    ap.add_argument("--cases", type=int, default=100, help="cases of 5 s in the sweep part")
    ap.add_argument("--jobs", type=int, default=None, help="workers (default: all cores)")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    jobs = args.jobs or default_jobs()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    # OpenBLAS's thread pool (scipy's expm of the plant's step matrices, once per case and
    # payload) costs ~4 ms a call instead of 0.1 ms on a busy 2-core machine: say which
    blas = os.environ.get("OPENBLAS_NUM_THREADS", "unset (all cores)")
    print(f"OPENBLAS_NUM_THREADS {blas}")
    base = baseline_us()
    print(f"baseline: pure-Python pendulum {base:.2f} us (bench_plant's; ~0.7 us when quiet)")
    print(f"== 1. the ROS-free closed loop, one case (best / median of {args.repeats}) ==")
    rtf = {}
    for name in SCENARIOS:
        best, median = single_case(name, args.repeats)
        rtf[name] = best
        verdict = "PASS" if best >= RT_TARGET else "MISS"
        print(
            f"{name:20s} {best:6.1f}x real time (median {median:5.1f}x) = "
            f"{1e3 / best:6.1f} us per 1 ms period  {verdict} (target >= {RT_TARGET:g}x)"
        )
    print("== 2. where a period goes (default_controller, us per period) ==")
    split = period_split("default_controller")
    total = split.pop("total")
    for part, us in split.items():
        print(f"{part:14s} {us:6.2f} us  {100 * us / total:5.1f} %  = {us / base:5.1f} pendulums")
    rest = total - sum(split.values())
    print(f"{'loop, timers':14s} {rest:6.2f} us  {100 * rest / total:5.1f} %")
    laws = split["measurement"] + split["micro law"] + split["macro law"]
    print(f"{'total':14s} {total:6.2f} us; the laws {100 * laws / total:.0f} % of it")
    print(f"== 3. sweep: {args.cases} sampled cases of 5 s, process backend, {jobs} workers ==")
    r = sweep_throughput(args.cases, jobs)
    per_s = r["cases"] / r["wall"]
    throughput = r["sim"] / r["wall"]
    t1000 = 1000 / per_s
    how = "measured" if r["cases"] >= 1000 else f"extrapolated from {r['cases']} cases"
    verdict = "PASS" if t1000 <= SWEEP_TARGET else "MISS"
    single = rtf["default_controller"]
    print(
        f"{r['cases']} cases in {r['wall']:.1f} s: {per_s:.2f} cases/s, "
        f"{throughput:.1f} s simulated per wall second ({r['workers']} workers)"
    )
    print(f"1000 cases of 5 s: {t1000:.0f} s ({how})  {verdict} (target <= {SWEEP_TARGET:g} s)")
    print(
        f"throughput / single-case real-time factor of this run: {throughput / single:.2f} "
        f"(ideal: {r['workers']} workers)"
    )
    print(
        f"parent peak RSS: {r['rss_half']:.0f} MB after {r['cases'] // 2} cases, "
        f"{r['rss_end']:.0f} MB after {r['cases']}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
