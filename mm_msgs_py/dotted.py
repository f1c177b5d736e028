"""Frozen dataclass configurations as dotted names, and back (ROS-free).

A nested configuration (``ControllerConfig(tracking=TrackingConfig(gains=AxisGains(...)))``,
``PlantParams(link=LinkParams(...))``) is a tree of scalar leaves with dotted names
(``tracking.gains.kp``, ``link.spring_stiffness``): what a ROS parameter file writes as nested
YAML and a scenario file as ``{link.spring_stiffness: 511.2}``. ``flatten`` lists the leaves;
``rebuild`` makes the dataclass again from a value per name, so the dataclass validation (unit,
range, consistency) runs on whatever was given, and a bad value raises ``ParameterError``
naming the field. Integers are accepted where a float is expected (YAML ``49`` for ``49.0``).
Fields whose value is None or another non-scalar are left out. ``spec_at`` gives a leaf's
unit and range.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

from mm_msgs_py.validation import ParameterError

T = TypeVar("T")
SCALARS = (bool, int, float, str)


def flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """{dotted name: value} of every scalar leaf of a dataclass instance."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            out.update(flatten(value, name + "."))
        elif isinstance(value, SCALARS):
            out[name] = value
    return out


def config_from_values(default: T, values: dict[str, Any], prefix: str = "") -> T:
    """``default`` with the leaves named in ``values`` (dotted names, as the parameters of a
    node that ``declare_config`` set up) replaced and validated, as the node would read them:
    a parameter file's values checked before any node starts."""
    defaults = flatten(default, prefix)
    return rebuild(lambda name: values.get(name, defaults[name]), default, prefix)


def rebuild(value_of: Callable[[str], Any], config: Any, prefix: str) -> Any:
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            changes[f.name] = rebuild(value_of, value, name + ".")
        elif isinstance(value, SCALARS):
            changes[f.name] = coerce(name, value_of(name), value)
    try:
        return dataclasses.replace(config, **changes)
    except ParameterError as err:
        if not prefix or str(err).startswith("parameters "):  # (named at the innermost level)
            raise
        raise ParameterError(f"parameters {prefix}*: {err}") from None


def coerce(name: str, value: Any, default: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"{name} must be true or false, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ParameterError(f"{name} must be a string, got {value!r}")
    return value  # numbers: the dataclass checks type and range


def spec_at(config: Any, dotted: str) -> Any:
    """The ``Spec`` (unit, range) of the leaf field ``dotted`` of ``config``; None if it has
    none."""
    head, _, rest = dotted.partition(".")
    if rest:
        return spec_at(getattr(config, head), rest)
    f = next(f for f in dataclasses.fields(config) if f.name == head)
    return f.metadata.get("spec")
