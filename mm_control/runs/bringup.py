"""``mm_arm up``: the whole graph as separate processes, running until Ctrl-C.

    mm_arm up [--realtime [--rt-priority N | --no-rt]] [--ns NAME] [--record OUT [--no-viz]]
              [--params-file FILE ...] [--without NODE ...] [--log-dir DIR] [--timeout S]

Starts ``mm_plant`` (config/plant.yaml), ``mm_planner``, ``mm_tracking_controller`` and
``mm_balancing_controller`` (config/controllers.yaml) and, with ``--record OUT``,
``mm_recorder`` (bag directory OUT, which must not exist) with ``mm_viz`` (the 3-D scene in
the bag; ``--no-viz``: without; ``--viz``: also without recording), each as ``python -m <module>
--ros-args ...`` in its own session (a terminal's Ctrl-C reaches only this process, which
stops them in order; each gets SIGTERM should this process die). With ``--ns NAME`` every node
is in /NAME and ``/clock`` is remapped to ``/NAME/clock`` (``clock_remap``): each namespaced
graph keeps its own clock. The shipped files come from
``scenario_file.config_dir()``; every ``--params-file`` is passed to every node after them
(later values win). The plant waits for all its feedback subscribers (planner, controllers,
recorder: ``min_feedback_subscribers``) before sample 0, so none misses the start.
``--realtime`` gives the plant ``mode:=realtime`` and ``wait_for_peers:=true`` (sample 0
waits for the controllers; without it a real-time plant publishes from the start) and the
controllers ``max_feedback_age`` as ``mm_arm run --realtime`` does, and the plant and both
controllers their real-time settings (``realtime.realtime_parameters``: ``thread_priority``
``--rt-priority N``, default 50, ``lock_memory``; ``--no-rt``: none). ``--without NODE``
(planner or a controller) does not start that node: a process of the user's stands in on its
topics (any node name), and start-up waits for it as for the shipped one.

It waits until the graph is connected, as a small node of this process sees it: the plant's
``motors/feedback`` publisher and the planner's (or its first plan: a planner whose clock is
plant time unsubscribes after the first sample), both controllers' (and the recorder's)
subscriptions to it, each controller's command publisher and the plant's subscription to it,
and the plant started (its first ``plant/diagnostics``: a plant that waits for peers starts
only once it has matched them itself). After ``--timeout`` s it stops everything with an error
naming what is missing. Then it prints the nodes, PIDs, namespace, mode and log files (node
output goes to DIR/<node>.log; default ``$ROS_LOG_DIR`` or ``~/.ros/log``, in
``mm_arm_up_<time>``), leaves the graph alone and waits for SIGINT or SIGTERM.

Stopping goes plant first (a lockstep plant whose controllers die first fails with a peer
timeout), then the planner and controllers, the recorder last (it sees every message and
closes the bag); SIGINT by PID, SIGKILL after a timeout. Exit code 0 when every node exited 0.
A node that exits by itself (a bad parameter: code 2) stops the others, and ``mm_arm up``
exits 1 printing that node's last log lines (a plant that reached its ``duration`` ends the
run normally).
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mm_control.runs.realtime import (
    REALTIME_MAX_FEEDBACK_AGE,
    REALTIME_STREAM_DEPTH,
    REALTIME_THREAD_PRIORITY,
    realtime_parameters,
)
from mm_control.runs.scenario_file import config_dir
from mm_msgs_py import topics

PLANT, PLANNER = "mm_plant", "mm_planner"
TRACKING, BALANCING = "mm_tracking_controller", "mm_balancing_controller"
RECORDER = "mm_recorder"
VIZ = "mm_viz"  # the 3-D scene, started with the recorder (``--no-viz``: not)
MODULES = {  # node name -> module (the console script of the same name runs its main)
    PLANT: "mm_sim.node.plant_node",
    PLANNER: "mm_control.nodes.planner_node",
    TRACKING: "mm_control.nodes.tracking_node",
    BALANCING: "mm_control.nodes.balancing_node",
    RECORDER: "mm_control.bags.recorder_node",
    VIZ: "mm_sim.node.viz_node",
}
SHIPPED = {PLANT: "plant.yaml", TRACKING: "controllers.yaml", BALANCING: "controllers.yaml"}
# stop stages: the plant, then its peers, the recorder last; a process not named here
# (one holding several nodes) goes with the first
STOP_STAGES = ((PLANT,), (PLANNER, TRACKING, BALANCING, VIZ), (RECORDER,))
STOP_TIMEOUT = {RECORDER: 30.0}  # s after SIGINT before SIGKILL (the recorder closes its bag)
DEFAULT_STOP_TIMEOUT = 10.0
STARTUP_TIMEOUT = 30.0  # s
LOG_TAIL = 15  # lines of a failed node's log shown


_STAND_INS: set[str] = set()  # nodes left out by --without: another process plays them


class StartupError(RuntimeError):
    """The graph did not come up: the message says what is missing, or which node died."""


@dataclass
class NodeProcess:
    """One started process: the node(s) it runs, its Popen and its log file."""

    name: str
    proc: subprocess.Popen
    log_path: Path

    def tail(self, lines: int = LOG_TAIL) -> str:
        try:
            text = self.log_path.read_text(errors="replace").rstrip()
        except OSError:
            return "(no log)"
        return "\n".join("    " + line for line in text.splitlines()[-lines:]) or "    (empty)"


def yaml_scalar(value: Any) -> str:
    """A value as one line of YAML for ``-p name:=value`` (strings quoted: a path stays one)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (list, tuple)):  # (cpu_affinity: [0, 1])
        return "[" + ", ".join(yaml_scalar(v) for v in value) + "]"
    return "'" + str(value).replace("'", "''") + "'"


def normalize_namespace(name: str | None) -> str:
    """``joint4`` or ``/joint4`` -> ``/joint4``; None or '' -> '' (the root)."""
    if not name or name.strip("/") == "":
        return ""
    ns = "/" + name.strip("/")
    if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+", ns):
        raise ValueError(f"--ns {name!r} is not a ROS namespace (letters, digits, _ and /)")
    return ns


def clock_remap(namespace: str) -> list[str]:
    """``-r /clock:=NS/clock`` for a node in ``namespace`` ('' : none): ``/clock`` is absolute,
    so two namespaced lockstep graphs would otherwise both publish, and both hear, one
    ``/clock``. With it the plant publishes its time on NS/clock and every node of the graph
    (sim time, the recorder) follows that one."""
    return ["-r", f"{topics.CLOCK}:={namespace}{topics.CLOCK}"] if namespace else []


def node_args(
    node: str,
    namespace: str = "",
    params_files: Sequence[Path] = (),
    realtime: bool = False,
    record: Path | None = None,
    extra: Mapping[str, Any] | None = None,
    rt_priority: int = 0,
) -> list[str]:
    """``--ros-args ...`` of one node: the namespace, its shipped file, the defaults, the user's
    files, then what ``--realtime`` (and ``extra``, e.g. a control period) sets."""
    args = ["--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace}", *clock_remap(namespace)]
    if node in SHIPPED:
        args += ["--params-file", str(config_dir() / SHIPPED[node])]
    defaults: dict[str, Any] = {}
    forced: dict[str, Any] = dict(extra or {})
    if node == PLANT:  # planner, both controllers (and the recorder) get sample 0
        defaults["min_feedback_subscribers"] = 3 + int(record is not None)
        if realtime:
            forced = {"mode": "realtime", "wait_for_peers": True, **forced}
    elif node in (TRACKING, BALANCING) and realtime:
        forced = {"max_feedback_age": REALTIME_MAX_FEEDBACK_AGE, **forced}
    elif node == RECORDER and record is not None:
        defaults["output"] = str(record)
    if realtime and node in (PLANT, TRACKING, BALANCING):  # the loop's nodes (a file may differ)
        defaults.update(realtime_parameters(rt_priority))
        defaults["stream_depth"] = REALTIME_STREAM_DEPTH  # (the plant's own real-time default)
    for name, value in defaults.items():
        args += ["-p", f"{name}:={yaml_scalar(value)}"]
    for path in params_files:
        args += ["--params-file", str(path)]
    for name, value in forced.items():
        args += ["-p", f"{name}:={yaml_scalar(value)}"]
    return args


def _die_with_parent() -> None:
    """Child side, before exec: SIGTERM when the parent dies (no orphaned plant)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def spawn(name: str, command: list[str], log_dir: Path) -> NodeProcess:
    """Start ``command`` in its own session, output to LOG_DIR/<name>.log. Call it before
    rclpy.init: ``preexec_fn`` is not safe in a process that already runs DDS threads."""
    log_path = log_dir / f"{name}.log"
    env = dict(os.environ, PYTHONUNBUFFERED="1", RCUTILS_COLORIZED_OUTPUT="0")
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with open(log_path, "w") as log:  # the child holds its own descriptor
        proc = subprocess.Popen(
            command,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
    return NodeProcess(name, proc, log_path)


def graph_requirements(record: bool) -> list[tuple[str, str, str]]:
    """(topic, 'publisher' | 'subscription', node) the connected graph has."""
    need = [(topics.MOTOR_FEEDBACK, "publisher", PLANT)]
    listeners = [PLANNER, TRACKING, BALANCING] + ([RECORDER] if record else [])
    need += [(topics.MOTOR_FEEDBACK, "subscription", n) for n in listeners]
    for topic, node in (
        (topics.MICRO_VOLTAGE_COMMAND, TRACKING),
        (topics.MACRO_VOLTAGE_COMMAND, BALANCING),
    ):
        need += [(topic, "publisher", node), (topic, "subscription", PLANT)]
    return need


def wait_until_connected(
    node: Any,
    procs: Sequence[NodeProcess],
    record: bool,
    timeout: float = STARTUP_TIMEOUT,
    stop: threading.Event | None = None,
) -> float:
    """Spin ``node`` (in the graph's namespace) until the graph is connected and the plant
    has started; return the seconds it took. Raises ``StartupError`` naming what is missing
    after ``timeout`` s, or the process that exited; returns early if ``stop`` is set."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from trajectory_msgs.msg import JointTrajectory

    from mm_msgs_py.qos import qos_for

    started: list[bool] = []
    planned: list[bool] = []
    subs = [
        node.create_subscription(
            DiagnosticArray,
            topics.DIAGNOSTICS,
            lambda _msg: started.append(True),
            qos_for(topics.DIAGNOSTICS),
        ),
        # (a planner whose clock is plant time unsubscribes from the feedback after its first
        # sample: its first plan, latched, says it has heard the plant)
        node.create_subscription(
            JointTrajectory,
            topics.TRAJECTORY,
            lambda _msg: planned.append(True),
            qos_for(topics.TRAJECTORY),
        ),
    ]
    need = graph_requirements(record)
    t0 = time.monotonic()
    try:
        while True:
            for p in procs:
                if p.proc.poll() is not None:
                    raise StartupError(
                        f"{p.name} (pid {p.proc.pid}) exited with code {p.proc.returncode} "
                        f"during start-up; the end of {p.log_path}:\n{p.tail()}"
                    )
            missing = _missing(node, [n for n in need if not (planned and n[2] == PLANNER)])
            if not started:
                diagnostics = node.resolve_topic_name(topics.DIAGNOSTICS)
                missing.append(
                    f"the plant has not started (nothing on {diagnostics}; it waits for its "
                    "feedback subscribers and a publisher on each command topic)"
                )
            if not missing or (stop is not None and stop.is_set()):
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout:
                logs = ", ".join(str(p.log_path) for p in procs)
                raise StartupError(
                    f"the graph is not connected after {timeout:g} s; missing:\n  "
                    + "\n  ".join(missing)
                    + f"\n(logs: {logs})"
                )
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        for sub in subs:
            node.destroy_subscription(sub)


def _missing(node: Any, need: Sequence[tuple[str, str, str]]) -> list[str]:
    """What of ``need`` the graph does not show (node names in this node's namespace)."""
    namespace = node.get_namespace()
    out = []
    for topic, kind, who in need:
        resolved = node.resolve_topic_name(topic)
        infos = (
            node.get_publishers_info_by_topic(resolved)
            if kind == "publisher"
            else node.get_subscriptions_info_by_topic(resolved)
        )
        if not any(i.node_name == who and i.node_namespace == namespace for i in infos) and not (
            who in _STAND_INS and infos  # a left-out node: any node of the namespace will do
        ):
            out.append(f"{resolved}: no {kind} of {namespace.rstrip('/')}/{who}")
    return out


def stop_in_order(procs: Sequence[NodeProcess], say: Any = print) -> dict[str, int | str]:
    """SIGINT by PID, stage by stage (``STOP_STAGES``), waiting for each stage to exit before
    the next; one that hangs is killed. Returns the exit codes by name."""
    codes: dict[str, int | str] = {}
    named = {n for stage in STOP_STAGES for n in stage}
    first = [p for p in procs if p.name not in named]
    stages = [first + [p for p in procs if p.name in STOP_STAGES[0]]]
    stages += [[p for p in procs if p.name in stage] for stage in STOP_STAGES[1:]]
    for stage in stages:
        for p in stage:
            if p.proc.poll() is None:
                p.proc.send_signal(signal.SIGINT)
        for p in stage:
            timeout = STOP_TIMEOUT.get(p.name, DEFAULT_STOP_TIMEOUT)
            try:
                codes[p.name] = p.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                p.proc.kill()
                codes[p.name] = f"killed after {timeout:g} s ({p.proc.wait()})"
            say(f"  stopped {p.name} (pid {p.proc.pid}): exit {codes[p.name]}")
    return codes


def default_log_dir() -> Path:
    base = Path(os.environ.get("ROS_LOG_DIR") or Path.home() / ".ros" / "log")
    return base / f"mm_arm_up_{time.strftime('%Y%m%d_%H%M%S')}_{os.getpid()}"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mm_arm up",
        description="Start the graph (plant, planner, both controllers, optional recorder) "
        "as separate processes; Ctrl-C stops them (plant first, recorder last).",
    )
    ap.add_argument("--realtime", action="store_true", help="plant on the wall clock")
    ap.add_argument(
        "--rt-priority",
        metavar="N",
        type=int,
        default=REALTIME_THREAD_PRIORITY,
        help="--realtime: SCHED_FIFO priority of the plant's and controllers' loop threads "
        f"(default {REALTIME_THREAD_PRIORITY}; docs/ros_usage.md)",
    )
    ap.add_argument("--no-rt", action="store_true", help="--realtime without priorities")
    ap.add_argument("--ns", metavar="NAME", help="namespace of every node (e.g. joint4)")
    ap.add_argument("--record", metavar="OUT", type=Path, help="record a bag to OUT (new)")
    ap.add_argument("--no-viz", action="store_true", help="no mm_viz (3-D scene) when recording")
    ap.add_argument("--viz", action="store_true", help="mm_viz without recording (mm_arm view)")
    ap.add_argument(
        "--params-file",
        metavar="FILE",
        type=Path,
        action="append",
        default=[],
        help="another ROS parameter file for every node (repeatable; after the shipped ones)",
    )
    ap.add_argument(
        "--without",
        metavar="NODE",
        action="append",
        default=[],
        choices=(PLANNER, TRACKING, BALANCING),
        help="leave a shipped node out: your own process takes its place on the same topics "
        "(repeatable; docs/write_a_controller.md)",
    )
    ap.add_argument("--log-dir", metavar="DIR", type=Path, help="node logs (default ~/.ros/log)")
    ap.add_argument("--timeout", type=float, default=STARTUP_TIMEOUT, help="start-up [s]")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``mm_arm up``: see the module docstring."""
    args = _parser().parse_args(argv)
    try:
        namespace = normalize_namespace(args.ns)
    except ValueError as err:
        print(f"mm_arm up: {err}", file=sys.stderr)
        return 2
    if not 0 <= args.rt_priority <= 99:
        print(f"mm_arm up: --rt-priority {args.rt_priority} is not in 0..99", file=sys.stderr)
        return 2
    for path in args.params_file:
        if not path.is_file():
            print(f"mm_arm up: --params-file {path}: no such file", file=sys.stderr)
            return 2
    if args.record is not None and args.record.exists():
        print(
            f"mm_arm up: --record {args.record} exists already; give a new path", file=sys.stderr
        )
        return 2
    names = [PLANT, PLANNER, TRACKING, BALANCING] + ([RECORDER] if args.record else [])
    names += [VIZ] if (args.record and not args.no_viz) or args.viz else []
    names = [n for n in names if n not in args.without]  # (the user's node stands in)
    log_dir = (args.log_dir or default_log_dir()).resolve()
    log_dir.mkdir(parents=True, exist_ok=True)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        if stop.is_set():
            print("mm_arm up: stopping, please wait", file=sys.stderr, flush=True)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    files = [p.resolve() for p in args.params_file]
    _STAND_INS.clear()
    _STAND_INS.update(args.without)
    record = args.record.resolve() if args.record else None
    procs = []
    for name in names:  # (before rclpy.init: see spawn)
        priority = 0 if args.no_rt else args.rt_priority
        ros = node_args(name, namespace, files, args.realtime, record, rt_priority=priority)
        procs.append(spawn(name, [sys.executable, "-m", MODULES[name], *ros], log_dir))
    mode = "realtime" if args.realtime else "lockstep"
    print(f"mm_arm up: starting {len(procs)} processes ({mode}); logs in {log_dir}", flush=True)
    code = _run(procs, namespace, record, args.timeout, stop, mode)
    codes = stop_in_order(procs, say=lambda text: print(text, flush=True))
    if code == 0 and any(c != 0 for c in codes.values()):
        code = 1
    print(f"mm_arm up: stopped (exit {code})", flush=True)
    return code


def _run(
    procs: list[NodeProcess],
    namespace: str,
    record: Path | None,
    timeout: float,
    stop: threading.Event,
    mode: str,
) -> int:
    """Wait for the graph, print it, wait for a signal or a node's exit; the exit code."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node("mm_arm_up", namespace=namespace or "/")
        try:
            took = wait_until_connected(node, procs, record is not None, timeout, stop)
        except StartupError as err:
            print(f"mm_arm up: {err}", file=sys.stderr, flush=True)
            return 1
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()  # this process leaves the graph: it only waits now
    if stop.is_set():
        print("mm_arm up: interrupted during start-up", flush=True)
        return 130
    print(
        f"mm_arm up: running in {took:.1f} s; namespace {namespace or '/'}, mode {mode}, "
        f"ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')}"
    )
    for p in procs:
        print(f"  {(namespace + '/' + p.name):40s} pid {p.proc.pid:<8d} log {p.log_path}")
    if record is not None:
        print(f"  recording to {record}")
    print("Ctrl-C (SIGINT) or SIGTERM stops it: the plant first, the recorder last", flush=True)
    while not stop.wait(0.2):
        for p in procs:
            if p.proc.poll() is None:
                continue
            if p.name == PLANT and p.proc.returncode == 0:
                print("mm_arm up: mm_plant finished (its duration): stopping", flush=True)
                return 0
            print(
                f"mm_arm up: {p.name} (pid {p.proc.pid}) exited with code "
                f"{p.proc.returncode}; the end of {p.log_path}:\n{p.tail()}",
                file=sys.stderr,
                flush=True,
            )
            return 1
    print("mm_arm up: stopping (signal)", flush=True)
    return 0
