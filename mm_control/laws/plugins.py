"""Plug-in control laws: a class named by import path in a controller config.

    law: mypkg.mylaws:MyLaw        # module path, a colon, the class
    law_parameters:                # the fields of MyLaw.Parameters (units and ranges its own)
      kp: 400.0

A plug-in law class has the shipped laws' protocol (``PLUGIN_PROTOCOL``):

* ``Parameters``: a frozen dataclass (``mm_msgs_py.validation.Validated`` with ``quantity``
  fields: unit, range, doc), every field with a default; ``law_parameters.*`` set its leaves;
* ``axes``: the axes it drives, a non-empty subset of ``("tracking", "balancing")`` (the micro
  motor following the planned link angle, the macro motor keeping the nut at the balance
  point); an axis it leaves out runs the shipped law of the config's ``tracking`` or
  ``balancing`` section (feedback linearization, with the config's payload estimator);
* ``__init__(self, parameters, context: LawContext)``: one object per axis (each controller
  node builds the one for its own axis; ``context.axis`` says which);
* ``update(t, dt, measurement) -> volts``: the command for the sample [V] (``Measurement``:
  angles, rates, nut position, currents; never ground truth), clamped to +-27.5 V by the
  node;
* ``reset()``: back to the state before the first sample (called when built and when the
  safety supervisor is reset).

Optional: ``set_plan(plan)`` (a ``CubicPlan``: every plan the planner sends; the tracking axis
samples it at t), ``mass_estimate`` (kg: the tracking axis publishes it on
``payload/mass_estimate``; without it, ``initial_mass_estimate``), ``set_mass_estimate(m)``
(the balancing axis gets that estimate), ``state`` (a dataclass of numbers: ``~/state``).

``load_law`` checks all of it, so a wrong path, a class without the protocol or bad
parameters is one ``ParameterError`` naming the law, before anything runs.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
from dataclasses import dataclass
from typing import Any

from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_control.laws.planner import CubicPlan
from mm_msgs_py.validation import ParameterError

AXES = ("tracking", "balancing")
PLUGIN_PROTOCOL = ("Parameters", "axes", "update", "reset")
_PATH = re.compile(r"^[A-Za-z_][\w]*(\.[A-Za-z_][\w]*)*:[A-Za-z_][\w]*$")


def is_plugin_path(law: Any) -> bool:
    """Whether ``law`` names a plug-in (``package.module:Class``) rather than a shipped law."""
    return isinstance(law, str) and ":" in law


def load_law(path: str) -> type:
    """The plug-in class ``path`` names, its protocol checked (``ParameterError`` if not)."""
    if not _PATH.match(path):
        raise ParameterError(
            f"law = {path!r} is not an import path 'package.module:Class' (a colon between "
            "the module and the class)"
        )
    module_name, class_name = path.split(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as err:  # (ImportError, or the module raising as it is imported)
        raise ParameterError(
            f"law = {path!r}: cannot import {module_name!r} ({type(err).__name__}: {err}); "
            "is its package on PYTHONPATH?"
        ) from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise ParameterError(f"law = {path!r}: module {module_name!r} has no class {class_name!r}")
    missing = [name for name in PLUGIN_PROTOCOL if not hasattr(cls, name)]
    missing += [
        n for n in ("update", "reset") if n not in missing and not callable(getattr(cls, n))
    ]
    if missing:
        raise ParameterError(
            f"law = {path!r}: {class_name} lacks the control-law protocol: no "
            f"{', '.join(missing)} (needs {', '.join(PLUGIN_PROTOCOL)}; see "
            "docs/write_a_controller.md)"
        )
    axes = cls.axes
    if (
        not isinstance(axes, tuple)
        or not axes
        or any(a not in AXES for a in axes)
        or len(set(axes)) != len(axes)
    ):
        raise ParameterError(
            f"law = {path!r}: {class_name}.axes = {axes!r} must be a non-empty tuple of {AXES}"
        )
    params = cls.Parameters
    if not (isinstance(params, type) and dataclasses.is_dataclass(params)):
        raise ParameterError(f"law = {path!r}: {class_name}.Parameters is not a dataclass")
    if not params.__dataclass_params__.frozen:  # type: ignore[attr-defined]
        raise ParameterError(f"law = {path!r}: {class_name}.Parameters must be frozen")
    try:
        params()
    except TypeError as err:
        raise ParameterError(
            f"law = {path!r}: {class_name}.Parameters() needs a default for every field ({err})"
        ) from None
    except ParameterError as err:
        raise ParameterError(
            f"law = {path!r}: its default parameters are refused: {err}"
        ) from None
    return cls


@dataclass(frozen=True)
class LawContext:
    """What a plug-in law is told when it is built."""

    axis: str  # "tracking" (micro motor) or "balancing" (macro motor)
    model: VoltageModel  # the nominal model the controllers believe (``VoltageModel``)
    initial_mass_estimate: float  # kg, the config's m_hat before any estimate
    control_period: float = 0.001  # s, the nominal sample period (dt is given each update)
    # the whole ControllerConfig the law is part of (its tracking, balancing, estimator and
    # measurement sections: a plug-in may build the shipped laws of them, e.g. behind an
    # observer)
    config: Any = None


_STATE_TYPES: dict[tuple[str, type | None], type] = {}


def plugin_state_type(axis: str, own: type | None) -> type:
    """The ``~/state`` dataclass of a plug-in on ``axis``: what every law of the axis reports
    (tracking: ``reference`` phi_d and ``mass_estimate``, as analysis reads them), then the
    fields of the plug-in's own ``state`` dataclass (``own``) that are not among those."""
    key = (axis, own)
    if key not in _STATE_TYPES:
        names = ["t", "reference", "mass_estimate", "voltage"]
        if axis == "balancing":
            names = ["t", "mass_estimate", "voltage"]
        extra = [f.name for f in dataclasses.fields(own) if f.name not in names] if own else []
        name = f"Plugin{axis.capitalize()}State" + (f"_{own.__name__}" if own else "")
        _STATE_TYPES[key] = dataclasses.make_dataclass(
            name, [(n, float) for n in names + extra], frozen=True
        )
    return _STATE_TYPES[key]


class PluginLaw:
    """A plug-in law object as the nodes and the closed loop drive one axis: the optional
    members filled in (``set_plan``, ``mass_estimate``, ``set_mass_estimate``) and a ``state``
    with what the axis always reports (``plugin_state_type``)."""

    estimator = None  # (no shipped payload estimator: nothing for the supervisor to freeze)

    def __init__(self, law: Any, context: LawContext, path: str) -> None:
        self.law, self.context, self.path = law, context, path
        self._update = law.update
        self._mass = context.initial_mass_estimate
        self.plan: CubicPlan | None = None
        self._last: tuple[float, float, float] | None = None  # (t, phi, volts) of the last update
        self._hold: float | None = None  # the first measured link angle (before any plan)
        self.reset()

    def reset(self) -> None:
        self.law.reset()

    def set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan
        set_plan = getattr(self.law, "set_plan", None)
        if set_plan is not None:
            set_plan(plan)

    @property
    def mass_estimate(self) -> float:
        """The plug-in's ``mass_estimate`` (kg) once it has answered a sample; until then (and
        without one) ``initial_mass_estimate``, as the balancing node starts with."""
        if self._last is None:
            return self._mass
        return float(getattr(self.law, "mass_estimate", self._mass))

    def set_mass_estimate(self, m_hat: float) -> None:
        self._mass = float(m_hat)
        forward = getattr(self.law, "set_mass_estimate", None)
        if forward is not None:
            forward(m_hat)

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        volts = self._update(t, dt, measurement)
        if self._hold is None:
            self._hold = measurement.phi
        self._last = (t, measurement.phi, volts)
        return volts

    @property
    def state(self) -> Any:
        """The axis' signals after the last update, then the plug-in's own (None before)."""
        if self._last is None:
            return None
        t, _, volts = self._last
        own = getattr(self.law, "state", None)
        own_type = type(own) if dataclasses.is_dataclass(own) else None
        cls = plugin_state_type(self.context.axis, own_type)
        values: dict[str, Any] = {"t": t, "mass_estimate": self.mass_estimate, "voltage": volts}
        if self.context.axis == "tracking":
            plan = self.plan
            values["reference"] = plan.sample(t).pos if plan is not None else self._hold
        if own_type is not None:
            for f in dataclasses.fields(own_type):
                values.setdefault(f.name, getattr(own, f.name))
        return cls(**values)


def build_plugin(path: str, parameters: Any, context: LawContext) -> PluginLaw:
    """The plug-in law of ``path`` for ``context.axis`` with ``parameters``."""
    cls = load_law(path)
    try:
        law = cls(parameters, context)
    except ParameterError as err:
        raise ParameterError(f"law = {path!r}: {err}") from None
    return PluginLaw(law, context, path)


__all__ = [
    "AXES",
    "PLUGIN_PROTOCOL",
    "LawContext",
    "PluginLaw",
    "build_plugin",
    "is_plugin_path",
    "load_law",
]
