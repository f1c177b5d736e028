"""A report as output: strict JSON (``report_to_json``), the summary table for the terminal
(``format_report``) and two reports side by side (``compare``)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any

from mm_control.analysis.fault_report import format_fault_responses
from mm_control.analysis.run_report import Report
from mm_msgs_py import topics


def _json_safe(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def report_to_json(report: Report, indent: int | None = 2) -> str:
    """Strict JSON of ``asdict(report)``: non-finite numbers (inf = never settled, NaN = not
    applicable) become null."""
    return json.dumps(_json_safe(asdict(report)), indent=indent, allow_nan=False)


def _num(x: float | None, fmt: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "never" if x > 0 else "-inf"
    return format(x, fmt)


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]], indent: str = "  ") -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]

    def line(cells: Sequence[str]) -> str:
        return (
            indent
            + "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w)
                for i, (c, w) in enumerate(zip(cells, widths, strict=True))
            ).rstrip()
        )

    return "\n".join(
        [line(headers), indent + "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    )


def format_report(report: Report, max_events: int = 10) -> str:
    """A readable summary of ``report`` for the terminal."""
    r = report
    tr = r.tracking
    nut_max = _num(tr.max_abs_nut_minus_estimate_balance_mm)
    nut_rms = _num(tr.rms_nut_minus_estimate_balance_mm)
    out = [
        f"Run {r.source} (namespace {r.namespace}): {r.start:.3f} .. {r.end:.3f} s, "
        f"{r.samples} samples at {1e3 * r.period:.3g} ms, {r.messages} messages",
        "",
        f"Tracking phi - phi_d (true angle): max {_num(tr.max_abs_error_deg)} deg, RMS "
        f"{_num(tr.rms_error_deg)} deg, {_num(tr.time_over_spec)} s over the "
        f"{tr.spec_deg:g} deg spec",
        f"Nut - balance point of the estimate: max {nut_max} mm, RMS {nut_rms} mm; of the "
        f"true mass: max {_num(tr.max_abs_nut_minus_true_balance_mm)} mm",
        "",
    ]
    band = r.thresholds["settle_band_deg"]
    if r.moves:
        rows = [
            [
                f"{m.index}{' (cut)' if m.interrupted else ''}",
                f"{m.start:.3f}",
                f"{m.end:.3f}",
                f"{m.from_deg:.2f}",
                f"{m.to_deg:.2f}",
                _num(m.max_abs_error_deg),
                _num(m.rms_error_deg),
                _num(m.error_at_end_deg),
                _num(m.max_abs_error_hold_deg),
                _num(m.settling_time),
                _num(m.overshoot_percent, ".3g"),
                _num(m.overshoot_deg, ".3g"),
                _num(m.settle_after_end),
            ]
            for m in r.moves
        ]
        pct = 100 * r.thresholds["settling_threshold"]
        out += [
            f"Moves (errors in deg; settle: {pct:g} % band from the final approach's start; "
            f"after end: into +-{band:g} deg of the target)",
            _table(
                [
                    "move",
                    "start s",
                    "end s",
                    "from",
                    "to",
                    "max|e|",
                    "RMS e",
                    "e(end)",
                    "hold max|e|",
                    "settle s",
                    "overshoot %",
                    "overshoot",
                    "after end s",
                ],
                rows,
            ),
            "",
        ]
    else:
        out += ["Moves: none (no trajectory with two or more knots)", ""]
    if r.payload:
        rows = [
            [
                f"{p.start:.3f}-{p.end:.3f}",
                f"{p.true_mass:.3g}",
                _num(p.estimate_at_start),
                _num(p.estimate_at_end),
                _num(p.error_at_end_percent, ".3g"),
                _num(p.settling_time_5pct),
                _num(p.settling_time_1pct),
                _num(p.nut_minus_estimate_balance_end_mm, ".3g"),
                _num(p.nut_minus_true_balance_end_mm, ".3g"),
                _num(p.nut_settling_time),
                _num(p.max_abs_nut_minus_estimate_balance_settled_mm, ".3g"),
                _num(p.max_abs_error_deg),
            ]
            for p in r.payload
        ]
        changes = (
            ", ".join(
                f"{c.mass_before:g} -> {c.mass_after:g} kg at {c.t:.3f} s"
                for c in r.payload_changes
            )
            or "none"
        )
        nut_band = 1e3 * r.thresholds["nut_band_m"]
        out += [
            f"Payload (changes in the ground truth: {changes})",
            _table(
                [
                    "interval s",
                    "true kg",
                    "est. start",
                    "est. end",
                    "err end %",
                    "5 % after s",
                    "1 % after s",
                    "a-a*(est) mm",
                    "a-a*(m) mm",
                    f"nut {nut_band:g} mm after s",
                    "then max|a-a*(est)| mm",
                    "max|e| deg",
                ],
                rows,
            ),
            "",
        ]
    rows = [
        [
            c.signal,
            c.unit,
            _num(c.peak),
            _num(c.rms),
            c.rating,
            _num(c.time_over, ".3g"),
            _num(c.longest_over, ".3g"),
            "ok" if c.ok else "OVER",
        ]
        for c in r.ratings
    ]
    out += [
        "Hardware ratings (report table 5-3; time over in s)",
        _table(["signal", "unit", "peak", "RMS", "rating", "time over", "longest", ""], rows),
        f"  -> {'all within the ratings' if r.within_ratings else 'RATINGS EXCEEDED'}",
        "",
    ]
    lim = [s for s in r.limiting_summary if s.events]
    if lim:
        out.append(
            "Amplifier limiting (ground truth): "
            + "; ".join(
                f"{s.motor} {s.kind.replace('_', ' ')}: {s.events} event(s), {s.total_time:.3g} s"
                for s in lim
            )
        )
        for e in r.limiting_events[:max_events]:
            out.append(
                f"  {e.motor:5s} {e.kind:16s} {e.start:8.3f} .. {e.end:8.3f} s ({e.periods} "
                f"periods), peak {e.peak_current:.3g} A, voltage lowered by up to "
                f"{e.max_voltage_reduction:.3g} V"
            )
        if len(r.limiting_events) > max_events:
            out.append(f"  ... {len(r.limiting_events) - max_events} more (see --json)")
    else:
        out.append(
            "Amplifier limiting (ground truth): none (applied = commanded throughout, "
            "surge limit in force)"
        )
    if r.diagnostics:
        levels = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
        out += [
            "",
            f"Plant diagnostics ({r.message_counts.get(topics.DIAGNOSTICS, 0)} messages; "
            "worst level seen, last values):",
        ]
        for name, kv in r.diagnostics.items():
            level = levels.get(r.diagnostics_worst_level.get(name, 0), "?")
            out.append(f"  {name} [{level}]: " + ", ".join(f"{k}={v}" for k, v in kv.items()))
    if r.faults:
        out += ["", *format_fault_responses(r.faults)]
    if r.safety:
        out += ["", "Supervisor verdicts:"]
        out += [f"  {v.t:.3f} s {v.node} {v.event} -> {v.mode}: {v.reason}" for v in r.safety]
    for note in r.notes:
        out.append(f"note: {note}")
    return "\n".join(out)


def _rows_for_comparison(r: Report) -> list[tuple[str, float]]:
    rows: list[tuple[str, float]] = [
        ("tracking max |e| [deg]", r.tracking.max_abs_error_deg),
        ("tracking RMS e [deg]", r.tracking.rms_error_deg),
        (f"time |e| > {r.tracking.spec_deg:g} deg [s]", r.tracking.time_over_spec),
        ("max |a - a*(est)| [mm]", r.tracking.max_abs_nut_minus_estimate_balance_mm),
    ]
    for m in r.moves:
        k = f"move {m.index} ({m.from_deg:.0f}->{m.to_deg:.0f} deg)"
        rows += [
            (f"{k} max |e| [deg]", m.max_abs_error_deg),
            (f"{k} RMS e [deg]", m.rms_error_deg),
            (f"{k} e(end) [deg]", m.error_at_end_deg),
            (f"{k} settling [s]", m.settling_time),
            (f"{k} overshoot [%]", m.overshoot_percent),
            (f"{k} settle after end [s]", m.settle_after_end),
        ]
    for j, p in enumerate(r.payload):
        k = f"payload {j} ({p.true_mass:g} kg)"
        rows += [
            (f"{k} est. error end [%]", p.error_at_end_percent),
            (f"{k} 5 % settling [s]", p.settling_time_5pct),
            (f"{k} 1 % settling [s]", p.settling_time_1pct),
            (f"{k} a - a*(m) end [mm]", p.nut_minus_true_balance_end_mm),
        ]
    seen: set[str] = set()
    for c in r.ratings:
        if c.signal not in seen:  # the current has two ratings: peak and RMS once
            seen.add(c.signal)
            rows += [
                (f"{c.signal} peak [{c.unit}]", c.peak),
                (f"{c.signal} RMS [{c.unit}]", c.rms),
            ]
        rows.append((f"{c.signal} time over {c.rating} [s]" + OPTIONAL, c.time_over))
    for s in r.limiting_summary:
        rows.append((f"{s.motor} {s.kind.replace('_', ' ')} [s]" + OPTIONAL, s.total_time))
    return rows


OPTIONAL = "\0"  # marks a row left out of ``compare`` when it is 0 in both runs


def compare(report_a: Report, report_b: Report, names: Sequence[str] = ("A", "B")) -> str:
    """Two reports side by side: one row per metric, the difference B - A."""
    a, b = dict(_rows_for_comparison(report_a)), dict(_rows_for_comparison(report_b))
    keys = list(a) + [k for k in b if k not in a]
    rows = []
    for k in keys:
        va, vb = a.get(k), b.get(k)
        if k.endswith(OPTIONAL):
            if not va and not vb:
                continue
            k = k[: -len(OPTIONAL)]
        diff = (
            (vb - va)
            if va is not None and vb is not None and math.isfinite(va) and math.isfinite(vb)
            else None
        )
        rows.append([k, _num(va), _num(vb), _num(diff, "+.3g")])
    head = [f"{names[0]}: {report_a.source}", f"{names[1]}: {report_b.source}", ""]
    return "\n".join(head) + _table(
        ["metric", names[0], names[1], f"{names[1]} - {names[0]}"], rows
    )
