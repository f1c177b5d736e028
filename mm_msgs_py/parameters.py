"""Frozen dataclass configurations as ROS parameters, and back.

A nested configuration (``ControllerConfig(tracking=TrackingConfig(gains=AxisGains(...)))``)
becomes dotted parameter names (``tracking.gains.kp``), which a parameter file writes as nested
YAML. ``declare_config`` declares one parameter per leaf field with the dataclass default;
``read_config`` rebuilds the dataclass from the node's values, so the dataclass validation
(unit, range) runs on whatever the file or the command line gave, and a bad value raises
``ParameterError`` naming the field. Integers are accepted where a float is expected (YAML
``49`` for ``49.0``). Fields whose value is None or another non-scalar are left out.

What ``ros2 param describe`` shows. ``declare`` (and ``declare_config`` through it) gives each
parameter its description, its range (``FloatingPointRange`` / ``IntegerRange``, step 0) and
``read_only``, in two steps so that the node's own checks speak first. rclpy enforces a
descriptor's range at declaration and at every set, with its own message ("Parameter x out of
range ..."), where the node's names the unit. So a parameter with a range is declared with its
description only, the node reads and checks the values, and then ``finish_parameters`` applies
the full descriptors (``set_descriptor``: a value the node accepted is inside the range) and
warns, in one line, about overrides that name no declared parameter (a typo in a params file or
a ``-p``). From then on rclpy refuses any change of a read-only parameter ("Trying to set a
read-only parameter: x."). A parameter settable at run time keeps its range out of rclpy's
hands: the node checks each change itself, with its message, and ``describe_parameter`` (what
the describe_parameters service answers) adds the range.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import weakref
from collections.abc import Collection, Iterator
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)

from mm_msgs_py.dotted import flatten, rebuild, spec_at

T = TypeVar("T")
INT64_MAX = 2**63 - 1  # the upper end of an integer parameter with no other bound
# ROS's own parameters: an override of one is never "unknown" (rclpy declares some of them,
# the others only when a publisher or subscription asks for QoS overrides)
ROS_PARAMETERS = ("use_sim_time", "start_type_description_service")
ROS_PARAMETER_PREFIXES = ("qos_overrides.",)
DECLARED_LIST_MAX = 160  # characters: a longer list of declared names is not spelled out

# node -> {name: the full descriptor, applied by finish_parameters}
_PENDING: weakref.WeakKeyDictionary[Any, dict[str, ParameterDescriptor]] = (
    weakref.WeakKeyDictionary()
)


def declare(
    node: Any,
    name: str,
    default: Any,
    description: str,
    *,
    low: float | None = None,
    high: float | None = None,
    integer: bool | None = None,
    read_only: bool = True,
    dynamic_typing: bool = True,
    constraints: str = "",
) -> Any:
    """Declare parameter ``name`` and return its value; ``low``..``high`` is its closed range
    (an ``IntegerRange`` if ``integer``, by default if ``default`` is an int), applied with
    ``read_only`` by ``finish_parameters`` once the node has checked the value itself.
    ``dynamic_typing=False``: rclpy checks the type (the type of ``default``, or ``default``
    itself when it is a ``Parameter.Type``) and refuses another at declaration."""
    final = ParameterDescriptor(
        description=description,
        additional_constraints=constraints,
        read_only=read_only,
        dynamic_typing=dynamic_typing,
    )
    if low is not None and high is not None:
        whole = isinstance(default, int) and not isinstance(default, bool)
        if integer if integer is not None else whole:
            final.integer_range = [
                IntegerRange(from_value=int(low), to_value=min(int(high), INT64_MAX), step=0)
            ]
        else:
            final.floating_point_range = [
                FloatingPointRange(from_value=float(low), to_value=float(high), step=0.0)
            ]
        # now: no range (rclpy would refuse a value outside it before the node could name it)
        # and not read-only yet (set_descriptor refuses to change a read-only one)
        now = ParameterDescriptor(
            description=description,
            additional_constraints=constraints,
            dynamic_typing=dynamic_typing,
        )
        _PENDING.setdefault(node, {})[name] = final
    else:
        now = final  # (read_only is not checked at declaration)
    return node.declare_parameter(name, default, now).value  # (None: not set, no default)


def finish_parameters(node: Any) -> list[str]:
    """Call once the node has read and checked its parameters (the end of its parameter
    set-up): applies the ranges and ``read_only`` that ``declare`` kept back, and warns about
    the overrides that name no declared parameter (returned, sorted)."""
    shown: dict[str, ParameterDescriptor] = {}
    for name, final in _PENDING.pop(node, {}).items():
        final.type = node.describe_parameter(name).type  # (a static type must stay)
        if final.read_only:
            node.set_descriptor(name, final)
        else:  # settable at run time: the node checks each change (and names unit and range)
            shown[name] = final
    if shown:
        _show_ranges(node, shown)
    if _COMPOSED is not None:  # several nodes in one process: warn once all are built
        _COMPOSED.append(node)
        return []
    return warn_unknown_overrides(node)


_COMPOSED: list[Any] | None = None


@contextlib.contextmanager
def composed_nodes() -> Iterator[None]:
    """Build several nodes in one process inside this: a ``/**`` section or a ``-p`` reaches
    every node of the process, so an override is unknown only if none of them declares it,
    and each node's warning comes once all are built."""
    global _COMPOSED
    _COMPOSED = []
    try:
        yield
        nodes, _COMPOSED = _COMPOSED, None
        declared = {n for node in nodes for n in node.get_parameters_by_prefix("")}
        for node in nodes:
            warn_unknown_overrides(node, also_declared=declared)
    finally:
        _COMPOSED = None


def _show_ranges(node: Any, shown: dict[str, ParameterDescriptor]) -> None:
    """``describe_parameter`` (what the describe_parameters service answers) shows the ranges
    of ``shown`` on top of the stored descriptors, which rclpy enforces without them."""
    stored = node.describe_parameter

    def describe_parameter(name: str) -> ParameterDescriptor:
        descriptor = stored(name)
        extra = shown.get(name)
        if extra is None:
            return descriptor
        return ParameterDescriptor(
            name=descriptor.name,
            type=descriptor.type,
            description=descriptor.description,
            additional_constraints=descriptor.additional_constraints,
            read_only=descriptor.read_only,
            dynamic_typing=descriptor.dynamic_typing,
            floating_point_range=extra.floating_point_range,
            integer_range=extra.integer_range,
        )

    node.describe_parameter = describe_parameter


def is_ros_parameter(name: str) -> bool:
    """One of ROS's own parameters (``use_sim_time``, ``qos_overrides.*``, ...)."""
    return name in ROS_PARAMETERS or name.startswith(ROS_PARAMETER_PREFIXES)


def unknown_overrides(node: Any, also_declared: Collection[str] = ()) -> list[str]:
    """The overrides the node got (command line, params files with their ``/**`` sections,
    ``parameter_overrides=``) that name no declared parameter (of the node, or in
    ``also_declared``) and none of ROS's own."""
    overrides = getattr(node, "_parameter_overrides", None) or {}  # (rclpy keeps them there)
    return sorted(
        n
        for n in overrides
        if not is_ros_parameter(n) and not node.has_parameter(n) and n not in also_declared
    )


def warn_unknown_overrides(node: Any, also_declared: Collection[str] = ()) -> list[str]:
    """Log one warning line naming the unknown overrides (a typo: ``-p payload_mas:=1``),
    with the closest declared name, if any; return them."""
    unknown = unknown_overrides(node, also_declared)
    if not unknown:
        return unknown
    declared = sorted(n for n in node.get_parameters_by_prefix("") if not is_ros_parameter(n))
    named = []
    for name in unknown:
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.75)
        named.append(f"{name} (did you mean {close[0]}?)" if close else name)
    listed = ", ".join(declared)
    if len(listed) > DECLARED_LIST_MAX:
        where = node.get_fully_qualified_name()
        listed = f"{len(declared)} parameters, see `ros2 param list {where}`"
    node.get_logger().warning(
        f"unknown parameter(s) ignored: {', '.join(named)}; declared: {listed}"
    )
    return unknown


def declare_config(node: Any, default: Any, prefix: str = "", read_only: bool = True) -> None:
    """Declare a parameter per scalar leaf of ``default`` (its values are the defaults), with
    the description and range of its field's spec (``finish_parameters`` applies the range)."""
    for name, value in flatten(default, prefix).items():
        dotted = name[len(prefix) :]
        spec = spec_at(default, dotted)
        limits = {} if spec is None else {"low": spec.low, "high": spec.high}
        declare(
            node,
            name,
            value,
            _field_doc(default, dotted),
            integer=None if spec is None else spec.integer,
            read_only=read_only,
            **limits,
        )


def read_config(node: Any, default: T, prefix: str = "") -> T:
    """``default`` with every leaf replaced by the node's parameter value (validated)."""
    return rebuild(lambda name: node.get_parameter(name).value, default, prefix)


def _field_doc(config: Any, dotted: str) -> str:
    head, _, rest = dotted.partition(".")
    f = next(f for f in dataclasses.fields(config) if f.name == head)
    if rest:
        return _field_doc(getattr(config, head), rest)
    spec = f.metadata.get("spec")
    if spec is None:  # (a string or a flag: its dataclass checks it)
        kind = "true or false" if isinstance(getattr(config, head), bool) else "a string"
        return f"{head}: {kind}, checked by {type(config).__name__}"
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
