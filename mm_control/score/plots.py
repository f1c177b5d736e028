"""The scoreboard's figures (matplotlib, Agg, PNG), from the case rows' traces:

error_envelopes.png   per controller: the largest |phi - phi_d| over the cases of each
                      part at each time (log scale), the parts side by side
micro_torque.png      per controller: the largest |micro torque| over each part's cases
criteria.png          the scoreboard's criteria as bars, one panel per criterion
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mm_control.score.board import COLUMNS, ControllerScore

BAR_CRITERIA = (
    "pass_fraction",
    "max_error_deg",
    "rms_error_deg",
    "micro_rms_torque_mNm",
    "micro_energy_J",
    "time_at_voltage_limit_s",
    "nut_error_true_mm",
    "supervisor_trips",
)


def _envelope(rows: Sequence[dict[str, Any]], key: str) -> tuple[np.ndarray, np.ndarray]:
    """(t, max over rows of |trace|) on the shortest common time base."""
    traces = [r["traces"] for r in rows if r.get("traces")]
    if not traces:
        return np.array([]), np.array([])
    n = min(len(tr["t"]) for tr in traces)
    t = np.asarray(traces[0]["t"][:n])
    stack = np.abs(np.array([tr[key][:n] for tr in traces]))
    return t, stack.max(axis=0)


def _by_part(rows: Sequence[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    parts: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        parts.setdefault(str(r.get("part")), []).append(r)
    return parts


def _envelope_figure(
    rows: Sequence[dict[str, Any]],
    names: Sequence[str],
    key: str,
    label: str,
    log: bool,
    path: Path,
) -> Path:
    parts = sorted(_by_part(rows))
    fig, axes = plt.subplots(1, len(parts), figsize=(4.2 * len(parts), 3.6), squeeze=False)
    for ax, part in zip(axes[0], parts, strict=True):
        for name in names:
            mine = [r for r in rows if r.get("part") == part and r.get("controller") == name]
            t, env = _envelope(mine, key)
            if len(t):
                ax.plot(t, np.maximum(env, 1e-4) if log else env, label=name, lw=1.0)
        ax.set_title(part.removeprefix("score_"), fontsize=9)
        ax.set_xlabel("t [s]")
        if log:
            ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel(label)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def make_figures(
    out_dir: Path, scores: Sequence[ControllerScore], rows: Sequence[dict[str, Any]]
) -> list[Path]:
    """The three figures into ``out_dir``; their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [s.name for s in scores]
    paths = [
        _envelope_figure(
            rows,
            names,
            "abs_error_deg",
            "max |phi - phi_d| [deg]",
            True,
            out_dir / "error_envelopes.png",
        ),
        _envelope_figure(
            rows,
            names,
            "micro_torque_mNm",
            "max |micro torque| [mN m]",
            False,
            out_dir / "micro_torque.png",
        ),
    ]
    headers = {k: h for k, h, _ in COLUMNS}
    fig, axes = plt.subplots(2, 4, figsize=(14, 6))
    for ax, key in zip(axes.flat, BAR_CRITERIA, strict=True):
        values = [s.metrics[key] for s in scores]
        shown = [0.0 if (isinstance(v, float) and not math.isfinite(v)) else v for v in values]
        ax.bar(range(len(names)), shown, color="C0")
        ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=7)
        ax.set_title(headers[key], fontsize=9)
        ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    path = out_dir / "criteria.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    paths.append(path)
    return paths


__all__ = ["make_figures"]
