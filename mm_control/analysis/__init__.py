"""Analyse a recorded run: what the report's chapter 5 reports, from a rosbag2/MCAP bag.

    run    = load_run(BAG, namespace=None)     # rosbags AnyReader -> numpy arrays per signal
    report = analyze(run)                      # dataclasses; json.dumps(asdict(report)) works
    print(format_report(report))               # the summary table
    plots.make_plots(run, DIR)                 # figures 5-1 / 5-2 of the run, one PNG a concern
    print(compare(report_a, report_b, ("A", "B")))

``run_from_result(ClosedLoopResult)`` gives the same ``RunData`` for an in-memory run (no bag),
so a scenario run in memory and the same run recorded are analysed by the same code.

The analysis lives in modules by concept; this module re-exports their names and holds the
command line (``mm_arm analyze`` / ``mm_arm compare``, ``python -m mm_control.analysis``):

    run_data        RunData, Series, the events of a run, shared constants
    bag_reading     load_run (what is read from a bag), run_from_result
    run_signals     AnalysisConfig, Signals, signals (the sample grid)
    run_report      analyze, Report and the metrics
    report_format   report_to_json, format_report, compare
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from mm_control.bag_reading import FEEDBACK_LAYOUT as FEEDBACK_LAYOUT
from mm_control.bag_reading import GROUND_TRUTH_LAYOUT as GROUND_TRUTH_LAYOUT
from mm_control.bag_reading import decode_joint_states as decode_joint_states
from mm_control.bag_reading import load_run, run_from_result
from mm_control.report_format import OPTIONAL as OPTIONAL
from mm_control.report_format import compare, format_report, report_to_json
from mm_control.run_data import BALANCING_STATE as BALANCING_STATE
from mm_control.run_data import DEG as DEG
from mm_control.run_data import FLOAT_TOPICS as FLOAT_TOPICS
from mm_control.run_data import MOTORS as MOTORS
from mm_control.run_data import STAMPED as STAMPED
from mm_control.run_data import TRACKING_STATE as TRACKING_STATE
from mm_control.run_data import BagError, RunData, Series
from mm_control.run_data import DiagnosticsSummary as DiagnosticsSummary
from mm_control.run_data import GoalRecord as GoalRecord
from mm_control.run_data import PayloadChange as PayloadChange
from mm_control.run_data import PlanRecord as PlanRecord
from mm_control.run_report import LimitingEvent as LimitingEvent
from mm_control.run_report import LimitingSummary as LimitingSummary
from mm_control.run_report import MoveMetrics as MoveMetrics
from mm_control.run_report import PayloadMetrics as PayloadMetrics
from mm_control.run_report import RatingCheck as RatingCheck
from mm_control.run_report import Report, analyze
from mm_control.run_report import TrackingSummary as TrackingSummary
from mm_control.run_signals import AnalysisConfig, Signals, signals
from mm_control.run_signals import _reference_from_plans as _reference_from_plans
from mm_msgs_py.messages import MessageFormatError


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
        from mm_control.plots import make_plots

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
    names = args.names or [Path(args.bag_a).name, Path(args.bag_b).name]
    try:
        run_a = load_run(args.bag_a, args.namespace)
        run_b = load_run(args.bag_b, args.namespace)
    except (BagError, MessageFormatError, FileNotFoundError) as err:
        print(f"mm_arm compare: {err}", file=sys.stderr)
        return 2
    print(compare(analyze(run_a), analyze(run_b), names))
    if args.plots:
        from mm_control.plots import compare_plots

        paths = compare_plots(run_a, run_b, args.plots, names)
        print(f"\n{len(paths)} figures written to {args.plots}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mm_control.analysis analyze|compare ...``"""
    argv = list(sys.argv[1:] if argv is None else argv)
    commands = {"analyze": main_analyze, "compare": main_compare}
    if not argv or argv[0] not in commands:
        print("usage: python -m mm_control.analysis {analyze,compare} ...", file=sys.stderr)
        return 2
    return commands[argv[0]](argv[1:])


__all__ = [
    "AnalysisConfig",
    "BagError",
    "Report",
    "RunData",
    "Series",
    "Signals",
    "analyze",
    "compare",
    "format_report",
    "load_run",
    "main_analyze",
    "main_compare",
    "report_to_json",
    "run_from_result",
    "signals",
]

if __name__ == "__main__":
    sys.exit(main())
