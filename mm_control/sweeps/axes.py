"""What an axis name of a sweep file means, and which values it takes.

    payload            the plant's true payload from the start [kg] (plant payload_mass)
    move_time          the duration of every goal event [s] (via points scaled with it)
    goal_deg           the target of a single-goal scenario [deg]
    start_deg          the link's start angle [deg] (plant initial_link_angle; goals stay)
    angle_deg          the scenario played at another angle: it starts there and every goal
                       is shifted by as much [deg] (a 5 deg step at each operating angle)
    initial_estimate   the controllers' payload estimate before any [kg]
    electrical_model   the plant's electrics: inductive | quasi_static
    seed               the sensor-noise seed
    controller_config  the controllers' parameter file (next to the sweep file, or in config/)
    plant.<name>       a plant parameter: any dotted physics name (``plant.link.spring_stiffness``,
                       every name of ``mm_sim.model.plant_parameters.PHYSICS``) or a scenario
                       plant key (``plant.initial_nut_position``)
    controller.<name>  a controller parameter by its dotted name (``controller.tracking.gains.kp``,
                       ``controller.model.link.spring_stiffness``: what the laws believe)
    model.<name>       short for ``controller.model.<name>``

The names come from the registries (``PHYSICS``, the controllers' ``default_config()`` and the
nominal model), so a parameter added to the model is an axis without a change here. Ranges
come from the same dataclass declarations the nodes check; ``resolve_axis`` and
``check_value`` raise ``SweepError`` naming the axis and the value.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

from mm_control.laws.controller_config import ControllerConfig, default_config
from mm_control.laws.planner import PlannerLimits
from mm_control.runs.scenario_file import CONTROLLED_PLANT_KEYS, MODEL_PREFIX
from mm_control.runs.scenario_run import NODE_ONLY
from mm_msgs_py.dotted import flatten, spec_at
from mm_msgs_py.validation import spec_of
from mm_sim.model.params import ELECTRICAL_MODELS, InitialConditions, PlantParams
from mm_sim.model.plant_parameters import ALIASES, PARAMETERS, PHYSICS, limits_of


class SweepError(ValueError):
    """A sweep file that cannot be run; the message names the key, axis or value."""


PLANT = "plant."
CONTROLLER = "controller."
MODEL = "model."  # short for controller.model.


@dataclass(frozen=True)
class AxisKind:
    """What an axis name sets. ``target``: shorthand | plant | controller | controller_config;
    ``key``: the shorthand, plant parameter or dotted controller name."""

    name: str
    target: str
    key: str
    unit: str
    low: float = -math.inf
    high: float = math.inf
    integer: bool = False
    choices: tuple[str, ...] = ()  # a string axis: its allowed values (empty: any file name)
    numeric: bool = True

    @property
    def can_be_relative(self) -> bool:
        """Relative factors: numeric plant and controller parameters (not whole numbers)."""
        return self.numeric and not self.integer and self.target in ("plant", "controller")


def _payload() -> AxisKind:
    s = spec_of(InitialConditions, "payload_mass")
    return AxisKind("payload", "shorthand", "payload", "kg", s.low, s.high)


def _initial_estimate() -> AxisKind:
    s = spec_of(ControllerConfig, "initial_mass_estimate")
    return AxisKind("initial_estimate", "shorthand", "initial_estimate", "kg", s.low, s.high)


_LIMITS = PlannerLimits()
SHORTHANDS: dict[str, AxisKind] = {
    "payload": _payload(),
    "move_time": AxisKind("move_time", "shorthand", "move_time", "s", 1e-3, _LIMITS.max_duration),
    "goal_deg": AxisKind(
        "goal_deg",
        "shorthand",
        "goal_deg",
        "deg",
        math.degrees(_LIMITS.min_angle),
        math.degrees(_LIMITS.max_angle),
    ),
    "start_deg": AxisKind("start_deg", "shorthand", "start_deg", "deg", 0.0, 180.0),
    "angle_deg": AxisKind("angle_deg", "shorthand", "angle_deg", "deg", 0.0, 180.0),
    "initial_estimate": _initial_estimate(),
    "electrical_model": AxisKind(
        "electrical_model",
        "shorthand",
        "electrical_model",
        "",
        choices=ELECTRICAL_MODELS,
        numeric=False,
    ),
    "seed": AxisKind("seed", "shorthand", "seed", "", 0, 2**31 - 1, integer=True),
    "controller_config": AxisKind(
        "controller_config", "controller_config", "controller_config", "", numeric=False
    ),
}
# plant keys a scenario file sets that are no physics (and not set by the runner or a
# shorthand); the flat aliases are reached by their dotted names
PLANT_KEYS = sorted(
    set(PARAMETERS) - CONTROLLED_PLANT_KEYS - set(ALIASES) - {"payload_mass", "electrical_model"}
)


def _plant_axis(name: str, key: str) -> AxisKind:
    if key in PHYSICS:
        s = spec_at(PlantParams(), key)
        return AxisKind(name, "plant", key, s.unit, s.low, s.high, s.integer)
    if key in PLANT_KEYS:
        default = PARAMETERS[key][0]
        if isinstance(default, (str, bool)):
            raise SweepError(f"axis {name}: {key} is not a number a sweep can vary")
        low, high, whole = limits_of(key) or (-math.inf, math.inf, False)
        return AxisKind(name, "plant", key, "", low, high, whole)
    groups = sorted({n.split(".")[0] for n in PHYSICS})
    raise SweepError(
        f"unknown axis {name!r}: {key!r} is no plant parameter (physics groups "
        f"{', '.join(groups)}: see mm_sim.model.plant_parameters.PHYSICS; scenario plant keys "
        f"{', '.join(PLANT_KEYS)})"
    )


def _controller_axis(name: str, key: str) -> AxisKind:
    if key.startswith(MODEL_PREFIX) and key[len(MODEL_PREFIX) :] in PHYSICS:
        s = spec_at(PlantParams(), key[len(MODEL_PREFIX) :])
        return AxisKind(name, "controller", key, s.unit, s.low, s.high, s.integer)
    defaults = flatten(default_config())
    if key in defaults:
        default = defaults[key]
        if isinstance(default, str):
            return AxisKind(name, "controller", key, "", numeric=False)
        if isinstance(default, bool):
            return AxisKind(name, "controller", key, "", choices=("true", "false"), numeric=False)
        s = spec_at(default_config(), key)
        if s is None:
            return AxisKind(name, "controller", key, "")
        return AxisKind(name, "controller", key, s.unit, s.low, s.high, s.integer)
    if key in NODE_ONLY:
        integer = key in ("counts_per_turn", "state_decimation")
        return AxisKind(name, "controller", key, "", 0.0, math.inf, integer)
    raise SweepError(
        f"unknown axis {name!r}: {key!r} is no controller parameter (the dotted names of "
        "config/controllers.yaml, or model.<physics name>)"
    )


def resolve_axis(name: Any) -> AxisKind:
    """The meaning of axis ``name`` (``SweepError`` naming it if it has none)."""
    if not isinstance(name, str):
        raise SweepError(f"axis names are strings, got {name!r}")
    if name in SHORTHANDS:
        return SHORTHANDS[name]
    if name.startswith(PLANT):
        return _plant_axis(name, name[len(PLANT) :])
    if name.startswith(CONTROLLER):
        return _controller_axis(name, name[len(CONTROLLER) :])
    if name.startswith(MODEL):
        return _controller_axis(name, name)
    raise SweepError(
        f"unknown axis {name!r}: use a shorthand ({', '.join(SHORTHANDS)}), plant.<dotted "
        "name>, controller.<dotted name> or model.<dotted physics name>"
    )


def check_value(axis: AxisKind, value: Any, where: str) -> Any:
    """``value`` as the axis takes it (int/float/str/bool), or ``SweepError`` naming
    ``where`` (the axis and the value's place in the file)."""
    if not axis.numeric:
        if axis.choices == ("true", "false"):
            if not isinstance(value, bool):
                raise SweepError(f"{where}: {value!r} must be true or false")
            return value
        if not isinstance(value, str) or not value:
            raise SweepError(f"{where}: {value!r} must be a non-empty string")
        if axis.choices and value not in axis.choices:
            raise SweepError(f"{where}: {value!r} is not one of {list(axis.choices)}")
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SweepError(f"{where}: {value!r} must be a number")
    if not math.isfinite(value):
        raise SweepError(f"{where}: {value!r} must be finite")
    if not axis.low <= value <= axis.high:
        unit = f" {axis.unit}" if axis.unit else ""
        raise SweepError(
            f"{where}: {value!r}{unit} is outside the valid range [{axis.low:g}, {axis.high:g}]"
        )
    if axis.integer:
        if int(value) != value:
            raise SweepError(f"{where}: {value!r} must be a whole number")
        return int(value)
    return float(value)


def check_factor(axis: AxisKind, factor: Any, where: str) -> float:
    """A relative factor: a finite number > 0 (the product is range-checked per case)."""
    if not axis.can_be_relative:
        raise SweepError(
            f"{where}: relative values are for numeric plant and controller parameters; "
            f"give {axis.name} absolute values"
        )
    if isinstance(factor, bool) or not isinstance(factor, numbers.Real):
        raise SweepError(f"{where}: factor {factor!r} must be a number")
    if not (math.isfinite(factor) and factor > 0):
        raise SweepError(f"{where}: factor {factor!r} must be a finite number > 0")
    return float(factor)


__all__ = [
    "SHORTHANDS",
    "AxisKind",
    "SweepError",
    "check_factor",
    "check_value",
    "resolve_axis",
]
