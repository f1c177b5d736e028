"""Real-time benchmark: the graph as a user starts it, at 1 ms (or 2 ms), against its targets.

    python bench/bench_realtime.py [--seconds 60] [--period 0.001] [--stack]
                                   [--floor-seconds 10] [--writer auto] [--out DIR]
                                   [--domain-id 77] [--rt-priority N]
                                   [--priority-threads executor|middleware|layered|process]
                                   [--no-lock-memory] [--pin] [--chrt N]

Starts ``mm_plant``, ``mm_planner``, both controllers and ``mm_recorder`` as separate
processes with the shipped parameter files, as ``mm_arm up --realtime --record`` does
(``mode:=realtime``, ``wait_for_peers``, the controllers' ``max_feedback_age``), with
``control_period`` = ``--period`` on the plant and both controllers (``--stack``: the same
nodes in one ``mm_stack`` process, node-specific ``-p node:param:=value``). It waits for the
graph (``mm_control.runs.bringup.wait_until_connected``), runs ``--seconds`` of wall time with
three 1.5 s moves (goals on ``goal``) and a place and a pick (the plant's ``payload_mass``
through its parameter service: 2 -> 0.5 -> 1.5 kg), stops the processes (plant first,
recorder last) and prints, from the bag and /proc:

* answered periods: the plant integrates period k -> k+1 at wall time (k+1) T (sample 0 at
  0) with the newest command received by then; the period is *answered* if that command
  answers sample k-1 or newer (one period later than lockstep, which always applies the
  answer to sample k). Each controller's ``~/state`` has stamp = the sample it answered and
  goes out right after its command; the recorder's log time (the DDS reception time, system
  clock) stands in for the command's arrival at the plant, so for each period the newest
  sample answered by (k+1) T is known, per controller; a period is answered when both are.
  (The recorder's reception is an approximation: the plant's own callback may run later.
  The plant's ``plant/diagnostics`` timing counters, late_*_commands = ticks whose newest
  command is older than 1.5 periods, are printed next to it.)
* the sample-to-command latency in periods (state log time - sample stamp) p50/p99/max;
* CPU per period of each process: utime + stime from /proc/<pid>/stat between the plant's
  start and the stop (with its children's: ``mm_stack``'s bag writer process), divided by the
  periods in between;
* watchdog trips (the plant's last timing status), supervisor trips (``~/safety``), and the
  max tracking error of each move (``mm_control.analysis.analyze``);
* PASS / MISS against the targets: >= 99.9 % periods with a fresh command by the plant's own
  count (and, as a second reading, answered by the bag's reception times), no watchdog trip,
  no supervisor trip, every move within 0.5 deg.

* the plant's own per-window timing from ``plant/diagnostics`` (``timing_window``: the fresh
  command fraction per motor over every integrated period, and after the first second; the
  command latency p50 / p99 / max in periods; integrated against published periods). This is
  what the plant saw; the answered periods above rest on the recorder's reception times, which
  a recorder that falls behind (under ``--chrt`` it runs at the loop's priority and its log
  times lagged by up to 0.3 s) makes look worse than they were.

``--rt-priority N`` gives the plant and both controllers (and the floor's three processes)
``thread_priority`` N with ``--priority-threads`` (default executor) and ``lock_memory``
(``--no-lock-memory``: not); ``--pin``: the plant on core 1, both controllers on core 0 (the
floor's pinger on 1, its echoes on 0); ``--chrt N``: all five processes under ``chrt -f N``
(every thread, the planner and the recorder too; the floor at N on every thread).

Next to it, measured in the same run before the graph: the rclpy floor, a 3-process
ping-pong at the same period (a pinger stamps sample k on a wall-clock timer, two echo
processes answer it, the same answered-period and latency measures on the pinger's receive
time, and their CPU per period), so the figures can be read against the machine's load. Not
a timed test: the machine is shared; the 1-minute load average is printed before and after.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from mm_control.runs import bringup
from mm_control.runs.scenario_file import config_dir

MOVE_SECONDS = 1.5
MOVES = ((0.10, 100.0), (0.40, 40.0), (0.70, 90.0))  # (fraction of --seconds, target deg)
PAYLOADS = ((0.25, 0.5), (0.55, 1.5))  # (fraction of --seconds, kg): a place, then a pick
TARGET_ANSWERED = 0.999
TARGET_MOVE_DEG = 0.5
CLK_TCK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int, children: bool = True) -> float:
    """utime + stime of a process [s] (0 if it is gone), with its live children's: a recorder
    that shares its process with the graph has a bag writer process of its own."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        kids = [
            int(kid)
            for task in Path(f"/proc/{pid}/task").iterdir()
            for kid in (task / "children").read_text().split()
        ]
    except OSError:
        return 0.0
    own = (int(fields[11]) + int(fields[12])) / CLK_TCK
    return own + sum(cpu_seconds(kid) for kid in kids) if children else own


def answered(s: np.ndarray, arrival: np.ndarray, last: int) -> np.ndarray:
    """For periods k = 1 .. last-1: whether the newest answer that arrived by k + 1 (arrival
    in periods since sample 0) answers sample k - 1 or newer (``s``: the samples answered)."""
    order = np.argsort(arrival, kind="stable")
    newest = np.maximum.accumulate(s[order]) if len(s) else np.zeros(0, np.int64)
    k = np.arange(1, max(last, 1))
    idx = np.searchsorted(arrival[order], k + 1, side="right") - 1
    got = np.where(idx >= 0, newest[np.clip(idx, 0, None)] if len(s) else -1, -1)
    return got >= k - 1


def percentiles(latency: np.ndarray) -> str:
    if not len(latency):
        return "n/a"
    p50, p99 = np.percentile(latency, [50, 99])
    return f"{p50:.2f} / {p99:.2f} / {latency.max():.2f}"


# --- the floor: a 3-process ping-pong ------------------------------------------------------
def floor_role(role: str, period: float, seconds: float, peers: list[int], rt: Any = None) -> int:
    """One process of the floor: ``echo_a`` / ``echo_b`` answer ``floor/ping`` on their own
    ``floor/pong_*`` until SIGINT; ``pinger`` stamps sample k at k T on a wall-clock timer
    (only the newest after a late tick), measures ``seconds`` once both echoes answered, and
    prints the result as one JSON line."""
    import rclpy
    from std_msgs.msg import Header

    from mm_msgs_py.messages import ns_to_stamp, stamp_to_ns
    from mm_msgs_py.node_runtime import cheapest_executor
    from mm_msgs_py.qos import STREAM_QOS

    rclpy.init()
    node = rclpy.create_node(f"floor_{role}")
    executor = cheapest_executor()
    executor.add_node(node)
    if rt is not None and rt.active:  # as run_nodes does: before the first spin
        from mm_msgs_py.realtime_settings import report

        report(rt, node.get_logger())
    period_ns = round(period * 1e9)
    if role != "pinger":
        pub = node.create_publisher(Header, f"floor/pong_{role[-1]}", STREAM_QOS)
        node.create_subscription(Header, "floor/ping", pub.publish, STREAM_QOS)
        try:
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        except (KeyboardInterrupt, Exception):
            pass
        rclpy.try_shutdown()
        return 0
    ping = node.create_publisher(Header, "floor/ping", STREAM_QOS)
    answers: dict[str, list[tuple[int, float]]] = {"a": [], "b": []}
    state = {"t0": 0.0, "k": -1}

    def on_pong(name: str, msg: Any) -> None:
        k = stamp_to_ns(msg.stamp) // period_ns
        answers[name].append((k, (time.monotonic() - state["t0"]) / period))

    pongs = [
        node.create_subscription(
            Header, f"floor/pong_{n}", lambda m, n=n: on_pong(n, m), STREAM_QOS
        )
        for n in answers
    ]
    msg = Header()

    def tick() -> None:
        k = math.floor((time.monotonic() - state["t0"]) / period)
        if k > state["k"]:
            state["k"] = k
            ns_to_stamp(k * period_ns, msg.stamp)
            ping.publish(msg)

    deadline = time.monotonic() + 60.0
    while ping.get_subscription_count() < 2 or any(s.get_publisher_count() < 1 for s in pongs):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("floor: the echoes did not match in 60 s")
    state["t0"] = time.monotonic()
    node.create_timer(period, tick)
    while not all(answers.values()):  # both echoes have matched the pinger's writer
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("floor: an echo did not answer in 60 s")
    k0 = state["k"] + 1
    peers = [os.getpid(), *peers]
    cpu0 = [cpu_seconds(p) for p in peers]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    cpu1 = [cpu_seconds(p) for p in peers]
    last = state["k"]
    ok = np.ones(max(last - k0 - 1, 0), bool)
    latency = []
    for rows in answers.values():
        arr = np.array([r for r in rows if r[0] >= k0], float).reshape(-1, 2)
        s = arr[:, 0].astype(np.int64) - k0
        ok &= answered(s, arr[:, 1] - k0, last - k0)
        latency.append(arr[:, 1] - arr[:, 0])
    lat = np.concatenate(latency)
    out = {
        "periods": len(ok),
        "answered": float(ok.mean()) if len(ok) else 0.0,
        "latency": percentiles(lat),
        "cpu_us": [(b - a) / max(len(ok), 1) * 1e6 for a, b in zip(cpu0, cpu1, strict=True)],
    }
    print(json.dumps(out), flush=True)
    rclpy.try_shutdown()
    return 0


def run_floor(period: float, seconds: float, out: Path, rt: list[str] = ()) -> dict[str, Any]:
    """Start the two echoes and the pinger (own sessions, logs in OUT), return its result;
    ``rt``: the real-time options the graph's loop nodes get (--rt-priority ...)."""
    me = [sys.executable, str(Path(__file__).resolve()), "--period", str(period), *rt]
    echoes = [bringup.spawn(f"floor_{n}", [*me, "--role", f"echo_{n}"], out) for n in ("a", "b")]
    pids = ",".join(str(p.proc.pid) for p in echoes)
    pinger = bringup.spawn(
        "floor_pinger", [*me, "--role", "pinger", "--seconds", str(seconds), "--peers", pids], out
    )
    try:
        pinger.proc.wait(timeout=seconds + 120)
    finally:
        bringup.stop_in_order([pinger, *echoes], say=lambda _text: None)
    lines = pinger.log_path.read_text().strip().splitlines()
    try:
        result = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        raise RuntimeError(f"the floor's pinger failed:\n{pinger.tail()}") from None
    result["cpu_us"] = dict(zip(("pinger", "echo a", "echo b"), result["cpu_us"], strict=True))
    return result


# --- the graph -----------------------------------------------------------------------------
def stack_command(
    period: float, bag: Path, writer: str = "auto", rt: dict[str, Any] | None = None
) -> list[str]:
    """``mm_stack`` (one process, every node) with the same parameters; SystemExit if it is
    not there yet."""
    if importlib.util.find_spec("mm_control.runs.stack") is None:
        raise SystemExit(
            "bench_realtime --stack: mm_control.runs.stack (the mm_stack executable) is not in "
            "this checkout yet; run without --stack"
        )
    script = shutil.which("mm_stack", path=str(Path(sys.executable).parent))
    # (the console script, or what it runs where the entry point is not installed yet)
    head = (
        [script]
        if script
        else [
            sys.executable,
            "-c",
            "import sys; from mm_control.cli import stack_main; sys.exit(stack_main())",
        ]
    )
    cfg = config_dir()
    args = [*head, "--record", str(bag), "--no-rt", "--ros-args"]
    args += [
        "--params-file",
        str(cfg / "plant.yaml"),
        "--params-file",
        str(cfg / "controllers.yaml"),
    ]
    params = {
        "mm_plant": {
            "mode": "realtime",
            "wait_for_peers": True,
            "control_period": period,
            "min_feedback_subscribers": 4,
        },
        **{
            c: {"control_period": period, "max_feedback_age": 0.02, "state_decimation": 1}
            for c in (bringup.TRACKING, bringup.BALANCING)
        },
        bringup.RECORDER: {"writer": writer},
    }
    for node in (bringup.PLANT, bringup.TRACKING, bringup.BALANCING):
        params[node].update(rt or {})
    for node, values in params.items():
        args += [
            a for k, v in values.items() for a in ("-p", f"{node}:{k}:={bringup.yaml_scalar(v)}")
        ]
    return args


def start_graph(
    period: float,
    bag: Path,
    out: Path,
    stack: bool,
    writer: str = "auto",
    rt: dict[str, Any] | None = None,
    chrt: int = 0,
) -> list[bringup.NodeProcess]:
    """``rt``: the real-time parameters of the plant and both controllers (thread_priority,
    priority_threads, lock_memory, cpu_affinity per node: {node: [cores]}); ``chrt``: every
    process (recorder and planner too) started under ``chrt -f CHRT`` (0: not)."""
    prefix = ["chrt", "-f", str(chrt)] if chrt else []
    rt = dict(rt or {})
    cores = rt.pop("cpu_affinity", {})
    if stack:
        return [bringup.spawn("mm_stack", stack_command(period, bag, writer, rt), out)]
    procs = []
    for name in (
        bringup.RECORDER,
        bringup.PLANNER,
        bringup.TRACKING,
        bringup.BALANCING,
        bringup.PLANT,
    ):
        extra = {"control_period": period} if name in bringup.SHIPPED else {}
        if name in (bringup.TRACKING, bringup.BALANCING):
            extra["state_decimation"] = 1  # every answer's state: the late measure needs them
        if name == bringup.RECORDER:
            extra["writer"] = writer
        if name in (bringup.PLANT, bringup.TRACKING, bringup.BALANCING):
            extra.update(rt)
            if name in cores:
                extra["cpu_affinity"] = cores[name]
        ros = bringup.node_args(name, realtime=True, record=bag, extra=extra)
        command = [*prefix, sys.executable, "-m", bringup.MODULES[name], *ros]
        procs.append(bringup.spawn(name, command, out))
    return procs


def goal_channel(node: Any) -> tuple[Any, list[int]]:
    """A ``goal`` publisher on ``node`` and the list a ``trajectory`` subscription appends
    to, one entry per plan (a driver sends a goal, then waits for its plan)."""
    from trajectory_msgs.msg import JointTrajectory

    from mm_msgs_py import topics
    from mm_msgs_py.qos import qos_for

    goals = node.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))
    plans: list[int] = []
    node.create_subscription(
        JointTrajectory, topics.TRAJECTORY, lambda _m: plans.append(1), qos_for(topics.TRAJECTORY)
    )
    return goals, plans


def drive(procs: list[bringup.NodeProcess], seconds: float, period: float) -> dict[str, Any]:
    """Wait for the graph, run the moves and payload changes; CPU per period of each process."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.signals import SignalHandlerOptions

    from mm_control.runs.realtime import _wait_until_heard
    from mm_msgs_py.messages import GoalPoint, goal_msg

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("mm_bench_driver")
        goals, plans = goal_channel(node)
        windows = timing_windows(node)
        took = bringup.wait_until_connected(node, procs, record=True, timeout=90.0)
        clients = {n: AsyncParameterClient(node, n) for n in (bringup.PLANNER, bringup.PLANT)}
        deadline = time.monotonic() + 30.0

        def check() -> None:
            if time.monotonic() > deadline or any(p.proc.poll() is not None for p in procs):
                raise RuntimeError("the planner or the plant did not answer (see the logs)")

        # (they answer a call once they have matched this node's writers: the goals get there)
        _wait_until_heard(
            node,
            {
                n: (c.services_are_ready, lambda c=c: c.list_parameters([], 1))
                for n, c in clients.items()
            },
            check,
        )
        events = sorted(
            [(f * seconds, "goal", deg) for f, deg in MOVES]
            + [(f * seconds, "payload", kg) for f, kg in PAYLOADS]
        )
        # (one executor for the run: rclpy.spin_once(node) builds the global one's wait set
        # anew at each call, a few % of a core at 50 calls a second)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        t0 = time.monotonic()
        cpu0 = {p.name: cpu_seconds(p.proc.pid) for p in procs}
        cpu0["bench driver"] = cpu_seconds(os.getpid(), children=False)
        failures: list[str] = []
        for at, kind, value in [*events, (seconds, "end", 0.0)]:
            while time.monotonic() - t0 < at:
                executor.spin_once(timeout_sec=0.05)
                dead = [p for p in procs if p.proc.poll() is not None]
                if dead:
                    raise RuntimeError(f"{dead[0].name} exited early:\n{dead[0].tail()}")
            if kind == "goal":
                goals.publish(goal_msg([GoalPoint(math.radians(value), MOVE_SECONDS)]))
            elif kind == "payload":
                future = clients[bringup.PLANT].set_parameters(
                    [Parameter("payload_mass", value=value)]
                )
                executor.spin_until_future_complete(future, timeout_sec=5.0)
                if not future.done() or not future.result().results[0].successful:
                    failures.append(f"payload_mass {value} kg not set")
        wall = time.monotonic() - t0
        cpu = {p.name: cpu_seconds(p.proc.pid) for p in procs}
        cpu["bench driver"] = cpu_seconds(os.getpid(), children=False)
        periods = wall / period
        executor.remove_node(node)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return {
        "startup": took,
        "wall": wall,
        "cpu_us": {n: (cpu[n] - cpu0[n]) / periods * 1e6 for n in cpu},
        "plans": len(plans),
        "failures": failures,
        "windows": [w for w in windows if w["at"] >= t0],
    }


def timing_windows(node: Any) -> list[dict[str, Any]]:
    """The plant's timing status of each ``plant/diagnostics`` message (``at``: monotonic
    arrival), as the list a subscription on ``node`` appends to."""
    from diagnostic_msgs.msg import DiagnosticArray

    from mm_msgs_py import topics
    from mm_msgs_py.qos import qos_for

    windows: list[dict[str, Any]] = []

    def on_diagnostics(msg: Any) -> None:
        for st in msg.status:
            if st.name == topics.TIMING_STATUS:
                values: dict[str, Any] = {"at": time.monotonic()}
                for kv in st.values:
                    try:
                        values[kv.key] = float(kv.value)
                    except ValueError:
                        values[kv.key] = kv.value
                windows.append(values)

    node.create_subscription(
        DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos_for(topics.DIAGNOSTICS)
    )
    return windows


def fresh_share(windows: list[dict[str, Any]], motor: str) -> float:
    """The share of every integrated period of the run whose ``motor`` command was fresh (the
    plant's own count, its windows weighted by their periods); NaN without windows."""
    rows = [w for w in windows if w.get("window_ticks", 0) > 0]
    total = sum(w["window_integrated_periods"] for w in rows)
    if not total:
        return math.nan
    fresh = sum(w[f"window_fresh_{motor}_fraction"] * w["window_integrated_periods"] for w in rows)
    return fresh / total


def window_summary(windows: list[dict[str, Any]]) -> list[str]:
    """Lines of the plant's own per-window timing (``mm_sim.node.timing_window``) over the run."""
    rows = [w for w in windows if w.get("window_ticks", 0) > 0]
    if not rows:
        return ["  plant windows: none received"]
    ticks = sum(w["window_ticks"] for w in rows)
    integrated = sum(w["window_integrated_periods"] for w in rows)
    published = sum(w["window_published_samples"] for w in rows)
    lines = [
        f"  plant, {len(rows)} windows of 0.1 s: ticks {ticks:.0f}, integrated periods "
        f"{integrated:.0f}, published samples {published:.0f} (never seen by the controllers "
        f"{integrated - published:.0f})"
    ]
    later = rows[10:]  # (after the first second: the start-up's first samples left out)
    for motor in ("micro", "macro"):
        fresh = [w[f"window_fresh_{motor}_fraction"] for w in rows]
        weighted = fresh_share(rows, motor)
        steady = fresh_share(later, motor) if later else 0.0
        p50 = [w[f"window_{motor}_latency_p50_periods"] for w in rows]
        p99 = [w[f"window_{motor}_latency_p99_periods"] for w in rows]
        top = [w[f"window_{motor}_latency_max_periods"] for w in rows]
        lines.append(
            f"    {motor}: fresh command {100 * weighted:.3f} % of periods (after the first "
            f"second {100 * steady:.3f} %; worst window "
            f"{100 * min(fresh):.1f} %); latency p50 {float(np.nanmedian(p50)):.2f}, p99 "
            f"{float(np.nanmedian(p99)):.2f} (worst window {float(np.nanmax(p99)):.2f}), "
            f"max {float(np.nanmax(top)):.2f} periods"
        )
    return lines


def analyse(bag: Path, period: float) -> dict[str, Any]:
    """The answered periods, latency, diagnostics, trips and moves, from the bag."""
    from mm_control.analysis import analyze, load_run
    from mm_msgs_py import topics

    run = load_run(bag)
    last = round(float(run.truth.ns[-1]) * 1e-9 / period)
    ok = np.ones(max(last - 1, 0), bool)
    sent = np.round(run.feedback.ns * 1e-9 / period).astype(np.int64)  # the samples published
    per: dict[str, Any] = {}
    for name, series in (("tracking", run.tracking_state), ("balancing", run.balancing_state)):
        s = np.round(series.ns * 1e-9 / period).astype(np.int64)
        arrival = series.log_ns * 1e-9 / period
        got = answered(s, arrival, last)
        ok &= got
        per[name] = (
            float(got.mean()) if len(got) else 0.0,
            percentiles(arrival - s),
            len(np.setdiff1d(sent, s)),
        )
    report = analyze(run)
    timing = run.diagnostics.last.get(topics.TIMING_STATUS, {})
    return {
        "periods": len(ok),
        "answered": float(ok.mean()) if len(ok) else 0.0,
        "per": per,
        "timing": timing,
        "trips": [f"{r.node}: {r.reason}" for r in run.safety if r.event == "trip"],
        "moves": [m.max_abs_error_deg for m in report.moves],
    }


def verdict(ok: bool, what: str, got: str) -> str:
    return f"  {'PASS' if ok else 'MISS'}  {what:34s} {got}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="run length [s wall]")
    ap.add_argument("--period", type=float, default=0.001, help="control period [s]")
    ap.add_argument("--stack", action="store_true", help="one mm_stack process instead of five")
    ap.add_argument("--floor-seconds", type=float, default=10.0, help="0 = no floor")
    ap.add_argument(
        "--writer",
        choices=("auto", "own_process", "this_process"),
        default="auto",
        help="the recorder's writer parameter (who writes the bag)",
    )
    ap.add_argument("--out", type=Path, help="bag and logs (default: a new temp dir)")
    ap.add_argument("--domain-id", type=int, default=77, help="ROS_DOMAIN_ID")
    ap.add_argument(
        "--rt-priority",
        type=int,
        default=0,
        metavar="N",
        help="SCHED_FIFO priority of the plant's and controllers' loops (and the floor's); 0: off",
    )
    ap.add_argument(
        "--priority-threads",
        choices=("executor", "middleware", "layered", "process"),
        default="executor",
        help="which threads get it (mm_msgs_py.realtime_settings)",
    )
    ap.add_argument("--no-lock-memory", action="store_true", help="--rt-priority without mlockall")
    ap.add_argument(
        "--pin",
        action="store_true",
        help="plant on core 1, both controllers on core 0 (the floor: pinger 1, echoes 0)",
    )
    ap.add_argument(
        "--chrt",
        type=int,
        default=0,
        metavar="N",
        help="start all five processes (planner, recorder too) under chrt -f N, every thread "
        "(the floor: --rt-priority N, process threads)",
    )
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--peers", default="", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.chrt:
        args.rt_priority, args.priority_threads, args.no_lock_memory = args.chrt, "process", True
    rt_settings = None
    if args.rt_priority or args.pin:
        from mm_msgs_py.realtime_settings import RealtimeSettings

        rt_settings = RealtimeSettings(
            args.rt_priority,
            ((1,) if args.role == "pinger" else (0,)) if args.pin else (),
            bool(args.rt_priority) and not args.no_lock_memory,
            args.priority_threads,
        )
    if args.role:
        return floor_role(
            args.role,
            args.period,
            args.seconds,
            [int(p) for p in args.peers.split(",") if p],
            rt_settings,
        )
    rt_args = ["--rt-priority", str(args.rt_priority), "--priority-threads", args.priority_threads]
    rt_args += ["--no-lock-memory"] * args.no_lock_memory + ["--pin"] * args.pin
    rt: dict[str, Any] = {}
    if rt_settings is not None and not args.chrt:
        rt = {
            "thread_priority": rt_settings.thread_priority,
            "priority_threads": rt_settings.priority_threads,
            "lock_memory": rt_settings.lock_memory,
        }
        if args.pin:
            rt["cpu_affinity"] = {
                bringup.PLANT: [1],
                bringup.TRACKING: [0],
                bringup.BALANCING: [0],
            }
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    out = (args.out or Path(tempfile.mkdtemp(prefix="mm_bench_rt_"))).resolve()
    out.mkdir(parents=True, exist_ok=True)
    bag = out / f"bag_{args.period * 1e3:g}ms{'_stack' if args.stack else ''}"
    if bag.exists():
        print(f"{bag} exists: give a new --out", file=sys.stderr)
        return 2
    load0 = os.getloadavg()
    what = "1 mm_stack process" if args.stack else "5 processes"
    what += f", recorder writer {args.writer}"
    what += (
        f", chrt -f {args.chrt} (all five, every thread)"
        if args.chrt
        else f", SCHED_FIFO {args.rt_priority} ({args.priority_threads})"
        if args.rt_priority
        else ", no priorities"
    ) + (", pinned" if args.pin else "")
    print(
        f"bench_realtime: T = {args.period * 1e3:g} ms, {args.seconds:g} s, {what}, "
        f"ROS_DOMAIN_ID {args.domain_id}, out {out}; load {load0[0]:.2f} {load0[1]:.2f}",
        flush=True,
    )
    floor = (
        run_floor(args.period, args.floor_seconds, out, rt_args)
        if args.floor_seconds > 0
        else None
    )
    procs = start_graph(args.period, bag, out, args.stack, args.writer, rt, args.chrt)
    interrupted = False
    try:
        drove = drive(procs, args.seconds, args.period)
    except KeyboardInterrupt:
        interrupted, drove = True, None
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # (let the nodes stop in order)
        codes = bringup.stop_in_order(procs, say=lambda _text: None)
    load1 = os.getloadavg()
    if interrupted or drove is None:
        return 1
    res = analyse(bag, args.period)
    timing, n = res["timing"], max(res["periods"], 1)
    print(
        f"graph up in {drove['startup']:.1f} s, ran {drove['wall']:.1f} s "
        f"({res['periods']} periods), plans {drove['plans']}; load after {load1[0]:.2f}; "
        f"exit codes {codes}"
    )
    if floor:
        print(
            f"rclpy floor (3-process ping-pong, {args.floor_seconds:g} s, {floor['periods']} "
            f"periods): answered {100 * floor['answered']:.3f} %, latency p50/p99/max "
            f"{floor['latency']} periods, CPU/period "
            + ", ".join(f"{k} {v:.0f} us" for k, v in floor["cpu_us"].items())
        )
    for name, (frac, lat, missing) in res["per"].items():
        print(
            f"  {name:10s} answered {100 * frac:8.3f} %  latency p50/p99/max {lat} periods; "
            f"published samples never answered {missing}"
        )
    late = [int(timing.get(f"late_{m}_commands", 0) or 0) for m in ("micro", "macro")]
    print(
        f"  plant: late micro/macro ticks {late[0]} / {late[1]} "
        f"({100 * late[0] / n:.2f} / {100 * late[1] / n:.2f} %), overruns "
        f"{timing.get('overruns', '?')}, watchdog trips {timing.get('watchdog_trips', '?')}"
    )
    for line in window_summary(drove["windows"]):
        print(line)
    print(
        "  CPU per period: "
        + ", ".join(
            f"{k} {v:.0f} us ({v / (args.period * 1e6) * 100:.0f} % of a core)"
            for k, v in drove["cpu_us"].items()
        )
    )
    print("  moves max |e| [deg]: " + ", ".join(f"{e:.3f}" for e in res["moves"]))
    for line in res["trips"] + drove["failures"]:
        print(f"  ! {line}")
    watchdog = int(timing.get("watchdog_trips", 1) or 0)
    moves = res["moves"]
    fresh = [fresh_share(drove["windows"], motor) for motor in ("micro", "macro")]
    print(
        verdict(
            min(fresh) >= TARGET_ANSWERED,
            ">= 99.9 % fresh (plant's count)",
            " / ".join(f"{100 * f:.3f} %" for f in fresh) + " (micro / macro)",
        )
    )
    print(
        verdict(
            res["answered"] >= TARGET_ANSWERED,
            ">= 99.9 % answered (bag's times)",
            f"{100 * res['answered']:.3f} % (the recorder's reception times: a lagging "
            "recorder reads low)",
        )
    )
    print(verdict(watchdog == 0, "no watchdog trip", str(watchdog)))
    print(verdict(not res["trips"], "no supervisor trip", str(len(res["trips"]))))
    print(
        verdict(
            len(moves) == len(MOVES) and max(moves) <= TARGET_MOVE_DEG,
            "3 moves within 0.5 deg",
            f"max {max(moves, default=math.nan):.3f} deg",
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
