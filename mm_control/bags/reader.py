"""Reading a run into ``RunData``: a rosbag2/MCAP bag with rosbags' AnyReader (``load_run``,
numpy arrays per signal), or an in-memory ``closed_loop.ClosedLoopResult``
(``run_from_result``: the same ``RunData`` without a bag, so a scenario run in memory and the
same run recorded are analysed by the same code).

What is read (topics relative to the run's namespace; ``plant/ground_truth`` is required):

    plant/ground_truth          truth rows (mm_msgs_py.messages.GroundTruth fields), stamped
    motors/feedback             what the controllers saw (MotorFeedback fields)
    micro_motor/voltage_command, macro_motor/voltage_command     [V], by log time
    payload/mass_estimate       [kg], by log time
    mm_tracking_controller/state, mm_balancing_controller/state  (names -> values), stamped
    goal, trajectory            goals and the plans (TrajectoryKnots) the planner published
    plant/diagnostics           summarised: the last value of every key, the worst level
    /clock                      sim time
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from mm_control.bags.events import fault_records, safety_records
from mm_control.bags.run_data import (
    BALANCING_STATE,
    FLOAT_TOPICS,
    TRACKING_STATE,
    BagError,
    DiagnosticsSummary,
    GoalRecord,
    PayloadChange,
    PlanRecord,
    RunData,
    Series,
    counted_from,
)
from mm_msgs_py import topics
from mm_msgs_py.cdr import aligned
from mm_msgs_py.messages import (
    GROUND_TRUTH_NAMES,
    GroundTruth,
    MessageFormatError,
    MotorFeedback,
    TrajectoryKnots,
    goal_points_from_msg,
)
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import physics_text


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


def _parse_joint_state_layout(data: bytes) -> dict[str, Any] | None:
    """Offsets of a little-endian CDR sensor_msgs/JointState: stamp, names, the three arrays."""
    if len(data) < 16 or data[0] != 0 or data[1] != 1:
        return None
    u32 = np.frombuffer
    o = 12  # encapsulation (4) + stamp sec, nanosec (8)
    n = int(u32(data, "<u4", 1, o)[0])
    o += 4 + n
    o = aligned(o, 4)
    count = int(u32(data, "<u4", 1, o)[0])
    o += 4
    names = []
    for _ in range(count):
        o = aligned(o, 4)
        n = int(u32(data, "<u4", 1, o)[0])
        names.append(data[o + 4 : o + 4 + n - 1].decode())
        o += 4 + n
    arrays = {}
    for a in ("position", "velocity", "effort"):
        o = aligned(o, 4)
        k = int(u32(data, "<u4", 1, o)[0])
        o += 4
        if k:
            o = aligned(o, 8)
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


def _relative(topic: str, ns: str, names: Sequence[str] = ()) -> str | None:
    """A bag's topic as the run's relative name (None: another run's). The clock is
    ``NS/clock`` where the run had its own (``mm_arm up --ns``), else ``/clock``."""
    own_clock = ns + topics.CLOCK
    if topic == own_clock or (topic == topics.CLOCK and own_clock not in names):
        return topics.CLOCK
    prefix = ns + "/"
    return topic[len(prefix) :] if topic.startswith(prefix) else None


def raw_messages(
    reader: Any, relative: Callable[[str], str | None]
) -> tuple[dict[str, list[bytes]], dict[str, list[int]], dict[str, str]]:
    """The raw messages of an open bag ``reader`` on the topics ``relative`` names (it maps a
    topic to its name relative to the joint, None to skip it): per relative name, the CDR
    bytes and the log times [ns] in bag order, and the message types."""
    wanted: dict[int, str] = {}
    msgtypes: dict[str, str] = {}
    for c in reader.connections:
        rel = relative(c.topic)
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
    return data, log, msgtypes


def find_namespace(
    names: Sequence[str],
    namespace: str | None,
    anchor: str = topics.GROUND_TRUTH,
    needed: str = "the analysis needs the plant's ground truth",
) -> str:
    """The namespace of the one joint in a bag with topics ``names``: ``namespace`` as given
    ("" for the root), else the prefix of the one ``anchor`` topic; BagError (saying what
    ``needed`` it) if there is none, or several."""
    if namespace is not None:
        ns = namespace.strip("/")
        return "/" + ns if ns else ""
    suffix = "/" + anchor
    found = sorted({n[: -len(suffix)] for n in names if n.endswith(suffix)})
    if not found:
        raise BagError(f"no {anchor} topic in the bag (topics: {sorted(names)}); {needed}")
    if len(found) > 1:
        raise BagError(
            f"the bag holds several joints (namespaces {[f or '/' for f in found]}): pass "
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
    if path.is_dir() and not (path / "metadata.yaml").exists() and any(path.glob("*.mcap")):
        raise BagError(
            f"bag {path} has no metadata.yaml (was its recorder killed?): "
            f"run `mm_arm repair {path}` first"
        )
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        ns = find_namespace([c.topic for c in reader.connections], namespace)
        names = [c.topic for c in reader.connections]
        data, log, msgtypes = raw_messages(reader, lambda topic: _relative(topic, ns, names))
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

        def messages(rel: str) -> list[Any]:
            return [reader.deserialize(raw, msgtypes[rel]) for raw in data.get(rel, [])]

        faults = fault_records(messages(topics.FAULTS))
        safety = [
            rec
            for rel in (topics.TRACKING_SAFETY, topics.BALANCING_SAFETY)
            for rec in safety_records(rel.split("/")[0], messages(rel))
        ]
    consequence = {TRACKING_STATE: ": phi_d is the recorded plans sampled at the sample times"}
    for rel in (topics.MOTOR_FEEDBACK, TRACKING_STATE, BALANCING_STATE):
        if not counts.get(rel):
            notes.append(f"no {rel} messages{consequence.get(rel, '')}")
    # real time: count from the plant's t = 0 (its timing status says where that is)
    origin_ns = int(diag.last.get(topics.TIMING_STATUS, {}).get(topics.TIME_ORIGIN_KEY, 0))
    run = RunData(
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
        faults=faults,
        safety=safety,
    )
    return counted_from(run, origin_ns)


def _duration_quantized(seconds: float) -> float:
    """A time as a builtin_interfaces/Duration carries it (ns) and messages.py reads it back."""
    sec, nsec = divmod(round(seconds * 1e9), 1_000_000_000)
    return int(sec) + int(nsec) * 1e-9


def run_from_result(
    result: Any, source: str = "in-memory run", physics: PlantParams | None = None
) -> RunData:
    """``RunData`` of an in-memory ``closed_loop.ClosedLoopResult`` (the signals it records).

    Commands, estimates and the reference are on the sample grid already; plans are quantized
    to ns as the ``trajectory`` topic carries them. Without a bag there are no feedback,
    diagnostics or goal messages; ``physics`` (the plant's parameters, when they are not the
    report's) is reported as the plant node reports it, for the analysis."""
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
        diagnostics=DiagnosticsSummary(
            last={} if physics is None else {topics.PHYSICS_STATUS: physics_text(physics)}
        ),
        message_counts={},
    )
