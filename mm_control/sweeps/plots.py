"""A sweep's figures (matplotlib, Agg, PNG), made from its results.csv:

    heatmap_<metric>.png     the metric over two axes (``plots.heatmap`` of the sweep file, one
                             or a list; a grid's first two axes by default), one panel per
                             value of a third categorical axis (the controller file, say);
                             each cell the worst
                             case in it, the thick black line the pass boundary (cells where
                             every case passed on one side), failing cells hatched
    hist_<metric>.png        sampled sweeps: the metric's histogram (the cases that ran), with
                             its spec limit; never-settled cases (inf) counted in the title

A sampled numeric axis is put into ``GRID_BINS`` equal bins for the heat map.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mm_control.sweeps.results import CSV_NAME, number, read_rows
from mm_control.sweeps.sweep_file import SweepSpec

GRID_BINS = 8
MAX_PANELS = 4
LIMITS = {"max_error_deg": "error_deg", "settle_s": "settle_s", "overshoot_pct": "overshoot_pct"}
UNITS = {"deg": "deg", "s": "s", "pct": "%", "mm": "mm", "kg": "kg"}


def _label(metric: str) -> str:
    stem, _, unit = metric.rpartition("_")
    return f"{stem.replace('_', ' ')} [{UNITS[unit]}]" if unit in UNITS else metric


def _column(sweep: SweepSpec, axis: str) -> str:
    return f"{axis}_factor" if sweep.axis(axis).relative else axis


def _levels(values: list[str], continuous: bool) -> tuple[list[str], list[str]]:
    """(the level of each value, the ordered level labels)."""
    numbers = [number(v) for v in values]
    if continuous and all(math.isfinite(x) for x in numbers) and numbers:
        lo, hi = min(numbers), max(numbers)
        span = hi - lo or 1.0
        idx = [min(int((x - lo) / span * GRID_BINS), GRID_BINS - 1) for x in numbers]
        labels = [f"{lo + span * (i + 0.5) / GRID_BINS:.3g}" for i in range(GRID_BINS)]
        return [labels[i] for i in idx], labels
    if all(math.isfinite(x) for x in numbers):
        order = sorted(set(values), key=number)
    else:
        order = list(dict.fromkeys(values))  # (file order)
    return values, order


def _continuous(sweep: SweepSpec, axis: str) -> bool:
    a = sweep.axis(axis)
    return a.distribution is not None and a.distribution.kind in ("uniform", "normal")


def heatmap(sweep: SweepSpec, out_dir: Path, metric: str, x: str, y: str) -> Path | None:
    cx, cy = _column(sweep, x), _column(sweep, y)
    others = [
        _column(sweep, a.name)
        for a in sweep.axes
        if a.name not in (x, y) and not _continuous(sweep, a.name)
    ]
    # only the columns drawn are kept (a row each: small, whatever the number of cases)
    kept = [
        (r[cx], r[cy], tuple(r[c] for c in others), r[metric], r["status"], r["passed"])
        for r in read_rows(out_dir / CSV_NAME)
    ]
    if not kept:
        return None
    xs, x_order = _levels([k[0] for k in kept], _continuous(sweep, x))
    ys, y_order = _levels([k[1] for k in kept], _continuous(sweep, y))
    f = next(
        (i for i in range(len(others)) if 1 < len({k[2][i] for k in kept}) <= MAX_PANELS), None
    )
    facet = others[f] if f is not None else None
    panels = list(dict.fromkeys(k[2][f] for k in kept)) if f is not None else [""]
    if facet is not None:  # (in the sweep file's order, not the order the cases finished)
        axis = sweep.axis(facet.removesuffix("_factor"))
        order = [str(v) for v in axis.values] or sorted(panels)
        panels.sort(key=lambda p: order.index(p) if p in order else len(order))
    rows = [
        {"facet": k[2][f] if f is not None else "", "metric": k[3], "status": k[4], "passed": k[5]}
        for k in kept
    ]
    fig, axes = plt.subplots(
        1, len(panels), figsize=(1.2 + 4.2 * len(panels), 4.2), squeeze=False, sharey=True
    )
    limit_key = LIMITS.get(metric)
    finite_all = [number(r["metric"]) for r in rows if math.isfinite(number(r["metric"]))]
    vmax = max(finite_all) if finite_all else 1.0
    vmin = min(finite_all) if finite_all else 0.0
    image = None
    small = len(x_order) > 6  # (narrow cells: shorter labels)
    for ax, panel in zip(axes[0], panels, strict=True):
        value = np.full((len(y_order), len(x_order)), np.nan)
        passed = np.ones_like(value, dtype=bool)
        seen = np.zeros_like(passed)
        never = np.zeros_like(passed)  # a case in the cell never settled (inf): drawn at vmax
        for r, xv, yv in zip(rows, xs, ys, strict=True):
            if r["facet"] != panel:
                continue
            i, j = y_order.index(yv), x_order.index(xv)
            v = number(r["metric"]) if r["status"] != "failed" else math.nan
            never[i, j] |= v == math.inf
            v = vmax if v == math.inf else v
            if math.isfinite(v):
                value[i, j] = v if math.isnan(value[i, j]) else max(value[i, j], v)
            passed[i, j] &= r["passed"] == "true"
            seen[i, j] = True
        image = ax.imshow(
            value, origin="lower", aspect="auto", cmap="viridis", vmin=vmin, vmax=vmax
        )
        for i in range(len(y_order)):
            for j in range(len(x_order)):
                if seen[i, j] and not passed[i, j]:
                    ax.add_patch(
                        plt.Rectangle(
                            (j - 0.5, i - 0.5), 1, 1, fill=False, hatch="//", lw=0, alpha=0.5
                        )
                    )
                if len(x_order) * len(y_order) <= 120 and math.isfinite(value[i, j]):
                    bright = (value[i, j] - vmin) / ((vmax - vmin) or 1.0) > 0.6  # (viridis)
                    ax.text(
                        j,
                        i,
                        "inf" if never[i, j] else f"{value[i, j]:.{2 if small else 3}g}",
                        ha="center",
                        va="center",
                        fontsize=6 if small else 7,
                        color="black" if bright else "white",
                    )
        _boundary(ax, passed & seen, seen)
        ax.set_xticks(range(len(x_order)), x_order, rotation=45 if len(x_order) > 6 else 0)
        ax.set_yticks(range(len(y_order)), y_order)
        ax.set_xlabel(_column(sweep, x))
        if ax is axes[0][0]:
            ax.set_ylabel(_column(sweep, y))
        if facet:
            ax.set_title(f"{facet} = {panel}", fontsize=9)
    assert image is not None
    fig.colorbar(image, ax=axes[0].tolist(), label=_label(metric))
    rules = sweep.passing
    fig.suptitle(
        f"{sweep.name}: {_label(metric)} (worst case per cell)\n"
        f"thick line: pass boundary ({rules.error_metric} <= {rules.error_deg:g} deg, settle "
        f"<= {rules.settle_s:g} s, overshoot <= {rules.overshoot_pct:g} %"
        f"{', ratings' if rules.ratings else ''}); hatched: failed; inf: never settled"
        + (f"; limit {getattr(rules, limit_key):g}" if limit_key else ""),
        fontsize=9,
        y=1.05,
    )
    path = out_dir / f"heatmap_{metric}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _boundary(ax: plt.Axes, passed: np.ndarray, seen: np.ndarray) -> None:
    """Thick lines on the cell edges between a passing and a failing cell."""
    ny, nx = passed.shape
    style = {"color": "black", "linewidth": 2.5}
    for i in range(ny):
        for j in range(nx):
            if j + 1 < nx and seen[i, j] and seen[i, j + 1] and passed[i, j] != passed[i, j + 1]:
                ax.plot([j + 0.5, j + 0.5], [i - 0.5, i + 0.5], **style)
            if i + 1 < ny and seen[i, j] and seen[i + 1, j] and passed[i, j] != passed[i + 1, j]:
                ax.plot([j - 0.5, j + 0.5], [i + 0.5, i + 0.5], **style)


def histogram(sweep: SweepSpec, out_dir: Path, metric: str) -> Path | None:
    values = [number(r[metric]) for r in read_rows(out_dir / CSV_NAME) if r["status"] != "failed"]
    finite = [v for v in values if math.isfinite(v)]
    never = sum(v == math.inf for v in values)
    if not finite:
        return None
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.hist(finite, bins=min(40, max(10, len(finite) // 5)), color="tab:blue", alpha=0.8)
    limit_key = LIMITS.get(metric)
    if limit_key:
        limit = getattr(sweep.passing, limit_key)
        ax.axvline(limit, color="tab:red", linestyle="--", label=f"spec {limit:g}")
        ax.legend()
    ax.set_xlabel(_label(metric))
    ax.set_ylabel("cases")
    extra = f", {never} never settled" if never else ""
    ax.set_title(f"{sweep.name}: {_label(metric)} over {len(finite)} cases{extra}", fontsize=9)
    path = out_dir / f"hist_{metric}.png"
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def make_figures(sweep: SweepSpec, out_dir: Path) -> list[Path]:
    """The sweep file's figures (see the module docstring) into ``out_dir``."""
    out: Sequence[Path | None]
    out = [heatmap(sweep, out_dir, *h) for h in sweep.plots.heatmaps]
    out = [*out, *(histogram(sweep, out_dir, m) for m in sweep.plots.histograms)]
    return [p for p in out if p is not None]


__all__ = ["heatmap", "histogram", "make_figures"]
