"""What a real arm's bag holds, as arrays on the feedback's sample grid: ``load_measured``.

    load_measured(bag, namespace=None) -> MeasuredRun

Reads only the topics a real arm's drivers and the shipped controllers publish:

    motors/feedback                  counts, back-EMF velocity, measured current (stamped)
    micro_motor/voltage_command      [V], by log time
    macro_motor/voltage_command      [V], by log time
    payload/mass_estimate            [kg], by log time (optional)

and never ``plant/ground_truth``, ``plant/diagnostics`` or ``/clock`` (those exist only on the
emulator; identification must work without them). Storage MCAP or sqlite3 (rosbags' AnyReader),
any namespace (found from ``motors/feedback``; several: pass ``namespace``), any start time:
stamps are counted from the first feedback stamp, so a real arm's epoch stamps and a lockstep
run's plant time read the same.

Commands are aligned to periods: the voltage applied over period k (from sample k to k+1) is the
last command logged before sample k+1 was logged, as a zero-order hold does in real time and as
lockstep applies the answer to sample k. A period before the first command holds 0 V.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mm_control.bags.reader import (
    FEEDBACK_LAYOUT,
    _decode_fixed,
    _float_data,
    _layout_series,
    decode_joint_states,
    find_namespace,
    raw_messages,
)
from mm_control.bags.run_data import BagError
from mm_msgs_py import topics

# the topics identification may read (relative to the namespace); nothing else is decoded
MEASURED_TOPICS = (
    topics.MOTOR_FEEDBACK,
    topics.MICRO_VOLTAGE_COMMAND,
    topics.MACRO_VOLTAGE_COMMAND,
    topics.MASS_ESTIMATE,
)
FORBIDDEN_TOPICS = (topics.GROUND_TRUTH, topics.DIAGNOSTICS, topics.CLOCK)


@dataclass
class MeasuredRun:
    """A recording on its sample grid: row k is feedback sample k (t[k] from the first stamp),
    ``command[k]`` the voltages applied over the period from sample k to k + 1 [V]."""

    source: str
    namespace: str
    period: float  # s: the median feedback interval
    t: np.ndarray  # s, (N,)
    counts: np.ndarray  # (N, 2) micro, macro encoder counts
    velocity: np.ndarray  # (N, 2) back-EMF velocity [rad/s]
    current: np.ndarray  # (N, 2) measured current [A]
    command: np.ndarray  # (N, 2) commanded voltage held over period k [V]
    mass_estimate: np.ndarray | None = None  # (N,) the controllers' m_hat at sample k [kg]
    start_stamp_ns: int = 0
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0


def _held(log_ns: np.ndarray, values: np.ndarray, until_ns: np.ndarray) -> np.ndarray:
    """The last of ``values`` logged strictly before each of ``until_ns`` (0 before any)."""
    idx = np.searchsorted(log_ns, until_ns, side="left") - 1
    out = np.where(idx >= 0, values[np.clip(idx, 0, None)], 0.0)
    return out.astype(float)


def load_measured(bag_path: str | Path, namespace: str | None = None) -> MeasuredRun:
    """Read the measured signals of one joint from a rosbag2 bag (see the module docstring)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(bag_path)
    if not path.exists():
        raise BagError(f"bag {path} does not exist")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        raise BagError(f"bag {path} has no metadata.yaml: run `mm_arm repair {path}` first")
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        ns = find_namespace(
            [c.topic for c in reader.connections],
            namespace,
            topics.MOTOR_FEEDBACK,
            "identification needs the motors' feedback",
        )
        measured = {f"{ns}/{rel}": rel for rel in MEASURED_TOPICS}
        data, log, msgtypes = raw_messages(reader, measured.get)
        if not data.get(topics.MOTOR_FEEDBACK):
            raise BagError(f"{ns}/{topics.MOTOR_FEEDBACK} has no messages in {path}")
        fb = decode_joint_states(
            reader, msgtypes[topics.MOTOR_FEEDBACK], data[topics.MOTOR_FEEDBACK]
        )
        floats: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for rel in (
            topics.MICRO_VOLTAGE_COMMAND,
            topics.MACRO_VOLTAGE_COMMAND,
            topics.MASS_ESTIMATE,
        ):
            if data.get(rel):
                values = _decode_fixed(reader, msgtypes[rel], data[rel], "<f8", _float_data)
                order = np.argsort(np.array(log[rel], np.int64), kind="stable")
                floats[rel] = (np.array(log[rel], np.int64)[order], values[order])
    feedback_log = np.array(log[topics.MOTOR_FEEDBACK], np.int64)
    series = _layout_series(fb, feedback_log, FEEDBACK_LAYOUT, "feedback")
    order = np.argsort(series.ns, kind="stable")
    stamps = series.ns[order]
    keep = np.concatenate(([True], np.diff(stamps) > 0))  # a re-sent sample: once
    order, stamps = order[keep], stamps[keep]
    logs = feedback_log[order]
    if len(stamps) < 3:
        raise BagError(f"{path}: {len(stamps)} feedback samples: too few to identify from")
    notes: list[str] = []
    for rel in (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND):
        if rel not in floats:
            raise BagError(f"{ns}/{rel} has no messages in {path}: the commanded volts are needed")
    # the period k -> k+1 holds the last command logged before sample k+1 was
    next_log = np.append(logs[1:], logs[-1] + (logs[-1] - logs[-2]))
    command = np.column_stack(
        [
            _held(*floats[rel], next_log)
            for rel in (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND)
        ]
    )
    mass = None
    if topics.MASS_ESTIMATE in floats:
        mass = _held(*floats[topics.MASS_ESTIMATE], next_log)
    else:
        notes.append(f"no {topics.MASS_ESTIMATE} messages")
    cols = series.columns
    pick = lambda a, b: np.column_stack([cols[a][order], cols[b][order]])  # noqa: E731
    period = float(np.median(np.diff(stamps))) * 1e-9
    return MeasuredRun(
        source=str(path),
        namespace=ns or "/",
        period=period,
        t=(stamps - stamps[0]) * 1e-9,
        counts=pick("micro_counts", "macro_counts"),
        velocity=pick("micro_velocity", "macro_velocity"),
        current=pick("micro_current", "macro_current"),
        command=command,
        mass_estimate=mass,
        start_stamp_ns=int(stamps[0]),
        notes=notes,
    )


__all__ = ["FORBIDDEN_TOPICS", "MEASURED_TOPICS", "MeasuredRun", "load_measured"]
