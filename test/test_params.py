"""Parameter defaults are the report's values (tables 5-1..5-3, section 2-3-1), and the plant's
cross-field checks reject inconsistent configurations."""

from __future__ import annotations

import math

import pytest

from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import (
    AmplifierParams,
    HardStops,
    InitialConditions,
    LinkParams,
    MotorParams,
    PlantParams,
    SensorParams,
)

REL = 1e-12  # defaults are literal constants: anything but a tiny float difference is a change


def test_default_micro_motor_is_the_reports_micro_motor() -> None:
    mi = PlantParams().micro
    assert mi.resistance == pytest.approx(21.0, rel=REL)
    assert mi.inductance == pytest.approx(0.00137, rel=REL)
    assert mi.rotor_inertia == pytest.approx(4.13e-7, rel=REL)
    assert mi.torque_constant == pytest.approx(0.0212, rel=REL)
    assert mi.back_emf_constant == pytest.approx(0.0212, rel=REL)
    assert mi.viscous_damping == pytest.approx(5.8e-6, rel=REL)
    assert mi.rated_speed == pytest.approx(1026.0, rel=REL)
    assert mi.rated_torque == pytest.approx(0.00697, rel=REL)
    # the electrical time constant the design quotes (65 us)
    assert mi.electrical_time_constant == pytest.approx(65.2e-6, abs=0.1e-6)


def test_default_macro_motor_is_the_reports_macro_motor() -> None:
    ma = PlantParams().macro
    assert ma.resistance == pytest.approx(0.605, rel=REL)
    assert ma.inductance == pytest.approx(0.000191, rel=REL)
    assert ma.rotor_inertia == pytest.approx(79.2e-7, rel=REL)
    assert ma.torque_constant == pytest.approx(0.0292, rel=REL)
    assert ma.back_emf_constant == pytest.approx(0.0292, rel=REL)
    assert ma.viscous_damping == pytest.approx(5.8e-6, rel=REL)
    assert ma.rated_speed == pytest.approx(1256.0, rel=REL)
    # the electrical time constant the design quotes (316 us)
    assert ma.electrical_time_constant == pytest.approx(315.7e-6, abs=0.1e-6)


def test_default_link_transmission_and_gravity_are_the_reports() -> None:
    p = PlantParams()
    lk, tr = p.link, p.transmission
    assert lk.spring_stiffness == pytest.approx(568.0, rel=REL)
    assert lk.spring_radius == pytest.approx(0.075, rel=REL)
    assert lk.link_length == pytest.approx(0.4, rel=REL)
    assert lk.gravity == pytest.approx(9.8, rel=REL)
    assert tr.micro_gear_ratio == pytest.approx(410.0, rel=REL)
    assert tr.macro_gear_ratio == pytest.approx(1.0, rel=REL)
    assert tr.lead_pitch == pytest.approx(0.00254, rel=REL)
    assert tr.screw_lead == pytest.approx(0.00254 / (2 * math.pi), rel=REL)
    assert tr.counts_per_turn == 512


def test_default_amplifier_limits_are_the_reports() -> None:
    amp = PlantParams().amplifier
    assert amp.max_voltage == pytest.approx(27.5, rel=REL)
    assert amp.continuous_current == pytest.approx(3.0, rel=REL)
    assert amp.surge_current == pytest.approx(6.0, rel=REL)
    assert amp.surge_duration == pytest.approx(0.2, rel=REL)


def test_default_travel_matches_the_design() -> None:
    st = PlantParams().stops
    assert st.nut_min == pytest.approx(0.01, rel=REL)
    assert st.nut_max == pytest.approx(0.25, rel=REL)
    # stops sit outside the 30..150 deg working range of the link
    assert st.link_min <= math.radians(30.0) and st.link_max >= math.radians(150.0)


def test_default_plant_is_inductive_with_a_1_ms_period() -> None:
    p = PlantParams()
    assert p.electrical_model == "inductive" and p.inductive
    assert p.control_period == pytest.approx(1e-3, rel=REL)
    assert p.control_period_ns == 1_000_000


@pytest.mark.parametrize(
    "mass, expected", [(2.0, 0.18404), (0.35, 0.0322066), (1.0, 0.0920188), (0.0, 0.0)]
)
def test_balance_point_is_m_g_l_over_k_r(mass: float, expected: float) -> None:
    lk = LinkParams()
    assert lk.balance_point(mass) == pytest.approx(expected, abs=1e-4)
    assert lk.balance_point(mass) == pytest.approx(mass * 9.8 * 0.4 / (568 * 0.075), rel=1e-12)


def test_balance_point_follows_custom_link_parameters() -> None:
    lk = LinkParams(spring_stiffness=1000.0, spring_radius=0.1, link_length=0.5, gravity=10.0)
    assert lk.balance_point(2.0) == pytest.approx(2.0 * 10.0 * 0.5 / (1000.0 * 0.1), rel=1e-12)


# --- rejections ----------------------------------------------------------------------------------
@pytest.mark.parametrize("model", ["capacitive", "Inductive", "", "quasi-static"])
def test_plant_params_reject_unknown_electrical_model(model: str) -> None:
    with pytest.raises(ParameterError, match="electrical_model"):
        PlantParams(electrical_model=model)


def test_plant_params_accept_both_electrical_models() -> None:
    assert PlantParams(electrical_model="inductive").inductive
    assert not PlantParams(electrical_model="quasi_static").inductive


@pytest.mark.parametrize("which", ["micro", "macro"])
def test_inductive_model_rejects_zero_inductance(which: str) -> None:
    motor = MotorParams(inductance=0.0)
    with pytest.raises(ParameterError, match=rf"{which}\.inductance"):
        PlantParams(electrical_model="inductive", **{which: motor})


def test_quasi_static_model_accepts_zero_inductance() -> None:
    p = PlantParams(
        electrical_model="quasi_static",
        micro=MotorParams(inductance=0.0),
        macro=MotorParams(inductance=0.0, resistance=0.605),
    )
    assert p.micro.inductance == 0.0 and p.macro.inductance == 0.0


@pytest.mark.parametrize("period", [0.0010000005, 1.00000000025e-3, 0.0012345678901])
def test_control_period_must_be_a_whole_number_of_nanoseconds(period: float) -> None:
    with pytest.raises(ParameterError, match="control_period"):
        PlantParams(control_period=period)


@pytest.mark.parametrize("period, ns", [(0.001, 1_000_000), (0.0005, 500_000), (2.5e-5, 25_000)])
def test_whole_nanosecond_periods_are_accepted(period: float, ns: int) -> None:
    assert PlantParams(control_period=period).control_period_ns == ns


@pytest.mark.parametrize(
    "cls, kwargs, fragment",
    [
        (HardStops, {"link_min": 2.0, "link_max": 1.0}, "link_min"),
        (HardStops, {"nut_min": 0.3, "nut_max": 0.2}, "nut_min"),
        (AmplifierParams, {"surge_current": 2.0}, "surge_current"),
        (InitialConditions, {"payload_mass": 6.0}, "payload_mass"),
        (SensorParams, {"back_emf_noise_std": -1.0}, "back_emf_noise_std"),
        (Transmission, {"counts_per_turn": 0}, "counts_per_turn"),
    ],
)
def test_inconsistent_or_out_of_range_parameters_are_rejected_by_name(
    cls: type, kwargs: dict[str, float], fragment: str
) -> None:
    with pytest.raises(ParameterError, match=fragment):
        cls(**kwargs)
