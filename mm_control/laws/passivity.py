"""Passivity-based adaptive tracking (Slotine and Li) with payload adaptation: a plug-in law
(``law: mm_control.laws.passivity:SlotineLiTracking``, docs/write_a_controller.md) for the
micro motor; the balancing axis keeps the shipped law and moves the nut to the adapted
payload's balance point. On the micro row of the model (motor side, volts; report eq. 2-4)

    V_m = M(m) beta'' + C beta' + G(beta, theta, m),   M, G linear in the payload m

with e = beta - beta_d, s = e' + lambda e, beta_r' = beta_d' - lambda e, beta_r'' =
beta_d'' - lambda e':

    V_m = M(m_hat) beta_r'' + C beta_r' + G(beta, theta, m_hat) - K_D s
    m_hat' = -Gamma Y s,   Y = dV_m/dm at (beta, beta_r'') = l^2/k_g^2 R/k_i beta_r''
                                                            - R/k_i g l/k_g sin(phi)

projected onto [mass_min, mass_max]. The closed loop is M s' + (C + K_D) s = Y m~ (m~ =
m_hat - m), and W = 1/2 M s^2 + m~^2 / (2 Gamma) gives W' = -(C + K_D) s^2 <= 0: s -> 0 and
so e -> 0 for any constant payload (Slotine & Li 1987), without the payload being known and
without the acceleration being measured; m_hat converges where the move excites Y (always
off the upright, where sin(phi) != 0). The estimate is bounded to 0.1..3 kg by default, wider
than the payloads, as the default controller's (it absorbs a spring or link off the model:
``controller_config``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mm_control.laws.measurement import Measurement
from mm_control.laws.planner import CubicPlan
from mm_control.laws.plugins import LawContext
from mm_msgs_py.validation import ParameterError, Validated, quantity


@dataclass(frozen=True)
class SlotineLiParameters(Validated):
    lam: float = quantity(100.0, "1/s", 0.1, 1e4, "lambda: s = e' + lambda e (motor side)")
    kd: float = quantity(0.3, "V s/rad", 0.0, 100.0, "K_D on s (motor side)")
    gamma: float = quantity(0.2, "kg^2/(V rad)", 0.0, 100.0, "Gamma: payload adaptation")
    mass_min: float = quantity(0.1, "kg", 0.0, 10.0, "m_hat's lower bound")
    mass_max: float = quantity(3.0, "kg", 0.0, 10.0, "m_hat's upper bound")

    def check_consistency(self) -> None:
        if not self.mass_min < self.mass_max:
            raise ParameterError(
                f"SlotineLiParameters: mass_min = {self.mass_min} kg must be below mass_max = "
                f"{self.mass_max} kg"
            )


@dataclass(frozen=True)
class SlotineLiState:
    """For ~/state (beside the axis' t, reference, mass_estimate, voltage)."""

    error: float  # phi - phi_d [rad]
    sliding: float  # s [rad/s, motor side]
    regressor: float  # Y [V/kg]


class SlotineLiTracking:
    """``update(t, dt, measurement) -> V_m`` (see the module docstring)."""

    Parameters = SlotineLiParameters
    axes = ("tracking",)

    def __init__(self, parameters: SlotineLiParameters, context: LawContext) -> None:
        self.p, self.model = parameters, context.model
        self.initial_mass = min(
            max(context.initial_mass_estimate, parameters.mass_min), parameters.mass_max
        )
        self.plan: CubicPlan | None = None
        self.mass_estimate = self.initial_mass
        self.state: SlotineLiState | None = None

    def reset(self) -> None:
        self.plan = None
        self.mass_estimate = self.initial_mass
        self.state = None

    def set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan

    def update(self, t: float, dt: float, m: Measurement) -> float:
        if self.plan is None:  # no plan yet: hold the first measured angle
            self.plan = CubicPlan.hold(t, m.phi)
        ref, p, md = self.plan.sample(t), self.p, self.model
        kg = md.kg
        e = m.beta - kg * ref.pos
        e_rate = m.beta_rate - kg * ref.vel
        s = e_rate + p.lam * e
        beta_r_rate = kg * ref.vel - p.lam * e
        beta_r_accel = kg * ref.acc - p.lam * e_rate
        y = md.micro_regressor(m.beta, beta_r_accel)
        if dt > 0.0:  # m_hat' = -Gamma Y s, projected onto the bounds
            m_hat = self.mass_estimate - p.gamma * y * s * dt
            self.mass_estimate = min(max(m_hat, p.mass_min), p.mass_max)
        m_hat = self.mass_estimate
        # M(m_hat) beta_r'' + C beta_r' + G(m_hat) - K_D s; micro_voltage(beta, rate, accel,
        # theta, m) is M accel + C rate + G
        v = md.micro_voltage(m.beta, beta_r_rate, beta_r_accel, m.theta, m_hat) - p.kd * s
        self.state = SlotineLiState(m.phi - ref.pos, s, y)
        return md.clamp_voltage(v) if math.isfinite(v) else 0.0


__all__ = ["SlotineLiParameters", "SlotineLiState", "SlotineLiTracking"]
