"""``mm_arm view``: the scene over the Foxglove WebSocket protocol (foxglove-sdk).

    mm_arm view results/run/bag            # a recorded run: play, pause, seek, speed
    mm_arm view --live [--ns joint4]       # a running graph (mm_arm up --record, mm_stack ...)

Foxglove (or its open fork Lichtblick) opens ``ws://localhost:8765`` (Open connection ->
Foxglove WebSocket): its 3D panel shows ``viz/scene`` (frame ``base``) and reads the URDF on
``robot_description``; its plots take ``joint_states``, the ground truth and the
controllers' states. Every channel is ROS 2 CDR with its ``ros2msg`` schema (the Kilted
typestore's, as in a bag), so the messages go out as the graph or the bag has them.

Loopback only by default (``--host 127.0.0.1``): the server takes no authentication; give
another address only on a network you trust.

From a bag: every message is loaded, then played by log time against the wall clock
(``speed``), with Foxglove's playback controls (``Capability.PlaybackControl``: play, pause,
seek, speed); after a seek the latched topics (``robot_description``, ``trajectory``) are sent
again as of the new time. Live: an rclpy node in the graph's namespace subscribes raw to the
viewed topics (``LIVE_TOPICS``) and forwards each message as it comes, log time = receive
time.
"""

from __future__ import annotations

import bisect
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import foxglove
from foxglove.websocket import (
    Capability,
    PlaybackCommand,
    PlaybackControlRequest,
    PlaybackState,
    PlaybackStatus,
    ServerListener,
)

from mm_control.bags.writer import msgdef_and_hash
from mm_msgs_py import topics

DEFAULT_PORT = 8765
LOOPBACK = "127.0.0.1"
# what --live forwards (relative names: the graph's namespace is put in front)
LIVE_TOPICS = (
    topics.SCENE,
    topics.JOINT_STATES,
    topics.ROBOT_DESCRIPTION,
    topics.GROUND_TRUTH,
    topics.TRACKING_STATE,
    topics.BALANCING_STATE,
    topics.MASS_ESTIMATE,
    topics.MICRO_VOLTAGE_COMMAND,
    topics.MACRO_VOLTAGE_COMMAND,
    topics.TRAJECTORY,
    topics.DIAGNOSTICS,
)
LATCHED = (topics.ROBOT_DESCRIPTION, topics.TRAJECTORY)


def cdr_channel(topic: str, msgtype: str, context: Any) -> Any:
    """A foxglove channel of ROS 2 CDR messages of ``msgtype`` (``pkg/msg/Name``)."""
    msgdef, _ = msgdef_and_hash(msgtype)
    schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=msgdef.encode())
    return foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=context)


class BagPlayer:
    """A bag's messages played by log time, with play / pause / seek / speed."""

    def __init__(self, messages: Sequence[tuple[int, str, bytes]], speed: float = 1.0) -> None:
        if not messages:
            raise ValueError("the bag holds no messages")
        self.messages = sorted(messages, key=lambda m: m[0])
        self.times = [m[0] for m in self.messages]
        self.start_ns, self.end_ns = self.times[0], self.times[-1]
        self.speed = speed
        self.playing = True
        self.cursor_ns = self.start_ns  # plant time of the next message to send
        self._index = 0
        self._lock = threading.Lock()
        self._seeked = False

    def seek(self, t_ns: int) -> None:
        with self._lock:
            self.cursor_ns = min(max(t_ns, self.start_ns), self.end_ns)
            self._index = bisect.bisect_left(self.times, self.cursor_ns)
            self._seeked = True

    def latched_before(self, latched: Sequence[str]) -> list[tuple[int, str, bytes]]:
        """The last message of each latched topic before the cursor (sent after a seek)."""
        last: dict[str, tuple[int, str, bytes]] = {}
        for m in self.messages[: self._index]:
            if m[1] in latched:
                last[m[1]] = m
        return list(last.values())

    def advance(self, wall_dt: float) -> tuple[list[tuple[int, str, bytes]], bool]:
        """The messages due after ``wall_dt`` s of wall time, and whether a seek came first."""
        with self._lock:
            seeked, self._seeked = self._seeked, False
            if not self.playing:
                return [], seeked
            self.cursor_ns = min(self.cursor_ns + round(wall_dt * self.speed * 1e9), self.end_ns)
            end = bisect.bisect_right(self.times, self.cursor_ns, lo=self._index)
            due = self.messages[self._index : end]
            self._index = end
            return due, seeked

    @property
    def ended(self) -> bool:
        return self._index >= len(self.messages)


class _PlaybackListener(ServerListener):
    """Foxglove's playback controls, applied to a ``BagPlayer``."""

    def __init__(self, player: BagPlayer) -> None:
        self.player = player

    def on_playback_control_request(self, request: PlaybackControlRequest) -> PlaybackState:
        p = self.player
        if request.seek_time is not None:
            p.seek(request.seek_time)
        p.playing = request.playback_command == PlaybackCommand.Play
        if request.playback_speed > 0:
            p.speed = request.playback_speed
        return PlaybackState(
            status=PlaybackStatus.Playing if p.playing else PlaybackStatus.Paused,
            current_time=p.cursor_ns,
            playback_speed=p.speed,
            did_seek=request.seek_time is not None,
            request_id=request.request_id,
        )


def read_bag(bag: Path) -> tuple[list[tuple[int, str, bytes]], dict[str, str]]:
    """(log time, topic, CDR bytes) of every message of a rosbag2 bag, and topic -> type."""
    from rosbags.highlevel import AnyReader

    messages: list[tuple[int, str, bytes]] = []
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, log_ns, raw in reader.messages():
            messages.append((log_ns, conn.topic, bytes(raw)))
    return messages, types


class BagServer:
    """A WebSocket server playing one bag (``run`` until ``stop``; ``port``: where it is)."""

    def __init__(
        self, bag: Path, host: str = LOOPBACK, port: int = DEFAULT_PORT, speed: float = 1.0
    ) -> None:
        messages, types = read_bag(bag)
        self.player = BagPlayer(messages, speed)
        self.context = foxglove.Context()
        self.channels = {t: cdr_channel(t, ty, self.context) for t, ty in sorted(types.items())}
        self.server = foxglove.start_server(
            name=f"mm_arm view {bag.name}",
            host=host,
            port=port,
            capabilities=[Capability.PlaybackControl, Capability.Time],
            server_listener=_PlaybackListener(self.player),
            supported_encodings=["cdr"],
            context=self.context,
            playback_time_range=(self.player.start_ns, self.player.end_ns),
        )
        self.port = self.server.port
        self._stop = threading.Event()

    def run(self, loop: bool = False, tick: float = 0.01) -> None:
        """Play (at the end: pause, or with ``loop`` from the start again) until ``stop``."""
        p = self.player
        last = time.monotonic()
        while not self._stop.wait(tick):
            now = time.monotonic()
            due, seeked = p.advance(now - last)
            last = now
            if seeked:
                due = p.latched_before(LATCHED) + due
            for log_ns, topic, data in due:
                self.channels[topic].log(data, log_time=log_ns)
            if due or seeked:
                self.server.broadcast_time(p.cursor_ns)
            if p.ended and p.playing:
                if not loop:
                    self.server.broadcast_playback_state(
                        PlaybackState(PlaybackStatus.Ended, p.cursor_ns, p.speed, False, "")
                    )
                    p.playing = False
                else:
                    p.seek(p.start_ns)

    def stop(self) -> None:
        self._stop.set()
        self.server.stop()


def serve_bag(
    bag: Path,
    host: str = LOOPBACK,
    port: int = DEFAULT_PORT,
    speed: float = 1.0,
    loop: bool = False,
) -> int:
    """``mm_arm view BAG``: serve until Ctrl-C."""
    try:
        server = BagServer(bag, host, port, speed)
    except (OSError, ValueError) as err:
        print(f"mm_arm view: {err}")
        return 2
    print(f"mm_arm view: serving {bag} on ws://{host}:{server.port} (Ctrl-C stops)", flush=True)
    try:
        server.run(loop)  # (at the end it pauses and serves on: a seek plays again)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    return 0


class LiveServer:
    """A WebSocket server forwarding the graph's topics (an rclpy node ``mm_view``)."""

    def __init__(self, namespace: str = "", host: str = LOOPBACK, port: int = DEFAULT_PORT):
        from rclpy.node import Node

        from mm_msgs_py.qos import qos_for

        self.node = Node("mm_view", namespace=namespace or "")
        self.context = foxglove.Context()
        self.server = foxglove.start_server(
            name="mm_arm view --live",
            host=host,
            port=port,
            supported_encodings=["cdr"],
            context=self.context,
        )
        self.port = self.server.port
        self.received: dict[str, int] = {}
        for topic in LIVE_TOPICS:
            resolved = self.node.resolve_topic_name(topic)
            msgtype = topics.TOPIC_TYPES[topic]
            try:
                cls = topics.message_class(msgtype)
            except (ImportError, AttributeError):
                continue  # (a message package this machine lacks)
            channel = cdr_channel(resolved, msgtype, self.context)
            self.received[resolved] = 0
            self.node.create_subscription(
                cls, topic, self._forward(channel, resolved), qos_for(topic), raw=True
            )

    def _forward(self, channel: Any, topic: str) -> Any:
        def forward(data: bytes) -> None:
            self.received[topic] += 1
            channel.log(data, log_time=time.time_ns())

        return forward

    def stop(self) -> None:
        self.server.stop()
        self.node.destroy_node()


def serve_live(namespace: str = "", host: str = LOOPBACK, port: int = DEFAULT_PORT) -> int:
    """``mm_arm view --live``: forward until Ctrl-C."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from mm_control.runs.bringup import normalize_namespace

    try:
        ns = normalize_namespace(namespace)
    except ValueError as err:
        print(f"mm_arm view: {err}")
        return 2
    rclpy.init()
    server = LiveServer(ns, host, port)
    print(
        f"mm_arm view: the graph in '{ns or '/'}' on ws://{host}:{server.port} (Ctrl-C stops)",
        flush=True,
    )
    try:
        rclpy.spin(server.node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        server.stop()
        rclpy.try_shutdown()
    return 0


__all__ = [
    "DEFAULT_PORT",
    "LIVE_TOPICS",
    "BagPlayer",
    "BagServer",
    "LiveServer",
    "read_bag",
    "serve_bag",
    "serve_live",
]
