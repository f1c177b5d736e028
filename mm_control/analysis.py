"""Analyse a recorded run: what the report's chapter 5 reports, from a rosbag2/MCAP bag.

    run    = load_run(BAG, namespace=None)     # rosbags AnyReader -> numpy arrays per signal
    report = analyze(run)                      # dataclasses; json.dumps(asdict(report)) works
    print(format_report(report))               # the summary table
    plots.make_plots(run, DIR)                 # figures 5-1 / 5-2 of the run, one PNG a concern
    print(compare(report_a, report_b, ("A", "B")))

``run_from_result(ClosedLoopResult)`` gives the same ``RunData`` for an in-memory run (no bag),
so a scenario run in memory and the same run recorded are analysed by the same code.

What is read (topics relative to the run's namespace; ``plant/ground_truth`` is required):

    plant/ground_truth          truth rows (mm_msgs_py.messages.GroundTruth fields), stamped
    motors/feedback             what the controllers saw (MotorFeedback fields)
    micro_motor/voltage_command, macro_motor/voltage_command     [V], by log time
    payload/mass_estimate       [kg], by log time
    mm_tracking_controller/state, mm_balancing_controller/state  (names -> values), stamped
    goal, trajectory            goals and the plans (TrajectoryKnots) the planner published
    plant/diagnostics           summarised: the last value of every key, the worst level
    /clock                      sim time

The sample grid is the ground truth's stamps. Unstamped topics (Float64) are put on it by log
time: each sample gets the last message logged at or before its stamp (exact in lockstep, where
the recorder logs at the sample's sim time; about one period late in real time). The reference
phi_d is the tracking state's ``reference`` (the plan sampled at the sample, by the controller)
or, without it, the recorded plans sampled at the sample times. Payload changes are the samples
at which the ground truth's mass differs from the previous sample's (a change takes effect from
the period that ends there, so it is detected within one period of the request).

Metrics (definitions in ``mm_control.metrics``; angles reported in degrees, nut in mm):

* per move (a plan with at least two knots, from its first to its last knot; cut short by the
  next plan): max and RMS of phi - phi_d, the error at its end, the max error while holding to
  the next move; the final approach (the plan's last segment to the next move) as a step
  response, python-control ``step_info`` on (phi - phi_d(start)) / (target - phi_d(start)):
  settling time (2 % band), rise time, overshoot (``metrics.step_info`` implements
  python-control's ``step_info`` definitions; the tests check it against python-control); and
  the time after the planned end until |phi - target| stays within ``settle_band_deg``. The
  approach and the hold end at the next move or payload change (the next disturbance).
* per payload interval (from the start, then after each change): the estimate's error at the
  end, its settling time into 5 % and 1 % bands of the true mass, the nut against the balance
  point a* = m g l / (k r) of the estimate and of the true mass.
* hardware ratings (report table 5-3, section 2-3-1): peak and RMS of both commanded voltages,
  true currents, motor speeds and torques k_i I, the nut speed, with the time over each rating
  and the longest uninterrupted time over it.
* amplifier limiting events, from the ground truth: the applied voltage differs from the
  (clamped) command (current limiting), commands beyond the supply or not finite, and the
  current limit in force dropping to the continuous value (surge budget used up).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from mm_control import metrics
from mm_control.planner import CubicPlan
from mm_msgs_py import topics
from mm_msgs_py.messages import (
    GROUND_TRUTH_NAMES,
    GoalPoint,
    GroundTruth,
    MessageFormatError,
    MotorFeedback,
    TrajectoryKnots,
    goal_points_from_msg,
)
from mm_sim.params import PlantParams

TRACKING_STATE = "mm_tracking_controller/state"
BALANCING_STATE = "mm_balancing_controller/state"
STAMPED = (topics.GROUND_TRUTH, topics.MOTOR_FEEDBACK, TRACKING_STATE, BALANCING_STATE)
FLOAT_TOPICS = (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND, topics.MASS_ESTIMATE)
MOTORS = ("micro", "macro")
DEG = 180.0 / math.pi


class BagError(ValueError):
    """The bag cannot be analysed (missing, no ground truth, ambiguous namespace...)."""


# =============================================================================================
# Data: what a bag (or an in-memory run) holds, as arrays
# =============================================================================================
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

    @property
    def t(self) -> np.ndarray:
        """The sample grid [s]: the ground truth's stamps."""
        return self.truth.t

    @property
    def message_total(self) -> int:
        return sum(self.message_counts.values())


# =============================================================================================
# Reading a bag
# =============================================================================================
def _field_layout(cls: Any, names: Sequence[str]) -> dict[str, tuple[str, str]]:
    """field -> (array, joint name) of a JointState view class, found by feeding its
    ``from_msg`` a message whose every entry is distinct (so it stays in step with
    ``mm_msgs_py.messages``)."""
    n = len(names)
    arrays = {"position": 1000.0, "velocity": 2000.0, "effort": 3000.0}
    stamp = SimpleNamespace(sec=0, nanosec=0)
    fake = SimpleNamespace(
        header=SimpleNamespace(stamp=stamp),
        name=list(names),
        **{a: [base + i for i in range(n)] for a, base in arrays.items()},
    )
    decoded = cls.from_msg(fake)
    layout = {}
    for f in cls._fields:
        if f == "stamp_ns":
            continue
        value = float(getattr(decoded, f))
        array = next(a for a, base in arrays.items() if base <= value < base + n)
        layout[f] = (array, names[round(value - arrays[array])])
    return layout


GROUND_TRUTH_LAYOUT = _field_layout(GroundTruth, GROUND_TRUTH_NAMES)
FEEDBACK_LAYOUT = _field_layout(MotorFeedback, (topics.MICRO_MOTOR, topics.MACRO_MOTOR))


def _align(offset: int, alignment: int) -> int:
    """CDR alignment is relative to the payload (after the 4-byte encapsulation header)."""
    rel = offset - 4
    return 4 + (rel + alignment - 1) // alignment * alignment


def _parse_joint_state_layout(data: bytes) -> dict[str, Any] | None:
    """Offsets of a little-endian CDR sensor_msgs/JointState: stamp, names, the three arrays."""
    if len(data) < 16 or data[0] != 0 or data[1] != 1:
        return None
    u32 = np.frombuffer
    o = 12  # encapsulation (4) + stamp sec, nanosec (8)
    n = int(u32(data, "<u4", 1, o)[0])
    o += 4 + n
    o = _align(o, 4)
    count = int(u32(data, "<u4", 1, o)[0])
    o += 4
    names = []
    for _ in range(count):
        o = _align(o, 4)
        n = int(u32(data, "<u4", 1, o)[0])
        names.append(data[o + 4 : o + 4 + n - 1].decode())
        o += 4 + n
    arrays = {}
    for a in ("position", "velocity", "effort"):
        o = _align(o, 4)
        k = int(u32(data, "<u4", 1, o)[0])
        o += 4
        if k:
            o = _align(o, 8)
        arrays[a] = (o, k)
        o += 8 * k
    if o > len(data):
        return None
    return {"names": names, "arrays": arrays}


def _decode_joint_states_fast(datas: list[bytes]) -> dict[str, Any] | None:
    """All messages of a topic at once, if they share one layout (same length, same names):
    the usual case, ~50x faster than one deserialization per message. None otherwise."""
    n = len(datas)
    length = len(datas[0])
    if any(len(d) != length for d in datas):
        return None
    layout = _parse_joint_state_layout(datas[0])
    if layout is None:
        return None
    rows = np.frombuffer(b"".join(datas), np.uint8).reshape(n, length)
    fixed = np.ones(length, bool)
    fixed[4:12] = False  # the stamp
    for o, k in layout["arrays"].values():
        fixed[o : o + 8 * k] = False
    if not np.array_equal(rows[:, fixed], np.broadcast_to(rows[0, fixed], (n, int(fixed.sum())))):
        return None  # names, frame ids or array lengths differ between messages
    sec = rows[:, 4:8].copy().view("<i4").ravel().astype(np.int64)
    nsec = rows[:, 8:12].copy().view("<u4").ravel().astype(np.int64)
    out: dict[str, Any] = {"ns": sec * 1_000_000_000 + nsec, "names": layout["names"]}
    for a, (o, k) in layout["arrays"].items():
        out[a] = rows[:, o : o + 8 * k].copy().view("<f8").reshape(n, k)
    return out


def _decode_joint_states_slow(reader: Any, msgtype: str, datas: list[bytes]) -> dict[str, Any]:
    """One deserialization per message; names may differ (columns are then NaN-filled)."""
    msgs = [reader.deserialize(d, msgtype) for d in datas]
    names: list[str] = []
    for m in msgs:
        for nm in m.name:
            if nm not in names:
                names.append(nm)
    col = {nm: i for i, nm in enumerate(names)}
    out: dict[str, Any] = {
        "ns": np.array(
            [int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec) for m in msgs],
            np.int64,
        ),
        "names": names,
    }
    for a in ("position", "velocity", "effort"):
        if all(len(getattr(m, a)) == 0 for m in msgs):
            out[a] = np.zeros((len(msgs), 0))
            continue
        arr = np.full((len(msgs), len(names)), np.nan)
        for r, m in enumerate(msgs):
            values = getattr(m, a)
            for nm, v in zip(m.name, values, strict=False):
                arr[r, col[nm]] = v
        out[a] = arr
    return out


def decode_joint_states(
    reader: Any, msgtype: str, datas: list[bytes], fast: bool = True
) -> dict[str, Any]:
    """{"ns", "names", "position", "velocity", "effort"} of JointState CDR messages.

    The fast path is checked against rosbags' deserializer on the first and last message and
    falls back to it on any difference."""
    if not datas:
        empty = np.zeros((0, 0))
        return {
            "ns": np.zeros(0, np.int64),
            "names": [],
            "position": empty,
            "velocity": empty,
            "effort": empty,
        }
    if fast:
        out = _decode_joint_states_fast(datas)
        if out is not None:
            for i in (0, len(datas) - 1):
                ref = _decode_joint_states_slow(reader, msgtype, [datas[i]])
                same = ref["names"] == out["names"] and ref["ns"][0] == out["ns"][i]
                for a in ("position", "velocity", "effort"):
                    same = same and np.array_equal(ref[a][0], out[a][i], equal_nan=True)
                if not same:
                    out = None
                    break
        if out is not None:
            return out
    return _decode_joint_states_slow(reader, msgtype, datas)


def _decode_fixed(
    reader: Any, msgtype: str, datas: list[bytes], dtype: str, get: Any, fast: bool = True
) -> np.ndarray:
    """Messages of one 8-byte field after the CDR header (Float64, Clock) as an array."""
    n = len(datas)
    if n == 0:
        return np.zeros(0, dtype)
    if fast:
        blob = b"".join(datas)
        if len(blob) == 12 * n:
            rows = np.frombuffer(blob, np.uint8).reshape(n, 12)
            if (
                rows[0, 0] == 0
                and rows[0, 1] == 1
                and np.array_equal(rows[:, :4], np.broadcast_to(rows[0, :4], (n, 4)))
            ):
                if dtype == "<f8":
                    out = rows[:, 4:12].copy().view("<f8").ravel()
                else:  # builtin_interfaces/Time -> ns
                    sec = rows[:, 4:8].copy().view("<i4").ravel().astype(np.int64)
                    nsec = rows[:, 8:12].copy().view("<u4").ravel().astype(np.int64)
                    out = sec * 1_000_000_000 + nsec
                if all(out[i] == get(reader.deserialize(datas[i], msgtype)) for i in (0, n - 1)):
                    return out
    return np.array([get(reader.deserialize(d, msgtype)) for d in datas], dtype)


def _float_data(m: Any) -> float:
    return float(m.data)


def _clock_ns(m: Any) -> int:
    return int(m.clock.sec) * 1_000_000_000 + int(m.clock.nanosec)


def _relative(topic: str, ns: str) -> str | None:
    if topic == topics.CLOCK:
        return topics.CLOCK
    prefix = ns + "/"
    return topic[len(prefix) :] if topic.startswith(prefix) else None


def _find_namespace(names: Sequence[str], namespace: str | None) -> str:
    if namespace is not None:
        ns = namespace.strip("/")
        return "/" + ns if ns else ""
    suffix = "/" + topics.GROUND_TRUTH
    found = sorted({n[: -len(suffix)] for n in names if n.endswith(suffix)})
    if not found:
        raise BagError(
            f"no {topics.GROUND_TRUTH} topic in the bag (topics: {sorted(names)}); the analysis "
            "needs the plant's ground truth"
        )
    if len(found) > 1:
        raise BagError(
            f"the bag holds several runs (namespaces {[f or '/' for f in found]}): pass "
            "namespace (--namespace NS)"
        )
    return found[0]


def _payload_changes(truth: Series) -> list[PayloadChange]:
    if "payload_mass" not in truth or len(truth) < 2:
        return []
    m = truth["payload_mass"]
    idx = np.nonzero(np.abs(np.diff(m)) > 1e-12)[0] + 1
    t = truth.t
    return [PayloadChange(float(t[i]), int(i), float(m[i - 1]), float(m[i])) for i in idx]


def _state_series(decoded: dict[str, Any], log_ns: np.ndarray) -> Series:
    pos = decoded["position"]
    return Series(
        decoded["ns"], log_ns, {nm: pos[:, i].copy() for i, nm in enumerate(decoded["names"])}
    )


def _layout_series(
    decoded: dict[str, Any], log_ns: np.ndarray, layout: dict[str, tuple[str, str]], what: str
) -> Series:
    names = decoded["names"]
    cols = {}
    for f, (array, joint) in layout.items():
        if joint not in names:
            raise MessageFormatError(f"{what}: joint {joint!r} missing (names {names})")
        cols[f] = decoded[array][:, names.index(joint)].copy()
    return Series(decoded["ns"], log_ns, cols)


def load_run(bag_path: str | Path, namespace: str | None = None, fast: bool = True) -> RunData:
    """Read a rosbag2 bag (MCAP or sqlite3, CDR) with rosbags' AnyReader into ``RunData``.

    ``namespace``: the run's namespace ("/joint4"); None = the one holding plant/ground_truth.
    ``fast=False`` deserializes every message with rosbags (the fast path gives the same
    arrays, checked per topic)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(bag_path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        ns = _find_namespace([c.topic for c in reader.connections], namespace)
        wanted = {}
        msgtypes: dict[str, str] = {}
        for c in reader.connections:
            rel = _relative(c.topic, ns)
            if rel is not None:
                wanted[c.id] = rel
                msgtypes[rel] = c.msgtype
        data: dict[str, list[bytes]] = {rel: [] for rel in msgtypes}
        log: dict[str, list[int]] = {rel: [] for rel in msgtypes}
        conns = [c for c in reader.connections if c.id in wanted]
        for conn, timestamp, raw in reader.messages(connections=conns):
            rel = wanted[conn.id]
            data[rel].append(raw)
            log[rel].append(timestamp)
        counts = {rel: len(v) for rel, v in data.items()}
        log_ns = {rel: np.array(v, np.int64) for rel, v in log.items()}
        notes: list[str] = []

        def joint_states(rel: str) -> dict[str, Any] | None:
            if not data.get(rel):
                return None
            return decode_joint_states(reader, msgtypes[rel], data[rel], fast)

        gt = joint_states(topics.GROUND_TRUTH)
        if gt is None:
            raise BagError(f"{ns}/{topics.GROUND_TRUTH} has no messages")
        truth = _layout_series(
            gt, log_ns[topics.GROUND_TRUTH], GROUND_TRUTH_LAYOUT, "ground truth"
        )
        fb = joint_states(topics.MOTOR_FEEDBACK)
        feedback = (
            _layout_series(fb, log_ns[topics.MOTOR_FEEDBACK], FEEDBACK_LAYOUT, "feedback")
            if fb is not None
            else Series.empty()
        )
        states = {}
        for rel in (TRACKING_STATE, BALANCING_STATE):
            dec = joint_states(rel)
            states[rel] = _state_series(dec, log_ns[rel]) if dec is not None else Series.empty()
        floats = {}
        for rel in FLOAT_TOPICS:
            if data.get(rel):
                values = _decode_fixed(reader, msgtypes[rel], data[rel], "<f8", _float_data, fast)
                floats[rel] = Series(log_ns[rel], log_ns[rel], {"data": values})
            else:
                floats[rel] = Series.empty()
                notes.append(
                    f"no {rel} messages"
                    + (
                        ": m_hat from the tracking state, if recorded"
                        if rel == topics.MASS_ESTIMATE
                        else ""
                    )
                )
        clock = (
            _decode_fixed(
                reader, msgtypes[topics.CLOCK], data[topics.CLOCK], "<i8", _clock_ns, fast
            )
            if data.get(topics.CLOCK)
            else np.zeros(0, np.int64)
        )
        goals, plans = [], []
        for rel, out in ((topics.GOAL, goals), (topics.TRAJECTORY, plans)):
            for raw, stamp in zip(data.get(rel, []), log.get(rel, []), strict=True):
                msg = reader.deserialize(raw, msgtypes[rel])
                try:
                    if rel == topics.GOAL:
                        out.append(GoalRecord(stamp * 1e-9, tuple(goal_points_from_msg(msg))))
                    else:
                        out.append(PlanRecord(stamp * 1e-9, TrajectoryKnots.from_msg(msg)))
                except MessageFormatError as err:
                    notes.append(f"{rel} message at {stamp * 1e-9:.3f} s ignored: {err}")
        diag = DiagnosticsSummary()
        for raw in data.get(topics.DIAGNOSTICS, []):
            msg = reader.deserialize(raw, msgtypes[topics.DIAGNOSTICS])
            diag.messages += 1
            for st in msg.status:
                level = (
                    st.level if isinstance(st.level, int) else int.from_bytes(st.level, "little")
                )
                diag.last[st.name] = {kv.key: kv.value for kv in st.values}
                diag.worst_level[st.name] = max(diag.worst_level.get(st.name, 0), level)
    consequence = {TRACKING_STATE: ": phi_d is the recorded plans sampled at the sample times"}
    for rel in (topics.MOTOR_FEEDBACK, TRACKING_STATE, BALANCING_STATE):
        if not counts.get(rel):
            notes.append(f"no {rel} messages{consequence.get(rel, '')}")
    return RunData(
        source=str(path),
        namespace=ns or "/",
        truth=truth,
        feedback=feedback,
        micro_command=floats[topics.MICRO_VOLTAGE_COMMAND],
        macro_command=floats[topics.MACRO_VOLTAGE_COMMAND],
        mass_estimate=floats[topics.MASS_ESTIMATE],
        tracking_state=states[TRACKING_STATE],
        balancing_state=states[BALANCING_STATE],
        clock_ns=clock,
        goals=goals,
        plans=plans,
        payload_changes=_payload_changes(truth),
        diagnostics=diag,
        message_counts=counts,
        notes=notes,
    )


def _duration_quantized(seconds: float) -> float:
    """A time as a builtin_interfaces/Duration carries it (ns) and messages.py reads it back."""
    sec, nsec = divmod(round(seconds * 1e9), 1_000_000_000)
    return int(sec) + int(nsec) * 1e-9


def run_from_result(result: Any, source: str = "in-memory run") -> RunData:
    """``RunData`` of an in-memory ``closed_loop.ClosedLoopResult`` (the signals it records).

    Commands, estimates and the reference are on the sample grid already; plans are quantized
    to ns as the ``trajectory`` topic carries them. Without a bag there are no feedback,
    diagnostics or goal messages."""
    t = np.asarray(result.t, dtype=float)
    ns = np.round(t * 1e9).astype(np.int64)
    n = len(t)
    applied = result.extras.get("applied_voltages", np.full((n, 2), np.nan))
    limits = result.extras.get("current_limits", np.full((n, 2), np.nan))
    commanded = np.zeros((n, 2))  # the plant's view: the command of the period ending at k
    commanded[1:] = result.voltages[:-1]
    truth = Series(
        ns,
        ns,
        {
            "link_angle": result.phi,
            "nut_position": result.a,
            "nut_rate": result.nut_speed,
            "micro_rate": result.speeds[:, 0],
            "macro_rate": result.speeds[:, 1],
            "micro_current": result.currents[:, 0],
            "macro_current": result.currents[:, 1],
            "payload_mass": result.m_true,
            "micro_voltage_applied": applied[:, 0],
            "macro_voltage_applied": applied[:, 1],
            "micro_voltage_command": commanded[:, 0],
            "macro_voltage_command": commanded[:, 1],
            "micro_current_limit": limits[:, 0],
            "macro_current_limit": limits[:, 1],
        },
    )
    plans = []
    for t_set, plan in getattr(result, "plans", []):
        if len(plan.knots) < 2:
            continue  # a hold, not a published plan
        start = plan.knots[0].t
        knots = TrajectoryKnots(
            start_ns=round(start * 1e9),
            times=tuple(_duration_quantized(k.t - start) for k in plan.knots),
            positions=tuple(k.pos for k in plan.knots),
            velocities=tuple(k.vel for k in plan.knots),
            accelerations=tuple(k.acc for k in plan.knots),
        )
        plans.append(PlanRecord(round(t_set * 1e9) * 1e-9, knots))
    return RunData(
        source=source,
        namespace="/",
        truth=truth,
        feedback=Series.empty(),
        micro_command=Series(ns, ns, {"data": result.voltages[:, 0]}),
        macro_command=Series(ns, ns, {"data": result.voltages[:, 1]}),
        mass_estimate=Series(ns, ns, {"data": result.m_hat}),
        tracking_state=Series(ns, ns, {"reference": result.phi_d, "mass_estimate": result.m_hat}),
        balancing_state=Series.empty(),
        clock_ns=ns,
        goals=[],
        plans=plans,
        payload_changes=_payload_changes(truth),
        diagnostics=DiagnosticsSummary(),
        message_counts={},
    )


# =============================================================================================
# Signals on the sample grid
# =============================================================================================
@dataclass(frozen=True)
class AnalysisConfig:
    """Thresholds of the analysis; ``plant`` gives the limits (table 5-3) and constants."""

    plant: PlantParams = field(default_factory=PlantParams)
    tracking_spec_deg: float = 0.5  # the report's requirement on |phi - phi_d|
    settling_threshold: float = 0.02  # step_info band, fraction of the final approach
    settle_band_deg: float = 0.05  # |phi - target| band after the planned end of a move
    mass_bands: tuple[float, float] = (0.05, 0.01)  # relative bands for the estimate
    nut_band: float = 1e-3  # m, nut to the true mass's balance point
    peak_torque_factor: float = 4.0  # report: peak torque limited to 4..5 x continuous


@dataclass
class Signals:
    """Everything the metrics and plots use, one row per ground-truth sample (SI units)."""

    t: np.ndarray
    phi: np.ndarray
    phi_d: np.ndarray
    a: np.ndarray
    m_true: np.ndarray
    m_hat: np.ndarray
    a_balance_estimate: np.ndarray
    a_balance_true: np.ndarray
    v_command: np.ndarray  # (N, 2) the controllers' answer to sample k [V]
    v_plant_command: np.ndarray  # (N, 2) the command the plant applied over the period ending at k
    v_applied: np.ndarray  # (N, 2) applied over the period ending at k
    current: np.ndarray  # (N, 2) true [A]
    current_limit: np.ndarray  # (N, 2) in force [A]
    speed: np.ndarray  # (N, 2) beta', theta' [rad/s]
    torque: np.ndarray  # (N, 2) k_i I_m, k_I I_M [N m]
    nut_speed: np.ndarray  # a' [m/s]
    period: float

    @property
    def error(self) -> np.ndarray:
        return self.phi - self.phi_d


def _on_grid(grid_ns: np.ndarray, series: Series, column: str) -> np.ndarray:
    """The column's last value at or before each grid stamp (NaN before its first message)."""
    if column not in series or len(series) == 0:
        return np.full(len(grid_ns), np.nan)
    order = np.argsort(series.ns, kind="stable")
    ns, values = series.ns[order], series[column][order]
    idx = np.searchsorted(ns, grid_ns, side="right") - 1
    out = values[np.clip(idx, 0, None)].astype(float)
    out[idx < 0] = np.nan
    return out


def _first_available(*arrays: np.ndarray) -> np.ndarray:
    for a in arrays:
        if np.any(np.isfinite(a)):
            return a
    return arrays[-1]


def _reference_from_plans(t: np.ndarray, plans: list[PlanRecord], phi: np.ndarray) -> np.ndarray:
    ref = np.full(len(t), np.nan)
    if len(phi):
        ref[:] = phi[0]  # before any plan the controller holds the first angle
    for i, p in enumerate(plans):
        t_to = plans[i + 1].t if i + 1 < len(plans) else math.inf
        mask = (t >= p.t - 1e-12) & (t < t_to - 1e-12)
        plan = p.plan()
        ref[mask] = [plan.sample(x).pos for x in t[mask]]
    return ref


def signals(run: RunData, config: AnalysisConfig | None = None) -> Signals:
    """The run's signals on the ground-truth grid (see the module docstring for the sources)."""
    cfg = config or AnalysisConfig()
    p = cfg.plant
    tr = run.truth
    grid = tr.ns
    t = tr.t
    n = len(t)
    phi = tr["link_angle"]
    ref = _on_grid(grid, run.tracking_state, "reference")
    if not np.any(np.isfinite(ref)):
        ref = _reference_from_plans(t, run.plans, phi)
    m_hat = _first_available(
        _on_grid(grid, run.mass_estimate, "data"),
        _on_grid(grid, run.tracking_state, "mass_estimate"),
    )

    def pair(name: str) -> np.ndarray:
        return np.column_stack([tr[f"micro_{name}"], tr[f"macro_{name}"]])

    plant_cmd = pair("voltage_command")
    shifted = np.full((n, 2), np.nan)  # truth[k+1] carries the answer to sample k
    shifted[:-1] = plant_cmd[1:]
    v_cmd = np.column_stack(
        [
            _first_available(
                _on_grid(grid, cmd, "data"), _on_grid(grid, state, "voltage"), shifted[:, i]
            )
            for i, (cmd, state) in enumerate(
                ((run.micro_command, run.tracking_state), (run.macro_command, run.balancing_state))
            )
        ]
    )
    current = pair("current")
    gain = p.link.gravity * p.link.link_length / (p.link.spring_stiffness * p.link.spring_radius)
    return Signals(
        t=t,
        phi=phi,
        phi_d=ref,
        a=tr["nut_position"],
        m_true=tr["payload_mass"],
        m_hat=m_hat,
        a_balance_estimate=m_hat * gain,
        a_balance_true=tr["payload_mass"] * gain,
        v_command=v_cmd,
        v_plant_command=plant_cmd,
        v_applied=pair("voltage_applied"),
        current=current,
        current_limit=pair("current_limit"),
        speed=pair("rate"),
        torque=current * np.array([p.micro.torque_constant, p.macro.torque_constant]),
        nut_speed=tr["nut_rate"],
        period=float(np.median(np.diff(t))) if n > 1 else p.control_period,
    )


# =============================================================================================
# The report
# =============================================================================================
@dataclass
class MoveMetrics:
    """One move (a plan). Angles in degrees, times in seconds (absolute: sim time)."""

    index: int
    start: float
    end: float  # the planned end (last knot)
    from_deg: float  # phi_d at the start
    to_deg: float  # the last knot
    interrupted: bool  # a new plan started before the end
    max_abs_error_deg: float  # |phi - phi_d| from start to end
    rms_error_deg: float
    error_at_end_deg: float  # phi - phi_d at the end
    hold_until: float  # the next move's start or payload change (or the end of the run)
    max_abs_error_hold_deg: float  # |phi - phi_d| from the end to hold_until
    # the final approach (last segment to hold_until) as a step response, python-control
    approach_start: float
    settling_time: float  # s after approach_start, 2 % band (settling_threshold); inf: never
    rise_time: float  # s, 10 % -> 90 %
    overshoot_percent: float  # of the approach's amplitude
    overshoot_deg: float  # max excursion past the target
    settle_after_end: float  # s after ``end`` until |phi - target| <= settle_band_deg for good


@dataclass
class PayloadMetrics:
    """One interval of constant true payload: from the start, or from a pick / place."""

    start: float
    end: float  # last sample before the next change (or of the run)
    true_mass: float  # kg
    previous_mass: float | None  # kg before the change (None: the run's start)
    estimate_at_start: float  # kg
    estimate_at_end: float
    error_at_end: float  # kg, m_hat - m
    error_at_end_percent: float
    settling_time_5pct: float  # s after start into +-5 % of m for good (inf: never)
    settling_time_1pct: float
    nut_minus_estimate_balance_end_mm: float  # a - a*(m_hat) at the end
    nut_minus_true_balance_end_mm: float  # a - a*(m) at the end
    max_abs_nut_minus_estimate_balance_mm: float  # over the interval
    nut_settling_time: float  # s after start until |a - a*(m)| <= nut_band for good
    max_abs_nut_minus_estimate_balance_settled_mm: float  # from nut_settling_time to the end
    max_abs_error_deg: float  # tracking |phi - phi_d| over the interval (the pick's transient)


@dataclass
class RatingCheck:
    """Peak / RMS of one signal against one rating (report table 5-3)."""

    signal: str  # e.g. "micro current"
    unit: str
    peak: float
    rms: float
    rating: str  # what the limit is
    limit: float
    time_over: float  # s with |x| over the limit (voltage: at the supply rail)
    longest_over: float  # s, longest uninterrupted
    ok: bool
    rule: str  # what ``ok`` checks


@dataclass
class LimitingEvent:
    """A run of periods in which the amplifier limited, from the ground truth.

    current_limited / voltage_clamped / invalid_command: ``start`` .. ``end`` are the stamps of
    the samples that end the affected periods (a row's applied and commanded voltages are those
    of the period that ends at it). surge_exhausted: the stamps at which the limit in force
    (from that sample on) is the continuous current; its peak current is over the periods that
    follow them.
    """

    motor: str
    kind: str  # current_limited | voltage_clamped | invalid_command | surge_exhausted
    start: float
    end: float
    duration: float  # s
    periods: int
    peak_current: float  # A, max |I| during the event
    max_voltage_reduction: float  # V, max |clamped command - applied|


@dataclass
class LimitingSummary:
    motor: str
    kind: str
    events: int
    total_time: float  # s


@dataclass
class TrackingSummary:
    max_abs_error_deg: float
    rms_error_deg: float
    time_over_spec: float  # s with |phi - phi_d| > tracking_spec_deg
    spec_deg: float
    max_abs_nut_minus_estimate_balance_mm: float
    rms_nut_minus_estimate_balance_mm: float
    max_abs_nut_minus_true_balance_mm: float


@dataclass
class Report:
    source: str
    namespace: str
    start: float
    end: float
    samples: int
    period: float
    messages: int
    message_counts: dict[str, int]
    tracking: TrackingSummary
    moves: list[MoveMetrics]
    payload_changes: list[PayloadChange]
    payload: list[PayloadMetrics]
    ratings: list[RatingCheck]
    within_ratings: bool
    limiting_summary: list[LimitingSummary]
    limiting_events: list[LimitingEvent]
    diagnostics: dict[str, dict[str, str]]  # status -> key -> value, the last message
    diagnostics_worst_level: dict[str, int]  # status -> highest level seen (0 OK, 1 WARN, 2 ERROR)
    notes: list[str]
    thresholds: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _f(x: Any) -> float:
    return float(x)


def _masked_stat(fn: Any, x: np.ndarray, mask: np.ndarray | None = None) -> float:
    """fn (peak_abs / rms) over the finite samples of 1-D ``x`` in ``mask``; NaN if none (a
    signal missing from a bag, e.g. before the first message of its topic, is NaN)."""
    m = np.isfinite(x) if mask is None else mask & np.isfinite(x)
    return float(fn(x, m)) if np.any(m) else math.nan


def _peak(x: np.ndarray) -> float:
    return _masked_stat(metrics.peak_abs, x)


def _rms(x: np.ndarray) -> float:
    return _masked_stat(metrics.rms, x)


def _step_metrics(
    t: np.ndarray, y: np.ndarray, t0: float, y0: float, target: float, threshold: float
) -> tuple[float, float, float, float]:
    """(settling time, rise time, overshoot %, overshoot in y units) of y from y0 to target:
    ``metrics.step_info`` (python-control's definitions) on the normalised response."""
    amplitude = target - y0
    if not len(t) or abs(amplitude) < 1e-9:
        return math.nan, math.nan, math.nan, math.nan
    over = max(float(np.max(np.sign(amplitude) * (y - target))), 0.0)
    info = metrics.step_info((y - y0) / amplitude, t - t0, 1.0, threshold)
    settling = info["SettlingTime"]
    return (
        math.inf if math.isnan(settling) else settling,
        info["RiseTime"],
        info["Overshoot"],
        over,
    )


def _moves(run: RunData, s: Signals, cfg: AnalysisConfig) -> list[MoveMetrics]:
    t, err = s.t, s.error
    plans = sorted((p for p in run.plans if p.is_move), key=lambda p: p.start)
    h = metrics.half_period(t)
    out = []
    for i, p in enumerate(plans):
        start, end = p.start, p.end
        next_start = plans[i + 1].start if i + 1 < len(plans) else float(t[-1])
        interrupted = next_start < end - h
        later_changes = [c.t for c in run.payload_changes if c.t > end + h]
        hold_until = min([next_start, *later_changes]) if not interrupted else next_start
        move_end = min(end, hold_until)
        w_move = metrics.window(t, start, move_end)
        w_hold = metrics.window(t, move_end, hold_until) & (t > move_end + h)
        knots = p.knots
        approach_start = knots.start_ns * 1e-9 + knots.times[-2]
        target = knots.positions[-1]
        w_app = metrics.window(t, approach_start, hold_until)
        i0 = metrics.index_at(t, approach_start)
        settle, rise, os_pct, os_rad = _step_metrics(
            t[w_app], s.phi[w_app], t[i0], s.phi_d[i0], target, cfg.settling_threshold
        )
        after = (
            metrics.settling_time(t, s.phi, target, cfg.settle_band_deg / DEG, end, hold_until)
            if not interrupted
            else math.nan
        )
        i_start = metrics.index_at(t, start)
        out.append(
            MoveMetrics(
                index=i + 1,
                start=start,
                end=end,
                from_deg=_f(s.phi_d[i_start] * DEG),
                to_deg=target * DEG,
                interrupted=interrupted,
                max_abs_error_deg=_masked_stat(metrics.peak_abs, err, w_move) * DEG,
                rms_error_deg=_masked_stat(metrics.rms, err, w_move) * DEG,
                error_at_end_deg=_f(err[metrics.index_at(t, move_end)] * DEG),
                hold_until=hold_until,
                max_abs_error_hold_deg=_masked_stat(metrics.peak_abs, err, w_hold) * DEG,
                approach_start=approach_start,
                settling_time=settle,
                rise_time=rise,
                overshoot_percent=os_pct,
                overshoot_deg=os_rad * DEG,
                settle_after_end=after,
            )
        )
    return out


def _payload(run: RunData, s: Signals, cfg: AnalysisConfig) -> list[PayloadMetrics]:
    t = s.t
    if not len(t):
        return []
    bounds = [(float(t[0]), None)] + [(c.t, c) for c in run.payload_changes]
    lk = cfg.plant.link
    gain = lk.gravity * lk.link_length / (lk.spring_stiffness * lk.spring_radius)
    out = []
    for j, (t0, change) in enumerate(bounds):
        i0 = metrics.index_at(t, t0)
        i1 = run.payload_changes[j].index - 1 if j < len(run.payload_changes) else len(t) - 1
        t1 = float(t[i1])
        m = float(s.m_true[i0])
        a_true = m * gain
        lo5, lo1 = cfg.mass_bands
        w = metrics.window(t, t0, t1)
        dev = s.a - s.a_balance_estimate
        nut_settle = metrics.settling_time(t, s.a, a_true, cfg.nut_band, t0, t1)
        w_settled = (
            metrics.window(t, t0 + nut_settle, t1) if math.isfinite(nut_settle) else w & False
        )
        out.append(
            PayloadMetrics(
                start=t0,
                end=t1,
                true_mass=m,
                previous_mass=None if change is None else change.mass_before,
                estimate_at_start=_f(s.m_hat[i0]),
                estimate_at_end=_f(s.m_hat[i1]),
                error_at_end=_f(s.m_hat[i1] - m),
                error_at_end_percent=_f(100.0 * (s.m_hat[i1] - m) / m) if m else math.nan,
                settling_time_5pct=metrics.settling_time(t, s.m_hat, m, lo5 * m, t0, t1),
                settling_time_1pct=metrics.settling_time(t, s.m_hat, m, lo1 * m, t0, t1),
                nut_minus_estimate_balance_end_mm=_f(1e3 * dev[i1]),
                nut_minus_true_balance_end_mm=_f(1e3 * (s.a[i1] - a_true)),
                max_abs_nut_minus_estimate_balance_mm=1e3 * _masked_stat(metrics.peak_abs, dev, w),
                nut_settling_time=nut_settle,
                max_abs_nut_minus_estimate_balance_settled_mm=1e3
                * _masked_stat(metrics.peak_abs, dev, w_settled),
                max_abs_error_deg=_masked_stat(metrics.peak_abs, s.error, w) * DEG,
            )
        )
    return out


def _ratings(s: Signals, cfg: AnalysisConfig) -> list[RatingCheck]:
    p, t = cfg.plant, s.t
    amp = p.amplifier
    out = []

    def add(
        signal: str,
        unit: str,
        x: np.ndarray,
        rating: str,
        limit: float,
        ok_rule: str,
        over_limit: float | None = None,
        ok: bool | None = None,
        forward: bool = False,
    ) -> None:
        over = limit if over_limit is None else over_limit
        peak, rms = _peak(x), _rms(x)
        out.append(
            RatingCheck(
                signal,
                unit,
                peak,
                rms,
                rating,
                limit,
                metrics.time_over(t, x, over, forward),
                metrics.longest_run_over(t, x, over, forward),
                bool(peak <= limit if ok is None else ok),
                ok_rule,
            )
        )

    for i, (name, motor) in enumerate((("micro", p.micro), ("macro", p.macro))):
        v = s.v_command[:, i]
        add(
            f"{name} voltage",
            "V",
            v,
            f"supply +-{amp.max_voltage:g} V",
            amp.max_voltage,
            "peak <= supply; time over = time at the rail",
            over_limit=amp.max_voltage * (1 - 1e-9),
            forward=True,
            ok=_peak(v) <= amp.max_voltage * (1 + 1e-9),
        )
        cur = s.current[:, i]
        cont = amp.continuous_current
        longest = metrics.longest_run_over(t, cur, cont * (1 + 1e-9))
        add(
            f"{name} current",
            "A",
            cur,
            f"{cont:g} A continuous",
            cont,
            f"no run over it longer than the {amp.surge_duration:g} s surge",
            over_limit=cont * (1 + 1e-9),
            ok=longest <= amp.surge_duration + 1e-9,
        )
        add(
            f"{name} current",
            "A",
            cur,
            f"{amp.surge_current:g} A surge",
            amp.surge_current,
            "peak <= surge (to rounding)",
            over_limit=amp.surge_current * (1 + 1e-6),
            ok=_peak(cur) <= amp.surge_current * (1 + 1e-6),
        )
        add(
            f"{name} speed",
            "rad/s",
            s.speed[:, i],
            f"max {motor.rated_speed:g} rad/s",
            motor.rated_speed,
            "peak <= rated speed",
        )
        tau = s.torque[:, i]
        factor = cfg.peak_torque_factor
        add(
            f"{name} torque",
            "N m",
            tau,
            f"{motor.rated_torque:g} N m continuous",
            motor.rated_torque,
            f"RMS <= rating and peak <= {factor:g} x rating",
            ok=_rms(tau) <= motor.rated_torque and _peak(tau) <= factor * motor.rated_torque,
        )
    nut_limit = p.transmission.nut_position(p.macro.rated_speed)
    add(
        "nut speed",
        "m/s",
        s.nut_speed,
        f"{nut_limit:.3g} m/s (macro rated speed)",
        nut_limit,
        "peak <= the macro's rated speed at the nut",
    )
    return out


def _limiting(s: Signals, cfg: AnalysisConfig) -> list[LimitingEvent]:
    amp = cfg.plant.amplifier
    t, dt = s.t, metrics.periods(s.t)
    out = []
    for i, motor in enumerate(MOTORS):
        cmd, applied = s.v_plant_command[:, i], s.v_applied[:, i]
        finite = np.isfinite(cmd)
        expected = np.where(
            finite, np.clip(np.nan_to_num(cmd), -amp.max_voltage, amp.max_voltage), 0.0
        )
        reduction = np.abs(expected - applied)
        kinds = {
            "current_limited": reduction > 1e-9 * (1.0 + np.abs(expected)),
            "voltage_clamped": finite & (np.abs(np.nan_to_num(cmd)) > amp.max_voltage),
            "invalid_command": ~finite,
            "surge_exhausted": s.current_limit[:, i] < amp.surge_current * (1 - 1e-9),
        }
        for kind, mask in kinds.items():
            for i0, i1 in metrics.runs(mask):
                red = reduction[i0:i1]
                if kind == "surge_exhausted":  # the limit set at i0 acts on the next periods
                    j0, j1 = min(i0 + 1, len(t) - 1), min(i1 + 1, len(t))
                    duration = float(np.sum(dt[j0:j1]))
                else:
                    j0, j1 = i0, i1
                    duration = float(np.sum(dt[i0:i1]))
                out.append(
                    LimitingEvent(
                        motor,
                        kind,
                        float(t[i0]),
                        float(t[i1 - 1]),
                        duration,
                        i1 - i0,
                        float(np.max(np.abs(s.current[j0:j1, i]))),
                        float(np.max(red)) if kind != "surge_exhausted" else 0.0,
                    )
                )
    out.sort(key=lambda e: (e.start, e.motor, e.kind))
    return out


def _limiting_summary(events: list[LimitingEvent]) -> list[LimitingSummary]:
    out = []
    for motor in MOTORS:
        for kind in ("current_limited", "voltage_clamped", "invalid_command", "surge_exhausted"):
            ev = [e for e in events if e.motor == motor and e.kind == kind]
            out.append(LimitingSummary(motor, kind, len(ev), sum(e.duration for e in ev)))
    return out


def analyze(run: RunData, config: AnalysisConfig | None = None) -> Report:
    """All the metrics of the module docstring, as a ``Report``."""
    cfg = config or AnalysisConfig()
    s = signals(run, cfg)
    t, err = s.t, s.error
    events = _limiting(s, cfg)
    ratings = _ratings(s, cfg)
    dev_est = s.a - s.a_balance_estimate
    return Report(
        source=run.source,
        namespace=run.namespace,
        start=float(t[0]),
        end=float(t[-1]),
        samples=len(t),
        period=s.period,
        messages=run.message_total,
        message_counts=dict(sorted(run.message_counts.items())),
        tracking=TrackingSummary(
            max_abs_error_deg=_peak(err) * DEG,
            rms_error_deg=_rms(err) * DEG,
            time_over_spec=metrics.time_over(t, err, cfg.tracking_spec_deg / DEG),
            spec_deg=cfg.tracking_spec_deg,
            max_abs_nut_minus_estimate_balance_mm=1e3 * _peak(dev_est),
            rms_nut_minus_estimate_balance_mm=1e3 * _rms(dev_est),
            max_abs_nut_minus_true_balance_mm=1e3 * _peak(s.a - s.a_balance_true),
        ),
        moves=_moves(run, s, cfg),
        payload_changes=list(run.payload_changes),
        payload=_payload(run, s, cfg),
        ratings=ratings,
        within_ratings=all(r.ok for r in ratings),
        limiting_summary=_limiting_summary(events),
        limiting_events=events,
        diagnostics=run.diagnostics.last,
        diagnostics_worst_level=run.diagnostics.worst_level,
        notes=list(run.notes),
        thresholds={
            "tracking_spec_deg": cfg.tracking_spec_deg,
            "settling_threshold": cfg.settling_threshold,
            "settle_band_deg": cfg.settle_band_deg,
            "mass_band_5pct": cfg.mass_bands[0],
            "mass_band_1pct": cfg.mass_bands[1],
            "nut_band_m": cfg.nut_band,
            "peak_torque_factor": cfg.peak_torque_factor,
        },
    )


# =============================================================================================
# Output: JSON, the summary table, comparison
# =============================================================================================
def _json_safe(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_json_safe(v) for v in x]
    return x


def report_to_json(report: Report, indent: int | None = 2) -> str:
    """Strict JSON of ``asdict(report)``: non-finite numbers (inf = never settled, NaN = not
    applicable) become null."""
    return json.dumps(_json_safe(asdict(report)), indent=indent, allow_nan=False)


def _num(x: float | None, fmt: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "never" if x > 0 else "-inf"
    return format(x, fmt)


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]], indent: str = "  ") -> str:
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]

    def line(cells: Sequence[str]) -> str:
        return (
            indent
            + "  ".join(
                c.ljust(w) if i == 0 else c.rjust(w)
                for i, (c, w) in enumerate(zip(cells, widths, strict=True))
            ).rstrip()
        )

    return "\n".join(
        [line(headers), indent + "  ".join("-" * w for w in widths)] + [line(r) for r in rows]
    )


def format_report(report: Report, max_events: int = 10) -> str:
    """A readable summary of ``report`` for the terminal."""
    r = report
    tr = r.tracking
    nut_max = _num(tr.max_abs_nut_minus_estimate_balance_mm)
    nut_rms = _num(tr.rms_nut_minus_estimate_balance_mm)
    out = [
        f"Run {r.source} (namespace {r.namespace}): {r.start:.3f} .. {r.end:.3f} s, "
        f"{r.samples} samples at {1e3 * r.period:.3g} ms, {r.messages} messages",
        "",
        f"Tracking phi - phi_d (true angle): max {_num(tr.max_abs_error_deg)} deg, RMS "
        f"{_num(tr.rms_error_deg)} deg, {_num(tr.time_over_spec)} s over the "
        f"{tr.spec_deg:g} deg spec",
        f"Nut - balance point of the estimate: max {nut_max} mm, RMS {nut_rms} mm; of the "
        f"true mass: max {_num(tr.max_abs_nut_minus_true_balance_mm)} mm",
        "",
    ]
    band = r.thresholds["settle_band_deg"]
    if r.moves:
        rows = [
            [
                f"{m.index}{' (cut)' if m.interrupted else ''}",
                f"{m.start:.3f}",
                f"{m.end:.3f}",
                f"{m.from_deg:.2f}",
                f"{m.to_deg:.2f}",
                _num(m.max_abs_error_deg),
                _num(m.rms_error_deg),
                _num(m.error_at_end_deg),
                _num(m.max_abs_error_hold_deg),
                _num(m.settling_time),
                _num(m.overshoot_percent, ".3g"),
                _num(m.overshoot_deg, ".3g"),
                _num(m.settle_after_end),
            ]
            for m in r.moves
        ]
        pct = 100 * r.thresholds["settling_threshold"]
        out += [
            f"Moves (errors in deg; settle: {pct:g} % band from the final approach's start; "
            f"after end: into +-{band:g} deg of the target)",
            _table(
                [
                    "move",
                    "start s",
                    "end s",
                    "from",
                    "to",
                    "max|e|",
                    "RMS e",
                    "e(end)",
                    "hold max|e|",
                    "settle s",
                    "overshoot %",
                    "overshoot",
                    "after end s",
                ],
                rows,
            ),
            "",
        ]
    else:
        out += ["Moves: none (no trajectory with two or more knots)", ""]
    if r.payload:
        rows = [
            [
                f"{p.start:.3f}-{p.end:.3f}",
                f"{p.true_mass:.3g}",
                _num(p.estimate_at_start),
                _num(p.estimate_at_end),
                _num(p.error_at_end_percent, ".3g"),
                _num(p.settling_time_5pct),
                _num(p.settling_time_1pct),
                _num(p.nut_minus_estimate_balance_end_mm, ".3g"),
                _num(p.nut_minus_true_balance_end_mm, ".3g"),
                _num(p.nut_settling_time),
                _num(p.max_abs_nut_minus_estimate_balance_settled_mm, ".3g"),
                _num(p.max_abs_error_deg),
            ]
            for p in r.payload
        ]
        changes = (
            ", ".join(
                f"{c.mass_before:g} -> {c.mass_after:g} kg at {c.t:.3f} s"
                for c in r.payload_changes
            )
            or "none"
        )
        nut_band = 1e3 * r.thresholds["nut_band_m"]
        out += [
            f"Payload (changes in the ground truth: {changes})",
            _table(
                [
                    "interval s",
                    "true kg",
                    "est. start",
                    "est. end",
                    "err end %",
                    "5 % after s",
                    "1 % after s",
                    "a-a*(est) mm",
                    "a-a*(m) mm",
                    f"nut {nut_band:g} mm after s",
                    "then max|a-a*(est)| mm",
                    "max|e| deg",
                ],
                rows,
            ),
            "",
        ]
    rows = [
        [
            c.signal,
            c.unit,
            _num(c.peak),
            _num(c.rms),
            c.rating,
            _num(c.time_over, ".3g"),
            _num(c.longest_over, ".3g"),
            "ok" if c.ok else "OVER",
        ]
        for c in r.ratings
    ]
    out += [
        "Hardware ratings (report table 5-3; time over in s)",
        _table(["signal", "unit", "peak", "RMS", "rating", "time over", "longest", ""], rows),
        f"  -> {'all within the ratings' if r.within_ratings else 'RATINGS EXCEEDED'}",
        "",
    ]
    lim = [s for s in r.limiting_summary if s.events]
    if lim:
        out.append(
            "Amplifier limiting (ground truth): "
            + "; ".join(
                f"{s.motor} {s.kind.replace('_', ' ')}: {s.events} event(s), {s.total_time:.3g} s"
                for s in lim
            )
        )
        for e in r.limiting_events[:max_events]:
            out.append(
                f"  {e.motor:5s} {e.kind:16s} {e.start:8.3f} .. {e.end:8.3f} s ({e.periods} "
                f"periods), peak {e.peak_current:.3g} A, voltage lowered by up to "
                f"{e.max_voltage_reduction:.3g} V"
            )
        if len(r.limiting_events) > max_events:
            out.append(f"  ... {len(r.limiting_events) - max_events} more (see --json)")
    else:
        out.append(
            "Amplifier limiting (ground truth): none (applied = commanded throughout, "
            "surge limit in force)"
        )
    if r.diagnostics:
        levels = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
        out += [
            "",
            f"Plant diagnostics ({r.message_counts.get(topics.DIAGNOSTICS, 0)} messages; "
            "worst level seen, last values):",
        ]
        for name, kv in r.diagnostics.items():
            level = levels.get(r.diagnostics_worst_level.get(name, 0), "?")
            out.append(f"  {name} [{level}]: " + ", ".join(f"{k}={v}" for k, v in kv.items()))
    for note in r.notes:
        out.append(f"note: {note}")
    return "\n".join(out)


def _rows_for_comparison(r: Report) -> list[tuple[str, float]]:
    rows: list[tuple[str, float]] = [
        ("tracking max |e| [deg]", r.tracking.max_abs_error_deg),
        ("tracking RMS e [deg]", r.tracking.rms_error_deg),
        (f"time |e| > {r.tracking.spec_deg:g} deg [s]", r.tracking.time_over_spec),
        ("max |a - a*(est)| [mm]", r.tracking.max_abs_nut_minus_estimate_balance_mm),
    ]
    for m in r.moves:
        k = f"move {m.index} ({m.from_deg:.0f}->{m.to_deg:.0f} deg)"
        rows += [
            (f"{k} max |e| [deg]", m.max_abs_error_deg),
            (f"{k} RMS e [deg]", m.rms_error_deg),
            (f"{k} e(end) [deg]", m.error_at_end_deg),
            (f"{k} settling [s]", m.settling_time),
            (f"{k} overshoot [%]", m.overshoot_percent),
            (f"{k} settle after end [s]", m.settle_after_end),
        ]
    for j, p in enumerate(r.payload):
        k = f"payload {j} ({p.true_mass:g} kg)"
        rows += [
            (f"{k} est. error end [%]", p.error_at_end_percent),
            (f"{k} 5 % settling [s]", p.settling_time_5pct),
            (f"{k} 1 % settling [s]", p.settling_time_1pct),
            (f"{k} a - a*(m) end [mm]", p.nut_minus_true_balance_end_mm),
        ]
    seen: set[str] = set()
    for c in r.ratings:
        if c.signal not in seen:  # the current has two ratings: peak and RMS once
            seen.add(c.signal)
            rows += [
                (f"{c.signal} peak [{c.unit}]", c.peak),
                (f"{c.signal} RMS [{c.unit}]", c.rms),
            ]
        rows.append((f"{c.signal} time over {c.rating} [s]" + OPTIONAL, c.time_over))
    for s in r.limiting_summary:
        rows.append((f"{s.motor} {s.kind.replace('_', ' ')} [s]" + OPTIONAL, s.total_time))
    return rows


OPTIONAL = "\0"  # marks a row left out of ``compare`` when it is 0 in both runs


def compare(report_a: Report, report_b: Report, names: Sequence[str] = ("A", "B")) -> str:
    """Two reports side by side: one row per metric, the difference B - A."""
    a, b = dict(_rows_for_comparison(report_a)), dict(_rows_for_comparison(report_b))
    keys = list(a) + [k for k in b if k not in a]
    rows = []
    for k in keys:
        va, vb = a.get(k), b.get(k)
        if k.endswith(OPTIONAL):
            if not va and not vb:
                continue
            k = k[: -len(OPTIONAL)]
        diff = (
            (vb - va)
            if va is not None and vb is not None and math.isfinite(va) and math.isfinite(vb)
            else None
        )
        rows.append([k, _num(va), _num(vb), _num(diff, "+.3g")])
    head = [f"{names[0]}: {report_a.source}", f"{names[1]}: {report_b.source}", ""]
    return "\n".join(head) + _table(
        ["metric", names[0], names[1], f"{names[1]} - {names[0]}"], rows
    )


# =============================================================================================
# Command line (the umbrella ``mm_arm analyze`` / ``mm_arm compare`` call these)
# =============================================================================================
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
