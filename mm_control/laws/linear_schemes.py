"""The report's chapter-3 linear schemes (tables 3-3, 3-4), on the full plant, with anti-windup.

Chapter 3 designs on the simplified model (eq. 3-1, k_g = n = 1), whose inputs are the link
torque tau and the nut force F:

    m l^2 phi'' + (k a r - m g l) sin(phi) = tau,      k a - k r cos(phi) = F

Controllers (e_phi = phi_d - phi, the chapter's sign; K (a2 s^2 + a1 s + 1)/s is the PID
K a1 + K/s + K a2 s, K (a1 s + 1) the PD K + K a1 s), table 3-4:

    scheme                 micro C_m on e_phi -> tau   macro C_M -> F
    tracking_compensating  120 (0.3 s + 1)             -180 (0.33^2 s^2 + 0.67 s + 1)/s on e_phi
    tracking_tracking      100 (0.3 s^2 + s + 1)/s     -130 (0.33^2 s^2 + 0.67 s + 1)/s on e_phi
    balancing_tracking     100 (0.2 s^2 + s + 1)/s     +350 (0.33^2 s^2 + 0.67 s + 1)/s on e_a

(table 3-4 prints '0.3s + s + 1' and '0.2s + s + 1'; sections 3-4/3-5 and fig. 3-18 give the
s^2 terms). a_d = m_hat g l/(k r) with m_hat the payload the report takes as 'observable'.
The derivative acts on the measured rate (phi_d' - phi' for the link, -a' for the nut), so a
change of a_d does not kick.

Realization on the full plant (our reading; the report's own remark, appendix B, is that with
the nut/rotor inertia the macro PID alone cannot be used and needs an inner loop):

- micro: tau becomes a voltage through the motor's quasi-static electrics,
  V_m = R_m/(k_i k_g) tau + k_b beta', so the link sees tau (plus the rotor's inertia and
  damping, which the simplified model neglects);
- macro: F is what sets the nut in eq. 3-1, so it becomes a nut position command
  a_cmd = F/k + r cos(phi) (clamped to the travel) held by an inner nut servo, the
  feedback-linearized PD on theta (``nut_servo`` gains).

Anti-windup (conditional integration): an integrator does not integrate in the direction that
would push its output further into a clamp: the micro voltage at +-27.5 V, the nut command at
the travel ends, or the inner servo's voltage at +-27.5 V.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mm_control.laws.estimators import EstimatorInput, PayloadEstimator
from mm_control.laws.feedback_linearization import AxisGains, AxisReference, FeedbackLinearization
from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_control.laws.planner import CubicPlan
from mm_msgs_py.validation import ParameterError, Validated, quantity

SCHEMES = ("tracking_compensating", "tracking_tracking", "balancing_tracking")


@dataclass(frozen=True)
class PIDGains(Validated):
    """u = kp e + ki int(e) + kd e'. Units: micro N m/rad; macro N/rad (on phi) or N/m (on a)."""

    kp: float = quantity(0.0, "u/e", -1e8, 1e8, "proportional gain")
    ki: float = quantity(0.0, "u/(e s)", -1e8, 1e8, "integral gain")
    kd: float = quantity(0.0, "u s/e", -1e8, 1e8, "derivative gain")

    @classmethod
    def pid(cls, K: float, a2: float, a1: float) -> PIDGains:
        """K (a2 s^2 + a1 s + 1) / s."""
        return cls(kp=K * a1, ki=K, kd=K * a2)

    @classmethod
    def pd(cls, K: float, a1: float) -> PIDGains:
        """K (a1 s + 1)."""
        return cls(kp=K, ki=0.0, kd=K * a1)


@dataclass(frozen=True)
class LinearSchemeGains(Validated):
    """The two chapter-3 controllers and the inner nut servo that realizes F."""

    micro: PIDGains = field(default_factory=PIDGains)
    macro: PIDGains = field(default_factory=PIDGains)
    nut_servo: AxisGains = field(default_factory=lambda: AxisGains(kp=2500.0, kd=100.0, lam=0.0))
    integrator_limit: float = quantity(
        1e3, "u", 0.0, 1e9, "bound on |ki int(e)| (a backstop; conditional integration acts first)"
    )


def table_3_4_gains(scheme: str) -> LinearSchemeGains:
    """Report table 3-4 (the gains tuned for the cubic trajectory with saturations)."""
    macro_shape = (0.33**2, 0.67)
    table = {
        "tracking_compensating": (PIDGains.pd(120.0, 0.3), PIDGains.pid(-180.0, *macro_shape)),
        "tracking_tracking": (PIDGains.pid(100.0, 0.3, 1.0), PIDGains.pid(-130.0, *macro_shape)),
        "balancing_tracking": (PIDGains.pid(100.0, 0.2, 1.0), PIDGains.pid(350.0, *macro_shape)),
    }
    if scheme not in table:
        raise ParameterError(f"scheme {scheme!r} is not one of {SCHEMES}")
    micro, macro = table[scheme]
    return LinearSchemeGains(micro=micro, macro=macro)


class _Integrator:
    """int(e) with conditional integration and a backstop bound on |ki int(e)|."""

    def __init__(self, ki: float, limit: float) -> None:
        self.ki = ki
        self.limit = limit
        self.value = 0.0  # ki * int(e), in output units

    def advance(self, dt: float, e: float, saturation: int) -> None:
        """saturation: +1 / -1 when the output is clamped high / low (0: free)."""
        du = self.ki * e * dt
        if saturation and du * saturation > 0.0:
            return  # would push further into the clamp: hold (no wind-up)
        self.value = min(max(self.value + du, -self.limit), self.limit)


def _saturation(unclamped: float, clamped: float) -> int:
    return 0 if unclamped == clamped else (1 if unclamped > clamped else -1)


@dataclass(frozen=True)
class LinearState:
    t: float
    error: float  # e of this controller (rad or m, chapter-3 sign: desired - measured)
    output: float  # tau [N m] or F [N]
    integral: float  # ki int(e) [N m or N]
    command: float  # micro: V; macro: a_cmd [m]
    voltage: float
    voltage_unclamped: float
    sliding: float = math.nan
    mass_estimate: float = math.nan
    estimator_signal: float = math.nan
    reference: float = math.nan


class LinearMicroController:
    """C_m(s) on e_phi -> tau -> V_m. ``update(t, dt, measurement) -> V_m``."""

    def __init__(
        self,
        scheme: str,
        gains: LinearSchemeGains,
        model: VoltageModel,
        estimator: PayloadEstimator,
        plan: CubicPlan | None = None,
    ) -> None:
        if scheme not in SCHEMES:
            raise ParameterError(f"scheme {scheme!r} is not one of {SCHEMES}")
        self.scheme = scheme
        self.gains = gains.micro
        self.model = model
        self.estimator = estimator
        self.plan = plan
        self._integral = _Integrator(gains.micro.ki, gains.integrator_limit)
        self._last_voltage = 0.0
        self.state: LinearState | None = None

    @property
    def mass_estimate(self) -> float:
        return self.estimator.mass_estimate

    def set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        md, g = self.model, self.gains
        if self.plan is None:
            self.plan = CubicPlan.hold(t, measurement.phi)
        ref = self.plan.sample(t)
        e = ref.pos - measurement.phi
        e_rate = ref.vel - measurement.phi_rate
        m_hat = self.estimator.estimate(
            t,
            dt,
            EstimatorInput(measurement, self._last_voltage, -md.kg * e_rate, md.kg * ref.acc),
        )
        tau = g.kp * e + self._integral.value + g.kd * e_rate
        v_raw = md.micro_torque_to_volt * tau + md.micro_back_emf * measurement.beta_rate
        v = md.clamp_voltage(v_raw)
        self._integral.advance(dt, e, _saturation(v_raw, v))
        self._last_voltage = v
        self.state = LinearState(
            t,
            e,
            tau,
            self._integral.value,
            v,
            v,
            v_raw,
            -md.kg * e_rate,
            m_hat,
            self.estimator.signal,
            ref.pos,
        )
        return v


class LinearMacroController:
    """C_M(s) -> F -> a_cmd = F/k + r cos(phi) -> nut servo -> V_M."""

    def __init__(
        self,
        scheme: str,
        gains: LinearSchemeGains,
        model: VoltageModel,
        initial_mass_estimate: float,
        plan: CubicPlan | None = None,
    ) -> None:
        if scheme not in SCHEMES:
            raise ParameterError(f"scheme {scheme!r} is not one of {SCHEMES}")
        self.scheme = scheme
        self.gains = gains.macro
        self.model = model
        self.servo = FeedbackLinearization(model, AxisGains(), gains.nut_servo)
        self.mass_estimate = initial_mass_estimate
        self.plan = plan
        self._integral = _Integrator(gains.macro.ki, gains.integrator_limit)
        self.state: LinearState | None = None

    def set_mass_estimate(self, m_hat: float) -> None:
        self.mass_estimate = float(m_hat)

    def set_plan(self, plan: CubicPlan) -> None:
        """The tracking schemes' macro PID follows the link plan too."""
        self.plan = plan

    def update(self, t: float, dt: float, measurement: Measurement) -> float:
        md, g = self.model, self.gains
        if self.scheme == "balancing_tracking":
            e = md.balance_point(self.mass_estimate) - measurement.a
            e_rate = -measurement.a_rate
        else:
            if self.plan is None:
                self.plan = CubicPlan.hold(t, measurement.phi)
            ref = self.plan.sample(t)
            e = ref.pos - measurement.phi
            e_rate = ref.vel - measurement.phi_rate
        force = g.kp * e + self._integral.value + g.kd * e_rate
        a_raw = force / md.k + md.r * math.cos(measurement.phi)
        a_cmd = min(max(a_raw, md.nut_min), md.nut_max)
        out = self.servo.macro(
            measurement.beta,
            measurement.theta,
            measurement.theta_rate,
            AxisReference(md.macro_angle(a_cmd), 0.0, 0.0),
        )
        v = md.clamp_voltage(out.voltage)
        # F up -> a_cmd up -> servo voltage up: either clamp blocks that direction
        sat = _saturation(a_raw, a_cmd) or _saturation(out.voltage, v)
        self._integral.advance(dt, e, sat)
        self.state = LinearState(
            t,
            e,
            force,
            self._integral.value,
            a_cmd,
            v,
            out.voltage,
            mass_estimate=self.mass_estimate,
        )
        return v
