"""Coulomb friction on the motor shafts (issue 11 items 1 and 7).

Each motor loses B w + tau_c tanh(w / omega_eps) at its shaft (``MotorParams.coulomb_friction``,
``friction_smoothing_speed``). Physics asserted here: the friction torque and its sign on a
spinning-down motor, a friction that holds the nut against the spring (and the smoothed model's
creep law omega_eps atanh(load / tau_c)), the integrator's exactness with friction against a
tight reference, the default (no friction) unchanged, the energy balance with the friction
loss, and the parameters' names and errors.
"""

from __future__ import annotations

import dataclasses
import math
import os
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from plant_helpers import ELECTRICAL_MODELS, dithered_voltages, quiet_params
from scipy.integrate import solve_ivp

from mm_control.runs.scenario_file import ScenarioError, load_scenario
from mm_msgs_py.validation import ParameterError
from mm_sim.model.dynamics import BETA, BETA_RATE, THETA, THETA_RATE, JointModel
from mm_sim.model.integrator import SUBSTEPS, ExponentialIntegrator
from mm_sim.model.params import MACRO_MOTOR, MICRO_MOTOR, InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant
from mm_sim.model.plant_parameters import PARAMETERS, PHYSICS, plant_config

PERIOD = 1e-3
MASS = 2.0


def with_friction(
    model_name: str,
    micro: tuple[float, float] = (0.0, 1.0),
    macro: tuple[float, float] = (0.0, 1.0),
    quiet: bool = True,
) -> PlantParams:
    """Default parameters with (tau_c [N m], omega_eps [rad/s]) on each motor."""
    motors = {
        "micro": dataclasses.replace(
            MICRO_MOTOR, coulomb_friction=micro[0], friction_smoothing_speed=micro[1]
        ),
        "macro": dataclasses.replace(
            MACRO_MOTOR, coulomb_friction=macro[0], friction_smoothing_speed=macro[1]
        ),
    }
    if quiet:
        return quiet_params(model_name, **motors)
    return PlantParams(electrical_model=model_name, **motors)


def initial_state(params: PlantParams, phi: float, nut: float) -> list[float]:
    tr = params.transmission
    x = [tr.micro_motor_angle(phi), 0.0, tr.macro_motor_angle(nut), 0.0]
    return [*x, 0.0, 0.0] if params.inductive else x


# --- the friction torque and its sign ------------------------------------------------------------


def test_friction_torque_is_tau_c_tanh_of_the_rate_and_opposes_it() -> None:
    motor = dataclasses.replace(MACRO_MOTOR, coulomb_friction=0.003, friction_smoothing_speed=0.5)
    f = JointModel.friction_torque
    for w in (-100.0, -0.2, 0.2, 100.0):
        assert f(motor, w) == pytest.approx(0.003 * math.tanh(w / 0.5), rel=1e-15)
        assert f(motor, w) * w > 0.0  # a loss: it opposes the rate, for both signs
    assert f(motor, 0.0) == 0.0
    assert f(motor, 50.0) == pytest.approx(0.003, rel=1e-12)  # |w| >> omega_eps: +-tau_c
    assert f(motor, 0.05) == pytest.approx(0.003 * 0.1, rel=0.01)  # |w| << eps: viscous-like
    assert f(MACRO_MOTOR, 123.0) == 0.0  # the default: none, exactly


# A spinning motor at 0 V (the bridge shorts it: back-EMF braking), from a state where nothing
# else acts: link angle 60 deg, nut at r cos(60 deg) (no spring force on the nut) and the payload
# that balances the link at that nut position (k a r = m g l: no torque on the link either).
SPIN_PHI = math.radians(60.0)
SPIN_NUT = 0.075 * math.cos(SPIN_PHI)
SPIN_MASS = 568.0 * SPIN_NUT * 0.075 / (9.8 * 0.4)
SPIN_RATE = {"micro": 80.0, "macro": 100.0}  # rad/s at the motor shaft
# (tau_c [N m], eps [rad/s]): omega_eps small against the rates, so that the friction is within
# 1 % of +-tau_c down to 0.27 rad/s and the unsmoothed stopping law below holds
SPIN_FRICTION = {"micro": (0.0005, 0.1), "macro": (0.01, 0.1)}


def spin_plant(model_name: str, motor: str, direction: float, friction: bool) -> JointPlant:
    tau_eps = SPIN_FRICTION[motor] if friction else (0.0, 1.0)
    params = with_friction(model_name, **{motor: tau_eps})
    tr = params.transmission
    w0 = direction * SPIN_RATE[motor]
    rates = (
        {"link_rate": w0 / tr.micro_gear_ratio}
        if motor == "micro"
        else {"nut_rate": tr.nut_position(w0)}
    )
    initial = InitialConditions(
        link_angle=SPIN_PHI, nut_position=SPIN_NUT, payload_mass=SPIN_MASS, **rates
    )
    return JointPlant(params, initial)


def motor_rate(plant: JointPlant, motor: str) -> float:
    gt = plant.ground_truth
    return gt.micro_rate if motor == "micro" else gt.macro_rate


def spin_constants(params: PlantParams, motor: str) -> tuple[float, float, float]:
    """(J [kg m^2] at the shaft, tau = J / (B + k_i k_b / R) [s], a = tau_c / J [rad/s^2])."""
    m = params.micro if motor == "micro" else params.macro
    if motor == "micro":
        lk, tr = params.link, params.transmission
        inertia = m.rotor_inertia + SPIN_MASS * lk.link_length**2 / tr.micro_gear_ratio**2
    else:
        inertia = m.rotor_inertia
    damping = m.viscous_damping + m.torque_constant * m.back_emf_constant / m.resistance
    return inertia, inertia / damping, m.coulomb_friction / inertia


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("motor", ["micro", "macro"])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_a_spun_down_motor_decelerates_by_friction_viscous_and_electrical_braking(
    model_name: str, motor: str, direction: float
) -> None:
    plant = spin_plant(model_name, motor, direction, friction=True)
    params = plant.params
    m = params.micro if motor == "micro" else params.macro
    inertia, tau, accel = spin_constants(params, motor)
    model = JointModel.from_params(params, SPIN_MASS)
    x0 = list(plant.state)
    rate_index = BETA_RATE if motor == "micro" else THETA_RATE
    w0 = x0[rate_index]
    # at the start: (B w + tau_c tanh(w / eps) + electrical braking) / J, braking = -k_i I
    # (inductive: the current starts at 0; quasi-static: I = (0 - k_b w) / R at once)
    i0 = 0.0 if params.inductive else -m.back_emf_constant * w0 / m.resistance
    expected = (
        -(
            m.viscous_damping * w0
            + m.coulomb_friction * math.tanh(w0 / m.friction_smoothing_speed)
            - m.torque_constant * i0
        )
        / inertia
    )
    got = model.derivatives(0.0, x0, (0.0, 0.0))[rate_index]
    assert got == pytest.approx(expected, rel=1e-9)
    assert -direction * got > accel  # it decelerates, by more than the friction alone
    # while it slides (|w| >> eps) the friction is a constant -sign(w) tau_c: against the
    # frictionless twin the rate differs by -sign(w) a tau (1 - e^{-t/tau}) (quasi-static; the
    # inductive model lags that by its L/R = 65 / 316 us)
    twin = spin_plant(model_name, motor, direction, friction=False)
    for k in range(1, 6):
        plant.step(0.0, 0.0)
        twin.step(0.0, 0.0)
        t = k * PERIOD
        difference = motor_rate(plant, motor) - motor_rate(twin, motor)
        law = -direction * accel * tau * (1.0 - math.exp(-t / tau))
        assert difference == pytest.approx(law, rel=0.01 if not params.inductive else 0.08)


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("motor", ["micro", "macro"])
def test_with_friction_a_spun_down_motor_stops_sooner(model_name: str, motor: str) -> None:
    """Sliding, w' = -w / tau - a: w(t) = (w0 + a tau) e^{-t/tau} - a tau, down to 1 rad/s after
    t = tau ln((w0 + a tau) / (1 + a tau)); without friction after tau ln(w0 / 1 rad/s). Then
    the frictionless rate decays on for ever, the rubbing one stops at 0."""

    def time_to(plant: JointPlant, limit: float) -> float:
        for _ in range(2000):
            plant.step(0.0, 0.0)
            if abs(motor_rate(plant, motor)) < limit:
                return plant.time
        return math.inf

    plant = spin_plant(model_name, motor, 1.0, friction=True)
    twin = spin_plant(model_name, motor, 1.0, friction=False)
    _, tau, accel = spin_constants(plant.params, motor)
    w0 = SPIN_RATE[motor]
    slow_with, slow_without = time_to(plant, 1.0), time_to(twin, 1.0)
    # within 1.5 periods: the rate is read at the end of each period, and as the nut leaves
    # r cos(phi) the spring starts to pull it back (macro tau 5.6 ms, micro 29 ms)
    assert slow_with == pytest.approx(
        tau * math.log((w0 + accel * tau) / (1.0 + accel * tau)), abs=1.5 * PERIOD
    )
    assert slow_without == pytest.approx(tau * math.log(w0), abs=1.5 * PERIOD)
    assert slow_with < 0.6 * slow_without  # (measured 0.37 micro, 0.56 macro)
    stop_with = time_to(plant, 0.01)
    # and stops (|w| < 0.01 rad/s) about (1 rad/s) / a later: 1.6 ms micro, 0.8 ms macro
    assert stop_with <= slow_with + 1.0 / accel + 1.5 * PERIOD
    for _ in range(50):  # and stays stopped, while the frictionless twin still turns
        plant.step(0.0, 0.0)
        twin.step(0.0, 0.0)
        assert abs(motor_rate(plant, motor)) < 0.01
    assert abs(motor_rate(twin, motor)) > 0.02


# --- a friction that holds the nut ---------------------------------------------------------------


LEAD = PlantParams().transmission.screw_lead  # n = p / 2 pi [m/rad] (k_G = 1)
DAMPING_M = (  # B + k_I k_B / R: the shorted macro motor's viscous and back-EMF braking
    MACRO_MOTOR.viscous_damping
    + MACRO_MOTOR.torque_constant * MACRO_MOTOR.back_emf_constant / MACRO_MOTOR.resistance
)


def hold_run(model_name: str, tau_c: float, eps: float) -> dict[str, float]:
    """The unpowered nut at the 2 kg balance point, link horizontal, for 2 s: the back-driving
    load at the macro shaft at the start and at the end [N m], the nut's and the link's travel
    [m, rad], the macro rate at the end [rad/s]."""
    params = with_friction(model_name, macro=(tau_c, eps))
    plant = JointPlant(params, InitialConditions(link_angle=math.pi / 2, nut_position=0.184))
    start = plant.ground_truth
    for _ in range(2000):
        plant.step(0.0, 0.0)
    end = plant.ground_truth
    return {
        "load": LEAD * start.spring_force_on_nut,  # n/k_G k (a - r cos phi)
        "load_end": LEAD * end.spring_force_on_nut,
        "nut": end.nut_position - start.nut_position,
        "link": end.link_angle - start.link_angle,
        "rate": end.macro_rate,
    }


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_a_friction_above_the_springs_back_driving_torque_holds_the_nut(model_name: str) -> None:
    """The spring pulls the nut with k (a - r cos phi) = 104.5 N; through the screw that is
    n/k_G 104.5 N = 0.0422 N m at the macro shaft (n = p / 2 pi = 4.04e-4 m/rad). Unpowered and
    frictionless, the nut back-drives (28.5 rad/s against the shorted motor's braking: 23 mm in
    2 s, and the link falls 11 deg). With tau_c = 0.06 N m above that load and omega_eps =
    0.01 rad/s it holds: the smoothed friction lets it creep at the speed where
    tau_c tanh(w / omega_eps) balances the load (B w and the back-EMF braking, 1.4e-3 N m s/rad,
    are 0.03 % of it), w = omega_eps atanh(load / tau_c) = 0.00877 rad/s: 7.1 um in 2 s."""
    free = hold_run(model_name, 0.0, 1.0)
    assert free["load"] == pytest.approx(0.0422, abs=2e-4)
    assert free["nut"] < -0.01  # m: back-driven over 10 mm toward r cos(phi) (measured 23 mm)
    assert abs(free["link"]) > math.radians(5.0)  # and the link fell with it (11 deg)
    tau_c, eps = 0.06, 0.01
    held = hold_run(model_name, tau_c, eps)
    assert -20e-6 < held["nut"] < 0.0  # m (measured 7.1 um)
    assert abs(held["link"]) < math.radians(0.1)  # (0.04 deg: the 2 kg not quite at a*)
    creep = eps * math.atanh(held["load"] / tau_c)  # rad/s: the smoothed model's creep law
    assert -held["rate"] == pytest.approx(creep, rel=0.01)
    assert -held["nut"] == pytest.approx(creep * LEAD * 2.0, rel=0.02)  # steady over 2 s
    # omega_eps 10 times smaller: 10 times slower creep, the nut held to under 1 um
    stiffer = hold_run(model_name, tau_c, eps / 10)
    assert -stiffer["rate"] == pytest.approx(creep / 10, rel=0.01)
    assert abs(stiffer["nut"]) < 1e-6  # m (measured 0.71 um)


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_a_friction_below_the_back_driving_torque_does_not_hold(model_name: str) -> None:
    run = hold_run(model_name, 0.03, 0.01)
    assert run["load"] > 0.03
    assert run["nut"] < -5e-3  # m (measured 6.7 mm, against 23 mm without friction)
    # sliding at the speed where the braking takes what the friction leaves of the load:
    # (B + k_I k_B / R) w = load - tau_c (the load drifts slowly as the nut and link move)
    assert -run["rate"] == pytest.approx((run["load_end"] - 0.03) / DAMPING_M, rel=0.01)


# --- the integrator: exact with friction ---------------------------------------------------------

EXACTNESS_CASES = {  # name: (micro (tau_c, eps), macro (tau_c, eps))
    "mN m": ((0.0005, 1.0), (0.003, 1.0)),  # issue 11's mismatch set, default smoothing
    "stiff": ((0.002, 0.01), (0.05, 0.01)),  # steep (d/J = 6.3e5 1/s), stick-slip of the nut
}


@pytest.mark.slow
@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("case", list(EXACTNESS_CASES))
def test_integrator_with_friction_stays_within_1e_6_rad_of_dop853_over_2_s(
    model_name: str, case: str
) -> None:
    """One 1 ms ExponentialIntegrator.step per period against DOP853 (rtol = atol = 1e-12) on
    JointModel.derivatives with the same held voltages. Measured max |phi error| [rad]:
    mN m 1.1e-7 (inductive), 1.9e-7 (quasi-static); stiff 4.5e-8, 4.5e-8 (and at most 2.9e-7
    over 60 more runs: seeds 2-4, twice the voltages, omega_eps 0.01-1, tau_c up to 60 mN m)."""
    micro, macro = EXACTNESS_CASES[case]
    params = with_friction(model_name, micro, macro, quiet=False)
    tr = params.transmission
    integrator = ExponentialIntegrator(params, MASS)
    model = JointModel.from_params(params, MASS)
    x = initial_state(params, math.pi / 2, 0.15)
    y = np.array(x)
    phi_err = a_err = 0.0
    phis, reversals, stuck_periods = [], [0, 0], 0
    previous = (0.0, 0.0)
    for v_m, v_M in dithered_voltages(seed=1, periods=2000):
        x = integrator.step(x, v_m, v_M, PERIOD)
        sol = solve_ivp(
            model.derivatives,
            (0.0, PERIOD),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            args=((v_m, v_M),),
        )
        assert sol.success
        y = sol.y[:, -1]
        phi_err = max(phi_err, abs(tr.link_angle(x[BETA]) - tr.link_angle(y[BETA])))
        a_err = max(a_err, abs(tr.nut_position(x[THETA]) - tr.nut_position(y[THETA])))
        phis.append(tr.link_angle(y[BETA]))
        rates = (y[BETA_RATE], y[THETA_RATE])
        reversals = [
            r + (w * w0 < 0.0) for r, w, w0 in zip(reversals, rates, previous, strict=True)
        ]
        stuck_periods += abs(rates[1]) < macro[1]
        previous = rates
    assert max(phis) - min(phis) > math.radians(15)  # it really moved
    assert min(reversals) >= 10  # and both motors passed through the friction's band often
    if case == "stiff":
        assert stuck_periods > 100  # the nut stuck (|w| < omega_eps) for over 0.1 s
    assert phi_err < 1e-6  # rad
    assert a_err < 1e-7  # m


def _dense_friction_step(
    integ: ExponentialIntegrator, x: list[float], v_m: float, v_M: float, h: float, modes
) -> np.ndarray:
    """The friction step as mat-vecs on the dense sigma-affine matrices (the specification):
    x_p = e^{AT} x_n + T phi_1(AT) B [V_m, V_M, c_W, c_O], x_{n+1} = x_p + T phi_2(AT) [r_W,
    r_O], with A holding k d of each motor's friction (k = 2^level, 0 sliding) and N_f = a (k u
    - tanh u) in c (at x_n) and r (its change to x_p)."""
    levels = integ.friction_levels(x, h)
    mats = integ._matrices(h, *modes, levels)
    n, kg = mats.n, integ.params.transmission.micro_gear_ratio
    a_m, e_m, a_M, e_M = integ._friction_constants
    k_m, k_M = (0.0 if lv is None else 2.0**lv for lv in levels)

    def n_m(w: float) -> float:
        return a_m * (k_m * w * e_m - math.tanh(w * e_m))

    def n_mm(w: float) -> float:
        return a_M * (k_M * w * e_M - math.tanh(w * e_M))

    s, c = math.sin(x[BETA] / kg), math.cos(x[BETA] / kg)
    c_w = s * integ._gravity_accel + (integ._link_stop_accel[modes[0]] if modes[0] else 0.0)
    c_o = c * integ._spring_accel + (integ._nut_stop_accel[modes[1]] if modes[1] else 0.0)
    c_w += n_m(x[BETA_RATE])
    c_o += n_mm(x[THETA_RATE])
    y = mats.pred @ np.array([*x, v_m, v_M, c_w, c_o])
    xp = y[:n] + s * y[n:]
    phi_p = xp[BETA] / kg
    r_w = (integ._gravity_accel - integ._spring_on_link_accel * xp[THETA]) * (math.sin(phi_p) - s)
    r_w += n_m(xp[BETA_RATE]) - n_m(x[BETA_RATE])
    r_o = integ._spring_accel * (math.cos(phi_p) - c)
    r_o += n_mm(xp[THETA_RATE]) - n_mm(x[THETA_RATE])
    w0, w1, o0, o1 = (np.array(col) for col in mats.corr)
    return xp + (w0 + s * w1) * r_w + (o0 + s * o1) * r_o


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
@pytest.mark.parametrize("modes", [(0, 0), (1, 0), (0, -1), (-1, 1)])
@pytest.mark.parametrize("h", [PERIOD, PERIOD / SUBSTEPS, PERIOD / 1024])
def test_scalar_friction_step_equals_the_dense_matrix_step(model_name: str, modes, h) -> None:
    """The macro friction's residual enters where the theta' acceleration input does: in the
    micro rows through the sigma-weighted coupling column. Rates near and far from the band."""
    params = with_friction(model_name, (0.002, 0.01), (0.05, 0.01))
    tr = params.transmission
    integ = ExponentialIntegrator(params, MASS)
    rng = random.Random(f"{model_name} {modes} {h!r}")  # (a str seed: the same every run)
    seen_levels = set()
    for i in range(60):
        scale = (0.03, 1.0, 300.0)[i % 3]  # rad/s: stuck, in the band, sliding
        x = [
            tr.micro_motor_angle(rng.uniform(0.2, math.pi - 0.2)),
            rng.uniform(-scale, scale),
            tr.macro_motor_angle(rng.uniform(0.1, 0.25)),
            rng.uniform(-scale, scale),
        ]
        if params.inductive:
            x += [rng.uniform(-6.0, 6.0), rng.uniform(-6.0, 6.0)]
        v_m, v_M = rng.uniform(-27.5, 27.5), rng.uniform(-27.5, 27.5)
        seen_levels.update(integ.friction_levels(x, h))
        fast, _ = integ._etd2_friction(x, v_m, v_M, h, modes)
        dense = _dense_friction_step(integ, x, v_m, v_M, h, modes)
        assert isinstance(fast, list) and all(type(v) is float for v in fast)
        scale_all = max(np.abs(x).max(), np.abs(dense).max(), 27.5)
        np.testing.assert_allclose(fast, dense, rtol=1e-12, atol=1e-12 * scale_all)
    assert None in seen_levels and 0 in seen_levels  # sliding and stuck steps both checked


# --- the default: no friction, unchanged ---------------------------------------------------------


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_zero_friction_is_the_frictionless_model_bit_for_bit(model_name: str) -> None:
    """With tau_c = 0 the integrator runs the frictionless step (the one the DOP853 / Radau
    exactness tests in test_integrator_accuracy.py and test_plant_speed_path.py and the dense
    check test_scalar_step_equals_the_dense_matrix_step hold to its references) and omega_eps
    changes nothing: the same trajectory, to the bit, and the same derivatives."""
    default = PlantParams(electrical_model=model_name)
    zero = with_friction(model_name, (0.0, 0.003), (0.0, 42.0), quiet=False)
    a, b = ExponentialIntegrator(default, MASS), ExponentialIntegrator(zero, MASS)
    assert a._advance == a._etd2 and b._advance == b._etd2
    assert a.friction_levels([0.0] * a.n, PERIOD) == (None, None)
    xa = xb = initial_state(default, math.pi / 2, 0.15)
    for v_m, v_M in dithered_voltages(seed=3, periods=500):
        xa, xb = a.step(xa, v_m, v_M, PERIOD), b.step(xb, v_m, v_M, PERIOD)
        assert xa == xb
    ma, mb = JointModel.from_params(default, MASS), JointModel.from_params(zero, MASS)
    assert list(ma.derivatives(0.0, xa, (3.0, -2.0))) == list(mb.derivatives(0.0, xa, (3.0, -2.0)))
    assert ma.power_flows(xa, (3.0, -2.0)) == mb.power_flows(xa, (3.0, -2.0))


# --- energy: the friction loss closes the balance ------------------------------------------------


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_energy_in_equals_losses_with_friction_plus_stored_energy_change(model_name: str) -> None:
    params = with_friction(model_name, (0.0005, 0.1), (0.003, 0.1))
    model = JointModel.from_params(params, MASS)
    x0 = initial_state(params, math.pi / 2, 0.15)
    n = len(x0)

    def rhs(t: float, y: np.ndarray, u: tuple[float, float]) -> np.ndarray:
        x = y[:n]
        friction = model.friction_torque(params.micro, x[BETA_RATE]) * x[BETA_RATE]
        friction += model.friction_torque(params.macro, x[THETA_RATE]) * x[THETA_RATE]
        return np.concatenate((model.derivatives(t, x, u), model.power_flows(x, u), [friction]))

    y = np.array([*x0, 0.0, 0.0, 0.0, 0.0])
    for u in dithered_voltages(seed=1, periods=500):
        sol = solve_ivp(rhs, (0.0, PERIOD), y, method="DOP853", args=(u,), rtol=1e-11, atol=1e-12)
        assert sol.success
        y = sol.y[:, -1]
    e_in, copper, damping, friction = y[n:]
    stored = model.stored_energy(y[:n]) - model.stored_energy(x0)
    assert e_in > 0.1  # J
    assert 0.01 * e_in < friction < damping  # a real share of the losses, part of "damping"
    assert abs(e_in - copper - damping - stored) <= 1e-6 * e_in


# --- parameters: names, scenario files, errors ---------------------------------------------------

FRICTION_NAMES = (
    "micro.coulomb_friction",
    "micro.friction_smoothing_speed",
    "macro.coulomb_friction",
    "macro.friction_smoothing_speed",
)


def node_values(**physics: object) -> dict[str, object]:
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update(physics)
    return values


def test_the_friction_parameters_are_dotted_physics_parameters_off_by_default() -> None:
    assert set(FRICTION_NAMES) <= set(PHYSICS)
    assert [PHYSICS[name] for name in FRICTION_NAMES] == [0.0, 1.0, 0.0, 1.0]
    params, _ = plant_config(
        node_values(
            **{
                "micro.coulomb_friction": 0.0005,
                "micro.friction_smoothing_speed": 0.5,
                "macro.coulomb_friction": 0.003,
                "macro.friction_smoothing_speed": 2,  # (a whole number is fine)
            }
        )
    )
    assert params.micro.coulomb_friction == 0.0005
    assert params.micro.friction_smoothing_speed == 0.5
    assert params.macro.coulomb_friction == 0.003
    assert params.macro.friction_smoothing_speed == 2.0


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        (
            "micro.friction_smoothing_speed",
            0.0,
            r"micro\.\*: MotorParams\.friction_smoothing_speed = 0\.0 rad/s is outside the valid"
            r" range \[0\.0001, 1000\.0\] rad/s",
        ),
        (
            "macro.friction_smoothing_speed",
            -1.0,
            r"macro\.\*: MotorParams\.friction_smoothing_speed = -1\.0 rad/s .*\[0\.0001, 1000",
        ),
        (
            "macro.coulomb_friction",
            -0.001,
            r"macro\.\*: MotorParams\.coulomb_friction = -0\.001 N m is outside the valid range"
            r" \[0\.0, 1\.0\] N m",
        ),
        ("micro.coulomb_friction", 2.0, r"coulomb_friction = 2\.0 N m .*\[0\.0, 1\.0\]"),
        ("micro.coulomb_friction", "high", r"micro\.coulomb_friction must be a number .*N m"),
    ],
)
def test_a_bad_friction_parameter_names_itself_its_value_and_range(name, value, fragment) -> None:
    with pytest.raises(ParameterError, match=fragment):
        plant_config(node_values(**{name: value}))


def scenario(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_a_scenario_gives_the_plant_friction_and_the_controllers_model_too(tmp_path) -> None:
    spec = load_scenario(
        scenario(
            tmp_path,
            """
            name: friction
            duration: 1.0
            plant: {physics: {micro.coulomb_friction: 0.0005, macro.coulomb_friction: 0.003}}
            controller: {model.macro.coulomb_friction: 0.001}
            """,
        )
    )
    assert spec.plant_overrides["micro.coulomb_friction"] == 0.0005
    assert spec.plant_overrides["macro.coulomb_friction"] == 0.003
    assert spec.controller_overrides["model.macro.coulomb_friction"] == 0.001


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("plant: {physics: {micro.friction_smoothing_speed: 0}}", r"friction_smoothing_speed = 0"),
        ("plant: {physics: {macro.coulomb_friction: -0.01}}", r"coulomb_friction = -0\.01 N m"),
        ("plant: {physics: {macro.coulomb_fricton: 0.01}}", r"coulomb_fricton"),
        ("controller: {model.micro.friction_smoothing_speed: 0.0}", r"friction_smoothing_speed"),
    ],
)
def test_a_scenarios_bad_friction_is_an_error_before_anything_starts(tmp_path, text, fragment):
    with pytest.raises(ScenarioError, match=fragment):
        load_scenario(scenario(tmp_path, f"name: bad\nduration: 1.0\n{text}\n"))


@pytest.mark.ros
def test_the_plant_node_exits_2_naming_a_bad_friction_parameter() -> None:
    pytest.importorskip("rclpy")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mm_sim.node.plant_node",
            "--ros-args",
            "-p",
            "macro.friction_smoothing_speed:=0.0",
        ],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ),
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "macro.*: MotorParams.friction_smoothing_speed = 0.0 rad/s" in proc.stderr
    assert "[0.0001, 1000.0]" in proc.stderr
