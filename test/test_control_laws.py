"""The law objects: clamped commands, no wind-up, the nut reference filter, purity, presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_control.laws.balancing import (
    BalanceReferenceConfig,
    BalanceReferenceFilter,
    BalancingConfig,
    BalancingController,
)
from mm_control.laws.controller_config import (
    ControllerConfig,
    build_controllers,
    default_config,
    linear_scheme_config,
    report_chapter5_config,
)
from mm_control.laws.estimators import EstimatorConfig, make_estimator
from mm_control.laws.linear_schemes import PIDGains, table_3_4_gains
from mm_control.laws.measurement import Measurement
from mm_control.laws.model import VoltageModel
from mm_control.laws.planner import CubicPlan
from mm_control.laws.tracking import TrackingConfig, TrackingController
from mm_msgs_py.validation import ParameterError

MODEL = VoltageModel()
DT = 0.001


def meas(t: float, phi: float, a: float = 0.1, phi_rate: float = 0.0) -> Measurement:
    beta, theta = MODEL.kg * phi, MODEL.macro_angle(a)
    return Measurement(t, beta, MODEL.kg * phi_rate, theta, 0.0, phi, phi_rate, a, 0.0, 0, 0)


def test_tracking_command_is_clamped_to_the_amplifier_supply() -> None:
    est = make_estimator(EstimatorConfig(kind="none"), MODEL, 2.0)
    law = TrackingController(TrackingConfig(), MODEL, est, CubicPlan.hold(0.0, math.radians(90)))
    v_high = law.update(0.0, DT, meas(0.0, math.radians(60)))  # 30 deg short of the reference
    assert v_high == 27.5
    assert law.state is not None and law.state.voltage_unclamped > 27.5
    assert law.update(DT, DT, meas(DT, math.radians(120))) == -27.5


def test_balancing_command_is_clamped_and_its_target_stays_in_the_travel() -> None:
    law = BalancingController(BalancingConfig(), MODEL, 0.35)
    law.set_mass_estimate(10.0)  # a balance point of 0.92 m: beyond the 0.25 m travel
    assert law.target() == pytest.approx(0.25 - 0.002)
    law.set_mass_estimate(0.0)
    assert law.target() == pytest.approx(0.01 + 0.002)
    law.set_mass_estimate(2.0)
    assert law.target() == pytest.approx(2.0 * 9.8 * 0.4 / (568 * 0.075))
    for k in range(5):
        v = law.update(k * DT, DT, meas(k * DT, 1.0, a=0.03))
        assert abs(v) <= 27.5


def test_nut_reference_is_smooth_bounded_and_does_not_overshoot() -> None:
    cfg = BalanceReferenceConfig(bandwidth=20.0, max_speed=0.3, max_accel=3.0)
    f = BalanceReferenceFilter(cfg)
    target, x, v, acc = 0.184, [], [], []
    for _ in range(2000):
        p, r, q = f.update(DT, target, measured=0.0322)
        x.append(p)
        v.append(r)
        acc.append(q)
    x, v, acc = np.array(x), np.array(v), np.array(acc)
    assert x[0] == 0.0322 and v[0] == 0.0  # starts at the measured nut, at rest
    assert np.max(np.abs(v)) <= 0.3 + 1e-12
    assert np.max(np.abs(acc)) <= 3.0 + 1e-12
    assert np.max(np.abs(np.diff(v))) <= 3.0 * DT + 1e-12  # velocity continuous
    assert np.max(x) <= target + 1e-6  # no overshoot
    assert abs(x[-1] - target) < 1e-6
    t_arrive = np.argmax(np.abs(x - target) < 1e-3) * DT
    assert 0.55 < t_arrive < 0.8  # 0.152 m at <= 0.3 m/s with 3 m/s^2 ramps


def test_linear_pid_integrator_does_not_wind_up_on_the_voltage_clamp() -> None:
    pair = build_controllers(linear_scheme_config("tracking_tracking"))
    micro = pair.micro
    micro.set_plan(CubicPlan.hold(0.0, math.radians(90)))
    t = 0.0
    for _ in range(50):  # small error: unsaturated, the integrator integrates
        micro.update(t, DT, meas(t, math.radians(89.99)))
        t += DT
    before = micro.state.integral
    assert before > 0.0
    for _ in range(2000):  # 2 s far below the reference: saturated at +27.5 V
        assert micro.update(t, DT, meas(t, math.radians(60))) == 27.5
        t += DT
    assert micro.state.integral == pytest.approx(before)  # held, not wound up
    # the error reverses: the command leaves the clamp at once (a wound-up one would not)
    assert micro.update(t, DT, meas(t, math.radians(90.5))) < 0.0


def test_linear_macro_integrator_holds_while_the_nut_servo_is_saturated() -> None:
    pair = build_controllers(linear_scheme_config("balancing_tracking", known_mass=2.0))
    macro = pair.macro
    for k in range(1000):  # nut stuck low: the servo pushes up at +27.5 V, as would the integral
        assert macro.update(k * DT, DT, meas(k * DT, math.radians(90), a=0.011)) == 27.5
    assert macro.state.integral == 0.0
    for k in range(1000, 1100):  # nut above its command: servo saturated the other way
        assert macro.update(k * DT, DT, meas(k * DT, math.radians(90), a=0.15)) == -27.5
    assert macro.state.integral == pytest.approx(350.0 * (0.184 - 0.15) * 0.1, rel=0.01)


def test_linear_macro_integrator_holds_while_the_nut_command_is_at_the_travel_end() -> None:
    pair = build_controllers(linear_scheme_config("tracking_compensating"))
    macro = pair.macro
    macro.set_plan(CubicPlan.hold(0.0, math.radians(98.5)))
    a = 0.1
    for k in range(5000):  # link 11.5 deg beyond its reference; an ideal nut follows a_cmd
        macro.update(k * DT, DT, meas(k * DT, math.radians(110), a=a))
        a = macro.state.command
    assert a == 0.25  # the integral drove the command to the end of the travel ...
    held = macro.state.integral
    for k in range(5000, 6000):
        macro.update(k * DT, DT, meas(k * DT, math.radians(110), a=a))
    assert macro.state.integral == held  # ... and stopped there


def test_laws_are_pure_functions_of_their_inputs() -> None:
    """Two instances fed the same samples give bit-identical commands (no clock, no globals)."""
    outputs = []
    for _ in range(2):
        pair = build_controllers(default_config())
        pair.micro.set_plan(CubicPlan.hold(0.0, math.radians(70)))
        seq = []
        for k in range(300):
            m = meas(k * DT, math.radians(70) + 1e-3 * math.sin(k / 17), a=0.05 + 1e-4 * k)
            pair.macro.set_mass_estimate(pair.micro.mass_estimate)
            seq.append((pair.micro.update(k * DT, DT, m), pair.macro.update(k * DT, DT, m)))
        outputs.append(seq)
    assert outputs[0] == outputs[1]


def test_presets() -> None:
    report = report_chapter5_config()
    g_m, g_M = report.tracking.gains, report.balancing.gains
    assert (g_m.kp, g_M.kp, g_m.kd, g_M.kd, g_m.lam, g_M.lam) == (49, 16, 14, 8, 1, 0.1)
    assert report.law == "feedback_linearization"
    assert report.estimator.kind == "sliding_mode"
    assert report.estimator.sm_filter_bandwidth == 10.0  # the report's 10/(s+10)
    assert report.initial_mass_estimate == 0.35
    assert ControllerConfig() == default_config()  # built-in defaults are our best tuning
    bt = table_3_4_gains("balancing_tracking")
    assert bt.micro == PIDGains(kp=100.0, ki=100.0, kd=20.0)  # 100 (0.2 s^2 + s + 1)/s
    assert bt.macro.ki == 350.0 and bt.macro.kp == pytest.approx(350 * 0.67)
    assert table_3_4_gains("tracking_compensating").micro == PIDGains(kp=120.0, kd=36.0)
    with pytest.raises(ParameterError, match="balancing_tracking"):
        ControllerConfig(scheme="tracking_tracking")  # FL is built on balancing/tracking
    with pytest.raises(ParameterError, match="law"):
        ControllerConfig(law="fuzzy")
