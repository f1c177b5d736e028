"""A ROS-free closed loop: JointPlant + measurement + micro and macro laws, one period a step.

Per control period k, at t_k = k T (what the lockstep ROS graph does, without the transport):

    feedback_k = plant.feedback                      (counts, back-EMF velocity, current)
    each controller: its MeasurementProcessor -> Measurement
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from mm_control.laws.measurement import Measurement, MeasurementConfig, MeasurementProcessor
from mm_control.laws.planner import CubicPlan, PlannerLimits, ViaPoint, replan
from mm_msgs_py import metrics
from mm_msgs_py.messages import GroundTruth, MotorFeedback
from mm_sim.model.plant import JointPlant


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
) -> ClosedLoopResult:
    """Run ``duration`` seconds at the plant's period; return the recorded arrays.

    ``observer`` (optional) is called once per period with that period's ``LoopStep``.
    """
    wall0 = time.perf_counter()
    p = plant.params
    dt = plant.period
    n_steps = round(duration / dt) + 1
    proc_micro = MeasurementProcessor(measurement, p.transmission)
    proc_macro = MeasurementProcessor(measurement, p.transmission)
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
    rec = np.zeros((n_steps, 16))
    amp_rec = np.zeros((n_steps, 4))  # applied V_m, V_M (period ending at k); current limits
    published_mass = micro.mass_estimate
    sliding = np.zeros(n_steps)
    estimator_signal = np.zeros(n_steps)
    for k in range(n_steps):
        t = plant.time
        fb = plant.feedback
        gt = plant.ground_truth
        while pending_payload and pending_payload[0][0] <= t + 1e-9:
            plant.set_payload_mass(pending_payload.pop(0)[1])
        new_plan, goal = (plan, None) if k == 0 else (None, None)
        while pending_goals and pending_goals[0][0] <= t + 1e-9:
            goal = tuple(pending_goals.pop(0)[1])
            current_plan = replan(current_plan, t, goal, limits)
            micro.set_plan(current_plan)
            if macro_plan is not None:
                macro_plan(current_plan)
            new_plan = current_plan
            plans.append((t, current_plan))
        m_micro = proc_micro.update(t, dt, fb)
        m_macro = proc_macro.update(t, dt, fb)
        macro.set_mass_estimate(published_mass)
        v_m = micro.update(t, dt, m_micro)
        v_M = macro.update(t, dt, m_macro)
        published_mass = micro.mass_estimate
        state = getattr(micro, "state", None)
        sliding[k] = getattr(state, "sliding", math.nan)
        estimator_signal[k] = getattr(state, "estimator_signal", math.nan)
        ki, kI = p.micro.torque_constant, p.macro.torque_constant
        rec[k] = (
            t,
            gt.link_angle,
            current_plan.sample(t).pos,
            gt.nut_position,
            published_mass * balance_gain,
            published_mass,
            gt.payload_mass,
            v_m,
            v_M,
            gt.micro_current,
            gt.macro_current,
            gt.micro_rate,
            gt.macro_rate,
            ki * gt.micro_current,
            kI * gt.macro_current,
            gt.nut_rate,
        )
        amp_rec[k] = (
            gt.micro_voltage_applied,
            gt.macro_voltage_applied,
            gt.micro_current_limit,
            gt.macro_current_limit,
        )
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
                    state,
                    getattr(macro, "state", None),
                    new_plan,
                    goal,
                    plant,
                )
            )
        if k < n_steps - 1:
            plant.step(v_m, v_M)
    return ClosedLoopResult(
        t=rec[:, 0],
        phi=rec[:, 1],
        phi_d=rec[:, 2],
        a=rec[:, 3],
        a_balance_of_estimate=rec[:, 4],
        m_hat=rec[:, 5],
        m_true=rec[:, 6],
        voltages=rec[:, 7:9],
        currents=rec[:, 9:11],
        speeds=rec[:, 11:13],
        torques=rec[:, 13:15],
        nut_speed=rec[:, 15],
        **hardware_limits(plant),
        wall_time=time.perf_counter() - wall0,
        extras={
            "sliding": sliding,
            "estimator_signal": estimator_signal,
            "applied_voltages": amp_rec[:, 0:2],
            "current_limits": amp_rec[:, 2:4],
        },
        plans=plans,
    )
