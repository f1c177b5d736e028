"""Analyse a recorded run: what the report's chapter 5 reports, from a rosbag2/MCAP bag.

    run    = load_run(BAG, namespace=None)     # rosbags AnyReader -> numpy arrays per signal
    report = analyze(run)                      # dataclasses; json.dumps(asdict(report)) works
    print(format_report(report))               # the summary table
    plots.make_plots(run, DIR)                 # figures 5-1 / 5-2 of the run, one PNG a concern
    print(compare(report_a, report_b, ("A", "B")))

``run_from_result(ClosedLoopResult)`` gives the same ``RunData`` for an in-memory run (no bag),
so a scenario run in memory and the same run recorded are analysed by the same code.

analysis: ROS-free, from run data to what the report reports. This package re-exports the
names of its modules, one concept each:

    run_signals     AnalysisConfig, Signals, signals (the sample grid)
    run_report      analyze, Report and the metrics of moves, payload, ratings, limiting
    fault_report    fault_responses: what each injected fault did
    report_format   report_to_json, format_report, compare
    plots           make_plots, compare_plots (matplotlib, Agg)

The run data itself (``RunData``, ``load_run``, ``run_from_result``) comes from
``mm_control.bags``; the time-series measures from ``mm_msgs_py.metrics``.

May import: ``mm_msgs_py``, ``mm_sim.model``, ``mm_control.laws``, ``mm_control.bags``,
numpy, matplotlib. Must not import: rclpy or any ROS message package, ``mm_control.nodes``,
``runs``, ``cli``.
"""

from __future__ import annotations

from mm_control.analysis.report_format import OPTIONAL as OPTIONAL
from mm_control.analysis.report_format import compare, format_report, report_to_json
from mm_control.analysis.run_report import LimitingEvent as LimitingEvent
from mm_control.analysis.run_report import LimitingSummary as LimitingSummary
from mm_control.analysis.run_report import MoveMetrics as MoveMetrics
from mm_control.analysis.run_report import PayloadMetrics as PayloadMetrics
from mm_control.analysis.run_report import RatingCheck as RatingCheck
from mm_control.analysis.run_report import Report, analyze
from mm_control.analysis.run_report import TrackingSummary as TrackingSummary
from mm_control.analysis.run_signals import AnalysisConfig, Signals, signals
from mm_control.analysis.run_signals import _reference_from_plans as _reference_from_plans
from mm_control.bags.reader import FEEDBACK_LAYOUT as FEEDBACK_LAYOUT
from mm_control.bags.reader import GROUND_TRUTH_LAYOUT as GROUND_TRUTH_LAYOUT
from mm_control.bags.reader import decode_joint_states as decode_joint_states
from mm_control.bags.reader import load_run, run_from_result
from mm_control.bags.run_data import BALANCING_STATE as BALANCING_STATE
from mm_control.bags.run_data import DEG as DEG
from mm_control.bags.run_data import FLOAT_TOPICS as FLOAT_TOPICS
from mm_control.bags.run_data import MOTORS as MOTORS
from mm_control.bags.run_data import STAMPED as STAMPED
from mm_control.bags.run_data import TRACKING_STATE as TRACKING_STATE
from mm_control.bags.run_data import BagError, RunData, Series
from mm_control.bags.run_data import DiagnosticsSummary as DiagnosticsSummary
from mm_control.bags.run_data import GoalRecord as GoalRecord
from mm_control.bags.run_data import PayloadChange as PayloadChange
from mm_control.bags.run_data import PlanRecord as PlanRecord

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
    "report_to_json",
    "run_from_result",
    "signals",
]
