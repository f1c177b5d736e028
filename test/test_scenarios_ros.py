"""The issue's scenarios end to end: real nodes, real topics, real parameter files, lockstep.

Plant (inductive, 512 cpt, back-EMF noise on, 1 kHz) + planner + tracking + balancing on one
EventsExecutor in this process (``mm_control.runs.graph.LockstepGraph``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from mm_control.runs.graph import run_graph  # noqa: E402
from mm_control.runs.scenarios import chapter5_move, pick_and_place  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")
CONFIG = Path(__file__).resolve().parents[1] / "config"
DEG = math.pi / 180.0


def assert_inside_hardware_limits(result, peak_torque_factor: float = 4.0) -> None:
    assert result.limit_violations(peak_torque_factor) == []


def test_report_chapter5_with_the_tuned_report_controller(namespace):
    result = run_graph(
        chapter5_move(3.0),
        params_file=str(CONFIG / "report_chapter5_tuned.yaml"),
        namespace=namespace,
    )
    end = result.at(3.0)
    assert abs(result.error[end]) < 0.5 * DEG, "error at the end of the move"
    settle = result.settling_time(result.m_hat, 2.0, 0.05 * 2.0)
    assert settle <= 3.0, f"m_hat within 5 % of 2 kg only after {settle} s"
    after = result.window(5.0, result.t[-1])
    nut_off = np.abs(result.a[after] - result.a_balance_of_estimate[after])
    assert nut_off.max() < 1e-3, "nut within 1 mm of the estimate's balance point"
    assert_inside_hardware_limits(result)


def test_default_controller_tracks_a_fast_move_within_a_quarter_degree(namespace):
    result = run_graph(
        chapter5_move(1.5), params_file=str(CONFIG / "controllers.yaml"), namespace=namespace
    )
    assert result.max_abs_error(0.0, 1.5) <= 0.25 * DEG
    settle = result.settling_time(result.m_hat, 2.0, 0.01 * 2.0)
    assert settle <= 1.0, f"m_hat within 1 % only after {settle} s"
    assert_inside_hardware_limits(result)
    assert result.rms_torque()[0] < 0.00697


def test_pick_and_place_keeps_tracking_and_rebalances(namespace):
    result = run_graph(pick_and_place(), namespace=namespace)  # built-in defaults
    assert result.max_abs_error(0.0, 12.0) < 0.25 * DEG
    for t_change, mass in ((1.0, 2.0), (6.5, 0.35)):
        settle = result.settling_time(
            result.m_hat, mass, 0.01 * mass, t_from=t_change, t_to=t_change + 2.0
        )
        assert settle < 1.0, f"estimate after the change at {t_change} s settles in {settle} s"
    hold_140 = result.window(11.0, 12.0)
    assert np.max(np.abs(result.a[hold_140] - result.a_balance_of_estimate[hold_140])) < 1e-3
    assert_inside_hardware_limits(result)


@pytest.mark.parametrize(
    ("scheme", "final_nut", "micro_rms_below_rating"),
    [
        ("tracking_compensating", (0.08, 0.16), False),
        ("tracking_tracking", (0.0, 0.06), False),
        ("balancing_tracking", (0.175, 0.19), True),
    ],
)
def test_chapter3_schemes_reproduce_table_3_5(
    namespace, scheme, final_nut, micro_rms_below_rating
):
    """Table 3-5's columns on our emulator: max micro torque, final nut, max nut speed."""
    scenario = chapter5_move(3.0, hold=7.0)
    result = run_graph(
        scenario,
        namespace=namespace,
        controller_overrides={
            "law": "linear",
            "scheme": scheme,
            "estimator.kind": "none",
            "initial_mass_estimate": 2.0,  # the report's "observable" payload
        },
    )
    kg = 410.0
    max_link_torque = float(np.max(np.abs(result.torques[:, 0]))) * kg
    print(
        f"\n{scheme}: max micro torque {max_link_torque:.2f} N m (link side), final nut "
        f"{result.a[-1]:.3f} m, max nut speed {np.max(np.abs(result.nut_speed)):.2f} m/s, "
        f"micro RMS {result.rms_torque()[0] * 1e3:.2f} mNm"
    )
    assert final_nut[0] <= result.a[-1] <= final_nut[1]
    assert np.max(np.abs(result.error)) < 5.0 * DEG, "the linear schemes track the move too"
    assert (result.rms_torque()[0] < 0.00697) == micro_rms_below_rating
