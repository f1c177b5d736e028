"""The graph as ``mm_arm up --realtime`` starts it (its real-time defaults), checked from outside.

    python bench/bench_up.py [--joints 1] [--period 0.001] [--seconds 30] [--hog]
                             [--no-rt] [--domain-id 79] [--out DIR]

Starts ``--joints`` graphs, each one ``mm_arm up --realtime --ns jointI`` (five processes:
the plant, the planner, both controllers; ``control_period`` = ``--period`` through a params
file; ``--no-rt``: ``mm_arm up --no-rt``), waits until each says it runs, sends each a goal
(90 -> 120 deg in 1.5 s) and listens ``--seconds`` to each plant's ``plant/diagnostics``; prints
each plant's per-window timing (``mm_sim.node.timing_window``: fresh-command fraction per motor,
command latency, integrated against published periods) and its watchdog trips, then stops
them (SIGINT to each ``mm_arm up``). ``--hog``: a busy-looping Python process beside them (the
"with a CPU hog" target). ``--one-by-one``: each graph's four nodes started as a user does
with ``ros2 run``, one console script each (``mm_plant``, ``mm_planner``, both controllers),
the shipped parameter files and a params file ``rt.yaml`` that sets ``mm_arm up --realtime``'s
real-time parameters (``one_by_one_rt``) on every node, the plant last with
``-p mode:=realtime -p wait_for_peers:=true`` (as docs/ros_usage.md starts them). The
1-minute load average is printed before and after; every plant's windows are written to
``OUT/<ns>_windows.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_realtime import timing_windows, window_summary

STARTUP = 120.0  # s for every graph to say it runs
# --one-by-one: what a user's params file sets on every node (docs/ros_usage.md)
# the order of docs/ros_usage.md: the plant last
NODES = ("mm_planner", "mm_tracking_controller", "mm_balancing_controller", "mm_plant")


def one_by_one_rt() -> dict[str, object]:
    """What a user's params file sets on every node: ``mm_arm up --realtime``'s settings."""
    from mm_control.runs.realtime import (
        REALTIME_STREAM_DEPTH,
        REALTIME_THREAD_PRIORITY,
        realtime_parameters,
    )

    return {**realtime_parameters(REALTIME_THREAD_PRIORITY), "stream_depth": REALTIME_STREAM_DEPTH}


def start_one_by_one(ns: str, params: Path, out: Path) -> list[tuple[str, subprocess.Popen, Path]]:
    """The four nodes of one graph as four console-script processes (as ``ros2 run``)."""
    from mm_control.runs import bringup
    from mm_control.runs.scenario_file import config_dir

    rt = out / "rt.yaml"
    rt.write_text(
        "/**:\n  ros__parameters:\n"
        + "".join(f"    {k}: {bringup.yaml_scalar(v)}\n" for k, v in one_by_one_rt().items())
    )
    (out / ns).mkdir(parents=True, exist_ok=True)
    procs = []
    bin_dir = Path(sys.executable).parent
    for node in NODES:
        command = [str(bin_dir / node), "--ros-args", "-r", f"__ns:=/{ns}"]
        if node in bringup.SHIPPED:
            command += ["--params-file", str(config_dir() / bringup.SHIPPED[node])]
        command += ["--params-file", str(rt), "--params-file", str(params)]
        if node == "mm_plant":  # (sample 0 held until the three are there, as mm_arm up does)
            command += ["-p", "mode:=realtime", "-p", "wait_for_peers:=true"]
            command += ["-p", "min_feedback_subscribers:=3"]
        log = out / ns / f"{node}.log"
        with open(log, "w") as f:
            proc = subprocess.Popen(command, stdout=f, stderr=subprocess.STDOUT)
        procs.append((node, proc, log))
    return procs


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joints", type=int, default=1, help="graphs, each in its namespace")
    ap.add_argument("--period", type=float, default=0.001, help="control period [s]")
    ap.add_argument("--seconds", type=float, default=30.0, help="listened [s wall]")
    ap.add_argument("--hog", action="store_true", help="a busy Python process beside them")
    ap.add_argument("--no-rt", action="store_true", help="mm_arm up --realtime --no-rt")
    ap.add_argument(
        "--one-by-one", action="store_true", help="each node its own console script (ros2 run)"
    )
    ap.add_argument(
        "--params-file", type=Path, action="append", default=[], help="passed to mm_arm up"
    )
    ap.add_argument("--listen-after", type=float, default=0.0, help="wait [s] before listening")
    ap.add_argument("--domain-id", type=int, default=79)
    ap.add_argument("--out", type=Path, help="logs (default: a new temp dir)")
    args = ap.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    out = (args.out or Path(tempfile.mkdtemp(prefix="mm_bench_up_"))).resolve()
    out.mkdir(parents=True, exist_ok=True)
    params = out / "period.yaml"
    params.write_text(f"/**:\n  ros__parameters:\n    control_period: {args.period}\n")
    load0 = os.getloadavg()
    print(
        f"bench_up: {args.joints} x mm_arm up --realtime{' --no-rt' if args.no_rt else ''}, "
        f"T = {args.period * 1e3:g} ms, {args.seconds:g} s{', CPU hog' if args.hog else ''}; "
        f"load {load0[0]:.2f} {load0[1]:.2f}; logs {out}",
        flush=True,
    )
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"]) if args.hog else None
    ups: list[tuple[str, subprocess.Popen, Path]] = []
    try:
        for i in range(args.joints):
            ns = f"joint{i + 4}"
            if args.one_by_one:
                for node, proc, log in start_one_by_one(ns, params, out):
                    ups.append((f"{ns}/{node}", proc, log))
                continue
            log = out / f"{ns}.out"
            command = [sys.executable, "-m", "mm_control.cli", "up", "--realtime", "--ns", ns]
            command += ["--params-file", str(params), "--log-dir", str(out / ns)]
            command += ["--no-rt"] * args.no_rt
            for extra in args.params_file:
                command += ["--params-file", str(extra.resolve())]
            with open(log, "w") as f:
                proc = subprocess.Popen(command, stdout=f, stderr=subprocess.STDOUT)
            ups.append((ns, proc, log))
        # (mm_arm up says Ctrl-C once its graph runs; a plant alone says "starting realtime")
        ready = "starting realtime" if args.one_by_one else "Ctrl-C"
        plants = [(n, p, log) for n, p, log in ups if not args.one_by_one or "mm_plant" in n]
        deadline = time.monotonic() + STARTUP
        while not all(ready in log.read_text() for _, _, log in plants):
            if time.monotonic() > deadline or any(p.poll() is not None for _, p, _ in ups):
                for ns, _, log in ups:
                    print(f"{ns}:\n{log.read_text()[-2000:]}")
                raise SystemExit("bench_up: a graph did not come up")
            time.sleep(0.5)
        time.sleep(args.listen_after)
        results = listen(sorted({ns.split("/")[0] for ns, _, _ in ups}), args.seconds)
    finally:
        for _, p, _ in ups:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        codes = [p.wait(timeout=60) for _, p, _ in ups]
        if hog is not None:
            hog.kill()
            hog.wait()
    load1 = os.getloadavg()
    print(f"load after {load1[0]:.2f}; exit codes {codes}")
    for ns, windows in results.items():
        last = windows[-1] if windows else {}
        print(
            f"/{ns}: watchdog trips {last.get('watchdog_trips', math.nan):.0f}, overruns "
            f"{last.get('overruns', math.nan):.0f}"
        )
        for line in window_summary(windows):
            print(line)
        (out / f"{ns}_windows.json").write_text(json.dumps(windows))
    print(f"the windows: {out}/<ns>_windows.json")
    return 0


def listen(namespaces: list[str], seconds: float) -> dict[str, list[dict[str, Any]]]:
    """Each plant's timing windows over ``seconds``, after one goal to each graph."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from trajectory_msgs.msg import JointTrajectory

    from mm_msgs_py import topics
    from mm_msgs_py.messages import GoalPoint, goal_msg
    from mm_msgs_py.qos import qos_for

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor()
    nodes, windows, goals = [], {}, []
    try:
        for ns in namespaces:
            node = rclpy.create_node("bench_up_listener", namespace="/" + ns)
            windows[ns] = timing_windows(node)
            goals.append(node.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL)))
            executor.add_node(node)
            nodes.append(node)
        t0 = time.monotonic()
        sent = False
        while time.monotonic() - t0 < seconds:
            executor.spin_once(timeout_sec=0.05)
            if not sent and time.monotonic() - t0 > min(5.0, seconds / 3):
                for pub in goals:
                    pub.publish(goal_msg([GoalPoint(math.radians(120.0), 1.5)]))
                sent = True
        return {ns: [w for w in ws if w["at"] >= t0] for ns, ws in windows.items()}
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    raise SystemExit(main())
