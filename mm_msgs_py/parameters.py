"""Frozen dataclass configurations as ROS parameters, and back.

A nested configuration (``ControllerConfig(tracking=TrackingConfig(gains=AxisGains(...)))``)
becomes dotted parameter names (``tracking.gains.kp``), which a parameter file writes as nested
YAML. ``declare_config`` declares one parameter per leaf field with the dataclass default;
``read_config`` rebuilds the dataclass from the node's values, so the dataclass validation
(unit, range) runs on whatever the file or the command line gave, and a bad value raises
``ParameterError`` naming the field. Integers are accepted where a float is expected (YAML
``49`` for ``49.0``). Fields whose value is None or another non-scalar are left out.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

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


def declare_config(node: Any, default: Any, prefix: str = "") -> None:
    """Declare a parameter per scalar leaf of ``default`` (its values are the defaults)."""
    for name, value in flatten(default, prefix).items():
        spec = _field_doc(default, name[len(prefix) :])
        node.declare_parameter(
            name, value, ParameterDescriptor(description=spec, dynamic_typing=True)
        )


def read_config(node: Any, default: T, prefix: str = "") -> T:
    """``default`` with every leaf replaced by the node's parameter value (validated)."""
    return _rebuild(lambda name: node.get_parameter(name).value, default, prefix)


def config_from_values(default: T, values: dict[str, Any], prefix: str = "") -> T:
    """``default`` with the leaves named in ``values`` (dotted names, as the parameters of a
    node that ``declare_config`` set up) replaced and validated, as the node would read them:
    a parameter file's values checked before any node starts."""
    defaults = flatten(default, prefix)
    return _rebuild(lambda name: values.get(name, defaults[name]), default, prefix)


def _rebuild(value_of: Callable[[str], Any], config: Any, prefix: str) -> Any:
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        name = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(value):
            changes[f.name] = _rebuild(value_of, value, name + ".")
        elif isinstance(value, SCALARS):
            changes[f.name] = _coerce(name, value_of(name), value)
    try:
        return dataclasses.replace(config, **changes)
    except ParameterError as err:
        if not prefix or str(err).startswith("parameters "):  # (named at the innermost level)
            raise
        raise ParameterError(f"parameters {prefix}*: {err}") from None


def _coerce(name: str, value: Any, default: Any) -> Any:
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"{name} must be true or false, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, str) and not isinstance(value, str):
        raise ParameterError(f"{name} must be a string, got {value!r}")
    return value  # numbers: the dataclass checks type and range


def _field_doc(config: Any, dotted: str) -> str:
    head, _, rest = dotted.partition(".")
    f = next(f for f in dataclasses.fields(config) if f.name == head)
    if rest:
        return _field_doc(getattr(config, head), rest)
    spec = f.metadata.get("spec")
    if spec is None:
        return head
    return f"{spec.doc} [{spec.unit}], {spec.low}..{spec.high}"


def refuse_run_time_changes(changes: list[Any]) -> SetParametersResult:
    """A parameter callback for a node whose parameters are all read once at start: every
    change is refused, naming the parameter, but ``use_sim_time`` (ROS's own)."""
    for change in changes:
        if change.name != "use_sim_time":
            return SetParametersResult(
                successful=False,
                reason=f"{change.name} is read-only at run time (restart the node)",
            )
    return SetParametersResult(successful=True)
