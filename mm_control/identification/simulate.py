"""The twin replayed over shooting windows: what the model predicts the sensors read.

    simulate_window(params, payload, x0, commands) -> (n, 4) array
        columns: micro counts, macro counts (continuous), micro current, macro current [A]

The twin is the plant itself, ``mm_sim.model.plant.JointPlant`` (its integrator, its bridges'
clamp and current limit): the fit follows whatever the plant does, never a second copy of its
equations. Its sensor noise is off (the sensors do not act on the physics). The prediction is
the noise-free continuous one: the motor angle in counts, q cpt / 2 pi - 1/2 (the mean of the
encoder's floor over a count), and the true currents: the plant's state (``JointPlant.state``,
the layout of ``mm_sim.model.dynamics``: in the inductive model the currents are states) or,
in the quasi-static model, its ``GroundTruth`` by field name.
Row 0 is the window's initial state (its currents are not predicted: NaN; the twin starts a
window with zero current, which the electrical time constants of 65 and 316 us forget within
the first period).

``run_task`` is the pool's unit of work: one parameter set over a chunk of windows.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from mm_msgs_py.units import TWO_PI
from mm_sim.model.dynamics import BETA, MACRO_CURRENT, MICRO_CURRENT, THETA
from mm_sim.model.params import InitialConditions, PlantParams, SensorParams
from mm_sim.model.plant import JointPlant

_QUIET = SensorParams(
    back_emf_noise_std=0.0, velocity_filter_time_constant=0.0, current_noise_std=0.0
)


def quiet(params: PlantParams) -> PlantParams:
    """``params`` with the sensors' noise and filter off (the physics unchanged)."""
    return dataclasses.replace(params, sensors=_QUIET)


def initial_conditions(params: PlantParams, payload: float, x0: Any) -> InitialConditions:
    """The plant's InitialConditions of motor-side state x0 = (beta, beta', theta, theta')."""
    tr = params.transmission
    kg, lead, kG = tr.micro_gear_ratio, tr.screw_lead, tr.macro_gear_ratio
    return InitialConditions(
        link_angle=float(x0[0]) / kg,
        link_rate=float(x0[1]) / kg,
        nut_position=lead * float(x0[2]) / kG,
        nut_rate=lead * float(x0[3]) / kG,
        payload_mass=float(payload),
    )


def simulate_window(
    params: PlantParams, payload: float, x0: Any, commands: np.ndarray
) -> np.ndarray:
    """The twin's predicted sensor readings over one window (see the module docstring);
    ``commands[k]`` are the voltages held over period k (the last row is not used)."""
    n = len(commands)
    plant = JointPlant(params, initial_conditions(params, payload, x0), seed=0)
    scale = params.transmission.counts_per_turn / TWO_PI
    out = np.empty((n, 4))
    gt = plant.ground_truth
    out[0] = gt.micro_angle * scale - 0.5, gt.macro_angle * scale - 0.5, np.nan, np.nan
    step = plant.step
    rows = out.tolist()
    if params.inductive:  # the currents are states: read the state (no GroundTruth built)
        for k in range(n - 1):
            step(commands[k, 0], commands[k, 1])
            x = plant.state
            rows[k + 1] = [
                x[BETA] * scale - 0.5,
                x[THETA] * scale - 0.5,
                x[MICRO_CURRENT],
                x[MACRO_CURRENT],
            ]
        return np.array(rows)
    for k in range(n - 1):
        step(commands[k, 0], commands[k, 1])
        gt = plant.ground_truth
        rows[k + 1] = [
            gt.micro_angle * scale - 0.5,
            gt.macro_angle * scale - 0.5,
            gt.micro_current,
            gt.macro_current,
        ]
    return np.array(rows)


@dataclasses.dataclass(frozen=True)
class Task:
    """One parameter set over some windows: (params, payload per group) and per window its
    index, initial state and commands."""

    params: PlantParams
    payloads: tuple[float, ...]
    windows: tuple[tuple[int, int, tuple[float, ...], np.ndarray], ...]  # (index, group, x0, V)
    tag: Any = None


@dataclasses.dataclass(frozen=True)
class TaskResult:
    predictions: list[tuple[int, np.ndarray]]  # (window index, prediction)
    cpu_s: float  # the worker's CPU time for it (the load of the machine aside)


def run_task(task: Task) -> TaskResult:
    """The prediction of every window of ``task``."""
    cpu = time.process_time()
    params = quiet(task.params)
    out = []
    for index, group, x0, commands in task.windows:
        try:
            pred = simulate_window(params, task.payloads[group], x0, commands)
        except ValueError:  # a state the plant refuses (far outside its travel): no fit
            pred = np.full((len(commands), 4), np.nan)
        out.append((index, pred))
    return TaskResult(out, time.process_time() - cpu)


__all__ = ["Task", "TaskResult", "initial_conditions", "quiet", "run_task", "simulate_window"]
