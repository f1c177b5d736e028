"""A scenario file's run without ROS: ``run_spec(ScenarioSpec) -> ClosedLoopResult``.

The same system as ``mm_arm run`` (the lockstep graph of ``graph.LockstepGraph``), built from the
same inputs by the same code, without the transport:

* the plant: the ``mm_plant`` parameter values the graph gives the node (``plant_values``),
  turned into the model by the node's own ``plant_parameters.plant_config``;
* the controllers: the parameter file's values with the scenario's overrides, read as the
  controller nodes read their parameters (``ControllerConfig`` from the dotted names, the
  laws' model from ``model.*`` over the nominal model, counts with the nodes'
  ``counts_per_turn`` and the nominal gearing);
* the plans: the planner's first plan holds the *measured* link angle (the encoder counts of
  sample 0, as ``mm_planner`` makes it), and each goal starts when the graph's would
  (``goal_start``: a goal at t = 0 two periods later, the time the planner first hears it).

What the graph has and this loop has not: fault injection, resets and the safety
supervisors (a scenario with faults or resets is refused with ``ScenarioError``; a run the
supervisor would stop fails the tracking spec here instead). ``check_spec`` builds all of it
without running, so a sweep can refuse a bad case before anything runs.

runs: ROS-free (no rclpy import), like ``closed_loop`` and ``scenario_file``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mm_control.laws.controller_config import (
    ControllerConfig,
    ControllerPair,
    build_controllers,
    controller_config_from_values,
    controller_file_values,
    nominal_model,
)
from mm_control.laws.planner import CubicPlan, PlannerLimits, PlanningError, ViaPoint, replan
from mm_control.runs.closed_loop import ClosedLoopResult, run_closed_loop
from mm_control.runs.scenario_file import MODEL_PREFIX, ScenarioError, ScenarioSpec
from mm_control.runs.scenarios import Scenario
from mm_msgs_py.dotted import config_from_values
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant
from mm_sim.model.plant_parameters import (
    PARAMETERS,
    PHYSICS,
    plant_config,
    typed_value,
    unknown_physics,
)

GOAL_LEAD = 0.05  # s of plant time between sending a goal and its start (the lockstep graph)
# controller node parameters that are no field of ControllerConfig
NODE_ONLY = ("control_period", "counts_per_turn", "max_feedback_age", "state_decimation")


def plant_values(scenario: Scenario, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    """The ``mm_plant`` parameter values of a scenario (what the lockstep graph sets)."""
    init = scenario.initial
    return {
        "payload_mass": init.payload_mass,
        "initial_link_angle": init.link_angle,
        "initial_nut_position": init.nut_position,
        "duration": scenario.duration,
        "seed": seed,
        **overrides,
    }


def plant_model(values: dict[str, Any]) -> tuple[PlantParams, InitialConditions]:
    """The model the plant node builds from these parameter values (the rest: defaults)."""
    unknown_physics(values)
    full = {name: default for name, (default, _) in PARAMETERS.items()}
    full.update(PHYSICS)
    full.update(values)
    typed = {name: typed_value(name, full[name]) for name in PARAMETERS}
    typed.update({name: full[name] for name in PHYSICS})
    return plant_config(typed)


@dataclass(frozen=True)
class ControllerSetup:
    """What both controller nodes read from their parameters."""

    config: ControllerConfig
    model: PlantParams  # what the laws believe the arm is
    transmission: Transmission  # the nodes' counts -> angles


_FILE_VALUES: dict[tuple[str, int, int], dict[str, Any]] = {}


def _file_values(path: Path) -> dict[str, Any]:
    """``controller_file_values``, parsed once per file version (a sweep builds every case
    from the same few files; the YAML parse is most of building one)."""
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    if key not in _FILE_VALUES:
        _FILE_VALUES[key] = controller_file_values(path)
    return _FILE_VALUES[key]


def controller_values(spec: ScenarioSpec) -> dict[str, Any]:
    """The controllers' dotted parameter values: the file's, then the scenario's overrides."""
    return {**_file_values(spec.controller_config), **spec.controller_overrides}


def controller_setup(values: dict[str, Any]) -> ControllerSetup:
    """The configuration, model and transmission the controller nodes make of ``values``."""
    model_values = {k: v for k, v in values.items() if k.startswith(MODEL_PREFIX)}
    unknown_physics(model_values, prefix=MODEL_PREFIX)
    config_values = {
        k: v for k, v in values.items() if not k.startswith(MODEL_PREFIX) and k not in NODE_ONLY
    }
    config = controller_config_from_values(config_values)
    model = config_from_values(nominal_model(), model_values, prefix=MODEL_PREFIX)
    transmission = Transmission(counts_per_turn=values.get("counts_per_turn", 512))
    return ControllerSetup(config, model, transmission)


def goal_start(when: float, period: float) -> float:
    """The plant time at which the lockstep graph's plan for a goal event at ``when`` starts.

    The graph sends a goal at the first sample at or after ``when - GOAL_LEAD`` (never at
    sample 0, before the planner has its first feedback) stamped ``max(when, that sample +
    one period)``: ``when`` itself, except for goals in the first ``GOAL_LEAD`` s."""
    due = max(when - GOAL_LEAD, period) - 1e-9
    k = max(0, math.ceil(due / period))
    while k * period < due:  # (rounding: the first sample with t >= due, as the graph tests)
        k += 1
    while k > 0 and (k - 1) * period >= due:
        k -= 1
    return max(when, k * period + period)


@dataclass
class SpecSetup:
    """A scenario spec, built: the plant, the laws, the plans and events to run them with."""

    plant: JointPlant
    controllers: ControllerSetup
    pair: ControllerPair
    hold: CubicPlan
    goals: list[tuple[float, tuple[ViaPoint, ...]]]
    true_params: PlantParams


def build_spec(spec: ScenarioSpec) -> SpecSetup:
    """Plant, controllers, first plan and goal times of ``spec`` (``ScenarioError`` if the
    ROS-free loop cannot run it or a value is refused)."""
    sc = spec.scenario
    if sc.faults or sc.resets:
        raise ScenarioError(
            f"{sc.name}: faults and resets need the ROS graph (mm_arm run); the ROS-free "
            "closed loop runs neither"
        )
    try:
        params, initial = plant_model(plant_values(sc, spec.seed, spec.plant_overrides))
        controllers = controller_setup(controller_values(spec))
    except (ParameterError, ValueError, OSError) as err:
        raise ScenarioError(f"{sc.name}: {err}") from None
    plant = JointPlant(params, initial, seed=spec.seed)
    pair = build_controllers(controllers.config, controllers.model)
    # mm_planner: the first plan holds the angle of sample 0's counts (its own 512 cpt)
    phi0 = Transmission().link_angle_from_counts(plant.feedback.micro_counts)
    hold = CubicPlan.hold(0.0, phi0)
    period = params.control_period
    events = ([(0.0, sc.start_goal)] if sc.start_goal else []) + list(sc.goals)
    goals = [(goal_start(t, period), tuple(points)) for t, points in events]
    plan = hold
    for t, points in goals:  # as the planner will: a goal it would reject is an error now
        try:
            plan = replan(plan, t, points, PlannerLimits())
        except PlanningError as err:
            raise ScenarioError(f"{sc.name}: the goal at t = {t:g} s: {err}") from None
    return SpecSetup(plant, controllers, pair, hold, goals, params)


def check_spec(spec: ScenarioSpec) -> PlantParams:
    """Build ``spec`` as ``run_spec`` would, without running; the plant's true physics."""
    return build_spec(spec).true_params


def run_spec(spec: ScenarioSpec, observer: Any = None) -> ClosedLoopResult:
    """Run ``spec`` in the ROS-free closed loop (``observer`` as in ``run_closed_loop``)."""
    return run_built(spec, build_spec(spec), observer)


def run_built(spec: ScenarioSpec, s: SpecSetup, observer: Any = None) -> ClosedLoopResult:
    """Run the ``build_spec`` of ``spec`` (once: the plant and laws keep their state)."""
    return run_closed_loop(
        s.plant,
        s.hold,
        s.pair.micro,
        s.pair.macro,
        spec.scenario.duration,
        measurement=s.controllers.config.measurement,
        payload_changes=spec.scenario.payload_changes,
        goals=s.goals,
        limits=PlannerLimits(),
        observer=observer,
        transmission=s.controllers.transmission,
    )


__all__ = [
    "GOAL_LEAD",
    "ControllerSetup",
    "SpecSetup",
    "build_spec",
    "check_spec",
    "controller_setup",
    "controller_values",
    "goal_start",
    "plant_model",
    "plant_values",
    "run_built",
    "run_spec",
]
