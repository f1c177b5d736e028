"""What an identification writes: the JSON report, the fitted params file, the figures.

report(ident, validation) -> dict         the JSON (``parameters``, ``correlations``,
                                          ``fit``, ``validation``, ``bags``, ``segments``)
write_params_file(ident, path)            an ``mm_plant --params-file`` file whose
                                          ``ros__parameters`` mapping (dotted names) is
                                          also a scenario's ``plant.physics``
write_plots(ident, directory)             measured vs twin, residuals, parameter bars
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mm_control.identification.parameters import PAYLOAD
from mm_control.identification.session import Identification
from mm_msgs_py.dotted import flatten
from mm_sim.model.plant_parameters import PHYSICS


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def report(ident: Identification, validation: dict[str, Any] | None = None) -> dict[str, Any]:
    fit, problem = ident.fit, ident.problem
    parameters = {}
    for p in problem.params:
        parameters[p.label] = {
            "value": fit.values[p.label],
            "std": _finite(fit.std[p.label]),
            "initial": p.initial,
            "bounds": [p.low, p.high],
            "scale": "log" if p.log else "linear",
        }
    held = {
        name: value
        for name, value in flatten(problem.base).items()
        if name in PHYSICS and name not in {p.name for p in problem.params}
    }
    return {
        "parameters": parameters,
        "correlations": {
            "labels": fit.labels,
            "matrix": [[round(float(c), 6) for c in row] for row in fit.correlation],
        },
        "warnings": fit.warnings,
        "fit": {
            "status": fit.status,
            "residual_variance": fit.residual_variance,
            "residuals": fit.rows,
            "cost": fit.cost,
            "rms_micro_counts": fit.rms_counts[0],
            "rms_macro_counts": fit.rms_counts[1],
            "rms_micro_current_A": fit.rms_current[0],
            "rms_macro_current_A": fit.rms_current[1],
            "windows": len(problem.windows),
            "window_s": ident.options.window,
            "jacobians": fit.iterations,
            "evaluations": fit.evaluations,
            "timing_s": ident.timing,
            "noise": {
                "counts": float(problem.sigma[0]),
                "current_A": float(problem.sigma[2]),
            },
        },
        "validation": validation,
        "bags": [
            {
                "path": r.source,
                "namespace": r.namespace,
                "duration_s": r.duration,
                "notes": r.notes,
            }
            for r in ident.runs
        ],
        "segments": [
            {
                "bag": ident.runs[s.run].source,
                "t0": float(ident.runs[s.run].t[s.k0]),
                "t1": float(ident.runs[s.run].t[s.k1 - 1]),
                "payload_mass": ident.payloads[s.group],
            }
            for s in ident.segments
        ],
        "held": held,
    }


def write_json(data: dict[str, Any], path: str | Path) -> None:
    Path(path).write_text(json.dumps(data, indent=2, default=float) + "\n")


def write_params_file(ident: Identification, path: str | Path) -> None:
    """The fitted twin as mm_plant parameters: every physics value that differs from the
    report's (fitted, fixed or from --initial), the payload of the last segment."""
    defaults = flatten(type(ident.fitted)())
    physics = {
        name: value
        for name, value in flatten(ident.fitted).items()
        if name in PHYSICS and value != defaults[name]
    }
    for p in ident.problem.params:  # fitted ones always (also if equal to the report's)
        if p.name != PAYLOAD:
            physics[p.name] = ident.fit.values[p.label]
    lines = [
        "# The twin fitted by `mm_arm identify` (docs/identification.md).",
        "#   mm_plant --ros-args --params-file THIS_FILE",
        "# The ros__parameters mapping below, without payload_mass, is a scenario's",
        "# plant.physics. Fitted payloads per segment: "
        + ", ".join(f"{m:.4g} kg" for m in ident.payloads),
    ]
    body = {"/**/mm_plant": {"ros__parameters": {**physics, PAYLOAD: ident.payloads[-1]}}}
    Path(path).write_text("\n".join(lines) + "\n" + yaml.safe_dump(body, sort_keys=False))


def read_params_file(path: str | Path) -> dict[str, Any]:
    """The physics values of a params file (``--initial``): an mm_plant params file
    (``node: ros__parameters: {...}``), a scenario (``plant: physics:``) or a flat mapping."""
    raw = yaml.safe_load(Path(path).read_text()) or {}
    if isinstance(raw, dict) and "plant" in raw and isinstance(raw["plant"], dict):
        raw = raw["plant"].get("physics", {}) or {}
    for value in list(raw.values()) if isinstance(raw, dict) else []:
        if isinstance(value, dict) and "ros__parameters" in value:
            raw = value["ros__parameters"]
            break
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: not a params file (a mapping of dotted physics names)")
    flat: dict[str, Any] = {}

    def walk(prefix: str, node: Any) -> None:
        for key, value in node.items():
            name = f"{prefix}{key}"
            if isinstance(value, dict):
                walk(name + ".", value)
            else:
                flat[name] = value

    walk("", raw)
    return flat


def write_plots(ident: Identification, directory: str | Path) -> list[Path]:
    """Measured vs twin (counts and currents) over the first windows, the weighted
    residuals, the parameters relative to their initial values with 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mm_control.identification.problem import inline_map

    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    problem, fit = ident.problem, ident.fit
    preds = problem.predictions([fit.z], inline_map, 1)[0]
    paths = []
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    labels = ("micro counts", "macro counts", "micro current [A]", "macro current [A]")
    shown = 0.0
    for w, pred, meas in zip(problem.windows, preds, problem.measured, strict=True):
        t = ident.runs[w.run].t[w.k0 : w.k0 + w.n]
        for c, ax in enumerate(axes):
            ax.plot(t, meas[:, c], color="0.6", lw=0.8)
            ax.plot(t, pred[:, c], color="C0", lw=0.8)
        shown += w.n * problem.base.control_period
        if shown >= 3.0:
            break
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
    axes[0].legend(["measured", "twin (fitted)"], loc="best")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    paths.append(out_dir / "measured_vs_twin.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True)
    for w, pred, meas in zip(problem.windows, preds, problem.measured, strict=True):
        t = ident.runs[w.run].t[w.k0 : w.k0 + w.n]
        r = (pred - meas) / problem.sigma
        for c, ax in enumerate(axes):
            ax.plot(t, r[:, c], color="C1", lw=0.5)
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(f"{label.split(' [')[0]}\n/ noise")
    axes[-1].set_xlabel("t [s]")
    fig.tight_layout()
    paths.append(out_dir / "residuals.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(10, 4.5))
    names = [p.label for p in problem.params]
    rel = [
        fit.values[n] / p.initial if p.initial else np.nan
        for n, p in zip(names, problem.params, strict=True)
    ]
    err = [
        1.96 * fit.std[n] / p.initial if p.initial else np.nan
        for n, p in zip(names, problem.params, strict=True)
    ]
    ax.bar(range(len(names)), rel, yerr=np.nan_to_num(err, posinf=0.0), capsize=4, color="C0")
    ax.axhline(1.0, color="0.4", lw=0.8)
    ax.set_xticks(range(len(names)), names, rotation=35, ha="right", fontsize=8)
    ax.set_ylabel("fitted / initial (95 % interval)")
    fig.tight_layout()
    paths.append(out_dir / "parameters.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


__all__ = ["read_params_file", "report", "write_json", "write_params_file", "write_plots"]
