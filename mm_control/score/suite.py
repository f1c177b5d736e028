"""Scoring suites: a versioned list of sweep files (run ROS-free on the sweeps engine) and
scenario files (run in the lockstep graph: faults, the safety supervisor), as YAML.

    name: standard
    version: 1
    sweeps: [moves.yaml, chapter5.yaml, pick_and_place.yaml, mismatch.yaml]
    graph: [fault_encoder_dropout.yaml]
    plant: {back_emf_noise_std: 0.0}   # optional: mm_plant parameters set in every case

Files are found next to the suite file. ``standard`` and ``quick`` name the shipped suites
(config/score/). Every case runs with each controller under test in place of its scenario's
controller file (``for_controller``); seeds and everything else stay the suite's. A bad suite
file, a missing part or a controller config that the nodes would refuse is one ``SuiteError``
naming it, before anything runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mm_control.laws.controller_config import (
    controller_config_from_values,
    controller_file_values,
)
from mm_control.runs.scenario_file import (
    MODEL_PREFIX,
    ScenarioError,
    ScenarioSpec,
    config_dir,
    load_scenario,
)
from mm_control.sweeps.axes import SweepError
from mm_control.sweeps.sweep_file import SweepSpec, load_sweep
from mm_msgs_py.validation import ParameterError

SHIPPED = ("standard", "quick")
KEYS = {"name", "version", "sweeps", "graph", "plant"}


class SuiteError(ValueError):
    """A suite file, one of its parts or a controller under test is refused (the message
    names it)."""


@dataclass(frozen=True)
class Suite:
    name: str
    version: int
    source: Path
    sweeps: tuple[SweepSpec, ...]  # ROS-free parts
    graph: tuple[ScenarioSpec, ...]  # lockstep-graph parts
    plant: dict[str, Any] = dataclasses.field(default_factory=dict)  # set in every case

    @property
    def label(self) -> str:
        return f"{self.name} v{self.version}"


def suite_path(name: str | Path) -> Path:
    """A shipped suite's file (``standard``, ``quick``) or the file given."""
    if str(name) in SHIPPED:
        return config_dir() / "score" / f"{name}.yaml"
    path = Path(name)
    if not path.is_file():
        raise SuiteError(f"suite {str(name)!r} is neither one of {SHIPPED} nor a file")
    return path


def load_suite(name: str | Path) -> Suite:
    """Read and validate a suite (every part loaded: its cases are checked when scored)."""
    path = suite_path(name)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise SuiteError(f"{path}: {err}") from None
    if not isinstance(raw, dict) or set(raw) - KEYS:
        extra = sorted(set(raw) - KEYS) if isinstance(raw, dict) else raw
        raise SuiteError(f"{path}: unknown keys {extra} (allowed: {sorted(KEYS)})")
    version = raw.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise SuiteError(f"{path}: version must be a whole number >= 1, got {version!r}")
    parts: dict[str, list[Any]] = {"sweeps": [], "graph": []}
    for key, load in (("sweeps", load_sweep), ("graph", load_scenario)):
        names = raw.get(key) or []
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise SuiteError(f"{path}: {key} must be a list of file names")
        for n in names:
            try:
                parts[key].append(load(path.parent / n))
            except (SweepError, ScenarioError) as err:
                raise SuiteError(f"{path}: {key} {n}: {err}") from None
    plant = raw.get("plant") or {}
    if not isinstance(plant, dict) or not all(
        isinstance(v, (bool, int, float, str)) for v in plant.values()
    ):
        raise SuiteError(f"{path}: plant must be a mapping of mm_plant parameters to scalars")
    if not parts["sweeps"] and not parts["graph"]:
        raise SuiteError(f"{path}: no sweeps and no graph scenarios: an empty suite")
    return Suite(
        str(raw.get("name", path.stem)),
        version,
        path.resolve(),
        tuple(parts["sweeps"]),
        tuple(parts["graph"]),
        dict(plant),
    )


def check_controller(path: Path) -> None:
    """The controller file as the nodes would read it (``SuiteError`` naming the file)."""
    if not path.is_file():
        raise SuiteError(f"controller config {str(path)!r}: no such file")
    try:
        values = controller_file_values(path)
        controller_config_from_values(
            {k: v for k, v in values.items() if not k.startswith(MODEL_PREFIX)}
        )
    except (ParameterError, ValueError, OSError, yaml.YAMLError) as err:
        raise SuiteError(f"controller config {path}: {err}") from None


def for_controller(part: Any, config: Path, plant: dict[str, Any] | None = None) -> Any:
    """A sweep (or graph scenario) of the suite with ``config`` as its controller file (and
    the suite's ``plant`` parameters over the scenario's)."""

    def spec(s: ScenarioSpec) -> ScenarioSpec:
        overrides = {**s.plant_overrides, **(plant or {})}
        return dataclasses.replace(s, controller_config=config, plant_overrides=overrides)

    if isinstance(part, SweepSpec):
        return dataclasses.replace(part, base=spec(part.base))
    return spec(part)


__all__ = [
    "SHIPPED",
    "Suite",
    "SuiteError",
    "check_controller",
    "for_controller",
    "load_suite",
    "suite_path",
]
