"""What a worker does with one case: build it, run the ROS-free closed loop, analyse, and
return its row (``run_case(CaseTask) -> dict``: plain values, small to send back).

A case that raises (any ``Exception``: a value the model refuses, a law that fails) is a row
with status ``failed`` and the error; one whose samples go non-finite or whose tracking error
passes ``spec.diverged_deg`` is ``diverged`` (its metrics are kept where they could be
computed). Neither ever passes. ``KeyboardInterrupt`` is not caught: an interrupted case is
no result, so ``--resume`` runs it again.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mm_control.analysis import AnalysisConfig, analyze, run_from_result
from mm_control.runs.closed_loop import ClosedLoopResult
from mm_control.runs.scenario_run import build_spec, run_built
from mm_control.sweeps.cases import build_case
from mm_control.sweeps.rows import pass_flags, report_metrics, shape_of
from mm_control.sweeps.sweep_file import Case, PassSpec, SweepSpec

OK, FAILED, DIVERGED = "ok", "failed", "diverged"


@dataclass(frozen=True)
class CaseTask:
    """What a worker needs: the sweep (its base scenario and rules) and the case."""

    sweep: SweepSpec
    case: Case


def divergence(result: ClosedLoopResult, spec: PassSpec) -> str | None:
    """Why the run diverged (None if it did not): non-finite samples, or an error beyond
    ``spec.diverged_deg`` (the link is lost, not tracking badly)."""
    for name in ("phi", "a", "m_hat", "voltages", "currents"):
        values = getattr(result, name)
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad.any(axis=1) if bad.ndim > 1 else bad))
            return f"non-finite {name} from t = {result.t[k]:.3f} s"
    err = np.abs(result.error)
    k = int(np.argmax(err))
    if math.degrees(err[k]) > spec.diverged_deg:
        return (
            f"|phi - phi_d| = {math.degrees(err[k]):.1f} deg at t = {result.t[k]:.3f} s "
            f"(> {spec.diverged_deg:g} deg)"
        )
    return None


def base_row(case: Case) -> dict[str, Any]:
    return {"case_id": case.case_id, "index": case.index, **dict(case.values)}


def failure(message: str) -> dict[str, Any]:
    """The status columns of a case that gave no result (raised, or its worker died)."""
    return {"status": FAILED, "error": message, **pass_flags({}, PassSpec(), ran=False)}


def failed_row(case: Case, message: str) -> dict[str, Any]:
    return {**base_row(case), **failure(message)}


def run_case(task: CaseTask) -> dict[str, Any]:
    """Build, run and analyse one case; its row (see the module docstring)."""
    wall0 = time.perf_counter()
    sweep, case = task.sweep, task.case
    row = base_row(case)
    try:
        built = build_case(sweep, case)
        row.update(built.inputs)
        setup = build_spec(built.spec)
        result = run_built(built.spec, setup)
        row["sim_s"] = float(result.t[-1] - result.t[0])
        why = divergence(result, sweep.passing)
        try:
            config = AnalysisConfig(
                plant=setup.true_params,  # the nut against the true balance point, ratings
                model=setup.controllers.model,  # the estimate's balance point
                tracking_spec_deg=sweep.passing.error_deg,
                settle_band_deg=sweep.passing.settle_band_deg,
            )
            report = analyze(run_from_result(result), config)
            metrics = report_metrics(report, *shape_of(sweep))
        except Exception as err:  # (a diverged run may leave the analysis nothing to measure)
            if why is None:
                raise
            metrics = {}
            why += f"; analysis: {type(err).__name__}: {err}"
        row.update(metrics)
        row.update(pass_flags(metrics, sweep.passing, ran=why is None))
        row["status"], row["error"] = (OK, "") if why is None else (DIVERGED, why)
    except Exception as err:
        row.update(failure(f"{type(err).__name__}: {err}"))
    row["wall_s"] = time.perf_counter() - wall0
    return row


__all__ = [
    "DIVERGED",
    "FAILED",
    "OK",
    "CaseTask",
    "divergence",
    "failed_row",
    "failure",
    "run_case",
]
