"""``mm_arm run --realtime``: the same nodes as separate processes, on the wall clock.

Starts ``mm_plant`` (mode realtime, the scenario's plant parameters), ``mm_planner``, both
controllers (the scenario's controller parameter file) and, when recording, ``mm_recorder``,
each as its own process with ``--ros-args``; this process drives the scenario's events on the
plant's clock (goals on ``goal``, payload changes as ``payload_mass`` parameter sets on the
plant through its parameter service, resets as calls of the reset services; faults are the
plant's ``faults`` parameter), waits for the plant to reach the scenario's duration,
then stops every process it started with SIGINT (by PID) and waits for each to exit.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from mm_control.scenario_file import ScenarioSpec

STARTUP_TIMEOUT = 30.0  # s for the plant's first sample to arrive
REALTIME_MAX_FEEDBACK_AGE = 0.02  # s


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


def run_realtime(spec: ScenarioSpec, out_dir: Path, record: bool = True) -> Path | None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from std_srvs.srv import Trigger

    from mm_control.graph import ScenarioDriver
    from mm_msgs_py import topics
    from mm_msgs_py.messages import GoalPoint
    from mm_msgs_py.qos import qos_for

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    out_dir.mkdir(parents=True, exist_ok=True)
    scenario = spec.scenario
    init = scenario.initial
    plant_params = {
        "mode": "realtime",
        "payload_mass": init.payload_mass,
        "initial_link_angle": init.link_angle,
        "initial_nut_position": init.nut_position,
        "duration": scenario.duration,
        "seed": spec.seed,
        # sample 0 waits for every feedback listener: planner, both controllers and the
        # recorder, so none misses the start
        "min_feedback_subscribers": 3 + int(record),
        **spec.plant_overrides,
    }
    bag = out_dir / "bag" if record else None
    procs: list[subprocess.Popen] = []
    if bag is not None:
        procs.append(_spawn("mm_msgs_py.recorder_node", _ros_args({"output": str(bag)}), out_dir))
    procs.append(_spawn("mm_control.planner_node", _ros_args({}), out_dir))
    for module in ("mm_control.tracking_node", "mm_control.balancing_node"):
        # (a backlog after a stall is not answered: see ControllerNode._stale)
        args = _ros_args({"max_feedback_age": REALTIME_MAX_FEEDBACK_AGE}, spec.controller_config)
        procs.append(_spawn(module, args, out_dir))
    # A parameter file, not -p: a value such as the faults list may span lines, and rcl's
    # command-line parser refuses that.
    plant_file = out_dir / "plant_params.yaml"
    plant_file.write_text(yaml.safe_dump({"/**": {"ros__parameters": plant_params}}))
    plant: subprocess.Popen | None = None
    rclpy.init()
    try:
        driver = ScenarioDriver()
        # Plant time is the node clock less the plant's t = 0, which its timing status gives
        # (10 Hz): no per-sample subscription here, one process fewer to wake each period
        # on a machine where the controllers' answers are already late.
        origin: list[int] = []

        def on_diagnostics(msg: DiagnosticArray) -> None:
            timing = [st for st in msg.status if st.name == topics.TIMING_STATUS]
            values = {kv.key: kv.value for st in timing for kv in st.values}
            if not origin and int(values.get(topics.TIME_ORIGIN_KEY, "0")):
                origin.append(int(values[topics.TIME_ORIGIN_KEY]))

        listener = Node("mm_realtime_driver")
        listener.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, on_diagnostics, qos_for(topics.DIAGNOSTICS)
        )
        params = AsyncParameterClient(listener, "mm_plant")
        goals = ([(0.0, scenario.start_goal)] if scenario.start_goal else []) + list(
            scenario.goals
        )
        payloads = list(scenario.payload_changes)
        resets = sorted(scenario.resets)
        clients = {name: listener.create_client(Trigger, name) for name in topics.RESETS["all"]}
        # The plant (and with it plant time) starts only once this driver hears the planner
        # and the controllers' reset services: an event then goes out at its time.
        deadline = time.monotonic() + STARTUP_TIMEOUT
        supervisors = [clients[name] for name in topics.RESETS["supervisor"]]
        while not (driver.planner_listening() and all(c.service_is_ready() for c in supervisors)):
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise RuntimeError(
                    "the planner or a controller did not come up in "
                    f"{STARTUP_TIMEOUT} s (see the logs in {out_dir})"
                )
            rclpy.spin_once(listener, timeout_sec=0.02)
        plant = _spawn("mm_sim.plant_node", _ros_args({}, plant_file), out_dir)
        deadline = time.monotonic() + STARTUP_TIMEOUT
        shown = 0.0
        while plant.poll() is None:
            rclpy.spin_once(listener, timeout_sec=0.005)
            rclpy.spin_once(driver, timeout_sec=0)
            if not origin:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"no timing status from mm_plant in {STARTUP_TIMEOUT} s")
                continue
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
            log = (out_dir / "plant_node.log").read_text(errors="replace").strip()
            tail = "\n".join(log.splitlines()[-15:])
            raise RuntimeError(f"mm_plant exited with code {plant.returncode}:\n{tail}")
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
