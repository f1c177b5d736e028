"""One case of a sweep as a scenario: ``build_case(sweep, case) -> BuiltCase`` (its
``ScenarioSpec`` and the input columns of its row).

A case starts from the base scenario spec and sets each of its axes: shorthands on the
scenario (payload, start and goal angles, move time, electrical model, seed, initial
estimate, controller file), ``plant.*`` on the plant's parameters, ``controller.*`` /
``model.*`` on the controllers' overrides. A relative factor multiplies the base value: for a
plant parameter the base scenario's (or the default physics), for a controller parameter
the case's controller file with the base scenario's overrides (or the built-in default).
``check_all`` builds every case as the run will (plant, controllers, plans: the ROS-free
runner's ``check_spec``), so a value no case can run is an error before the first starts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from mm_control.laws.controller_config import default_config, nominal_model
from mm_control.laws.planner import ViaPoint
from mm_control.runs.scenario_file import MODEL_PREFIX, ScenarioError, ScenarioSpec
from mm_control.runs.scenario_run import check_spec, controller_values
from mm_control.sweeps.axes import AxisKind, SweepError, check_value
from mm_control.sweeps.sweep_file import (
    Case,
    SweepSpec,
    controller_file,
    goal_events,
    iter_cases,
)
from mm_msgs_py.dotted import flatten
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import PARAMETERS, PHYSICS, physics_values

# the controller nodes' own parameters (not in ControllerConfig) and their defaults
NODE_DEFAULTS = {
    "control_period": 0.001,
    "counts_per_turn": 512,
    "max_feedback_age": 0.02,
    "state_decimation": 1,
}
# the base scenario's initial conditions that a plant key overrides
INITIAL_FIELDS = {"initial_link_angle": "link_angle", "initial_nut_position": "nut_position"}


@dataclass(frozen=True)
class BuiltCase:
    spec: ScenarioSpec
    inputs: dict[str, Any]  # the row's input columns (relative axes: value and factor)


def _scaled(points: tuple[ViaPoint, ...], move_time: float) -> tuple[ViaPoint, ...]:
    """The goal's points with the move taking ``move_time`` (via times and speeds scaled)."""
    f = move_time / points[-1].time_from_start
    return tuple(
        ViaPoint(p.position, p.time_from_start * f, None if p.velocity is None else p.velocity / f)
        for p in points
    )


def _shifted(point: ViaPoint, shift_deg: float) -> ViaPoint:
    """The point ``shift_deg`` higher, in degrees rounded to 1e-9 (so 145 + 5 is the 150 deg
    limit itself, not a rounding error beyond it)."""
    deg = round(math.degrees(point.position) + shift_deg, 9)
    return replace(point, position=math.radians(deg))


def _plant_base(spec: ScenarioSpec, key: str) -> float:
    if key in PHYSICS:
        return float(physics_values(spec.plant_overrides)[key])
    if key in spec.plant_overrides:
        return float(spec.plant_overrides[key])
    if key in INITIAL_FIELDS:
        return float(getattr(spec.scenario.initial, INITIAL_FIELDS[key]))
    return float(PARAMETERS[key][0])


def _controller_base(values: dict[str, Any], key: str) -> float:
    if key in values:
        return float(values[key])
    if key.startswith(MODEL_PREFIX):
        return float(flatten(nominal_model())[key[len(MODEL_PREFIX) :]])
    if key in NODE_DEFAULTS:
        return float(NODE_DEFAULTS[key])
    return float(flatten(default_config())[key])


def _absolute(kind: AxisKind, factor: float, base: float) -> Any:
    return check_value(kind, factor * base, f"{kind.name} = {factor:g} x {base:g}")


def build_case(sweep: SweepSpec, case: Case) -> BuiltCase:
    """The case's scenario spec and input columns (``SweepError`` naming a bad value)."""
    base = sweep.base
    sc = base.scenario
    plant = dict(base.plant_overrides)
    controller = dict(base.controller_overrides)
    config_path, seed, initial = base.controller_config, base.seed, sc.initial
    goals = goal_events(base)
    values = dict(case.values)
    if "controller_config" in values:  # first: relative controller values are the file's
        config_path = controller_file(values["controller_config"], sweep.source)
    inputs: dict[str, Any] = {}
    file_values: dict[str, Any] | None = None
    for name, value in case.values:
        kind = sweep.axis(name).kind
        relative = sweep.axis(name).relative
        if relative:
            inputs[f"{name}_factor"] = value
        if kind.target == "plant":
            if relative:
                value = _absolute(kind, value, _plant_base(base, kind.key))
            plant[kind.key] = value
            if kind.key in INITIAL_FIELDS:
                initial = replace(initial, **{INITIAL_FIELDS[kind.key]: float(value)})
        elif kind.target == "controller":
            if relative:
                if file_values is None:
                    file_values = controller_values(replace(base, controller_config=config_path))
                value = _absolute(kind, value, _controller_base(file_values, kind.key))
            controller[kind.key] = value
        elif name == "payload":
            plant["payload_mass"] = value
            initial = replace(initial, payload_mass=value)
        elif name in ("start_deg", "angle_deg"):
            shift = value - math.degrees(initial.link_angle)
            plant["initial_link_angle"] = math.radians(value)
            initial = replace(initial, link_angle=math.radians(value))
            if name == "angle_deg":
                goals = [(t, tuple(_shifted(p, shift) for p in points)) for t, points in goals]
        elif name == "electrical_model":
            plant["electrical_model"] = value
        elif name == "seed":
            seed = value
        elif name == "initial_estimate":
            controller["initial_mass_estimate"] = value
        elif name == "move_time":
            goals = [(t, _scaled(points, value)) for t, points in goals]
        elif name == "goal_deg":
            (t, (point,)) = goals[0]
            goals = [(t, (replace(point, position=math.radians(value)),))]
        inputs[name] = value
    start_goal: tuple[ViaPoint, ...] = ()
    if sc.start_goal:
        start_goal, goals = goals[0][1], goals[1:]
    scenario = replace(
        sc,
        name=f"{sweep.name}_{case.case_id}",
        initial=initial,
        start_goal=start_goal,
        goals=tuple(goals),
    )
    spec = replace(
        base,
        scenario=scenario,
        seed=seed,
        controller_config=config_path,
        plant_overrides=plant,
        controller_overrides=controller,
    )
    return BuiltCase(spec, inputs)


def true_physics(built: BuiltCase) -> PlantParams:
    """The case's plant as built (ScenarioError if it cannot be)."""
    return check_spec(built.spec)


def check_all(sweep: SweepSpec) -> int:
    """Build every case (not run): ``SweepError`` naming the first that cannot be; the count."""
    n = 0
    for case in iter_cases(sweep):
        try:
            true_physics(build_case(sweep, case))
        except (ScenarioError, SweepError) as err:
            shown = ", ".join(f"{k} = {v!r}" for k, v in case.values)
            raise SweepError(f"case {case.index} ({shown}): {err}") from None
        n += 1
    if n == 0:
        raise SweepError(f"empty sweep: {sweep.source} gives no case")
    return n


__all__ = [
    "BuiltCase",
    "build_case",
    "check_all",
    "controller_file",
    "true_physics",
]
