"""Declared, validated parameters: each dataclass field carries its unit and valid range.

    @dataclass(frozen=True)
    class Motor(Validated):
        resistance: float = quantity(21.0, "ohm", 0.01, 1e3, "armature resistance R")

``Validated.__post_init__`` checks every declared field and raises ``ParameterError`` naming
the field, its value and the range. ``describe(cls)`` renders the table for docs and errors.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any


class ParameterError(ValueError):
    """A parameter is of the wrong type or outside its valid range."""


@dataclass(frozen=True)
class Spec:
    unit: str
    low: float
    high: float
    doc: str
    integer: bool = False


def quantity(
    default: Any, unit: str, low: float, high: float, doc: str = "", integer: bool = False
) -> Any:
    """A dataclass field with a unit and a closed valid range [low, high]."""
    return field(default=default, metadata={"spec": Spec(unit, low, high, doc, integer)})


def check_value(name: str, value: Any, spec: Spec) -> None:
    """Raise ParameterError unless ``value`` is a real number inside ``spec``'s range."""
    valid = f"[{spec.low}, {spec.high}] {spec.unit}"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(
            f"{name} must be a number in the valid range {valid}, "
            f"got {type(value).__name__} {value!r}"
        )
    # range (and finiteness) before the whole-number test: int() of NaN / inf would raise
    if not math.isfinite(value) or not (spec.low <= value <= spec.high):
        raise ParameterError(f"{name} = {value!r} {spec.unit} is outside the valid range {valid}")
    if spec.integer and int(value) != value:
        raise ParameterError(f"{name} = {value!r} must be a whole number in the range {valid}")


class Validated:
    """Mixin for frozen dataclasses whose fields are declared with ``quantity``."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            spec = f.metadata.get("spec")
            if spec is not None:
                check_value(f"{type(self).__name__}.{f.name}", getattr(self, f.name), spec)
        self.check_consistency()

    def check_consistency(self) -> None:
        """Cross-field checks; override where fields constrain each other."""


def spec_of(cls: type, name: str) -> Spec:
    """The declared Spec of field ``name`` of dataclass ``cls``."""
    for f in dataclasses.fields(cls):
        if f.name == name and "spec" in f.metadata:
            return f.metadata["spec"]
    raise KeyError(f"{cls.__name__} has no declared quantity {name!r}")


def describe(cls: type) -> str:
    """A Markdown table of a Validated dataclass: field, default, unit, range, meaning."""
    rows = ["| field | default | unit | range | meaning |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        spec = f.metadata.get("spec")
        if spec is None:
            continue
        rows.append(
            f"| {f.name} | {f.default!r} | {spec.unit} | [{spec.low}, {spec.high}] | {spec.doc} |"
        )
    return "\n".join(rows)
