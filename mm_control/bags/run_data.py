"""What a run holds, as arrays: one ``Series`` per topic and the discrete events (goals,
plans, payload changes, diagnostics), from a bag (``bag_reading.load_run``) or an in-memory
run (``bag_reading.run_from_result``); with the topics and constants the analysis shares.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mm_control.bags.events import FaultRecord, SafetyRecord
from mm_control.laws.planner import CubicPlan
from mm_msgs_py import topics
from mm_msgs_py.messages import GoalPoint, TrajectoryKnots

TRACKING_STATE = "mm_tracking_controller/state"
BALANCING_STATE = "mm_balancing_controller/state"
STAMPED = (topics.GROUND_TRUTH, topics.MOTOR_FEEDBACK, TRACKING_STATE, BALANCING_STATE)
FLOAT_TOPICS = (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND, topics.MASS_ESTIMATE)
MOTORS = ("micro", "macro")
DEG = 180.0 / math.pi


class BagError(ValueError):
    """The bag cannot be analysed (missing, no ground truth, ambiguous namespace...)."""


@dataclass
class Series:
    """The messages of one topic: stamps, log times, and named columns (one row a message).

    ``ns`` is the header stamp for stamped messages and the log time otherwise [int64 ns];
    ``t`` = ns * 1e-9 [s].
    """

    ns: np.ndarray
    log_ns: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.ns * 1e-9

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def __len__(self) -> int:
        return len(self.ns)

    @classmethod
    def empty(cls) -> Series:
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), {})


@dataclass(frozen=True)
class GoalRecord:
    t: float  # s, log time
    points: tuple[GoalPoint, ...]


@dataclass(frozen=True)
class PlanRecord:
    """A published plan: ``t`` its log time [s]; ``knots`` as on the ``trajectory`` topic."""

    t: float
    knots: TrajectoryKnots

    @property
    def start(self) -> float:
        return self.knots.start_ns * 1e-9 + self.knots.times[0]

    @property
    def end(self) -> float:
        return self.knots.start_ns * 1e-9 + self.knots.times[-1]

    @property
    def is_move(self) -> bool:
        return len(self.knots.times) >= 2

    def plan(self) -> CubicPlan:
        """The plan the tracking controller samples (as ``planner_node.knots_to_plan``)."""
        start = self.knots.start_ns * 1e-9
        return CubicPlan.from_points(
            [start + t for t in self.knots.times], self.knots.positions, self.knots.velocities
        )


@dataclass(frozen=True)
class PayloadChange:
    """A pick or place seen in the ground truth: the first sample with the new mass."""

    t: float  # s
    index: int  # sample index on the ground-truth grid
    mass_before: float  # kg
    mass_after: float  # kg


@dataclass
class DiagnosticsSummary:
    messages: int = 0
    last: dict[str, dict[str, str]] = field(default_factory=dict)  # status -> key -> value
    worst_level: dict[str, int] = field(default_factory=dict)  # status -> max level seen


@dataclass
class RunData:
    """A run as arrays: one ``Series`` per topic, plus the discrete events."""

    source: str
    namespace: str
    truth: Series  # GroundTruth fields (without stamp_ns)
    feedback: Series  # MotorFeedback fields (without stamp_ns)
    micro_command: Series  # "data" [V]
    macro_command: Series  # "data" [V]
    mass_estimate: Series  # "data" [kg]
    tracking_state: Series  # the tracking law's state signals (reference, error, ...)
    balancing_state: Series  # the balancing law's state signals (target, ...)
    clock_ns: np.ndarray
    goals: list[GoalRecord]
    plans: list[PlanRecord]
    payload_changes: list[PayloadChange]
    diagnostics: DiagnosticsSummary
    message_counts: dict[str, int]  # topic (relative to the namespace) -> messages
    notes: list[str] = field(default_factory=list)
    faults: list[FaultRecord] = field(default_factory=list)  # from plant/faults
    safety: list[SafetyRecord] = field(default_factory=list)  # the supervisors' verdicts

    @property
    def t(self) -> np.ndarray:
        """The sample grid [s]: the ground truth's stamps."""
        return self.truth.t

    @property
    def message_total(self) -> int:
        return sum(self.message_counts.values())


def _shifted(series: Series, origin_ns: int) -> Series:
    if not len(series):
        return series
    return Series(series.ns - origin_ns, series.log_ns - origin_ns, series.columns)


def counted_from(run: RunData, origin_ns: int) -> RunData:
    """The same run with every time counted from ``origin_ns`` [node clock ns]: a real-time
    run's stamps are the plant node's clock, and ``origin_ns`` is its plant time 0 (lockstep
    stamps are plant time already: 0)."""
    if origin_ns == 0:
        return run
    dt = origin_ns * 1e-9
    return replace(
        run,
        truth=_shifted(run.truth, origin_ns),
        feedback=_shifted(run.feedback, origin_ns),
        micro_command=_shifted(run.micro_command, origin_ns),
        macro_command=_shifted(run.macro_command, origin_ns),
        mass_estimate=_shifted(run.mass_estimate, origin_ns),
        tracking_state=_shifted(run.tracking_state, origin_ns),
        balancing_state=_shifted(run.balancing_state, origin_ns),
        goals=[replace(g, t=g.t - dt) for g in run.goals],
        plans=[
            PlanRecord(p.t - dt, replace(p.knots, start_ns=p.knots.start_ns - origin_ns))
            for p in run.plans
        ],
        payload_changes=[replace(c, t=c.t - dt) for c in run.payload_changes],
        faults=[replace(f, start=f.start - dt, end=f.end - dt) for f in run.faults],
        safety=[replace(s, t=s.t - dt) for s in run.safety],
    )
