"""Full-graph benchmark: plant + planner + 2 controllers, lockstep at 1 kHz, against its floors.

    python bench/bench_graph.py [--seconds 3] [--multi-seconds 6]

Prints, from one run (every figure next to a floor measured in the same run, so a slow figure
can be told apart from a loaded machine):

* in one process (``LockstepGraph``, the chapter-5 move of ``--seconds`` s of plant time):
  simulated seconds per wall second with the SingleThreadedExecutor and the EventsExecutor
  side by side, and with the EventsExecutor and ``mm_recorder`` in the graph (writing a bag to
  a temp dir), each with the bare ping-pong floor of its executor (one JointState and two
  Float64 per tick, no physics; the EventsExecutor's measured before each of its runs, the
  best of the two) and the ratio graph/floor; and the scenario's metrics for each run (they
  must agree: the executor and the recorder change speed, not results);
* as separate processes (``--multi-seconds`` s of plant time, 0 = skip): ``mm_plant`` (mode
  lockstep, ``duration``), ``mm_planner``, ``mm_tracking_controller`` and
  ``mm_balancing_controller``, each started as ``mm_arm up`` starts it (``python -m <module>
  --ros-args`` with the shipped parameter files, ``mm_control.runs.bringup``), one goal sent
  on ``goal`` (90 deg in 1.5 s) once the planner has heard this process; x real time is the
  plant's own figure: its ``duration reached at plant t=...`` over the wall time between its log
  lines ``peers found: starting lockstep at plant t=0`` and ``duration reached`` (discovery and
  start-up are not in it). The plant waits for one more feedback subscriber than ``mm_arm
  up`` asks for: this process's, dropped after the first sample, so the goal's path is matched
  before sample 0. Its floor: a 3-process lockstep ping-pong (a pinger sends a JointState, two
  echo processes answer with a Float64 each, the next goes out once both answered). The
  processes run first, before this process joins the graph itself.

The summary ends with one line per target: the fastest graph without the recorder >= 5x real
time; the graph with the recorder (EventsExecutor) >= 10x real time and >= 0.8x its floor;
the multi-process lockstep >= 1x real time. Node logs and the bag stay in the temp dir printed
first. Not a timed test: the machine is shared; the load average is printed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
# the plant's log lines are read back (their wall-clock stamps): rcutils' default format
os.environ["RCUTILS_CONSOLE_OUTPUT_FORMAT"] = "[{severity}] [{time}] [{name}]: {message}"

from mm_control.runs import bringup

TARGET_FASTEST = 5.0  # x real time, the faster executor, no recorder
TARGET_RECORDED = 10.0  # x real time, EventsExecutor + recorder
TARGET_RECORDED_FLOOR = 0.8  # x the EventsExecutor floor
TARGET_MULTI = 1.0  # x real time, four processes
FLOOR_TICKS = 2000
MULTI_NS = "/bench_multi"
FLOOR_NS = "/bench_floor_multi"
GOAL_DEG, GOAL_SECONDS = 90.0, 1.5
RESEND_PERIOD = 0.2  # s wall: the multi-process floor re-sends an unanswered ping
START_TIMEOUT = 60.0  # s wall for the processes to find each other
STARTED = re.compile(r"\[(\d+\.\d+)\] \[[^\]]*\]: peers found: starting lockstep at plant t=0")
REACHED = re.compile(r"\[(\d+\.\d+)\] \[[^\]]*\]: duration reached at plant t=([0-9.]+) s")
PLANNED = re.compile(r"plan \d+: from plant t=([0-9.]+) s")


def verdict(ok: bool) -> str:
    return "ok" if ok else "MISS"


# --- in one process -------------------------------------------------------------------------
def run(executor: str, seconds: float, bag: Path | None = None) -> dict[str, float]:
    """One LockstepGraph run of the chapter-5 move (with the recorder into ``bag``)."""
    from rclpy.parameter import Parameter

    from mm_control.runs.graph import LockstepGraph
    from mm_control.runs.scenarios import chapter5_move

    ns = f"/bench_{executor}{'_rec' if bag is not None else ''}"
    extra = []
    if bag is not None:
        from mm_control.bags.recorder_node import RecorderNode

        recorder = [Parameter("output", value=str(bag)), Parameter("use_sim_time", value=True)]
        # built by the graph, so it is on the graph's intra-process bus
        extra.append(lambda: RecorderNode(namespace=ns, parameter_overrides=recorder))
    graph = LockstepGraph(
        chapter5_move(seconds, hold=0.0), namespace=ns, executor=executor, extra_nodes=extra
    )
    try:
        result = graph.run()
    finally:
        graph.shutdown()  # (closes the bag)
    return {
        "rtf": seconds / graph.lockstep_wall_time,
        "err": result.max_abs_error(0, seconds),
        "m_hat": float(result.m_hat[-1]),
        "written": float(graph.nodes[-1].bag.message_count) if extra else 0.0,
    }


# --- as separate processes ------------------------------------------------------------------
def floor_role(role: str, ticks: int) -> int:
    """One process of the multi-process floor: ``echo_micro`` / ``echo_macro`` answer each
    JointState on ``motors/feedback`` with a Float64 on their command topic until SIGINT;
    ``pinger`` sends the next JointState once both answered (again after RESEND_PERIOD
    unanswered), times ``ticks`` ticks after 100 of warm-up and prints one JSON line."""
    import rclpy
    from rclpy.task import Future
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from mm_control.runs.graph import make_executor
    from mm_msgs_py import topics
    from mm_msgs_py.qos import qos_for

    rclpy.init()
    node = rclpy.create_node(f"floor_{role}", namespace=FLOOR_NS)
    executor = make_executor("events")  # (the nodes' own: node_runtime.cheapest_executor)
    executor.add_node(node)
    commands = (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND)
    if role != "pinger":
        topic = commands[role != "echo_micro"]
        pub = node.create_publisher(Float64, topic, qos_for(topic))
        answer = Float64(data=1.0)
        node.create_subscription(
            JointState,
            topics.MOTOR_FEEDBACK,
            lambda _msg: pub.publish(answer),
            qos_for(topics.MOTOR_FEEDBACK),
        )
        # (not executor.spin(): the EventsExecutor's spins on, busy, once SIGINT has shut
        # the context down; a slice at a time, as node_runtime.ProcessSpinner does)
        with contextlib.suppress(KeyboardInterrupt, Exception):
            while rclpy.ok():
                executor.spin_until_future_complete(Future(), timeout_sec=0.02)
        rclpy.try_shutdown()
        return 0
    ping = node.create_publisher(JointState, topics.MOTOR_FEEDBACK, qos_for(topics.MOTOR_FEEDBACK))
    msg = JointState(
        name=["micro_motor", "macro_motor"],
        position=[0.0, 0.0],
        velocity=[0.0, 0.0],
        effort=[0.0, 0.0],
    )
    state: dict[str, Any] = {"got": [False, False], "count": 0, "goal": 0, "done": Future()}

    def send() -> None:
        msg.header.stamp.nanosec = state["count"] % 1_000_000_000
        ping.publish(msg)

    def on_answer(i: int) -> None:
        state["got"][i] = True
        if all(state["got"]):
            state["got"] = [False, False]
            state["count"] += 1
            if state["count"] < state["goal"]:
                send()
            elif not state["done"].done():
                state["done"].set_result(True)  # (no ping left in flight)

    subs = [
        node.create_subscription(Float64, t, lambda _m, i=i: on_answer(i), qos_for(t))
        for i, t in enumerate(commands)
    ]
    deadline = time.monotonic() + START_TIMEOUT
    while ping.get_subscription_count() < 2 or any(s.get_publisher_count() < 1 for s in subs):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("floor: the echoes did not match in time")
    end = time.monotonic() + 0.5  # let discovery settle both ways
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    resends = 0

    def run_to(count: int) -> None:
        nonlocal resends
        state["goal"], state["done"] = count, Future()
        send()
        while not state["done"].done():
            before = state["count"]
            executor.spin_until_future_complete(state["done"], timeout_sec=RESEND_PERIOD)
            if state["count"] == before and not state["done"].done():
                resends += 1
                send()

    run_to(100)  # warm up
    t0, c0 = time.perf_counter(), state["count"]
    run_to(c0 + ticks)
    wall = time.perf_counter() - t0
    done = state["count"] - c0
    print(json.dumps({"tick_s": wall / done, "ticks": done, "resends": resends}), flush=True)
    rclpy.try_shutdown()
    return 0


def run_multi_floor(ticks: int, out: Path) -> dict[str, Any]:
    """Start the two echoes and the pinger (own sessions, logs in OUT), return its result."""
    me = [sys.executable, str(Path(__file__).resolve())]
    echoes = [
        bringup.spawn(f"floor_{r}", [*me, "--role", r], out) for r in ("echo_micro", "echo_macro")
    ]
    pinger = bringup.spawn("floor_pinger", [*me, "--role", "pinger", "--ticks", str(ticks)], out)
    try:
        pinger.proc.wait(timeout=START_TIMEOUT + 30)
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"the floor's pinger did not finish:\n{pinger.tail()}") from None
    finally:
        bringup.stop_in_order([pinger, *echoes], say=lambda _text: None)
    lines = pinger.log_path.read_text().strip().splitlines()
    try:
        return json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        raise RuntimeError(f"the floor's pinger failed:\n{pinger.tail()}") from None


def start_multi(seconds: float, out: Path) -> list[bringup.NodeProcess]:
    """The four nodes as ``mm_arm up`` starts them (lockstep), the plant with a duration."""
    procs = []
    for name in (bringup.PLANNER, bringup.TRACKING, bringup.BALANCING, bringup.PLANT):
        extra: dict[str, Any] = {}
        if name == bringup.PLANT:  # (+1 feedback subscriber: this process's, see drive_multi)
            extra = {"mode": "lockstep", "duration": seconds, "min_feedback_subscribers": 4}
        ros = bringup.node_args(name, MULTI_NS, extra=extra)
        procs.append(bringup.spawn(name, [sys.executable, "-m", bringup.MODULES[name], *ros], out))
    return procs


def drive_multi(procs: list[bringup.NodeProcess], seconds: float) -> dict[str, Any]:
    """Wait until the planner has heard this process, then hold the plant's start (one
    feedback subscription) until then; send the goal after the planner's first (hold) plan;
    wait for the plant to reach its duration and exit. The plant's last timing status."""
    import rclpy
    from bench_realtime import goal_channel
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState

    from mm_control.runs.realtime import _wait_until_heard
    from mm_msgs_py import topics
    from mm_msgs_py.messages import GoalPoint, goal_msg
    from mm_msgs_py.qos import qos_for

    node = rclpy.create_node("mm_bench_driver", namespace=MULTI_NS)
    plant = next(p for p in procs if p.name == bringup.PLANT)
    timing: dict[str, str] = {}
    try:
        goals, plans = goal_channel(node)

        def on_diagnostics(msg: Any) -> None:
            for status in msg.status:
                if status.name == topics.TIMING_STATUS:
                    timing.update({kv.key: kv.value for kv in status.values})

        node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos_for(topics.DIAGNOSTICS)
        )
        planner = AsyncParameterClient(node, bringup.PLANNER)
        deadline = time.monotonic() + START_TIMEOUT

        def check() -> None:
            dead = [p for p in procs if p.proc.poll() is not None]
            if dead:
                raise RuntimeError(f"{dead[0].name} exited early:\n{dead[0].tail()}")
            if time.monotonic() > deadline:
                raise RuntimeError("the graph did not start in time (see the logs)")

        probe = (planner.services_are_ready, lambda: planner.list_parameters([], 1))
        _wait_until_heard(node, {bringup.PLANNER: probe}, check)
        feedback = node.create_subscription(
            JointState, topics.MOTOR_FEEDBACK, lambda _d: None, qos_for(topics.MOTOR_FEEDBACK)
        )
        while not plans:  # the hold plan: the planner has a sample, the plant runs
            check()
            rclpy.spin_once(node, timeout_sec=0.02)
        goals.publish(goal_msg([GoalPoint(math.radians(GOAL_DEG), GOAL_SECONDS)]))
        node.destroy_subscription(feedback)
        end = time.monotonic() + START_TIMEOUT + 60.0 * seconds  # (>= 1/60 x real time)
        while plant.proc.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
            dead = [p for p in procs if p.proc.poll() is not None and p is not plant]
            if dead:
                raise RuntimeError(f"{dead[0].name} exited early:\n{dead[0].tail()}")
            if time.monotonic() > end:
                raise RuntimeError("the plant did not reach its duration in time")
        if plant.proc.returncode != 0:
            raise RuntimeError(f"mm_plant exited with {plant.proc.returncode}:\n{plant.tail()}")
    finally:
        node.destroy_node()
    return timing


def read_plant_log(plant: bringup.NodeProcess, planner: bringup.NodeProcess) -> dict[str, Any]:
    """The lockstep part of the plant's run from its log lines: wall seconds between the
    start of lockstep and ``duration reached``, the plant time then; the goal's plan start."""
    text = plant.log_path.read_text(errors="replace")
    started, reached = STARTED.search(text), REACHED.search(text)
    if not started or not reached:
        raise RuntimeError(f"no start / end lines in {plant.log_path}:\n{plant.tail()}")
    planned = PLANNED.findall(planner.log_path.read_text(errors="replace"))
    return {
        "wall": float(reached.group(1)) - float(started.group(1)),
        "plant": float(reached.group(2)),
        "planned_at": [float(t) for t in planned],
    }


def multi_process(seconds: float, out: Path) -> dict[str, Any]:
    """The multi-process floor, then the four nodes; call before rclpy.init (spawn)."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    floor = run_multi_floor(FLOOR_TICKS, out)
    procs = start_multi(seconds, out)
    try:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        try:
            timing = drive_multi(procs, seconds)
        finally:
            rclpy.try_shutdown()
    finally:
        codes = bringup.stop_in_order(procs, say=lambda _text: None)
    by_name = {p.name: p for p in procs}
    res = read_plant_log(by_name[bringup.PLANT], by_name[bringup.PLANNER])
    res.update(floor_rtf=1e-3 / floor["tick_s"], floor=floor, timing=timing, codes=codes)
    res["rtf"] = res["plant"] / res["wall"]
    return res


# --- the run --------------------------------------------------------------------------------
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="plant time per in-process run")
    ap.add_argument(
        "--multi-seconds",
        type=float,
        default=6.0,
        help="plant time of the multi-process run [s]; 0 = skip it",
    )
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--ticks", type=int, default=FLOOR_TICKS, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role:
        return floor_role(args.role, args.ticks)
    out = Path(tempfile.mkdtemp(prefix="mm_bench_graph_"))
    load0 = os.getloadavg()
    print(
        f"bench_graph: ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, load {load0[0]:.2f} "
        f"on {os.cpu_count()} CPUs; logs and bag in {out}",
        flush=True,
    )
    multi: dict[str, Any] | None = None
    multi_error = ""
    if args.multi_seconds > 0:  # (first: its processes are spawned before rclpy.init here)
        try:
            multi = multi_process(args.multi_seconds, out)
        except RuntimeError as err:
            multi_error = str(err)

    import rclpy
    from bench_plant import ping_pong_tick_seconds

    rclpy.init()
    try:
        rows = []
        floors = {}
        for executor in ("single", "events"):
            floors[executor] = 1e-3 / ping_pong_tick_seconds(FLOOR_TICKS, executor)
            rows.append([executor, run(executor, args.seconds), floors[executor]])
        # (the EventsExecutor's floor once more, next to the recorded run: the best of the two)
        again = 1e-3 / ping_pong_tick_seconds(FLOOR_TICKS, "events")
        floors["events"] = max(floors["events"], again)
        recorded = run("events", args.seconds, out / "bag")
        rows[1][2] = floors["events"]
        rows.append(["events+rec", recorded, floors["events"]])
    finally:
        rclpy.try_shutdown()
    load1 = os.getloadavg()

    print(f"full lockstep graph, {args.seconds:g} s chapter-5 move (default controller), 1 kHz")
    print(
        f"{'executor':11s} {'graph x RT':>10s} {'floor x RT':>11s} {'graph/floor':>12s} "
        f"{'max err [deg]':>14s} {'m_hat [kg]':>11s}"
    )
    for name, r, floor_rtf in rows:
        print(
            f"{name:11s} {r['rtf']:10.2f} {floor_rtf:11.2f} {r['rtf'] / floor_rtf:12.2f} "
            f"{math.degrees(r['err']):14.4f} {r['m_hat']:11.4f}"
        )
    plain = [r for _name, r, _f in rows[:2]]
    print(f"events / single speed-up: {plain[1]['rtf'] / plain[0]['rtf']:.2f}x")
    print(
        f"recorder: {recorded['written']:.0f} messages written "
        f"({recorded['written'] / (args.seconds / recorded['rtf']):.0f} msg/s wall); "
        f"recording costs {100 * (plain[1]['rtf'] / recorded['rtf'] - 1):.0f} % wall"
    )
    if multi is not None:
        timing = multi["timing"]
        planned = ", ".join(f"t={t:.3f} s" for t in multi["planned_at"]) or "none (no move!)"
        print(
            f"multi-process lockstep ({MULTI_NS}): {bringup.PLANT}, {bringup.PLANNER}, "
            f"{bringup.TRACKING}, {bringup.BALANCING}; goal {GOAL_DEG:g} deg in "
            f"{GOAL_SECONDS:g} s planned from {planned}"
        )
        print(
            f"  {multi['plant']:.3f} s plant time in {multi['wall']:.3f} s wall (start of "
            f"lockstep to duration reached) = {multi['rtf']:.2f}x real time; resends "
            f"{timing.get('resends', '?')}; exit codes {multi['codes']}"
        )
        floor = multi["floor"]
        print(
            f"  floor (3-process lockstep ping-pong, {floor['ticks']} ticks, resends "
            f"{floor['resends']}): {multi['floor_rtf']:.2f}x real time; graph/floor "
            f"{multi['rtf'] / multi['floor_rtf']:.2f}"
        )
    elif multi_error:
        print(f"multi-process lockstep FAILED: {multi_error}")
    print(f"load after {load1[0]:.2f} {load1[1]:.2f}")
    fastest = max(r["rtf"] for r in plain)
    rec_ratio = recorded["rtf"] / floors["events"]
    print("targets (against the floors of this run):")
    print(
        f"  fastest graph, no recorder     {fastest:6.2f}x real time   "
        f"target >= {TARGET_FASTEST:g}x: {verdict(fastest >= TARGET_FASTEST)}"
    )
    print(
        f"  graph + recorder (events)      {recorded['rtf']:6.2f}x real time   "
        f"target >= {TARGET_RECORDED:g}x: {verdict(recorded['rtf'] >= TARGET_RECORDED)}"
    )
    print(
        f"  graph + recorder / floor       {rec_ratio:6.2f}x the floor   "
        f"target >= {TARGET_RECORDED_FLOOR:g}x floor: "
        f"{verdict(rec_ratio >= TARGET_RECORDED_FLOOR)}"
    )
    if args.multi_seconds > 0:
        got = f"{multi['rtf']:6.2f}x real time  " if multi else "  failed           "
        ok = multi is not None and multi["rtf"] >= TARGET_MULTI
        print(f"  multi-process lockstep         {got} target >= {TARGET_MULTI:g}x: {verdict(ok)}")
    return 1 if multi_error else 0


if __name__ == "__main__":
    raise SystemExit(main())
