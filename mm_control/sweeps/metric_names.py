"""The names of a sweep row's metric columns (``rows`` fills them; ``sweep_file`` checks the
names a sweep file gives, e.g. ``spec.error_metric`` and the plots' metrics, against them).

Per move i: ``move{i}_<suffix>`` of ``MOVE_FIELDS``; per payload interval j:
``payload{j}_<suffix>`` of ``PAYLOAD_FIELDS``; the run's ``RUN_METRICS``; the ratings'
``rating_columns()``. What each one measures: ``mm_control.sweeps.rows``.
"""

from __future__ import annotations

import re

MOVE_FIELDS = (  # column suffix, MoveMetrics field
    ("max_error_deg", "max_abs_error_deg"),
    ("rms_error_deg", "rms_error_deg"),
    ("end_error_deg", "error_at_end_deg"),
    ("settling_time_s", "settling_time"),
    ("settle_s", "settle_after_end"),
    ("overshoot_pct", "overshoot_percent"),
)
PAYLOAD_FIELDS = (  # column suffix, PayloadMetrics field
    ("estimate_error_kg", "error_at_end"),
    ("estimate_error_pct", "error_at_end_percent"),
    ("estimate_settle_5pct_s", "settling_time_5pct"),
    ("estimate_settle_1pct_s", "settling_time_1pct"),
    ("nut_error_true_mm", "nut_minus_true_balance_end_mm"),
    ("nut_error_estimate_mm", "nut_minus_estimate_balance_end_mm"),
)
# the run's figures; worst of the moves / intervals: max of |x| (settling: never = inf)
RUN_METRICS = (
    "max_error_deg",
    "rms_error_deg",
    "time_over_spec_s",
    "end_error_deg",
    "settling_time_s",
    "settle_s",
    "overshoot_pct",
    "estimate_error_pct",
    "estimate_settle_5pct_s",
    "estimate_settle_1pct_s",
    "nut_error_true_mm",
)
# RatingCheck.signal -> column stem; a signal with two ratings gets its rating's last word
RATING_SIGNALS = (
    *(
        f"{motor} {quantity}"
        for motor in ("micro", "macro")
        for quantity in ("voltage", "current", "speed", "torque")
    ),
    "nut speed",
)
REPEATED_RATINGS = {"current": ("continuous", "surge")}
PASS_COLUMNS = ("pass_error", "pass_settle", "pass_overshoot", "pass_ratings")


def column_stem(signal: str) -> str:
    return signal.replace(" ", "_")


def rating_columns() -> list[str]:
    out = []
    for signal in RATING_SIGNALS:
        stem = column_stem(signal)
        out += [f"{stem}_peak", f"{stem}_rms"]
        kinds = REPEATED_RATINGS.get(signal.split()[-1])
        out += [f"{stem}_{k}_ok" for k in kinds] if kinds else [f"{stem}_ok"]
    return [*out, "within_ratings"]


def metric_columns(moves: int, payloads: int) -> list[str]:
    cols = list(RUN_METRICS)
    for i in range(1, moves + 1):
        cols += [f"move{i}_{suffix}" for suffix, _ in MOVE_FIELDS]
    for j in range(1, payloads + 1):
        cols += [f"payload{j}_{suffix}" for suffix, _ in PAYLOAD_FIELDS]
    return cols + rating_columns()


METRIC_NAMES = frozenset(metric_columns(1, 1)) | {"wall_s"}
_NUMBERED = re.compile(r"(move|payload)[1-9][0-9]*_(.+)")


def is_metric(name: str) -> bool:
    """A metric column of some sweep (any move / payload interval number)."""
    m = _NUMBERED.fullmatch(name)
    if m is None:
        return name in METRIC_NAMES
    fields = MOVE_FIELDS if m.group(1) == "move" else PAYLOAD_FIELDS
    return m.group(2) in {suffix for suffix, _ in fields}


__all__ = [
    "METRIC_NAMES",
    "MOVE_FIELDS",
    "PASS_COLUMNS",
    "PAYLOAD_FIELDS",
    "RATING_SIGNALS",
    "REPEATED_RATINGS",
    "RUN_METRICS",
    "column_stem",
    "is_metric",
    "metric_columns",
    "rating_columns",
]
