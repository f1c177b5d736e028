"""The chapter-4/5 loop as a linear system (mm_control.design.feedback_linearization_loop):
error dynamics, the voltage loop continuous and sampled, payload mismatch."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mm_control.design.feedback_linearization_loop import (
    analyse,
    error_dynamics,
    fl_loop,
    load_controller_config,
    mismatch_cases,
)
from mm_control.design.linearization import DEG, operating_point
from mm_control.laws.controller_config import default_config, report_chapter5_config
from mm_control.laws.model import VoltageModel
from mm_msgs_py.validation import ParameterError

CONFIG = Path(__file__).resolve().parents[1] / "config"


@pytest.fixture(scope="module")
def configs():
    return {
        name: load_controller_config(CONFIG / name)
        for name in ("controllers.yaml", "report_chapter5.yaml")
    }


def test_the_config_files_load_without_ros(configs):
    assert configs["controllers.yaml"] == (default_config(), 0.001)
    assert configs["report_chapter5.yaml"] == (report_chapter5_config(), 0.001)


def test_a_bad_config_file_is_named(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    tracking:\n      gains:\n        kq: 3.0\n")
    with pytest.raises(ParameterError, match=r"unknown parameter.*tracking\.gains\.kq"):
        load_controller_config(bad)
    bad.write_text("/**:\n  ros__parameters:\n    tracking:\n      gains:\n        kp: -3.0\n")
    with pytest.raises(ParameterError, match="kp"):
        load_controller_config(bad)


def test_the_error_dynamics_of_both_files(configs):
    default, report = configs["controllers.yaml"][0], configs["report_chapter5.yaml"][0]
    micro = error_dynamics("micro", default.tracking.gains)
    assert np.allclose(micro.poles, [-50.0, -50.0]) and micro.damping == pytest.approx(1.0)
    macro = error_dynamics("macro", default.balancing.gains)
    assert np.allclose(macro.poles, [-20.0, -20.0])
    micro = error_dynamics("micro", report.tracking.gains)  # c1 = 14 + 1, c0 = 49 + 14
    assert (micro.c1, micro.c0) == (15.0, 63.0)
    assert np.allclose(np.sort_complex(micro.poles), [-7.5 - 2.598j, -7.5 + 2.598j], atol=1e-3)
    assert micro.damping == pytest.approx(0.945, abs=1e-3)
    macro = error_dynamics("macro", report.balancing.gains)  # c1 = 8.1, c0 = 16.8
    assert np.allclose(np.sort_complex(macro.poles), [-4.05 - 0.6305j, -4.05 + 0.6305j], atol=1e-3)
    assert micro.margins.phase_margin_deg == pytest.approx(74.9, abs=0.1)


@pytest.mark.parametrize("name", ["controllers.yaml", "report_chapter5.yaml"])
def test_the_continuous_voltage_loop_is_the_error_dynamics(configs, name):
    config, _ = configs[name]
    op = operating_point(1.0, 60 * DEG)
    loop = fl_loop(config, op, electrical="quasi_static")  # the law cancels eq. 2-4 exactly
    expected = np.concatenate(
        [
            error_dynamics("m", config.tracking.gains).poles,
            error_dynamics("M", config.balancing.gains).poles,
        ]
    )
    # (as characteristic polynomials: a double root is split by round-off to ~sqrt(eps))
    assert np.allclose(np.poly(loop.poles), np.poly(expected), rtol=1e-6)


@pytest.mark.parametrize("name", ["controllers.yaml", "report_chapter5.yaml"])
def test_the_voltage_gain_margin_is_set_by_the_cancelled_back_emf(configs, name):
    # V = M w + C q' + G feeds +C q' back: a gain k on the command leaves the damping
    # C (1 - k) + k M c1, gone at k = C / (C - M c1) (when M c1 < C)
    config, period = configs[name]
    an = analyse(config, period, 1.0, 60 * DEG, "quasi_static")
    md = VoltageModel()
    c1_macro = config.balancing.gains.closed_loop_coefficients[0]
    C, M = md.macro_damping, md.macro_inertia
    expected = 20 * math.log10(C / (C - M * c1_macro))
    for loop in an.loops[:2]:  # continuous and lockstep
        assert loop.margins["V_M"].gain_margin_db == pytest.approx(expected, abs=0.02)
    assert all(loop.stable for loop in an.loops)


def test_sampling_and_the_delay_move_the_poles(configs):
    config, period = configs["controllers.yaml"]
    cont, lock, late = analyse(config, period, 1.0, 60 * DEG, "quasi_static").loops
    # the macro pair -20, -20 becomes complex: it cancels a 179 1/s back-EMF damping with a
    # velocity that is held half a period and filtered (2 ms)
    assert np.allclose(
        np.sort_complex(lock.poles[:2]), [-15.34 - 8.46j, -15.34 + 8.46j], atol=0.02
    )
    assert np.allclose(
        np.sort_complex(late.poles[:2]), [-13.68 - 9.41j, -13.68 + 9.41j], atol=0.02
    )
    assert lock.margins["V_m"].phase_margin_deg == pytest.approx(73.9, abs=0.2)
    assert late.margins["V_m"].phase_margin_deg == pytest.approx(69.0, abs=0.2)
    assert late.margins["V_m"].gain_margin_db == pytest.approx(21.2, abs=0.2)
    assert math.isinf(lock.margins["V_m"].gain_margin_db)
    assert cont.margins["V_m"].phase_margin_deg > lock.margins["V_m"].phase_margin_deg


def test_a_payload_mismatch_moves_the_micro_pair_as_predicted(configs):
    config, period = configs["report_chapter5.yaml"]
    cases = {(c.mass, c.m_hat): c for c in mismatch_cases(config, period, 60 * DEG)}
    for c in cases.values():
        assert np.allclose(c.loop_pair, c.predicted_pair, atol=1e-3)
        assert c.real_time.stable
    # the report's chapter-5 case frozen: 2 kg believed 0.35 kg leaves the link 45 deg off
    assert cases[(2.0, 0.35)].error_deg == pytest.approx(45.2, abs=0.1)
    assert cases[(1.0, 1.0)].error_deg == pytest.approx(0.0, abs=1e-9)
    assert cases[(0.35, 2.0)].error_deg < 0 < cases[(2.0, 1.0)].error_deg
    default, period = configs["controllers.yaml"]
    stiff = {(c.mass, c.m_hat): c for c in mismatch_cases(default, period, 60 * DEG)}
    assert stiff[(2.0, 0.35)].error_deg == pytest.approx(1.03, abs=0.01)
