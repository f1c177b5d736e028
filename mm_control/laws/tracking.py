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

from dataclasses import dataclass, field

from mm_control.laws.estimators import EstimatorInput, PayloadEstimator
from mm_control.laws.feedback_linearization import (
    AxisGains,
    AxisReference,
    FeedbackLinearization,
    outer_loop,
)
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
    """``update(t, dt, measurement) -> V_m``; runs the payload estimator it is given."""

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
        self.state: TrackingState | None = None
        self._last_voltage = 0.0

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
        md = self.model
        if self.plan is None:
            self.plan = CubicPlan.hold(t, measurement.phi)
        ref = self.plan.sample(t)
        kg = md.kg
        axis_ref = AxisReference(kg * ref.pos, kg * ref.vel, kg * ref.acc)
        _, _, _, s, beta_r_accel = outer_loop(
            self.config.gains, measurement.beta, measurement.beta_rate, axis_ref
        )
        m_hat = self.estimator.estimate(
            t, dt, EstimatorInput(measurement, self._last_voltage, s, beta_r_accel)
        )
        out = self.law.micro(
            measurement.beta, measurement.beta_rate, measurement.theta, axis_ref, m_hat
        )
        v = md.clamp_voltage(out.voltage)
        self._last_voltage = v
        self.state = TrackingState(
            t=t,
            reference=ref.pos,
            reference_rate=ref.vel,
            reference_accel=ref.acc,
            error=measurement.phi - ref.pos,
            sliding=s,
            mass_estimate=m_hat,
            estimator_signal=self.estimator.signal,
            voltage=v,
            voltage_unclamped=out.voltage,
        )
        return v
