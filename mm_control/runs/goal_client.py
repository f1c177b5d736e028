"""``mm_arm goal``: send one goal to a running graph and wait for the planner's verdict.

    mm_arm goal DEG:S [DEG:S ...] [--ns NAME] [--timeout S] [--json]

Each ``DEG:S`` is a via point: link angle [deg] reached ``S`` seconds after the planner
receives the goal (``time_from_start``; header.stamp 0: the plan starts at receipt). The
goal is sent once the planner hears this process, then the verdict on ``goal_status`` that
names it (its ``frame_id``, set here) is printed: ``accepted`` with the plan's start and end in
plant time, or ``rejected`` with the reason. Exit code 0 accepted, 1 rejected or no verdict
within ``--timeout`` (15 s), 2 bad arguments.

Why the wait. A goal published before the planner's subscription has matched this
publisher is dropped without a trace. ``ros2 topic pub --once`` publishes as soon as *its*
side has matched one subscription, the recorder's or the planner's, while the planner may not
have matched it yet: so 1 goal in 14 vanished (reproduced with a publisher that does the same,
against a planner and a recorder: the recorder got 14, the planner 13; without the recorder
the planner got 14 of 14). Discovery is not symmetric, so
seeing the planner's subscription is not enough: this process asks the planner's parameter
service (created after its goal subscription) for an answer after creating its goal publisher,
and a participant matches another's endpoints in the order they were announced
(``realtime._wait_until_heard``); it does the same with every other node the graph shows on
``goal`` (a recorder), for at most 5 s more. Then it publishes, and the verdict says the goal
arrived.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import socket
import sys
import time
from collections.abc import Sequence
from typing import Any

from mm_control.runs.bringup import PLANNER, StartupError, normalize_namespace
from mm_control.runs.realtime import _wait_until_heard
from mm_msgs_py import topics
from mm_msgs_py.goal_status import GoalStatus
from mm_msgs_py.messages import GoalPoint, goal_msg

DEFAULT_TIMEOUT = 15.0  # s wall: discovery (~3 s on loopback) and the verdict
OTHERS_TIMEOUT = 5.0  # s wall more for the other goal listeners (a recorder) to hear it
EXIT_ACCEPTED, EXIT_REJECTED, EXIT_USAGE = 0, 1, 2


def parse_point(text: str) -> GoalPoint:
    """``DEG:S`` -> a GoalPoint (radians, seconds); ValueError with what is wrong."""
    angle, sep, seconds = text.partition(":")
    try:
        if not sep:
            raise ValueError
        deg, t = float(angle), float(seconds)
    except ValueError:
        raise ValueError(
            f"{text!r} is not DEG:S (link angle in degrees, a colon, seconds from receipt)"
        ) from None
    if not (math.isfinite(deg) and math.isfinite(t)):
        raise ValueError(f"{text!r}: the angle and the time must be finite numbers")
    return GoalPoint(math.radians(deg), t)


def send_goal(
    node: Any, points: Sequence[GoalPoint], goal_id: str, timeout: float = DEFAULT_TIMEOUT
) -> GoalStatus:
    """Publish ``points`` as one goal from ``node`` (in the graph's namespace) once the
    planner hears it, and return the planner's verdict on it. ``StartupError`` if the planner
    is not heard, ``TimeoutError`` if no verdict comes, within ``timeout`` s."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter_client import AsyncParameterClient
    from trajectory_msgs.msg import JointTrajectory

    from mm_msgs_py.qos import qos_for

    verdicts: list[GoalStatus] = []

    def on_status(msg: Any) -> None:
        status = GoalStatus.from_msg(msg)
        if status is not None and status.goal_id == goal_id:
            verdicts.append(status)

    node.create_subscription(
        DiagnosticArray, topics.GOAL_STATUS, on_status, qos_for(topics.GOAL_STATUS)
    )
    goals = node.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))
    planner = AsyncParameterClient(node, PLANNER)
    deadline = time.monotonic() + timeout
    where = node.get_namespace()

    def check() -> None:
        if time.monotonic() > deadline:
            raise StartupError(
                f"{where.rstrip('/')}/{PLANNER} did not answer in {timeout:g} s: is the graph "
                f"running in namespace {where} (ROS_DOMAIN_ID "
                f"{os.environ.get('ROS_DOMAIN_ID', '0')})?"
            )

    probe = (planner.services_are_ready, lambda: planner.list_parameters([], 1))
    _wait_until_heard(node, {PLANNER: probe}, check)
    _hear_other_listeners(node, goals, min(deadline, time.monotonic() + OTHERS_TIMEOUT))
    msg = goal_msg(list(points))
    msg.header.frame_id = goal_id
    goals.publish(msg)
    while not verdicts:
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"no verdict on goal {goal_id!r} on {node.resolve_topic_name(topics.GOAL_STATUS)}"
                f" within {timeout:g} s"
            )
        rclpy.spin_once(node, timeout_sec=0.05)
    return verdicts[0]


def _hear_other_listeners(node: Any, goals: Any, until: float) -> None:
    """The same handshake with every other node the graph shows subscribed to ``goal`` (a
    recorder), until ``until`` (monotonic): a listener that does not answer by then (no
    parameter service) is not waited for. Best effort: one this process has not discovered
    yet is not asked. Measured, 14 goals each against a planner and a recorder: without it the
    recorder got 9, with it 13 (the planner, waited for, 14 both times)."""
    import rclpy
    from rclpy.parameter_client import AsyncParameterClient

    probes = {}
    for info in node.get_subscriptions_info_by_topic(goals.topic_name):
        name = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
        if info.node_name != PLANNER and name not in probes:
            client = AsyncParameterClient(node, name)
            probes[name] = (client.services_are_ready, lambda c=client: c.list_parameters([], 1))

    def check() -> None:
        if time.monotonic() > until:
            raise TimeoutError

    with contextlib.suppress(TimeoutError):
        _wait_until_heard(node, probes, check)
    while time.monotonic() < until and goals.get_subscription_count() < len(
        node.get_subscriptions_info_by_topic(goals.topic_name)
    ):  # (this side too)
        rclpy.spin_once(node, timeout_sec=0.02)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mm_arm goal",
        description="Send a goal to mm_planner and print its verdict (exit 1 if rejected).",
    )
    ap.add_argument(
        "points",
        nargs="+",
        metavar="DEG:S",
        help="via point: link angle [deg] at S seconds after receipt (e.g. 120:2)",
    )
    ap.add_argument("--ns", metavar="NAME", help="the graph's namespace (e.g. joint4)")
    ap.add_argument("--timeout", type=float, default=DEFAULT_TIMEOUT, help="[s] wall")
    ap.add_argument("--json", action="store_true", help="print the verdict as JSON")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``mm_arm goal``: see the module docstring."""
    args = _parser().parse_args(argv)
    try:
        namespace = normalize_namespace(args.ns)
        points = [parse_point(p) for p in args.points]
    except ValueError as err:
        print(f"mm_arm goal: {err}", file=sys.stderr)
        return EXIT_USAGE
    if not args.timeout > 0:
        print(f"mm_arm goal: --timeout {args.timeout} must be > 0", file=sys.stderr)
        return EXIT_USAGE
    import rclpy

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    goal_id = f"mm_arm goal {socket.gethostname()}:{os.getpid()}:{time.time_ns()}"
    rclpy.init()
    try:
        node = rclpy.create_node("mm_arm_goal", namespace=namespace or "/")
        try:
            status = send_goal(node, points, goal_id, args.timeout)
        except (StartupError, TimeoutError) as err:
            print(f"mm_arm goal: {err}", file=sys.stderr)
            return EXIT_REJECTED
        finally:
            node.destroy_node()
    except KeyboardInterrupt:
        return 130
    finally:
        rclpy.try_shutdown()
    if args.json:  # (NaN, where a rejected goal has no plan, as null: JSON has no NaN)
        fields = status._asdict().items()
        print(json.dumps({k: None if v != v else v for k, v in fields}), flush=True)
    else:
        print(status.summary(), flush=True)
    return EXIT_ACCEPTED if status.accepted else EXIT_REJECTED
