"""Tracking (micro) law: follow the planned phi_d with feedback linearization + payload estimate.

    beta_d = k_g phi_d  (and its rates, from the plan sampled at t)
    e = beta - beta_d,  s = e' + lambda e,  beta_r'' = beta_d'' - lambda e'
    m_hat = estimator(measurement, V_m applied last period, s, beta_r'')
    V_m = M_11(m_hat) (beta_r'' - K_d s - K_p e) + C_11 beta' + G_1(beta, theta, m_hat)

clamped to the amplifier's +-27.5 V. The order inside a period matters: the outer loop (s,
beta_r'') does not depend on m_hat, so the estimator is updated first and the voltage uses the
newest estimate. The estimator is told the voltage the amplifier applied over the last period
(our clamped command: the micro motor cannot reach the bridge's current limit, 27.5 V / 21 ohm
= 1.3 A). Without a plan the law holds the first measured link angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from math import sin

from mm_control.laws.estimators import PayloadEstimator
from mm_control.laws.feedback_linearization import AxisGains, FeedbackLinearization
from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_control.laws.planner import CubicPlan, Reference
from mm_msgs_py.validation import Validated


@dataclass(frozen=True)
class TrackingConfig(Validated):
    """Micro law gains (motor side; the error dynamics are the same in link units)."""

    gains: AxisGains = field(default_factory=lambda: AxisGains(kp=2500.0, kd=100.0, lam=0.0))


@dataclass(frozen=True)
class TrackingState:
    """Internal state after an update (for ~/state and analysis). Link quantities in rad."""

    t: float
    reference: float  # phi_d
    reference_rate: float
    reference_accel: float
    error: float  # phi - phi_d
    sliding: float  # s [rad/s, motor side]
    mass_estimate: float  # kg
    estimator_signal: float  # relay level (sliding) or prediction error (LS)
    voltage: float  # clamped command [V]
    voltage_unclamped: float


class TrackingController:
    """``update(t, dt, measurement) -> V_m``; runs the payload estimator it is given.

    ``update`` runs every period: the outer loop is written out (``outer_loop`` on
    beta_d = k_g phi_d, the same operations), the gains are read once here (the configuration
    is frozen), the estimator gets the sample's fields (``estimate_values``: no
    ``EstimatorInput`` built), the voltage is clamped by ``clamp_voltage`` only when it is
    outside the supply range, the plan's hold after its end is sampled once, and the state
    is kept as the tuple ``state_values`` (the ``TrackingState`` fields in order) until
    someone reads ``state``."""

    def __init__(
        self,
        config: TrackingConfig,
        model: VoltageModel,
        estimator: PayloadEstimator,
        plan: CubicPlan | None = None,
    ) -> None:
        self.config = config
        self.model = model
        self.estimator = estimator
        self.law = FeedbackLinearization(model, config.gains, AxisGains())
        self.plan = plan
        self.state_values: tuple[float, ...] | None = None  # TrackingState's fields
        self._state: TrackingState | None = None  # built from state_values when read
        self._last_voltage = 0.0
        # the plan the hold below is for, its end time and its held Reference
        self._hold_plan: CubicPlan | None = None
        self._hold_after = math.inf
        self._hold: Reference | None = None
        g = config.gains
        self._gains = (model.kg, g.kp, g.kd, g.lam)
        # micro_voltage's numbers (VoltageModel: fixed once built), and the supply limit:
        # within +-V_max clamp_voltage returns v itself
        self._model = (
            model.micro_rotor_inertia,
            model.micro_inertia_per_kg,
            model.micro_damping,
            model.n,
            model.kG,
            model.k,
            model.r,
            model.g,
            model.l,
            model.micro_torque_to_volt,
            model.max_voltage,
        )

    @property
    def state(self) -> TrackingState | None:
        """The state after the last update (None before the first)."""
        if self._state is None and self.state_values is not None:
            self._state = TrackingState(*self.state_values)
        return self._state

    @property
    def mass_estimate(self) -> float:
        return self.estimator.mass_estimate

    def set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan

    def reference(self, t: float) -> Reference:
        if self.plan is None:
            raise RuntimeError("no plan yet")
        return self.plan.sample(t)

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        plan = self.plan
        if plan is None:
            plan = self.plan = CubicPlan.hold(t, measurement.phi)
        if plan is not self._hold_plan:  # a new plan (set_plan, or assigned)
            self._hold_plan, self._hold_after, self._hold = plan, plan.end_time, None
        if t > self._hold_after:
            # after its last knot a plan holds that knot at rest (planner): one sample will do
            ref = self._hold
            if ref is None:
                ref = self._hold = plan.sample(t)
        else:
            ref = plan.sample(t)
        kg, kp, kd, lam = self._gains
        beta, beta_rate = measurement.beta, measurement.beta_rate
        # the outer loop: e = beta - beta_d, s = e' + lambda e, beta_r'' = beta_d'' - lambda e'
        e = beta - kg * ref.pos
        e_rate = beta_rate - kg * ref.vel
        s = e_rate + lam * e
        beta_r_accel = kg * ref.acc - lam * e_rate
        w = beta_r_accel - kd * s - kp * e
        estimator, md = self.estimator, self.model
        if estimator.frozen:  # = estimator.estimate_values, one call fewer
            m_hat = estimator.mass_estimate
        else:
            m_hat = estimator.update_values(
                t, dt, measurement, self._last_voltage, s, beta_r_accel
            )
        # eq. 4-2, row 1: V_m = M_11(m_hat) w + C_11 beta' + G_1(beta, theta, m_hat), i.e.
        # md.micro_voltage(beta, beta', w, theta, m_hat) written out (the same operations)
        J0, J_per_kg, C, n, kG, k, r, gravity, length, G_gain, v_max = self._model
        unbalance = k * (n * measurement.theta / kG) * r - m_hat * gravity * length
        v = v_unclamped = (
            (J0 + m_hat * J_per_kg) * w + C * beta_rate + G_gain * unbalance * sin(beta / kg)
        )
        if not -v_max <= v <= v_max:  # (False for NaN: clamp_voltage's 0 V)
            v = md.clamp_voltage(v)
        self._last_voltage = v
        self._state = None
        self.state_values = (
            t,
            ref.pos,
            ref.vel,
            ref.acc,
            measurement.phi - ref.pos,
            s,
            m_hat,
            estimator.signal,
            v,
            v_unclamped,
        )
        return v
