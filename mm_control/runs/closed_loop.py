"""A ROS-free closed loop: JointPlant + measurement + micro and macro laws, one period a step.

Per control period k, at t_k = k T (what the lockstep ROS graph does, without the transport):

    feedback_k = plant.feedback                      (counts, back-EMF velocity, current)
    the controllers' MeasurementProcessor -> Measurement (one for both: the two nodes'
    processors see the same samples with the same configuration, so they measure the same)
    events due at t_k: payload changes (plant.set_payload_mass), new goals (replan)
    macro law gets the mass estimate the micro law published at t_{k-1} (one period late,
    as over the ``payload/mass_estimate`` topic), then V_m = micro.update, V_M = macro.update
    plant.step(V_m, V_M)

Ground truth is read for the record only, never passed to a controller. ``ClosedLoopResult``
holds the arrays (one row per sample), the plans in force, and the limit checks the scenarios
assert; its metric helpers are those of ``mm_msgs_py.metrics`` (shared with bag analysis:
``mm_control.analysis.run_from_result`` turns a result into the ``RunData`` a bag gives). An
``observer`` sees every period's messages (``LoopStep``), e.g. to write them to a bag.
"""

from __future__ import annotations

import math
import time
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Protocol

import numpy as np

from mm_control.laws.measurement import Measurement, MeasurementConfig, MeasurementProcessor
from mm_control.laws.planner import CubicPlan, PlannerLimits, ViaPoint, replan
from mm_control.laws.tracking import TrackingController, TrackingState
from mm_msgs_py import metrics
from mm_msgs_py.messages import GroundTruth, MotorFeedback
from mm_msgs_py.units import Transmission
from mm_sim.model.plant import JointPlant

_TS = {f.name: i for i, f in enumerate(fields(TrackingState))}  # column of each field


class MicroLaw(Protocol):
    mass_estimate: float

    def set_plan(self, plan: CubicPlan) -> None: ...
    def update(self, t: float, dt: float, measurement: Measurement) -> float: ...


class MacroLaw(Protocol):
    def set_mass_estimate(self, m_hat: float) -> None: ...
    def update(self, t: float, dt: float, measurement: Measurement) -> float: ...


@dataclass(frozen=True)
class LoopStep:
    """One period of ``run_closed_loop`` as the ROS graph would publish it (for an observer).

    ``ground_truth`` and ``feedback`` are sample k (read before this period's events, as the
    plant publishes them); the voltages, the published mass estimate and the laws' states are
    the controllers' answers to it; ``new_plan`` is the plan set at this sample (the first one
    at k = 0, then one per goal), with the goal's points in ``goal``.
    """

    k: int
    t: float
    feedback: MotorFeedback
    ground_truth: GroundTruth
    micro_voltage: float
    macro_voltage: float
    mass_estimate: float
    micro_state: Any
    macro_state: Any
    new_plan: CubicPlan | None
    goal: tuple[ViaPoint, ...] | None
    plant: JointPlant


@dataclass
class ClosedLoopResult:
    """Recorded run. Angles rad, nut m, voltages V (commanded), currents A, speeds rad/s
    (motor side), torques N m (motor side, k_i I)."""

    t: np.ndarray
    phi: np.ndarray
    phi_d: np.ndarray
    a: np.ndarray
    a_balance_of_estimate: np.ndarray  # m_hat g l / (k r)
    m_hat: np.ndarray
    m_true: np.ndarray
    voltages: np.ndarray  # (N, 2): micro, macro commands
    currents: np.ndarray  # (N, 2): true currents
    speeds: np.ndarray  # (N, 2): beta', theta'
    torques: np.ndarray  # (N, 2): k_i I_m, k_I I_M
    nut_speed: np.ndarray  # a' [m/s]
    longest_surge: tuple[float, float]  # s: longest run above the continuous current
    rated_torque: tuple[float, float]
    rated_speed: tuple[float, float]
    max_voltage: float
    continuous_current: float
    surge_current: float
    surge_duration: float
    wall_time: float = 0.0
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    # (time set [s], plan): the initial plan at t = 0, then one per goal
    plans: list[tuple[float, CubicPlan]] = field(default_factory=list)

    @property
    def error(self) -> np.ndarray:
        return self.phi - self.phi_d

    def window(self, t0: float, t1: float) -> np.ndarray:
        """Boolean mask of samples with t0 <= t <= t1 (with half a period of slack)."""
        return metrics.window(self.t, t0, t1)

    def max_abs_error(self, t0: float, t1: float) -> float:
        return float(metrics.peak_abs(self.error, self.window(t0, t1)))

    def at(self, t: float) -> int:
        return metrics.index_at(self.t, t)

    def settling_time(
        self,
        signal: np.ndarray,
        target: float | np.ndarray,
        tol: float,
        t_from: float = 0.0,
        t_to: float | None = None,
    ) -> float:
        """Time after t_from from which |signal - target| <= tol up to t_to (inf if never)."""
        return metrics.settling_time(self.t, signal, target, tol, t_from, t_to)

    def rms_torque(self, t0: float | None = None, t1: float | None = None) -> tuple[float, float]:
        mask = self.window(self.t[0] if t0 is None else t0, self.t[-1] if t1 is None else t1)
        rms = metrics.rms(self.torques, mask)
        return float(rms[0]), float(rms[1])

    def limit_report(self) -> dict[str, float]:
        """Peaks and RMS next to the hardware limits (report table 5-3, section 2-3-1)."""
        pk_v = metrics.peak_abs(self.voltages)
        pk_i = metrics.peak_abs(self.currents)
        pk_w = metrics.peak_abs(self.speeds)
        pk_tau = metrics.peak_abs(self.torques)
        rms = self.rms_torque()
        return {
            "micro_peak_voltage": float(pk_v[0]),
            "macro_peak_voltage": float(pk_v[1]),
            "micro_peak_current": float(pk_i[0]),
            "macro_peak_current": float(pk_i[1]),
            "micro_longest_surge": self.longest_surge[0],
            "macro_longest_surge": self.longest_surge[1],
            "micro_peak_speed": float(pk_w[0]),
            "macro_peak_speed": float(pk_w[1]),
            "micro_peak_torque": float(pk_tau[0]),
            "macro_peak_torque": float(pk_tau[1]),
            "micro_rms_torque": rms[0],
            "macro_rms_torque": rms[1],
            "max_nut_speed": float(metrics.peak_abs(self.nut_speed)),
        }

    def limit_violations(self, peak_torque_factor: float = 4.0) -> list[str]:
        """Human-readable list of every limit the run breaks (empty = all inside)."""
        r, out = self.limit_report(), []
        for i, motor in enumerate(("micro", "macro")):
            checks = [
                ("peak_voltage", self.max_voltage * (1 + 1e-9)),
                ("peak_current", self.surge_current * (1 + 1e-6)),
                ("longest_surge", self.surge_duration + 1e-9),
                ("peak_speed", self.rated_speed[i]),
                ("peak_torque", peak_torque_factor * self.rated_torque[i]),
                ("rms_torque", self.rated_torque[i]),
            ]
            for name, limit in checks:
                value = r[f"{motor}_{name}"]
                if value > limit:
                    out.append(f"{motor} {name} {value:.5g} > {limit:.5g}")
        return out


def hardware_limits(plant: JointPlant) -> dict[str, Any]:
    """The ClosedLoopResult fields that describe the hardware (and the surges it saw)."""
    p, amp = plant.params, plant.params.amplifier
    return {
        "longest_surge": (
            plant.micro_amplifier.status.longest_run_above_continuous,
            plant.macro_amplifier.status.longest_run_above_continuous,
        ),
        "rated_torque": (p.micro.rated_torque, p.macro.rated_torque),
        "rated_speed": (p.micro.rated_speed, p.macro.rated_speed),
        "max_voltage": amp.max_voltage,
        "continuous_current": amp.continuous_current,
        "surge_current": amp.surge_current,
        "surge_duration": amp.surge_duration,
    }


def run_closed_loop(
    plant: JointPlant,
    plan: CubicPlan,
    micro: MicroLaw,
    macro: MacroLaw,
    duration: float,
    measurement: MeasurementConfig | None = None,
    payload_changes: Sequence[tuple[float, float]] = (),
    goals: Sequence[tuple[float, Sequence[ViaPoint]]] = (),
    limits: PlannerLimits | None = None,
    observer: Callable[[LoopStep], None] | None = None,
    transmission: Transmission | None = None,
) -> ClosedLoopResult:
    """Run ``duration`` seconds at the plant's period; return the recorded arrays.

    ``observer`` (optional) is called once per period with that period's ``LoopStep``.
    ``transmission``: what the controllers convert counts with (default: the plant's; the
    controller nodes use their own ``counts_per_turn`` and the nominal gearing).

    The loop body is the hot path of every sweep (one pass per period, ~10^4 per case): bound
    methods and constants are hoisted; each sample is recorded as the plant's ``truth_sample``
    and, for the tracking law, its ``state_values`` (no GroundTruth or state object is built
    unless an observer wants them), appended to flat buffers of doubles that the arrays view
    at the end; and both controllers share one measurement (the two nodes' processors see
    the same samples with the same configuration, so their measurements are equal: computing
    it once gives the same numbers).
    """
    wall0 = time.perf_counter()
    p = plant.params
    dt = plant.period
    n_steps = round(duration / dt) + 1
    processor = MeasurementProcessor(measurement, transmission or p.transmission)
    measure = processor.update
    macro_plan = getattr(macro, "set_plan", None)  # the linear tracking schemes follow it too
    micro.set_plan(plan)
    if macro_plan is not None:
        macro_plan(plan)
    current_plan = plan
    plans: list[tuple[float, CubicPlan]] = [(plant.time, plan)]
    pending_payload = sorted(payload_changes)
    pending_goals = sorted(goals, key=lambda g: g[0])
    lk = p.link
    balance_gain = lk.gravity * lk.link_length / (lk.spring_stiffness * lk.spring_radius)
    published_mass = micro.mass_estimate
    # the tracking law keeps its state as the tuple ``state_values`` (TrackingState's fields,
    # phi_d among them: the plan it was given, sampled at t): recorded as it is, no state
    # object built; another law's state is read field by field
    tracking = isinstance(micro, TrackingController)
    # the published estimate: micro.mass_estimate, for the tracking law its estimator's (read
    # as an attribute: a property is a Python call)
    estimator = micro.estimator if tracking else None
    micro_update, macro_update = micro.update, macro.update
    set_mass_estimate = macro.set_mass_estimate
    step = plant.step
    # rows of doubles, appended flat: no tuple survives a period (nothing for the garbage
    # collector to scan, which it would every few hundred periods) and the arrays at the end
    # are views of these buffers (no conversion of 10^4 tuples)
    truth = array("d")  # plant.truth_sample per period
    laws = array("d")  # (published m_hat, V_m, V_M)
    states = array("d")  # tracking: state_values; else (phi_d, s, signal)
    keep_truth, keep_laws, keep_state = truth.extend, laws.extend, states.extend
    nan = math.nan
    # the next event's time (inf: none left); events are due within 1e-9 s of a sample
    next_event = min(
        pending_payload[0][0] if pending_payload else math.inf,
        pending_goals[0][0] if pending_goals else math.inf,
    )
    last = n_steps - 1
    step0 = plant.step_index  # plant time = step index x period, as the plant counts it
    for k in range(n_steps):
        t = (step0 + k) * dt  # = plant.time (step index x period): one step per period
        fb = plant.feedback
        keep_truth(plant.truth_sample)  # (the GroundTruth itself only for an observer)
        gt = plant.ground_truth if observer is not None else None  # before the events
        goal = None
        if t + 1e-9 >= next_event:
            while pending_payload and pending_payload[0][0] <= t + 1e-9:
                plant.set_payload_mass(pending_payload.pop(0)[1])
            while pending_goals and pending_goals[0][0] <= t + 1e-9:
                goal = tuple(pending_goals.pop(0)[1])
                current_plan = replan(current_plan, t, goal, limits)
                micro.set_plan(current_plan)
                if macro_plan is not None:
                    macro_plan(current_plan)
                plans.append((t, current_plan))
            next_event = min(
                pending_payload[0][0] if pending_payload else math.inf,
                pending_goals[0][0] if pending_goals else math.inf,
            )
        m = measure(t, dt, fb)
        set_mass_estimate(published_mass)
        v_m = micro_update(t, dt, m)
        v_M = macro_update(t, dt, m)
        if tracking:
            published_mass = estimator.mass_estimate
            keep_state(micro.state_values)
        else:
            published_mass = micro.mass_estimate
            state = getattr(micro, "state", None)
            keep_state(
                (
                    current_plan.sample(t).pos,
                    getattr(state, "sliding", nan),
                    getattr(state, "estimator_signal", nan),
                )
            )
        keep_laws((published_mass, v_m, v_M))
        if observer is not None:
            observer(
                LoopStep(
                    k,
                    t,
                    fb,
                    gt,
                    v_m,
                    v_M,
                    published_mass,
                    getattr(micro, "state", None),
                    getattr(macro, "state", None),
                    current_plan if goal is not None else plan if k == 0 else None,
                    goal,
                    plant,
                )
            )
        if k < last:
            step(v_m, v_M)
    g = plant.truth_columns(np.frombuffer(truth).reshape(n_steps, -1))
    law = np.frombuffer(laws).reshape(n_steps, -1)
    st = np.frombuffer(states).reshape(n_steps, -1)
    phi_d, sliding, signal = (_TS[f] for f in ("reference", "sliding", "estimator_signal"))
    if not tracking:
        phi_d, sliding, signal = 0, 1, 2
    ki, kI = p.micro.torque_constant, p.macro.torque_constant
    currents = np.column_stack((g["micro_current"], g["macro_current"]))
    return ClosedLoopResult(
        t=(np.arange(n_steps) + step0) * dt,
        phi=g["link_angle"],
        phi_d=st[:, phi_d],
        a=g["nut_position"],
        a_balance_of_estimate=law[:, 0] * balance_gain,
        m_hat=law[:, 0],
        m_true=g["payload_mass"],
        voltages=law[:, 1:3],
        currents=currents,
        speeds=np.column_stack((g["micro_rate"], g["macro_rate"])),
        torques=currents * np.array([ki, kI]),
        nut_speed=g["nut_rate"],
        **hardware_limits(plant),
        wall_time=time.perf_counter() - wall0,
        extras={
            "sliding": st[:, sliding],
            "estimator_signal": st[:, signal],
            "applied_voltages": np.column_stack(
                (g["micro_voltage_applied"], g["macro_voltage_applied"])
            ),
            "current_limits": np.column_stack(
                (g["micro_current_limit"], g["macro_current_limit"])
            ),
        },
        plans=plans,
    )
