"""ROS-free: received messages -> log times -> a bag, in a canonical order (``BagSink``).

What ``mm_recorder`` does with a message once it has it. The node (subscriptions, discovery,
QoS) hands batches of ``(received_ns, topic, data)`` in the order they arrived (``topic`` None:
a ``/clock`` heard for the clock only, not recorded); the sink gives each its log time and
writes it:

* on the wall clock, log time = the reception time, made non-decreasing per topic (a reliable
  sample repaired by a re-send arrives after later ones but keeps its place);
* with sim time, log time = the time of the last ``/clock`` received before the message. The
  messages of one instant arrive in an order that depends on which node an executor served
  first, so they are held until a newer ``/clock`` shows the instant is complete, then written
  sorted by (log time, topic), each topic in its own order (a stable sort): the same run gives
  the same file, byte for byte.

A topic enters the bag when ``declare`` says so (``add_now``: its publishers were discovered)
or with its first message, with the QoS profiles last declared; at ``close`` every declared
topic that is not in the bag yet is added, empty. ``mm_control.bags.sink_process`` runs a sink
in a process of its own.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mm_control.bags.writer import DEFAULT_CHUNK_BYTES, DEFAULT_CHUNK_PERIOD, BagWriter, topic_of
from mm_msgs_py import topics

Received = tuple[int, "str | None", bytes]  # (reception time [ns], topic or None, CDR data)
Stamped = tuple[int, str, bytes]  # (log time [ns], topic, CDR data)

_CLOCK_LE = struct.Struct("<iI")
_CLOCK_BE = struct.Struct(">iI")
_by_time_and_topic = operator.itemgetter(0, 1)  # (log time, topic, data) -> canonical order


def clock_ns(data: bytes, default: int) -> int:
    """rosgraph_msgs/Clock CDR bytes -> its time [ns] (``default`` if it cannot be read)."""
    if len(data) < 12:
        return default
    sec, nanosec = (_CLOCK_LE if data[1] == 1 else _CLOCK_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def make_non_decreasing(batch: list[Received], last: dict[str | None, int]) -> None:
    """In place, per topic: a reception time earlier than the topic's previous one is raised
    to it (a reliable sample repaired by a re-send arrives after later ones, but keeps its
    place); ``last`` holds each topic's latest and is kept up to date."""
    for i, (received_ns, topic, data) in enumerate(batch):
        previous = last.get(topic, 0)
        if received_ns < previous:
            batch[i] = (previous, topic, data)
        else:
            last[topic] = received_ns


def last_clock_ns(batch: Sequence[Received], default: int, clock_topic: str = topics.CLOCK) -> int:
    """The time [ns] of the last clock message (on ``clock_topic``, or heard for the clock
    only) in ``batch`` (``default`` if it holds none)."""
    for _, topic, data in reversed(batch):
        if topic is None or topic == clock_topic:
            return clock_ns(data, default)
    return default


class BagSink:
    """Log times and order for received messages, written to a ``BagWriter`` (see the module
    docstring). Not thread-safe."""

    batched = False  # a recorder may hand it one message at a time (``write_now``)

    def __init__(
        self,
        path: str | Path,
        *,
        use_sim_time: bool,
        chunk_bytes: int = DEFAULT_CHUNK_BYTES,
        chunk_period: float = DEFAULT_CHUNK_PERIOD,
        clock_topic: str = topics.CLOCK,
    ) -> None:
        """``clock_topic``: the resolved name the clock is recorded under (``/NS/clock`` for a
        namespaced graph whose ``/clock`` is remapped, ``bringup.clock_remap``)."""
        self.clock_topic = clock_topic
        self.bag = BagWriter(path, chunk_bytes=chunk_bytes, chunk_period=chunk_period)
        self.mcap_path = self.bag.mcap_path
        self.use_sim_time = bool(use_sim_time)
        self._types: dict[str, str] = {}
        self._offered: dict[str, list[Any]] = {}
        self._held: list[Stamped] = []  # sim time: the instant not yet complete
        self._sim_ns = 0
        self._last_reception: dict[str | None, int] = {}

    # --- topics ------------------------------------------------------------------------
    def declare(
        self, topic: str, msgtype: str, offered: Sequence[Any] = (), add_now: bool = False
    ) -> None:
        """``topic`` is recorded as ``msgtype``; ``offered``: its publishers' QoS profiles as
        last discovered (none: keep what was declared before); ``add_now``: into the bag now,
        not at its first message."""
        self._types[topic] = msgtype
        if offered:
            self._offered[topic] = list(offered)
        if add_now and not self.bag.has_topic(topic):
            self.bag.add_topic(topic, msgtype, self._offered.get(topic, []))

    # --- messages ----------------------------------------------------------------------
    def take(self, batch: list[Received]) -> int:
        """Give each message of ``batch`` (in the order it arrived) its log time and write
        what is complete; returns how many were written."""
        if not batch:
            return 0
        if self.use_sim_time:
            sim_ns, clock = self._sim_ns, self.clock_topic
            stamped: list[Stamped] = []
            append = stamped.append
            for _, topic, data in batch:
                if topic is None or topic == clock:
                    sim_ns = clock_ns(data, sim_ns)
                    if topic is None:
                        continue
                append((sim_ns, topic, data))
            self._sim_ns = sim_ns
        else:
            make_non_decreasing(batch, self._last_reception)
            stamped = [m for m in batch if m[1] is not None]  # type: ignore[misc]
        return self._write(stamped, final=False)

    def write_now(self, topic: str, received_ns: int, data: bytes) -> None:
        """``take`` of one message on the wall clock, written at once (a recorder sharing its
        process with the plant: a 10 ms batch in one go made the plant's next tick late)."""
        previous = self._last_reception.get(topic, 0)
        if received_ns < previous:
            received_ns = previous
        else:
            self._last_reception[topic] = received_ns
        bag = self.bag
        if not bag.has_topic(topic):
            bag.add_topic(topic, self._types[topic], self._offered.get(topic, []))
        bag.write(topic, received_ns, data)

    def _write(self, stamped: list[Stamped], final: bool) -> int:
        """Write in the canonical order (module docstring); with sim time, what belongs to
        the instant of the latest ``/clock`` waits, unless ``final``."""
        if self.use_sim_time:
            held = self._held + stamped if self._held else stamped
            if final:
                ready, self._held = held, []
            else:
                cut = self._sim_ns
                ready = [m for m in held if m[0] < cut]
                self._held = [m for m in held if m[0] >= cut] if len(ready) < len(held) else []
            ready.sort(key=_by_time_and_topic)
        else:
            ready = stamped
        bag = self.bag
        for topic in dict.fromkeys(map(topic_of, ready)):  # (first seen first: the same ids)
            if not bag.has_topic(topic):
                bag.add_topic(topic, self._types[topic], self._offered.get(topic, []))
        bag.write_many(ready)
        return len(ready)

    def maybe_flush(self) -> bool:
        return self.bag.maybe_flush()

    # --- counters and close ------------------------------------------------------------
    @property
    def written(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self.bag.written)

    @property
    def message_count(self) -> int:
        return self.bag.message_count

    @property
    def chunks_written(self) -> int:
        return self.bag.chunks_written

    def close(self) -> dict[str, Any]:
        """Write what is held, add the declared topics not in the bag yet (empty), close the
        bag (idempotent); returns the counts (``written``, ``messages``, ``chunks``)."""
        if not self.bag.closed:
            self._write([], final=True)
            for topic, msgtype in self._types.items():
                if not self.bag.has_topic(topic):
                    # with sim time, no QoS for a topic that sent nothing: whether its
                    # publisher was discovered by now is wall time's, and the same run
                    # records the same bytes
                    offered = [] if self.use_sim_time else self._offered.get(topic, [])
                    self.bag.add_topic(topic, msgtype, offered)
            self.bag.close()
        return self.stats()

    def stats(self) -> dict[str, Any]:
        return {
            "written": self.written,
            "messages": self.message_count,
            "chunks": self.chunks_written,
        }
