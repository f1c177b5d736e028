"""``mm_arm identify BAG [BAG ...] [--fit NAME,...] [--fix NAME=VALUE ...] [--initial PLANT.yaml]
[--segment T0:T1 ...] [--validate T0:T1 | --validate-bag BAG] [--json OUT.json]
[--params-out PLANT.yaml] [--plots DIR] [-j N]
[--round-trip SCENARIO.yaml [--round-trip-out DIR]]``

Fits the twin's physics to recordings (docs/identification.md): reads only motors/feedback and
the voltage commands (and the mass estimate, if recorded), prints each parameter with its
standard error and the warnings, and writes the JSON, the fitted params file and the figures
asked for. ``--round-trip SCENARIO.yaml``: then runs that scenario (the one the first bag
recorded) through the graph (``mm_arm run``) on the fitted twin (the params file's physics as
its ``plant.physics``) and on the report's, and prints how far each bag is from the first
bag (``round_trip``). Exit code 0 after a fit, 2 for a bad bag or option.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from mm_control.identification.fit import MAX_NFEV
from mm_control.identification.parameters import DEFAULT_FIT
from mm_control.identification.session import DEFAULT_WINDOW, IdentifyOptions


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mm_arm identify",
        description="Identify the arm's physics from bags (grey-box output error on the "
        "twin's own model, multiple shooting).",
    )
    ap.add_argument("bags", nargs="+", help="rosbag2 bags (MCAP or sqlite3)")
    ap.add_argument(
        "--fit",
        default=",".join(DEFAULT_FIT),
        help="comma-separated dotted plant parameters to fit (default: the ten of the docs)",
    )
    ap.add_argument(
        "--fix",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="hold a plant parameter (or payload_mass) at a value",
    )
    ap.add_argument("--initial", help="params file or scenario with the initial physics")
    ap.add_argument(
        "--segment",
        action="append",
        default=[],
        metavar="T0:T1",
        help="fit this span [s] (one payload each; repeat; default: all)",
    )
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--validate", metavar="T0:T1", help="held-out span of the bag(s)")
    group.add_argument("--validate-bag", metavar="BAG", help="held-out bag")
    ap.add_argument("--namespace", help="the joint's namespace (default: the only one)")
    ap.add_argument(
        "--window",
        type=float,
        default=DEFAULT_WINDOW,
        help=f"shooting window [s] (default {DEFAULT_WINDOW})",
    )
    ap.add_argument(
        "--max-iterations",
        type=int,
        default=MAX_NFEV,
        help=f"residual evaluations of the full fit (default {MAX_NFEV})",
    )
    ap.add_argument("--json", help="write the report here")
    ap.add_argument("--params-out", help="write the fitted twin's params file here")
    ap.add_argument("--plots", help="write the figures to this directory")
    ap.add_argument("-j", "--jobs", type=int, help="workers (default: all cores)")
    ap.add_argument(
        "--round-trip",
        metavar="SCENARIO.yaml",
        help="re-run the scenario the first bag recorded on the fitted and the nominal twin "
        "(mm_arm run) and compare their bags with it",
    )
    ap.add_argument(
        "--round-trip-out", metavar="DIR", help="keep the round trip's runs here (default: none)"
    )
    ap.add_argument("--backend", choices=("process", "ray"), default="process")
    return ap


def _fixes(items: list[str]) -> dict[str, float]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise ValueError(f"--fix {item!r}: give NAME=VALUE (e.g. micro.inductance=0.0014)")
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    from mm_control.bags.measured import load_measured
    from mm_control.bags.run_data import BagError
    from mm_control.identification.outputs import (
        read_params_file,
        report,
        write_json,
        write_params_file,
        write_plots,
    )
    from mm_control.identification.parameters import PAYLOAD, plant_with
    from mm_control.identification.session import identify, pool_mapper
    from mm_control.identification.validation import validate
    from mm_control.identification.windows import parse_span, segments_of
    from mm_control.sweeps.backends import default_jobs
    from mm_msgs_py.validation import ParameterError
    from mm_sim.model.params import PlantParams

    try:
        initial = PlantParams()
        if args.initial:
            values = read_params_file(args.initial)
            values.pop(PAYLOAD, None)
            initial = plant_with(initial, {k: v for k, v in values.items() if "." in k})
        options = IdentifyOptions(
            fit=tuple(n for n in args.fit.split(",") if n.strip()),
            fixes=_fixes(args.fix),
            initial=initial,
            segments=[parse_span(s) for s in args.segment] or None,
            window=args.window,
            jobs=args.jobs or default_jobs(),
            backend=args.backend,
            max_nfev=args.max_iterations,
        )
        if args.round_trip:
            from mm_control.runs.scenario_file import ScenarioError, load_scenario

            try:
                load_scenario(args.round_trip)
            except ScenarioError as err:
                raise ValueError(f"--round-trip: {err}") from None
        runs = [load_measured(b, args.namespace) for b in args.bags]
        held_out = None
        if args.validate:
            held_out = (runs, [parse_span(args.validate)])
        elif args.validate_bag:
            held_out = ([load_measured(args.validate_bag, args.namespace)], None)
        ident = identify(runs, options)
    except (BagError, ParameterError, ValueError, OSError) as err:
        print(f"mm_arm identify: {err}", file=sys.stderr)
        return 2
    validation = None
    if held_out is not None:
        v_runs, spans = held_out
        v_segments = segments_of(v_runs, spans)
        with pool_mapper(options.jobs, options.backend) as (mapper, workers):
            validation = validate(
                ident.fitted,
                options.initial,
                v_runs,
                v_segments,
                [ident.payloads[-1]] * len(v_segments),
                mapper,
                workers,
                options.window,
            )
    data = report(ident, validation)
    _print(data)
    if args.params_out:
        write_params_file(ident, args.params_out)
    if args.round_trip:
        try:
            data["round_trip"] = _round_trip(ident, runs[0], args)
        except RuntimeError as err:
            print(f"mm_arm identify --round-trip: {err}", file=sys.stderr)
            return 1
    if args.json:
        write_json(data, args.json)
    if args.plots:
        for path in write_plots(ident, args.plots):
            print(f"wrote {path}")
    return 0


def _round_trip(ident, recording, args: argparse.Namespace) -> dict:
    """The fitted twin (through its params file) and the nominal one re-run the scenario."""
    import tempfile
    from pathlib import Path

    from mm_control.identification.outputs import write_params_file
    from mm_control.identification.round_trip import (
        TwinCase,
        format_difference,
        physics_of_params_file,
        round_trip,
    )

    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(args.round_trip_out or tmp)
        directory.mkdir(parents=True, exist_ok=True)
        params_file = Path(args.params_out or directory / "fitted_plant.yaml")
        if not args.params_out:
            write_params_file(ident, params_file)
        cases = [
            TwinCase("fitted", physics_of_params_file(params_file)),
            TwinCase("nominal", {}),
        ]
        diffs = round_trip(args.round_trip, recording, cases, directory)
    for name, d in diffs.items():
        print(format_difference(f"the {name} twin", d))
    return {
        "scenario": str(args.round_trip),
        **{name: d.as_dict() for name, d in diffs.items()},
    }


def _print(data: dict) -> None:
    print(f"{'parameter':28s} {'value':>12s} {'std':>10s} {'initial':>12s}")
    for name, p in data["parameters"].items():
        std = "inf" if p["std"] is None else f"{p['std']:.3g}"
        print(f"{name:28s} {p['value']:12.5g} {std:>10s} {p['initial']:12.5g}")
    fit = data["fit"]
    print(
        f"fit: {fit['status']}; residual variance {fit['residual_variance']:.3g} (1 = noise); "
        f"RMS counts {fit['rms_micro_counts']:.3f} / {fit['rms_macro_counts']:.3f}, current "
        f"{fit['rms_micro_current_A'] * 1e3:.2f} / {fit['rms_macro_current_A'] * 1e3:.2f} mA; "
        f"{fit['timing_s']['total_s']:.1f} s"
    )
    for w in data["warnings"]:
        print(f"warning: {w}")
    if data.get("validation"):
        for name in ("fitted", "nominal"):
            for h in data["validation"][name]["horizons"]:
                if not h.get("predictions"):
                    continue
                print(
                    f"validation {name:7s} {h['horizon_s']:.1f} s: counts "
                    f"{h['rms_micro_counts']:.2f} / {h['rms_macro_counts']:.2f}, current "
                    f"{h['rms_micro_current_A'] * 1e3:.2f} / {h['rms_macro_current_A'] * 1e3:.2f}"
                    f" mA, link angle {h['rms_link_angle_deg']:.4f} deg"
                )


__all__ = ["main", "parser"]
