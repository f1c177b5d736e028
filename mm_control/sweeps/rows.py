"""A case's row: its inputs, then the metrics the analysis computes, then pass/fail per spec.

The metrics are the ``mm_control.analysis`` report's, picked, not recomputed:

    per move i (1..moves of the base scenario): max / RMS |phi - phi_d| during the move, the
        error at its end, the final approach's settling time (2 % band, from the approach's
        start), the time after the planned end to settle within the analysis' band
        (0.05 deg), the overshoot [% of the approach]
    per payload interval j (from the start, then after each pick / place): the estimate's
        error at the end [kg and %], its 5 % and 1 % settling times, the nut at the end
        against the true balance point m g l / (k r) of the case's true physics, and against
        the estimate's
    the run: max / RMS tracking error, time over the error spec; the worst of the moves and
        intervals (``max_error_deg``, ``settle_s``, ``overshoot_pct``, ...)
    ratings (table 5-3): peak and RMS of each voltage, current, speed and torque and the nut
        speed; each check's verdict, and all of them (``within_ratings``)

Pass/fail (``PassSpec``): ``pass_error`` max |phi - phi_d| <= 0.5 deg over the run (or the
column ``spec.error_metric`` names); ``pass_settle`` every move settled (within
``spec.settle_band_deg`` of its target for good) <= 1.5 s after its planned end (a tracking
controller's settling: the step-response settling time of a cubic move includes the move);
``pass_overshoot`` <= 5 %; ``pass_ratings`` within every rating; ``passed`` all four (and the
case ran: a failed or diverged case never passes).
"""

from __future__ import annotations

import math
from typing import Any

from mm_control.analysis import Report
from mm_control.sweeps.metric_names import (
    METRIC_NAMES,
    MOVE_FIELDS,
    PASS_COLUMNS,
    PAYLOAD_FIELDS,
    REPEATED_RATINGS,
    column_stem,
    is_metric,
    metric_columns,
    rating_columns,
)
from mm_control.sweeps.sweep_file import PassSpec, SweepSpec


def shape_of(sweep: SweepSpec) -> tuple[int, int]:
    """(moves, payload intervals) of the base scenario: the per-move and per-interval
    columns (every case has the base's events)."""
    sc = sweep.base.scenario
    return (1 if sc.start_goal else 0) + len(sc.goals), 1 + len(sc.payload_changes)


def input_columns(sweep: SweepSpec) -> list[str]:
    out = []
    for axis in sweep.axes:
        out.append(axis.name)
        if axis.relative:
            out.append(f"{axis.name}_factor")
    return out


def columns(sweep: SweepSpec) -> list[str]:
    """Every column of the sweep's CSV, in order."""
    return [
        "case_id",
        "index",
        "status",
        "passed",
        *input_columns(sweep),
        *metric_columns(*shape_of(sweep)),
        *PASS_COLUMNS,
        "sim_s",
        "wall_s",
        "error",
    ]


def _worst(values: list[float]) -> float:
    """max |x| of the finite values, inf if any is inf (never settled), NaN if none."""
    if any(v == math.inf for v in values):
        return math.inf
    finite = [abs(v) for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def report_metrics(report: Report, moves: int, payloads: int) -> dict[str, Any]:
    """The metric columns of a case from its analysis report."""
    out: dict[str, Any] = {
        "max_error_deg": report.tracking.max_abs_error_deg,
        "rms_error_deg": report.tracking.rms_error_deg,
        "time_over_spec_s": report.tracking.time_over_spec,
    }
    for i, move in enumerate(report.moves[:moves], 1):
        for suffix, name in MOVE_FIELDS:
            out[f"move{i}_{suffix}"] = getattr(move, name)
    for j, interval in enumerate(report.payload[:payloads], 1):
        for suffix, name in PAYLOAD_FIELDS:
            out[f"payload{j}_{suffix}"] = getattr(interval, name)
    for suffix, name in MOVE_FIELDS[2:]:
        out[suffix] = _worst([getattr(m, name) for m in report.moves])
    for suffix, name in PAYLOAD_FIELDS[1:5]:
        out[suffix] = _worst([getattr(p, name) for p in report.payload])
    counts: dict[str, int] = {}
    for r in report.ratings:
        stem = column_stem(r.signal)
        out[f"{stem}_peak"], out[f"{stem}_rms"] = r.peak, r.rms
        kinds = REPEATED_RATINGS.get(r.signal.split()[-1])
        if kinds:
            k = counts.get(stem, 0)
            counts[stem] = k + 1
            out[f"{stem}_{kinds[k]}_ok"] = r.ok
        else:
            out[f"{stem}_ok"] = r.ok
    out["within_ratings"] = report.within_ratings
    return out


def pass_flags(metrics: dict[str, Any], spec: PassSpec, ran: bool) -> dict[str, Any]:
    """The pass/fail columns (all False for a case that did not run to its end)."""
    if not ran:
        return {name: False for name in (*PASS_COLUMNS, "passed")}
    err = abs(metrics.get(spec.error_metric, math.nan))
    settle = metrics.get("settle_s", math.nan)
    over = metrics.get("overshoot_pct", math.nan)
    flags = {
        "pass_error": err <= spec.error_deg,
        "pass_settle": settle <= spec.settle_s or math.isnan(settle),  # NaN: no move
        "pass_overshoot": over <= spec.overshoot_pct or math.isnan(over),
        "pass_ratings": bool(metrics.get("within_ratings")) or not spec.ratings,
    }
    flags["passed"] = all(flags.values())
    return flags


__all__ = [
    "METRIC_NAMES",
    "PASS_COLUMNS",
    "columns",
    "input_columns",
    "is_metric",
    "metric_columns",
    "pass_flags",
    "rating_columns",
    "report_metrics",
    "shape_of",
]
