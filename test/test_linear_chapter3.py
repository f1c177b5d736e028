"""Chapter 3 as numbers: section 3-2's design claim, the root locus and the pole map, the
three schemes' loops, margins and the Nyquist count of figure 3-16."""

from __future__ import annotations

import numpy as np
import pytest

from mm_control.design import chapter3, schemes
from mm_control.design.linearization import DEG
from mm_control.laws.linear_schemes import SCHEMES, table_3_4_gains


def test_kp_0_3_meets_the_claim_with_the_reports_closed_loop():
    # phi/phi_d = k_p z/(s^2 + k_d z s + k_p z): derivative on the measured angle
    loop = chapter3.section_3_2_loop(derivative="measurement")
    assert np.allclose(loop.poles.real, [-4.172, -16.580], atol=1e-3)
    assert loop.metrics.settling_time == pytest.approx(1.0075, abs=2e-3)  # < 1.5 s
    assert loop.metrics.overshoot < 1e-6  # < 5 %: real poles, no zero
    assert loop.meets_claim


def test_kp_0_3_misses_the_overshoot_claim_in_unity_feedback_by_4_9_points():
    # the same poles with the PD's zero at -1/0.3 (G(s) C_M(s) in unity feedback, fig. 3-2):
    # the zero, slower than the dominant pole -4.17, adds a 9.9 % overshoot
    loop = chapter3.section_3_2_loop(derivative="error")
    assert np.allclose(loop.zeros, [-10.0 / 3.0])
    assert loop.metrics.overshoot == pytest.approx(9.95, abs=0.05)
    assert loop.metrics.overshoot - chapter3.OVERSHOOT_SPEC == pytest.approx(4.95, abs=0.05)
    assert loop.metrics.settling_time == pytest.approx(0.6765, abs=2e-3)
    assert not loop.meets_claim


def test_the_root_locus_and_its_settling_boundary():
    rl = chapter3.root_locus()
    assert rl.boundary == pytest.approx(-4.0 / 1.5)
    k = int(np.argmin(np.abs(rl.gains - 0.3)))
    assert np.allclose(np.sort_complex(rl.loci[k]), np.sort_complex(rl.design_poles), rtol=0.02)
    lo, hi = rl.gains_meeting_boundary
    assert 0.07 < lo < 0.09 and lo < 0.3 < hi  # k_p = 0.3 is inside the 1.5 s region


def test_the_pole_map_over_the_workspace():
    pm = chapter3.pole_map()
    assert pm.all_stable
    assert np.allclose(pm.at(90 * DEG, 0.35).real, [-3.514, -64.95], atol=0.01)  # blue *
    red = pm.at(30 * DEG, 2.0)  # red *: the slowest, complex
    assert np.allclose(np.sort_complex(red), [-2.995 - 3.316j, -2.995 + 3.316j], atol=0.01)
    assert pm.slowest.real == pytest.approx(-2.995, abs=0.01)
    assert 1.3 < pm.settling_range[1] < 1.4


def test_the_table_3_4_gains_are_the_emulators():
    for s in SCHEMES:
        micro, macro = schemes.GAIN_SETS["3-4"][s]
        assert (micro, macro) == (table_3_4_gains(s).micro, table_3_4_gains(s).macro)
    assert schemes.describe_pid(schemes.GAIN_SETS["3-3"]["balancing_tracking"][0]) == (
        "10 (0.2 s^2 + 1 s + 1)/s"
    )


@pytest.fixture(scope="module")
def loops():
    return schemes.all_scheme_loops()


def test_every_scheme_is_stable_and_the_nyquist_count_agrees(loops):
    assert len(loops) == 9
    for loop in loops:
        assert loop.stable, loop.describe()
        ny = loop.nyquist
        # the plant's pole +3.87 makes every loop open-loop unstable: P = 1, so a stable
        # closed loop needs one counter-clockwise encirclement of -1 (Z = N + P = 0)
        assert (ny.open_loop_rhp_poles, ny.clockwise_encirclements) == (1, -1)
        assert ny.consistent and ny.closed_loop_rhp_poles == 0


def test_figure_3_16_balancing_tracking_encircles_minus_one_counter_clockwise_once():
    loop = schemes.scheme_loop("balancing_tracking", "section")
    assert loop.describe() == "C_m = 50 (0.3 s + 1), C_M = 400 (0.1089 s^2 + 0.67 s + 1)/s"
    assert loop.nyquist.predicted_rhp_poles == 0
    loci = schemes.characteristic_loci(loop.loop, np.logspace(-2, 3, 500))
    assert loci.shape == (500, 2) and np.all(np.isfinite(loci))


def test_margins_of_the_design_loops(loops):
    by = {(lp.gains, lp.scheme): lp for lp in loops}
    tc = by[("section", "tracking_compensating")].margins["e_phi"]
    assert tc.phase_margin_deg == pytest.approx(79.1, abs=0.2)
    assert tc.lower_gain_margin_db == pytest.approx(-17.5, abs=0.1)  # open-loop unstable loop
    bt = by[("3-4", "balancing_tracking")].margins
    assert bt["tau"].phase_margin_deg == pytest.approx(80.6, abs=0.2)
    assert bt["tau"].gain_crossover == pytest.approx(124.7, abs=0.5)
    for loop in loops:
        for m in loop.margins.values():
            assert m.phase_margin_deg > 45.0 and m.stability_margin > 0.5


@pytest.mark.parametrize(
    ("tf", "response"),
    [
        (([1.0], [1.0, -1.0]), "unstable"),  # 1/(s - 1): diverges
        (([4.0], [1.0, 0.0, 4.0]), "undamped"),  # 4/(s^2 + 4): oscillates for ever
        (([0.0], [1.0, 0.0, 0.0]), "no response"),  # G = 0
        (([1.0], [1.0, 1e-3]), "too slow"),  # tau = 1000 s in a 20 s window
    ],
)
def test_step_metrics_say_what_a_response_without_settling_figures_does(tf, response):
    import control as ct

    m = chapter3.step_metrics(ct.tf(*tf))
    assert m.response == response
    assert m.settling_time == np.inf and np.isnan(m.overshoot) and np.isnan(m.rise_time)
    assert not m.meets()


@pytest.mark.parametrize("angle", [0.0, 180.0])
def test_at_the_rest_angles_the_nut_has_no_lever_on_the_link(angle):
    op = chapter3.design_point(1.0, angle * DEG)
    assert chapter3.nut_has_no_lever(op)
    tfs = chapter3.transfer_functions(op)
    # m l^2 phi'' = tau: no gravity or spring term left, and F reaches phi not at all
    assert np.allclose(tfs["phi/tau"].den[0][0], [0.16, 0.0, 0.0], rtol=0, atol=1e-15)
    assert not np.any(tfs["phi/F"].num[0][0])
    for loop in chapter3.design_claim(op).values():
        assert np.all(loop.poles == 0) and loop.metrics.response == "no response"
        assert not loop.meets_claim
    rl = chapter3.root_locus(op)
    assert np.all(rl.loci == 0) and np.isnan(rl.gains_meeting_boundary[0])
    # the micro loop still acts: Tracking/Compensating's phi settles (its nut integrator,
    # which phi never sees, is the closed loop's pole at s = 0)
    loop = schemes.scheme_loop("tracking_compensating", "section", op)
    assert loop.step.response == "settles" and loop.step.settling_time < 2.0
    assert abs(loop.poles.real).min() < 1e-12 and not loop.stable
