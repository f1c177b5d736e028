"""The issue's closed-loop scenarios as data, and a ROS-free way to run them.

    chapter5_move(move_time)   true payload 2 kg, controllers believe 0.35 kg, nut at the 0.35 kg
                               balance point (0.35 g l/(k r) = 32.2 mm), link at 60 deg, cubic
                               60 -> 90 deg in ``move_time`` s, then hold
    pick_and_place()           hold 90 deg with 0.35 kg; pick 2 kg at 1 s (while holding); move
                               to 40 deg in 1.5 s from 3 s; place (0.35 kg) at 6.5 s; move to
                               140 deg in 1.5 s from 8.5 s; hold to 12 s

``run_scenario`` builds the plant (inductive electrics, default sensor noise, 512 cpt, 1 kHz
unless ``plant_params`` says otherwise), the controllers of a ``ControllerConfig`` and runs
``closed_loop.run_closed_loop``. The ROS end-to-end tests can use the same definitions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mm_control.laws.controller_config import ControllerConfig, build_controllers
from mm_control.laws.planner import CubicPlan, ViaPoint, plan_cubic
from mm_control.runs.closed_loop import ClosedLoopResult, run_closed_loop
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

DEG = math.pi / 180.0


def balance_point(m: float, params: PlantParams | None = None) -> float:
    """m g l / (k r) [m]."""
    return (params or PlantParams()).link.balance_point(m)


@dataclass(frozen=True)
class Phase:
    """A named time window of a scenario and the payload that is true in it."""

    name: str
    start: float
    end: float
    payload: float


@dataclass(frozen=True)
class Scenario:
    name: str
    initial: InitialConditions
    start_goal: tuple[ViaPoint, ...]  # the first goal, planned at t = 0 from the start angle
    duration: float
    goals: tuple[tuple[float, tuple[ViaPoint, ...]], ...] = ()  # later goals (t, points)
    payload_changes: tuple[tuple[float, float], ...] = ()  # (t, kg)
    faults: tuple[Any, ...] = ()  # mm_sim.model.faults.Fault, injected by the plant
    resets: tuple[tuple[float, str], ...] = ()  # (t, "amplifier" | "supervisor" | "all")
    phases: tuple[Phase, ...] = field(default_factory=tuple)

    def initial_plan(self) -> CubicPlan:
        phi0 = self.initial.link_angle
        if not self.start_goal:
            return CubicPlan.hold(0.0, phi0)
        return plan_cubic(0.0, phi0, 0.0, self.start_goal)


def chapter5_move(move_time: float = 3.0, hold: float = 2.5) -> Scenario:
    """The report's chapter-5 case: unknown 2 kg payload, 60 -> 90 deg in ``move_time``."""
    return Scenario(
        name=f"chapter5_move_{move_time:g}s",
        initial=InitialConditions(
            link_angle=60 * DEG, nut_position=balance_point(0.35), payload_mass=2.0
        ),
        start_goal=(ViaPoint(90 * DEG, move_time),),
        duration=move_time + hold,
        phases=(
            Phase("move", 0.0, move_time, 2.0),
            Phase("hold", move_time, move_time + hold, 2.0),
        ),
    )


def pick_and_place() -> Scenario:
    return Scenario(
        name="pick_and_place",
        initial=InitialConditions(
            link_angle=90 * DEG, nut_position=balance_point(0.35), payload_mass=0.35
        ),
        start_goal=(),
        duration=12.0,
        goals=((3.0, (ViaPoint(40 * DEG, 1.5),)), (8.5, (ViaPoint(140 * DEG, 1.5),))),
        payload_changes=((1.0, 2.0), (6.5, 0.35)),
        phases=(
            Phase("hold 90 deg, 0.35 kg", 0.0, 1.0, 0.35),
            Phase("pick 2 kg at 90 deg", 1.0, 3.0, 2.0),
            Phase("move to 40 deg", 3.0, 4.5, 2.0),
            Phase("hold 40 deg", 4.5, 6.5, 2.0),
            Phase("place at 40 deg", 6.5, 8.5, 0.35),
            Phase("move to 140 deg", 8.5, 10.0, 0.35),
            Phase("hold 140 deg", 10.0, 12.0, 0.35),
        ),
    )


def run_scenario(
    scenario: Scenario,
    config: ControllerConfig,
    seed: int = 0,
    plant_params: PlantParams | None = None,
    model_params: PlantParams | None = None,
    observer: Any = None,
) -> ClosedLoopResult:
    """Run ``scenario`` with the controllers of ``config``; the controllers' nominal model is
    ``model_params`` (default: the plant's parameters); ``observer`` as in run_closed_loop."""
    params = plant_params or PlantParams(electrical_model="inductive")
    plant = JointPlant(params, scenario.initial, seed=seed)
    pair = build_controllers(config, model_params or params)
    return run_closed_loop(
        plant,
        scenario.initial_plan(),
        pair.micro,
        pair.macro,
        scenario.duration,
        measurement=config.measurement,
        payload_changes=scenario.payload_changes,
        goals=scenario.goals,
        observer=observer,
    )
