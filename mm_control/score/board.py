"""The scoreboard: each controller's case rows summed up, ranked, written as markdown, CSV and
JSON (``{"suite", "controllers": [{"name", "config", metrics...}]}``).

Per controller (over every case of the suite, each counted once):

    pass_fraction            cases that pass the sweeps' PassSpec (0.5 deg, settled within
                             1.5 s of each move's end, overshoot <= 5 %, the ratings)
    max_error_deg            the worst |phi - phi_d| of any case
    rms_error_deg            the mean of the cases' RMS |phi - phi_d|
    settle_s                 the mean of the cases' worst settling after a move's end (inf:
                             a case never settled)
    micro_rms_torque_mNm     the mean of the cases' RMS micro torque (report section 3-4)
    micro_energy_J           the micro winding's loss, summed over the cases
    time_at_voltage_limit_s  both motors, summed; time_at_current_limit_s likewise
    nut_error_true_mm        the worst |nut - true balance point| at a payload interval's end
    supervisor_trips         summed (the graph's fault cases)
    failed                   cases that raised or diverged

Ranked by pass fraction (higher first), then the mean RMS error, then the micro RMS torque
(lower first): the report's order, meeting the specification before saving micro effort.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

COLUMNS = (  # (key, header, format)
    ("pass_fraction", "pass", "{:.0%}"),
    ("max_error_deg", "max err [deg]", "{:.3f}"),
    ("rms_error_deg", "RMS err [deg]", "{:.4f}"),
    ("settle_s", "settle [s]", "{:.3f}"),
    ("micro_rms_torque_mNm", "micro RMS torque [mN m]", "{:.2f}"),
    ("micro_energy_J", "micro loss [J]", "{:.2f}"),
    ("time_at_voltage_limit_s", "at V limit [s]", "{:.3f}"),
    ("time_at_current_limit_s", "at I limit [s]", "{:.3f}"),
    ("nut_error_true_mm", "nut err [mm]", "{:.2f}"),
    ("supervisor_trips", "trips", "{:d}"),
    ("failed", "failed", "{:d}"),
)


@dataclass
class ControllerScore:
    name: str
    config: str
    cases: int
    metrics: dict[str, Any] = field(default_factory=dict)

    def as_json(self) -> dict[str, Any]:
        return {"name": self.name, "config": self.config, "cases": self.cases, **self.metrics}


def _values(rows: Sequence[dict[str, Any]], key: str) -> list[float]:
    out = []
    for r in rows:
        v = r.get(key)
        if isinstance(v, (int, float)) and not isinstance(v, bool) and not math.isnan(v):
            out.append(float(v))
    return out


def _mean(values: list[float]) -> float:
    return sum(values) / len(values) if values else math.nan


def summarize(name: str, config: str, rows: Sequence[dict[str, Any]]) -> ControllerScore:
    """One controller's scoreboard line from its case rows."""
    ran = [r for r in rows if r.get("status") == "ok"]
    nut = _values(ran, "nut_error_true_mm")
    metrics = {
        "pass_fraction": sum(bool(r.get("passed")) for r in rows) / len(rows) if rows else 0.0,
        "max_error_deg": max(_values(ran, "max_error_deg"), default=math.nan),
        "rms_error_deg": _mean(_values(ran, "rms_error_deg")),
        "settle_s": _mean(_values(ran, "settle_s")),
        "micro_rms_torque_mNm": _mean(_values(ran, "micro_rms_torque_mNm")),
        "micro_energy_J": sum(_values(ran, "micro_energy_J")),
        "time_at_voltage_limit_s": sum(
            _values(ran, "micro_time_at_voltage_limit_s")
            + _values(ran, "macro_time_at_voltage_limit_s")
        ),
        "time_at_current_limit_s": sum(
            _values(ran, "micro_time_at_current_limit_s")
            + _values(ran, "macro_time_at_current_limit_s")
        ),
        "nut_error_true_mm": max((abs(v) for v in nut), default=math.nan),
        "supervisor_trips": int(sum(_values(rows, "supervisor_trips"))),
        "failed": sum(r.get("status") != "ok" for r in rows),
    }
    return ControllerScore(name, config, len(rows), metrics)


def rank(scores: Sequence[ControllerScore]) -> list[ControllerScore]:
    """Best first (see the module docstring); NaN sorts last."""

    def key(s: ControllerScore) -> tuple[float, float, float]:
        m = s.metrics

        def low(v: float) -> float:
            return math.inf if math.isnan(v) else v

        return (-m["pass_fraction"], low(m["rms_error_deg"]), low(m["micro_rms_torque_mNm"]))

    return sorted(scores, key=key)


def _cell(value: Any, fmt: str) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "never"
    return fmt.format(value)


def markdown(scores: Sequence[ControllerScore], suite: str) -> str:
    """The ranked table (markdown)."""
    head = ["rank", "controller", *(h for _, h, _ in COLUMNS)]
    lines = [
        f"Suite `{suite}`, {scores[0].cases if scores else 0} cases per controller.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for i, s in enumerate(scores, 1):
        cells = [str(i), f"`{s.name}`", *(_cell(s.metrics[k], f) for k, _, f in COLUMNS)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None if math.isnan(value) else ("inf" if value > 0 else "-inf")
    return value


def scoreboard_json(scores: Sequence[ControllerScore], suite: str, timing: dict[str, Any]) -> str:
    body = {
        "suite": suite,
        "timing": timing,
        "controllers": [{k: _json_safe(v) for k, v in s.as_json().items()} for s in scores],
    }
    return json.dumps(body, indent=2)


def write_board(
    out_dir: Path,
    scores: Sequence[ControllerScore],
    rows: Sequence[dict[str, Any]],
    suite: str,
    timing: dict[str, Any],
) -> dict[str, Path]:
    """scoreboard.md / .csv / .json and cases.csv (every case row, no traces) in out_dir."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "markdown": out_dir / "scoreboard.md",
        "csv": out_dir / "scoreboard.csv",
        "json": out_dir / "scoreboard.json",
        "cases": out_dir / "cases.csv",
    }
    paths["markdown"].write_text(markdown(scores, suite) + "\n")
    paths["json"].write_text(scoreboard_json(scores, suite, timing) + "\n")
    with paths["csv"].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["rank", "name", "config", "cases", *(k for k, _, _ in COLUMNS)])
        for i, s in enumerate(scores, 1):
            w.writerow([i, s.name, s.config, s.cases, *(s.metrics[k] for k, _, _ in COLUMNS)])
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k != "traces" and k not in keys]
    with paths["cases"].open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: v for k, v in r.items() if k != "traces"})
    return paths


def summary_text(
    scores: Sequence[ControllerScore], suite: str, wall_s: float, parts: Sequence[str] = ()
) -> str:
    """A README-ready paragraph and the table."""
    if not scores:
        return "no controller scored"
    best = scores[0]
    shown = f": {', '.join(parts)}" if parts else ""
    line = (
        f"On the `{suite}` suite ({best.cases} cases{shown}), `{best.name}` ranks first: "
        f"{best.metrics['pass_fraction']:.0%} of the cases within the specification, "
        f"{_cell(best.metrics['max_error_deg'], '{:.3f}')} deg worst tracking error, "
        f"{_cell(best.metrics['micro_rms_torque_mNm'], '{:.2f}')} mN m mean RMS micro torque "
        f"(scored in {wall_s:.0f} s)."
    )
    return line + "\n\n" + markdown(scores, suite) + "\n"


__all__ = [
    "COLUMNS",
    "ControllerScore",
    "markdown",
    "rank",
    "scoreboard_json",
    "summarize",
    "summary_text",
    "write_board",
]
