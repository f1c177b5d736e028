"""A sweep's results on disk: ``results.csv`` (one row per case, written as each finishes) and
``summary.json`` (made from the CSV at the end).

The CSV is appended to and flushed row by row, so a Ctrl-C or a crash keeps every finished
row, and ``--resume`` skips the case ids already there (``finished_ids``). Nothing is held in
memory per case: the summary streams the CSV twice (the ranges of the sampled axes, then the
counts), keeping only counts per axis value and the few worst cases.

``summary.json``: the sweep's name, file and base scenario, the pass rules, counts (cases,
ok / failed / diverged, passed), the pass fraction per value of each axis (a sampled numeric
axis: per one of ``BINS`` equal bins of its range), the worst ``WORST`` cases by each of
``WORST_BY`` (id, index, inputs and the metric), and the run's timing when given.
"""

from __future__ import annotations

import csv
import dataclasses
import heapq
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

from mm_control.sweeps.axes import SweepError
from mm_control.sweeps.rows import columns, input_columns
from mm_control.sweeps.sweep_file import SweepSpec

CSV_NAME = "results.csv"
SUMMARY_NAME = "summary.json"
BINS = 5
WORST = 5
WORST_BY = ("max_error_deg", "settle_s", "overshoot_pct", "estimate_error_pct")


def cell(value: Any) -> str:
    """A CSV cell: floats to 10 significant digits (inf: never), NaN and None empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if math.isnan(value) else format(value, ".10g")
    return str(value)


def number(text: str) -> float:
    """A CSV cell back as a number (empty: NaN; true/false: 1/0)."""
    if text in ("", "nan"):
        return math.nan
    if text in ("true", "false"):
        return float(text == "true")
    try:
        return float(text)
    except ValueError:
        return math.nan


class RowWriter:
    """Appends rows to OUT/results.csv, one flushed line each."""

    def __init__(self, path: Path, header: list[str], resume: bool) -> None:
        self.path, self.header = path, header
        exists = path.exists() and path.stat().st_size > 0
        if exists and not resume:
            raise SweepError(f"{path} exists: --resume to go on with it, or another -o")
        if exists:
            with path.open(newline="") as f:
                found = next(csv.reader(f), [])
            if found != header:
                raise SweepError(
                    f"{path}: its columns are not this sweep's (another sweep file?); "
                    "choose another -o"
                )
        self._file: TextIO = path.open("a", newline="")
        self._csv = csv.writer(self._file)
        if not exists:
            self._csv.writerow(header)
            self._file.flush()
        self.written = 0

    def write(self, row: dict[str, Any]) -> None:
        self._csv.writerow([cell(row.get(name)) for name in self.header])
        self._file.flush()
        self.written += 1

    def close(self) -> None:
        self._file.close()


def read_rows(path: Path) -> Iterator[dict[str, str]]:
    """The rows of a results CSV, one at a time (a torn last line is skipped)."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        for row in reader:
            if None in row or any(v is None for v in row.values()):
                continue  # (a line cut short by a kill mid-write)
            yield row


def finished_ids(path: Path) -> set[str]:
    """Case ids with a row in OUT (what --resume skips)."""
    return {row["case_id"] for row in read_rows(path)}


def _bins(sweep: SweepSpec, path: Path) -> dict[str, tuple[float, float]]:
    """(low, high) of each numeric input column of a sampled sweep, from the CSV."""
    if not sweep.sampled:
        return {}
    ranges: dict[str, list[float]] = {}
    for row in read_rows(path):
        for name in _grouping_columns(sweep):
            x = number(row[name])
            if math.isfinite(x) and not _categorical(sweep, name):
                lo_hi = ranges.setdefault(name, [x, x])
                lo_hi[0], lo_hi[1] = min(lo_hi[0], x), max(lo_hi[1], x)
    return {k: (v[0], v[1]) for k, v in ranges.items()}


def _grouping_columns(sweep: SweepSpec) -> list[str]:
    """The input columns a pass fraction is given for: the value as swept (a relative
    axis: its factor)."""
    return [f"{a.name}_factor" if a.relative else a.name for a in sweep.axes]


def _categorical(sweep: SweepSpec, column: str) -> bool:
    """Counted per value: text, choices and a few whole numbers; else in ``BINS`` bins."""
    axis = sweep.axis(column.removesuffix("_factor"))
    dist = axis.distribution
    if not axis.kind.numeric or dist is None or dist.kind == "choice":
        return True
    return dist.kind == "integers" and dist.params[1] - dist.params[0] < 2 * BINS


def _group(value: str, column: str, bins: dict[str, tuple[float, float]]) -> str:
    if column not in bins:
        return value
    lo, hi = bins[column]
    x = number(value)
    if not math.isfinite(x) or hi <= lo:
        return value
    i = min(int((x - lo) / (hi - lo) * BINS), BINS - 1)
    a, b = lo + (hi - lo) * i / BINS, lo + (hi - lo) * (i + 1) / BINS
    return f"[{a:.4g}, {b:.4g}{']' if i == BINS - 1 else ')'}"


def _order(label: str) -> tuple[float, str]:
    """Numbers (and bins "[a, b)") by value, other labels after them as written."""
    x = number(label.lstrip("[").split(",")[0])
    return (x if math.isfinite(x) else math.inf, label)


def summarize(sweep: SweepSpec, path: Path, timing: dict[str, Any] | None = None) -> dict:
    """The summary of the rows in ``path`` (see the module docstring)."""
    bins = _bins(sweep, path)
    grouping = _grouping_columns(sweep)
    counts = {"cases": 0, "ok": 0, "failed": 0, "diverged": 0, "passed": 0}
    per_value: dict[str, dict[str, list[int]]] = {c: {} for c in grouping}
    worst: dict[str, list[tuple[float, int, dict[str, Any]]]] = {m: [] for m in WORST_BY}
    inputs = input_columns(sweep)
    errors: dict[str, int] = {}
    for row in read_rows(path):
        counts["cases"] += 1
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        passed = row["passed"] == "true"
        counts["passed"] += passed
        if row["status"] != "ok":
            errors[row["error"][:200]] = errors.get(row["error"][:200], 0) + 1
        for c in grouping:
            tally = per_value[c].setdefault(_group(row[c], c, bins), [0, 0])
            tally[0] += passed
            tally[1] += 1
        for metric in WORST_BY:
            x = abs(number(row.get(metric, "")))
            if math.isnan(x):
                continue
            entry = (x, counts["cases"], {"case_id": row["case_id"], "index": int(row["index"])})
            entry[2].update({name: row[name] for name in inputs})
            entry[2][metric] = row[metric]
            if len(worst[metric]) < WORST:
                heapq.heappush(worst[metric], entry)
            else:
                heapq.heappushpop(worst[metric], entry)
    fractions = {
        c: {
            v: {"passed": p, "cases": n, "fraction": p / n}
            for v, (p, n) in sorted(vals.items(), key=lambda kv: _order(kv[0]))
        }
        for c, vals in per_value.items()
    }
    out = {
        "name": sweep.name,
        "sweep_file": str(sweep.source),
        "base_scenario": str(sweep.base.source),
        "expected_cases": sweep.count,
        "pass_rules": dataclasses.asdict(sweep.passing),
        "counts": counts,
        "pass_fraction": counts["passed"] / counts["cases"] if counts["cases"] else None,
        "pass_fraction_by_axis": fractions,
        "worst_cases": {
            m: [e[2] for e in sorted(worst[m], key=lambda e: (-e[0], e[1]))] for m in WORST_BY
        },
        "errors": dict(sorted(errors.items(), key=lambda kv: -kv[1])[:20]),
    }
    if timing:
        out["timing"] = timing
    return out


def write_summary(sweep: SweepSpec, out_dir: Path, timing: dict[str, Any] | None = None) -> dict:
    summary = summarize(sweep, out_dir / CSV_NAME, timing)
    text = json.dumps(summary, indent=2, default=_json_default, allow_nan=False)
    (out_dir / SUMMARY_NAME).write_text(text + "\n")
    return summary


def _json_default(value: Any) -> Any:
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON: {value!r}")


def header(sweep: SweepSpec) -> list[str]:
    return columns(sweep)


__all__ = [
    "CSV_NAME",
    "SUMMARY_NAME",
    "RowWriter",
    "cell",
    "finished_ids",
    "header",
    "number",
    "read_rows",
    "summarize",
    "write_summary",
]
