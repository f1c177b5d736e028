"""Per-sample messages between the nodes of one process, without the middleware.

    with intra_process.enabled() as bus:      # mm_stack, the in-process lockstep graph
        nodes = [factory() for factory in factories]
    ...  # spin them (node_runtime.ProcessSpinner resumes the bus when it has a backlog)

rclcpp's nodes in one process hand each other messages directly (intra-process
communication); rclpy has no such thing, so in ``mm_stack`` every sample went through Fast DDS
between nodes of the same process: ~20 us a publication and ~45 us of executor work a delivery,
13 of them a 1 kHz period. This module does for the per-sample topics
(``topics.SAMPLE_TOPICS``, all sent as CDR bytes) what rclcpp does:

- ``sample_publisher`` makes the node's rclpy publisher as always (the topic, its type and QoS
  are in the ROS graph as when the node runs alone) and wraps it: ``publish(data)`` writes the
  bytes to the middleware only when a reader other than the bus subscriptions' own is
  matched (a ``ros2 topic echo``, a recorder in another process; looked at every
  ``LISTENER_CHECK`` s), then hands them to every bus subscription of the topic.
- ``sample_subscription`` on such a topic is a bus subscription: its callback gets the bytes
  a publisher of this process sent. It keeps its rclpy subscription too (the node's reader
  in the ROS graph, as when it runs alone: ``ros2 topic info -v`` lists it), which takes
  what a publisher in another process sends; it receives nothing from this process's
  publishers, which write to the middleware only for the other readers. While this process
  has a publisher of the topic, what that reader takes is dropped (a duplicate of a bus
  delivery, or a second source of a topic the process makes itself).

Order. Deliveries go through one FIFO, drained by the outermost ``publish`` (a callback that
publishes only queues): no recursion, every message in publication order, none dropped, the
same order in every run. A drain stops after the bus's ``budget`` (``BUDGET``;
``LOCKSTEP_BUDGET`` for ``LockstepGraph``) with the rest queued (a lockstep graph would
otherwise run its whole duration inside its first publication, its timers and services
starved); ``backlog`` then says so, the ``on_backlog`` callbacks are called (a spinner ends
its slice) and ``resume()`` goes on.

A reader that only keeps what it hears (a recorder on sim time) can instead give
``sample_subscription`` a ``tap`` = (log, label): the publishers append ``(time_ns, label,
data)`` to the list ``log`` as they publish, with no queue entry and no callback. Those
entries are in publication order, which is the order the FIFO delivers in: such a reader
hears the same sequence either way. A reader that looks at a few of a per-sample topic's
messages (``mm_viz``: 30 a second of plant time) gives a ``SparseTap`` as the log: the
publishers count down its ``skip`` and hand it the next message (``offer``) when it reaches
zero, a decrement a message instead of a call.

Outside ``enabled`` both functions give the plain rclpy publisher and raw subscription.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

from mm_msgs_py import topics
from mm_msgs_py.cdr import clock_from_cdr

BUDGET = 0.002  # s wall: a drain's longest run before the executor gets its turn
# s wall, the same for a lockstep graph of its own (LockstepGraph): no timer there waits on
# the wall clock, and each turn of the executor costs ~70 us (2-3 % of the graph at 0.002)
LOCKSTEP_BUDGET = 0.01
# s wall between looks for a subscriber outside the bus: one matched later misses at most this
# much of what it would have received (its discovery takes seconds)
LISTENER_CHECK = 0.05

Reader = Callable[[bytes], None]
Log = list[tuple[int, Any, bytes]]  # a tap's entries: (time [ns, system clock], label, data)


class SparseTap:
    """A tap that sees the messages its ``skip`` lets through: the publishers skip ``skip``
    messages (counting it down), then call ``offer(data)`` with the next, and with every one
    while ``skip`` stays 0; ``offer`` sets how many to skip after it."""

    skip: int = 0

    def offer(self, data: bytes) -> None:
        raise NotImplementedError


class LocalSubscription:
    """A bus subscription (``topic_name`` resolved; ``dds``: its rclpy subscription, the
    node's reader in the ROS graph; ``destroy()`` ends both)."""

    def __init__(
        self,
        bus: IntraProcess,
        node: Any,
        topic_name: str,
        callback: Reader,
        dds: Any = None,
        tap: tuple[Log, Any] | None = None,
    ) -> None:
        self.bus, self.node, self.topic_name, self.callback = bus, node, topic_name, callback
        self.dds = dds
        self.tap = tap  # (log, label): publishers append to the log instead of a delivery

    def end_tap(self) -> None:
        """A tap: the publishers stop appending to its log (its rclpy reader stays)."""
        if self.tap is not None:
            self.bus.tap_list(self.topic_name, self.tap).remove(self.tap)
            self.tap = None

    def destroy(self) -> None:
        self.bus.unsubscribe(self)
        if self.dds is not None:
            self.node.destroy_subscription(self.dds)
            self.dds = None


class LocalPublisher:
    """An rclpy publisher whose bytes also go to the bus subscriptions of its topic.

    ``get_subscription_count()`` is the matched readers, the bus subscriptions' own rclpy
    readers among them, as without a bus (the plant waits for its listeners with it).
    """

    def __init__(self, bus: IntraProcess, publisher: Any) -> None:
        self.bus = bus
        self.publisher = publisher
        self.topic_name: str = publisher.topic_name
        self._readers = bus.readers(self.topic_name)  # (the bus's own list: kept up to date)
        self._taps = bus.taps(self.topic_name)  # (the same)
        self._sparse = bus.sparse_taps(self.topic_name)  # (the same)
        self._dds_count = publisher.get_subscription_count
        bus.publishers[self.topic_name] = bus.publishers.get(self.topic_name, 0) + 1
        self._listened = False  # a subscriber outside the bus was matched at the last look
        self._next_look = 0.0

    def publish(self, data: bytes) -> None:
        # Whether one outside listens, looked at every LISTENER_CHECK s (a look costs more
        # than the rest of this call). The middleware first: a drain started below may
        # publish later samples, which an outside listener must receive after this one.
        now = time.monotonic()
        if now >= self._next_look:
            self._next_look = now + LISTENER_CHECK
            self._listened = self._dds_count() > self.bus.readers_in_graph(self.topic_name)
        if self._listened:
            self.publisher.publish(data)
        if self._taps:  # (before a drain below can publish later messages)
            entry_time = time.time_ns()
            for log, label in self._taps:
                log.append((entry_time, label, data))
        for sparse, _ in self._sparse:
            if sparse.skip:
                sparse.skip -= 1
            else:
                sparse.offer(data)
        if self._readers:
            self.bus.post(self._readers, data)

    def get_subscription_count(self) -> int:
        """The matched readers, the bus subscriptions' own among them (as without a bus)."""
        self._next_look = 0.0  # (someone asks: a publish now looks again)
        return self._dds_count()


class IntraProcess:
    """The bus of one process: bus subscriptions by resolved topic, and the delivery FIFO."""

    def __init__(self, budget: float = BUDGET) -> None:
        self.budget = budget  # s wall: a drain's longest run (``resume``)
        self._readers: dict[str, list[Reader]] = {}
        self._taps: dict[str, list[tuple[Log, Any]]] = {}
        self._sparse: dict[str, list[tuple[SparseTap, Any]]] = {}
        self._subscriptions: list[LocalSubscription] = []
        self._queue: deque[tuple[list[Reader], bytes]] = deque()
        self._draining = False
        self.on_backlog: list[Callable[[], None]] = []
        self.delivered = 0
        self.publishers: dict[str, int] = {}  # LocalPublishers by topic
        self._in_graph: dict[str, int] = {}  # the bus subscriptions' rclpy readers by topic
        self._sim_clocks: list[Any] = []  # the clocks of the nodes on sim time (follow_clock)

    # --- topology ------------------------------------------------------------------------
    def readers(self, topic_name: str) -> list[Reader]:
        return self._readers.setdefault(topic_name, [])

    def taps(self, topic_name: str) -> list[tuple[Log, Any]]:
        return self._taps.setdefault(topic_name, [])

    def sparse_taps(self, topic_name: str) -> list[tuple[SparseTap, Any]]:
        return self._sparse.setdefault(topic_name, [])

    def tap_list(self, topic_name: str, tap: tuple[Any, Any]) -> list[tuple[Any, Any]]:
        """The list of the topic's taps that ``tap`` (log, label) belongs in."""
        if isinstance(tap[0], SparseTap):
            return self.sparse_taps(topic_name)
        return self.taps(topic_name)

    def subscribe(
        self,
        node: Any,
        topic_name: str,
        callback: Reader,
        dds: Any = None,
        tap: tuple[Log, Any] | None = None,
    ) -> LocalSubscription:
        """A bus subscription: ``callback`` gets each message, or with ``tap`` = (log,
        label) the publishers append ``(time_ns, label, data)`` to ``log`` instead (or, a
        ``SparseTap`` log, offer it the messages its ``skip`` lets through)."""
        sub = LocalSubscription(self, node, topic_name, callback, dds, tap)
        self._subscriptions.append(sub)
        if tap is None:
            self.readers(topic_name).append(callback)
        else:
            self.tap_list(topic_name, tap).append(tap)
        if dds is not None:
            self._in_graph[topic_name] = self._in_graph.get(topic_name, 0) + 1
        return sub

    def unsubscribe(self, sub: LocalSubscription) -> None:
        if sub in self._subscriptions:
            self._subscriptions.remove(sub)
            readers = self.readers(sub.topic_name)
            if sub.tap is not None:
                sub.end_tap()
            elif sub.callback in readers:  # (not: a tap that ended)
                readers.remove(sub.callback)
            if sub.dds is not None:
                self._in_graph[sub.topic_name] -= 1

    def readers_in_graph(self, topic_name: str) -> int:
        """How many of the topic's matched readers are this bus's subscriptions' own."""
        return self._in_graph.get(topic_name, 0)

    def from_elsewhere(self, topic_name: str, callback: Reader) -> Reader:
        """``callback`` for a bus subscription's rclpy reader: it runs only while this process
        has no publisher of the topic (else what the reader takes came over the bus too)."""
        publishers = self.publishers

        def take(data: bytes) -> None:
            if not publishers.get(topic_name):
                callback(data)

        return take

    # --- delivery ------------------------------------------------------------------------
    @property
    def backlog(self) -> bool:
        """Messages are queued and no drain is running: ``resume()`` delivers them."""
        return bool(self._queue) and not self._draining

    def post(self, readers: list[Reader], data: bytes) -> None:
        self._queue.append((readers, data))
        if not self._draining:
            self.resume()

    def resume(self, budget: float | None = None) -> None:
        """Deliver queued messages in order (those their callbacks publish too) for up to
        ``budget`` s (None: the bus's); what is left waits for the next ``resume``."""
        if self._draining:
            return
        self._draining = True
        queue, clock = self._queue, time.perf_counter
        deadline = clock() + (self.budget if budget is None else budget)
        try:
            while queue:
                readers, data = queue.popleft()
                for reader in tuple(readers):  # (a callback may unsubscribe itself)
                    reader(data)
                self.delivered += 1
                if clock() > deadline:
                    break
        finally:
            self._draining = False
        if queue:
            for callback in self.on_backlog:
                callback()

    def flush(self) -> None:
        """Deliver everything queued (at the end of a run: the last sample's messages)."""
        self.resume(budget=math.inf)

    # --- sim time -----------------------------------------------------------------------
    def follow_clock(self, node: Any) -> bool:
        """A node on sim time: its clock follows the ``/clock`` of this bus instead of rclpy's
        own ``/clock`` subscription (an executor delivery and a message object per sample and
        node). False (nothing changed) if the node is not on sim time, follows already (its
        reader is raw), or this rclpy's TimeSource is not what it was written against."""
        source = getattr(node, "_time_source", None)
        dds = getattr(source, "_clock_sub", None)
        clocks = getattr(source, "_associated_clocks", None)
        if dds is None or getattr(dds, "raw", True) or not isinstance(clocks, set):
            return False
        from rosgraph_msgs.msg import Clock

        name = node.resolve_topic_name(topics.CLOCK)
        node.destroy_subscription(dds)
        # In its place a raw reader (the node's /clock subscription in the ROS graph) that
        # takes a /clock from another process only; TimeSource sees it as its own (if
        # use_sim_time is turned off at run time, it destroys it as it would its own).
        entry = (source, clocks)
        source._clock_sub = node.create_subscription(
            Clock,
            topics.CLOCK,
            self.from_elsewhere(name, lambda data: self._set_clocks([entry], data)),
            dds.qos_profile,
            raw=True,
        )
        self._in_graph[name] = self._in_graph.get(name, 0) + 1
        if not self._sim_clocks:  # one decode for every node
            self.subscribe(self, name, self._on_clock)
        self._sim_clocks.append(entry)
        return True

    def _on_clock(self, data: bytes) -> None:
        self._set_clocks(self._sim_clocks, data)

    @staticmethod
    def _set_clocks(sources: list[Any], data: bytes) -> None:
        """What TimeSource does with a /clock message, once a sample for every node: the time
        as an rclpy Time, each clock's override set from its handle (``set_ros_time_override``
        without its type check; this runs every period)."""
        point_type, ros_time = _ROS_TIME or _ros_time()
        ns = clock_from_cdr(data)
        if point_type is not None and 0 <= ns < 2**63:
            # Time(nanoseconds=ns, clock_type=ROS_TIME) without its argument checks (~1.7 us)
            now = object.__new__(_TIME)
            now._time_handle = point = point_type(ns, ros_time)
        else:
            now = _TIME(nanoseconds=ns, clock_type=ros_time)
            point = now._time_handle
        for source, clocks in sources:
            source._last_time_set = now  # (what a clock attached later starts from)
            for clock in clocks:
                # (without rclpy's ``with handle``, 0.7 us a clock: it keeps a clock from being
                # destroyed meanwhile, and only this thread destroys the nodes' clocks)
                clock.handle.set_ros_time_override(point)


def _ros_time() -> list[Any]:
    """(the time point type, ClockType.ROS_TIME) for ``_set_clocks``, found once; the type
    is None (Time built as usual) unless rclpy's Time holds nothing but its time point, as
    the rclpy this was written against does."""
    global _TIME
    from rclpy.clock import ClockType
    from rclpy.time import Time

    _TIME = Time
    probe = Time(nanoseconds=1, clock_type=ClockType.ROS_TIME)
    plain = list(vars(probe)) == ["_time_handle"] and type(probe).__init__ is Time.__init__
    _ROS_TIME.extend((type(probe._time_handle) if plain else None, ClockType.ROS_TIME))
    return _ROS_TIME


_ACTIVE: list[IntraProcess] = []  # the bus nodes made now join (``enabled``)
_ROS_TIME: list[Any] = []  # what _set_clocks builds a Time with (_ros_time, at first use)
_TIME: Any = None  # rclpy.time.Time, imported at first use


@contextlib.contextmanager
def enabled(bus: IntraProcess | None = None) -> Iterator[IntraProcess]:
    """Nodes made inside share ``bus`` (a new one if None) for their per-sample topics."""
    bus = bus or IntraProcess()
    _ACTIVE.append(bus)
    try:
        yield bus
    finally:
        _ACTIVE.remove(bus)


def active_bus() -> IntraProcess | None:
    return _ACTIVE[-1] if _ACTIVE else None


def _join(node: Any) -> IntraProcess | None:
    if not hasattr(node, "_mm_intra_process"):
        node._mm_intra_process = active_bus()
    return node._mm_intra_process


def _is_sample_topic(node: Any, topic_name: str) -> bool:
    sample = {node.resolve_topic_name(t) for t in topics.SAMPLE_TOPICS}
    return topic_name in sample


def sample_publisher(node: Any, msg_type: Any, topic: str, qos: Any) -> Any:
    """The node's publisher of a per-sample topic (CDR bytes): on the bus if it joined one."""
    publisher = node.create_publisher(msg_type, topic, qos)
    bus = _join(node)
    if bus is None or not _is_sample_topic(node, publisher.topic_name):
        return publisher
    return LocalPublisher(bus, publisher)


def sample_subscription(
    node: Any,
    msg_type: Any,
    topic: str,
    callback: Reader,
    qos: Any,
    tap: tuple[Log, Any] | None = None,
    **kwargs: Any,
) -> Any:
    """A raw subscription of the node (its callback gets CDR bytes): a bus subscription for
    a per-sample topic if the node joined a bus, else rclpy's. ``tap`` = (log, label): on
    the bus, what this process publishes is appended to ``log`` (``IntraProcess.subscribe``);
    ``callback`` still gets what comes from another process."""
    bus = _join(node)
    name = node.resolve_topic_name(topic)
    if bus is None or not _is_sample_topic(node, name):
        return node.create_subscription(msg_type, topic, callback, qos, raw=True, **kwargs)
    reader = bus.from_elsewhere(name, callback)
    dds = node.create_subscription(msg_type, topic, reader, qos, raw=True, **kwargs)
    return bus.subscribe(node, name, callback, dds, tap)


def end_subscription(node: Any, subscription: Any) -> None:
    """Destroy a subscription ``sample_subscription`` made, whichever kind it is."""
    if isinstance(subscription, LocalSubscription):
        subscription.destroy()
    else:
        node.destroy_subscription(subscription)


def is_heard(publisher: Any) -> bool:
    """Whether what ``publisher`` (either kind) sends now reaches a subscriber: a bus
    subscription of its topic, or a matched reader. On a volatile topic a message sent before
    a reader matched never reaches it."""
    if isinstance(publisher, LocalPublisher) and publisher._readers:
        return True
    return publisher.get_subscription_count() > 0


def subscriptions_on(node: Any, topic: str) -> int:
    """How many subscriptions the node has on ``topic`` (relative or absolute; a bus
    subscription is one, by its rclpy reader)."""
    name = node.resolve_topic_name(topic)
    return sum(sub.topic_name == name for sub in node.subscriptions)


__all__ = [
    "BUDGET",
    "LOCKSTEP_BUDGET",
    "IntraProcess",
    "LocalPublisher",
    "LocalSubscription",
    "SparseTap",
    "active_bus",
    "enabled",
    "end_subscription",
    "is_heard",
    "sample_publisher",
    "sample_subscription",
    "subscriptions_on",
]
