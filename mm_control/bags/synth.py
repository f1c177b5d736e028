"""Write an in-memory closed-loop run as the bag the ROS graph's recorder would write (no ROS).

    write_run_bag(path, scenario, config)  ->  ClosedLoopResult

runs ``scenarios.run_scenario``-equivalent closed loop and, through its observer, writes every
period's messages with the rosbags typestore of ROS 2 Kilted (CDR) into a rosbag2 bag
(``Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)``): the topics, types, stamps and
log times of the graph in lockstep (log time = sim time of the sample, as the recorder's):

    /clock, plant/ground_truth, plant/diagnostics (10 Hz), motors/feedback,
    goal + trajectory (when a goal is planned), payload/mass_estimate,
    micro_motor/voltage_command, mm_tracking_controller/state,
    macro_motor/voltage_command, mm_balancing_controller/state

all under ``namespace`` except /clock. It exists so that bag analysis can be tested against the
in-memory run it came from, and benchmarked on large bags, without starting ROS; the recorder
(``mm_control.bags.writer``) is the real path. ``bench/bench_analysis.py`` writes one and times
the analysis on it.
"""

from __future__ import annotations

import dataclasses
import numbers
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mm_control.laws.controller_config import ControllerConfig, default_config
from mm_control.laws.planner import CubicPlan, ViaPoint
from mm_control.runs.closed_loop import ClosedLoopResult, LoopStep
from mm_control.runs.scenarios import DEG, Scenario, balance_point, pick_and_place, run_scenario
from mm_msgs_py import topics
from mm_msgs_py.messages import FEEDBACK_NAMES, GROUND_TRUTH_NAMES
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant
from mm_sim.node.diagnostics import physics_status, plant_statuses

TRACKING_STATE = "mm_tracking_controller/state"
BALANCING_STATE = "mm_balancing_controller/state"
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64 = "std_msgs/msg/Float64"
TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
DIAGNOSTIC_PERIOD = 0.1  # s of plant time, as mm_plant


def state_signals(state: Any) -> tuple[list[str], list[float]]:
    """(names, values) of a law state's numeric fields (what ``ControllerNode`` publishes)."""
    if state is None:
        return [], []
    pairs = [
        (f.name, getattr(state, f.name))
        for f in dataclasses.fields(state)
        if isinstance(getattr(state, f.name), numbers.Real)
    ]
    return [n for n, _ in pairs], [float(v) for _, v in pairs]


class RunBagWriter:
    """Observer for ``run_closed_loop`` that writes each ``LoopStep`` as the graph's messages."""

    def __init__(self, path: str | Path, namespace: str = "", typestore: Any = None) -> None:
        self.ts = typestore or get_typestore(Stores.ROS2_KILTED)
        t = self.ts.types
        self._Time = t["builtin_interfaces/msg/Time"]
        self._Duration = t["builtin_interfaces/msg/Duration"]
        self._Header = t["std_msgs/msg/Header"]
        self._JointState = t[JOINT_STATE]
        self._Float64 = t[FLOAT64]
        self._Clock = t["rosgraph_msgs/msg/Clock"]
        self._Traj = t[TRAJECTORY]
        self._Point = t["trajectory_msgs/msg/JointTrajectoryPoint"]
        self._DiagArray = t["diagnostic_msgs/msg/DiagnosticArray"]
        self._DiagStatus = t["diagnostic_msgs/msg/DiagnosticStatus"]
        self._KeyValue = t["diagnostic_msgs/msg/KeyValue"]
        ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
        self.namespace = ns
        self.writer = Writer(Path(path), version=9, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        self._conns: dict[str, Any] = {}
        self.counts: dict[str, int] = {}
        self._diag_every: int | None = None

    # --- plumbing ------------------------------------------------------------------------
    def topic(self, name: str) -> str:
        return name if name.startswith("/") else f"{self.namespace}/{name}"

    def write(self, name: str, msgtype: str, log_ns: int, msg: Any) -> None:
        topic = self.topic(name)
        conn = self._conns.get(topic)
        if conn is None:
            conn = self.writer.add_connection(topic, msgtype, typestore=self.ts)
            self._conns[topic] = conn
            self.counts[topic] = 0
        self.writer.write(conn, log_ns, self.ts.serialize_cdr(msg, msgtype))
        self.counts[topic] += 1

    def close(self) -> None:
        self.writer.close()

    def _time(self, ns: int) -> Any:
        sec, nsec = divmod(int(ns), 1_000_000_000)
        return self._Time(sec=sec, nanosec=nsec)

    def _duration(self, seconds: float) -> Any:
        sec, nsec = divmod(round(seconds * 1e9), 1_000_000_000)
        return self._Duration(sec=sec, nanosec=nsec)

    def _header(self, ns: int) -> Any:
        return self._Header(stamp=self._time(ns), frame_id="")

    def _joint_state(self, ns: int, names: Any, pos: Any, vel: Any = (), eff: Any = ()) -> Any:
        return self._JointState(
            header=self._header(ns),
            name=list(names),
            position=np.asarray(pos, dtype=np.float64),
            velocity=np.asarray(vel, dtype=np.float64),
            effort=np.asarray(eff, dtype=np.float64),
        )

    # --- one period ----------------------------------------------------------------------
    def __call__(self, step: LoopStep) -> None:
        gt, fb = step.ground_truth, step.feedback
        ns = gt.stamp_ns  # lockstep: the log time of everything in this period
        w = self.write
        w(topics.CLOCK, "rosgraph_msgs/msg/Clock", ns, self._Clock(clock=self._time(ns)))
        w(
            topics.GROUND_TRUTH,
            JOINT_STATE,
            ns,
            self._joint_state(ns, GROUND_TRUTH_NAMES, *gt.arrays()),
        )
        if self._diag_every is None:
            self._diag_every = max(1, round(DIAGNOSTIC_PERIOD / step.plant.period))
        if step.plant.step_index % self._diag_every == 0:
            w(
                topics.DIAGNOSTICS,
                "diagnostic_msgs/msg/DiagnosticArray",
                ns,
                self._diagnostics(step.plant, ns),
            )
        w(
            topics.MOTOR_FEEDBACK,
            JOINT_STATE,
            ns,
            self._joint_state(
                ns,
                FEEDBACK_NAMES,
                [float(fb.micro_counts), float(fb.macro_counts)],
                [fb.micro_velocity, fb.macro_velocity],
                [fb.micro_current, fb.macro_current],
            ),
        )
        plan = step.new_plan
        if plan is not None and (step.goal is not None or len(plan.knots) > 1):
            if step.goal is not None:
                w(topics.GOAL, TRAJECTORY, ns, self._goal(step.goal))
            w(topics.TRAJECTORY, TRAJECTORY, ns, self._trajectory(plan))
        w(topics.MASS_ESTIMATE, FLOAT64, ns, self._Float64(data=float(step.mass_estimate)))
        w(topics.MICRO_VOLTAGE_COMMAND, FLOAT64, ns, self._Float64(data=float(step.micro_voltage)))
        names, values = state_signals(step.micro_state)
        if names:
            w(TRACKING_STATE, JOINT_STATE, ns, self._joint_state(ns, names, values))
        w(topics.MACRO_VOLTAGE_COMMAND, FLOAT64, ns, self._Float64(data=float(step.macro_voltage)))
        names, values = state_signals(step.macro_state)
        if names:
            w(BALANCING_STATE, JOINT_STATE, ns, self._joint_state(ns, names, values))

    def _goal(self, points: tuple[ViaPoint, ...]) -> Any:
        msg = self._Traj(header=self._header(0), joint_names=[topics.LINK_JOINT], points=[])
        for p in points:
            vel = [] if p.velocity is None else [float(p.velocity)]
            msg.points.append(
                self._Point(
                    positions=np.array([p.position]),
                    velocities=np.array(vel, dtype=np.float64),
                    accelerations=np.array([], dtype=np.float64),
                    effort=np.array([], dtype=np.float64),
                    time_from_start=self._duration(p.time_from_start),
                )
            )
        return msg

    def _trajectory(self, plan: CubicPlan) -> Any:
        """As ``planner_node.plan_to_knots(plan).to_msg()``."""
        start = plan.knots[0].t
        msg = self._Traj(
            header=self._header(round(start * 1e9)), joint_names=[topics.LINK_JOINT], points=[]
        )
        for k in plan.knots:
            msg.points.append(
                self._Point(
                    positions=np.array([k.pos]),
                    velocities=np.array([k.vel]),
                    accelerations=np.array([k.acc]),
                    effort=np.array([], dtype=np.float64),
                    time_from_start=self._duration(k.t - start),
                )
            )
        return msg

    def _diagnostics(self, plant: JointPlant, ns: int) -> Any:
        """The amplifier, rating and hard-stop statuses ``mm_plant`` publishes, and its
        physics (every time: a synthetic bag is small)."""
        out = [
            self._DiagStatus(
                level=r.level,
                name=r.name,
                message=r.message,
                hardware_id="mm_arm",
                values=[self._KeyValue(key=k, value=v) for k, v in r.key_values()],
            )
            for r in [*plant_statuses(plant), physics_status(plant.params)]
        ]
        return self._DiagArray(header=self._header(ns), status=out)


def write_run_bag(
    path: str | Path,
    scenario: Scenario,
    config: ControllerConfig | None = None,
    *,
    seed: int = 0,
    namespace: str = "",
    plant_params: PlantParams | None = None,
) -> ClosedLoopResult:
    """Run ``scenario`` (as ``scenarios.run_scenario``) and write its messages to a bag at
    ``path`` (must not exist). Returns the in-memory result of the same run."""
    writer = RunBagWriter(path, namespace)
    try:
        return run_scenario(
            scenario,
            config or default_config(),
            seed=seed,
            plant_params=plant_params,
            observer=writer,
        )
    finally:
        writer.close()


def repeated_pick_and_place(cycles: int) -> Scenario:
    """``pick_and_place`` repeated: per 11 s cycle pick 2 kg, move to 40 deg, place, move to
    140 deg (then back via 40 deg in the next cycle). For long synthetic bags."""
    base = pick_and_place()
    goals, changes = [], []
    for c in range(cycles):
        t0 = 11.0 * c
        goals += [(t0 + 3.0, (ViaPoint(40 * DEG, 1.5),)), (t0 + 8.5, (ViaPoint(140 * DEG, 1.5),))]
        changes += [(t0 + 1.0, 2.0), (t0 + 6.5, 0.35)]
    return Scenario(
        name=f"pick_and_place_x{cycles}",
        initial=InitialConditions(
            link_angle=90 * DEG, nut_position=balance_point(0.35), payload_mass=0.35
        ),
        start_goal=(),
        duration=11.0 * cycles + 1.0,
        goals=tuple(goals),
        payload_changes=tuple(changes),
        phases=base.phases if cycles == 1 else (),
    )
