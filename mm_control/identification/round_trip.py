"""The round trip: the fitted twin re-runs the recorded scenario through the ROS graph, and
its bag is compared with the recording.

    round_trip(scenario, recording, cases, directory) -> {name: BagDifference}

Each case is a twin: the scenario file with its ``plant.physics`` replaced by the case's
physics (a params file's, e.g. the one ``mm_arm identify --params-out`` wrote; ``{}`` = the
report's) and optionally another noise seed. Each is run by ``mm_arm run`` in a process of
its own (the lockstep graph: plant, planner, both controllers, the recorder: the same nodes a
real arm runs with) and its bag read as a real arm's (``load_measured``: feedback only). The
difference to the recording, sample by sample from the first feedback sample on:

    d_c = sqrt(mean_k (y_c,twin[k] - y_c,recording[k])^2)    for c in counts micro / macro,
                                                              currents micro / macro

and the link-angle difference the micro counts make (the micro encoder sees the link through
the 410:1 gear). The yardstick "within the noise" is the same scenario on the true physics
with another noise seed (known only for an emulated recording: the tests and the bench).
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mm_control.bags.measured import MeasuredRun, load_measured
from mm_control.identification.outputs import read_params_file
from mm_control.runs.scenario_file import load_scenario
from mm_sim.model.params import PlantParams


@dataclass(frozen=True)
class TwinCase:
    """One twin of the round trip: ``physics`` (dotted names) replaces the scenario's
    ``plant.physics``; ``seed`` (None: the scenario's) its sensor-noise seed."""

    name: str
    physics: dict[str, float]
    seed: int | None = None


@dataclass(frozen=True)
class BagDifference:
    """RMS differences of a twin's bag to the recording over ``samples`` samples."""

    counts: tuple[float, float]  # counts, micro / macro
    current: tuple[float, float]  # A, micro / macro
    link_angle_deg: float  # the micro counts' difference as link angle
    samples: int
    bag: str

    def as_dict(self) -> dict[str, Any]:
        return {
            "rms_micro_counts": self.counts[0],
            "rms_macro_counts": self.counts[1],
            "rms_micro_current_A": self.current[0],
            "rms_macro_current_A": self.current[1],
            "rms_link_angle_deg": self.link_angle_deg,
            "samples": self.samples,
            "bag": self.bag,
        }


def physics_of_params_file(path: str | Path) -> dict[str, float]:
    """A params file's physics: its dotted values (a scenario's ``plant.physics``), without
    the payload and the node's other parameters."""
    return {k: float(v) for k, v in read_params_file(path).items() if "." in k}


def twin_scenario(
    scenario: str | Path, physics: dict[str, float], path: str | Path, seed: int | None = None
) -> Path:
    """Write the scenario file ``scenario`` with ``plant.physics`` = ``physics`` (and the
    noise seed ``seed``) at ``path``; the controller file resolved to where the original's
    is. Validated as ``mm_arm run`` will read it."""
    spec = load_scenario(scenario)
    raw = yaml.safe_load(Path(scenario).read_text())
    raw.setdefault("plant", {})
    raw["plant"] = {**(raw["plant"] or {}), "physics": dict(physics)}
    raw["controller_config"] = str(spec.controller_config)
    if seed is not None:
        raw["seed"] = int(seed)
    raw.pop("variants", None)  # (the twin runs the scenario's own controllers)
    path = Path(path)
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    load_scenario(path)
    return path


def run_scenario(scenario: Path, out_dir: Path) -> Path:
    """``mm_arm run SCENARIO -o OUT_DIR --no-plots --no-viz`` in a process of its own (the
    graph has its own rclpy context there); the bag's path. RuntimeError if it fails."""
    cmd = [sys.executable, "-m", "mm_control.cli", "run", str(scenario), "-o", str(out_dir)]
    done = subprocess.run(
        [*cmd, "--no-plots", "--no-viz"], capture_output=True, text=True, check=False
    )
    bag = out_dir / "bag"
    if done.returncode != 0 or not bag.exists():
        tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-5:])
        raise RuntimeError(f"mm_arm run {scenario} failed ({done.returncode}): {tail}")
    return bag


def bag_difference(
    twin: MeasuredRun, recording: MeasuredRun, bag: str = "", plant: PlantParams | None = None
) -> BagDifference:
    """The RMS differences of the module docstring over the samples both runs have
    (``plant``: the geometry that turns micro counts into link angle; the report's)."""
    n = min(len(twin), len(recording))
    d_counts = np.sqrt(np.mean((twin.counts[:n] - recording.counts[:n]) ** 2, axis=0))
    d_current = np.sqrt(np.mean((twin.current[:n] - recording.current[:n]) ** 2, axis=0))
    p = (plant or PlantParams()).transmission
    link_deg = float(d_counts[0]) * 360.0 / (p.counts_per_turn * p.micro_gear_ratio)
    return BagDifference(
        (float(d_counts[0]), float(d_counts[1])),
        (float(d_current[0]), float(d_current[1])),
        link_deg,
        n,
        bag,
    )


def round_trip(
    scenario: str | Path,
    recording: str | Path | MeasuredRun,
    cases: list[TwinCase],
    directory: str | Path,
    namespace: str | None = None,
) -> dict[str, BagDifference]:
    """Run each twin of ``cases`` on ``scenario`` through the graph (in ``directory``: one
    scenario file and one results folder per case) and compare its bag with ``recording``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if not isinstance(recording, MeasuredRun):
        recording = load_measured(recording, namespace)
    out = {}
    for i, case in enumerate(cases):
        file = twin_scenario(scenario, case.physics, directory / f"twin_{i}.yaml", case.seed)
        bag = run_scenario(file, directory / f"twin_{i}")
        out[case.name] = bag_difference(load_measured(bag), recording, str(bag))
    return out


def format_difference(name: str, d: BagDifference) -> str:
    return (
        f"round trip ({name}): RMS difference to the recording over {d.samples} samples: "
        f"counts {d.counts[0]:.2f} / {d.counts[1]:.2f}, current {d.current[0] * 1e3:.2f} / "
        f"{d.current[1] * 1e3:.2f} mA, link angle {d.link_angle_deg:.4f} deg"
    )


__all__ = [
    "BagDifference",
    "TwinCase",
    "bag_difference",
    "format_difference",
    "physics_of_params_file",
    "round_trip",
    "run_scenario",
    "twin_scenario",
]
