"""One scored case: run it (ROS-free on the sweeps engine, or in the lockstep graph), then its
row of criteria (the report's, sections 1, 3-4, 5 and 6-1) and a few decimated traces for the
plots. Units are in the names.

    the sweeps row (``mm_control.sweeps.rows``): per move i max / RMS |phi - phi_d| and the time
        after the planned end to settle in 0.05 deg (``move{i}_max_error_deg``, ...), the
        run's worst, the nut at the end of each payload interval against the true balance
        point m g l / (k r) (``nut_error_true_mm``), the ratings, ``passed`` (the sweep's
        ``PassSpec``: max error <= 0.5 deg, settled <= 1.5 s after each move, overshoot <= 5 %,
        every rating kept)
    micro_rms_torque_mNm   RMS of k_i I_m over the run (the report's selection criterion)
    micro_energy_J         the micro winding's loss, integral of R_m I_m^2 dt (true R_m)
    {micro,macro}_time_at_voltage_limit_s   commanded |V| at the 27.5 V supply
    {micro,macro}_time_at_current_limit_s   true |I| within 1 % of the limit in force
    supervisor_trips       the safety supervisors' trips (graph cases; ROS-free: 0)

A case that raises or diverges keeps the sweeps worker's status and never passes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mm_control.analysis import AnalysisConfig, analyze, run_from_result
from mm_control.runs.closed_loop import ClosedLoopResult
from mm_control.runs.scenario_file import ScenarioSpec
from mm_control.runs.scenario_run import build_spec, run_built
from mm_control.sweeps.cases import build_case
from mm_control.sweeps.rows import pass_flags, report_metrics, shape_of
from mm_control.sweeps.sweep_file import Case, PassSpec, SweepSpec
from mm_control.sweeps.worker import DIVERGED, OK, base_row, divergence, failure
from mm_sim.model.params import PlantParams

TRACE_PERIOD = 0.01  # s between the kept samples of the traces (plots)
V_LIMIT_SLACK = 1e-6  # V: a command this close to the supply counts as at the limit
I_LIMIT_FRACTION = 0.99  # a current above this fraction of the limit in force is at it


@dataclass(frozen=True)
class ScoreTask:
    """One case of one suite part for one controller (picklable: sent to a worker)."""

    controller: str  # the controller's name in the scoreboard
    part: str  # the suite part (its sweep or scenario name)
    sweep: SweepSpec
    case: Case


def limit_times(result: ClosedLoopResult) -> dict[str, float]:
    """Seconds at the voltage and current limits, per motor."""
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0
    out: dict[str, float] = {}
    at_v = np.abs(result.voltages) >= result.max_voltage - V_LIMIT_SLACK
    limits = result.extras.get("current_limits")
    for i, motor in enumerate(("micro", "macro")):
        out[f"{motor}_time_at_voltage_limit_s"] = float(np.count_nonzero(at_v[:, i]) * dt)
        if limits is None:  # (a graph result has no limit column: the continuous rating)
            limit = np.full(len(result.t), result.continuous_current)
        else:
            limit = limits[:, i]
        at_i = np.abs(result.currents[:, i]) >= I_LIMIT_FRACTION * limit
        out[f"{motor}_time_at_current_limit_s"] = float(np.count_nonzero(at_i) * dt)
    return out


def effort(result: ClosedLoopResult, plant: PlantParams) -> dict[str, float]:
    """The micro actuator's RMS torque [mN m] and winding loss [J] over the run."""
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0
    i_m = result.currents[:, 0]
    return {
        "micro_rms_torque_mNm": 1e3 * result.rms_torque()[0],
        "micro_energy_J": float(plant.micro.resistance * np.sum(i_m * i_m) * dt),
    }


def traces(result: ClosedLoopResult) -> dict[str, list[float]]:
    """|phi - phi_d| [deg] and the micro torque [mN m], every ``TRACE_PERIOD`` s."""
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else TRACE_PERIOD
    step = max(1, round(TRACE_PERIOD / dt))
    return {
        "t": [round(float(x), 6) for x in result.t[::step]],
        "abs_error_deg": np.degrees(np.abs(result.error[::step])).tolist(),
        "micro_torque_mNm": (1e3 * result.torques[::step, 0]).tolist(),
    }


def criteria(
    result: ClosedLoopResult,
    true_params: PlantParams,
    model: PlantParams,
    sweep: SweepSpec | None,
    passing: PassSpec,
) -> dict[str, Any]:
    """The row of a finished run (see the module docstring); status and pass flags too."""
    row: dict[str, Any] = {"sim_s": float(result.t[-1] - result.t[0])}
    why = divergence(result, passing)
    try:
        config = AnalysisConfig(
            plant=true_params,
            model=model,
            tracking_spec_deg=passing.error_deg,
            settle_band_deg=passing.settle_band_deg,
        )
        report = analyze(run_from_result(result), config)
        shape = shape_of(sweep) if sweep is not None else (len(report.moves), len(report.payload))
        metrics = report_metrics(report, *shape)
    except Exception as err:  # (a diverged run may leave the analysis nothing to measure)
        if why is None:
            raise
        metrics = {}
        why += f"; analysis: {type(err).__name__}: {err}"
    row.update(metrics)
    row.update(effort(result, true_params))
    row.update(limit_times(result))
    row.update(pass_flags(metrics, passing, ran=why is None))
    row["status"], row["error"] = (OK, "") if why is None else (DIVERGED, why)
    return row


def score_case(task: ScoreTask) -> dict[str, Any]:
    """Build, run and score one ROS-free case (a worker's job): its row, with traces."""
    wall0 = time.perf_counter()
    row: dict[str, Any] = {"controller": task.controller, "part": task.part}
    row.update(base_row(task.case))
    try:
        built = build_case(task.sweep, task.case)
        setup = build_spec(built.spec)
        result = run_built(built.spec, setup)
        row.update(
            criteria(
                result,
                setup.true_params,
                setup.controllers.model,
                task.sweep,
                task.sweep.passing,
            )
        )
        row["supervisor_trips"] = 0  # (the ROS-free loop has no supervisor)
        row["traces"] = traces(result)
    except Exception as err:
        row.update(failure(f"{type(err).__name__}: {err}"))
    row["wall_s"] = time.perf_counter() - wall0
    return row


def score_graph_case(controller: str, spec: ScenarioSpec) -> dict[str, Any]:
    """Run one scenario in the in-process lockstep graph (rclpy initialised) and score it;
    its supervisors' trips counted."""
    from mm_control.runs.graph import LockstepGraph
    from mm_control.runs.scenario_run import check_spec, controller_setup, controller_values

    wall0 = time.perf_counter()
    row: dict[str, Any] = {"controller": controller, "part": spec.scenario.name}
    row.update({"case_id": spec.scenario.name, "index": 0})
    try:
        true_params = check_spec_physics(spec, check_spec)
        model = controller_setup(controller_values(spec)).model
        graph = LockstepGraph(
            spec.scenario,
            params_file=str(spec.controller_config),
            seed=spec.seed,
            namespace=f"/score_{abs(hash((controller, spec.scenario.name))) % 10**8}",
            plant_overrides=spec.plant_overrides,
            controller_overrides=spec.controller_overrides,
        )
        try:
            result = graph.run()
            trips = graph.tracking.supervisor.trips + graph.balancing.supervisor.trips
        finally:
            graph.shutdown()
        row.update(criteria(result, true_params, model, None, PassSpec()))
        row["supervisor_trips"] = int(trips)
        row["traces"] = traces(result)
    except Exception as err:
        row.update(failure(f"{type(err).__name__}: {err}"))
    row["wall_s"] = time.perf_counter() - wall0
    return row


def check_spec_physics(spec: ScenarioSpec, check: Any) -> PlantParams:
    """The scenario's true physics (its faults set aside: the ROS-free check refuses them)."""
    import dataclasses

    bare = dataclasses.replace(
        spec, scenario=dataclasses.replace(spec.scenario, faults=(), resets=())
    )
    return check(bare)


def finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


__all__ = [
    "ScoreTask",
    "check_spec_physics",
    "criteria",
    "effort",
    "finite",
    "limit_times",
    "score_case",
    "score_graph_case",
    "traces",
]
