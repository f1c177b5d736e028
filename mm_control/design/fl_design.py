"""Design to config: pole placement for the feedback-linearization servo loops, checked on the
sampled loop, and handed over as a controller config.

**Placement.** Per axis, the error dynamics e'' + c1 e' + c0 e = 0 (``feedback_linearization_
loop``) get a desired 2 % settling time T_s and damping zeta (lambda = 0):

    w_n = 4 / (zeta T_s),   K_p = c0 = w_n^2,   K_d = c1 = 2 zeta w_n

(4 / (zeta w_n) is the 2 % envelope's time of a second-order pair). The design is then
analysed as the shipped loops are: the plant linearized at the operating point, the law
linearized there, continuous, sampled with the zero-order hold in lockstep and with the
one-period delay of real time; per command the margins and the sensitivity peaks

    M_s = max |1 / (1 + L)|,   M_t = max |L / (1 + L)|     (L: the loop broken at V_m / V_M)

on the frequency grid of the margins (to the Nyquist frequency when sampled).

**Hand-over.** ``export_config`` writes a controller parameter file (``/**:
ros__parameters:``, nested as config/controllers.yaml, every field of the configuration) that
the nodes, ``mm_arm run`` and ``mm_arm score`` run as it is.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mm_control.design.feedback_linearization_loop import FLAnalysis, analyse
from mm_control.design.frequency import frequency_grid, loop_response
from mm_control.laws.controller_config import ControllerConfig
from mm_control.laws.feedback_linearization import AxisGains
from mm_msgs_py.dotted import flatten
from mm_msgs_py.validation import ParameterError


@dataclass(frozen=True)
class AxisSpec:
    """What is asked of one axis: 2 % settling time [s] and damping."""

    settling_time: float
    damping: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.settling_time) and 1e-3 <= self.settling_time <= 100.0):
            raise ParameterError(
                f"settling time {self.settling_time!r} s is outside [0.001, 100] s"
            )
        if not (math.isfinite(self.damping) and 0.05 <= self.damping <= 5.0):
            raise ParameterError(f"damping {self.damping!r} is outside [0.05, 5]")


def place(spec: AxisSpec) -> AxisGains:
    """K_p, K_d (lambda = 0) that put the error poles at w_n = 4/(zeta T_s), zeta."""
    wn = 4.0 / (spec.damping * spec.settling_time)
    return AxisGains(kp=wn * wn, kd=2.0 * spec.damping * wn, lam=0.0)


def designed_config(
    base: ControllerConfig, micro: AxisSpec | None, macro: AxisSpec | None
) -> ControllerConfig:
    """``base`` (feedback linearization) with the placed gains of the axes asked for."""
    if base.law != "feedback_linearization":
        raise ParameterError(f"the design places feedback-linearization gains, not {base.law!r}")
    config = base
    if micro is not None:
        config = dataclasses.replace(
            config, tracking=dataclasses.replace(config.tracking, gains=place(micro))
        )
    if macro is not None:
        config = dataclasses.replace(
            config, balancing=dataclasses.replace(config.balancing, gains=place(macro))
        )
    return config


def sensitivity_peaks(loop: Any) -> tuple[float, float]:
    """(M_s, M_t) of a SISO loop L on the margins' frequency grid."""
    dt = loop.dt if getattr(loop, "dt", 0) not in (0, None, True) else None
    L = loop_response(loop, frequency_grid(dt))
    S = 1.0 / (1.0 + L)
    return float(np.max(np.abs(S))), float(np.max(np.abs(L * S)))


def design_report(an: FLAnalysis) -> dict[str, Any]:
    """Gains, error poles and, per loop kind and command, poles, margins and M_s / M_t."""
    out: dict[str, Any] = {
        "gains": {
            axis: dataclasses.asdict(ed.gains) | {"wn": ed.natural_frequency, "zeta": ed.damping}
            for axis, ed in an.error_dynamics.items()
        },
        "loops": [],
    }
    for loop in an.loops:
        entry: dict[str, Any] = {
            "kind": loop.kind,
            "stable": loop.stable,
            "slowest_pole": complex(loop.poles[0]),
            "settling_estimate_s": loop.settling_estimate,
        }
        for name, m in loop.margins.items():
            ms, mt = sensitivity_peaks(loop.broken[name])
            entry[name] = {
                "gain_margin_db": m.gain_margin_db,
                "phase_margin_deg": m.phase_margin_deg,
                "delay_margin_s": m.delay_margin,
                "Ms": ms,
                "Mt": mt,
            }
        out["loops"].append(entry)
    return out


def design_text(report: dict[str, Any]) -> str:
    lines = ["Design (pole placement of the FL servo loops, lambda = 0):"]
    for axis, g in report["gains"].items():
        lines.append(
            f"  {axis}: K_p = {g['kp']:.6g} 1/s^2, K_d = {g['kd']:.6g} 1/s "
            f"(w_n = {g['wn']:.4g} rad/s, zeta = {g['zeta']:.3g})"
        )
    lines.append("  loop        command  GM [dB]  PM [deg]  delay margin [ms]    Ms     Mt")
    for loop in report["loops"]:
        for name in ("V_m", "V_M"):
            e = loop[name]
            lines.append(
                f"  {loop['kind']:10s}  {name:7s}  {e['gain_margin_db']:7.2f}  "
                f"{e['phase_margin_deg']:8.2f}  {1e3 * e['delay_margin_s']:17.3f}  "
                f"{e['Ms']:5.2f}  {e['Mt']:5.2f}"
            )
        if not loop["stable"]:
            lines.append(f"  {loop['kind']}: UNSTABLE")
    return "\n".join(lines)


def _nested(values: dict[str, Any]) -> dict[str, Any]:
    tree: dict[str, Any] = {}
    for dotted, value in values.items():
        node = tree
        *heads, leaf = dotted.split(".")
        for h in heads:
            node = node.setdefault(h, {})
        node[leaf] = value
    return tree


def export_config(config: ControllerConfig, period: float, path: Path, note: str = "") -> Path:
    """A controller parameter file of ``config`` (every field; ``control_period``)."""
    values = {**flatten(config), "control_period": period}
    body = yaml.safe_dump({"/**": {"ros__parameters": _nested(values)}}, sort_keys=False)
    header = "".join(f"# {line}\n" for line in note.splitlines()) if note else ""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + body)
    return path


def design(
    base: ControllerConfig,
    period: float,
    mass: float,
    phi: float,
    micro: AxisSpec | None,
    macro: AxisSpec | None,
    electrical: str = "quasi_static",
) -> tuple[ControllerConfig, FLAnalysis, dict[str, Any]]:
    """The designed configuration, its analysis at (mass, phi) and the report."""
    config = designed_config(base, micro, macro)
    an = analyse(config, period, mass, phi, electrical, "design")
    return config, an, design_report(an)


__all__ = [
    "AxisSpec",
    "design",
    "design_report",
    "design_text",
    "designed_config",
    "export_config",
    "place",
    "sensitivity_peaks",
]


def frequency_figure(an: FLAnalysis, path: Path) -> Path:
    """Bode (magnitude, phase) and Nyquist of the loop broken at V_m and at V_M: continuous,
    lockstep (ZOH) and real time (ZOH and the one-period delay)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(11, 10))
    for col, name in enumerate(("V_m", "V_M")):
        for loop in an.loops:
            L_sys = loop.broken[name]
            dt = loop.period
            w = frequency_grid(dt)[::20]
            L = loop_response(L_sys, w)
            label = loop.kind
            axes[0][col].semilogx(w, 20 * np.log10(np.abs(L)), label=label, lw=1)
            axes[1][col].semilogx(w, np.degrees(np.unwrap(np.angle(L))), label=label, lw=1)
            axes[2][col].plot(L.real, L.imag, label=label, lw=1)
        m = an.loops[-1].margins[name]
        axes[0][col].set_title(
            f"L at {name} ({an.name}): real time GM {m.gain_margin_db:.2f} dB, "
            f"PM {m.phase_margin_deg:.1f} deg",
            fontsize=9,
        )
        axes[0][col].set_ylabel("|L| [dB]")
        axes[1][col].set_ylabel("phase [deg]")
        axes[1][col].set_xlabel("w [rad/s]")
        ax = axes[2][col]
        ax.plot([-1], [0], "r+", ms=12)
        theta = np.linspace(0, 2 * np.pi, 200)
        ax.plot(-1 + np.cos(theta), np.sin(theta), "r:", lw=0.6)  # |1 + L| = 1: M_s = 1
        ax.set_xlim(-3, 1.5)
        ax.set_ylim(-2.5, 2.5)
        ax.set_aspect("equal")
        ax.set_xlabel("Re L")
        ax.set_ylabel("Im L")
        for a in axes[:, col]:
            a.grid(True, alpha=0.3)
        axes[0][col].legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
