"""Scenario files: what to run, as YAML, validated before anything starts.

    name: pick_and_place
    duration: 12.0                      # s of plant time
    seed: 0                             # sensor-noise seed
    controller_config: controllers.yaml # a file in config/ (or a path relative to this file)
    plant:                              # mm_plant parameters (SI units), see config/plant.yaml
      payload_mass: 0.35
      initial_link_angle_deg: 90        # degrees; or initial_link_angle [rad]
      initial_nut_position: 0.0322      # m; or "balance" = the payload's balance point
      physics:                          # any physical parameter, by its dotted name
        link.spring_stiffness: 511.2    #   (the plant's; the controllers keep their model)
        micro.coulomb_friction: 0.0005
    controller:                         # controller parameters over the file's
      model.link.spring_stiffness: 568  #   what the controllers believe (model mismatch)
    events:                             # in time order
      - {t: 1.0, payload: 2.0}                      # pick / place [kg]
      - {t: 3.0, goal_deg: 40, duration: 1.5}      # cubic move, at rest at the end
      - {t: 8.5, points: [{deg: 100, t: 1.0}, {deg: 140, t: 2.0}]}   # via points
      - {t: 9.0, fault: encoder_glitch, motor: micro, counts: 400}  # see mm_sim.model.faults
      - {t: 9.5, reset: supervisor}               # amplifier | supervisor | all
    record:
      enabled: true
      topics: []                        # empty = every topic of the graph
      topic_regex: ""

An unknown key, a value of the wrong type or out of range, or an impossible event (a goal
outside 30..150 deg, a non-positive duration, times out of order, an event after the end)
raises ``ScenarioError`` naming it. Fault events become the plant's ``faults`` parameter (so
every runner injects them at the same plant time); resets call ``~/reset_amplifier`` on the
plant and/or ``~/reset_supervisor`` on both controllers.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mm_control.laws.planner import CubicPlan, PlannerLimits, PlanningError, ViaPoint, replan
from mm_control.runs.scenarios import Scenario
from mm_msgs_py import topics
from mm_msgs_py.validation import ParameterError
from mm_sim.model.faults import Fault, fault_from_mapping
from mm_sim.model.params import InitialConditions, LinkParams, PlantParams
from mm_sim.model.plant_parameters import PARAMETERS as PLANT_PARAMETERS
from mm_sim.model.plant_parameters import PHYSICS

MODEL_PREFIX = "model."  # the controllers' model: model.<dotted physics name>


def config_dir() -> Path:
    """The package's config/ folder: the source tree's, else the installed share/mm_arm."""
    source = Path(__file__).resolve().parents[2] / "config"
    if source.is_dir():
        return source
    installed = Path(sys.prefix) / "share" / "mm_arm" / "config"
    if installed.is_dir():
        return installed
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("mm_arm")) / "config"
    except Exception:
        return source


CONFIG_DIR = config_dir()
TOP_KEYS = {
    "name",
    "duration",
    "seed",
    "controller_config",
    "controller",
    "plant",
    "events",
    "record",
    "variants",
}
VARIANT_KEYS = {"name", "controller_config", "controller"}
RECORD_KEYS = {"enabled", "topics", "topic_regex"}
PLANT_EXTRA_KEYS = {"initial_link_angle_deg"}
# set by the runner (faults: from the events), not the file
CONTROLLED_PLANT_KEYS = {"duration", "seed", "mode", "faults", "inject_fault"}
RESETS = tuple(topics.RESETS)  # ("amplifier", "supervisor", "all")


class ScenarioError(ValueError):
    """A scenario file that cannot be run; the message names the key."""


@dataclass(frozen=True)
class RecordSpec:
    enabled: bool = True
    topics: tuple[str, ...] = ()
    topic_regex: str = ""


@dataclass(frozen=True)
class ScenarioSpec:
    """A validated scenario file."""

    scenario: Scenario
    seed: int
    controller_config: Path
    plant_overrides: dict[str, Any] = field(default_factory=dict)
    record: RecordSpec = field(default_factory=RecordSpec)
    source: Path | None = None
    controller_overrides: dict[str, Any] = field(default_factory=dict)
    variants: tuple[ScenarioSpec, ...] = ()  # runs of the same scenario with other controllers


def _number(where: str, value: Any, low: float = -math.inf, high: float = math.inf) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where} must be a finite number, got {value!r}")
    if not low <= value <= high:
        raise ScenarioError(f"{where} = {value!r} is outside [{low}, {high}]")
    return float(value)


def _keys(where: str, mapping: Any, allowed: set[str]) -> dict[str, Any]:
    if not isinstance(mapping, dict):
        raise ScenarioError(f"{where} must be a mapping, got {type(mapping).__name__}")
    unknown = sorted(set(mapping) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")
    return mapping


def _plant(raw: Any) -> tuple[InitialConditions, dict[str, Any]]:
    allowed = (set(PLANT_PARAMETERS) - CONTROLLED_PLANT_KEYS) | PLANT_EXTRA_KEYS
    plant = dict(_keys("plant", raw or {}, allowed | {"physics"}))
    physics = _physics("plant.physics", plant.pop("physics", None) or {}, PlantParams())
    if "initial_link_angle_deg" in plant:
        if "initial_link_angle" in plant:
            raise ScenarioError("plant: give initial_link_angle or initial_link_angle_deg")
        deg = _number("plant.initial_link_angle_deg", plant.pop("initial_link_angle_deg"), 0, 180)
        plant["initial_link_angle"] = math.radians(deg)
    mass = _number("plant.payload_mass", plant.get("payload_mass", 2.0), 0.0, 5.0)
    plant["payload_mass"] = mass
    if plant.get("initial_nut_position") == "balance":
        plant["initial_nut_position"] = LinkParams().balance_point(mass)
    for name, value in plant.items():  # types as the node declares them
        default = PLANT_PARAMETERS[name][0]
        if isinstance(default, float):
            plant[name] = _number(f"plant.{name}", value)
        elif isinstance(default, int) and (isinstance(value, bool) or not isinstance(value, int)):
            raise ScenarioError(f"plant.{name} must be an integer, got {value!r}")
        elif isinstance(default, str) and not isinstance(value, str):
            raise ScenarioError(f"plant.{name} must be a string, got {value!r}")
    try:
        initial = InitialConditions(
            link_angle=plant.get("initial_link_angle", PLANT_PARAMETERS["initial_link_angle"][0]),
            nut_position=plant.get(
                "initial_nut_position", PLANT_PARAMETERS["initial_nut_position"][0]
            ),
            payload_mass=mass,
        )
    except ValueError as err:
        raise ScenarioError(f"plant: {err}") from None
    return initial, {**plant, **physics}


def _physics(where: str, raw: Any, base: PlantParams) -> dict[str, Any]:
    """Dotted physics parameters (``link.spring_stiffness: 511.2``), checked by name and by
    the model's dataclasses (range, consistency: stops that cross are an error)."""
    from mm_msgs_py.dotted import config_from_values

    values = dict(_keys(where, raw, set(PHYSICS)))
    for name, value in values.items():
        _number(f"{where}.{name}", value)
    try:
        config_from_values(base, values)
    except ValueError as err:
        raise ScenarioError(f"{where}: {err}") from None
    return values


def _goal_points(where: str, event: dict[str, Any], limits: PlannerLimits) -> tuple[ViaPoint, ...]:
    if "goal_deg" in event:
        _keys(where, event, {"t", "goal_deg", "duration"})
        if "duration" not in event:
            raise ScenarioError(f"{where}: a goal_deg event needs a duration [s]")
        raw = [{"deg": event["goal_deg"], "t": event["duration"]}]
    else:
        _keys(where, event, {"t", "points"})
        raw = event["points"]
        if not isinstance(raw, list) or not raw:
            raise ScenarioError(f"{where}.points must be a non-empty list")
    points, previous = [], 0.0
    lo, hi = math.degrees(limits.min_angle), math.degrees(limits.max_angle)
    for i, p in enumerate(raw):
        p = _keys(f"{where}.points[{i}]", p, {"deg", "t", "velocity_deg_s"})
        deg = _number(f"{where}.points[{i}].deg", p.get("deg"))
        if not lo <= deg <= hi:
            raise ScenarioError(
                f"{where}: target {deg} deg is outside the link range {lo:g}..{hi:g} deg"
            )
        t = _number(f"{where}.points[{i}].t", p.get("t"))
        if t <= previous:
            raise ScenarioError(f"{where}: point {i} duration {t - previous:g} s is not positive")
        previous = t
        vel = p.get("velocity_deg_s")
        velocity = None if vel is None else math.radians(_number(f"{where}.velocity_deg_s", vel))
        points.append(ViaPoint(math.radians(deg), t, velocity))
    return tuple(points)


def load_scenario(path: str | Path) -> ScenarioSpec:
    """Read and validate a scenario file (see the module docstring)."""
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ScenarioError(f"{path}: {err}") from None
    raw = _keys(str(path), raw, TOP_KEYS)
    duration = _number("duration", raw.get("duration"), 1e-3, 1e5)
    seed = raw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ScenarioError(f"seed must be an integer, got {seed!r}")
    initial, plant = _plant(raw.get("plant"))
    limits = PlannerLimits()
    goals, payloads, last_t = [], [], 0.0
    faults: list[Fault] = []
    resets: list[tuple[float, str]] = []
    events = raw.get("events") or []
    if not isinstance(events, list):
        raise ScenarioError("events must be a list")
    for i, event in enumerate(events):
        where = f"events[{i}]"
        if not isinstance(event, dict) or "t" not in event:
            raise ScenarioError(f"{where} must be a mapping with a time 't' [s]")
        t = _number(f"{where}.t", event["t"], 0.0, duration)
        if t < last_t:
            raise ScenarioError(f"{where}: t = {t} s is before the previous event ({last_t} s)")
        last_t = t
        if "payload" in event:
            _keys(where, event, {"t", "payload"})
            payloads.append((t, _number(f"{where}.payload", event["payload"], 0.0, 5.0)))
        elif "goal_deg" in event or "points" in event:
            goals.append((t, _goal_points(where, event, limits)))
        elif "fault" in event:
            try:
                faults.append(fault_from_mapping(event, where))
            except ParameterError as err:
                raise ScenarioError(str(err)) from None
        elif "reset" in event:
            _keys(where, event, {"t", "reset"})
            if event["reset"] not in RESETS:
                raise ScenarioError(f"{where}.reset = {event['reset']!r} is not one of {RESETS}")
            resets.append((t, str(event["reset"])))
        else:
            raise ScenarioError(
                f"{where}: an event needs 'payload', 'goal_deg', 'points', 'fault' or 'reset'"
            )
    name = raw.get("name", path.stem)
    config = raw.get("controller_config", "controllers.yaml")
    config_path = _resolve(config, path)
    record_raw = _keys("record", raw.get("record") or {}, RECORD_KEYS)
    record = RecordSpec(
        enabled=bool(record_raw.get("enabled", True)),
        topics=tuple(record_raw.get("topics") or ()),
        topic_regex=str(record_raw.get("topic_regex") or ""),
    )
    _check_plans(initial.link_angle, goals, limits)
    start_goal: tuple[ViaPoint, ...] = ()
    if goals and goals[0][0] == 0.0:
        start_goal = goals.pop(0)[1]
    scenario = Scenario(
        name=str(name),
        initial=initial,
        start_goal=start_goal,
        duration=duration,
        goals=tuple(goals),
        payload_changes=tuple(payloads),
        faults=tuple(faults),
        resets=tuple(resets),
    )
    if faults:
        plant["faults"] = yaml.safe_dump([dataclasses.asdict(f) for f in faults])
    overrides = _controller_overrides("controller", raw.get("controller"))
    _check_controller(config_path, overrides, "controller")
    if record.topic_regex:
        try:
            re.compile(record.topic_regex)
        except re.error as err:
            raise ScenarioError(
                f"record.topic_regex = {record.topic_regex!r} is not a valid regex: {err}"
            ) from None
    spec = ScenarioSpec(scenario, seed, config_path, plant, record, path, overrides)
    variants = []
    raw_variants = raw.get("variants") or []
    if not isinstance(raw_variants, list):
        raise ScenarioError("variants must be a list")
    for i, v in enumerate(raw_variants):
        v = _keys(f"variants[{i}]", v, VARIANT_KEYS)
        if not isinstance(v.get("name"), str) or not v["name"]:
            raise ScenarioError(f"variants[{i}] needs a name")
        variant = dataclasses.replace(
            spec,
            scenario=dataclasses.replace(scenario, name=f"{scenario.name}_{v['name']}"),
            controller_config=_resolve(v.get("controller_config", config), path),
            controller_overrides={
                **overrides,
                **_controller_overrides(f"variants[{i}].controller", v.get("controller")),
            },
        )
        _check_controller(
            variant.controller_config, variant.controller_overrides, f"variants[{i}]"
        )
        variants.append(variant)
    return dataclasses.replace(spec, variants=tuple(variants))


def _controller_overrides(where: str, raw: Any) -> dict[str, Any]:
    """Controller parameters (dotted names, as in config/controllers.yaml), checked by name."""
    from mm_control.laws.controller_config import default_config
    from mm_msgs_py.dotted import flatten

    known = set(flatten(default_config())) | {
        "control_period",
        "counts_per_turn",
        "max_feedback_age",
        "state_decimation",
        *(f"{MODEL_PREFIX}{name}" for name in PHYSICS),
    }
    law_parameters = {k: v for k, v in (raw or {}).items() if str(k).startswith("law_parameters.")}
    values = dict(
        _keys(where, {k: v for k, v in (raw or {}).items() if k not in law_parameters}, known)
    )
    values.update(law_parameters)  # (a plug-in law's: checked with the law by _check_controller)
    for name, value in values.items():
        if not isinstance(value, (bool, int, float, str)):
            raise ScenarioError(f"{where}.{name} must be a scalar, got {value!r}")
    return values


def _check_controller(config_path: Path, overrides: dict[str, Any], where: str) -> None:
    """Build the controller configuration the nodes will read (the file's parameters, then
    the overrides), so a bad value is an error now, not a node that fails to start."""
    from mm_control.laws.controller_config import (
        controller_config_from_values,
        controller_file_values,
    )
    from mm_msgs_py.validation import ParameterError

    try:
        values = controller_file_values(config_path)
    except (OSError, yaml.YAMLError) as err:
        raise ScenarioError(f"{where}: controller_config {str(config_path)!r}: {err}") from None
    values.update(overrides)
    model = {k[len(MODEL_PREFIX) :]: v for k, v in values.items() if k.startswith(MODEL_PREFIX)}
    try:
        controller_config_from_values(
            {k: v for k, v in values.items() if not k.startswith(MODEL_PREFIX)}
        )
    except (ParameterError, ValueError) as err:
        raise ScenarioError(f"{where} ({config_path.name} and overrides): {err}") from None
    _physics(f"{where} model", model, PlantParams())


def _check_plans(
    start_angle: float, goals: list[tuple[float, tuple[ViaPoint, ...]]], limits: PlannerLimits
) -> None:
    """Plan every goal as the planner will (from the plan in force at its time), so a goal it
    would reject (range, speed) is an error now, not a log line mid-run."""
    plan = CubicPlan.hold(0.0, start_angle)
    for t, points in goals:
        try:
            plan = replan(plan, t, points, limits)
        except PlanningError as err:
            raise ScenarioError(f"the goal at t = {t} s: {err}") from None


def _resolve(config: Any, scenario_path: Path) -> Path:
    if not isinstance(config, str):
        raise ScenarioError(f"controller_config must be a file name, got {config!r}")
    scenarios_dir = (CONFIG_DIR / "scenarios").resolve()
    for candidate in (scenario_path.parent / config, CONFIG_DIR / config):
        # config/scenarios holds scenarios, never controller files (report_chapter5.yaml is
        # both a scenario there and a controller file in config/)
        if candidate.is_file() and candidate.resolve().parent != scenarios_dir:
            return candidate.resolve()
    raise ScenarioError(
        f"controller_config {config!r} not found next to {scenario_path} or in {CONFIG_DIR}"
    )
