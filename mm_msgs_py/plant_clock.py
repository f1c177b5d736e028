"""Plant time of a stamp, for the log lines and messages that name a time (imports rclpy).

Plant time starts at 0 at the plant's sample 0. A stamp of the graph is

    stamp = time_origin + plant time

with ``time_origin`` = 0 in lockstep (the stamps, and the sim-time node clocks, are plant time)
and the plant's node-clock time of sample 0 in real time (the stamps are wall-clock times: an
epoch time such as 1798035196.9 s says nothing to a reader). The plant says its origin in every
``plant/diagnostics`` message (timing status, key ``time_origin_ns``); ``PlantClock`` listens
for it, so a node can write ``plant t=3.051 s`` whatever the mode:

    self.plant_clock = PlantClock(self)
    self.get_logger().info(f"first sample answered: {self.plant_clock.describe(stamp_ns)}")

A node on sim time needs no origin (its clock is plant time) and does not subscribe. Until
the origin is heard, stamps far from the node's wall clock (``WALL_CLOCK_STAMPS_NS``) are
plant time (lockstep seen by a node on the wall clock); a wall-clock stamp is named as a
stamp then (``stamp t=... s``), never passed off as plant time.
"""

from __future__ import annotations

import struct
from typing import Any

from mm_msgs_py import topics

_LENGTH = struct.Struct("<I")
_KEY = topics.TIME_ORIGIN_KEY.encode() + b"\x00"  # a CDR string: its bytes and the NUL


def time_origin_from_diagnostics_cdr(data: bytes) -> int | None:
    """The ``time_origin_ns`` value [ns] of a ``plant/diagnostics`` message given as its
    (little-endian) CDR bytes, or None if it has none. A scan for the key, not a decode: a
    50-value DiagnosticArray as message objects costs ~0.3 ms, this a few us."""
    if len(data) < 8 or data[1] != 1:  # (the encapsulation header: CDR little-endian)
        return None
    at = data.find(_KEY)
    while at >= 8:
        if data[at - 4 : at] == _LENGTH.pack(len(_KEY)):  # a key, not text inside a value
            end = at + len(_KEY)
            value = 4 + ((end - 4 + 3) & ~3)  # the value string, 4-aligned in the payload
            if value + 4 > len(data):
                return None
            (n,) = _LENGTH.unpack_from(data, value)
            try:
                return int(data[value + 4 : value + 3 + n].decode())
            except (UnicodeDecodeError, ValueError):
                return None
        at = data.find(_KEY, at + 1)
    return None


class PlantClock:
    """Turns a node's stamps into plant time (see the module docstring)."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.origin_ns: int | None = None
        self._sub = None
        if node.get_parameter("use_sim_time").value:
            self.origin_ns = 0  # the node's clock is the plant's: stamps are plant time
            return
        from diagnostic_msgs.msg import DiagnosticArray

        from mm_msgs_py.qos import qos_for

        # (kept: a restarted real-time plant has a new origin; 10 messages a second)
        self._sub = node.create_subscription(
            DiagnosticArray,
            topics.DIAGNOSTICS,
            self._on_diagnostics,
            qos_for(topics.DIAGNOSTICS),
            raw=True,
        )

    def _on_diagnostics(self, data: bytes) -> None:
        origin = time_origin_from_diagnostics_cdr(data)
        if origin is not None:
            self.origin_ns = origin

    def _origin(self, stamp_ns: int) -> int | None:
        if self.origin_ns is not None:
            return self.origin_ns
        wall_ns = self.node.get_clock().now().nanoseconds
        return 0 if abs(stamp_ns - wall_ns) > topics.WALL_CLOCK_STAMPS_NS else None

    def seconds(self, stamp_ns: int) -> float | None:
        """Plant time [s] of a stamp [ns]; None while a wall-clock stamp's origin is unknown."""
        origin = self._origin(stamp_ns)
        return None if origin is None else (stamp_ns - origin) * 1e-9

    def describe(self, stamp_ns: int) -> str:
        """``plant t=3.051 s`` (or, before the origin is heard, ``stamp t=... s``)."""
        t = self.seconds(stamp_ns)
        if t is None:
            return f"stamp t={stamp_ns * 1e-9:.3f} s (plant time origin not heard yet)"
        return f"plant t={t:.3f} s"

    def describe_seconds(self, stamp_s: float) -> str:
        """``describe`` of a stamp given in seconds."""
        return self.describe(round(stamp_s * 1e9))
