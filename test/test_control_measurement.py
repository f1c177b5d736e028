"""MotorFeedback -> Measurement: counts to angles, the two velocity sources and their filters."""

from __future__ import annotations

import math

import pytest

from mm_control.laws.measurement import MeasurementConfig, MeasurementProcessor
from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError

TR = Transmission()
DT = 0.001


def feedback(k: int, micro_counts: int, macro_counts: int, wm=0.0, wM=0.0) -> MotorFeedback:
    return MotorFeedback(k * 1_000_000, micro_counts, macro_counts, wm, wM, 0.25, -1.5)


def test_counts_become_joint_coordinates_at_the_interval_centre() -> None:
    phi, a = math.radians(73.0), 0.117
    proc = MeasurementProcessor()
    m = proc.update(0.0, DT, feedback(0, TR.micro_counts(phi), TR.macro_counts(a), 12.0, -80.0))
    assert m.phi == pytest.approx(phi, abs=math.pi / 512 / 410)  # half a count of link angle
    assert m.a == pytest.approx(a, abs=TR.screw_lead * math.pi / 512)
    assert m.beta == pytest.approx(410 * m.phi, rel=1e-15)
    assert m.theta == pytest.approx(m.a / TR.screw_lead, rel=1e-15)
    # back-EMF velocity passed through unfiltered by default, and scaled to the joints
    assert (m.beta_rate, m.theta_rate) == (12.0, -80.0)
    assert m.phi_rate == pytest.approx(12.0 / 410)
    assert m.a_rate == pytest.approx(-80.0 * TR.screw_lead)
    assert (m.micro_current, m.macro_current) == (0.25, -1.5)


def test_extra_back_emf_filter_is_a_first_order_lowpass() -> None:
    tau = 0.005
    proc = MeasurementProcessor(MeasurementConfig(back_emf_filter_time_constant=tau))
    proc.update(0.0, DT, feedback(0, 0, 0, 0.0))  # the filter starts at the first value
    for k in range(1, 11):
        m = proc.update(k * DT, DT, feedback(k, 0, 0, 100.0))
        assert m.beta_rate == pytest.approx(100.0 * (1 - math.exp(-k * DT / tau)), rel=1e-12)


def test_encoder_differentiation_recovers_a_constant_speed() -> None:
    proc = MeasurementProcessor(MeasurementConfig(velocity_source="encoder"))
    speed = 300.0  # rad/s of motor: 24.4 counts per period
    m = None
    for k in range(200):
        beta = speed * k * DT
        m = proc.update(k * DT, DT, feedback(k, TR.counts(beta), TR.counts(-0.5 * beta), 1e3))
    assert m is not None
    assert m.beta_rate == pytest.approx(speed, rel=0.01)  # the back-EMF value is ignored
    assert m.theta_rate == pytest.approx(-0.5 * speed, rel=0.01)


def test_invalid_velocity_source_is_rejected() -> None:
    with pytest.raises(ParameterError, match="velocity_source"):
        MeasurementConfig(velocity_source="tachometer")
    with pytest.raises(ParameterError, match="encoder_filter_time_constant"):
        MeasurementConfig(encoder_filter_time_constant=-1.0)
