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
from math import cos

from mm_control.laws.feedback_linearization import AxisGains, FeedbackLinearization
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
        self.config = c = config
        self.position: float | None = None
        self.rate = 0.0
        self.accel = 0.0
        # the configuration's products, once (the same factors: 0.5 w_n |e| = (0.5 w_n) |e|)
        self._half_bandwidth = 0.5 * c.bandwidth
        self._brake = 1.6 * c.max_accel
        self._double_bandwidth = 2.0 * c.bandwidth

    def update(self, dt: float, target: float, measured: float) -> tuple[float, float, float]:
        """Advance over the period that just ended, then return the reference at its end.

        Every period: the bounds are comparisons, not min()/max() calls (the same results:
        max(x, lo) is lo when lo > x, else x; min(x, hi) is hi when hi < x, else x)."""
        c = self.config
        if not c.filtered:
            self.position, self.rate, self.accel = target, 0.0, 0.0
            return target, 0.0, 0.0
        position, rate, accel = self.position, self.rate, self.accel
        if position is None:
            position, rate, accel = measured, 0.0, 0.0
        else:
            position += rate * dt + 0.5 * accel * dt * dt
            rate += accel * dt
        err = target - position
        size = abs(err)
        # speed = min(v_max, (w_n/2) |e|, sqrt(1.6 a_max |e|))
        speed = c.max_speed
        proportional = self._half_bandwidth * size
        if proportional < speed:
            speed = proportional
        braking = math.sqrt(self._brake * size)
        if braking < speed:
            speed = braking
        a_max = c.max_accel
        accel = self._double_bandwidth * (math.copysign(speed, err) - rate)
        if -a_max > accel:
            accel = -a_max
        if a_max < accel:
            accel = a_max
        self.position, self.rate, self.accel = position, rate, accel
        return position, rate, accel


class BalancingController:
    """``update(t, dt, measurement) -> V_M``; ``set_mass_estimate(m)`` moves the target.

    ``update`` runs every period: the target and the outer loop are written out (``target``
    and ``outer_loop``, the same operations), with the constants read once here (model and
    configuration do not change), the voltage is clamped by ``clamp_voltage`` only when it
    is outside the supply range, and the state is kept as the tuple ``state_values`` (the
    ``BalancingState`` fields in order) until someone reads ``state``."""

    def __init__(
        self, config: BalancingConfig, model: VoltageModel, initial_mass_estimate: float
    ) -> None:
        self.config = config
        self.model = model
        self.law = FeedbackLinearization(model, AxisGains(), config.gains)
        self.filter = BalanceReferenceFilter(config.reference)
        self.mass_estimate = initial_mass_estimate
        self.state_values: tuple[float, ...] | None = None  # BalancingState's fields
        self._state: BalancingState | None = None  # built from state_values when read
        margin, g = config.reference.nut_margin, config.gains
        self._travel = (model.nut_min + margin, model.nut_max - margin)
        # the gains, balance_point's and macro_voltage's numbers (VoltageModel: fixed once
        # built), and the supply limit: within +-V_max clamp_voltage returns v itself
        self._constants = (
            model.kG,
            model.n,
            g.kp,
            g.kd,
            g.lam,
            model.g,
            model.l,
            model.kr,
            model.macro_inertia,
            model.macro_damping,
            model.macro_spring_gain,
            model.r,
            model.kg,
            model.max_voltage,
        )

    @property
    def state(self) -> BalancingState | None:
        """The state after the last update (None before the first)."""
        if self._state is None and self.state_values is not None:
            self._state = BalancingState(*self.state_values)
        return self._state

    def set_mass_estimate(self, m_hat: float) -> None:
        self.mass_estimate = float(m_hat)

    def target(self) -> float:
        """a_d: the balance point of the present estimate, inside the nut travel."""
        low, high = self._travel
        a_star = self.model.balance_point(self.mass_estimate)
        if low > a_star:  # = min(max(a_star, low), high), as comparisons
            a_star = low
        if high < a_star:
            a_star = high
        return a_star

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        md = self.model
        kG, n, kp, kd, lam, gravity, length, kr, M, C, spring, r, kg, v_max = self._constants
        low, high = self._travel  # target(), inline: a* = m_hat g l / (k r) in the travel
        target = self.mass_estimate * gravity * length / kr
        if low > target:
            target = low
        if high < target:
            target = high
        a_r, a_r_rate, a_r_accel = self.filter.update(dt, target, measurement.a)
        theta, theta_rate = measurement.theta, measurement.theta_rate
        # the outer loop on theta_r = k_G a_r / n: e_2 = theta - theta_r, s_2 = e_2' + lambda e_2
        e = theta - a_r * kG / n
        e_rate = theta_rate - a_r_rate * kG / n
        s = e_rate + lam * e
        w = a_r_accel * kG / n - lam * e_rate - kd * s - kp * e
        # eq. 4-2, row 2: V_M = M_22 w_2 + C_22 theta' + G_2(beta, theta), i.e.
        # md.macro_voltage(beta, theta, theta', w) written out (the same operations)
        G = spring * (n * theta / kG - r * cos(measurement.beta / kg))
        v = v_unclamped = M * w + C * theta_rate + G
        if not -v_max <= v <= v_max:  # (False for NaN: clamp_voltage's 0 V)
            v = md.clamp_voltage(v)
        self._state = None
        self.state_values = (
            t,
            self.mass_estimate,
            target,
            a_r,
            a_r_rate,
            a_r_accel,
            measurement.a - a_r,
            s,
            v,
            v_unclamped,
        )
        return v
