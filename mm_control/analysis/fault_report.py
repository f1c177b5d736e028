"""What each injected fault did to a run, and how the stack answered it.

    responses = fault_responses(t, error, records, safety, period)

(``records`` and ``safety`` as ``mm_control.bags.events`` reads them from a run.)

For each fault: the window it acted in (start .. end; an instantaneous fault or a one-sample
glitch: one period; a fault to the end of the run: to the last sample), the largest
|phi - phi_d| during it (true link angle against the reference the tracking controller
followed), the largest in the ``AFTER`` s that follow, the time from the end of the window
until the error is back within ``band`` for good (``RECOVERY_HOLD`` s at least, or to the end of
the run; 0 if it never left), and the supervisors' first trip in the window or the ``AFTER`` s
that follow (mode, reason, delay after the start) that no later fault started before. An
over-current trip's window lasts until its amplifier is reset (the plant ends it then).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mm_control.bags.events import FaultRecord, SafetyRecord

AFTER = 1.0  # s after a fault's window in which its aftermath is looked at
RECOVERY_HOLD = 0.2  # s the error must stay in the band to count as recovered
ONE_SHOT = ("payload_drop", "encoder_glitch")  # (a trip lasts until its amplifier reset)


@dataclass(frozen=True)
class FaultResponse:
    index: int
    kind: str
    parameters: dict[str, str]
    start: float
    end: float  # s, end of the window looked at
    max_abs_error_during_deg: float
    max_abs_error_after_deg: float
    recovery_time: float | None  # s after ``end`` (None: not recovered by the end of the run)
    supervisor_mode: str  # the first verdict after the start ("ok": none)
    supervisor_delay: float | None  # s from the start to that verdict
    supervisor_reason: str


def fault_responses(
    t: np.ndarray,
    error: np.ndarray,
    faults: Sequence[FaultRecord],
    safety: Sequence[SafetyRecord],
    period: float,
    band: float,
) -> list[FaultResponse]:
    """The response to each fault (see the module docstring); ``error`` and ``band`` in rad."""
    out = []
    last = float(t[-1]) if len(t) else 0.0
    abs_err = np.abs(error)
    trips = sorted((s for s in safety if s.event == "trip"), key=lambda s: s.t)
    windows = {f.index: min(_window_end(f, period), last) for f in faults}
    cause = {}  # a trip is the answer to the latest fault started before it, if any
    for trip in trips:
        candidates = [
            f for f in faults if f.start - 1e-12 <= trip.t <= windows[f.index] + AFTER + 1e-12
        ]
        if candidates:
            cause[id(trip)] = max(candidates, key=lambda f: (f.start, f.index)).index
    for f in faults:
        end = windows[f.index]
        during = (t >= f.start - 1e-12) & (t <= end + 1e-12)
        if not during.any() and t[-1] >= f.start:  # real time: not every sample is published
            during = t == t[np.searchsorted(t, f.start - 1e-12)]  # the first one after start
        after = (t > end) & (t <= end + AFTER)
        verdict = next((s for s in trips if cause.get(id(s)) == f.index), None)
        out.append(
            FaultResponse(
                index=f.index,
                kind=f.kind,
                parameters=dict(f.parameters),
                start=f.start,
                end=end,
                max_abs_error_during_deg=math.degrees(float(abs_err[during].max()))
                if during.any()
                else math.nan,
                max_abs_error_after_deg=math.degrees(float(abs_err[after].max()))
                if after.any()
                else math.nan,
                recovery_time=_recovery(t, abs_err, end, band),
                supervisor_mode=verdict.mode if verdict else "ok",
                supervisor_delay=verdict.t - f.start if verdict else None,
                supervisor_reason=verdict.reason if verdict else "",
            )
        )
    return out


def _window_end(f: FaultRecord, period: float) -> float:
    if f.kind in ONE_SHOT and (f.kind != "encoder_glitch" or not math.isfinite(f.end)):
        return f.start + period
    return f.end


def _recovery(t: np.ndarray, abs_err: np.ndarray, end: float, band: float) -> float | None:
    """Time after ``end`` from which |error| <= band for RECOVERY_HOLD s (or to the end)."""
    idx = np.flatnonzero(t >= end - 1e-12)
    if not len(idx):
        return None
    tt, inside = t[idx], abs_err[idx] <= band
    outside = np.flatnonzero(~inside)
    starts = np.flatnonzero(inside & np.r_[True, ~inside[:-1]])  # where a run inside begins
    for k in starts:
        later = outside[outside > k]
        if not len(later) or tt[later[0]] - tt[k] >= RECOVERY_HOLD:
            return float(tt[k] - end)
    return None


def format_fault_responses(responses: Sequence[FaultResponse]) -> list[str]:
    if not responses:
        return []
    lines = ["Faults injected (max |phi - phi_d| during / in the 1 s after; recovery):"]
    for r in responses:
        params = ", ".join(f"{k}={v}" for k, v in r.parameters.items() if k not in ("kind",))
        rec = "not recovered" if r.recovery_time is None else f"recovered {r.recovery_time:.3f} s"
        sup = (
            f"supervisor {r.supervisor_mode} after {r.supervisor_delay:.3f} s "
            f"({r.supervisor_reason})"
            if r.supervisor_delay is not None
            else "supervisor: no trip"
        )
        during, after = (
            "-" if math.isnan(x) else f"{x:.3f}"  # (a window past the end of the run)
            for x in (r.max_abs_error_during_deg, r.max_abs_error_after_deg)
        )
        lines.append(
            f"  {r.index} {r.kind} [{r.start:.3f} .. {r.end:.3f} s] ({params}): "
            f"{during} / {after} deg, {rec}, {sup}"
        )
    return lines
