"""``mm_arm linear``: the linear analysis of one operating point, as a table, JSON and figures.

    mm_arm linear [--model simplified|full] [--electrical inductive|quasi_static|both]
                  [--mass KG] [--angle DEG] [--nut M|balance] [--controller FILE ...]
                  [--plots DIR] [--json OUT]
                  [--design-micro TS ZETA] [--design-macro TS ZETA] [--design-base FILE]
                  [--export CONFIG.yaml]
    mm_arm linear --figures report [-o DIR]

Defaults: the full model, both electrical models, 1 kg, 60 deg, the balance point, both shipped
controller files (config/controllers.yaml, config/report_chapter5.yaml). The table: the
equilibrium and its eigenvalues (nut held and free), section 2-5's three sets of equilibria,
chapter 3 at (m, phi) on the simplified model (section 3-2's PD against the design claim, the
root locus and the pole map, the three schemes with the gains of sections 3-3/3-5 and tables
3-3/3-4: poles, damping, step, margins, Nyquist count), and the feedback-linearization loop of
each controller file (error dynamics; continuous, lockstep and real-time poles and margins; a
payload mismatch; with ``--plots``, Bode and Nyquist plots of each loop broken at V_m and
V_M: ``fl_frequency_<file>.png``). ``--design-micro`` / ``--design-macro`` place the FL servo
poles (``fl_design``: 2 % settling time and damping per axis), analyse the result as above
with the margins and the sensitivity peaks M_s, M_t, and ``--export`` writes it as a
controller config the nodes and ``mm_arm score`` run. A point outside the ranges, or a nut
position without an equilibrium at the angle, exits with code 2 and a message naming it. At
the rest angles 0 and 180 deg (at a*) the nut has no lever on the link: chapter 3's macro
loop is reported as not moving it.

``--json OUT`` is strict JSON (non-finite numbers are null, listed under ``non_finite``:
``summary.json_document``); with ``--json -`` stdout holds the JSON only (no table).
``--figures report`` draws the report's figures at the report's own points, so it refuses
the options of one operating point (``--mass``, ``--angle``, ...: use ``--plots DIR``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

from mm_control.design import chapter3
from mm_control.design.feedback_linearization_loop import (
    analyse,
    load_controller_config,
    mismatch_cases,
)
from mm_control.design.linearization import (
    DEG,
    ELECTRICAL_MODELS,
    MODELS,
    Equilibrium,
    OperatingPointError,
    equilibrium,
)
from mm_control.design.summary import (
    chapter3_section,
    equilibrium_section,
    fl_section,
    json_document,
    section_2_5,
)
from mm_control.runs.scenario_file import config_dir  # source tree, pip prefix or ament index
from mm_msgs_py.validation import ParameterError

SHIPPED_CONTROLLERS = ("controllers.yaml", "report_chapter5.yaml")
# The options of one operating point, with their defaults (None in the parser, so that
# ``--figures report`` can tell that one was given).
POINT_DEFAULTS = {
    "model": "full",
    "electrical": "both",
    "mass": 1.0,
    "angle": 60.0,
    "nut": "balance",
    "controller": None,
    "plots": None,
    "json": None,
}


# --- main ----------------------------------------------------------------------------------
def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mm_arm linear",
        description="Linear analysis of the joint: equilibria, chapter 3, the FL loop.",
    )
    ap.add_argument("--model", choices=MODELS, help="model of the equilibrium (default full)")
    ap.add_argument(
        "--electrical",
        choices=(*ELECTRICAL_MODELS, "both"),
        help="electrical model(s) of the full model (default both)",
    )
    ap.add_argument("--mass", type=float, metavar="KG", help="payload m (0.35..2 kg; default 1)")
    ap.add_argument(
        "--angle", type=float, metavar="DEG", help="link angle (30..150 deg; 0, 180; default 60)"
    )
    ap.add_argument(
        "--nut",
        metavar="M|balance",
        help="nut position [m] (default: a* = m g l/(k r))",
    )
    ap.add_argument(
        "--controller",
        action="append",
        metavar="FILE",
        help="controller parameter file (repeatable; default: both shipped)",
    )
    ap.add_argument(
        "--plots", metavar="DIR", help="write the figures of this operating point into DIR"
    )
    ap.add_argument("--json", metavar="OUT", help="write every number as JSON ('-': stdout)")
    ap.add_argument(
        "--design-micro",
        nargs=2,
        type=float,
        metavar=("TS", "ZETA"),
        help="place the tracking loop's poles: 2 %% settling time [s] and damping",
    )
    ap.add_argument(
        "--design-macro",
        nargs=2,
        type=float,
        metavar=("TS", "ZETA"),
        help="place the balancing loop's poles: 2 %% settling time [s] and damping",
    )
    ap.add_argument(
        "--design-base",
        metavar="FILE",
        help="the controller file the design starts from (default config/controllers.yaml)",
    )
    ap.add_argument(
        "--export", metavar="CONFIG.yaml", help="write the designed controller config here"
    )
    ap.add_argument(
        "--figures",
        choices=("report",),
        help="write the report's chapter-3 figures (at the report's own points) instead",
    )
    ap.add_argument(
        "-o", "--output", metavar="DIR", default="linear_figures", help="folder for --figures"
    )
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    given = [k for k in POINT_DEFAULTS if getattr(args, k) is not None]
    for key, default in POINT_DEFAULTS.items():
        if getattr(args, key) is None:
            setattr(args, key, default)
    if args.figures:
        if given:
            options = ", ".join("--" + k for k in given)
            verb = "does" if len(given) == 1 else "do"
            print(
                "mm_arm linear: --figures report draws the report's figures at the report's "
                f"own operating points; {options} {verb} not apply to it (the figures of one "
                "operating point: --plots DIR)",
                file=sys.stderr,
            )
            return 2
        from mm_control.design.figures import write_report_figures

        paths = write_report_figures(args.output)
        print("\n".join(str(p) for p in paths))
        print(f"{len(paths)} figures written to {args.output}")
        return 0
    try:
        return _run(args)
    except (OperatingPointError, ParameterError, FileNotFoundError, ValueError) as err:
        print(f"mm_arm linear: {err}", file=sys.stderr)
        return 2


def _run(args: argparse.Namespace) -> int:
    from mm_control.design.fl_design import AxisSpec

    for spec in (args.design_micro, args.design_macro):  # (refused before any analysis)
        if spec:
            AxisSpec(*spec)
    if args.nut == "balance":
        nut = None
    else:
        try:
            nut = float(args.nut)
        except ValueError:
            raise ValueError(
                f"--nut {args.nut!r} is neither a position in m nor 'balance'"
            ) from None
    electrical = list(ELECTRICAL_MODELS) if args.electrical == "both" else [args.electrical]
    models = [args.model]
    phi = args.angle * DEG
    eq = equilibrium(args.mass, phi, nut)
    files = (
        [Path(f) for f in args.controller]
        if args.controller
        else [config_dir() / f for f in SHIPPED_CONTROLLERS]
    )
    for f in files:
        if not f.is_file():
            raise FileNotFoundError(f"controller file {str(f)!r} not found")
    if args.model == "simplified":
        models_text = (
            "simplified model, eq. 3-1, no electrics; section 2-5 and the FL loop on the full "
            f"model: {', '.join(electrical)}"
        )
    else:
        models_text = f"full model; {', '.join(electrical)}"
    out: list[str] = [f"mm_arm linear: {eq.op.describe()} ({models_text})"]
    data: dict[str, Any] = {
        "operating_point": {
            "mass": eq.op.mass,
            "phi_deg": eq.op.phi_deg,
            "a": eq.op.a,
            "balance_point": eq.balance_point,
            "kind": eq.kind,
        }
    }
    text, data["equilibrium"] = equilibrium_section(eq, models, electrical)
    out.append(text)
    ref_phi = phi if eq.kind == "balance" else chapter3.DESIGN_ANGLE
    text, data["section_2_5"], results = section_2_5(
        eq.op.mass, ref_phi, ["simplified", "full"], electrical
    )
    out.append(text)
    if eq.kind == "balance":
        text, data["chapter3"] = chapter3_section(eq.op.mass, phi)
        out.append(text)
        data["feedback_linearization"] = []
        for f in files:
            text, d = fl_section(f, eq.op.mass, phi, electrical)
            out.append(text)
            data["feedback_linearization"].append(d)
    else:
        out.append(
            "(chapter 3 and the feedback-linearization loop are designed at the balance "
            f"point; at {eq.op.phi_deg:g} deg the macro actuator cannot move the link: "
            "not analysed)"
        )
    designed = None
    if args.design_micro or args.design_macro or args.export:
        text, data["design"], designed = _design(args, eq, electrical[0])
        out.append(text)
    json_only = args.json == "-"  # stdout is the JSON document alone
    stream = sys.stderr if json_only else sys.stdout
    if not json_only:
        print("\n\n".join(out))
    if args.plots:
        _plots(Path(args.plots), eq, results, files, electrical, stream)
        if designed is not None:
            from mm_control.design.fl_design import frequency_figure

            path = frequency_figure(designed, Path(args.plots) / "fl_frequency_design.png")
            print(path, file=stream)
    if args.json:
        text = json.dumps(json_document(data), indent=1, allow_nan=False)
        if json_only:
            print(text)
        else:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(text + "\n")
            print(f"\nnumbers written to {args.json}")
    return 0


def _design(args: argparse.Namespace, eq: Equilibrium, electrical: str):
    """The design section: placed gains, the sampled loops' margins and M_s / M_t; the
    exported file."""
    from mm_control.design.fl_design import AxisSpec, design, design_text, export_config

    if eq.kind != "balance":
        raise ValueError("the design is made at the balance point (give --nut balance)")
    base_file = Path(args.design_base) if args.design_base else config_dir() / "controllers.yaml"
    base, period = load_controller_config(base_file)
    micro = AxisSpec(*args.design_micro) if args.design_micro else None
    macro = AxisSpec(*args.design_macro) if args.design_macro else None
    config, an, report = design(base, period, eq.op.mass, eq.op.phi, micro, macro, electrical)
    text = design_text(report) + f"\n  (from {base_file.name}, at {eq.op.describe()})"
    if args.export:
        note = (
            f"Designed by mm_arm linear from {base_file.name} at {eq.op.describe()}:\n"
            f"micro {args.design_micro or 'as the base'}, "
            f"macro {args.design_macro or 'as the base'} (2 % settling time [s], damping)"
        )
        path = export_config(config, period, Path(args.export), note)
        text += f"\n  controller config written to {path}"
        report["exported"] = str(path)
    return text, report, an


def _plots(
    out: Path,
    eq: Equilibrium,
    results,
    files: Sequence[Path],
    electrical: Sequence[str],
    stream: TextIO | None = None,
) -> None:
    from mm_control.design import figures

    paths = [figures.save(figures.equilibria_figure(results), out / "equilibria.png")]
    if eq.kind == "balance":
        paths.append(figures.save(figures.figure_3_2(eq.op), out / "root_locus.png"))
        for f in files:
            config, period = load_controller_config(f)
            if config.law != "feedback_linearization":
                continue
            an = analyse(config, period, eq.op.mass, eq.op.phi, electrical[0], f.name)
            mm = mismatch_cases(config, period, eq.op.phi, electrical=electrical[0])
            paths.append(
                figures.save(figures.fl_loop_figure(an, mm), out / f"fl_loop_{f.stem}.png")
            )
            from mm_control.design.fl_design import frequency_figure

            paths.append(frequency_figure(an, out / f"fl_frequency_{f.stem}.png"))
    print(f"\n{len(paths)} figures written to {out}", file=stream or sys.stdout)
