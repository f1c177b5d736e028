"""PD + gravity compensation on the nominal model: a plug-in tracking law (micro motor).

    V_m = K_p (phi_d - phi) + K_d (phi_d' - phi') + k_b k_g phi_d' + G_1(beta, theta, m_nom)

G_1 = R_m/(k_i k_g) (k a r - m_nom g l) sin(phi) holds the link against the spring and the
nominal payload; the balancing axis keeps the shipped law, its nut at m_nom's balance point.
"""

from __future__ import annotations

from dataclasses import dataclass

from mm_control.laws.planner import CubicPlan
from mm_msgs_py.validation import Validated, quantity


@dataclass(frozen=True)
class PdGravityParameters(Validated):
    kp: float = quantity(300.0, "V/rad", 0.0, 1e5, "K_p on the link angle error")
    kd: float = quantity(15.0, "V s/rad", 0.0, 1e4, "K_d on the link rate error")
    payload_mass: float = quantity(1.0, "kg", 0.0, 5.0, "m_nom: the payload compensated")


class PdGravityTracking:
    Parameters = PdGravityParameters
    axes = ("tracking",)

    def __init__(self, parameters: PdGravityParameters, context) -> None:
        self.p, self.model = parameters, context.model
        self.mass_estimate = parameters.payload_mass  # (published: the nut balances m_nom)
        self.plan: CubicPlan | None = None

    def reset(self) -> None:
        self.plan = None

    def set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan

    def update(self, t: float, dt: float, m) -> float:
        if self.plan is None:  # no plan yet: hold the first measured angle
            self.plan = CubicPlan.hold(t, m.phi)
        ref, p, md = self.plan.sample(t), self.p, self.model
        v = p.kp * (ref.pos - m.phi) + p.kd * (ref.vel - m.phi_rate)
        v += md.micro_back_emf * md.kg * ref.vel
        return v + md.micro_gravity(m.beta, m.theta, p.payload_mass)
