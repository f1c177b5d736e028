"""Validation: how well a twin predicts data it was not fitted to.

    prediction_errors(params, payloads, runs, segments, horizon, mapper, workers) -> dict

For each start k on held-out data (every ``horizon`` seconds), the twin's state is estimated
from the ``LEAD_IN`` seconds of counts and currents before k alone (the window's initial state
fitted to those samples, the parameters held: the twin as an observer), and from k on the twin
runs open loop on the recorded commands for ``horizon`` seconds. Reported: the RMS over those
horizons of the count error of each motor [counts], the current error [A] and the link-angle
error [deg] (the micro count error through the gear). The encoder's own quantisation puts a
floor of 1/sqrt(12) = 0.29 counts under any count error.

The payload of held-out data is not known to the twin: it is fitted first on the held-out data
with all physics held (``payload_on``), for the fitted and for the nominal twin alike.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mm_control.bags.measured import MeasuredRun
from mm_control.identification.fit import Evaluator
from mm_control.identification.problem import Mapper, Problem
from mm_control.identification.windows import STATE_FIT_HALF_WIDTH, Segment, Window, count_state
from mm_sim.model.params import PlantParams

HORIZONS = (0.1, 0.5)  # s
LEAD_IN = 0.05  # s of data before each start from which the twin's state is estimated
# the state estimate (residual evaluations, cost tolerance): cheap (a Jacobian is four twin
# runs), so run to convergence rather than to the fit's tolerance
STATE_NFEV = 20
STATE_FTOL = 1e-8


def _windows(runs: list[MeasuredRun], segments: list[Segment], lead: int, n: int, cpt: int):
    out = []
    for seg in segments:
        run = runs[seg.run]
        for k in range(seg.k0 + lead + STATE_FIT_HALF_WIDTH, seg.k1 - n + 1, n):
            b, br = count_state(run.counts[:, 0], k - lead, cpt, run.period)
            th, thr = count_state(run.counts[:, 1], k - lead, cpt, run.period)
            out.append(Window(seg.run, k - lead, lead + n, seg.group, (b, br, th, thr)))
    return out


def prediction_errors(
    params: PlantParams,
    payloads: list[float],
    runs: list[MeasuredRun],
    segments: list[Segment],
    horizon: float,
    mapper: Mapper,
    workers: int,
) -> dict[str, Any]:
    """RMS prediction errors over ``horizon`` seconds (module docstring)."""
    period = params.control_period
    lead, n = round(LEAD_IN / period), round(horizon / period)
    cpt = params.transmission.counts_per_turn
    windows = _windows(runs, segments, lead, n, cpt)
    if not windows:
        return {"horizon_s": horizon, "predictions": 0}
    problem = Problem(runs, windows, [], params, list(payloads), fit_rows=lead)
    ev = Evaluator(problem, mapper, workers)
    ev.solve([], STATE_NFEV, 0, ftol=STATE_FTOL)
    preds = problem.predictions([ev.z_full], mapper, workers)[0]
    err = np.concatenate([(p - m)[lead:] for p, m in zip(preds, problem.measured, strict=True)])
    err = err[np.all(np.isfinite(err), axis=1)]
    rms = np.sqrt(np.mean(err**2, axis=0))
    deg = 360.0 / (cpt * params.transmission.micro_gear_ratio)
    return {
        "horizon_s": horizon,
        "predictions": len(windows),
        "rms_micro_counts": float(rms[0]),
        "rms_macro_counts": float(rms[1]),
        "rms_micro_current_A": float(rms[2]),
        "rms_macro_current_A": float(rms[3]),
        "rms_link_angle_deg": float(rms[0] * deg),
    }


def payload_on(
    params: PlantParams,
    runs: list[MeasuredRun],
    segments: list[Segment],
    initial: list[float],
    mapper: Mapper,
    workers: int,
    window: float,
) -> list[float]:
    """The payload of each segment fitted with the physics of ``params`` held."""
    from mm_control.identification.fit import fit_problem
    from mm_control.identification.parameters import PAYLOAD, fit_parameters
    from mm_control.identification.windows import windows_of

    windows = windows_of(runs, segments, window, params.transmission.counts_per_turn)
    problem = Problem(runs, windows, fit_parameters([PAYLOAD], params, initial), params, initial)
    fit = fit_problem(problem, mapper, workers)
    return [fit.values[p.label] for p in problem.params]


def validate(
    fitted: PlantParams,
    nominal: PlantParams,
    runs: list[MeasuredRun],
    segments: list[Segment],
    initial_payloads: list[float],
    mapper: Mapper,
    workers: int,
    window: float,
    horizons: tuple[float, ...] = HORIZONS,
) -> dict[str, Any]:
    """The fitted and the nominal twin's prediction errors on ``segments`` of ``runs``."""
    out: dict[str, Any] = {}
    for name, params in (("fitted", fitted), ("nominal", nominal)):
        payloads = payload_on(params, runs, segments, initial_payloads, mapper, workers, window)
        out[name] = {
            "payload_mass": payloads,
            "horizons": [
                prediction_errors(params, payloads, runs, segments, h, mapper, workers)
                for h in horizons
            ],
        }
    out["segments"] = [
        {
            "bag": runs[s.run].source,
            "t0": float(runs[s.run].t[s.k0]),
            "t1": float(runs[s.run].t[s.k1 - 1]),
        }
        for s in segments
    ]
    out["count_quantisation_floor"] = 1.0 / math.sqrt(12.0)
    return out


__all__ = ["HORIZONS", "LEAD_IN", "payload_on", "prediction_errors", "validate"]
