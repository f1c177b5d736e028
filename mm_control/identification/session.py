"""One identification, end to end: recordings in, fitted parameters and their checks out.

    identify(runs, options) -> Identification

Builds the problem (segments, shooting windows, the scaled variables), runs the fit on the
sweeps' process pool (``-j``; ``jobs=1``: in this process), then validates the fitted twin
(``validation``) on held-out data when given.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mm_control.bags.measured import MeasuredRun
from mm_control.identification.fit import MAX_NFEV, FitResult, fit_problem
from mm_control.identification.parameters import (
    DEFAULT_FIT,
    PAYLOAD,
    check_names,
    fit_parameters,
    plant_with,
)
from mm_control.identification.problem import Mapper, Problem, inline_map
from mm_control.identification.windows import Segment, segments_of, windows_of
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import PlantParams

DEFAULT_WINDOW = 0.1  # s per shooting window (0.25 s: the fit stalls far from the optimum)
DEFAULT_PAYLOAD = 1.0  # kg: initial payload when the bag has no mass estimate


@dataclass
class IdentifyOptions:
    fit: tuple[str, ...] = DEFAULT_FIT
    fixes: dict[str, float] = field(default_factory=dict)
    initial: PlantParams = field(default_factory=PlantParams)
    initial_payload: float | None = None  # kg; None: the bag's mass estimate, else 1 kg
    segments: list[tuple[float, float]] | None = None
    window: float = DEFAULT_WINDOW
    jobs: int = 1
    backend: str = "process"
    max_nfev: int = MAX_NFEV  # residual evaluations of the full fit
    tr_solver: str = "lsmr"  # scipy's trust-region solver: "lsmr" (sparse) or "exact"


@dataclass
class Identification:
    options: IdentifyOptions
    runs: list[MeasuredRun]
    segments: list[Segment]
    problem: Problem
    fit: FitResult
    fitted: PlantParams  # the initial parameters with the fitted ones
    payloads: list[float]  # per segment group
    timing: dict[str, float] = field(default_factory=dict)


@contextlib.contextmanager
def pool_mapper(jobs: int, backend: str = "process") -> Iterator[tuple[Mapper, int]]:
    """(map function, workers): the sweeps' process pool kept for the whole fit, Ray tasks
    (one round per call), or this process (jobs = 1)."""
    from mm_control.sweeps.backends import Lost, ProcessBackend, make_backend

    if jobs <= 1 and backend == "process":
        yield inline_map, 1
        return
    if backend == "process":
        pool = ProcessBackend(jobs, preload=("mm_control.identification.simulate",)).executor()
        try:
            yield (lambda fn, tasks: list(pool.map(fn, tasks))), jobs
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    engine = make_backend(backend, jobs)

    def ray_map(fn: Any, tasks: list[Any]) -> list[Any]:
        done = dict((id(t), r) for t, r in engine.run(fn, tasks))
        for r in done.values():
            if isinstance(r, Lost):
                raise RuntimeError(f"a twin run was lost: {r.message}")
        return [done[id(t)] for t in tasks]

    yield ray_map, max(engine.workers, 1)


def _initial_payloads(runs: list[MeasuredRun], segments: list[Segment], given: float | None):
    out = []
    for seg in segments:
        m_hat = runs[seg.run].mass_estimate
        if given is not None:
            out.append(given)
        elif m_hat is not None and len(m_hat[seg.k0 : seg.k1]):
            out.append(float(np.median(m_hat[seg.k0 : seg.k1])))
        else:
            out.append(DEFAULT_PAYLOAD)
    return out


def build_problem(runs: list[MeasuredRun], options: IdentifyOptions) -> tuple[Problem, list]:
    for name in options.fixes:
        if name != PAYLOAD:
            check_names([name])  # (a misspelt --fix is an error, not a silent no-op)
    # a held parameter leaves the fit set (--fix micro.viscous_damping=6e-6 with the default)
    names = check_names([n for n in options.fit if n not in options.fixes])
    base = plant_with(options.initial, {k: v for k, v in options.fixes.items() if k != PAYLOAD})
    period = base.control_period
    for run in runs:
        if abs(run.period - period) > 1e-3 * period:
            raise ParameterError(
                f"{run.source}: feedback every {run.period * 1e3:.4g} ms, the model's period "
                f"is {period * 1e3:.4g} ms (--initial with control_period)"
            )
    segments = segments_of(runs, options.segments)
    payloads = _initial_payloads(
        runs, segments, options.fixes.get(PAYLOAD, options.initial_payload)
    )
    windows = windows_of(runs, segments, options.window, base.transmission.counts_per_turn)
    params = fit_parameters(names, base, payloads)
    return Problem(runs, windows, params, base, payloads), segments


def identify(runs: list[MeasuredRun], options: IdentifyOptions) -> Identification:
    """Fit ``options.fit`` to ``runs`` (see the module docstring)."""
    t0, cpu0 = time.perf_counter(), time.process_time()
    problem, segments = build_problem(runs, options)
    with pool_mapper(options.jobs, options.backend) as (mapper, workers):
        t1 = time.perf_counter()
        fit = fit_problem(problem, mapper, workers, options.max_nfev, tr_solver=options.tr_solver)
    fitted, payloads = problem.plant_and_payloads(fit.z)
    timing = {
        "setup_s": t1 - t0,
        **fit.timing,
        "total_s": time.perf_counter() - t0,
        "main_cpu_s": time.process_time() - cpu0,  # this process (with -j 1: the twin's too)
        "workers": options.jobs,
    }
    return Identification(options, runs, segments, problem, fit, fitted, list(payloads), timing)


__all__ = ["Identification", "IdentifyOptions", "build_problem", "identify", "pool_mapper"]
