"""The fault and safety events of a recorded run, from their messages.

    records = fault_records(plant_faults_messages)      # from plant/faults (start / end)
    safety = safety_records(node, safety_messages)      # from ~/safety of each controller

Each message is a diagnostic_msgs/DiagnosticArray (any object with that shape: rclpy's, or
rosbags' deserialized one); times are the messages' stamps, the run's time base.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class FaultRecord:
    """One injected fault as ``plant/faults`` reported it."""

    index: int
    kind: str
    start: float  # s, stamp of the first sample it concerned
    end: float  # s, stamp of the first sample after it (inf: it lasted to the end)
    parameters: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class SafetyRecord:
    """A supervisor verdict (a trip or a reset) of one controller node."""

    node: str
    t: float
    mode: str
    event: str
    reason: str


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def fault_records(messages: Sequence[Any]) -> list[FaultRecord]:
    """Pair the start and end events of ``plant/faults`` messages (DiagnosticArray)."""
    starts: dict[int, tuple[float, str, dict[str, str]]] = {}
    ends: dict[int, float] = {}
    for msg in messages:
        at = _stamp(msg)  # the sample's stamp: the run's time base (``at`` is plant time)
        for st in msg.status:
            v = _values(st)
            index = int(v["index"])
            if st.message == "start":
                params = {k: x for k, x in v.items() if k not in ("event", "index", "at")}
                starts[index] = (at, v.get("kind", "?"), params)
            elif st.message == "end":
                ends[index] = at
    return [
        FaultRecord(i, kind, at, ends.get(i, math.inf), params)
        for i, (at, kind, params) in sorted(starts.items())
    ]


def safety_records(node: str, messages: Sequence[Any]) -> list[SafetyRecord]:
    out = []
    for msg in messages:
        for st in msg.status:
            v = _values(st)
            out.append(
                SafetyRecord(
                    node, _stamp(msg), v.get("mode", "?"), v.get("event", "?"), st.message
                )
            )
    return out
