"""Figures of a run (matplotlib, Agg, PNG): the report's figures 5-1 and 5-2, one concern each.

    make_plots(run, out_dir)                        -> [Path]   one run
    compare_plots(run_a, run_b, out_dir, names)     -> [Path]   two runs overlaid

One figure per concern, each titled, with units on the axes and the hardware limits of table
5-3 drawn as labelled lines; moves are shaded and payload changes marked:

    01_angle.png            link angle phi and the reference phi_d [deg]
    02_tracking_error.png   phi - phi_d [deg] with the report's +-0.5 deg requirement
    03_nut_balance.png      nut a, the balance point of the estimate and of the true mass [mm]
    04_voltages.png         commanded and applied voltage per motor, +-27.5 V supply
    05_currents.png         true currents, 3 A continuous / 6 A surge, the limit in force
    06_speeds.png           motor speeds, rated 1026 / 1256 rad/s
    07_torques.png          k_i I per motor, continuous rating and 4 x rating
    08_mass_estimate.png    m_hat against the true payload, +-5 % band
    fig5_1_responses.png    the report's figure 5-1: all responses on one page
    fig5_2_error_mass.png   the report's figure 5-2: tracking error and mass estimate

Long runs are drawn with a min/max envelope per pixel column, so peaks are never lost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from mm_control.analysis.run_signals import AnalysisConfig, Signals, signals
from mm_control.bags.run_data import DEG, RunData

MAX_POINTS = 4000  # per line: min/max envelope beyond this
COLORS = ("tab:blue", "tab:orange")
LIMIT_STYLE = {"color": "tab:red", "linestyle": "--", "linewidth": 1.0}
SURGE_STYLE = {"color": "darkred", "linestyle": ":", "linewidth": 1.2}
MOTOR_NAMES = ("micro", "macro")


@dataclass
class Trace:
    """One run to draw: its signals, its events and its legend label / colour."""

    run: RunData
    s: Signals
    label: str
    color: str


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS) -> tuple[Any, Any]:
    """(t, y) decimated to a min/max envelope of about ``max_points`` points (each bucket of
    samples keeps its lowest and highest, in time order; all-NaN buckets are dropped)."""
    n = len(t)
    if n <= max_points:
        return t, y
    size = -(-n // (max_points // 2))  # samples per bucket
    buckets = -(-n // size)
    pad = buckets * size - n
    yy = np.concatenate([np.asarray(y, dtype=float), np.full(pad, np.nan)]).reshape(buckets, size)
    finite = np.isfinite(yy)
    lo = np.argmin(np.where(finite, yy, np.inf), axis=1)
    hi = np.argmax(np.where(finite, yy, -np.inf), axis=1)
    keep = finite.any(axis=1)
    base = np.arange(buckets) * size
    idx = np.sort(np.column_stack([base + lo, base + hi])[keep], axis=1).ravel()
    return t[idx], y[idx]


def _line(ax: Any, t: np.ndarray, y: np.ndarray, **kw: Any) -> None:
    tt, yy = _envelope(t, y)
    ax.plot(tt, yy, **kw)


def _events(ax: Any, run: RunData, label: bool = True) -> None:
    """Shade the moves, mark the payload changes."""
    for i, p in enumerate(q for q in run.plans if q.is_move):
        ax.axvspan(
            p.start,
            p.end,
            color="0.85",
            alpha=0.5,
            lw=0,
            label="move (planned)" if label and i == 0 else None,
        )
    for i, c in enumerate(run.payload_changes):
        ax.axvline(
            c.t,
            color="tab:green",
            linestyle="-.",
            linewidth=1.0,
            label="payload change" if label and i == 0 else None,
        )


def _hlines(
    ax: Any, value: float, text: str, style: dict[str, Any], symmetric: bool = True
) -> None:
    ax.axhline(value, label=text, **style)
    if symmetric:
        ax.axhline(-value, **style)


def _suffix(trace: Trace, many: bool) -> str:
    return f" ({trace.label})" if many else ""


# --- one axes per concern --------------------------------------------------------------------
def ax_angle(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig) -> None:
    many = len(traces) > 1
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.phi_d * DEG,
            color=tr.color if many else "k",
            linestyle="--",
            linewidth=1.0,
            label="reference phi_d" + _suffix(tr, many),
        )
        _line(
            ax,
            tr.s.t,
            tr.s.phi * DEG,
            color=tr.color,
            linewidth=1.4,
            label="link angle phi (true)" + _suffix(tr, many),
        )
    ax.set_ylabel("angle [deg]")
    ax.set_title("Link angle and reference")


def ax_error(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig) -> None:
    many = len(traces) > 1
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.error * DEG,
            color=tr.color,
            linewidth=1.0,
            label="phi - phi_d" + _suffix(tr, many),
        )
    spec = cfg.tracking_spec_deg
    peak = max(float(np.nanmax(np.abs(tr.s.error))) for tr in traces) * DEG
    if peak > 0.2 * spec:  # draw the requirement where it does not flatten the trace
        _hlines(ax, spec, f"+-{spec:g} deg requirement", LIMIT_STYLE)
    ax.set_ylabel("tracking error [deg]")
    ax.set_title(f"Tracking error (requirement +-{spec:g} deg)")


def ax_nut(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig) -> None:
    many = len(traces) > 1
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.a * 1e3,
            color=tr.color,
            linewidth=1.4,
            label="nut a" + _suffix(tr, many),
        )
        _line(
            ax,
            tr.s.t,
            tr.s.a_balance_estimate * 1e3,
            color=tr.color,
            linestyle="--",
            linewidth=1.0,
            label="balance point of the estimate" + _suffix(tr, many),
        )
    tr0 = traces[0]
    _line(
        ax,
        tr0.s.t,
        tr0.s.a_balance_true * 1e3,
        color="k",
        linestyle=":",
        linewidth=1.2,
        label="balance point of the true mass",
    )
    stops = cfg.plant.stops
    lo, hi = (
        np.nanmin([np.nanmin(tr.s.a) for tr in traces]),
        np.nanmax([np.nanmax(tr.s.a) for tr in traces]),
    )
    for value, text in ((stops.nut_min, "nut travel end"), (stops.nut_max, None)):
        if lo - 0.02 <= value <= hi + 0.02:
            ax.axhline(value * 1e3, label=text, **LIMIT_STYLE)
    ax.set_ylabel("nut position [mm]")
    ax.set_title("Nut position against the static balance point a* = m g l / (k r)")


def ax_voltage(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig, motor: int) -> None:
    many = len(traces) > 1
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.v_command[:, motor],
            color=tr.color,
            linewidth=1.2,
            label="commanded" + _suffix(tr, many),
        )
        if not many:
            _line(
                ax,
                tr.s.t,
                tr.s.v_applied[:, motor],
                color="tab:purple",
                linewidth=0.8,
                linestyle="--",
                label="applied by the amplifier",
            )
    v = cfg.plant.amplifier.max_voltage
    _hlines(ax, v, f"+-{v:g} V supply", LIMIT_STYLE)
    ax.set_ylabel(f"V_{'m' if motor == 0 else 'M'} [V]")
    ax.set_title(f"{MOTOR_NAMES[motor].capitalize()} motor voltage")


def ax_current(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig, motor: int) -> None:
    many = len(traces) > 1
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.current[:, motor],
            color=tr.color,
            linewidth=1.2,
            label="true current" + _suffix(tr, many),
        )
    amp = cfg.plant.amplifier
    _hlines(ax, amp.continuous_current, f"+-{amp.continuous_current:g} A continuous", LIMIT_STYLE)
    _hlines(
        ax,
        amp.surge_current,
        f"+-{amp.surge_current:g} A surge (<= {amp.surge_duration:g} s)",
        SURGE_STYLE,
    )
    tr0 = traces[0]
    lim = tr0.s.current_limit[:, motor]
    if np.any(np.isfinite(lim)) and np.nanmin(lim) < amp.surge_current:
        _line(ax, tr0.s.t, lim, color="tab:gray", linewidth=1.0, label="limit in force")
    ax.set_ylabel(f"I_{'m' if motor == 0 else 'M'} [A]")
    ax.set_title(f"{MOTOR_NAMES[motor].capitalize()} motor current")


def ax_speed(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig, motor: int) -> None:
    many = len(traces) > 1
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.speed[:, motor],
            color=tr.color,
            linewidth=1.2,
            label="motor speed" + _suffix(tr, many),
        )
    rated = (cfg.plant.micro, cfg.plant.macro)[motor].rated_speed
    _hlines(ax, rated, f"+-{rated:g} rad/s max. speed", LIMIT_STYLE)
    sym = "beta'" if motor == 0 else "theta'"
    ax.set_ylabel(f"{sym} [rad/s]")
    ax.set_title(f"{MOTOR_NAMES[motor].capitalize()} motor speed")


def ax_torque(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig, motor: int) -> None:
    many = len(traces) > 1
    for tr in traces:
        tau = tr.s.torque[:, motor]
        rms = float(np.sqrt(np.nanmean(tau**2)))
        _line(
            ax,
            tr.s.t,
            tau * 1e3,
            color=tr.color,
            linewidth=1.2,
            label=f"k I (RMS {rms * 1e3:.3g} mN m)" + _suffix(tr, many),
        )
    m = (cfg.plant.micro, cfg.plant.macro)[motor]
    f = cfg.peak_torque_factor
    _hlines(ax, m.rated_torque * 1e3, f"+-{m.rated_torque * 1e3:.3g} mN m continuous", LIMIT_STYLE)
    _hlines(ax, f * m.rated_torque * 1e3, f"+-{f:g} x continuous (peak)", SURGE_STYLE)
    ax.set_ylabel("torque [mN m]")
    ax.set_title(
        f"{MOTOR_NAMES[motor].capitalize()} motor torque k_{'i' if motor == 0 else 'I'}"
        f" I_{'m' if motor == 0 else 'M'}"
    )


def ax_mass(ax: Any, traces: Sequence[Trace], cfg: AnalysisConfig) -> None:
    many = len(traces) > 1
    tr0 = traces[0]
    band = cfg.mass_bands[0]
    ax.fill_between(
        tr0.s.t,
        tr0.s.m_true * (1 - band),
        tr0.s.m_true * (1 + band),
        color="tab:green",
        alpha=0.15,
        lw=0,
        label=f"+-{100 * band:g} % of the truth",
    )
    _line(ax, tr0.s.t, tr0.s.m_true, color="k", linewidth=1.2, linestyle=":", label="true payload")
    for tr in traces:
        _line(
            ax,
            tr.s.t,
            tr.s.m_hat,
            color=tr.color,
            linewidth=1.4,
            label="estimate m_hat" + _suffix(tr, many),
        )
    ax.set_ylabel("payload mass [kg]")
    ax.set_title("Payload mass estimate against the truth")


# --- figures ---------------------------------------------------------------------------------
AxFn = Callable[[Any, Sequence[Trace], AnalysisConfig], None]


def _finish(ax: Any, traces: Sequence[Trace], xlabel: bool = True) -> None:
    _events(ax, traces[0].run)
    ax.grid(True, alpha=0.3)
    if xlabel:
        ax.set_xlabel("time [s] (sim time)")
    ax.legend(loc="best", fontsize=7, framealpha=0.8)


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _figure_single(
    path: Path, traces: Sequence[Trace], cfg: AnalysisConfig, fn: AxFn, title: str
) -> Path:
    fig, ax = plt.subplots(figsize=(10, 4.2))
    fn(ax, traces, cfg)
    _finish(ax, traces)
    fig.suptitle(title, fontsize=9, color="0.3")
    return _save(fig, path)


def _figure_motors(
    path: Path, traces: Sequence[Trace], cfg: AnalysisConfig, fn: Callable[..., None], title: str
) -> Path:
    fig, axes = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for motor, ax in enumerate(axes):
        fn(ax, traces, cfg, motor)
        _finish(ax, traces, xlabel=motor == 1)
    fig.suptitle(title, fontsize=9, color="0.3")
    return _save(fig, path)


def _figures(traces: Sequence[Trace], out: Path, cfg: AnalysisConfig, prefix: str) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    src = "run " + " vs ".join(f"{t.label}" for t in traces)
    paths = [
        _figure_single(out / f"{prefix}01_angle.png", traces, cfg, ax_angle, src),
        _figure_single(out / f"{prefix}02_tracking_error.png", traces, cfg, ax_error, src),
        _figure_single(out / f"{prefix}03_nut_balance.png", traces, cfg, ax_nut, src),
        _figure_motors(out / f"{prefix}04_voltages.png", traces, cfg, ax_voltage, src),
        _figure_motors(out / f"{prefix}05_currents.png", traces, cfg, ax_current, src),
        _figure_motors(out / f"{prefix}06_speeds.png", traces, cfg, ax_speed, src),
        _figure_motors(out / f"{prefix}07_torques.png", traces, cfg, ax_torque, src),
        _figure_single(out / f"{prefix}08_mass_estimate.png", traces, cfg, ax_mass, src),
    ]
    # the report's figure 5-1: all responses of the system on one page
    fig, axes = plt.subplots(5, 2, figsize=(13, 15), sharex=True)
    ax_angle(axes[0, 0], traces, cfg)
    ax_nut(axes[0, 1], traces, cfg)
    for motor in (0, 1):
        ax_voltage(axes[1, motor], traces, cfg, motor)
        ax_current(axes[2, motor], traces, cfg, motor)
        ax_speed(axes[3, motor], traces, cfg, motor)
        ax_torque(axes[4, motor], traces, cfg, motor)
    for i, ax in enumerate(axes.flat):
        _finish(ax, traces, xlabel=i >= 8)
    fig.suptitle(f"Responses of the system (report figure 5-1): {src}", fontsize=11)
    paths.append(_save(fig, out / f"{prefix}fig5_1_responses.png"))
    # figure 5-2: tracking error and estimated mass
    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    ax_error(axes[0], traces, cfg)
    ax_mass(axes[1], traces, cfg)
    _finish(axes[0], traces, xlabel=False)
    _finish(axes[1], traces)
    fig.suptitle(f"Tracking error and estimated mass (report figure 5-2): {src}", fontsize=11)
    paths.append(_save(fig, out / f"{prefix}fig5_2_error_mass.png"))
    return paths


def make_plots(
    run: RunData,
    out_dir: str | Path,
    config: AnalysisConfig | None = None,
    label: str | None = None,
) -> list[Path]:
    """The figures of one run (see the module docstring) in ``out_dir``; returns their paths."""
    cfg = (config or AnalysisConfig()).for_run(run)
    trace = Trace(run, signals(run, cfg), label or Path(run.source).name, COLORS[0])
    return _figures([trace], Path(out_dir), cfg, "")


def compare_plots(
    run_a: RunData,
    run_b: RunData,
    out_dir: str | Path,
    names: Sequence[str] = ("A", "B"),
    config: AnalysisConfig | None = None,
) -> list[Path]:
    """The same figures with both runs overlaid (``compare_*.png``); returns their paths."""
    base = config or AnalysisConfig()
    cfg = base.for_run(run_a)  # (limits and stops drawn: run A's arm)
    traces = [
        Trace(r, signals(r, base), n, c)
        for r, n, c in zip((run_a, run_b), names, COLORS, strict=True)
    ]
    return _figures(traces, Path(out_dir), cfg, "compare_")
