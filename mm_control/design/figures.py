"""The report's chapter-3 figures recomputed (matplotlib, Agg, PNG), one function per figure,
each titled with the report's figure number; and the figures of one operating point.

    figure_3_2   root locus of G(s) C_M(s), the 1.5 s settling boundary, k_p = 0.3
    figure_3_3   the closed-loop poles over 30..150 deg x 0.35..2 kg
    figure_3_4   step responses: linear and nonlinear eq. 3-1, linear full model, emulator
    figure_3_10  Bode plots and steps of Tracking/Compensating, C_m = 7 (0.3 s + 1)
    figure_3_11  the same with C_m = 70 (0.3 s + 1)
    figure_3_16  characteristic loci of Balancing/Tracking and the Nyquist count
    figure_3_19  step responses of the three schemes with table 3-3's gains
    equilibria_figure, fl_loop_figure   (``mm_arm linear --plots``)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import control as ct
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from mm_control.design import chapter3, response_check, schemes
from mm_control.design.feedback_linearization_loop import FLAnalysis, MismatchCase
from mm_control.design.frequency import evaluate
from mm_control.design.linearization import DEG, OperatingPoint
from mm_control.design.stability import StabilityResult

DPI = 110
STEP_COLORS = {
    response_check.SIMPLIFIED_LINEAR: "tab:blue",
    response_check.SIMPLIFIED_NONLINEAR: "tab:cyan",
    response_check.FULL_LINEAR: "tab:orange",
    response_check.EMULATOR: "black",
}


def save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _where(op: OperatingPoint) -> str:
    return f"{op.phi_deg:g} deg, {op.mass:g} kg"


def _boundary(ax, x: float) -> None:
    ax.axvline(x, color="tab:blue", ls=":", lw=1.5, label=f"1.5 s settling: Re(s) = {x:.2f}")


def figure_3_2(op: OperatingPoint | None = None) -> Figure:
    rl = chapter3.root_locus(op)
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for branch in range(rl.loci.shape[1]):
        ax.plot(rl.loci[:, branch].real, rl.loci[:, branch].imag, color="0.3", lw=1.2)
    ax.plot([0, 0], [0, 0], "kx", ms=9, label="open-loop poles (double, s = 0)")
    ax.plot([-1 / rl.ratio], [0], "ko", mfc="none", ms=8, label=f"zero s = {-1 / rl.ratio:.2f}")
    d = rl.design_poles
    ax.plot(
        d.real, d.imag, "r*", ms=13, label="k_p = 0.3: " + ", ".join(f"{p.real:.2f}" for p in d)
    )
    _boundary(ax, rl.boundary)
    ax.set_xlim(-20, 2)
    ax.set_ylim(-8, 8)
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    title = f"Figure 3-2: root locus of G(s) C_M(s), C_M = -k_p (0.3 s + 1), {_where(rl.op)}"
    if chapter3.nut_has_no_lever(rl.op):
        title += "\nno lever of the nut at this angle: G(s) = 0, both poles at s = 0 for every k_p"
    ax.set_title(title)
    return fig


def figure_3_3() -> Figure:
    pm = chapter3.pole_map()
    fig, ax = plt.subplots(figsize=(8, 5.5))
    flat = pm.poles.ravel()
    ax.plot(flat.real, flat.imag, ".", color="0.5", ms=5, label="30..150 deg x 0.35..2 kg")
    blue, red = pm.at(90 * DEG, 0.35), pm.at(30 * DEG, 2.0)
    ax.plot(blue.real, blue.imag, "b*", ms=13, label="90 deg, 0.35 kg")
    ax.plot(red.real, red.imag, "r*", ms=13, label="30 deg, 2 kg")
    _boundary(ax, chapter3.settling_boundary())
    ax.set_xlim(-80, 2)
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    best, worst = pm.settling_range
    ax.set_title(
        "Figure 3-3: closed-loop poles of the PD (k_p = 0.3) over the workspace\n"
        f"all stable: {pm.all_stable}; settling estimate 4/sigma {best:.2f}..{worst:.2f} s"
    )
    return fig


def figure_3_4(comparisons: Sequence[response_check.StepComparison] | None = None) -> Figure:
    if comparisons is None:
        comparisons = [
            response_check.figure_3_4_comparison(phi0=a * DEG) for a in (30.0, 60.0, 90.0, 120.0)
        ]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), sharex=True)
    for ax, comp in zip(axes.ravel(), comparisons, strict=False):
        for label, phi in comp.curves.items():
            ls = "--" if "nonlinear eq" in label else "-"
            ax.plot(
                comp.t, (phi - comp.op.phi) / DEG, ls, color=STEP_COLORS.get(label), label=label
            )
        diff = comp.relative_difference(response_check.FULL_LINEAR, response_check.EMULATOR)
        ax.set_title(
            f"from {comp.op.phi_deg:g} deg, {comp.op.mass:g} kg: linear full vs emulator "
            f"{100 * diff:.1f} % of the step",
            fontsize=9,
        )
        ax.set_ylabel("phi - phi_0 [deg]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Figure 3-4: linear model + PD and nonlinear model + PD (k_p = 0.3), 5 deg steps")
    fig.tight_layout()
    return fig


def _clip_kick(ax, t: np.ndarray, y: np.ndarray, after: float = 0.05) -> None:
    """y limits from t > ``after``: the derivative's impulse at the step stays off the scale."""
    rest = y[t > after]
    lo, hi = float(np.min(rest)), float(np.max(rest))
    pad = 0.1 * (hi - lo) or 1.0
    ax.set_ylim(lo - pad, hi + pad)


def _bode_rows(axes, systems: dict[str, ct.LTI], omega: np.ndarray) -> None:
    for label, sys in systems.items():
        resp = evaluate(sys, 1j * omega)[:, 0, 0]
        axes[0].semilogx(omega, 20 * np.log10(np.abs(resp)), label=label)
        axes[1].semilogx(omega, np.degrees(np.unwrap(np.angle(resp))), label=label)
    axes[0].set_ylabel("magnitude [dB]")
    axes[1].set_ylabel("phase [deg]")
    axes[1].set_xlabel("w [rad/s]")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7)


def _tc_figure(number: str, gains: tuple) -> Figure:
    loop = schemes.scheme_loop("tracking_compensating", gains)
    omega = np.logspace(-2, 3, 800)
    P = loop.plant
    cm, cM = schemes.pid_tf(loop.micro), schemes.pid_tf(loop.macro)
    systems = {
        "closed loop phi/phi_d": loop.closed[0, 0],
        "L_m = (phi/tau) C_m": ct.series(ct.ss(cm), P[0, 0]),
        "L_M = (phi/F) C_M": ct.series(ct.ss(cM), P[0, 1]),
        "L = L_m + L_M": loop.loop[0, 0],
    }
    fig = plt.figure(figsize=(13, 7.5))
    grid = fig.add_gridspec(2, 2)
    bode = [fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0])]
    _bode_rows(bode, systems, omega)
    t = np.linspace(0, 6, 3001)
    resp = ct.step_response(loop.closed, T=t)
    step_ax = fig.add_subplot(grid[0, 1])
    step_ax.plot(t, schemes.STEP * resp.outputs[0, 0] / DEG, label="phi [deg]")
    step_ax.set_ylabel("phi [deg] (step pi/6)")
    step_ax.grid(alpha=0.3)
    nut_ax = fig.add_subplot(grid[1, 1], sharex=step_ax)
    nut = schemes.STEP * resp.outputs[1, 0] * 1e3
    nut_ax.plot(t, nut, color="tab:orange")
    _clip_kick(nut_ax, t, nut)
    nut_ax.set_ylabel("a - a* [mm] (the derivative's kick at t = 0 off the scale)")
    nut_ax.set_xlabel("t [s]")
    nut_ax.grid(alpha=0.3)
    m = loop.margins["e_phi"]
    fig.suptitle(
        f"Figure {number}: Bode plot and step response, Tracking/Compensating, {loop.describe()}\n"
        f"L at e_phi: phase margin {m.phase_margin_deg:.1f} deg at {m.gain_crossover:.1f} rad/s, "
        f"lower gain margin {m.lower_gain_margin_db:.1f} dB; "
        f"step: settling {loop.step.settling_time:.2f} s, "
        f"overshoot {loop.step.overshoot:.1f} %"
    )
    fig.tight_layout()
    return fig


def figure_3_10() -> Figure:
    return _tc_figure("3-10", schemes.FIGURE_3_10)


def figure_3_11() -> Figure:
    return _tc_figure("3-11", schemes.FIGURE_3_11)


def figure_3_16(gains: str = "section") -> Figure:
    loop = schemes.scheme_loop("balancing_tracking", gains)
    omega = np.logspace(-3, 4, 6000)
    loci = schemes.characteristic_loci(loop.loop, omega)
    fig, axes = plt.subplots(1, 2, figsize=(13, 6))
    for ax, lim in zip(axes, (12.0, 2.5), strict=True):
        for i in range(loci.shape[1]):
            ax.plot(
                loci[:, i].real, loci[:, i].imag, lw=1.3, label=f"lambda_{i + 1}(L(jw)), w > 0"
            )
            ax.plot(loci[:, i].real, -loci[:, i].imag, ":", lw=1.0, color="0.5")
        ax.plot([-1], [0], "r+", ms=14, mew=2, label="-1")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_xlabel("Re")
        ax.set_ylabel("Im")
    axes[0].plot([], [], ":", color="0.5", label="w < 0 (mirror)")
    axes[0].legend(fontsize=8)
    axes[1].text(
        0.02,
        0.02,
        "the loci run to infinity as w -> 0 (the PID's integrators);\n"
        "the indentation around s = 0 closes them by a large arc",
        transform=axes[1].transAxes,
        fontsize=8,
    )
    ny = loop.nyquist
    fig.suptitle(
        f"Figure 3-16: characteristic loci, Balancing/Tracking, {loop.describe()}\n"
        f"P = {ny.open_loop_rhp_poles} RHP pole(s) of L, N = {ny.clockwise_encirclements} "
        f"clockwise encirclement(s) of -1, Z = N + P = {ny.predicted_rhp_poles} "
        f"(closed-loop RHP poles: {ny.closed_loop_rhp_poles})"
    )
    fig.tight_layout()
    return fig


def figure_3_19(gains: str = "3-3") -> Figure:
    t = np.linspace(0, 6, 3001)
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    nut: list[np.ndarray] = []
    torque: list[np.ndarray] = []
    for scheme in schemes.SCHEMES:
        loop = schemes.scheme_loop(scheme, gains)
        y = ct.step_response(loop.closed, T=t).outputs
        u = ct.step_response(loop.effort, T=t).outputs
        label = f"{scheme}: {loop.describe()}"
        axes[0].plot(t, schemes.STEP * y[0, 0] / DEG, label=label)
        axes[1].plot(t, schemes.STEP * y[1, 0] * 1e3)
        axes[2].plot(t, schemes.STEP * u[0, 0])
        nut.append(schemes.STEP * y[1, 0] * 1e3)
        torque.append(schemes.STEP * u[0, 0])
    for ax, ys in ((axes[1], nut), (axes[2], torque)):
        _clip_kick(ax, np.tile(t, len(ys)), np.concatenate(ys))
    labels = ("phi - phi_0 [deg]", "a - a* [mm]", "tau [N m] (kicks at t = 0 off the scale)")
    for ax, lab in zip(axes, labels, strict=True):
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
    axes[2].set_xlabel("t [s]")
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"Figure 3-19: step responses (pi/6) of the three schemes, table {gains} gains, "
        "60 deg, 1 kg"
    )
    fig.tight_layout()
    return fig


REPORT_FIGURES = {
    "figure_3_2_root_locus.png": figure_3_2,
    "figure_3_3_pole_map.png": figure_3_3,
    "figure_3_4_linear_vs_nonlinear.png": figure_3_4,
    "figure_3_10_bode_tc_7.png": figure_3_10,
    "figure_3_11_bode_tc_70.png": figure_3_11,
    "figure_3_16_characteristic_loci.png": figure_3_16,
    "figure_3_19_scheme_steps.png": figure_3_19,
}


def write_report_figures(out_dir: str | Path) -> list[Path]:
    out = Path(out_dir)
    return [save(make(), out / name) for name, make in REPORT_FIGURES.items()]


# --- one operating point -------------------------------------------------------------------
def equilibria_figure(results: Sequence[StabilityResult]) -> Figure:
    variants = list(dict.fromkeys(r.variant for r in results))
    labels = list(dict.fromkeys(r.case.label for r in results))
    fig, axes = plt.subplots(len(variants), 1, figsize=(11, 2.1 * len(variants) + 1), sharex=True)
    axes = np.atleast_1d(axes)
    colors = {
        "asymptotically stable": "tab:green",
        "marginally stable": "tab:orange",
        "unstable": "tab:red",
    }
    for ax, variant in zip(axes, variants, strict=True):
        for r in (r for r in results if r.variant == variant):
            y = labels.index(r.case.label)
            ax.plot(
                r.eigenvalues.real,
                [y] * len(r.eigenvalues),
                "o",
                color=colors[r.classification],
                ms=5,
            )
        ax.set_yticks(range(len(labels)), [lab[:64] for lab in labels], fontsize=6)
        ax.axvline(0, color="0.3", lw=0.8)
        ax.set_xscale("symlog", linthresh=0.01)
        ax.set_title(variant, fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(
        "Re(eigenvalue) [1/s] (green: asymptotically stable, orange: marginal, red: unstable)"
    )
    fig.suptitle(
        "Report section 2-5: the open-loop equilibria, eigenvalues of the linearized models"
    )
    fig.tight_layout()
    return fig


def fl_loop_figure(analysis: FLAnalysis, mismatch: Sequence[MismatchCase] = ()) -> Figure:
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5))
    ax = axes[0]
    for name, ed in analysis.error_dynamics.items():
        ax.plot(
            ed.poles.real,
            ed.poles.imag,
            "k*",
            ms=12,
            label="error dynamics" if name == "micro" else None,
        )
    for loop, mark in zip(analysis.loops, ("o", "x", "+"), strict=True):
        p = loop.poles[np.abs(loop.poles) < 300]
        ax.plot(p.real, p.imag, mark, ms=9, mfc="none", label=f"{loop.kind}")
    ax.set_xlabel("Re(s) [1/s]")
    ax.set_ylabel("Im(s) [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("closed-loop poles (|s| < 300 1/s)", fontsize=9)
    ax = axes[1]
    for case in mismatch:
        ax.plot(
            case.predicted_pair.real,
            case.predicted_pair.imag,
            "o",
            ms=6,
            label=f"m = {case.mass:g}, m_hat = {case.m_hat:g}: e = {case.error_deg:.2f} deg",
        )
    ax.set_xlabel("Re(s) [1/s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    ax.set_title("micro pair with a payload mismatch (continuous)", fontsize=9)
    t = analysis.config.tracking.gains
    fig.suptitle(
        f"Feedback linearization loop, {analysis.name}: micro K_p = {t.kp:g}, K_d = {t.kd:g}, "
        f"lambda = {t.lam:g}, {_where(analysis.op)}"
    )
    fig.tight_layout()
    return fig
