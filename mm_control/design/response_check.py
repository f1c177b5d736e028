"""Linear step responses next to the emulator's (report figure 3-4, and the FL loop).

**Section 3-2's PD on the emulator.** The report's loop has the nut position as its input and
no micro torque. On the full plant (``mm_control.runs.closed_loop.run_closed_loop``, the
project's own simulation) that is realized by

    a_cmd = a*(m_hat) - k_p (phi_d - phi) + k_p (k_d/k_p) phi'      (C_M(s), derivative on phi)
    V_M   = the nut servo holding a_cmd (``FeedbackLinearization`` row 2, the chapter-3 schemes'
            inner loop: K_p = 2500, K_d = 100)
    V_m   = k_b beta'      (zero current in the micro motor: tau = 0)

and compared with: the simplified linear loop (the report's design model, eq. 3-1 linearized),
eq. 3-1 integrated nonlinearly with the same PD (the report's figure 3-4), and the full plant
linearized with the same law (``voltage_loop``, sampled as the graph runs it). The full plant
differs from eq. 3-1 by what the simplified model neglects: the micro rotor seen through the
410:1 gear (J_m k_g^2 = 0.069 kg m^2, 43 % of m l^2 at 1 kg) and its viscous friction
(B_m k_g^2 = 0.98 N m s/rad), and the nut servo's lag.

**The FL loop on the emulator**: the shipped configuration with the estimator frozen at the
true payload, a step of the reference, against ``feedback_linearization_loop.fl_loop`` sampled.

The emulator runs without sensor noise (a linear model has none) but with its 512-count
encoders, the amplifiers and the inductive or quasi-static electrics.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control as ct
import numpy as np
from scipy.integrate import solve_ivp

from mm_control.design.chapter3 import DESIGN_KP, DESIGN_RATIO, section_3_2_loop
from mm_control.design.feedback_linearization_loop import fl_loop
from mm_control.design.linearization import (
    OperatingPoint,
    linearize_full,
    operating_point,
    plant_params,
    simplified_derivatives,
)
from mm_control.design.voltage_loop import build_loop, law_jacobian
from mm_control.laws.controller_config import ControllerConfig, build_controllers
from mm_control.laws.estimators import EstimatorConfig
from mm_control.laws.feedback_linearization import AxisReference, FeedbackLinearization
from mm_control.laws.linear_schemes import LinearSchemeGains
from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_control.laws.planner import CubicPlan
from mm_control.runs.closed_loop import run_closed_loop
from mm_sim.model.params import InitialConditions, PlantParams, SensorParams
from mm_sim.model.plant import JointPlant


def quiet_plant_params(electrical: str, params: PlantParams | None = None) -> PlantParams:
    """The plant's parameters without sensor noise (encoders and filters as they are)."""
    p = plant_params(electrical, params)
    sensors = dataclasses.replace(p.sensors, back_emf_noise_std=0.0, current_noise_std=0.0)
    assert isinstance(sensors, SensorParams)
    return dataclasses.replace(p, sensors=sensors)


class MacroPD:
    """Section 3-2's C_M(s) = -k_p (ratio s + 1) on the full plant (module docstring):
    ``voltages`` is the law; ``micro`` and ``macro`` adapt it to ``run_closed_loop``."""

    def __init__(
        self,
        model: VoltageModel,
        m_hat: float,
        kp: float = DESIGN_KP,
        ratio: float = DESIGN_RATIO,
        plan: CubicPlan | None = None,
    ) -> None:
        self.model, self.mass_estimate, self.kp, self.ratio = model, m_hat, kp, ratio
        self.servo = FeedbackLinearization(
            model, LinearSchemeGains().nut_servo, LinearSchemeGains().nut_servo
        )
        self.plan = plan
        self.micro, self.macro = _Micro(self), _Macro(self)

    def voltages(self, z: np.ndarray, phi_d: float) -> np.ndarray:
        """[V_m, V_M] from z = [beta, theta, beta', theta'] (as measured)."""
        md = self.model
        beta, theta, beta_rate, theta_rate = z
        phi, phi_rate = beta / md.kg, beta_rate / md.kg
        a_cmd = (
            md.balance_point(self.mass_estimate)
            - self.kp * (phi_d - phi)
            + self.kp * self.ratio * phi_rate
        )
        a_cmd = min(max(a_cmd, md.nut_min), md.nut_max)
        ref = AxisReference(md.macro_angle(a_cmd), 0.0, 0.0)
        v_M = self.servo.macro(beta, theta, theta_rate, ref).voltage
        return np.array([md.micro_back_emf * beta_rate, v_M])

    def _volts(self, t: float, m: Measurement) -> np.ndarray:
        assert self.plan is not None
        z = np.array([m.beta, m.theta, m.beta_rate, m.theta_rate])
        v = self.voltages(z, self.plan.sample(t).pos)
        return np.array([self.model.clamp_voltage(x) for x in v])


class _Micro:
    def __init__(self, core: MacroPD) -> None:
        self.core = core

    @property
    def mass_estimate(self) -> float:
        return self.core.mass_estimate

    def set_plan(self, plan: CubicPlan) -> None:
        self.core.plan = plan

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        return float(self.core._volts(t, measurement)[0])


class _Macro:
    def __init__(self, core: MacroPD) -> None:
        self.core = core

    def set_mass_estimate(self, m_hat: float) -> None:
        del m_hat  # the report's m is 'observable': the PD keeps its own

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        return float(self.core._volts(t, measurement)[1])


@dataclass(frozen=True, eq=False)
class StepComparison:
    """phi(t) [rad] of one reference step by each model, on one time grid."""

    op: OperatingPoint  # the start (balanced)
    step: float  # rad
    t: np.ndarray
    curves: dict[str, np.ndarray]  # label -> phi(t)

    def max_difference(self, a: str, b: str) -> float:
        """max |phi_a - phi_b| [rad]."""
        return float(np.max(np.abs(self.curves[a] - self.curves[b])))

    def relative_difference(self, a: str, b: str) -> float:
        """max |phi_a - phi_b| / step."""
        return self.max_difference(a, b) / abs(self.step)


SIMPLIFIED_LINEAR = "linear, simplified eq. 3-1 (design model)"
SIMPLIFIED_NONLINEAR = "nonlinear eq. 3-1"
FULL_LINEAR = "linear, full model (sampled, as the graph)"
EMULATOR = "emulator (nonlinear, closed_loop)"


def _emulator(
    p: PlantParams,
    op: OperatingPoint,
    plan: CubicPlan,
    micro,
    macro,
    duration: float,
    measurement=None,
) -> np.ndarray:
    initial = InitialConditions(link_angle=op.phi, nut_position=op.a, payload_mass=op.mass)
    plant = JointPlant(p, initial, seed=0)
    return run_closed_loop(plant, plan, micro, macro, duration, measurement=measurement).phi


def figure_3_4_comparison(
    mass: float = 1.0,
    phi0: float = math.radians(60.0),
    step: float = math.radians(5.0),
    duration: float = 3.0,
    electrical: str = "inductive",
    kp: float = DESIGN_KP,
    ratio: float = DESIGN_RATIO,
) -> StepComparison:
    """A step phi0 -> phi0 + step of section 3-2's PD in the four models (module docstring)."""
    op0 = operating_point(mass, phi0)
    target = operating_point(mass, phi0 + step, op0.a)
    p = quiet_plant_params(electrical)
    T = p.control_period
    t = np.arange(round(duration / T) + 1) * T
    curves: dict[str, np.ndarray] = {}
    lin_s = section_3_2_loop(op0, kp, ratio, "measurement").closed_loop
    curves[SIMPLIFIED_LINEAR] = phi0 + step * ct.step_response(lin_s, T=t).outputs
    sp_a = op0.a

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        a = sp_a - kp * (phi0 + step - x[0]) + kp * ratio * x[1]
        return simplified_derivatives(x, [0.0, a], mass, "position")

    sol = solve_ivp(rhs, (0.0, duration), [phi0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    curves[SIMPLIFIED_NONLINEAR] = sol.y[0]
    md = VoltageModel(p)
    law = MacroPD(md, mass, kp, ratio)
    lin = linearize_full(target, electrical, "voltage", "free", p)
    _, K = law_jacobian(
        lambda z: law.voltages(z, target.phi), np.array([lin.x0[0], lin.x0[2], 0.0, 0.0])
    )
    loop = build_loop(lin, K, p, T, 0)
    _, dq = loop.initial_response(-md.kg * step, 0.0, duration)
    curves[FULL_LINEAR] = target.phi + dq[: len(t), 0] / md.kg
    plan = CubicPlan.hold(0.0, target.phi)
    curves[EMULATOR] = _emulator(p, op0, plan, law.micro, law.macro, duration)
    return StepComparison(op0, step, t, curves)


def fl_step_comparison(
    config: ControllerConfig,
    mass: float = 1.0,
    phi0: float = math.radians(60.0),
    step: float = math.radians(0.5),
    duration: float = 0.5,
    electrical: str = "inductive",
    delay_periods: int = 0,
) -> StepComparison:
    """A reference step of the shipped FL law (estimator frozen at the true payload): the
    sampled linear loop against the emulator (lockstep: ``delay_periods`` = 0)."""
    config = dataclasses.replace(
        config, estimator=EstimatorConfig(kind="none"), initial_mass_estimate=mass
    )
    op0 = operating_point(mass, phi0)
    target = operating_point(mass, phi0 + step, op0.a)
    p = quiet_plant_params(electrical)
    T = p.control_period
    t = np.arange(round(duration / T) + 1) * T
    loop = fl_loop(config, target, None, electrical, T, delay_periods, params=p)
    kg = p.transmission.micro_gear_ratio
    _, dq = loop.initial_response(-kg * step, 0.0, duration)
    pair = build_controllers(config, p)
    plan = CubicPlan.hold(0.0, target.phi)
    emu = _emulator(p, op0, plan, pair.micro, pair.macro, duration, config.measurement)
    curves = {FULL_LINEAR: target.phi + dq[: len(t), 0] / kg, EMULATOR: emu}
    return StepComparison(op0, step, t, curves)
