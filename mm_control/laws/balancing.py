"""Balancing (macro) law: drive the nut to the static balance point of the estimated payload.

    a_d  = clamp( m_hat g l / (k r),  nut_min + margin,  nut_max - margin )
    a_r, a_r', a_r''  = reference filter (a_d)
    V_M  = M_22 w_2 + C_22 theta' + G_2(beta, theta),   w_2 = theta_r'' - K_d s_2 - K_p e_2

(feedback_linearization, row 2, on theta_r = k_G a_r / n). The reference filter is a critically
damped second-order filter (natural frequency w_n) whose speed and acceleration are bounded:

    v_des = sgn(a_d - a_r) min( v_max, (w_n/2) |a_d - a_r|, sqrt(2 * 0.8 a_max |a_d - a_r|) )
    a_r'' = sat( 2 w_n (v_des - a_r'), +-a_max )

Unsaturated this is a_r'' + 2 w_n a_r' + w_n^2 a_r = w_n^2 a_d. So when m_hat changes (a step
at a pick, fast at the start) the nut reference has a continuous velocity and a bounded
acceleration, and the PD sees smooth feedforward terms instead of a step. The square-root
branch brakes within 80 % of a_max, so a saturated approach does not overshoot. The filter
starts at the measured nut position, at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mm_control.laws.feedback_linearization import AxisGains, AxisReference, FeedbackLinearization
from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_msgs_py.validation import Validated, quantity


@dataclass(frozen=True)
class BalanceReferenceConfig(Validated):
    """Second-order reference filter of the nut target."""

    bandwidth: float = quantity(20.0, "rad/s", 0.01, 1e4, "w_n of the critically damped filter")
    max_speed: float = quantity(0.3, "m/s", 1e-4, 10.0, "bound on a_r' (rating: 0.5 m/s)")
    max_accel: float = quantity(3.0, "m/s^2", 1e-3, 1e3, "bound on a_r''")
    nut_margin: float = quantity(0.002, "m", 0.0, 0.1, "a_d keeps this far from the travel ends")
    filtered: bool = True  # False: a_r = a_d (the report's stepped target, a_r' = a_r'' = 0)


@dataclass(frozen=True)
class BalancingConfig(Validated):
    """Macro law: FL-PD gains on theta and the reference filter."""

    gains: AxisGains = field(default_factory=lambda: AxisGains(kp=400.0, kd=40.0, lam=0.0))
    reference: BalanceReferenceConfig = field(default_factory=BalanceReferenceConfig)


@dataclass(frozen=True)
class BalancingState:
    """Internal state after an update (for ~/state and analysis). Nut quantities in m."""

    t: float
    mass_estimate: float  # kg
    target: float  # a_d
    reference: float  # a_r
    reference_rate: float
    reference_accel: float
    error: float  # a - a_r
    sliding: float  # s_2 [rad/s, motor side]
    voltage: float  # clamped command [V]
    voltage_unclamped: float


class BalanceReferenceFilter:
    """a_d -> (a_r, a_r', a_r'') with bounded speed and acceleration (see module docstring)."""

    def __init__(self, config: BalanceReferenceConfig) -> None:
        self.config = config
        self.position: float | None = None
        self.rate = 0.0
        self.accel = 0.0

    def update(self, dt: float, target: float, measured: float) -> tuple[float, float, float]:
        """Advance over the period that just ended, then return the reference at its end."""
        c = self.config
        if not c.filtered:
            self.position, self.rate, self.accel = target, 0.0, 0.0
            return target, 0.0, 0.0
        if self.position is None:
            self.position, self.rate, self.accel = measured, 0.0, 0.0
        else:
            self.position += self.rate * dt + 0.5 * self.accel * dt * dt
            self.rate += self.accel * dt
        err = target - self.position
        speed = min(
            c.max_speed, 0.5 * c.bandwidth * abs(err), math.sqrt(1.6 * c.max_accel * abs(err))
        )
        v_des = math.copysign(speed, err)
        self.accel = min(max(2.0 * c.bandwidth * (v_des - self.rate), -c.max_accel), c.max_accel)
        return self.position, self.rate, self.accel


class BalancingController:
    """``update(t, dt, measurement) -> V_M``; ``set_mass_estimate(m)`` moves the target."""

    def __init__(
        self, config: BalancingConfig, model: VoltageModel, initial_mass_estimate: float
    ) -> None:
        self.config = config
        self.model = model
        self.law = FeedbackLinearization(model, AxisGains(), config.gains)
        self.filter = BalanceReferenceFilter(config.reference)
        self.mass_estimate = initial_mass_estimate
        self.state: BalancingState | None = None

    def set_mass_estimate(self, m_hat: float) -> None:
        self.mass_estimate = float(m_hat)

    def target(self) -> float:
        """a_d: the balance point of the present estimate, inside the nut travel."""
        md, margin = self.model, self.config.reference.nut_margin
        a_star = md.balance_point(self.mass_estimate)
        return min(max(a_star, md.nut_min + margin), md.nut_max - margin)

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        md = self.model
        target = self.target()
        a_r, a_r_rate, a_r_accel = self.filter.update(dt, target, measurement.a)
        ref = AxisReference(
            md.macro_angle(a_r), md.macro_angle(a_r_rate), md.macro_angle(a_r_accel)
        )
        out = self.law.macro(measurement.beta, measurement.theta, measurement.theta_rate, ref)
        v = md.clamp_voltage(out.voltage)
        self.state = BalancingState(
            t=t,
            mass_estimate=self.mass_estimate,
            target=target,
            reference=a_r,
            reference_rate=a_r_rate,
            reference_accel=a_r_accel,
            error=measurement.a - a_r,
            sliding=out.sliding,
            voltage=v,
            voltage_unclamped=out.voltage,
        )
        return v
