"""The per-period hot paths, written flat for speed, give the numbers of the plain equations.

Each flat path (the laws' ``update``, the least-squares filters, the measurement, the plant's
ground-truth sample, the sensors' noise draws) is run next to the composition it replaced,
on the same inputs, and must agree bit for bit (``==``, not approx): the speed-up may not move
a single result of a run.
"""

from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from plant_helpers import ELECTRICAL_MODELS, dithered_voltages

from mm_control.laws.balancing import BalancingConfig, BalancingController, BalancingState
from mm_control.laws.controller_config import default_config
from mm_control.laws.estimators import EstimatorConfig, EstimatorInput, make_estimator
from mm_control.laws.feedback_linearization import AxisReference, outer_loop
from mm_control.laws.measurement import Measurement, MeasurementConfig, MeasurementProcessor
from mm_control.laws.model import VoltageModel
from mm_control.laws.planner import CubicPlan, ViaPoint, replan
from mm_control.laws.tracking import TrackingConfig, TrackingController, TrackingState
from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import Transmission
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import TRUTH_SAMPLE, JointPlant
from mm_sim.model.sensors import JointSensors

MODEL = VoltageModel()
DT = 0.001


def measurements(n: int, seed: int = 3) -> list[Measurement]:
    """A seeded wandering link and nut, with rates and currents: the laws' inputs."""
    rng, tr = random.Random(seed), Transmission()
    out = []
    for k in range(n):
        t = k * DT
        beta = MODEL.kg * (1.2 + 0.6 * math.sin(1.7 * t)) + rng.gauss(0.0, 0.5)
        theta = tr.macro_motor_angle(0.05 + 0.03 * math.sin(0.9 * t))
        rate, theta_rate = rng.gauss(0.0, 300.0), rng.gauss(0.0, 50.0)
        out.append(
            Measurement(
                t,
                beta,
                rate,
                theta,
                theta_rate,
                tr.link_angle(beta),
                tr.link_angle(rate),
                tr.nut_position(theta),
                tr.nut_position(theta_rate),
                rng.gauss(0.0, 0.5),
                rng.gauss(0.0, 1.0),
            )
        )
    return out


class _Lowpass:
    """The least-squares estimator's filter as it was: w/(s+w), its gain per step."""

    def __init__(self, bandwidth: float) -> None:
        self.bandwidth, self.value = bandwidth, 0.0

    def step(self, dt: float, u: float) -> float:
        if self.bandwidth == math.inf:
            self.value = u
        else:
            self.value += (1.0 - math.exp(-self.bandwidth * dt)) * (u - self.value)
        return self.value


def reference_least_squares(config: EstimatorConfig, m0: float, samples) -> list[float]:
    """Section 4-3's estimator in the plain form it had before it was flattened."""
    md, m, previous = MODEL, config.clamp(m0), None
    information = 1.0 / config.ls_initial_covariance
    lag_bw = math.inf if config.ls_velocity_lag == 0.0 else 1.0 / config.ls_velocity_lag
    lag = {k: _Lowpass(lag_bw) for k in ("v", "s", "as")}
    h = {k: _Lowpass(config.ls_filter_bandwidth) for k in ("v", "s", "as", "rate")}
    out = []
    for meas, v in samples:
        sin_phi = math.sin(meas.phi)
        now = (sin_phi, meas.a * sin_phi, meas.beta_rate)
        if previous is None:
            previous = now
            out.append(m)
            continue
        prev, previous = previous, now
        hv = h["v"].step(DT, lag["v"].step(DT, v))
        hs = h["s"].step(DT, lag["s"].step(DT, 0.5 * (prev[0] + now[0])))
        has = h["as"].step(DT, lag["as"].step(DT, 0.5 * (prev[1] + now[1])))
        hrate = h["rate"].step(DT, 0.5 * (prev[2] + now[2]))
        haccel = config.ls_filter_bandwidth * (meas.beta_rate - hrate)
        rki = md.micro_volt_per_torque
        y = (
            hv
            - md.micro_rotor_inertia * haccel
            - md.micro_damping * hrate
            - rki * md.k * md.r / md.kg * has
        )
        W = md.micro_inertia_per_kg * haccel - rki * md.g * md.l / md.kg * hs
        eps = y - W * m
        forget = math.exp(-DT / config.ls_forgetting_time) if config.ls_forgetting_time else 1.0
        if config.ls_reset_threshold > 0.0 and abs(eps) > config.ls_reset_threshold:
            information = 1.0 / config.ls_initial_covariance
        information = max(forget * information + W * W * DT, 1.0 / config.ls_max_covariance)
        m = config.clamp(m + (1.0 / information) * W * eps * DT)
        out.append(m)
    return out


@pytest.mark.parametrize("lag", [0.0, 0.002])
def test_least_squares_filters_are_the_plain_equations(lag: float) -> None:
    config = dataclasses.replace(default_config().estimator, ls_velocity_lag=lag)
    rng = random.Random(5)
    samples = [(meas, rng.gauss(0.0, 8.0)) for meas in measurements(1500)]  # resets too
    estimator = make_estimator(config, MODEL, 0.35)
    flat = [estimator.update(m.t, DT, EstimatorInput(m, v, 0.0, 0.0)) for m, v in samples]
    assert estimator.resets > 0
    assert flat == reference_least_squares(config, 0.35, samples)


def test_the_tracking_law_is_outer_loop_estimator_and_row_one() -> None:
    config, estimator_config = TrackingConfig(), default_config().estimator
    plan = replan(CubicPlan.hold(0.0, 1.2), 0.2, (ViaPoint(1.6, 0.6),))
    law = TrackingController(config, MODEL, make_estimator(estimator_config, MODEL, 0.35), plan)
    estimator = make_estimator(estimator_config, MODEL, 0.35)  # the composition's own
    last = 0.0
    for meas in measurements(1200):  # before, during and after the move
        v = law.update(meas.t, DT, meas)
        ref = plan.sample(meas.t)
        axis = AxisReference(MODEL.kg * ref.pos, MODEL.kg * ref.vel, MODEL.kg * ref.acc)
        _, _, _, s, accel = outer_loop(config.gains, meas.beta, meas.beta_rate, axis)
        m_hat = estimator.estimate(meas.t, DT, EstimatorInput(meas, last, s, accel))
        out = law.law.micro(meas.beta, meas.beta_rate, meas.theta, axis, m_hat)
        last = MODEL.clamp_voltage(out.voltage)
        assert v == last
        assert law.state == TrackingState(
            meas.t,
            ref.pos,
            ref.vel,
            ref.acc,
            meas.phi - ref.pos,
            out.sliding,
            m_hat,
            estimator.signal,
            last,
            out.voltage,
        )


def test_the_balancing_law_is_target_filter_and_row_two() -> None:
    config = BalancingConfig()
    law, plain = BalancingController(config, MODEL, 0.35), BalancingController(config, MODEL, 0.35)
    for k, meas in enumerate(measurements(1500)):
        m_hat = 0.35 + 1.65 * (k > 300) + 0.01 * math.sin(0.01 * k)  # a pick, then wobble
        law.set_mass_estimate(m_hat)
        plain.set_mass_estimate(m_hat)
        v = law.update(meas.t, DT, meas)
        target = min(max(MODEL.balance_point(m_hat), 0.01 + 0.002), 0.25 - 0.002)
        assert target == plain.target()
        a_r, a_rate, a_accel = plain.filter.update(DT, target, meas.a)
        ref = AxisReference(
            MODEL.macro_angle(a_r), MODEL.macro_angle(a_rate), MODEL.macro_angle(a_accel)
        )
        out = plain.law.macro(meas.beta, meas.theta, meas.theta_rate, ref)
        assert v == MODEL.clamp_voltage(out.voltage)
        assert law.state == BalancingState(
            meas.t, m_hat, target, a_r, a_rate, a_accel, meas.a - a_r, out.sliding, v, out.voltage
        )


@pytest.mark.parametrize(
    "config",
    [
        MeasurementConfig(),
        MeasurementConfig(back_emf_filter_time_constant=0.004),
        MeasurementConfig(velocity_source="encoder"),
    ],
)
def test_measurement_is_the_transmission_s_conversions(config: MeasurementConfig) -> None:
    tr, rng = Transmission(counts_per_turn=500), random.Random(9)
    processor = MeasurementProcessor(config, tr)
    counts, rates, previous = [0, 0], [0.0, 0.0], None
    for k in range(300):
        counts = [c + rng.randint(-30, 30) for c in counts]
        fb = MotorFeedback(k, *counts, rng.gauss(0, 100), rng.gauss(0, 100), 0.1 * k, -0.2)
        m = processor.update(k * DT, DT, fb)
        beta, theta = tr.motor_angle(fb.micro_counts), tr.motor_angle(fb.macro_counts)
        if config.velocity_source == "encoder":
            if previous is None:  # no predecessor: at rest
                raw = [0.0, 0.0]
            else:
                raw = [(beta - previous[0]) / DT, (theta - previous[1]) / DT]
            tau = config.encoder_filter_time_constant
        else:
            raw, tau = [fb.micro_velocity, fb.macro_velocity], config.back_emf_filter_time_constant
        gain = 1.0 if tau <= 0.0 else 1.0 - math.exp(-DT / tau)
        rates = raw if k == 0 else [r + gain * (u - r) for r, u in zip(rates, raw, strict=True)]
        previous = (beta, theta)
        expected = Measurement(
            k * DT,
            beta,
            rates[0],
            theta,
            rates[1],
            tr.link_angle(beta),
            tr.link_angle(rates[0]),
            tr.nut_position(theta),
            tr.nut_position(rates[1]),
            fb.micro_current,
            fb.macro_current,
        )
        assert m == expected


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_truth_samples_are_the_ground_truth(model: str) -> None:
    params = PlantParams(electrical_model=model)
    plant = JointPlant(params, InitialConditions(link_angle=1.5, payload_mass=2.0), seed=1)
    truths, samples = [plant.ground_truth], [plant.truth_sample]
    for v_m, v_M in dithered_voltages(seed=2, periods=400, micro_max=30.0, macro_max=30.0):
        plant.step(v_m, v_M)
        truths.append(plant.ground_truth)
        samples.append(plant.truth_sample)
    columns = plant.truth_columns(np.array(samples))
    for name in (*TRUTH_SAMPLE, "link_angle", "link_rate", "nut_position", "nut_rate"):
        expected = np.array([getattr(gt, name) for gt in truths])
        assert np.array_equal(columns[name], expected), name
    expected = np.array([gt.micro_link_torque for gt in truths])
    assert np.array_equal(columns["micro_link_torque"], expected)


def test_four_noise_draws_at_once_are_the_four_draws_in_turn() -> None:
    params = PlantParams()
    together, in_turn = JointSensors(params, seed=4), JointSensors(params, seed=4)
    assert together._all_noisy
    in_turn._all_noisy = False  # the one-channel-at-a-time branch
    for k in range(5000):  # past a noise block of 4096
        values = (k, 0.1 * k, -0.05 * k, 3.0, -2.0, 0.1, -0.3)
        assert together.sample(*values) == in_turn.sample(*values)


def test_lazy_law_states_hold_the_fields_in_order() -> None:
    assert [f.name for f in dataclasses.fields(TrackingState)][:6] == [
        "t",
        "reference",
        "reference_rate",
        "reference_accel",
        "error",
        "sliding",
    ]
    law = BalancingController(BalancingConfig(), MODEL, 0.35)
    assert law.state is None
    meas = measurements(2)
    law.update(0.0, DT, meas[0])
    first = law.state
    assert first is law.state  # built once per update
    law.update(DT, DT, meas[1])
    assert law.state is not first and law.state.t == DT
