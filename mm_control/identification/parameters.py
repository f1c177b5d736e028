"""The parameters a fit moves: names, scaling, bounds, and the PlantParams they make.

A fitted parameter is a dotted plant parameter (``micro.resistance``; any of
``mm_sim.model.plant_parameters.PHYSICS``) or the payload mass (``payload_mass``: one value per
segment, the payload may change between segments). The optimiser sees a scaled variable z:

    value = ref * exp(z)     (log-scaled: positive parameters; z = 0 at the initial value)
    value = ref * z          (linear: parameters that may be 0, Coulomb friction)

so that a step of 0.01 in z is a 1 % change of any log-scaled parameter, and the finite
differences and the trust region see parameters of like size. Bounds come from the dataclass
ranges, narrowed to a factor ``SPAN`` around the initial value (a fit that wants more is told
by a warning that it sits at a bound).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mm_msgs_py.dotted import config_from_values, flatten, spec_at
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import PHYSICS

PAYLOAD = "payload_mass"
DEFAULT_FIT = (
    "link.spring_stiffness",
    "micro.resistance",
    "macro.resistance",
    "micro.rotor_inertia",
    "macro.rotor_inertia",
    "micro.viscous_damping",
    "macro.viscous_damping",
    "micro.coulomb_friction",
    "macro.coulomb_friction",
    PAYLOAD,
)
LINEAR = ("micro.coulomb_friction", "macro.coulomb_friction")  # may be exactly 0
SPAN = 20.0  # log-scaled bounds: initial / SPAN .. initial * SPAN (within the field's range)
PAYLOAD_RANGE = (0.01, 5.0)  # kg (the plant accepts 0..5)
FRICTION_REF = 0.05  # linear scale of a Coulomb friction: this fraction of the rated torque
FD_STEP = 3e-3  # finite-difference step in z (the model's adaptive friction steps are not
# smooth below ~1e-4 relative: a larger step keeps the Jacobian out of that noise)


@dataclass(frozen=True)
class FitParameter:
    """One scaled fit variable (see the module docstring). ``group``: the segment group of a
    payload mass (None for a plant parameter)."""

    name: str
    initial: float
    low: float
    high: float
    log: bool
    ref: float
    group: int | None = None

    @property
    def label(self) -> str:
        return self.name if self.group is None else f"{self.name}[{self.group}]"

    def value(self, z: float) -> float:
        return self.ref * math.exp(z) if self.log else self.ref * z

    def z(self, value: float) -> float:
        return math.log(value / self.ref) if self.log else value / self.ref

    @property
    def z_bounds(self) -> tuple[float, float]:
        return self.z(self.low), self.z(self.high)

    def std(self, value: float, z_std: float) -> float:
        """The standard error of the value from that of z (first order)."""
        return abs(value) * z_std if self.log else self.ref * z_std


def check_names(names: Any) -> list[str]:
    """The fit set, each a plant parameter or payload_mass (else one clear error)."""
    out = []
    for name in names:
        name = name.strip()
        if not name:
            continue
        if name != PAYLOAD and name not in PHYSICS:
            close = [p for p in PHYSICS if p.split(".")[-1] == name.split(".")[-1]]
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ParameterError(f"--fit {name}: no plant parameter of that name{hint}")
        if name in out:
            raise ParameterError(f"--fit {name}: named twice")
        out.append(name)
    if not out:
        raise ParameterError("--fit: nothing to fit")
    return out


def fit_parameters(
    names: list[str], base: PlantParams, payload_initial: list[float]
) -> list[FitParameter]:
    """The scaled variables of ``names`` around ``base`` (one payload per segment group)."""
    out = []
    for name in names:
        if name == PAYLOAD:
            for group, m0 in enumerate(payload_initial):
                lo, hi = PAYLOAD_RANGE
                m0 = min(max(m0, lo * 2), hi / 2)
                out.append(FitParameter(name, m0, lo, hi, True, m0, group))
            continue
        spec = spec_at(base, name)
        initial = float(flatten(base)[name])
        if name in LINEAR:
            motor = getattr(base, name.split(".")[0])
            ref = FRICTION_REF * motor.rated_torque
            high = min(spec.high, 20.0 * ref + 2.0 * initial)
            # (0, the report's frictionless motor, is a bound: start inside, at the scale)
            start = initial if initial > 0.0 else ref
            out.append(FitParameter(name, start, max(spec.low, 0.0), high, False, ref))
            continue
        if not initial > 0.0:
            raise ParameterError(
                f"--fit {name}: its initial value {initial} is not > 0 (log-scaled): give one "
                f"with --initial or --fix"
            )
        low = max(spec.low, initial / SPAN, 1e-300)
        high = min(spec.high, initial * SPAN)
        out.append(FitParameter(name, initial, low, high, True, initial))
    return out


def plant_with(base: PlantParams, values: dict[str, float]) -> PlantParams:
    """``base`` with the dotted plant parameters of ``values`` (payload_mass ignored)."""
    physics = {k: v for k, v in values.items() if k != PAYLOAD}
    return config_from_values(base, physics) if physics else base


__all__ = [
    "DEFAULT_FIT",
    "FD_STEP",
    "PAYLOAD",
    "FitParameter",
    "check_names",
    "fit_parameters",
    "plant_with",
]
