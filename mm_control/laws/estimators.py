"""Online payload estimation (report sections 4-2 and 4-3), bounded to the payload range.

All estimators see only measurements, the micro law's sliding variable and reference, and the
micro voltage that was applied over the last period. The payload enters the micro row of the
voltage model linearly (``VoltageModel``):  V_m = V_0(q, q', q'') + m Y(q, q'').

``sliding_mode`` (section 4-2; our reading). From E' = ... + s (m_hat - m) Y (see
``feedback_linearization``), E' <= -s^T M_hat K_d s - lambda e^T M_hat K_p e whenever the model's
payload m_sw makes (m_sw - m) of the sign opposite to s Y. The report switches its model error
by +-rho with rho = 2 - 0.35 = 1.65 kg, the largest possible |m_hat - m|; so the switching
payload about the present estimate,

    m_sw = m_hat - rho sgn(s Y),

satisfies the condition for every payload within rho of m_hat (``sm_relay: centred``). The
report's own relay (``sm_relay: bounds``) switches between the range ends instead, m_sw =
mass_min when s Y > 0 and mass_max otherwise, which satisfies it for every payload in the
range. Signs: s > 0 means the link is
beyond its reference; at 0 < phi < pi, Y < 0 (gravity dominates), so s > 0 (the link sags
forward) switches to the heavier model, as it must. The report's separate relays for M~ (on
sgn(s q_r'')) and G~ (on sgn(s)) are the two halves of this one relay on sgn(s Y) for the one
unknown m; its numeric rules flip the G~ sign relative to its own first rules, and its rule on
'G + G~' switching m_hat = +-2 kg we do not use. The switching payload goes through the report's
low-pass filter 10/(s + 10); the filter output is the estimate both laws use (the equivalent
control: the mean of the relay that keeps s near zero). With the relay centred on the filter's
own output the loop is m_hat' = -w rho sgn(s Y), a symmetric sign-gradient law (relay levels
fixed at the range ends instead would bias the mean towards the range centre). The estimate
is clamped to [mass_min, mass_max]. An optional boundary layer replaces sgn(x) by sat(x / eps)
(then m_hat' = -(w rho / eps) s Y inside the layer); with the back-EMF noise a pure sgn
switches on noise near s = 0 (see ``controller_config``).

``least_squares`` (section 4-3, indirect adaptive). Filter the micro row of eq. 4-1 with
H(s) = w/(s + w) (the acceleration becomes w (beta' - H beta'), so no q'' is needed):

    y = H V_m - R_m J_m/k_i H[s beta'] - C_11 H beta' - R_m k r/(k_i k_g) H[a sin phi]
    W = R_m/k_i ( l^2/k_g^2 H[s beta'] - g l/k_g H[sin phi] )                 => y = W m

eps_f = y - W m_hat is the filtered prediction error. Least squares (eq. 4-8) gives
P^{-1}' = W^T W and m_hat' = +P W^T eps_f. The report's eq. 4-9 'm_hat' = -P W^T eps_f' is the
sign slip: from eq. 4-8, P^{-1} m_hat' = W^T y - W^T W m_hat = +W^T eps_f. We add exponential
forgetting P^{-1}' = -P^{-1}/T_f + W^T W (so the estimator keeps tracking a pick or a place;
T_f = 0 gives the report's P' = -P W^T W P), a floor on P^{-1} (a ceiling on P), a reset of P
to P(0) whenever |eps_f| exceeds ``ls_reset_threshold`` (the data stopped fitting: a pick or a
place; in tracking |eps_f| stays below 0.4 V, a 1.65 kg step gives 10-15 V), and a
projection of m_hat onto [mass_min, mass_max]. Discretely, P^{-1} <- e^{-T/T_f} P^{-1} + W^2 T
and m_hat <- m_hat + P W eps_f T, stable for any P. The back-EMF velocity reaches us through the
amplifier's first-order filter; the other signals are passed through the same lag
(``ls_velocity_lag``: 2 ms, the amplifier's filter; add any extra measurement filter, or use
about the filter's time constant + T/2 for the encoder source) so that y = W m still holds.

``none``: m_hat stays at its initial value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_msgs_py.validation import ParameterError, Validated, quantity

ESTIMATOR_KINDS = ("sliding_mode", "least_squares", "none")
SM_RELAYS = ("centred", "bounds")


@dataclass(frozen=True)
class EstimatorConfig(Validated):
    """Which estimator and its tuning. Masses in kg."""

    kind: str = "least_squares"
    mass_min: float = quantity(0.35, "kg", 0.0, 10.0, "lower bound of the estimate")
    mass_max: float = quantity(2.0, "kg", 0.0, 10.0, "upper bound of the estimate")
    # sliding mode (section 4-2)
    sm_filter_bandwidth: float = quantity(10.0, "rad/s", 0.01, 1e4, "w of the w/(s+w) filter")
    sm_switching_amplitude: float = quantity(
        1.65, "kg", 0.0, 100.0, "rho: relay amplitude about m_hat (report: 2 - 0.35 kg)"
    )
    sm_boundary_layer: float = quantity(
        0.0, "V/(kg s)", 0.0, 1e6, "eps of sat(s Y / eps); 0 = sgn"
    )
    sm_relay: str = "centred"  # centred: m_hat -+ rho; bounds: mass_min or mass_max (report)
    # least squares (section 4-3)
    ls_filter_bandwidth: float = quantity(200.0, "rad/s", 0.01, 1e4, "w of H(s) = w/(s+w)")
    ls_initial_covariance: float = quantity(
        10.0, "kg^2/(V^2 s)", 1e-9, 1e9, "P(0): large = trust the data at once"
    )
    ls_max_covariance: float = quantity(10.0, "kg^2/(V^2 s)", 1e-9, 1e9, "ceiling on P")
    ls_forgetting_time: float = quantity(
        0.2, "s", 0.0, 1e6, "T_f of exponential forgetting (0 = none, the report's RLS)"
    )
    ls_reset_threshold: float = quantity(
        1.0, "V", 0.0, 1e3, "|eps_f| above this resets P to P(0) (a pick/place); 0 = never"
    )
    ls_velocity_lag: float = quantity(
        0.002, "s", 0.0, 1.0, "lag of the velocity measurement, applied to the other signals"
    )

    def check_consistency(self) -> None:
        if self.kind not in ESTIMATOR_KINDS:
            raise ParameterError(
                f"EstimatorConfig.kind = {self.kind!r} is not one of {ESTIMATOR_KINDS}"
            )
        if self.sm_relay not in SM_RELAYS:
            raise ParameterError(
                f"EstimatorConfig.sm_relay = {self.sm_relay!r} is not one of {SM_RELAYS}"
            )
        if not self.mass_min <= self.mass_max:
            raise ParameterError(
                f"EstimatorConfig: mass_min = {self.mass_min} kg > mass_max = {self.mass_max} kg"
            )

    def clamp(self, m: float) -> float:
        return min(max(m, self.mass_min), self.mass_max)


class EstimatorInput(NamedTuple):
    """What an estimator gets each period."""

    measurement: Measurement
    applied_voltage: float  # V_m over the period that just ended [V]
    sliding: float  # s of the micro axis [rad/s]
    reference_accel: float  # beta_r'' of the micro axis [rad/s^2]


def _lowpass_gain(bandwidth: float, dt: float) -> float | None:
    """1 - e^{-w T} of the exact discretization of w/(s + w) (None: w infinite, no filter)."""
    return None if bandwidth == math.inf else 1.0 - math.exp(-bandwidth * dt)


class PayloadEstimator:
    """Base: ``update(t, dt, sample) -> m_hat`` and the present ``mass_estimate``.

    The laws call ``estimate`` (or ``estimate_values``, the same with the sample's fields as
    arguments: the laws' hot path, no ``EstimatorInput`` built): while ``frozen`` (set by the
    node while its safety supervisor has stopped the arm: with a motor stuck or an amplifier
    off the regressor's model does not hold, and an estimate drifting then would move the
    balance point) the estimate stays where it was. A subclass implements ``update_values``
    (``update`` with the sample's fields as arguments); ``update`` is in terms of it: one code
    path."""

    def __init__(self, config: EstimatorConfig, model: VoltageModel, initial_mass: float) -> None:
        self.config = config
        self.model = model
        self.mass_estimate = config.clamp(initial_mass)
        self.signal = 0.0  # diagnostic: relay value (sliding) or prediction error (LS)
        self.frozen = False

    def estimate(self, t: float, dt: float, sample: EstimatorInput) -> float:
        if self.frozen:
            return self.mass_estimate
        return self.update(t, dt, sample)

    def estimate_values(
        self,
        t: float,
        dt: float,
        measurement: Measurement,
        applied_voltage: float,
        sliding: float,
        reference_accel: float,
    ) -> float:
        """``estimate`` of ``EstimatorInput(measurement, applied_voltage, sliding,
        reference_accel)``."""
        if self.frozen:
            return self.mass_estimate
        return self.update_values(t, dt, measurement, applied_voltage, sliding, reference_accel)

    def update(self, t: float, dt: float, sample: EstimatorInput) -> float:
        """``update_values`` of the sample's fields (the one code path: subclasses implement
        ``update_values``)."""
        return self.update_values(t, dt, *sample)

    def update_values(
        self,
        t: float,
        dt: float,
        measurement: Measurement,
        applied_voltage: float,
        sliding: float,
        reference_accel: float,
    ) -> float:
        """The new estimate; the base keeps it where it is."""
        del t, dt, measurement, applied_voltage, sliding, reference_accel
        return self.mass_estimate


class FixedEstimator(PayloadEstimator):
    """``none``: m_hat = the initial estimate (the base's ``update_values``)."""


class SlidingModeEstimator(PayloadEstimator):
    """m_hat = clamp( w/(s+w) [ m_hat - rho sgn(s Y) ] ), Y = dV_m/dm at beta_r''."""

    def __init__(self, config: EstimatorConfig, model: VoltageModel, initial_mass: float) -> None:
        super().__init__(config, model, initial_mass)
        self._bounds_relay = config.sm_relay == "bounds"
        self._dt = math.nan  # the period the cached filter gain is for (nan: none yet)
        self._gain = 0.0

    def update_values(
        self,
        t: float,
        dt: float,
        measurement: Measurement,
        applied_voltage: float,
        sliding: float,
        reference_accel: float,
    ) -> float:
        c = self.config
        Y = self.model.micro_regressor(measurement.beta, reference_accel)
        x = sliding * Y
        if c.sm_boundary_layer > 0.0:
            u = min(max(x / c.sm_boundary_layer, -1.0), 1.0)
        else:
            u = (x > 0.0) - (x < 0.0)
        m_hat = self.mass_estimate
        if self._bounds_relay:  # the report's: the model's payload at a bound
            self.signal = c.mass_min if u > 0 else c.mass_max if u < 0 else m_hat
        else:  # the relay switches the model's payload by +-rho about the present estimate
            self.signal = m_hat - c.sm_switching_amplitude * u
        if dt > 0.0:
            if dt != self._dt:  # 1 - e^{-w T}, once per period length
                self._dt, self._gain = dt, 1.0 - math.exp(-c.sm_filter_bandwidth * dt)
            # clamp the filter state itself, not only its output: no wind-up past a bound
            # while the relay keeps asking for more (true payload at the bound)
            self.mass_estimate = c.clamp(m_hat + self._gain * (self.signal - m_hat))
        return self.mass_estimate


class LeastSquaresEstimator(PayloadEstimator):
    """Filtered prediction error + recursive least squares with forgetting (section 4-3).

    Seven first-order filters run every period (the lag stage and H(s) for V, sin(phi) and
    a sin(phi), and H(s) for beta'). ``update_values`` is the hot path of every controller
    period, written flat: the filters' states travel as one tuple (one load and one store a
    period, not fourteen), their gains 1 - e^{-w T} and the forgetting factor e^{-T/T_f} are
    computed once per period length (``_set_period``) instead of once per filter and sample,
    and the model's and configuration's numbers are read once (``_constants``; both are fixed
    for the estimator's life). The arithmetic is that of the module docstring's equations,
    grouped as the ``VoltageModel`` constants are: the same numbers."""

    def __init__(self, config: EstimatorConfig, model: VoltageModel, initial_mass: float) -> None:
        super().__init__(config, model, initial_mass)
        lag = config.ls_velocity_lag
        self._lag_bandwidth = math.inf if lag == 0.0 else 1.0 / lag
        # (lag stage V, sin phi, a sin phi; H(s) V, sin phi, a sin phi, beta'): the lag stage
        # matches the velocity sensor. Zero start: the filtered identity holds from t = 0 (at
        # rest).
        self._filters = (0.0,) * 7
        self._dt = math.nan  # the period ``_gains`` are for (nan: none yet)
        # (lag-stage gain or None: no lag stage (ls_velocity_lag = 0), H gain, forgetting)
        self._gains: tuple[float | None, float, float] = (None, 0.0, 1.0)
        self._constants = (
            config.ls_filter_bandwidth,  # w
            model.micro_rotor_inertia,  # R_m J_m / k_i
            model.micro_damping,  # C_11
            model.micro_spring_per_nut,  # R_m k r / (k_i k_g)
            model.micro_inertia_per_kg,  # R_m l^2 / (k_i k_g^2)
            model.micro_gravity_per_kg,  # R_m g l / (k_i k_g)
            config.ls_reset_threshold,
            1.0 / config.ls_initial_covariance,  # P^{-1} after a reset
            1.0 / config.ls_max_covariance,  # the floor on P^{-1}
            config.mass_min,
            config.mass_max,
        )
        self._information = 1.0 / config.ls_initial_covariance  # P^{-1}
        self._previous: tuple[float, float, float] | None = None
        self.covariance = config.ls_initial_covariance
        self.resets = 0

    def _set_period(self, dt: float) -> None:
        forgetting = self.config.ls_forgetting_time
        self._dt = dt
        self._gains = (
            _lowpass_gain(self._lag_bandwidth, dt),
            1.0 - math.exp(-self.config.ls_filter_bandwidth * dt),
            math.exp(-dt / forgetting) if forgetting > 0.0 else 1.0,
        )

    def update_values(
        self,
        t: float,
        dt: float,
        measurement: Measurement,
        applied_voltage: float,
        sliding: float,
        reference_accel: float,
    ) -> float:
        sin_phi = math.sin(measurement.phi)
        a_sin_phi = measurement.a * sin_phi
        rate = measurement.beta_rate
        prev = self._previous
        self._previous = (sin_phi, a_sin_phi, rate)
        if prev is None or dt <= 0.0:
            return self.mass_estimate  # no period has elapsed yet: nothing to filter
        if dt != self._dt:
            self._set_period(dt)
        lag, h, forget = self._gains
        lag_v, lag_s, lag_as, hv, hs, has, hrate = self._filters
        # V was held over the period; the smooth signals enter as the period's mean
        u_v = applied_voltage
        u_s = 0.5 * (prev[0] + sin_phi)
        u_as = 0.5 * (prev[1] + a_sin_phi)
        if lag is not None:  # the lag stage, x <- x + (1 - e^{-T/lag}) (u - x); else it
            u_v = lag_v = lag_v + lag * (u_v - lag_v)  # passes its input (infinitely fast)
            u_s = lag_s = lag_s + lag * (u_s - lag_s)
            u_as = lag_as = lag_as + lag * (u_as - lag_as)
        hv += h * (u_v - hv)  # H(s): x <- x + (1 - e^{-w T}) (u - x)
        hs += h * (u_s - hs)
        has += h * (u_as - has)
        hrate += h * (0.5 * (prev[2] + rate) - hrate)
        self._filters = (lag_v, lag_s, lag_as, hv, hs, has, hrate)
        w, J, C, spring, inertia_per_kg, gravity_per_kg, threshold, reset, floor, lo, hi = (
            self._constants
        )
        haccel = w * (rate - hrate)  # H[s beta'] = w (b' - Hb')
        y = hv - J * haccel - C * hrate - spring * has
        W = inertia_per_kg * haccel - gravity_per_kg * hs
        m_hat = self.mass_estimate
        eps = y - W * m_hat
        information = self._information
        if threshold > 0.0 and abs(eps) > threshold:
            # the data no longer fit the estimate (the payload changed): forget the past
            information = reset
            self.resets += 1
        information = forget * information + W * W * dt
        if floor > information:  # = max(information, floor)
            information = floor
        self._information = information
        self.covariance = covariance = 1.0 / information
        self.signal = eps
        m_hat += covariance * W * eps * dt
        # = config.clamp(m_hat): min(max(m_hat, lo), hi)
        if lo > m_hat:
            m_hat = lo
        if hi < m_hat:
            m_hat = hi
        self.mass_estimate = m_hat
        return m_hat


def make_estimator(
    config: EstimatorConfig, model: VoltageModel, initial_mass: float
) -> PayloadEstimator:
    """The estimator ``config.kind`` names, starting at ``initial_mass`` [kg]."""
    kinds = {
        "sliding_mode": SlidingModeEstimator,
        "least_squares": LeastSquaresEstimator,
        "none": FixedEstimator,
    }
    return kinds[config.kind](config, model, initial_mass)
