"""The plant node's parameters: names, defaults and meanings (``PARAMETERS``; every physical
parameter of the model under its dotted name, ``PHYSICS``), their types
(``typed_value``: a whole number for a float parameter is fine, another type is an error that
names the parameter) and the model they build (``plant_config``: ranges from the dataclass
declarations of ``mm_sim.model.params``). ROS-free, so a scenario file can be checked without
rclpy.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from mm_msgs_py.dotted import config_from_values, flatten, spec_at
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError, spec_of
from mm_sim.model.params import (
    ELECTRICAL_MODELS,
    AmplifierParams,
    InitialConditions,
    PlantParams,
    SensorParams,
)

MODES = ("lockstep", "realtime")

# name: (default, description). Ranges come from the dataclass declarations.
PARAMETERS: dict[str, tuple[Any, str]] = {
    "payload_mass": (2.0, "true payload [kg]; settable at run time (a pick or place)"),
    "initial_link_angle": (math.pi / 2, "phi(0) [rad], 0 = upright"),
    "initial_nut_position": (0.184, "a(0) [m]"),
    "electrical_model": ("inductive", "inductive | quasi_static"),
    "control_period": (0.001, "T [s]"),
    "mode": ("lockstep", "lockstep | realtime"),
    "seed": (0, "seed of the sensor noise"),
    "duration": (0.0, "stop stepping at this plant time [s]; 0 = run until shut down"),
    "counts_per_turn": (512, "encoder resolution [counts per motor turn]"),
    "back_emf_noise_std": (0.02, "noise on the back-EMF voltage [V]; 0 = off"),
    "velocity_filter_time_constant": (0.002, "back-EMF velocity filter [s]; 0 = off"),
    "current_noise_std": (0.005, "noise on the measured current [A]; 0 = off"),
    "wait_for_peers": (
        True,
        "hold sample 0 until the peers are there (default true in lockstep; false in realtime:"
        " a real-time plant publishes from the start, its watchdog holding 0 V until commands"
        " come, as the arm's driver does)",
    ),
    "ground_truth_decimation": (
        1,
        "publish plant/ground_truth every Nth sample (1: all; the analysis wants them all)",
    ),
    "startup_timeout": (0.0, "lockstep: fail if peers are missing this long [s]; 0 = wait"),
    "min_feedback_subscribers": (1, "wait for this many feedback subscribers before sample 0"),
    "start_delay": (0.25, "wait this long [s wall] after the peers are found, before sample 0"),
    "peer_timeout": (10.0, "lockstep: fail when a command is this late [s wall]"),
    "resend_period": (0.2, "lockstep: re-send an unanswered sample after this [s wall]"),
    "watchdog_timeout": (0.05, "realtime: zero the amplifiers after this without commands [s]"),
    "overcurrent_trip_current": (0.0, "trip an amplifier above this current [A]; 0 = never"),
    "faults": ("", "scheduled faults: a YAML list of fault mappings (see mm_sim.model.faults)"),
    "inject_fault": ("", "run time: one YAML fault mapping, injected now (or at its start)"),
}
# defaults that depend on the mode: {name: {mode: default}} (others: PARAMETERS)
MODE_DEFAULTS: dict[str, dict[str, Any]] = {"wait_for_peers": {"realtime": False}}
RUNTIME_SETTABLE = {"payload_mass", "inject_fault"}

# Every physical parameter of the model under its dotted name in PlantParams
# (``link.spring_stiffness``, ``micro.resistance``, ``stops.nut_max``, ...): read at start,
# checked by the dataclasses (unit, range, consistency), read-only.
PHYSICS_GROUPS = ("link", "micro", "macro", "transmission", "stops", "amplifier", "sensors")
PHYSICS: dict[str, Any] = {
    name: value
    for name, value in flatten(PlantParams()).items()
    if name.split(".")[0] in PHYSICS_GROUPS
}
# the flat names that came first, for the same fields: they keep working
ALIASES: dict[str, str] = {
    "counts_per_turn": "transmission.counts_per_turn",
    "back_emf_noise_std": "sensors.back_emf_noise_std",
    "velocity_filter_time_constant": "sensors.velocity_filter_time_constant",
    "current_noise_std": "sensors.current_noise_std",
    "overcurrent_trip_current": "amplifier.overcurrent_trip_current",
}


def unknown_physics(names: Any, prefix: str = "") -> None:
    """A ParameterError naming the first of ``names`` that looks like a physics parameter
    (``<prefix><group>.<field>``) but is none: a misspelt physical parameter is an error,
    not a warning, since the run would model another arm than asked for."""
    groups = tuple(f"{prefix}{group}." for group in PHYSICS_GROUPS)
    for name in sorted(names):
        if name.startswith(groups) and name[len(prefix) :] not in PHYSICS:
            group = name[len(prefix) :].split(".")[0]
            fields = ", ".join(n.split(".", 1)[1] for n in PHYSICS if n.startswith(group + "."))
            raise ParameterError(f"{name} is no physical parameter ({group}.*: {fields})")


def physics_doc(name: str) -> str:
    """The meaning, unit and range of dotted physics parameter ``name``."""
    spec = spec_at(PlantParams(), name)
    return f"{spec.doc} [{spec.unit}], {spec.low}..{spec.high}"


def physics_values(values: dict[str, Any]) -> dict[str, Any]:
    """The dotted physics values of a plant's parameter values: each dotted name's, or its
    flat alias's where only that one differs from the default (both set, to different
    values: an error naming both)."""
    out = {name: values.get(name, default) for name, default in PHYSICS.items()}
    for flat, dotted in ALIASES.items():
        if flat not in values or values[flat] == PARAMETERS[flat][0]:
            continue
        if out[dotted] != PHYSICS[dotted] and out[dotted] != values[flat]:
            raise ParameterError(
                f"{flat} = {values[flat]!r} and {dotted} = {out[dotted]!r} name one field: "
                "give one of them"
            )
        out[dotted] = values[flat]
    return out


def default_for(name: str, mode: str) -> Any:
    """The default of parameter ``name`` for a plant in ``mode``."""
    return MODE_DEFAULTS.get(name, {}).get(mode, PARAMETERS[name][0])


POSITIVE_WALL_TIMES = ("peer_timeout", "resend_period", "watchdog_timeout")

# What ``ros2 param describe`` shows besides the description. Ranges: the model's fields
# (the dataclass declarations) ...
MODEL_FIELDS: dict[str, tuple[type, str]] = {
    "payload_mass": (InitialConditions, "payload_mass"),
    "initial_link_angle": (InitialConditions, "link_angle"),
    "initial_nut_position": (InitialConditions, "nut_position"),
    "control_period": (PlantParams, "control_period"),
    "counts_per_turn": (Transmission, "counts_per_turn"),
    "back_emf_noise_std": (SensorParams, "back_emf_noise_std"),
    "velocity_filter_time_constant": (SensorParams, "velocity_filter_time_constant"),
    "current_noise_std": (SensorParams, "current_noise_std"),
    "overcurrent_trip_current": (AmplifierParams, "overcurrent_trip_current"),
}
# ... and the checks of ``plant_config``: (low, high, whole number)
INT64_MAX = 2**63 - 1
NODE_LIMITS: dict[str, tuple[float, float, bool]] = {
    "seed": (0, INT64_MAX, True),
    "min_feedback_subscribers": (1, INT64_MAX, True),
    "ground_truth_decimation": (1, INT64_MAX, True),
    **{name: (0.0, math.inf, False) for name in ("duration", "startup_timeout", "start_delay")},
    **{name: (0.0, math.inf, False) for name in POSITIVE_WALL_TIMES},  # (> 0: a constraint)
}
CONSTRAINTS: dict[str, str] = {
    "mode": "one of " + ", ".join(MODES),
    "electrical_model": "one of " + ", ".join(ELECTRICAL_MODELS),
    **{name: "> 0" for name in POSITIVE_WALL_TIMES},
}


def limits_of(name: str) -> tuple[float, float, bool] | None:
    """(low, high, whole number) of the closed range of numeric parameter ``name``; None for
    a string or a flag."""
    if name in PHYSICS:
        spec = spec_at(PlantParams(), name)
        return spec.low, spec.high, spec.integer
    if name in MODEL_FIELDS:
        spec = spec_of(*MODEL_FIELDS[name])
        return spec.low, spec.high, spec.integer
    return NODE_LIMITS.get(name)


def read_only(name: str) -> bool:
    """Whether parameter ``name`` is fixed once the node runs (all but ``RUNTIME_SETTABLE``)."""
    return name not in RUNTIME_SETTABLE


def typed_value(name: str, value: Any) -> Any:
    """A parameter value in its declared type (an int for a float parameter is converted), or
    a ParameterError naming the parameter, the value and what it should be."""
    default, doc = PARAMETERS[name]
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(
                f"{name} must be true or false ({doc}), got {type(value).__name__} {value!r}"
            )
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParameterError(
                f"{name} must be a string ({doc}), got {type(value).__name__} {value!r}"
            )
        return value
    whole = isinstance(default, int)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(
            f"{name} must be {'a whole number' if whole else 'a number'} ({doc}), "
            f"got {type(value).__name__} {value!r}"
        )
    if not whole:
        return float(value)
    if not math.isfinite(value) or int(value) != value:
        raise ParameterError(f"{name} = {value!r} must be a whole number ({doc})")
    return int(value)


def plant_config(values: dict[str, Any]) -> tuple[PlantParams, InitialConditions]:
    """Build and validate the model's parameters from the node's parameter values."""
    for name in POSITIVE_WALL_TIMES:
        if not isinstance(values[name], (int, float)) or not values[name] > 0:
            raise ParameterError(f"{name} = {values[name]!r} s must be a number > 0")
    for name in ("min_feedback_subscribers", "ground_truth_decimation"):
        if not isinstance(values[name], int) or values[name] < 1:
            raise ParameterError(f"{name} = {values[name]!r} must be an integer >= 1")
    for name in ("startup_timeout", "duration", "start_delay"):
        if not isinstance(values[name], (int, float)) or not values[name] >= 0:
            raise ParameterError(f"{name} = {values[name]!r} s must be a number >= 0")
    if values["mode"] not in MODES:
        raise ParameterError(f"mode = {values['mode']!r} is not one of {MODES}")
    if not isinstance(values["seed"], int) or isinstance(values["seed"], bool):
        raise ParameterError(f"seed = {values['seed']!r} must be an integer")
    if values["seed"] < 0:
        raise ParameterError(f"seed = {values['seed']!r} must be an integer >= 0")
    physics = physics_values(values)
    for name, value in physics.items():  # (a type error names the dotted parameter)
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ParameterError(
                f"{name} must be a number ({physics_doc(name)}), got {type(value).__name__} "
                f"{value!r}"
            )
    base = PlantParams(
        electrical_model=values["electrical_model"],
        control_period=float(values["control_period"]),
    )
    params = config_from_values(base, physics)  # (the dataclasses check ranges, consistency)
    try:
        initial = InitialConditions(
            link_angle=float(values["initial_link_angle"]),
            nut_position=float(values["initial_nut_position"]),
            payload_mass=float(values["payload_mass"]),
        )
    except ParameterError as err:  # name the parameter, not only the dataclass field
        for field_name in ("link_angle", "nut_position"):
            if str(err).startswith(f"InitialConditions.{field_name} "):
                raise ParameterError(f"initial_{field_name}: {err}") from None
        raise
    return params, initial


def physics_text(params: PlantParams) -> dict[str, str]:
    """{dotted name: repr text} of every leaf of ``params`` (the physics, the electrical
    model and the period): what the plant reports, exact to the last bit."""
    return {name: repr(value) for name, value in flatten(params).items()}


def params_from_physics_text(text: dict[str, str]) -> PlantParams:
    """The ``PlantParams`` of ``physics_text`` output (names it lacks keep their defaults;
    an unknown name or a value that does not parse raises ``ParameterError`` naming it)."""
    defaults = flatten(PlantParams())
    values: dict[str, Any] = {}
    for name, raw in text.items():
        if name not in defaults:
            raise ParameterError(f"{name} is no plant parameter")
        default = defaults[name]
        try:
            if isinstance(default, bool):
                values[name] = raw == "True"
            elif isinstance(default, str):
                values[name] = raw.strip("'\"")
            else:
                values[name] = type(default)(raw)
        except ValueError:
            raise ParameterError(f"{name} = {raw!r} is not a {type(default).__name__}") from None
    return config_from_values(PlantParams(), values)
