"""The plant's fast per-period path against its references.

The integrator's step works in scalar arithmetic on the non-zero entries of its precomputed
matrices (``integrator._scalar_rows``); here it is checked against the same ETD2RK step written
densely with numpy on those matrices (the module docstring's formulas), and the whole
``JointPlant.step`` against a tight solve_ivp integration of ``JointModel.derivatives``.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from plant_helpers import ELECTRICAL_MODELS, dithered_voltages, quiet_params
from scipy.integrate import solve_ivp

from mm_sim.model.dynamics import BETA, THETA, JointModel
from mm_sim.model.integrator import SUBSTEPS, ExponentialIntegrator
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant
from mm_sim.model.sensors import NOISE_BLOCK, GaussianStream

PERIOD = 1e-3
MASS = 2.0
MODES = [(link, nut) for link in (-1, 0, 1) for nut in (-1, 0, 1)]


def _dense_etd2(
    integ: ExponentialIntegrator, x: list[float], v_m: float, v_M: float, h: float, modes
) -> np.ndarray:
    """x_p = e^{AT} x_n + T phi_1(AT) B u_n; x_{n+1} = x_p + T phi_2(AT) [r_W(x_p), r_O(x_p)],
    as mat-vecs on the dense sigma-affine matrices."""
    mats = integ._matrices(h, *modes)
    n, kg = mats.n, integ.params.transmission.micro_gear_ratio
    s, c = math.sin(x[BETA] / kg), math.cos(x[BETA] / kg)
    c_w = s * integ._gravity_accel + (integ._link_stop_accel[modes[0]] if modes[0] else 0.0)
    c_o = c * integ._spring_accel + (integ._nut_stop_accel[modes[1]] if modes[1] else 0.0)
    y = mats.pred @ np.array([*x, v_m, v_M, c_w, c_o])
    xp = y[:n] + s * y[n:]
    phi_p = xp[BETA] / kg
    r_w = (integ._gravity_accel - integ._spring_on_link_accel * xp[THETA]) * (math.sin(phi_p) - s)
    r_o = integ._spring_accel * (math.cos(phi_p) - c)
    w0, w1, o0, o1 = (np.array(col) for col in mats.corr)
    return xp + (w0 + s * w1) * r_w + (o0 + s * o1) * r_o


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("modes", MODES)
@pytest.mark.parametrize("h", [PERIOD, PERIOD / SUBSTEPS])
def test_scalar_step_equals_the_dense_matrix_step(model_name: str, modes, h: float) -> None:
    params = PlantParams(electrical_model=model_name)
    tr = params.transmission
    integ = ExponentialIntegrator(params, MASS)
    rng = random.Random(f"{model_name} {modes} {h!r}")  # (a str seed: the same every run)
    for _ in range(50):
        x = [
            tr.micro_motor_angle(rng.uniform(0.0, math.pi)),
            tr.micro_motor_angle(rng.uniform(-3.0, 3.0)),
            tr.macro_motor_angle(rng.uniform(0.1, 0.25)),
            tr.macro_motor_angle(rng.uniform(-0.2, 0.2)),
        ]
        if params.inductive:
            x += [rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0)]
        v_m, v_M = rng.uniform(-27.5, 27.5), rng.uniform(-27.5, 27.5)
        fast = integ._etd2(x, v_m, v_M, h, modes)
        dense = _dense_etd2(integ, x, v_m, v_M, h, modes)
        assert isinstance(fast, list) and len(fast) == len(x)
        # to 1e-12 of the largest state or input: rounding of the same sums in another order
        scale = max(np.abs(x).max(), np.abs(dense).max(), 27.5)
        np.testing.assert_allclose(fast, dense, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_state_stays_python_floats_through_limited_and_contact_periods(model_name: str) -> None:
    """A numpy scalar in the state (say from the limiter's matrices) would make every later
    step several times slower: the state and the sample stay plain floats and ints."""
    params = PlantParams(electrical_model=model_name)
    nut = params.link.balance_point(MASS)
    plant = JointPlant(params, InitialConditions(link_angle=math.radians(150), nut_position=nut))
    for _ in range(600):  # full voltage: current-limited periods, then both stops
        plant.step(27.5, 27.5)
    assert plant.macro_amplifier.status.current_limited_periods > 0
    contacts = plant.status.contacts
    assert contacts.link_contact and contacts.nut_contact
    assert all(type(v) is float for v in plant.state)
    assert [type(v) for v in plant.feedback] == [int, int, int, float, float, float, float]
    status = plant.status.micro
    assert all(type(v) is float for v in (status.peak_speed, status.squared_torque_time))


def test_noise_stream_is_the_generators_blocks_in_order() -> None:
    stream = GaussianStream(7)
    draws = [stream.draw() for _ in range(NOISE_BLOCK + 10)]  # across a block boundary
    rng = np.random.default_rng(7)
    expected = [*rng.standard_normal(NOISE_BLOCK).tolist(), *rng.standard_normal(NOISE_BLOCK)[:10]]
    assert draws == expected


@pytest.mark.slow
@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_plant_phi_stays_within_1e_6_rad_of_a_tight_reference_over_2_s(model_name: str) -> None:
    """The plant (amplifiers and all) against DOP853 at rtol = atol = 1e-12 on the same
    equations, fed the voltages the plant applied in each period."""
    params = quiet_params(model_name)
    tr = params.transmission
    initial = InitialConditions(link_angle=math.radians(90), nut_position=0.15, payload_mass=MASS)
    plant = JointPlant(params, initial)
    model = JointModel.from_params(params, MASS)
    y = np.array(plant.state)
    phi_err = 0.0
    phis = []
    for v_m, v_M in dithered_voltages(seed=1, periods=2000):
        plant.step(v_m, v_M)
        gt = plant.ground_truth
        u = (gt.micro_voltage_applied, gt.macro_voltage_applied)
        sol = solve_ivp(
            model.derivatives, (0.0, PERIOD), y, method="DOP853", rtol=1e-12, atol=1e-12, args=(u,)
        )
        assert sol.success
        y = sol.y[:, -1]
        phi_err = max(phi_err, abs(gt.link_angle - tr.link_angle(y[BETA])))
        phis.append(gt.link_angle)
    assert plant.time == pytest.approx(2.0)
    assert max(phis) - min(phis) > math.radians(15)  # it really moved
    assert phi_err < 1e-6  # rad
