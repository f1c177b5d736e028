"""``mm_recorder``: records the graph's topics to a rosbag2 bag with MCAP storage.

    python -m mm_control.bags.recorder_node --ros-args -r __ns:=/joint4 -p output:=results/run1
    mm_recorder --ros-args -p use_sim_time:=true -p topic_regex:='.*feedback|/clock'

What is recorded. By default every topic of the graph (``mm_msgs_py.topics.TOPIC_TYPES``:
relative names, resolved in the node's namespace, ``/clock`` absolute, or where the node
remaps it, e.g. ``-r /clock:=/joint4/clock``, under that name). ``topics`` (string
array; relative or absolute names) and/or ``topic_regex`` (``re.search`` on the resolved name,
matched against the graph's topics and against every topic discovered at run time) replace
that default; given both, the union is recorded. A topic outside the contract is subscribed
when it is discovered, with its discovered type; its definition comes from the rosbags Kilted
typestore (a type it does not know is skipped with a warning).

How. Subscriptions are ``raw=True``: the CDR bytes are stored exactly as received. Their QoS is
the contract's (``mm_msgs_py.qos.qos_for``: reliable everywhere, ``trajectory`` transient local)
with the history depth raised to ``queue_depth`` (default 5000 = 5 s of a 1 kHz topic); a topic
outside the contract gets reliable / transient local only when all its publishers offer it.
The subscriptions sit in a callback group the standard executors never wait on: a wall-clock
timer (``poll_period``, 10 ms) takes everything waiting, so recording costs no executor
wake-up per message (the one-executor lockstep run's wall time grows by ~25-35 %, not ~85 %);
``mm_recorder`` runs it on such an executor (``node_runtime.ProcessSpinner``; in ``mm_stack``
the per-sample topics come by the intra-process bus instead, and the recorder shares the
stack's executor). On the wall clock, each topic enters the bag as soon as its publishers are
discovered (at start, then every ``discovery_period``), with the QoS profiles they offer
(``offered_qos_profiles``), else with its first message; with sim time, with its first
message (so the same run gives the same file). A subscribed topic that never carried a
message is added at close, with the profiles last discovered.

Log time = receive time on the node's clock: the DDS reception time (system clock), or with
``use_sim_time:=true`` the time of the last ``/clock`` received before the message (in
lockstep: the sample's sim time; the node's clock is set from the same ``/clock`` messages).
Per topic, log times never decrease and messages keep their publication order.

Chunks are written every ``chunk_period`` wall seconds (0.5) or ``chunk_bytes`` (256 KiB),
whichever is first (see ``mm_control.bags.writer``): a ``kill -9`` loses at most ~0.5 s; repair
with ``python -m mm_control.bags.repair BAG``. SIGINT/SIGTERM close the bag normally
(``destroy_node`` takes what is waiting, then closes it). ``received`` / ``written`` hold
per-topic counts; they are logged at close.

Who writes. The log times, the canonical order and the MCAP records are ``BagSink``'s
(``mm_control.bags.sink``); ``writer`` says where it runs: ``this_process``, or
``own_process`` (``mm_control.bags.sink_process``: each poll's batch is pickled into a pipe
to a bag writer process; the same bytes), ``auto`` (default) = ``own_process`` when the node
is made on an intra-process bus and records on sim time (a lockstep graph in one process:
``LockstepGraph``, ``mm_arm run``, ``mm_stack`` in lockstep), else ``this_process``.

Parameters: ``output`` (bag directory, must not exist; default
``results/recording_YYYYmmdd_HHMMSS``), ``topics``, ``topic_regex``, ``queue_depth``,
``chunk_bytes``, ``chunk_period`` [s wall], ``poll_period`` [s wall], ``discovery_period``
[s wall], ``writer``, ``use_sim_time``.
"""

from __future__ import annotations

import functools
import operator
import re
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg

from mm_control.bags.sink import BagSink, last_clock_ns, make_non_decreasing
from mm_control.bags.sink_process import SinkProcess
from mm_control.bags.writer import (
    DEFAULT_CHUNK_BYTES,
    DEFAULT_CHUNK_PERIOD,
    kilted_typestore,
    msgdef_and_hash,
    qos_from_rclpy,
    topic_of,
)
from mm_msgs_py import topics
from mm_msgs_py.intra_process import LocalSubscription, active_bus, sample_subscription
from mm_msgs_py.node_runtime import run_node
from mm_msgs_py.parameters import INT64_MAX, declare, finish_parameters
from mm_msgs_py.qos import qos_for
from mm_msgs_py.validation import ParameterError

DEFAULT_QUEUE_DEPTH = 5000
DEFAULT_POLL_PERIOD = 0.01  # s wall
DEFAULT_RESULTS_DIR = "results"
# Where the bag is written: ``auto`` = by a writer process of its own when the recorder shares
# its process with a lockstep graph (an intra-process bus and sim time: the graph runs as fast
# as one core allows, and the writer takes the other), else by the recorder's own process: one
# of its own already, or in real time, where each message written as it comes spreads the work
# over the period (a writer process measured more late plant ticks in mm_stack: 0.24-0.79 %
# against 0.12-0.21 %).
WRITERS = ("auto", "own_process", "this_process")


class _PolledGroup(CallbackGroup):
    """A callback group the standard executors never wait on or run: the node takes itself.

    ``SingleThreadedExecutor`` / ``MultiThreadedExecutor`` leave its subscriptions out of the
    wait set, so recording costs no executor wake-up per message; ``poll`` takes them. An
    executor that ignores callback groups (rclpy's EventsExecutor) runs the callbacks, which
    only queue the message for the next ``poll``.
    """

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        return None


def _received_ns(info: Any) -> int:
    """The DDS reception time [ns, system clock] of a taken message (now if not given)."""
    ns = info.get("received_timestamp") if isinstance(info, dict) else None
    return int(ns) if ns else time.time_ns()


_by_reception = operator.itemgetter(0)  # (reception time, topic, data) -> reception time


def default_output(now: float | None = None) -> str:
    """``results/recording_YYYYmmdd_HHMMSS`` (local time) under the working directory."""
    stamp = time.strftime("%Y%m%d_%H%M%S", time.localtime(now))
    return str(Path(DEFAULT_RESULTS_DIR) / f"recording_{stamp}")


class RecorderNode(Node):
    """The recorder node (see the module docstring)."""

    _closed = True  # until the bag is open: a node whose set-up failed has nothing to close
    # Its subscriptions are taken in batches by its poll timer: a process runs it on an
    # executor that leaves them out of its wait set (node_runtime.ProcessSpinner).
    polls_subscriptions = True
    # Set by a spinner whose executor runs every subscription's callback (the EventsExecutor,
    # which ignores callback groups): each message comes by ``_on_callback`` then, and a poll
    # only writes what those queued (the take attempts cost ~80 us a poll for nothing).
    messages_by_callback = False

    def __init__(self, name: str = "mm_recorder", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        p = self._declare
        output = p("output", "", "bag directory (must not exist); '' = results/recording_<time>")
        listed = p("topics", Parameter.Type.STRING_ARRAY, "topics to record; [] = the graph's")
        regex = p("topic_regex", "", "record topics whose resolved name matches (re.search)")
        count = (1, INT64_MAX)  # (low, high[, constraints]): what the checks below accept
        period = (0.0, float("inf"), "> 0")
        self.queue_depth = p(
            "queue_depth", DEFAULT_QUEUE_DEPTH, "subscription history depth", *count
        )
        chunk_bytes = p("chunk_bytes", DEFAULT_CHUNK_BYTES, "MCAP chunk size [bytes]", *count)
        chunk_period = p(
            "chunk_period", DEFAULT_CHUNK_PERIOD, "write a chunk at least every [s]", *period
        )
        discovery = p("discovery_period", 1.0, "look for new topics every [s wall]", *period)
        poll_period = p(
            "poll_period", DEFAULT_POLL_PERIOD, "take waiting messages every [s wall]", *period
        )
        writer = p(
            "writer",
            "auto",
            "who writes the bag: own_process (a writer process), this_process, or auto "
            "(own_process when the recorder shares its process with a lockstep graph)",
            constraints=" | ".join(WRITERS),
        )
        if not isinstance(self.queue_depth, int) or self.queue_depth < 1:
            raise ParameterError(f"queue_depth = {self.queue_depth!r} must be an integer >= 1")
        if not isinstance(chunk_bytes, int) or chunk_bytes < 1:
            raise ParameterError(f"chunk_bytes = {chunk_bytes!r} must be an integer >= 1")
        for pname, value in (
            ("chunk_period", chunk_period),
            ("discovery_period", discovery),
            ("poll_period", poll_period),
        ):
            if not isinstance(value, (int, float)) or not value > 0:
                raise ParameterError(f"{pname} = {value!r} s must be a number > 0")
        if writer not in WRITERS:
            raise ParameterError(f"writer = {writer!r} must be one of {', '.join(WRITERS)}")
        try:
            self._regex = re.compile(regex) if regex else None
        except re.error as err:
            raise ParameterError(f"topic_regex = {regex!r} is not a valid regex: {err}") from None
        finish_parameters(self)  # ranges and read-only for `ros2 param describe`; typos warned

        # Resolved graph topics -> type; the explicit list, resolved.
        self._graph = {self.resolve_topic_name(t): (t, ty) for t, ty in topics.TOPIC_TYPES.items()}
        self._listed = {self.resolve_topic_name(t) for t in (listed or [])}
        self._select_all_graph = not self._listed and self._regex is None

        self.output = Path(output or default_output())
        if self.output.exists():
            raise ParameterError(f"output = {str(self.output)!r} exists already; give a new path")
        # Log time: the DDS reception time, or with use_sim_time the time of the last /clock
        # received before the message (what the node's clock said when it arrived).
        self._use_sim_time = bool(self.get_parameter("use_sim_time").value)
        # (``/clock`` as this node hears it: remapped into a namespace by ``mm_arm up --ns``)
        self._clock_topic = self.resolve_topic_name(topics.CLOCK)
        shares_lockstep = active_bus() is not None and self._use_sim_time
        own = writer == "own_process" or (writer == "auto" and shares_lockstep)
        self.writer = "own_process" if own else "this_process"
        self.bag: BagSink | SinkProcess = (SinkProcess if own else BagSink)(
            self.output,
            use_sim_time=self._use_sim_time,
            chunk_bytes=chunk_bytes,
            chunk_period=chunk_period,
            clock_topic=self._clock_topic,
        )
        self.received: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._announced: set[str] = set()  # topics the bag has their QoS of (or has them)
        self._unknown_types: set[str] = set()
        self._recorded_subs: dict[str, Any] = {}
        self._pending: list[tuple[int, str | None, bytes]] = []
        self._polled_group = _PolledGroup()
        self._closed = False
        self.finished = False  # run_node spins until shutdown
        self._sim_ns = 0  # the node's clock, with sim time
        self._last_reception: dict[str | None, int] = {}  # (DDS-taken ones, merged)

        for resolved in sorted(self._graph):
            if self._wanted(resolved):
                self._subscribe(resolved, self._graph[resolved][1])
        self._clock_sub = None
        if self._use_sim_time and self._clock_topic not in self._recorded_subs:
            self._clock_sub = self._create_polled_subscription(
                ClockMsg,
                self._clock_topic,
                self._subscription_qos(self._clock_topic),
                record=False,
            )
        if self._use_sim_time:
            # The node's clock follows the /clock messages poll() takes: rclpy's own /clock
            # subscription would cost one executor callback per sample for nothing.
            time_source = getattr(self, "_time_source", None)
            if time_source is not None:
                time_source.detach_node()
        self._discover()  # (the publishers already there: their topics go into the bag now)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._poll_timer = self.create_timer(poll_period, self._on_poll_timer, clock=wall)
        self._discovery_timer = self.create_timer(discovery, self._discover, clock=wall)
        self._discovery_period = float(discovery)
        self._last_discovery = time.monotonic()
        self.get_logger().info(
            f"mm_recorder: writing {self.bag.mcap_path}; topics: "
            + (", ".join(sorted(self._recorded_subs)) or "(waiting for matching topics)")
            + (f"; regex {regex!r}" if regex else "")
        )

    # --- parameters ----------------------------------------------------------------------
    def _declare(
        self,
        name: str,
        default: Any,
        doc: str,
        low: float | None = None,
        high: float | None = None,
        constraints: str = "",
    ) -> Any:
        """Declare a parameter of the type of ``default`` (rclpy refuses another type at
        start), read-only (the node reads it once, at start), with its range ``low``..``high``
        (``finish_parameters`` applies it) and other ``constraints``; return its value."""
        return declare(
            self,
            name,
            default,
            doc,
            low=low,
            high=high,
            dynamic_typing=False,
            constraints=constraints,
        )

    # --- selection and subscriptions -----------------------------------------------------
    def _wanted(self, resolved: str) -> bool:
        if self._select_all_graph:
            return resolved in self._graph
        return resolved in self._listed or bool(self._regex and self._regex.search(resolved))

    def _subscription_qos(self, resolved: str) -> QoSProfile:
        if resolved in self._graph:
            base = qos_for(self._graph[resolved][0])
            reliability, durability = base.reliability, base.durability
        else:  # outside the contract: the strongest QoS every publisher offers
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(resolved)]
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
            latched = bool(offered) and all(
                q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
            )
            reliability = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
            durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.queue_depth,
            reliability=reliability,
            durability=durability,
        )

    def _subscribe(self, resolved: str, msgtype: str) -> None:
        try:
            kilted_typestore().get_msgdef(msgtype)
            msgdef_and_hash(msgtype)  # now, not at the topic's first message (ms a type)
        except Exception:  # any lookup failure: the type is not known
            if msgtype not in self._unknown_types:
                self._unknown_types.add(msgtype)
                self.get_logger().warning(
                    f"not recording {resolved}: type {msgtype} is not in the Kilted typestore"
                )
            return
        try:
            msg_class = topics.message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            self.get_logger().warning(f"not recording {resolved}: cannot import {msgtype}")
            return
        self._types[resolved] = msgtype
        self.bag.declare(resolved, msgtype)
        self.received[resolved] = 0
        self._recorded_subs[resolved] = self._create_polled_subscription(
            msg_class, resolved, self._subscription_qos(resolved)
        )

    def _create_polled_subscription(
        self, msg_class: Any, resolved: str, qos: QoSProfile, record: bool = True
    ) -> Any:
        label = resolved if record else None
        callback = functools.partial(self._on_callback, label)
        # (a per-sample topic in a process with an intra-process bus: a bus subscription,
        # whose callback queues the bytes for the next poll like the EventsExecutor's; on sim
        # time a tap: the publishers queue them themselves, ~1.5 us a message less)
        tap = (self._pending, label) if self._use_sim_time else None
        return sample_subscription(
            self, msg_class, resolved, callback, qos, tap=tap, callback_group=self._polled_group
        )

    def _on_callback(self, topic: str | None, data: bytes) -> None:
        """Only a bus subscription, or an executor that ignores callback groups
        (EventsExecutor), calls this.

        Message-only (no MessageInfo: rclpy's EventsExecutor fails on raw subscriptions with
        a MessageInfo callback), so the reception time is the time of the call. On the wall
        clock (no sim time), when this process writes the bag, the message is written at once:
        a poll of a 10 ms batch of a 1 kHz graph took 0.5-2.7 ms in one go, late enough to
        delay the plant's next tick in ``mm_stack``; a few us a message, spread over the
        period, do not. A writer process gets it with the next poll's batch.
        """
        if topic is None or self._use_sim_time or self._closed or self.bag.batched:
            self._pending.append((time.time_ns(), topic, data))  # (poll counts it)
            return
        self.received[topic] += 1
        if topic not in self._announced:
            self._announce(topic, add_now=True)
        self.bag.write_now(topic, time.time_ns(), data)

    def _announce(self, topic: str, add_now: bool) -> None:
        """The bag gets the QoS profiles ``topic``'s publishers offer now (with its first
        message: the ones last discovered if none is seen now), and the topic if ``add_now``."""
        self.bag.declare(topic, self._types[topic], self._discovered_qos(topic), add_now)
        self._announced.add(topic)

    def _discover(self) -> None:
        """Subscribe newly seen matching topics; cache the QoS offered on topics not in the bag."""
        if self._closed:
            return
        if not self._select_all_graph:
            for name, types in self.get_topic_names_and_types():
                if name not in self._recorded_subs and self._wanted(name) and types:
                    if len(types) > 1:
                        self.get_logger().warning(
                            f"{name} has several types {types}; recording it as {types[0]}"
                        )
                    self._subscribe(name, types[0])
        for name in self._recorded_subs:
            if name not in self._announced:
                offered = self._discovered_qos(name)
                if offered and self._use_sim_time:  # (added in log-time order: the same file)
                    self.bag.declare(name, self._types[name], offered)
                elif offered:  # now, not at its first message (~1-4 ms: a late tick in a stack)
                    self.bag.declare(name, self._types[name], offered, add_now=True)
                    self._announced.add(name)

    def _discovered_qos(self, resolved: str) -> list[Any]:
        return [qos_from_rclpy(i.qos_profile) for i in self.get_publishers_info_by_topic(resolved)]

    # --- messages --------------------------------------------------------------------------
    def poll(self) -> int:
        """Take every message waiting on the recorded topics and hand it to the bag's writer
        (``mm_control.bags.sink``: log times and order); returns how many it took.

        Order and log time. Each message carries its DDS reception time, made non-decreasing
        per topic (a reliable sample repaired by a re-send arrives after later ones, but is
        taken, and kept, in publication order); the batch is merged across topics by that
        time (stable), so each topic keeps its order; a batch queued by callbacks or bus taps only
        is kept in the order it came, the order of reception (a bus's delivery order). The log
        time is that reception time, or with ``use_sim_time`` the time of the last ``/clock``
        received before the message: what the node's clock read when the message arrived.
        """
        if self._closed:
            return 0
        batch = self._pending.copy()  # (the list stays: bus publishers append to it)
        self._pending.clear()
        queued = len(batch)  # (by callbacks or bus taps, in the order they came)
        received = self.received
        for topic, n in Counter(map(topic_of, batch)).items():
            if topic is not None:
                received[topic] += n
        for topic, sub in () if self.messages_by_callback else self._recorded_subs.items():
            if isinstance(sub, LocalSubscription):  # on the bus: its callback queued them,
                if sub.bus.publishers.get(topic):  # unless no publisher is in the process
                    continue
                sub = sub.dds
            take = sub.handle.take_message
            msg_type = sub.msg_type
            with sub.handle:
                while (taken := take(msg_type, True)) is not None:
                    batch.append((_received_ns(taken[1]), topic, taken[0]))
                    received[topic] += 1
        if (
            self._clock_sub is not None
            and not self.messages_by_callback
            and not isinstance(self._clock_sub, LocalSubscription)
        ):
            with self._clock_sub.handle:
                while (taken := self._clock_sub.handle.take_message(ClockMsg, True)) is not None:
                    batch.append((_received_ns(taken[1]), None, taken[0]))
        if not batch:
            return 0
        if len(batch) > queued:  # taken ones too: merged by reception time
            make_non_decreasing(batch, self._last_reception)
            batch.sort(key=_by_reception)
        # (else the order they came in: the order of reception, a bus's delivery order)
        if self._use_sim_time:
            sim_ns = last_clock_ns(batch, self._sim_ns, self._clock_topic)
            if sim_ns != self._sim_ns:
                self._sim_ns = sim_ns
                self.get_clock().set_ros_time_override(Time(nanoseconds=sim_ns))
        new = set(map(topic_of, batch)) - self._announced
        new.discard(None)  # type: ignore[arg-type]  # (a /clock for the clock only)
        for topic in sorted(new):  # (with sim time, in the bag at its first message)
            self._announce(topic, add_now=not self._use_sim_time)
        return self.bag.take(batch)  # type: ignore[arg-type]

    def pump(self) -> int:
        """What the node's timers do, for an in-process runner that calls this instead of
        adding the node to its executor (so no message costs an executor callback: the
        subscriptions' queues are only read here)."""
        if self._closed:
            return 0
        written = self.poll()
        self.bag.maybe_flush()
        now = time.monotonic()
        if now - self._last_discovery > self._discovery_period:
            self._last_discovery = now
            self._discover()
        return written

    def _on_poll_timer(self) -> None:
        if not self._closed:
            self.poll()
            self.bag.maybe_flush()

    # --- counters and close ------------------------------------------------------------
    @property
    def written(self) -> dict[str, int]:
        """Messages written per topic (resolved names)."""
        return {t: self.bag.written.get(t, 0) for t in self.received}

    def close(self) -> None:
        """Write the bag's last chunk, index and metadata.yaml; log the counts (idempotent)."""
        if self._closed:
            return
        try:
            self.poll()  # what arrived since the last poll
        except Exception as err:  # e.g. handles gone after shutdown
            print(f"[WARN] [{self.get_name()}]: last poll failed ({err!r})", file=sys.stderr)
        self._closed = True
        for sub in (*self._recorded_subs.values(), self._clock_sub):
            if isinstance(sub, LocalSubscription):
                sub.end_tap()  # (nothing is appended to _pending from now on)
        # (the last instant, held until now; the silent topics, empty)
        counts = self.bag.close()
        written = self.written
        lines = [
            f"  {t}: received {self.received[t]}, written {written[t]}" for t in sorted(written)
        ]
        text = (
            f"mm_recorder: closed {self.output} ({counts['messages']} messages, "
            f"{counts['chunks']} chunks)\n" + "\n".join(lines)
        )
        if self.context.ok():
            self.get_logger().info(text)
        else:  # after SIGINT/SIGTERM: rosout is gone, the console is not
            print(f"[INFO] [{self.get_name()}]: {text}", file=sys.stderr, flush=True)

    def destroy_node(self) -> None:
        try:
            self.close()
        finally:
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(RecorderNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
