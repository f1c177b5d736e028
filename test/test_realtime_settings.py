"""Real-time settings of the loop's nodes (``thread_priority``, ``cpu_affinity``,
``lock_memory``, ``priority_threads``): checked, applied at start or named in one warning with
the node running on, the launchers' defaults; and the plant's per-window timing diagnostics,
which add up. (Rates and latencies are bench/bench_realtime.py's.)"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mm_control.runs import bringup
from mm_control.runs.stack import realtime_requested
from mm_msgs_py.node_runtime import published_counts_in
from mm_msgs_py.realtime_settings import (
    MIDDLEWARE_THREADS,
    OFF,
    RealtimeSettings,
    combined,
    is_user_data_receiver,
    priority_targets,
    ros_domain,
)
from mm_msgs_py.validation import ParameterError
from mm_sim.node.timing_window import TimingWindow, quantile

rclpy = pytest.importorskip("rclpy")

PLANT = [sys.executable, "-m", "mm_sim.node.plant_node", "--ros-args"]
REALTIME_PLANT = ["-p", "mode:=realtime", "-p", "wait_for_peers:=false"]


def test_bad_settings_get_one_clear_error():
    for bad, word in (
        ({"thread_priority": 100}, "thread_priority"),
        ({"thread_priority": -1}, "thread_priority"),
        ({"cpu_affinity": (0, -2)}, "cpu_affinity"),
        ({"priority_threads": "all"}, "priority_threads"),
    ):
        with pytest.raises(ParameterError, match=word):
            RealtimeSettings(**bad)
    assert not OFF.active and RealtimeSettings(thread_priority=1).active


def test_one_process_takes_the_highest_priority_the_union_of_cores_and_any_lock():
    plant = RealtimeSettings(80, (1,), False, "middleware")
    controller = RealtimeSettings(50, (0,), True)
    both = combined([plant, controller, OFF])
    assert both == RealtimeSettings(80, (0, 1), True, "middleware")
    assert combined([OFF, OFF]) == OFF


def test_the_priority_threads_are_the_executor_the_receive_threads_or_all():
    # domain 37: ports 16650 + (0 | 10 + 2p: discovery; 1 | 11 + 2p: user data)
    names = {10: "python", 11: "dds.shm.wdog", 12: "dds.shm.16661", 13: "dds.udp.16663"}
    names |= {14: "dds.udp.16660", 15: "dds.udp.16650", 16: "dds.shm.7000", 17: "x"}
    assert priority_targets("executor", 10, names, 37) == [10]
    assert priority_targets("middleware", 10, names, 37) == [10, 12, 13]
    assert sorted(priority_targets("process", 10, names, 37)) == list(range(10, 18))


def test_the_window_counts_add_up_and_its_latencies_are_in_periods():
    w = TimingWindow(0.001)
    w.sample_sent(1.0)
    w.command(0, 1.0002)  # 0.2 periods after the sample
    w.command(1, 1.0009)
    w.tick(1, (1, 1))
    w.sample_sent(1.001)
    w.tick(3, (3, 1))  # a late tick: 3 periods at once, one sample out
    w.sample_sent(1.004)
    out = w.take()
    assert out["window_ticks"] == 2 and out["window_integrated_periods"] == 4
    assert out["window_published_samples"] == 3  # (sample 0 went out before the first tick)
    assert out["window_fresh_micro_fraction"] == 1.0
    assert out["window_fresh_macro_fraction"] == 0.5  # 2 of the 4 periods
    assert out["window_micro_latency_p50_periods"] == pytest.approx(0.2, abs=1e-9)
    assert out["window_macro_latency_max_periods"] == pytest.approx(0.9, abs=1e-9)
    assert w.take()["window_ticks"] == 0  # a new window
    assert quantile([1.0, 2.0, 3.0, 4.0], 0.5) == 2.5 and math.isnan(quantile([], 0.5))


def test_up_realtime_gives_the_loop_nodes_priority_50_and_no_rt_none():
    for node in (bringup.PLANT, bringup.TRACKING, bringup.BALANCING):
        args = bringup.node_args(node, realtime=True, rt_priority=50)
        assert "thread_priority:=50" in args and "lock_memory:=true" in args, node
        assert "thread_priority" not in " ".join(bringup.node_args(node, realtime=True))
        assert "thread_priority" not in " ".join(
            bringup.node_args(node, realtime=False, rt_priority=50)
        )
    assert "thread_priority" not in " ".join(
        bringup.node_args(bringup.PLANNER, realtime=True, rt_priority=50)
    )
    assert realtime_requested(["--ros-args", "-p", "mode:=realtime"])
    assert realtime_requested(["--ros-args", "-p", "mm_plant:mode:=realtime"])
    assert not realtime_requested(["--ros-args", "-p", "mode:=lockstep"])


def test_in_real_time_the_loops_publishers_keep_a_shallow_history_and_in_lockstep_a_deep_one(
    ros, namespace
):
    """The per-sample publishers' depth (``stream_depth``): the plant's by its mode, the
    controllers' 1000 unless set (``mm_arm up --realtime`` sets 100); a bad one is refused."""
    from rclpy.parameter import Parameter

    from mm_control.nodes.tracking_node import TrackingNode
    from mm_msgs_py.qos import REALTIME_STREAM_DEPTH, STREAM_DEPTH
    from mm_sim.node.plant_node import PlantNode

    def depths(node) -> dict[str, int]:
        return {p.topic_name.rsplit("/", 1)[-1]: p.qos_profile.depth for p in node.publishers}

    realtime = [Parameter("mode", value="realtime"), Parameter("wait_for_peers", value=False)]
    nodes = [
        PlantNode(namespace=namespace + "_rt", parameter_overrides=realtime),
        PlantNode(namespace=namespace + "_ls"),
        TrackingNode(namespace=namespace),
        TrackingNode(
            namespace=namespace + "_rt",
            parameter_overrides=[Parameter("stream_depth", value=REALTIME_STREAM_DEPTH)],
        ),
    ]
    try:
        rt_plant, ls_plant, tracking, rt_tracking = (depths(n) for n in nodes)
        assert rt_plant["feedback"] == rt_plant["ground_truth"] == REALTIME_STREAM_DEPTH == 100
        assert ls_plant["feedback"] == ls_plant["ground_truth"] == ls_plant["clock"] == 1000
        assert tracking["voltage_command"] == tracking["mass_estimate"] == STREAM_DEPTH
        assert tracking["state"] == STREAM_DEPTH
        assert rt_tracking["voltage_command"] == rt_tracking["state"] == REALTIME_STREAM_DEPTH
        assert rt_plant["diagnostics"] == ls_plant["diagnostics"] == 10  # (not a stream)
    finally:
        for node in nodes:
            node.destroy_node()
    with pytest.raises(ParameterError, match="stream_depth"):
        TrackingNode(namespace=namespace, parameter_overrides=[Parameter("stream_depth", value=0)])
    for node in (bringup.TRACKING, bringup.BALANCING, bringup.PLANT):
        assert "stream_depth:=100" in bringup.node_args(node, realtime=True), node
        assert "stream_depth" not in " ".join(bringup.node_args(node, realtime=False)), node


def test_in_real_time_a_sample_s_feedback_goes_out_before_its_ground_truth_and_diagnostics(
    namespace, executor
):
    """The controllers' input first (a diagnostics message costs the tick ~0.5 ms); in
    lockstep, the feedback last (the next sample waits for its answers)."""
    from rclpy.parameter import Parameter
    from ros_helpers import spin_until
    from sensor_msgs.msg import JointState

    from mm_msgs_py import topics
    from mm_msgs_py.qos import qos_for
    from mm_sim.node.plant_node import PlantNode

    def first_sample(mode: str) -> list[str]:
        """The plant's first three publications of these three topics (sample 0: all)."""
        plant = PlantNode(
            namespace=f"{namespace}_{mode}",
            parameter_overrides=[
                Parameter("mode", value=mode),
                Parameter("wait_for_peers", value=False),
                Parameter("min_feedback_subscribers", value=1),
            ],
        )
        listener = rclpy.create_node("feedback_listener", namespace=f"{namespace}_{mode}")
        listener.create_subscription(
            JointState, topics.MOTOR_FEEDBACK, lambda _m: None, qos_for(topics.MOTOR_FEEDBACK)
        )
        sent: list[str] = []
        for topic, name in (
            (topics.MOTOR_FEEDBACK, "_feedback_pub"),
            (topics.GROUND_TRUTH, "_truth_pub"),
            (topics.DIAGNOSTICS, "_diag_pub"),
        ):
            pub = getattr(plant, name)
            pub.publish = lambda data, t=topic, real=pub.publish: (sent.append(t), real(data))
        executor.add_node(plant)
        executor.add_node(listener)
        try:
            assert spin_until(executor, lambda: len(sent) >= 3, 30.0), mode
        finally:
            for node in (plant, listener):
                executor.remove_node(node)
                node.destroy_node()
        return sent[:3]

    feedback, truth, diagnostics = topics.MOTOR_FEEDBACK, topics.GROUND_TRUTH, topics.DIAGNOSTICS
    assert first_sample("realtime") == [feedback, truth, diagnostics]
    assert first_sample("lockstep") == [truth, diagnostics, feedback]


def run_plant(extra: list[str], seconds: float = 4.0, prefix: list[str] = ()) -> tuple[str, list]:
    """Run a real-time plant alone ``seconds`` s; (its output, the scheduling of its threads
    (tid, name, policy, priority) seen while it ran)."""
    proc = subprocess.Popen(
        [*prefix, *PLANT, *REALTIME_PLANT, *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    threads = []
    try:
        time.sleep(seconds)
        for task in Path(f"/proc/{proc.pid}/task").iterdir():
            tid = int(task.name)
            try:
                policy, prio = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
                threads.append((tid, (task / "comm").read_text().strip(), policy, prio))
            except OSError:
                continue
    finally:
        proc.send_signal(2)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out[-2000:]
    return out, threads


def test_a_priority_is_applied_to_the_executor_thread_or_warned_about(tmp_path):
    out, threads = run_plant(["-p", "thread_priority:=40", "-p", "cpu_affinity:=[0]"])
    counts = published_counts_in(out)
    assert counts and counts["/motors/feedback"] > 100, out[-2000:]  # it ran
    main = next(t for t in threads if t[0] == min(t[0] for t in threads))
    if "real time refused" in out:  # (a container, no CAP_SYS_NICE)
        assert "thread_priority 40" in out and out.count("real time refused") == 1
    else:
        assert "real time: cpu_affinity [0], thread_priority 40" in out, out[-2000:]
        assert main[2:] == (os.SCHED_FIFO, 40)
        # the receive threads stay normal with priority_threads = executor
        dds = [t for t in threads if t[1].startswith("dds.shm.7")]
        assert dds and all(t[2] == os.SCHED_OTHER for t in dds)


@pytest.mark.skipif(shutil.which("setpriv") is None, reason="needs setpriv (util-linux)")
def test_what_the_kernel_refuses_is_named_in_one_warning_and_the_node_runs_on():
    # without CAP_SYS_NICE / CAP_IPC_LOCK (RLIMIT_RTPRIO 0 here: the priority is refused; a
    # memory lock of a whole process is above the default 8 MB RLIMIT_MEMLOCK), a core this
    # machine does not have
    caps = "-sys_nice,-ipc_lock"
    prefix = ["setpriv", f"--inh-caps={caps}", f"--bounding-set={caps}"]
    prefix += ["prlimit", "--rtprio=0", "--memlock=65536", "--"]
    missing = (os.cpu_count() or 1) + 3
    out, threads = run_plant(
        [
            "-p",
            "thread_priority:=50",
            "-p",
            f"cpu_affinity:=[0, {missing}]",
            "-p",
            "lock_memory:=true",
        ],
        prefix=prefix,
    )
    warnings = [line for line in out.splitlines() if "real time refused" in line]
    assert len(warnings) == 1, out[-2000:]
    (warning,) = warnings
    assert "thread_priority 50" in warning and f"cpu_affinity [{missing}]" in warning
    assert "lock_memory" in warning
    assert "real time: cpu_affinity [0]" in out  # what could be applied was
    assert all(t[2] == os.SCHED_OTHER for t in threads)
    counts = published_counts_in(out)
    assert counts and counts["/motors/feedback"] > 100, out[-2000:]


def test_a_bad_priority_is_a_configuration_error():
    proc = subprocess.run(
        [*PLANT, *REALTIME_PLANT, "-p", "thread_priority:=120"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "thread_priority" in proc.stderr


def test_the_plants_timing_windows_add_up_through_a_stall(namespace, executor):
    """A real-time plant answered by a commander in this process, which stalls 0.2 s: each
    window's integrated periods are the plant time it covers; every tick published one
    sample; the catch-up after the stall integrated more periods than it had ticks, with
    stale commands; fractions and latencies are in range."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.parameter import Parameter
    from ros_helpers import spin_until

    from mm_msgs_py import topics
    from mm_msgs_py.qos import qos_for
    from mm_sim.node.plant_node import PlantNode
    from mm_sim.node.scripted_demo import ScriptedCommander

    period = 0.002
    windows: list[tuple[int, dict[str, float]]] = []  # (stamp ns, values)
    watcher = rclpy.create_node("window_watcher", namespace=namespace)

    def on_diagnostics(msg) -> None:
        for st in msg.status:
            if st.name == topics.TIMING_STATUS:
                stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
                values = {kv.key: kv.value for kv in st.values if kv.key.startswith("window_")}
                windows.append((stamp, {k: float(v) for k, v in values.items()}))

    watcher.create_subscription(
        DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos_for(topics.DIAGNOSTICS)
    )
    plant = PlantNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("mode", value="realtime"),
            Parameter("wait_for_peers", value=True),
            Parameter("min_feedback_subscribers", value=1),
            Parameter("control_period", value=period),
            Parameter("watchdog_timeout", value=1.0),
        ],
    )
    commander = ScriptedCommander(lambda t: (1.0, 0.5), namespace=namespace)
    for node in (watcher, plant, commander):
        executor.add_node(node)
    assert spin_until(executor, lambda: len(windows) >= 5, 60.0), "no diagnostics"
    time.sleep(0.2)  # the process stalls: no tick, no command
    seen = len(windows)
    assert spin_until(executor, lambda: len(windows) >= seen + 5, 60.0)
    origin = plant.stepping.time_origin_ns
    for (stamp0, _), (stamp1, w) in itertools.pairwise(windows):
        assert w["window_integrated_periods"] == round((stamp1 - stamp0) * 1e-9 / period)
        assert w["window_published_samples"] == w["window_ticks"]  # (not the first window)
        assert w["window_integrated_periods"] >= w["window_ticks"]
        for motor in ("micro", "macro"):
            assert 0.0 <= w[f"window_fresh_{motor}_fraction"] <= 1.0
            if w[f"window_{motor}_commands"]:
                p50 = w[f"window_{motor}_latency_p50_periods"]
                assert 0.0 <= p50 <= w[f"window_{motor}_latency_p99_periods"]
                assert (
                    w[f"window_{motor}_latency_p99_periods"]
                    <= (w[f"window_{motor}_latency_max_periods"])
                )
    caught_up = [w for _, w in windows if w["window_integrated_periods"] > w["window_ticks"] + 50]
    assert caught_up, "the stall's catch-up: 0.2 s = 100 periods in few ticks"
    assert min(w["window_fresh_micro_fraction"] for w in caught_up) < 0.9
    assert all(stamp >= origin for stamp, _ in windows)


def test_a_params_file_for_every_node_sets_them_as_ros2_run_would(tmp_path):
    params = tmp_path / "rt.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        "    thread_priority: 30\n    priority_threads: middleware\n    lock_memory: true\n"
    )
    out, threads = run_plant(["--params-file", str(params)])
    counts = published_counts_in(out)
    assert counts and counts["/motors/feedback"] > 100, out[-2000:]
    if "real time refused" in out:
        assert "thread_priority 30" in out
        return
    assert "lock_memory, thread_priority 30 (SCHED_FIFO, middleware threads" in out, out[-2000:]
    domain = ros_domain()
    receive = [t for t in threads if is_user_data_receiver(t[1], domain)]
    discovery = [t for t in threads if MIDDLEWARE_THREADS.fullmatch(t[1]) and t not in receive]
    assert receive and all(t[2:] == (os.SCHED_FIFO, 30) for t in receive), threads
    assert discovery and all(t[2] == os.SCHED_OTHER for t in discovery), threads
    assert all(t[2] == os.SCHED_OTHER for t in threads if t[1] == "dds.shm.wdog")


def test_a_priority_out_of_range_on_the_launchers_command_lines_is_refused(tmp_path, capsys):
    from mm_control.runs import stack

    assert bringup.main(["--realtime", "--rt-priority", "120", "--log-dir", str(tmp_path)]) == 2
    assert "--rt-priority 120" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        stack.main(["--rt-priority", "-1"], recorder_class=None)
    assert stop.value.code == 2


def test_layered_puts_the_loop_and_its_receive_threads_at_n_and_the_rest_at_1():
    out, threads = run_plant(["-p", "thread_priority:=45", "-p", "priority_threads:=layered"])
    assert published_counts_in(out), out[-2000:]
    if "real time refused" in out:
        assert "thread_priority 45" in out
        return
    main = min(t[0] for t in threads)
    domain = ros_domain()
    loop = [t for t in threads if t[0] == main or is_user_data_receiver(t[1], domain)]
    timer = [t for t in threads if t[0] > main and t not in loop and t[2:] == (os.SCHED_FIFO, 45)]
    rest = [t for t in threads if t not in loop and t not in timer]
    assert len(loop) >= 2 and all(t[2:] == (os.SCHED_FIFO, 45) for t in loop), threads
    assert len(timer) <= 1  # the EventsExecutor's timer thread, started at the first spin
    assert rest and all(t[2:] == (os.SCHED_FIFO, 1) for t in rest), threads
