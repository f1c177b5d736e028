"""Payload estimators on known signals: least squares converges to the true mass, the sliding
relay switches with the Lyapunov sign and its 10/(s+10) filter, both stay in the bounds."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from mm_control.laws.estimators import (
    EstimatorConfig,
    EstimatorInput,
    FixedEstimator,
    LeastSquaresEstimator,
    SlidingModeEstimator,
    make_estimator,
)
from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_msgs_py.validation import ParameterError

MODEL = VoltageModel()
KG, LEAD = MODEL.kg, MODEL.n
DT = 0.001


def measurement(t: float, beta: float, beta_rate: float, a: float) -> Measurement:
    theta = a / LEAD
    return Measurement(t, beta, beta_rate, theta, 0.0, beta / KG, beta_rate / KG, a, 0.0, 0.0, 0.0)


def synthetic_run(estimator, mass_of_t, seconds: float, noise: float = 0.0, seed: int = 0):
    """Drive an estimator with exact quasi-static signals: a link swinging 60..120 deg while the
    nut moves, and the voltage eq. 2-4 needs for the true mass. Returns (t, m_hat) arrays.

    The voltage applied over [t_k, t_{k+1}] is what the model needs at the period's middle (a
    held voltage in the real loop), and is reported at t_{k+1} as 'applied last period'."""
    rng = random.Random(seed)
    ts, ms = [], []
    v_prev = 0.0
    for k in range(round(seconds / DT) + 1):
        t = k * DT
        phi = math.radians(90) + 0.5 * (1 - math.cos(2 * t))  # starts at rest
        dphi = math.sin(2 * t)
        a = 0.1 + 0.03 * math.sin(1.3 * t)
        rate = KG * dphi + (rng.gauss(0.0, noise) if noise else 0.0)
        meas = measurement(t, KG * phi, rate, a)
        m_hat = estimator.update(t, DT, EstimatorInput(meas, v_prev, 0.0, 0.0))
        tm = t + 0.5 * DT  # the next period's voltage, from its mid-point state
        phim = math.radians(90) + 0.5 * (1 - math.cos(2 * tm))
        v_prev = MODEL.micro_voltage(
            KG * phim,
            KG * math.sin(2 * tm),
            KG * 2 * math.cos(2 * tm),
            (0.1 + 0.03 * math.sin(1.3 * tm)) / LEAD,
            mass_of_t(tm),
        )
        ts.append(t)
        ms.append(m_hat)
    return np.array(ts), np.array(ms)


def ls(**kw) -> LeastSquaresEstimator:
    base = {
        "kind": "least_squares",
        "ls_velocity_lag": 0.0,  # the synthetic velocity has no sensor lag
        "ls_forgetting_time": 0.0,
        "ls_reset_threshold": 0.0,
    }
    base.update(kw)
    return LeastSquaresEstimator(EstimatorConfig(**base), MODEL, 0.35)


def test_least_squares_converges_to_the_true_mass_on_an_exact_signal() -> None:
    t, m = synthetic_run(ls(), lambda t: 1.3, 1.0)
    assert abs(m[-1] - 1.3) < 2e-3  # kg: 0.15 %
    assert np.all(np.abs(m[t >= 0.2] - 1.3) < 0.013)  # within 1 % from 0.2 s on


def test_least_squares_update_has_the_corrected_sign() -> None:
    """From 0.35 kg towards a 1.8 kg truth the estimate must rise (the report's eq. 4-9 sign,
    m_hat' = -P W eps_f, would drive it the other way, into the lower bound)."""
    t, m = synthetic_run(ls(), lambda t: 1.8, 0.3)
    assert m[t <= 0.3][-1] > 1.7
    assert np.all(np.diff(m[t <= 0.05]) >= -1e-9)


def test_least_squares_with_noisy_velocity_stays_within_one_percent() -> None:
    t, m = synthetic_run(ls(ls_forgetting_time=0.2), lambda t: 1.3, 2.0, noise=0.5)
    assert np.all(np.abs(m[t >= 0.5] - 1.3) < 0.013)


def test_least_squares_with_forgetting_tracks_a_payload_step() -> None:
    t, m = synthetic_run(ls(ls_forgetting_time=0.1), lambda t: 0.5 if t < 1.0 else 1.7, 2.0)
    assert abs(m[np.searchsorted(t, 0.99)] - 0.5) < 0.005
    assert abs(m[-1] - 1.7) < 0.005
    # without forgetting (the report's P' = -P W^2 P) the gain has decayed: much slower
    t, m_slow = synthetic_run(ls(), lambda t: 0.5 if t < 1.0 else 1.7, 2.0)
    assert abs(m_slow[-1] - 1.7) > 10 * abs(m[-1] - 1.7)


def test_least_squares_reset_on_a_large_prediction_error_speeds_up_a_step() -> None:
    step = lambda t: 0.5 if t < 1.0 else 1.7  # noqa: E731
    cfg = {"ls_filter_bandwidth": 200.0, "ls_forgetting_time": 0.2}
    est = ls(**cfg, ls_reset_threshold=1.0)
    t, m = synthetic_run(est, step, 1.3)
    assert est.resets >= 1
    assert np.all(np.abs(m[t >= 1.1] - 1.7) < 0.017)  # within 1 % 0.1 s after the step
    without = ls(**cfg)
    t, m_slow = synthetic_run(without, step, 1.3)
    assert without.resets == 0
    assert abs(m_slow[np.searchsorted(t, 1.1)] - 1.7) > 0.1


def test_estimates_are_bounded_to_the_payload_range() -> None:
    _, m = synthetic_run(ls(), lambda t: 3.0, 0.5)
    assert np.max(m) == 2.0
    _, m = synthetic_run(ls(), lambda t: 0.1, 0.5)
    assert np.min(m) == 0.35
    cfg = EstimatorConfig(kind="least_squares", mass_min=0.2, mass_max=2.5)
    est = LeastSquaresEstimator(
        EstimatorConfig(**{**cfg.__dict__, "ls_velocity_lag": 0.0}), MODEL, 0.35
    )
    _, m = synthetic_run(est, lambda t: 3.0, 0.5)
    assert np.max(m) == 2.5


def relay_step(est: SlidingModeEstimator, s: float, phi_deg: float, accel: float = 0.0) -> float:
    meas = measurement(0.0, KG * math.radians(phi_deg), 0.0, 0.1)
    return est.update(0.0, DT, EstimatorInput(meas, 0.0, s, accel))


def test_sliding_relay_raises_the_estimate_when_the_link_sags() -> None:
    """s > 0 with Y < 0 (gravity, 0 < phi < pi): m_sw = m_hat + rho, so the 10/(s+10) filter
    gives m_hat_{k+1} = m_hat_k + (1 - e^{-10 T}) rho exactly."""
    cfg = EstimatorConfig(kind="sliding_mode")
    est = SlidingModeEstimator(cfg, MODEL, 0.35)
    alpha = 1.0 - math.exp(-10.0 * DT)
    for k in range(1, 51):
        m = relay_step(est, s=+3.0, phi_deg=90.0)
        assert m == pytest.approx(0.35 + k * alpha * 1.65, abs=1e-12)
        assert est.signal == pytest.approx(m - alpha * 1.65 + 1.65, abs=1e-12)
    for _ in range(2000):
        m = relay_step(est, s=+3.0, phi_deg=90.0)
    assert m == 2.0  # clamped at the upper bound
    for _ in range(2000):
        m = relay_step(est, s=-3.0, phi_deg=60.0)
    assert m == 0.35  # the link runs ahead: lighter, down to the lower bound


def test_sliding_relay_uses_the_sign_of_s_times_the_regressor() -> None:
    """With a large reference acceleration the inertia part of Y dominates and flips its sign:
    Y = R/k_i (l^2/k_g^2 beta_r'' - g l/k_g sin(phi)) > 0, so s > 0 now lowers m_hat."""
    est = SlidingModeEstimator(EstimatorConfig(kind="sliding_mode"), MODEL, 1.0)
    y = MODEL.micro_regressor(KG * math.radians(90), 2e4)
    assert y > 0.0
    assert relay_step(est, s=+3.0, phi_deg=90.0, accel=2e4) < 1.0


def test_boundary_layer_makes_the_relay_proportional_inside_the_layer() -> None:
    cfg = EstimatorConfig(kind="sliding_mode", sm_boundary_layer=100.0)
    est = SlidingModeEstimator(cfg, MODEL, 1.0)
    y = MODEL.micro_regressor(KG * math.radians(90), 0.0)
    s = 20.0 / y  # s Y = 20, a fifth of the layer
    alpha = 1.0 - math.exp(-10.0 * DT)
    assert relay_step(est, s=s, phi_deg=90.0) == pytest.approx(1.0 - alpha * 1.65 * 0.2)


def test_fixed_estimator_and_factory() -> None:
    est = make_estimator(EstimatorConfig(kind="none"), MODEL, 1.1)
    assert isinstance(est, FixedEstimator)
    _, m = synthetic_run(est, lambda t: 2.0, 0.2)
    assert np.all(m == 1.1)
    assert isinstance(make_estimator(EstimatorConfig(kind="sliding_mode"), MODEL, 1), object)
    with pytest.raises(ParameterError, match="kind"):
        EstimatorConfig(kind="kalman")
    with pytest.raises(ParameterError, match="mass_min"):
        EstimatorConfig(mass_min=2.0, mass_max=1.0)
    with pytest.raises(ParameterError, match="ls_filter_bandwidth"):
        EstimatorConfig(ls_filter_bandwidth=-1.0)
