"""``mm_arm run --realtime``: the same nodes as separate processes, on the wall clock.

Starts ``mm_plant`` (mode realtime, the scenario's plant parameters), ``mm_planner``, both
controllers (the scenario's controller parameter file) and, when recording, ``mm_recorder``,
each as its own process with ``--ros-args``; this process drives the scenario's events on the
plant's clock (goals on ``goal``, payload changes as ``payload_mass`` parameter sets on the
plant through its parameter service, resets as calls of the reset services; faults are the
plant's ``faults`` parameter), prints the planner's verdict on each rejected goal (from
``goal_status``: the nodes' logs are files here), waits for the plant to reach the scenario's
duration,
then stops every process it started with SIGINT (by PID) and waits for each to exit.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from mm_control.runs.scenario_file import ScenarioSpec
from mm_msgs_py import qos

STARTUP_TIMEOUT = 30.0  # s for the plant's first sample to arrive
REALTIME_MAX_FEEDBACK_AGE = 0.02  # s
# `mm_arm up --realtime` and `mm_stack -p mode:=realtime`: the loop's nodes (plant, both
# controllers) at ros2_control's SCHED_FIFO priority, memory locked (docs/ros_usage.md)
REALTIME_THREAD_PRIORITY = 50
REALTIME_PRIORITY_THREADS = "layered"  # docs/benchmarks.md#real-time
REALTIME_LOCK_MEMORY = True
# the loop's per-sample publishers' history in real time (mm_msgs_py.qos: what a heartbeat costs)
REALTIME_STREAM_DEPTH = qos.REALTIME_STREAM_DEPTH


def realtime_parameters(priority: int) -> dict[str, object]:
    """The real-time settings the launchers give the loop's nodes (0: none)."""
    if priority <= 0:
        return {}
    return {
        "thread_priority": priority,
        "priority_threads": REALTIME_PRIORITY_THREADS,
        "lock_memory": REALTIME_LOCK_MEMORY,
    }


def _ros_args(params: dict[str, Any], params_file: Path | None = None) -> list[str]:
    args = ["--ros-args"]
    if params_file is not None:
        args += ["--params-file", str(params_file)]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else repr(value)
        args += ["-p", f"{name}:={value if isinstance(value, str) else text}"]
    return args


def _spawn(module: str, args: list[str], log_dir: Path) -> subprocess.Popen:
    log = open(log_dir / f"{module.rsplit('.', 1)[-1]}.log", "w")  # noqa: SIM115 - lives with the process
    return subprocess.Popen(
        [sys.executable, "-m", module, *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=dict(os.environ),
    )


def _wait_until_heard(node: Any, probes: dict[str, Any], check: Callable[[], None]) -> None:
    """Return once each probe (name -> (ready, call)) has had an answer from its peer.

    Discovery is not symmetric: this process can match a peer's subscription (and see its
    service ready) before the peer has matched this process's writers. A message sent then
    is dropped by the peer and comes again only on a DDS heartbeat, up to 3 s later (a goal
    due at 0.5 s reached the planner at 1.8 s), or never. A participant matches another's
    endpoints in the order they were announced, so a peer that answers a call from a client
    created after this process's publishers hears them all, and the answer, from a service
    the peer created after its publishers, says this process has matched those.
    """
    import rclpy

    calls: dict[str, list[Any]] = {name: [] for name in probes}
    sent = dict.fromkeys(probes, -1.0)
    pending = dict(probes)
    while pending:
        check()
        for name, (ready, call) in list(pending.items()):
            if any(future.done() for future in calls[name]):
                del pending[name]
            elif ready() and time.monotonic() - sent[name] > 0.5:
                # (a call the peer did not hear comes again on a heartbeat: ask again)
                calls[name].append(call())
                sent[name] = time.monotonic()
        rclpy.spin_once(node, timeout_sec=0.02)


def run_realtime(spec: ScenarioSpec, out_dir: Path, record: bool = True) -> Path | None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from mm_control.runs.graph import ScenarioDriver
    from mm_msgs_py import topics
    from mm_msgs_py.goal_status import GoalStatus
    from mm_msgs_py.messages import GoalPoint, feedback_stamp_from_cdr
    from mm_msgs_py.qos import qos_for

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = spec.scenario
    init = scenario.initial
    plant_params = {
        "mode": "realtime",
        "wait_for_peers": True,
        "payload_mass": init.payload_mass,
        "initial_link_angle": init.link_angle,
        "initial_nut_position": init.nut_position,
        "duration": scenario.duration,
        "seed": spec.seed,
        # sample 0 waits for every feedback listener: planner, both controllers, this driver
        # (for plant time's origin) and the recorder, so none misses the start
        "min_feedback_subscribers": 4 + int(record),
        **spec.plant_overrides,
    }
    bag = out_dir / "bag" if record else None
    procs: list[subprocess.Popen] = []
    if bag is not None:
        procs.append(
            _spawn("mm_control.bags.recorder_node", _ros_args({"output": str(bag)}), out_dir)
        )
    procs.append(_spawn("mm_control.nodes.planner_node", _ros_args({}), out_dir))
    for module in ("mm_control.nodes.tracking_node", "mm_control.nodes.balancing_node"):
        # (a backlog after a stall is not answered: see ControllerNode._stale)
        args = _ros_args(
            {"max_feedback_age": REALTIME_MAX_FEEDBACK_AGE, "stream_depth": REALTIME_STREAM_DEPTH},
            spec.controller_config,
        )
        procs.append(_spawn(module, args, out_dir))
    # A parameter file, not -p: a value such as the faults list may span lines, and rcl's
    # command-line parser refuses that.
    plant_file = out_dir / "plant_params.yaml"
    plant_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": plant_params}}))
    plant: subprocess.Popen | None = None
    rclpy.init()
    try:
        driver = ScenarioDriver()
        # Plant time is the node clock less the plant's t = 0: the stamp of sample 0. The
        # driver listens to the feedback only until it has that (one process fewer to wake
        # each period on a machine where the controllers' answers are already late).
        origin: list[int] = []
        listener = Node("mm_realtime_driver")
        params = AsyncParameterClient(listener, "mm_plant")
        goals = ([(0.0, scenario.start_goal)] if scenario.start_goal else []) + list(
            scenario.goals
        )
        payloads = list(scenario.payload_changes)
        resets = sorted(scenario.resets)
        clients = {name: listener.create_client(Trigger, name) for name in topics.RESETS["all"]}
        # The plant (and with it plant time) starts only once this driver and the planner,
        # the controllers and the plant hear each other: an event then goes out at its time.
        deadline = time.monotonic() + STARTUP_TIMEOUT
        what = "the planner or a controller"

        def raise_plant_failed() -> None:
            log = (out_dir / "plant_node.log").read_text(errors="replace").strip()
            tail = "\n".join(log.splitlines()[-15:])
            raise RuntimeError(f"mm_plant exited with code {plant.returncode}:\n{tail}")

        def check_startup() -> None:
            if plant is not None and plant.poll() is not None:
                raise_plant_failed()
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise RuntimeError(
                    f"{what} did not come up in {STARTUP_TIMEOUT} s (see the logs in {out_dir})"
                )

        while not driver.planner_listening():
            check_startup()
            rclpy.spin_once(listener, timeout_sec=0.02)
        peers = ["mm_planner", *(n.split("/")[0] for n in topics.RESETS["supervisor"])]
        probes = {name: AsyncParameterClient(listener, name) for name in peers}
        if record:
            probes["mm_recorder"] = AsyncParameterClient(listener, "mm_recorder")
        _wait_until_heard(
            listener,
            {
                n: (c.services_are_ready, lambda c=c: c.list_parameters([], 1))
                for n, c in probes.items()
            },
            check_startup,
        )
        plant = _spawn("mm_sim.node.plant_node", _ros_args({}, plant_file), out_dir)
        what = "mm_plant"
        # (before sample 0 the reset is a no-op: "no amplifier was tripped")
        amplifier = clients[topics.RESET_AMPLIFIER]
        probe = {
            "mm_plant": (
                amplifier.service_is_ready,
                lambda: amplifier.call_async(Trigger.Request()),
            )
        }
        _wait_until_heard(listener, probe, check_startup)

        def on_feedback(data: bytes) -> None:
            if not origin:
                origin.append(feedback_stamp_from_cdr(data))

        def on_status(msg: Any) -> None:
            status = GoalStatus.from_msg(msg)
            if status is not None and not status.accepted:
                sys.stderr.write(f"\nmm_arm run --realtime: {status.summary()}\n")

        listener.create_subscription(
            DiagnosticArray, topics.GOAL_STATUS, on_status, qos_for(topics.GOAL_STATUS)
        )
        feedback = listener.create_subscription(
            JointState,
            topics.MOTOR_FEEDBACK,
            on_feedback,
            qos_for(topics.MOTOR_FEEDBACK),
            raw=True,
        )
        deadline = time.monotonic() + STARTUP_TIMEOUT
        shown = 0.0
        while plant.poll() is None:
            rclpy.spin_once(listener, timeout_sec=0.005)
            rclpy.spin_once(driver, timeout_sec=0)
            if not origin:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no feedback from mm_plant in {STARTUP_TIMEOUT} s")
                continue
            if feedback is not None:
                listener.destroy_subscription(feedback)
                feedback = None
            t = (listener.get_clock().now().nanoseconds - origin[0]) * 1e-9
            # An event due is held back until its receiver has matched (a goal published
            # before the planner's subscription is lost; a service call needs the service).
            while goals and t >= goals[0][0] and driver.planner_listening():
                points = goals.pop(0)[1]
                driver.send(
                    0.0, [GoalPoint(p.position, p.time_from_start, p.velocity) for p in points]
                )
            while payloads and t >= payloads[0][0] and params.services_are_ready():
                params.set_parameters([Parameter("payload_mass", value=payloads.pop(0)[1])])
            while (
                resets
                and t >= resets[0][0]
                and all(clients[n].service_is_ready() for n in topics.RESETS[resets[0][1]])
            ):
                for name in topics.RESETS[resets.pop(0)[1]]:
                    clients[name].call_async(Trigger.Request())
            if time.monotonic() - shown > 0.25:
                shown = time.monotonic()
                sys.stderr.write(f"\r{t:6.2f} / {scenario.duration:.2f} s (real time)")
        sys.stderr.write("\n")
        listener.destroy_node()
        driver.destroy_node()
        if plant.returncode != 0:
            raise_plant_failed()
    finally:
        rclpy.try_shutdown()
        started = [plant, *procs] if plant is not None else procs
        for proc in started:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for proc in started:
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    return bag
