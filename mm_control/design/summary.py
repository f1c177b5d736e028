"""The sections of the ``mm_arm linear`` table, each as (text, JSON-ready data).

    equilibrium_section   the equilibrium at (m, phi, a) and its eigenvalues, nut held / free
    section_2_5           the report's three sets of equilibria at that payload
    chapter3_section      chapter 3 at (m, phi): transfer functions, section 3-2's PD against
                          the design claim, root locus, pole map, the nine scheme loops
    fl_section            one controller file's feedback-linearization loop

Numbers are printed with 3-4 significant digits; poles slowest first, a conjugate pair once
as a+-bj. ``json_document`` turns complex numbers into [re, im] and non-finite floats into
null, listing each one's place and value under ``non_finite`` (strict JSON).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mm_control.design import chapter3, schemes, stability
from mm_control.design.feedback_linearization_loop import (
    analyse,
    load_controller_config,
    mismatch_cases,
)
from mm_control.design.frequency import Margins
from mm_control.design.linearization import DEG, Equilibrium, linearize
from mm_sim.model.params import PlantParams


# --- formatting ----------------------------------------------------------------------------
def fmt(x: float, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "inf" if x == math.inf else ("-inf" if x == -math.inf else "-")
    return f"{x:.{digits}g}"


def fmt_poles(values: Sequence[complex], limit: int = 4) -> str:
    """Slowest first, a conjugate pair once as a+-bj (a repeated real pole twice)."""
    out: list[str] = []
    pending: list[complex] = []  # conjugates still to come
    for z in values:
        tol = 1e-4 * max(1.0, abs(z))
        match = [p for p in pending if abs(z - p) <= tol]
        if match:
            pending.remove(match[0])
            continue
        if abs(z.imag) > tol:
            out.append(f"{z.real:.4g}±{abs(z.imag):.3g}j")
            pending.append(np.conj(z))
        else:
            out.append(f"{z.real:.4g}")
        if len(out) == limit:
            break
    return ", ".join(out)


def fmt_margins(m: Margins, short: bool = False) -> str:
    """Gain margin (and the lower one of an open-loop unstable loop), phase and delay margin."""
    gm = fmt(m.gain_margin_db)
    if math.isfinite(m.lower_gain_margin_db):
        gm += (
            f"/{fmt(m.lower_gain_margin_db)}"
            if short
            else f" (lower {fmt(m.lower_gain_margin_db)})"
        )
    if short:
        return f"GM {gm} dB, PM {fmt(m.phase_margin_deg)}, {fmt(m.delay_margin * 1e3)} ms"
    return f"GM {gm} dB, PM {fmt(m.phase_margin_deg)} deg, delay {fmt(m.delay_margin * 1e3)} ms"


def table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]

    def line(cells: Sequence[str]) -> str:
        return " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True))

    return "\n".join([line(headers), "-+-".join("-" * w for w in widths), *map(line, rows)])


def json_value(x: Any, path: str = "", non_finite: dict[str, str] | None = None) -> Any:
    """``x`` as strict JSON values: complex numbers as [re, im], arrays as lists, and a
    non-finite float as null, its JSON Pointer (RFC 6901) and its value ("inf", "-inf",
    "nan") recorded in ``non_finite`` when given."""
    if isinstance(x, complex | np.complexfloating):
        return [
            json_value(float(x.real), f"{path}/0", non_finite),
            json_value(float(x.imag), f"{path}/1", non_finite),
        ]
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, list | tuple):
        return [json_value(v, f"{path}/{i}", non_finite) for i, v in enumerate(x)]
    if isinstance(x, dict):
        return {
            k: json_value(v, f"{path}/{_pointer_token(str(k))}", non_finite) for k, v in x.items()
        }
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        if math.isfinite(x):
            return float(x)
        if non_finite is not None:
            non_finite[path] = "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")
        return None
    return x


def _pointer_token(key: str) -> str:
    return key.replace("~", "~0").replace("/", "~1")


NON_FINITE_NOTE = (
    "JSON has no inf or NaN: such numbers are null here, and non_finite maps each one's JSON "
    "Pointer (RFC 6901) to its value: 'inf' (e.g. a gain margin without limit, a response "
    "that never settles), '-inf' (no lower gain margin) or 'nan' (undefined)"
)


def json_document(data: dict[str, Any]) -> dict[str, Any]:
    """``data`` as a strict JSON document (``json.dumps(..., allow_nan=False)`` accepts it):
    ``json_value`` of it plus ``non_finite`` (pointer -> "inf" | "-inf" | "nan") and a note."""
    non_finite: dict[str, str] = {}
    doc = json_value(data, "", non_finite)
    doc["non_finite"] = non_finite
    doc["non_finite_note"] = NON_FINITE_NOTE
    return doc


def _margins_json(m: Margins) -> dict[str, float]:
    return {k: getattr(m, k) for k in m.__dataclass_fields__}


STEP_WORDS = {  # what a step response that has no settling figures does (StepMetrics.response)
    "unstable": "unstable: diverges",
    "undamped": "undamped: never settles",
    "no response": "no response: phi does not move",
    "too slow": "too slow: not at 90 % in the window",
}


# --- the sections --------------------------------------------------------------------------
def equilibrium_section(eq: Equilibrium, models: Sequence[str], electrical: Sequence[str]):
    rows, data = [], []
    case = stability.EquilibriumCase(eq.kind, eq.op, "")
    claim = {
        "balance": stability.MARGINALLY_STABLE,
        "upright": stability.ASYMPTOTICALLY_STABLE if eq.offset > 0 else stability.UNSTABLE,
        "hanging": stability.UNSTABLE if eq.offset > 0 else stability.ASYMPTOTICALLY_STABLE,
    }[eq.kind]
    for model in models:
        for el in (None,) if model == "simplified" else electrical:
            for nut in ("position", "free"):
                r = stability.analyse_case(case, model, el, nut)
                agree = "agrees" if r.classification == claim else "DISAGREES"
                rows.append(
                    [
                        r.variant,
                        fmt_poles(r.eigenvalues, 5),
                        r.classification,
                        f"{claim} ({agree})",
                    ]
                )
                data.append(
                    {
                        "variant": r.variant,
                        "eigenvalues": r.eigenvalues,
                        "classification": r.classification,
                        "report": claim,
                    }
                )
    u0_full = linearize("full", eq.op, electrical[0] if electrical else "quasi_static").u0
    u0_simple = linearize("simplified", eq.op).u0
    head = (
        f"== Equilibrium: {eq.op.describe()} ({eq.kind}; a* = {eq.balance_point:.4f} m), "
        f"no micro torque, the nut held by F = {u0_simple[1]:.4g} N (V_M = {u0_full[1]:.4g} V)\n"
    )
    text = head + table(
        ["model", "eigenvalues [1/s], slowest first", "verdict", "report section 2-5"], rows
    )
    return text, data


def section_2_5(mass: float, phi: float, models: Sequence[str], electrical: Sequence[str]):
    results = stability.section_2_5(mass, phi, models, electrical)
    rows = []
    for r in results:
        agree = {True: "agrees", False: "DISAGREES", None: "-"}[r.agrees]
        rows.append(
            [r.case.label, r.variant, r.classification, fmt_poles(r.eigenvalues, 3), agree]
        )
    data = [
        {
            "case": r.case.label,
            "variant": r.variant,
            "eigenvalues": r.eigenvalues,
            "classification": r.classification,
            "report": r.case.report_claim,
            "agrees": r.agrees,
        }
        for r in results
    ]
    text = f"== Report section 2-5 at m = {mass:g} kg: the three sets of equilibria\n" + table(
        ["equilibrium", "model", "verdict", "slowest eigenvalues [1/s]", "report"], rows
    )
    return text, data, results


def chapter3_section(mass: float, phi: float):
    op = chapter3.design_point(mass, phi)
    lines = [
        "== Chapter 3 on the simplified model (eq. 3-1) at the balance point, "
        f"{phi / DEG:g} deg, {mass:g} kg"
    ]
    tfs = chapter3.transfer_functions(op)
    data: dict[str, Any] = {"transfer_functions": {}}
    for name, tf in tfs.items():
        num, den = (np.array(c[0][0], dtype=float) for c in (tf.num, tf.den))
        data["transfer_functions"][name] = {"num": num, "den": den}
        lines.append(f"  {name:8s} = {_poly(num)} / ({_poly(den)})")
    rows = []
    data["section_3_2"] = {}
    for kind, loop in chapter3.design_claim(op).items():
        m = loop.metrics
        verdict = "met" if loop.meets_claim else f"NOT met ({_miss(m)})"
        rows.append(
            [
                f"derivative on {'phi' if kind == 'measurement' else 'the error'}",
                fmt_poles(loop.poles),
                ", ".join(fmt(z) for z in loop.damping),
                fmt(m.settling_time),
                fmt(loop.settling_estimate),
                fmt(m.overshoot, 2),
                verdict,
            ]
        )
        data["section_3_2"][kind] = {
            "poles": loop.poles,
            "zeros": loop.zeros,
            "damping": loop.damping,
            "settling_time": m.settling_time,
            "settling_estimate": loop.settling_estimate,
            "overshoot": m.overshoot,
            "response": m.response,
            "meets_claim": loop.meets_claim,
        }
    lines.append(
        "section 3-2: C_M(s) = -0.3 (0.3 s + 1) on the nut; the claim: settling < 1.5 s, "
        "overshoot < 5 %"
    )
    lines.append(
        table(
            [
                "PD reading",
                "poles [1/s]",
                "damping",
                "settling 2 % [s]",
                "4/sigma [s]",
                "overshoot [%]",
                "claim",
            ],
            rows,
        )
    )
    rl, pm = chapter3.root_locus(op), chapter3.pole_map()
    lo, hi = rl.gains_meeting_boundary
    best, worst = pm.settling_range
    if chapter3.nut_has_no_lever(op):
        lines.append(
            f"at {phi / DEG:g} deg the nut has no lever on the link (d tau/d a = -k r sin phi "
            "= 0) and at a* no gravity or spring term is left: eq. 3-1 is m l^2 phi'' = tau, "
            "G(s) = phi/a = 0. The PD on the nut cannot move the link: both poles stay at s = 0 "
            "for every k_p (the root locus is one point), the step response is flat."
        )
        locus = "root locus (figure 3-2): both poles at s = 0 for every k_p, no k_p reaches"
    else:
        locus = f"root locus (figure 3-2): k_p in {fmt(lo)}..{fmt(hi)} keeps both poles left of"
    lines.append(
        f"{locus} Re(s) = {rl.boundary:.3g}; pole map (figure 3-3) 30..150 deg x 0.35..2 kg: "
        f"all stable {pm.all_stable}, 4/sigma {best:.2f}..{worst:.2f} s, "
        f"slowest pole {fmt_poles([pm.slowest], 1)}"
    )
    data["root_locus"] = {
        "gains_meeting_boundary": [lo, hi],
        "boundary": rl.boundary,
        "nut_has_lever": not chapter3.nut_has_no_lever(op),
    }
    data["pole_map"] = {
        "all_stable": pm.all_stable,
        "settling_range": [best, worst],
        "slowest": pm.slowest,
    }
    rows, data["schemes"] = [], []
    for loop in schemes.all_scheme_loops(op):
        ny = loop.nyquist
        main = ("e_phi",) if "e_phi" in loop.margins else ("tau", "F")
        margins = "; ".join(f"{k}: {fmt_margins(loop.margins[k], short=True)}" for k in main)
        rows.append(
            [
                loop.gains,
                loop.scheme,
                loop.describe(),
                fmt_poles(loop.poles[::-1], 3),
                fmt(float(np.nanmin(chapter3.damping_of(loop.poles))), 2),
                _step_cell(loop.step),
                f"P={ny.open_loop_rhp_poles} N={ny.clockwise_encirclements} "
                f"Z={ny.predicted_rhp_poles}{'' if ny.consistent else ' (!)'}",
                margins,
            ]
        )
        data["schemes"].append(
            {
                "gains": loop.gains,
                "scheme": loop.scheme,
                "controllers": loop.describe(),
                "poles": loop.poles,
                "stable": loop.stable,
                "settling_time": loop.step.settling_time,
                "overshoot": loop.step.overshoot,
                "step_response": loop.step.response,
                "nyquist": {
                    "P": ny.open_loop_rhp_poles,
                    "N": ny.clockwise_encirclements,
                    "Z": ny.predicted_rhp_poles,
                    "closed_loop_rhp": ny.closed_loop_rhp_poles,
                },
                "margins": {k: _margins_json(m) for k, m in loop.margins.items()},
            }
        )
    lines.append(
        "the three schemes (gains: 'section' = sections 3-3/3-4/3-5, then tables 3-3 and 3-4; "
        "the PID's derivative filtered at 1 ms):"
    )
    lines.append(
        table(
            [
                "gains",
                "scheme",
                "controllers",
                "slowest poles [1/s]",
                "min zeta",
                "step phi: 2 % / overshoot",
                "Nyquist",
                "margins at e_phi (tracking) or tau, F (GM upper/lower, PM deg, delay)",
            ],
            rows,
        )
    )
    return "\n".join(lines), data


def _step_cell(m: chapter3.StepMetrics) -> str:
    if m.response != "settles":
        return STEP_WORDS[m.response]
    return f"{fmt(m.settling_time)} s / {fmt(m.overshoot, 2)} %"


def _miss(m: chapter3.StepMetrics) -> str:
    if m.response != "settles":
        return STEP_WORDS[m.response]
    if m.overshoot >= chapter3.OVERSHOOT_SPEC:
        return f"overshoot {m.overshoot:.1f} % > {chapter3.OVERSHOOT_SPEC:g} %"
    return f"settling {m.settling_time:.2f} s > {chapter3.SETTLING_SPEC:g} s"


def _poly(c: np.ndarray) -> str:
    n = len(c) - 1
    terms = [
        f"{v:.4g}" + (f" s^{n - i}" if n - i > 1 else (" s" if n - i == 1 else ""))
        for i, v in enumerate(c)
        if v
    ]
    return " + ".join(terms).replace("+ -", "- ") or "0"


def fl_section(path: Path, mass: float, phi: float, electrical: Sequence[str]):
    config, period = load_controller_config(path)
    if config.law != "feedback_linearization":
        return (
            f"== {path.name}: law {config.law!r} (a chapter-3 scheme): "
            "no feedback-linearization loop",
            {"file": str(path), "law": config.law},
        )
    data: dict[str, Any] = {"file": str(path), "period": period, "loops": [], "mismatch": []}
    analyses = [analyse(config, period, mass, phi, el, path.name) for el in electrical]
    first = analyses[0]
    data["error_dynamics"] = {
        axis: {
            "c1": ed.c1,
            "c0": ed.c0,
            "poles": ed.poles,
            "natural_frequency": ed.natural_frequency,
            "damping": ed.damping,
            "settling_estimate": ed.settling_estimate,
            "margins_at_w": _margins_json(ed.margins),
        }
        for axis, ed in first.error_dynamics.items()
    }
    lines = [
        f"== Feedback linearization (chapter 4/5), {path.name}, T = {period * 1e3:g} ms, "
        f"{phi / DEG:g} deg, {mass:g} kg"
    ]
    stops = PlantParams().stops
    if not stops.link_min <= phi <= stops.link_max:
        lines.append(
            f"(at {phi / DEG:g} deg, beyond the emulator's hard stops at "
            f"{stops.link_min / DEG:g}/{stops.link_max / DEG:g} deg, these loops are of the "
            "report's model, the link free: the emulator's link would rest on its stop)"
        )
    ms = config.measurement
    if ms.velocity_source != "back_emf" or ms.back_emf_filter_time_constant > 0:
        lines.append(
            "(note: the sampled loops model the amplifier's back-EMF velocity and its 2 ms "
            "filter only; this file's measurement settings are not modelled)"
        )
    rows = []
    for axis, ed in first.error_dynamics.items():
        g = ed.gains
        rows.append(
            [
                axis,
                f"{g.kp:g} / {g.kd:g} / {g.lam:g}",
                f"{ed.c1:g}, {ed.c0:g}",
                fmt_poles(ed.poles),
                fmt(ed.damping),
                fmt(ed.natural_frequency),
                fmt(ed.settling_estimate),
                fmt_margins(ed.margins),
            ]
        )
    lines.append("error dynamics e'' + c1 e' + c0 e = 0 (exact cancellation):")
    headers = ["axis", "K_p / K_d / lambda", "c1, c0", "poles [1/s]", "zeta", "w_n [rad/s]"]
    lines.append(table([*headers, "4/sigma [s]", "margins of (c1 s + c0)/s^2"], rows))
    rows = []
    for el, an in zip(electrical, analyses, strict=True):
        for loop in an.loops:
            slow = loop.poles[np.abs(loop.poles) < 300]
            zeta = float(np.nanmin(chapter3.damping_of(slow))) if len(slow) else math.nan
            rows.append(
                [
                    el,
                    loop.kind,
                    fmt_poles(loop.poles, 4),
                    fmt(zeta),
                    fmt(loop.settling_estimate),
                    fmt_margins(loop.margins["V_m"]),
                    fmt_margins(loop.margins["V_M"]),
                ]
            )
            data["loops"].append(
                {
                    "electrical": el,
                    "kind": loop.kind,
                    "poles": loop.poles,
                    "stable": loop.stable,
                    "min_damping_below_300": zeta,
                    "settling_estimate": loop.settling_estimate,
                    "margins": {k: _margins_json(m) for k, m in loop.margins.items()},
                }
            )
    lines.append(
        "the voltage loop (plant + the shipped law, both linearized; sampled: ZOH, the 2 ms "
        "back-EMF filter, command in the same period (lockstep) or one period late (real time)):"
    )
    headers = ["electrical", "loop", "slowest poles [1/s]", "min zeta (|s| < 300)"]
    lines.append(table([*headers, "4/sigma [s]", "at V_m", "at V_M"], rows))
    rows = []
    for c in mismatch_cases(config, period, phi, electrical=electrical[0]):
        rows.append(
            [
                f"{c.mass:g}",
                f"{c.m_hat:g}",
                f"{c.error_deg:.3g}",
                fmt_poles(c.predicted_pair, 2),
                fmt_poles(c.loop_pair, 2),
                fmt_poles(c.real_time_pair, 2),
                "yes" if c.real_time.stable else "NO",
                fmt_margins(c.real_time.margins["V_m"]),
            ]
        )
        data["mismatch"].append(
            {
                "mass": c.mass,
                "m_hat": c.m_hat,
                "error_deg": c.error_deg,
                "micro_pair": c.predicted_pair,
                "micro_pair_continuous_loop": c.loop_pair,
                "micro_pair_real_time_loop": c.real_time_pair,
                "continuous_poles": c.continuous.poles,
                "real_time_stable": c.real_time.stable,
                "real_time_margins_V_m": _margins_json(c.real_time.margins["V_m"]),
            }
        )
    lines.append(
        f"payload mismatch (estimate frozen, nut at a*(m_hat), {electrical[0]}): the rest "
        "error and the micro pair s^2 + rho c1 s + rho c0 + gamma:"
    )
    lines.append(
        table(
            [
                "m [kg]",
                "m_hat [kg]",
                "phi - phi_d [deg]",
                "micro pair: formula [1/s]",
                "continuous loop",
                "real time loop",
                "real time stable",
                "real time at V_m",
            ],
            rows,
        )
    )
    return "\n".join(lines), data
