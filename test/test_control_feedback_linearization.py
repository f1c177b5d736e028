"""Feedback linearization (eq. 4-2) on the quasi-static model (eq. 2-4): with the exact payload
the closed-loop error obeys e'' + (K_d + lambda) e' + (K_p + lambda K_d) e = 0."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from mm_control.laws.feedback_linearization import (
    AxisGains,
    AxisReference,
    FeedbackLinearization,
)
from mm_control.laws.model import VoltageModel
from mm_sim.model.dynamics import JointModel
from mm_sim.model.params import PlantParams

PARAMS = PlantParams(electrical_model="quasi_static")
KG = PARAMS.transmission.micro_gear_ratio
N_LEAD = PARAMS.transmission.screw_lead


def reference(t: float) -> tuple[AxisReference, AxisReference]:
    """A moving reference on both axes (link 90 +- 17 deg, nut 0.12 +- 0.02 m)."""
    phi, dphi, ddphi = 1.5 + 0.3 * math.sin(2 * t), 0.6 * math.cos(2 * t), -1.2 * math.sin(2 * t)
    a, da, dda = 0.12 + 0.02 * math.sin(3 * t), 0.06 * math.cos(3 * t), -0.18 * math.sin(3 * t)
    return (
        AxisReference(KG * phi, KG * dphi, KG * ddphi),
        AxisReference(a / N_LEAD, da / N_LEAD, dda / N_LEAD),
    )


def simulate(micro: AxisGains, macro: AxisGains, m_true: float, m_hat: float, e0, t_end=1.5):
    """Continuous-time closed loop of eq. 2-4 and eq. 4-2; returns (t, e_beta, e_theta)."""
    plant = JointModel.from_params(PARAMS, m_true)
    law = FeedbackLinearization(VoltageModel(PARAMS), micro, macro)

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        rm, rM = reference(t)
        out_m, out_M = law.voltages(x[0], x[1], x[2], x[3], rm, rM, m_hat)
        return plant.derivatives(t, x, (out_m.voltage, out_M.voltage))

    rm, rM = reference(0.0)
    x0 = [rm.q + e0[0], rm.q_rate + e0[1], rM.q + e0[2], rM.q_rate + e0[3]]
    t_eval = np.linspace(0.0, t_end, 301)
    sol = solve_ivp(rhs, (0.0, t_end), x0, t_eval=t_eval, rtol=1e-11, atol=1e-11, method="DOP853")
    assert sol.success
    refs = [reference(t) for t in sol.t]
    e_beta = sol.y[0] - np.array([r[0].q for r in refs])
    e_theta = sol.y[2] - np.array([r[1].q for r in refs])
    return sol.t, e_beta, e_theta


def linear_error(gains: AxisGains, e0: float, de0: float, t: np.ndarray) -> np.ndarray:
    """Solution of e'' + c1 e' + c0 e = 0 (exact, by the matrix exponential's eigen-form)."""
    c1, c0 = gains.closed_loop_coefficients
    A = np.array([[0.0, 1.0], [-c0, -c1]])
    w, V = np.linalg.eig(A)
    coeff = np.linalg.solve(V, np.array([e0, de0]))
    return np.real((V[0] * coeff) @ np.exp(np.outer(w, t)))


MICRO = AxisGains(kp=100.0, kd=12.0, lam=0.0)
MACRO = AxisGains(kp=400.0, kd=30.0, lam=0.0)
E0 = (20.0, -50.0, 40.0, 100.0)  # beta error [rad] = 2.8 deg of link, rates, theta error [rad]


@pytest.mark.parametrize("m", [0.35, 1.2, 2.0])
def test_exact_payload_linearizes_both_axes(m: float) -> None:
    t, e_beta, e_theta = simulate(MICRO, MACRO, m, m, E0)
    assert np.max(np.abs(e_beta - linear_error(MICRO, E0[0], E0[1], t))) < 1e-6 * abs(E0[0])
    assert np.max(np.abs(e_theta - linear_error(MACRO, E0[2], E0[3], t))) < 1e-6 * abs(E0[2])


def test_sliding_variable_form_gives_the_lambda_shifted_error_dynamics() -> None:
    micro = AxisGains(kp=49.0, kd=14.0, lam=1.0)  # the report's chapter 5 choice
    macro = AxisGains(kp=16.0, kd=8.0, lam=0.1)
    assert micro.closed_loop_coefficients == (15.0, 63.0)
    t, e_beta, e_theta = simulate(micro, macro, 2.0, 2.0, E0, t_end=2.0)
    assert np.max(np.abs(e_beta - linear_error(micro, E0[0], E0[1], t))) < 1e-6 * abs(E0[0])
    assert np.max(np.abs(e_theta - linear_error(macro, E0[2], E0[3], t))) < 1e-6 * abs(E0[2])


def test_a_wrong_payload_breaks_the_linear_error_dynamics() -> None:
    """The same check fails when the model's payload is wrong (so the check has teeth)."""
    t, e_beta, e_theta = simulate(MICRO, MACRO, 2.0, 0.35, E0)
    deviation = np.max(np.abs(e_beta - linear_error(MICRO, E0[0], E0[1], t)))
    assert deviation > 1.0  # rad of motor angle: orders of magnitude above the 2e-5 tolerance
    # the macro row has no payload term: it stays exactly linear
    assert np.max(np.abs(e_theta - linear_error(MACRO, E0[2], E0[3], t))) < 1e-6 * abs(E0[2])
    # steady sag: the unmodelled gravity (m - m_hat) g l sin(phi) over M_hat K_p, positive
    # (the link falls forward, beyond its reference) since the payload is heavier than believed
    assert np.mean(e_beta[-50:]) > 0.0


def test_model_voltage_is_the_inverse_of_the_plant() -> None:
    """V = M q'' + C q' + G reproduces the plant's accelerations (eq. 2-4 = eq. 4-1)."""
    m = 1.3
    plant = JointModel.from_params(PARAMS, m)
    model = VoltageModel(PARAMS)
    x = [KG * 1.1, 35.0, 0.09 / N_LEAD, -120.0]
    u = (3.7, -5.2)
    dx = plant.derivatives(0.0, x, u)
    assert model.micro_voltage(x[0], x[1], dx[1], x[2], m) == pytest.approx(u[0], rel=1e-12)
    assert model.macro_voltage(x[0], x[2], x[3], dx[3]) == pytest.approx(u[1], rel=1e-12)
    # and the payload regressor is dV_m/dm
    dm = 1e-6
    numeric = (
        model.micro_voltage(x[0], x[1], dx[1], x[2], m + dm)
        - model.micro_voltage(x[0], x[1], dx[1], x[2], m)
    ) / dm
    assert model.micro_regressor(x[0], dx[1]) == pytest.approx(numeric, rel=1e-6)
