"""``mm_arm``: the umbrella command.

    mm_arm run [SCENARIO.yaml] [-o OUT_DIR] [--realtime] [--no-record] [--no-plots]
    mm_arm analyze BAG [--json OUT] [--plots DIR]
    mm_arm compare BAG_A BAG_B [--plots DIR]
    mm_arm repair BAG
    mm_arm up [--realtime] [--ns NAME] [--record OUT] [--params-file FILE ...]
    mm_arm linear [--model M] [--electrical E] [--mass KG] [--angle DEG] [--nut M|balance] ...
    mm_arm sweep SWEEP.yaml [-o OUT] [-j N] [--backend process|ray] [--address ADDR] [--resume]
    mm_arm score CONTROLLER_CONFIG [...] [--suite standard|quick|FILE.yaml] [-o DIR] [--json OUT]
    mm_arm goal DEG:S [DEG:S ...] [--ns NAME] [--timeout S] [--json]
    mm_arm urdf | animate BAG | view BAG|--live     (mm_control.viewer.command: seeing the arm)
    mm_arm identify BAG [BAG ...] [--fit NAME,...] [--fix NAME=VALUE] [--segment T0:T1] ...

``run`` (default scenario: config/scenarios/pick_and_place.yaml) starts the plant, planner, both
controllers and the recorder in one process on one executor, lockstep, faster than real
time, with a progress line (plant time / end time, real-time factor); then prints the analysis
summary and writes the bag (OUT_DIR/bag) and the plots (OUT_DIR/plots). ``--realtime`` runs the
same nodes as separate processes on the wall clock instead. ``up`` starts the graph as separate
processes and keeps it running until Ctrl-C (``mm_control.runs.bringup``). ``sweep`` runs
many cases of a scenario in the ROS-free closed loop (``mm_control.sweeps``). ``goal`` sends a
goal to a running graph and prints the planner's verdict (``mm_control.runs.goal_client``).
``identify`` fits the twin's physics to bags (``mm_control.identification``).

cli: the top room; it may import every other one, and none imports it.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mm_control.runs.scenario_file import ScenarioError, ScenarioSpec, config_dir, load_scenario

DEFAULT_SCENARIO = "scenarios/pick_and_place.yaml"
# One line per verb for ``mm_arm --help`` (each verb's own --help gives its options).
VERB_HELP = {
    "analyze": "analyse a recorded bag: summary table, JSON, plots",
    "compare": "two recorded runs side by side (table, plots)",
    "repair": "rebuild a bag whose writer died (kill -9, power loss)",
    "up": "the graph as separate processes until Ctrl-C",
    "linear": "linear analysis: equilibria, chapter 3, the FL loop",
    "sweep": "many cases of a scenario (grid, Monte Carlo, Ray)",
    "score": "rank controllers on a versioned suite",
    "goal": "send a goal to a running graph, print the verdict",
    "urdf": "write the joint's URDF from its physics parameters",
    "animate": "an animation (GIF / MP4) of a recorded run",
    "view": "serve the 3-D scene to Foxglove (live or a bag)",
    "identify": "fit the twin's physics to recorded bags",
}


def _progress(spec: ScenarioSpec, t: float, wall: float, done: bool = False) -> None:
    end = spec.scenario.duration
    width = 30
    filled = int(width * min(t / end, 1.0)) if end > 0 else width
    rtf = t / wall if wall > 0 else 0.0
    line = f"\r[{'#' * filled}{'.' * (width - filled)}] {t:6.2f} / {end:.2f} s  {rtf:5.2f}x RT"
    sys.stderr.write(line + ("\n" if done else ""))
    sys.stderr.flush()


def run_lockstep(
    spec: ScenarioSpec, out_dir: Path, record: bool, executor: str, viz: bool = True
) -> Path | None:
    """Run one scenario in-process; return the bag directory (None without recording).
    ``viz``: with the recorder, ``mm_viz`` too (the 3-D scene in the bag)."""
    import rclpy
    from rclpy.parameter import Parameter

    from mm_control.runs.graph import LockstepGraph

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    bag = out_dir / "bag" if record else None
    try:
        extra = []
        if bag is not None and viz:
            extra.append(viz_factory(spec))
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


def viz_factory(spec: ScenarioSpec) -> Any:
    """What builds ``mm_viz`` for a lockstep run, drawing the scenario's plant (no sim time:
    it stamps with the ground truth's stamps, and a clock it does not read costs a period)."""
    from mm_control.runs.scenario_run import plant_model, plant_values
    from mm_sim.node.viz_node import VizNode

    params, _ = plant_model(plant_values(spec.scenario, spec.seed, spec.plant_overrides))
    return lambda: VizNode(params)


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
        bag = run_lockstep(spec, out_dir, not args.no_record, args.executor, viz=not args.no_viz)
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
    if args.animate:
        from mm_control.analysis.animation import animate

        print(f"animation: {animate(run, out_dir / 'plots' / 'animation.gif')}")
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


def cmd_goal(argv: list[str]) -> int:
    from mm_control.runs.goal_client import main as goal_main

    return goal_main(argv)


def cmd_linear(argv: list[str]) -> int:
    from mm_control.design.command import main as linear_main

    return linear_main(argv)


def cmd_sweep(argv: list[str]) -> int:
    from mm_control.sweeps.command import main as sweep_main

    return sweep_main(argv)


def cmd_score(argv: list[str]) -> int:
    from mm_control.score.command import main as score_main

    return score_main(argv)


def cmd_identify(argv: list[str]) -> int:
    from mm_control.identification.command import main as identify_main

    return identify_main(argv)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "score":
        return cmd_score(argv[1:])
    if argv and argv[0] == "up":
        return cmd_up(argv[1:])
    if argv and argv[0] == "linear":
        return cmd_linear(argv[1:])
    if argv and argv[0] == "goal":
        return cmd_goal(argv[1:])
    if argv and argv[0] == "sweep":
        return cmd_sweep(argv[1:])
    if argv and argv[0] in ("urdf", "animate", "view"):
        from mm_control.viewer import command

        mains = {"urdf": command.urdf_main, "animate": command.animate_main}
        return mains.get(argv[0], command.view_main)(argv[1:])
    if argv and argv[0] == "identify":
        return cmd_identify(argv[1:])
    if argv and argv[0] in ("analyze", "compare", "repair"):
        return {"analyze": main_analyze, "compare": main_compare, "repair": cmd_repair}[argv[0]](
            argv[1:]
        )
    ap = argparse.ArgumentParser(
        prog="mm_arm",
        description="The emulated macro-micro joint: run, record, analyse, design.",
        epilog="'mm_arm VERB --help' gives the options of each verb.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario (lockstep, recorded, analysed)")
    run.add_argument("scenario", nargs="?", help=f"scenario YAML (default {DEFAULT_SCENARIO})")
    run.add_argument("-o", "--output", help="results directory (default results/NAME_TIME)")
    run.add_argument("--realtime", action="store_true", help="separate processes, wall clock")
    run.add_argument("--no-record", action="store_true", help="do not record a bag")
    run.add_argument("--no-plots", action="store_true", help="no PNG plots")
    run.add_argument("--executor", default="events", choices=("events", "single"))
    run.add_argument("--no-viz", action="store_true", help="no mm_viz (3-D scene) in the bag")
    run.add_argument("--animate", action="store_true", help="also write plots/animation.gif")
    for name, text in VERB_HELP.items():
        sub.add_parser(name, help=text)
    args = ap.parse_args(argv)
    return cmd_run(args)


def stack_main(argv: list[str] | None = None) -> int:
    """The ``mm_stack`` executable (``mm_control.runs.stack``), with the recorder it may run."""
    from mm_control.bags.recorder_node import RecorderNode
    from mm_control.runs import stack

    return stack.main(argv, RecorderNode)


if __name__ == "__main__":
    raise SystemExit(main())
