"""Reproducibility of the plant's sample stream, and what its sensors report: encoder counts
from the mechanical zero, back-EMF velocity, measured current."""

from __future__ import annotations

import math
import statistics

import pytest
from plant_helpers import ELECTRICAL_MODELS, QUIET_SENSORS, dithered_voltages

from mm_msgs_py.messages import GroundTruth, MotorFeedback
from mm_msgs_py.units import Transmission
from mm_sim.model.params import InitialConditions, PlantParams, SensorParams
from mm_sim.model.plant import JointPlant

TWO_PI = 2.0 * math.pi
INITIAL = InitialConditions(link_angle=math.radians(90), nut_position=0.15, payload_mass=2.0)
VOLTAGES = dithered_voltages(seed=7, periods=1500)


def _run(
    params: PlantParams, seed: int, voltages: list[tuple[float, float]] = VOLTAGES
) -> tuple[list[MotorFeedback], list[GroundTruth]]:
    plant = JointPlant(params, INITIAL, seed=seed)
    feedback, truth = [plant.feedback], [plant.ground_truth]
    for v_m, v_M in voltages:
        plant.step(v_m, v_M)
        feedback.append(plant.feedback)
        truth.append(plant.ground_truth)
    return feedback, truth


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_same_params_seed_and_voltages_give_identical_feedback_streams(model: str) -> None:
    params = PlantParams(electrical_model=model)  # default noise and filter on
    fb1, gt1 = _run(params, seed=42)
    fb2, gt2 = _run(params, seed=42)
    assert all(isinstance(f, MotorFeedback) for f in fb1)
    assert fb1 == fb2
    assert gt1 == gt2
    assert [f.stamp_ns for f in fb1] == [k * 1_000_000 for k in range(len(VOLTAGES) + 1)]


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_a_different_seed_changes_the_measurements_but_not_the_physics(model: str) -> None:
    params = PlantParams(electrical_model=model)
    fb1, gt1 = _run(params, seed=1)
    fb2, gt2 = _run(params, seed=2)
    assert gt1 == gt2  # sensor noise never feeds back into the plant
    assert [f.micro_counts for f in fb1] == [f.micro_counts for f in fb2]
    for name in ("micro_velocity", "macro_velocity", "micro_current", "macro_current"):
        a, b = [getattr(f, name) for f in fb1], [getattr(f, name) for f in fb2]
        differing = sum(x != y for x, y in zip(a, b, strict=True))
        assert differing > 0.99 * len(a), name


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
@pytest.mark.parametrize("cpt", [512, 2048, 1000])
def test_counts_are_floor_of_motor_angle_times_cpt_over_two_pi(model: str, cpt: int) -> None:
    params = PlantParams(electrical_model=model, transmission=Transmission(counts_per_turn=cpt))
    fb, gt = _run(params, seed=0)
    tr = params.transmission
    for f, g in zip(fb, gt, strict=True):
        assert f.micro_counts == math.floor(g.micro_angle * cpt / TWO_PI)
        assert f.macro_counts == math.floor(g.macro_angle * cpt / TWO_PI)
        # the contract's own conversion gives the same count (also exactly on a count edge:
        # phi = 90 deg is 102.5 micro turns)
        assert f.micro_counts == tr.micro_counts(g.link_angle) == tr.counts(g.micro_angle)
        assert f.macro_counts == tr.counts(g.macro_angle)
        # and back through the conversions, to within half a count of the truth
        assert abs(tr.link_angle_from_counts(f.micro_counts) - g.link_angle) <= (
            math.pi / cpt / tr.micro_gear_ratio * (1 + 1e-9)
        )
        assert abs(tr.nut_position_from_counts(f.macro_counts) - g.nut_position) <= (
            math.pi / cpt * tr.screw_lead * (1 + 1e-9)
        )


def test_counts_start_from_the_mechanical_zero() -> None:
    plant = JointPlant(PlantParams(), INITIAL)
    fb = plant.feedback
    # phi = 90 deg: beta = 410 * pi / 2 rad = 102.5 turns; a = 0.15 m = 59.055 screw turns
    assert fb.micro_counts == math.floor(102.5 * 512)
    assert fb.macro_counts == math.floor(0.15 / 0.00254 * 512)


def test_finer_encoder_resolution_refines_the_same_motion() -> None:
    coarse = PlantParams(sensors=QUIET_SENSORS)
    fine = PlantParams(sensors=QUIET_SENSORS, transmission=Transmission(counts_per_turn=2048))
    fb512, gt512 = _run(coarse, seed=0)
    fb2048, gt2048 = _run(fine, seed=0)
    assert gt512 == gt2048  # the encoder does not change the physics
    for c, f in zip(fb512, fb2048, strict=True):
        assert f.micro_counts // 4 == c.micro_counts
        assert f.macro_counts // 4 == c.macro_counts

    def rms_quantization_error(fb: list[MotorFeedback], tr: Transmission) -> float:
        errors = [
            tr.motor_angle(f.micro_counts) - g.micro_angle for f, g in zip(fb, gt512, strict=True)
        ]
        return math.sqrt(statistics.fmean(e * e for e in errors))

    # uniform quantization error: RMS = one count / sqrt(12), a quarter of it at 4x the counts
    rms512 = rms_quantization_error(fb512, coarse.transmission)
    rms2048 = rms_quantization_error(fb2048, fine.transmission)
    assert rms512 == pytest.approx(TWO_PI / 512 / math.sqrt(12), rel=0.1)
    assert rms2048 == pytest.approx(TWO_PI / 2048 / math.sqrt(12), rel=0.1)
    assert fine.transmission.count_resolution == pytest.approx(TWO_PI / 2048, rel=1e-15)


NO_FILTER = SensorParams(
    back_emf_noise_std=0.0, current_noise_std=0.0, velocity_filter_time_constant=0.0
)


def test_noise_free_unfiltered_back_emf_velocity_is_the_true_rate_quasi_static() -> None:
    params = PlantParams(electrical_model="quasi_static", sensors=NO_FILTER)
    fb, gt = _run(params, seed=0)
    assert max(abs(g.micro_rate) for g in gt) > 100.0  # rad/s: the motors really move
    for f, g in zip(fb, gt, strict=True):
        assert f.micro_velocity == pytest.approx(g.micro_rate, abs=1e-9)
        assert f.macro_velocity == pytest.approx(g.macro_rate, abs=1e-9)
        assert f.micro_current == g.micro_current
        assert f.macro_current == g.macro_current


def test_back_emf_velocity_is_first_order_filtered_with_the_configured_time_constant() -> None:
    tau = 0.002
    params = PlantParams(
        electrical_model="quasi_static",
        sensors=SensorParams(
            back_emf_noise_std=0.0, current_noise_std=0.0, velocity_filter_time_constant=tau
        ),
    )
    fb, gt = _run(params, seed=0)
    alpha = 1.0 - math.exp(-params.control_period / tau)
    filtered = gt[0].micro_rate
    for f, g in zip(fb, gt, strict=True):
        filtered += alpha * (g.micro_rate - filtered)
        assert f.micro_velocity == pytest.approx(filtered, abs=1e-9)


def test_measurement_noise_has_the_configured_standard_deviations() -> None:
    sensors = SensorParams(
        back_emf_noise_std=0.02, current_noise_std=0.005, velocity_filter_time_constant=0.0
    )
    params = PlantParams(electrical_model="quasi_static", sensors=sensors)
    fb, gt = _run(params, seed=3)
    velocity_noise = [f.micro_velocity - g.micro_rate for f, g in zip(fb, gt, strict=True)]
    current_noise = [f.macro_current - g.macro_current for f, g in zip(fb, gt, strict=True)]
    # 1501 samples: the sample std is within ~4 % (2 sigma) of the true one
    expected_v = 0.02 / params.micro.back_emf_constant
    assert statistics.pstdev(velocity_noise) == pytest.approx(expected_v, rel=0.08)
    assert abs(statistics.fmean(velocity_noise)) < 4 * expected_v / math.sqrt(len(fb))
    assert statistics.pstdev(current_noise) == pytest.approx(0.005, rel=0.08)
