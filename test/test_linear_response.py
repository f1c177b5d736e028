"""Small steps: the linear models against the emulator's own nonlinear simulation
(``mm_control.runs.closed_loop``), section 3-2's PD (figure 3-4) and the shipped FL law.

Stated tolerances (max |phi_linear - phi_emulator| over the response, relative to the step):
1 % for section 3-2's PD with a 1 deg step, 0.5 % for the FL law with a 0.5 deg step. The
emulator runs noise-free with its 512-count encoders, amplifiers and inductive electrics.
"""

from __future__ import annotations

import math

import pytest

from mm_control.design.response_check import (
    EMULATOR,
    FULL_LINEAR,
    SIMPLIFIED_LINEAR,
    SIMPLIFIED_NONLINEAR,
    figure_3_4_comparison,
    fl_step_comparison,
)
from mm_control.laws.controller_config import default_config, report_chapter5_config

PD_TOLERANCE = 0.01  # of the step
FL_TOLERANCE = 0.005


@pytest.mark.parametrize("electrical", ["inductive", "quasi_static"])
def test_section_3_2_small_step_linear_full_model_matches_the_emulator(electrical):
    comp = figure_3_4_comparison(step=math.radians(1.0), duration=3.0, electrical=electrical)
    assert comp.relative_difference(FULL_LINEAR, EMULATOR) < PD_TOLERANCE
    assert comp.curves[EMULATOR][-1] == pytest.approx(math.radians(61.0), abs=math.radians(0.01))


def test_the_simplified_design_model_is_off_by_about_a_tenth_of_the_step():
    # eq. 3-1 neglects the micro rotor seen through the gear (J_m k_g^2 = 0.069 kg m^2, 43 %
    # of m l^2 at 1 kg) and its friction (B_m k_g^2 = 0.98 N m s/rad): the emulator is slower
    comp = figure_3_4_comparison(step=math.radians(1.0), duration=3.0)
    off = comp.relative_difference(SIMPLIFIED_LINEAR, EMULATOR)
    assert 0.05 < off < 0.2
    # while eq. 3-1 itself is nearly linear for such a step (the report's figure 3-4 point)
    assert comp.relative_difference(SIMPLIFIED_LINEAR, SIMPLIFIED_NONLINEAR) < 0.002


@pytest.mark.parametrize("config", [default_config(), report_chapter5_config()])
def test_fl_small_step_linear_loop_matches_the_emulator(config):
    comp = fl_step_comparison(config, step=math.radians(0.5), duration=1.5)
    assert comp.relative_difference(FULL_LINEAR, EMULATOR) < FL_TOLERANCE
