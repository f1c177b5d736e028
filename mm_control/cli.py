"""``mm_arm``: the umbrella command.

    mm_arm run [SCENARIO.yaml] [-o OUT_DIR] [--realtime] [--no-record] [--no-plots]
    mm_arm analyze BAG [--json OUT] [--plots DIR]
    mm_arm compare BAG_A BAG_B [--plots DIR]
    mm_arm repair BAG
    mm_arm up [--realtime] [--ns NAME] [--record OUT] [--params-file FILE ...]
    mm_arm linear [--model M] [--electrical E] [--mass KG] [--angle DEG] [--nut M|balance] ...
    mm_arm sweep SWEEP.yaml [-o OUT] [-j N] [--backend process|ray] [--address ADDR] [--resume]
    mm_arm identify BAG [BAG ...] [--fit NAME,...] [--fix NAME=VALUE] [--segment T0:T1] ...

``run`` (default scenario: config/scenarios/pick_and_place.yaml) starts the plant, planner, both
controllers and the recorder in one process on one executor, lockstep, faster than real
time, with a progress line (plant time / end time, real-time factor); then prints the analysis
summary and writes the bag (OUT_DIR/bag) and the plots (OUT_DIR/plots). ``--realtime`` runs the
same nodes as separate processes on the wall clock instead. ``up`` starts the graph as separate
processes and keeps it running until Ctrl-C (``mm_control.runs.bringup``). ``sweep`` runs
many cases of a scenario in the ROS-free closed loop (``mm_control.sweeps``). ``identify``
fits the twin's physics to bags (``mm_control.identification``).

cli: the top room; it may import every other one, and none imports it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mm_control.runs.scenario_file import ScenarioError, ScenarioSpec, config_dir, load_scenario

DEFAULT_SCENARIO = "scenarios/pick_and_place.yaml"


def _progress(spec: ScenarioSpec, t: float, wall: float, done: bool = False) -> None:
    end = spec.scenario.duration
    width = 30
    filled = int(width * min(t / end, 1.0)) if end > 0 else width
    rtf = t / wall if wall > 0 else 0.0
    line = f"\r[{'#' * filled}{'.' * (width - filled)}] {t:6.2f} / {end:.2f} s  {rtf:5.2f}x RT"
    sys.stderr.write(line + ("\n" if done else ""))
    sys.stderr.flush()


def run_lockstep(spec: ScenarioSpec, out_dir: Path, record: bool, executor: str) -> Path | None:
    """Run one scenario in-process; return the bag directory (None without recording)."""
    import rclpy
    from rclpy.parameter import Parameter

    from mm_control.runs.graph import LockstepGraph

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    bag = out_dir / "bag" if record else None
    try:
        extra = []
        if bag is not None:
            from mm_control.bags.recorder_node import RecorderNode

            params = [Parameter("output", value=str(bag)), Parameter("use_sim_time", value=True)]
            if spec.record.topics:
                params.append(Parameter("topics", value=list(spec.record.topics)))
            if spec.record.topic_regex:
                params.append(Parameter("topic_regex", value=spec.record.topic_regex))
            # (built by the graph: on its intra-process bus)
            extra.append(lambda: RecorderNode(parameter_overrides=params))
        graph = LockstepGraph(
            spec.scenario,
            params_file=str(spec.controller_config),
            seed=spec.seed,
            executor=executor,
            plant_overrides=spec.plant_overrides,
            controller_overrides=spec.controller_overrides,
            extra_nodes=extra,
        )
        wall0, last = time.perf_counter(), 0.0
        plant = graph.plant
        try:
            while not plant.finished:
                graph.spin_once(0.1)
                now = time.perf_counter()
                if now - last > 0.25:
                    last = now
                    _progress(spec, plant.plant.time, now - wall0)
            _progress(spec, plant.plant.time, time.perf_counter() - wall0, done=True)
        finally:
            graph.shutdown()  # closes the bag
    finally:
        rclpy.try_shutdown()
    return bag


def cmd_run(args: argparse.Namespace) -> int:
    path = Path(args.scenario) if args.scenario else config_dir() / DEFAULT_SCENARIO
    try:
        spec = load_scenario(path)
    except ScenarioError as err:
        print(f"mm_arm run: {err}", file=sys.stderr)
        return 2
    stamp = time.strftime("%Y%m%d_%H%M%S")
    out_dir = (
        Path(args.output) if args.output else Path("results") / f"{spec.scenario.name}_{stamp}"
    )
    if spec.variants:
        return run_variants(spec, out_dir, args)
    return run_one(spec, out_dir, args)


def run_variants(spec: ScenarioSpec, out_dir: Path, args: argparse.Namespace) -> int:
    """Run each variant into OUT_DIR/<variant>/ and print them side by side."""
    from mm_control import analysis

    reports, names = [], []
    for variant in spec.variants:
        name = variant.scenario.name.removeprefix(spec.scenario.name + "_")
        print(f"== variant {name}")
        code = run_one(variant, out_dir / name, args)
        if code:
            return code
        if not args.no_record:
            reports.append(analysis.analyze(analysis.load_run(out_dir / name / "bag")))
            names.append(name)
    for i in range(1, len(reports)):
        print(analysis.compare(reports[0], reports[i], (names[0], names[i])))
    return 0


def run_one(spec: ScenarioSpec, out_dir: Path, args: argparse.Namespace) -> int:
    """Run one scenario (no variants), then analyse and plot its bag."""
    if args.realtime:
        from mm_control.runs.realtime import run_realtime

        try:
            bag = run_realtime(spec, out_dir, record=not args.no_record)
        except RuntimeError as err:  # a node that failed: its log says why
            print(f"mm_arm run --realtime: {err}", file=sys.stderr)
            return 1
    else:
        if (out_dir / "bag").exists():
            print(f"mm_arm run: {out_dir / 'bag'} exists; choose another -o", file=sys.stderr)
            return 2
        out_dir.mkdir(parents=True, exist_ok=True)
        bag = run_lockstep(spec, out_dir, record=not args.no_record, executor=args.executor)
    if bag is None:
        return 0
    from mm_control import analysis

    run = analysis.load_run(bag)
    report = analysis.analyze(run)
    print(analysis.format_report(report))
    (out_dir / "report.json").write_text(analysis.report_to_json(report))
    if not args.no_plots:
        from mm_control.analysis.plots import make_plots

        plots = make_plots(run, out_dir / "plots")
        print(f"plots: {len(plots)} PNG files in {out_dir / 'plots'}")
    print(f"bag: {bag}")
    return 0


def main_analyze(argv: Sequence[str] | None = None) -> int:
    """analyze BAG [--json OUT] [--plots DIR] [--namespace NS]"""
    ap = argparse.ArgumentParser(
        prog="mm_arm analyze", description="Analyse a recorded run: print the summary table."
    )
    ap.add_argument("bag", help="rosbag2 directory (metadata.yaml + .mcap)")
    ap.add_argument("--json", metavar="OUT", help="write the full report as JSON ('-': stdout)")
    ap.add_argument("--plots", metavar="DIR", help="write the figures (PNG) into DIR")
    ap.add_argument("--namespace", metavar="NS", help="the run's namespace (default: detect)")
    args = ap.parse_args(argv)
    from mm_control.analysis import analyze, format_report, load_run, report_to_json
    from mm_control.bags.run_data import BagError
    from mm_msgs_py.messages import MessageFormatError

    try:
        t0 = time.perf_counter()
        run = load_run(args.bag, args.namespace)
        report = analyze(run)
    except (BagError, MessageFormatError, FileNotFoundError) as err:
        print(f"mm_arm analyze: {err}", file=sys.stderr)
        return 2
    print(format_report(report))
    if args.json:
        text = report_to_json(report)
        if args.json == "-":
            print(text)
        else:
            Path(args.json).parent.mkdir(parents=True, exist_ok=True)
            Path(args.json).write_text(text + "\n")
            print(f"\nreport written to {args.json}")
    if args.plots:
        from mm_control.analysis.plots import make_plots

        paths = make_plots(run, args.plots)
        print(f"\n{len(paths)} figures written to {args.plots}")
    print(f"(analysed in {time.perf_counter() - t0:.2f} s)", file=sys.stderr)
    return 0


def main_compare(argv: Sequence[str] | None = None) -> int:
    """compare BAG_A BAG_B [--plots DIR] [--names A B] [--namespace NS]"""
    ap = argparse.ArgumentParser(
        prog="mm_arm compare", description="Two recorded runs side by side."
    )
    ap.add_argument("bag_a")
    ap.add_argument("bag_b")
    ap.add_argument("--plots", metavar="DIR", help="write overlaid figures (PNG) into DIR")
    ap.add_argument("--names", nargs=2, metavar=("A", "B"), help="labels (default: bag names)")
    ap.add_argument("--namespace", metavar="NS", help="namespace of both runs (default: detect)")
    args = ap.parse_args(argv)
    from mm_control.analysis import analyze, compare, load_run
    from mm_control.bags.run_data import BagError
    from mm_msgs_py.messages import MessageFormatError

    names = args.names or [Path(args.bag_a).name, Path(args.bag_b).name]
    try:
        run_a = load_run(args.bag_a, args.namespace)
        run_b = load_run(args.bag_b, args.namespace)
    except (BagError, MessageFormatError, FileNotFoundError) as err:
        print(f"mm_arm compare: {err}", file=sys.stderr)
        return 2
    print(compare(analyze(run_a), analyze(run_b), names))
    if args.plots:
        from mm_control.analysis.plots import compare_plots

        paths = compare_plots(run_a, run_b, args.plots, names)
        print(f"\n{len(paths)} figures written to {args.plots}")
    return 0


def cmd_repair(argv: list[str]) -> int:
    from mm_control.bags.repair import main as repair_main

    return repair_main(argv)


def cmd_up(argv: list[str]) -> int:
    from mm_control.runs.bringup import main as up_main

    return up_main(argv)


def cmd_linear(argv: list[str]) -> int:
    from mm_control.design.command import main as linear_main

    return linear_main(argv)


def cmd_sweep(argv: list[str]) -> int:
    from mm_control.sweeps.command import main as sweep_main

    return sweep_main(argv)


def cmd_identify(argv: list[str]) -> int:
    from mm_control.identification.command import main as identify_main

    return identify_main(argv)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "up":
        return cmd_up(argv[1:])
    if argv and argv[0] == "linear":
        return cmd_linear(argv[1:])
    if argv and argv[0] == "sweep":
        return cmd_sweep(argv[1:])
    if argv and argv[0] == "identify":
        return cmd_identify(argv[1:])
    if argv and argv[0] in ("analyze", "compare", "repair"):
        return {"analyze": main_analyze, "compare": main_compare, "repair": cmd_repair}[argv[0]](
            argv[1:]
        )
    ap = argparse.ArgumentParser(prog="mm_arm", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario (lockstep, recorded, analysed)")
    run.add_argument("scenario", nargs="?", help=f"scenario YAML (default {DEFAULT_SCENARIO})")
    run.add_argument("-o", "--output", help="results directory (default results/NAME_TIME)")
    run.add_argument("--realtime", action="store_true", help="separate processes, wall clock")
    run.add_argument("--no-record", action="store_true", help="do not record a bag")
    run.add_argument("--no-plots", action="store_true", help="no PNG plots")
    run.add_argument("--executor", default="events", choices=("events", "single"))
    for name in ("analyze", "compare", "repair", "up", "linear", "sweep", "identify"):
        sub.add_parser(name, help=f"see 'mm_arm {name} --help'")
    args = ap.parse_args(argv)
    return cmd_run(args)


def stack_main(argv: list[str] | None = None) -> int:
    """The ``mm_stack`` executable (``mm_control.runs.stack``), with the recorder it may run."""
    from mm_control.bags.recorder_node import RecorderNode
    from mm_control.runs import stack

    return stack.main(argv, RecorderNode)


if __name__ == "__main__":
    raise SystemExit(main())
