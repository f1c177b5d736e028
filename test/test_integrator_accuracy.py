"""The exponential (ETD2) integrator against a tight Radau reference of the same equations, the
sigma-affine structure its precomputed matrices rely on, payload changes, and hard stops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from plant_helpers import ELECTRICAL_MODELS, dithered_voltages, quiet_params
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from mm_sim.model.dynamics import BETA, THETA, JointModel
from mm_sim.model.integrator import N_INPUTS, ExponentialIntegrator, _StepMatrices
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

PERIOD = 1e-3
MASS = 2.0


def _initial_state(params: PlantParams, phi_deg: float, nut: float) -> list[float]:
    tr = params.transmission
    x = [tr.micro_motor_angle(math.radians(phi_deg)), 0.0, tr.macro_motor_angle(nut), 0.0]
    return [*x, 0.0, 0.0] if params.inductive else x


@pytest.mark.slow
@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_exponential_step_matches_radau_reference_over_2_s(model_name: str) -> None:
    params = PlantParams(electrical_model=model_name)
    tr, st = params.transmission, params.stops
    integrator = ExponentialIntegrator(params, MASS)
    model = JointModel.from_params(params, MASS)
    x = _initial_state(params, 90.0, 0.15)
    y = np.array(x)
    phi_err = a_err = 0.0
    phis, nuts = [], []
    for v_m, v_M in dithered_voltages(seed=1, periods=2000):
        assert abs(v_m) <= 10.0 and abs(v_M) <= 4.0
        x = integrator.step(x, v_m, v_M, PERIOD)
        sol = solve_ivp(
            model.derivatives,
            (0.0, PERIOD),
            y,
            method="Radau",
            args=((v_m, v_M),),
            rtol=1e-10,
            atol=1e-9,
        )
        assert sol.success
        y = sol.y[:, -1]
        phi_err = max(phi_err, abs(tr.link_angle(x[BETA]) - tr.link_angle(y[BETA])))
        a_err = max(a_err, abs(tr.nut_position(x[THETA]) - tr.nut_position(y[THETA])))
        phis.append(tr.link_angle(y[BETA]))
        nuts.append(tr.nut_position(y[THETA]))
    # the run stays away from the stops (no contact), yet moves substantially
    assert st.link_min + math.radians(10) < min(phis) and max(phis) < st.link_max - math.radians(
        10
    )
    assert st.nut_min + 0.01 < min(nuts) and max(nuts) < st.nut_max - 0.01
    assert max(phis) - min(phis) > math.radians(15)
    assert max(nuts) - min(nuts) > 0.01
    assert phi_err < 1e-6  # rad
    assert a_err < 1e-7  # m


def _augmented_expm(
    A0: np.ndarray, A1: np.ndarray, Bm: np.ndarray, sigma: float, h: float
) -> np.ndarray:
    """Rows 0..n-1 of expm of [[A h, B h, 0], [0, 0, I], [0, 0, 0]] at A = A0 + sigma A1:
    [e^{Ah} | h phi_1(Ah) B | h phi_2(Ah) B]."""
    n = A0.shape[0]
    Z = np.zeros((n + 2 * N_INPUTS, n + 2 * N_INPUTS))
    Z[:n, :n] = (A0 + sigma * A1) * h
    Z[:n, n : n + N_INPUTS] = Bm * h
    Z[n : n + N_INPUTS, n + N_INPUTS :] = np.eye(N_INPUTS)
    return expm(Z)[:n]


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("link_contact", [False, True])
@pytest.mark.parametrize("nut_contact", [False, True])
@pytest.mark.parametrize("sigma", [0.5, 0.3, 0.77, -0.6])
def test_step_matrices_are_affine_in_sigma(
    model_name: str, link_contact: bool, nut_contact: bool, sigma: float
) -> None:
    """_StepMatrices builds its matrices at sigma = 0 and 1 and interpolates: exact only if every
    matrix function of A(sigma) is affine in sigma. Compare with a direct expm at sigma."""
    integrator = ExponentialIntegrator(PlantParams(electrical_model=model_name), MASS)
    A0, A1, Bm = integrator._linear_model(link_contact, nut_contact)
    assert np.abs(A1).max() > 1.0  # the coupling is really there
    mats = _StepMatrices(A0, A1, Bm, PERIOD)
    n = A0.shape[0]
    direct = _augmented_expm(A0, A1, Bm, sigma, PERIOD)
    scale = np.abs(direct).max()
    # predictor: e^{AT} and T phi_1(AT) B
    predictor = mats.pred[:n] + sigma * mats.pred[n:]
    np.testing.assert_allclose(predictor, direct[:, : n + N_INPUTS], rtol=0, atol=1e-12 * scale)
    # corrector: T phi_2(AT) on the two residual accelerations (inputs c_W and c_O)
    w0, w1, o0, o1 = (np.array(c) for c in mats.corr)
    phi2 = n + N_INPUTS
    col_scale = np.abs(direct[:, phi2:]).max()
    np.testing.assert_allclose(
        w0 + sigma * w1, direct[:, phi2 + 2], rtol=0, atol=1e-12 * col_scale
    )
    np.testing.assert_allclose(
        o0 + sigma * o1, direct[:, phi2 + 3], rtol=0, atol=1e-12 * col_scale
    )
    # and not trivially: the sigma term is a million times the tolerance
    assert np.abs(mats.pred[n:]).max() > 1e-6 * scale


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_payload_change_mid_run_keeps_the_state_and_changes_the_dynamics(model_name: str) -> None:
    params = quiet_params(model_name)
    initial = InitialConditions(link_angle=math.radians(60), nut_position=0.184, payload_mass=2.0)
    plant, twin = JointPlant(params, initial), JointPlant(params, initial)
    for v_m, v_M in dithered_voltages(seed=5, periods=300):
        plant.step(v_m, v_M)
        twin.step(v_m, v_M)
    before = plant.state
    plant.set_payload_mass(0.35)
    assert plant.state == before
    assert plant.payload_mass == 0.35 and plant.ground_truth.payload_mass == 0.35
    # nut at the 2 kg balance point: with 0.35 kg the spring now wins and lifts the link
    for _ in range(200):
        plant.step(0.0, 0.0)
        twin.step(0.0, 0.0)
    assert plant.state != twin.state
    assert plant.link_angle < twin.link_angle - math.radians(1.0)


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_link_driven_at_full_voltage_stays_within_half_a_degree_of_its_stop(
    model_name: str, direction: float
) -> None:
    params = quiet_params(model_name)
    st = params.stops
    nut = params.link.balance_point(2.0)
    plant = JointPlant(
        params, InitialConditions(link_angle=math.radians(90), nut_position=nut, payload_mass=2.0)
    )
    phis = []
    for _ in range(2000):
        plant.step(direction * 27.5, 0.0)
        phis.append(plant.link_angle)
    stop = st.link_max if direction > 0 else st.link_min
    overshoot = max(direction * (p - stop) for p in phis)
    assert 0.0 < overshoot < math.radians(0.5)  # it reached the stop, and the stop held
    # pressed on by the stalled motor: under about 1 mrad of penetration at rest
    assert 0.0 < direction * (phis[-1] - stop) < 1e-3
    assert plant.status.contacts.link_contact


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_nut_driven_at_full_voltage_stays_within_half_a_millimetre_of_its_stop(
    model_name: str, direction: float
) -> None:
    params = quiet_params(model_name)
    st = params.stops
    plant = JointPlant(
        params, InitialConditions(link_angle=math.radians(90), nut_position=0.13, payload_mass=2.0)
    )
    nuts = []
    for _ in range(1500):
        plant.step(0.0, direction * 27.5)
        nuts.append(plant.nut_position)
    stop = st.nut_max if direction > 0 else st.nut_min
    overshoot = max(direction * (a - stop) for a in nuts)
    assert 0.0 < overshoot < 0.5e-3
    assert 0.0 < direction * (nuts[-1] - stop) < 0.1e-3
    assert plant.status.contacts.nut_contact


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("joint", ["link", "nut"])
def test_impact_on_a_stop_matches_radau_reference(model_name: str, joint: str) -> None:
    """Through a contact the step is redone in substeps, so the contact begins within T/16 of
    the true instant: the impact is resolved to a few per cent of the penetration."""
    params = PlantParams(electrical_model=model_name)
    tr, st = params.transmission, params.stops
    if joint == "link":  # micro at full voltage into the upper link stop, link balanced
        x = _initial_state(params, 160.0, params.link.balance_point(MASS))
        u = (27.5, 0.0)
    else:  # macro at 10 V into the upper end of the nut travel
        x = _initial_state(params, 90.0, 0.24)
        u = (0.0, 10.0)
    integrator = ExponentialIntegrator(params, MASS)
    model = JointModel.from_params(params, MASS)
    y = np.array(x)
    phi_err = a_err = 0.0
    pen_step = pen_ref = 0.0
    for _ in range(400):
        x = integrator.step(x, *u, PERIOD)
        sol = solve_ivp(
            model.derivatives,
            (0.0, PERIOD),
            y,
            method="Radau",
            args=(u,),
            rtol=1e-10,
            atol=1e-9,
            max_step=PERIOD / 10,
        )
        y = sol.y[:, -1]
        phi_err = max(phi_err, abs(tr.link_angle(x[BETA]) - tr.link_angle(y[BETA])))
        a_err = max(a_err, abs(tr.nut_position(x[THETA]) - tr.nut_position(y[THETA])))
        if joint == "link":
            pen_step = max(pen_step, tr.link_angle(x[BETA]) - st.link_max)
            pen_ref = max(pen_ref, tr.link_angle(y[BETA]) - st.link_max)
        else:
            pen_step = max(pen_step, tr.nut_position(x[THETA]) - st.nut_max)
            pen_ref = max(pen_ref, tr.nut_position(y[THETA]) - st.nut_max)
    assert pen_ref > 0.0  # the reference really hit the stop
    assert pen_step == pytest.approx(pen_ref, rel=0.1)
    assert phi_err < 2e-4  # rad (peak link penetration ~1.4e-3 rad)
    assert a_err < 1e-5  # m (peak nut penetration ~1.2e-4 m)
