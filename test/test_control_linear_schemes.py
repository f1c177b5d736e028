"""Scenario 4: the report's three chapter-3 schemes (table 3-4 gains) on the same 3 s move with
the 2 kg payload, on the emulated plant; table 3-5's columns read off our emulator.

Report table 3-5 (simplified model, link-side torque):      ours: run with -s
    scheme                 max micro torque  final nut  max nut speed
    tracking/compensating  6.60 N m          0.13 m     0.47 m/s
    tracking/tracking      6.73 N m          0.10 m     0.45 m/s
    balancing/tracking     6.35 N m          0.18 m     0.45 m/s

As in the report's section 3-6 the payload is 'observable' for balancing/tracking: its macro
target uses m_hat = 2 kg (fixed; no estimator), a configured value, not the plant's state."""

from __future__ import annotations

import numpy as np
import pytest

from mm_control.laws.controller_config import linear_scheme_config
from mm_control.laws.linear_schemes import SCHEMES
from mm_control.runs.closed_loop import ClosedLoopResult
from mm_control.runs.scenarios import balance_point, chapter5_move, run_scenario

GEAR = 410.0  # link torque = k_g k_i I_m
SURGE_CURRENT = 6.0 * (1 + 1e-9)  # A
DURATION_AFTER_MOVE = 7.0  # s: 10 s runs, as the report's chapter-3 figures


@pytest.fixture(scope="module")
def runs() -> dict[str, ClosedLoopResult]:
    out = {}
    print(
        "\n  scheme                 max micro torque      final nut  max nut speed  "
        "micro RMS   max |e|   e(end)"
    )
    for scheme in SCHEMES:
        r = run_scenario(
            chapter5_move(3.0, hold=DURATION_AFTER_MOVE),
            linear_scheme_config(scheme, known_mass=2.0),
        )
        rep = r.limit_report()
        out[scheme] = r
        peak = rep["micro_peak_torque"]
        print(
            f"  {scheme:22s} {GEAR * peak:5.2f} N m ({1e3 * peak:5.2f} mNm)"
            f"  {r.a[-1]:.3f} m    {rep['max_nut_speed']:.3f} m/s      "
            f"{1e3 * rep['micro_rms_torque']:5.2f} mNm  "
            f"{np.degrees(np.max(np.abs(r.error))):.2f} deg  {np.degrees(r.error[-1]):+.3f} deg"
        )
    return out


def test_every_scheme_keeps_its_commands_and_the_nut_inside_the_hardware(runs) -> None:
    for r in runs.values():
        rep = r.limit_report()
        assert rep["micro_peak_voltage"] <= 27.5 and rep["macro_peak_voltage"] <= 27.5
        # the bridge limits the current at 6 A (to rounding): the schemes may run into it
        assert rep["macro_peak_current"] <= SURGE_CURRENT and rep["macro_longest_surge"] <= 0.2
        assert rep["max_nut_speed"] <= 0.5  # the macro's 1256 rad/s rating
        assert np.all((r.a >= 0.01 - 1e-4) & (r.a <= 0.25 + 1e-4))
        assert np.max(np.abs(r.error)) < np.radians(5.0)  # all three track the move


def test_only_balancing_tracking_drives_the_nut_to_static_balance(runs) -> None:
    a_star = balance_point(2.0)
    assert abs(runs["balancing_tracking"].a[-1] - a_star) < 0.005
    for scheme in ("tracking_compensating", "tracking_tracking"):
        assert abs(runs[scheme].a[-1] - a_star) > 0.03


def test_balancing_tracking_needs_the_least_micro_torque(runs) -> None:
    """The report's conclusion (table 3-5): the lowest peak micro torque, and here also the
    lowest RMS, the only one below the micro motor's continuous rating."""
    peak = {s: r.limit_report()["micro_peak_torque"] for s, r in runs.items()}
    rms = {s: r.limit_report()["micro_rms_torque"] for s, r in runs.items()}
    assert peak["balancing_tracking"] < min(
        peak["tracking_compensating"], peak["tracking_tracking"]
    )
    assert (
        rms["balancing_tracking"]
        < 0.00697
        < min(rms["tracking_compensating"], rms["tracking_tracking"])
    )
