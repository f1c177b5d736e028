"""The whole lockstep graph in one process on one executor: plant, planner, both controllers.

    graph = LockstepGraph(chapter5_move(3.0), params_file="config/report_chapter5.yaml")
    result = graph.run()          # a ClosedLoopResult, as the ROS-free closed loop gives

Every node is the real one (``PlantNode``, ``PlannerNode``, ``TrackingNode``,
``BalancingNode``) talking over real topics (the per-sample ones between the nodes over the
intra-process bus, ``mm_msgs_py.intra_process``, unless ``intra_process=False``); the
controllers take their parameters from a real parameter file. The scenario's timed events go
in as a user would send them: goals are published on ``goal`` (header.stamp = the event time,
sent ``GOAL_LEAD`` s of plant time ahead so the plan is in place when it starts) and payload
changes are ``payload_mass`` parameter sets on the plant. The run is recorded in-process from
the plant's per-sample hook (ground truth) and the tracking node's state, paired by stamp.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectory

from mm_control.nodes.balancing_node import BalancingNode
from mm_control.nodes.planner_node import PlannerNode
from mm_control.nodes.tracking_node import TrackingNode
from mm_control.runs.closed_loop import ClosedLoopResult, hardware_limits
from mm_control.runs.scenario_run import GOAL_LEAD, plant_values
from mm_control.runs.scenarios import Scenario
from mm_msgs_py import topics
from mm_msgs_py.intra_process import LOCKSTEP_BUDGET, IntraProcess, enabled, subscriptions_on
from mm_msgs_py.messages import GoalPoint, goal_msg, ns_to_stamp
from mm_msgs_py.qos import qos_for
from mm_sim.model.plant import JointPlant
from mm_sim.node.plant_node import PlantNode

PUMP_PERIOD = 0.02  # s wall between reads of a pumped node (the recorder's queues hold 1 s)
EXECUTORS = ("events", "single")
TRACKING_ROW = ("reference", "mass_estimate")  # the tracking ~/state signals a run keeps


def make_executor(kind: str) -> Executor:
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"executor {kind!r} is not one of {EXECUTORS}")


class ScenarioDriver(Node):
    """Sends a scenario's goals on the ``goal`` topic, as a user would."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mm_scenario", **kwargs)
        self.goals = self.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))

    def planner_listening(self) -> bool:
        """Whether ``mm_planner`` has matched the goal topic (a goal sent before is lost)."""
        infos = self.get_subscriptions_info_by_topic(self.goals.topic_name)
        # The graph can name a subscription before this writer has matched it: a goal
        # published then is lost. Every subscription the graph knows must be matched.
        return any(info.node_name == "mm_planner" for info in infos) and (
            self.goals.get_subscription_count() >= len(infos)
        )

    def send(self, start: float, points: Sequence[GoalPoint]) -> None:
        msg = goal_msg(list(points))
        ns_to_stamp(round(start * 1e9), msg.header.stamp)
        self.goals.publish(msg)


class LockstepGraph:
    """Plant + planner + tracking + balancing (+ extra nodes) for one scenario."""

    def __init__(
        self,
        scenario: Scenario,
        params_file: str | None = None,
        seed: int = 0,
        namespace: str = "",
        executor: str = "events",
        plant_overrides: dict[str, Any] | None = None,
        controller_overrides: dict[str, Any] | None = None,
        extra_nodes: Sequence[Node | Callable[[], Node]] = (),
        intra_process: bool = True,
    ) -> None:
        """``extra_nodes``: nodes, or what builds them (built on the graph's intra-process bus,
        so a recorder there hears the per-sample topics without the middleware);
        ``intra_process``: False sends every topic between the nodes over the middleware."""
        self.scenario = scenario
        # (the same values as the ROS-free scenario_run.run_spec gives the model)
        plant_params = {
            "peer_timeout": 30.0,
            **plant_values(scenario, seed, plant_overrides or {}),
        }
        cli = ["--ros-args", "--params-file", params_file] if params_file else None
        sim_time = [Parameter("use_sim_time", value=True)]
        controller_params = sim_time + [
            Parameter(k, value=v) for k, v in (controller_overrides or {}).items()
        ]
        ns = {"namespace": namespace} if namespace else {}
        self.bus = IntraProcess(LOCKSTEP_BUDGET) if intra_process else None
        with enabled(self.bus) if self.bus else contextlib.nullcontext():
            self.planner = PlannerNode(parameter_overrides=sim_time, **ns)
            self.tracking = TrackingNode(cli_args=cli, parameter_overrides=controller_params, **ns)
            self.balancing = BalancingNode(
                cli_args=cli, parameter_overrides=controller_params, **ns
            )
            self.driver = ScenarioDriver(**ns)
            extras = [n if isinstance(n, Node) else n() for n in extra_nodes]
            # The plant starts once every feedback listener here is matched, so each gets
            # sample 0 itself (the same run then records the same stream).
            listeners = [self.planner, self.tracking, self.balancing, *extras]
            plant_params["min_feedback_subscribers"] = sum(
                subscriptions_on(n, topics.MOTOR_FEEDBACK) > 0 for n in listeners
            )
            self.plant = PlantNode(
                parameter_overrides=[Parameter(k, value=v) for k, v in plant_params.items()], **ns
            )
        self.nodes: list[Node] = [
            self.plant,
            self.planner,
            self.tracking,
            self.balancing,
            self.driver,
            *extras,
        ]
        if self.bus is not None:
            for node in self.nodes:
                self.bus.follow_clock(node)
            self.bus.on_backlog.append(self._wake_runner)
        self.executor = make_executor(executor)
        # A node with ``pump()`` (the recorder) is served by this runner instead of the
        # executor: its subscriptions are read in batches, at no executor cost per message.
        self._pumped = [n for n in self.nodes if callable(getattr(n, "pump", None))]
        for node in self.nodes:
            if node not in self._pumped:
                self.executor.add_node(node)
        self._last_pump = time.monotonic()
        self._wake = Future()  # completed when the plant holds a sample back or finishes
        self.plant.finish_callbacks.append(self._wake_runner)
        self._goals = [(0.0, scenario.start_goal)] if scenario.start_goal else []
        self._goals += list(scenario.goals)
        self._payloads = sorted(scenario.payload_changes)
        self._resets = sorted(scenario.resets)
        self._expected_plans = 1  # the planner's hold plan, made on the first feedback
        self._settled_on: Any = object()  # the planner's plan the controllers were seen with
        self._truth: list[tuple[int, tuple[float, ...]]] = []  # (step, the plant's truth_sample)
        self._tracking_rows: dict[int, tuple[float, float, float, float]] = {}
        self._state_index: list[int] | None = None
        self.plant.on_sample = self._on_sample
        self.wall_time = 0.0  # s wall of run(), start-up included
        self.lockstep_wall_time = 0.0  # s wall from sample 0 to the end (a speed measure)

    # --- events and recording (called by the plant before each sample) ----------------------
    def _plans_settled(self) -> bool:
        """Every goal sent so far is planned (or rejected) and the plan reached the
        controllers that follow it."""
        planner = self.planner
        if planner.plans_published + len(planner.rejected) < self._expected_plans:
            return False
        # Every controller node takes the plan (for its supervisor), not only the followers.
        # The latest plan, not a count: the topic keeps one message, so a plan replaced
        # before a controller took it is never received (seen: a hang a few runs in ten).
        latest = planner.last_trajectory
        if latest is self._settled_on:  # (only the planner makes plans: settled it stays)
            return True
        settled = all(f.last_trajectory == latest for f in (self.tracking, self.balancing))
        if settled:
            self._settled_on = latest
        return settled

    def _on_sample(self, plant: JointPlant) -> bool:
        t, period = plant.time, plant.period
        while self._goals and t >= max(self._goals[0][0] - GOAL_LEAD, period) - 1e-9:
            when, points = self._goals.pop(0)
            goal = [GoalPoint(p.position, p.time_from_start, p.velocity) for p in points]
            self.driver.send(max(when, t + period), goal)
            self._expected_plans += 1
        while self._payloads and t >= self._payloads[0][0] - 1e-9:
            mass = self._payloads.pop(0)[1]
            result = self.plant.set_parameters([Parameter("payload_mass", value=mass)])[0]
            if not result.successful:
                raise ValueError(f"payload change to {mass} kg refused: {result.reason}")
        while self._resets and t >= self._resets[0][0] - 1e-9:
            services = topics.RESETS[self._resets.pop(0)[1]]
            # the services' own code, called in-process
            if topics.RESET_AMPLIFIER in services:
                self.plant.reset_amplifiers()
            if topics.TRACKING_RESET_SUPERVISOR in services:
                self.tracking.reset_supervisor()
            if topics.BALANCING_RESET_SUPERVISOR in services:
                self.balancing.reset_supervisor()
        # (the plant's true numbers, turned into GroundTruth columns at the end: truth_columns)
        self._truth.append((plant.step_index, plant.truth_sample))
        # What the controllers said about the previous sample: the tracking ~/state and both
        # commands as sent (0 V when a supervisor zeroed them, not the law's last output).
        state = self.tracking.last_state
        if state.names:
            if self._state_index is None:
                self._state_index = [state.names.index(n) for n in TRACKING_ROW]
            values = state.values
            ref, mass = (values[i] for i in self._state_index)
            self._tracking_rows[state.stamp_ns] = (
                ref,
                mass,
                self.tracking.last_command,
                self.balancing.last_command,
            )
        # Sample k is held back until every plan asked for is out and in place, so a plan
        # (and its recording) lands at the same sample in every run: lockstep determinism.
        go_on = plant.step_index == 0 or self._plans_settled()
        if not go_on:
            self._wake_runner()  # the sample is held: the runner releases it (spin_once)
        return go_on

    def _wake_runner(self) -> None:
        if not self._wake.done():
            self._wake.set_result(True)

    # --- running -------------------------------------------------------------------------------
    def run(self, timeout: float = 600.0) -> ClosedLoopResult:
        """Run the scenario to its end; the recorded arrays (samples answered by both)."""
        wall0 = time.perf_counter()
        deadline = time.monotonic() + timeout
        while not self.plant.finished:
            if time.monotonic() > deadline:
                raise TimeoutError(f"scenario {self.scenario.name} did not finish in {timeout} s")
            # Each event may settle held plans: look after every one. With a pumped recorder
            # the slices measured slower (+50-60 % recording overhead against +21 %, cause
            # not found): event by event then.
            if self.plant.gated or self._pumped:
                self.spin_once(0.1)
            else:
                self._spin_slice()
        if self.bus is not None:
            self.bus.flush()  # (the last sample's messages, to the nodes that record them)
        end = time.perf_counter()
        self.wall_time = end - wall0
        self.lockstep_wall_time = end - self.plant.started_at
        return self._result()

    def spin_once(self, timeout: float = 0.1) -> None:
        """One executor step (or, when the bus cut a drain short, the drain's next part and
        an executor event if one is ready); then release a held-back sample once its plans
        are in place."""
        if not self._resumed_bus():
            self.executor.spin_once(timeout_sec=timeout)
        if self.plant.gated and self._plans_settled():
            self.plant.release_sample()
        self._pump()

    def _spin_slice(self) -> None:
        """Events until the plant holds a sample back or finishes, or PUMP_PERIOD passes,
        without returning to Python between them (spin_until_future_complete): cheaper than
        a spin_once per event, and the same events in the same order."""
        if not self._resumed_bus():
            self._wake = Future()  # (one a call: each call adds a done-callback to it)
            self.executor.spin_until_future_complete(self._wake, timeout_sec=PUMP_PERIOD)
        if self.plant.gated and self._plans_settled():
            self.plant.release_sample()
        self._pump()

    def _resumed_bus(self) -> bool:
        """If the bus cut a drain short: its next part, then a ready executor event if any."""
        if self.bus is None or not self.bus.backlog:
            return False
        self.bus.resume()
        self.executor.spin_once(timeout_sec=0.0)
        return True

    def _pump(self) -> None:
        now = time.monotonic()
        if self._pumped and now - self._last_pump > PUMP_PERIOD:
            self._last_pump = now
            for node in self._pumped:
                node.pump()

    def shutdown(self) -> None:
        # (a runner of its own, mm_arm run: the last sample's messages; only at the end, a
        # flush mid-run would run the lockstep on to the end without a budget)
        if self.bus is not None and self.plant.finished:
            self.bus.flush()
        for node in self.nodes:
            if node not in self._pumped:
                self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()

    def _result(self) -> ClosedLoopResult:
        period_ns = self.plant.plant.period_ns
        rows = self._tracking_rows
        kept = [(k, row) for k, row in self._truth if k * period_ns in rows]
        g = self.plant.plant.truth_columns(np.array([row for _, row in kept]))
        stamps = np.array([k * period_ns for k, _ in kept])
        trk = np.array([rows[int(ns)] for ns in stamps])
        p = self.plant.params
        lk = p.link
        balance_gain = lk.gravity * lk.link_length / (lk.spring_stiffness * lk.spring_radius)
        currents = np.column_stack((g["micro_current"], g["macro_current"]))
        torques = currents * np.array([p.micro.torque_constant, p.macro.torque_constant])
        return ClosedLoopResult(
            t=stamps * 1e-9,
            phi=g["link_angle"],
            phi_d=trk[:, 0],
            a=g["nut_position"],
            a_balance_of_estimate=trk[:, 1] * balance_gain,
            m_hat=trk[:, 1],
            m_true=g["payload_mass"],
            voltages=trk[:, 2:4],
            currents=currents,
            speeds=np.column_stack((g["micro_rate"], g["macro_rate"])),
            torques=torques,
            nut_speed=g["nut_rate"],
            **hardware_limits(self.plant.plant),
            wall_time=self.wall_time,
        )


def run_graph(scenario: Scenario, **kwargs: Any) -> ClosedLoopResult:
    """Build, run and tear down a LockstepGraph (rclpy must be initialised)."""
    if not rclpy.ok():
        raise RuntimeError("rclpy is not initialised")
    graph = LockstepGraph(scenario, **kwargs)
    try:
        return graph.run()
    finally:
        graph.shutdown()


__all__ = ["EXECUTORS", "GOAL_LEAD", "LockstepGraph", "ScenarioDriver", "run_graph"]
