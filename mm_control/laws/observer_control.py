"""Observer-based control without a velocity sensor: the shipped tracking and balancing laws
fed by a model-based observer of each motor's rate, from its encoder and its own command
only (the back-EMF velocity of ``motors/feedback`` is never read). A plug-in law on both axes
(``law: mm_control.laws.observer_control:ObserverFeedbackLinearization``); the laws, gains
and payload estimator are the config's own sections (``tracking``, ``balancing``,
``estimator``), so any shipped feedback-linearization tuning runs behind the observer.

Each axis: a Luenberger observer with a disturbance state (an extended-state observer) on
the reduced model of its motor row (report eq. 2-4, motor side, volts),

    q'' = (V - C q' - G) / M + d,       d' = 0      (d: what the model misses)

micro: M = M_11(m_hat) (the estimator's payload), C = C_11, G = G_1(beta, theta, m_hat);
macro: M_22, C_22, G_2(beta, theta). Per sample, with the command V of the last period,

    predict   q^ += T w^ + T^2/2 a,   w^ += T a,   a = (V - C w^ - G)/M + d^
    correct   r = q_enc - q^:   q^ += l_1 r,   w^ += l_2 r / T,   d^ += l_3 r / T^2

with (l_1, l_2, l_3) = (3 p T, 3 (p T)^2, (p T)^3): the error dynamics' poles near
z = e^{-p T} (a triple pole at -p rad/s; p = ``micro_bandwidth`` / ``macro_bandwidth``). The
encoder's quantization (2 pi / 512 rad of motor angle) is the observer's only measurement
noise; the laws get q^ and w^ in place of the encoder angle and the back-EMF rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mm_control.laws.balancing import BalancingController
from mm_control.laws.estimators import make_estimator
from mm_control.laws.measurement import Measurement
from mm_control.laws.planner import CubicPlan
from mm_control.laws.plugins import LawContext
from mm_control.laws.tracking import TrackingController
from mm_msgs_py.validation import Validated, quantity


@dataclass(frozen=True)
class ObserverParameters(Validated):
    micro_bandwidth: float = quantity(
        200.0, "rad/s", 1.0, 2000.0, "p: the micro observer's triple pole at -p"
    )
    macro_bandwidth: float = quantity(
        200.0, "rad/s", 1.0, 2000.0, "p: the macro observer's triple pole at -p"
    )


class RateObserver:
    """(q^, w^) of one motor from its encoder angle and the model's acceleration."""

    def __init__(self, bandwidth: float) -> None:
        self.bandwidth = bandwidth
        self.angle: float | None = None  # q^ [rad]
        self.rate = 0.0  # w^ [rad/s]
        self.disturbance = 0.0  # d^ [rad/s^2]

    def update(self, dt: float, measured: float, accel: float) -> tuple[float, float]:
        """Advance over the period that ended (``accel``: the model's q'' in it, without
        d^), correct with the ``measured`` angle; the estimate at the sample."""
        if self.angle is None or dt <= 0.0:
            self.angle = measured if self.angle is None else self.angle
            return self.angle, self.rate
        a = accel + self.disturbance
        q = self.angle + dt * self.rate + 0.5 * dt * dt * a
        w = self.rate + dt * a
        pt = self.bandwidth * dt
        r = measured - q
        self.angle = q + 3.0 * pt * r
        self.rate = w + 3.0 * pt * pt * r / dt
        self.disturbance += pt * pt * pt * r / (dt * dt)
        return self.angle, self.rate


class ObserverFeedbackLinearization:
    """The config's tracking (micro) or balancing (macro) law behind a ``RateObserver``."""

    Parameters = ObserverParameters
    axes = ("tracking", "balancing")

    def __init__(self, parameters: ObserverParameters, context: LawContext) -> None:
        self.p, self.context = parameters, context
        self.model = context.model
        self.axis = context.axis
        self.reset()

    def reset(self) -> None:
        c, md, m0 = self.context.config, self.model, self.context.initial_mass_estimate
        self._last_volts = 0.0
        if self.axis == "tracking":
            self.estimator = make_estimator(c.estimator, md, m0)
            self.law: Any = TrackingController(c.tracking, md, self.estimator)
            self.observer = RateObserver(self.p.micro_bandwidth)
        else:
            self.law = BalancingController(c.balancing, md, m0)
            self.observer = RateObserver(self.p.macro_bandwidth)

    @property
    def mass_estimate(self) -> float:
        return self.law.mass_estimate

    def set_mass_estimate(self, m_hat: float) -> None:
        if self.axis == "balancing":
            self.law.set_mass_estimate(m_hat)

    def set_plan(self, plan: CubicPlan) -> None:
        if self.axis == "tracking":
            self.law.set_plan(plan)

    @property
    def state(self) -> Any:
        return self.law.state

    def update(self, t: float, dt: float, m: Measurement) -> float:
        md, v = self.model, self._last_volts
        if self.axis == "tracking":
            beta_hat = self.observer.angle if self.observer.angle is not None else m.beta
            w = self.observer.rate
            m_hat = self.law.mass_estimate
            # the model's beta'' over the last period: (V_m - C_11 w - G_1) / M_11(m_hat)
            accel = (v - md.micro_damping * w - md.micro_gravity(beta_hat, m.theta, m_hat)) / (
                md.micro_inertia(m_hat)
            )
            beta, rate = self.observer.update(dt, m.beta, accel)
            kg = md.kg
            # (the macro rate: not read by the tracking law nor its estimator)
            seen = m._replace(beta=beta, beta_rate=rate, phi=beta / kg, phi_rate=rate / kg)
            seen = seen._replace(theta_rate=math.nan, a_rate=math.nan)
        else:
            theta_hat = self.observer.angle if self.observer.angle is not None else m.theta
            w = self.observer.rate
            accel = (v - md.macro_damping * w - md.macro_gravity(m.beta, theta_hat)) / (
                md.macro_inertia
            )
            theta, rate = self.observer.update(dt, m.theta, accel)
            n_kG = md.n / md.kG
            seen = m._replace(theta=theta, theta_rate=rate, a=theta * n_kG, a_rate=rate * n_kG)
            seen = seen._replace(beta_rate=math.nan, phi_rate=math.nan)
        self._last_volts = volts = self.law.update(t, dt, seen)
        return volts


__all__ = ["ObserverFeedbackLinearization", "ObserverParameters", "RateObserver"]
