"""Design to config: pole placement of the FL servo loops (the default's gains are a placement:
T_s = 80 ms, zeta = 1 for the micro loop), the sensitivity peaks of a loop whose M_s and M_t
are known, and the exported config run by the nodes and scored as it is."""

from __future__ import annotations

import math
from pathlib import Path

import control as ct
import pytest

from mm_control.design.feedback_linearization_loop import load_controller_config
from mm_control.design.fl_design import (
    AxisSpec,
    design,
    export_config,
    place,
    sensitivity_peaks,
)
from mm_control.laws.controller_config import default_config
from mm_msgs_py.validation import ParameterError

ROOT = Path(__file__).resolve().parents[1]


def test_placement_gives_the_gains_of_the_asked_poles():
    g = place(AxisSpec(0.08, 1.0))  # w_n = 4 / (1 x 0.08) = 50 rad/s: the default micro loop
    assert (g.kp, g.kd, g.lam) == (2500.0, 100.0, 0.0)
    assert (g.kp, g.kd) == (default_config().tracking.gains.kp, default_config().tracking.gains.kd)
    g = place(AxisSpec(0.5, 0.7))
    wn = 4.0 / 0.35
    assert math.isclose(g.kp, wn**2) and math.isclose(g.kd, 1.4 * wn)
    with pytest.raises(ParameterError, match=r"settling time 0\.0 s"):
        AxisSpec(0.0, 1.0)
    with pytest.raises(ParameterError, match=r"damping 9\.0"):
        AxisSpec(0.1, 9.0)


def test_sensitivity_peaks_of_a_first_order_loop():
    # L = 2/(s+1): S = (s+1)/(s+3) peaks at 1 (high frequency), T = 2/(s+3) at 2/3 (DC)
    ms, mt = sensitivity_peaks(ct.tf([2.0], [1.0, 1.0]))
    assert abs(ms - 1.0) < 1e-3 and abs(mt - 2.0 / 3.0) < 1e-6


def test_a_faster_macro_loop_has_more_gain_margin_and_its_config_runs(tmp_path, capsys):
    phi = math.radians(60.0)
    _, _, shipped = design(default_config(), 0.001, 1.0, phi, None, None)
    config, _, faster = design(default_config(), 0.001, 1.0, phi, None, AxisSpec(0.1, 1.0))
    rt_shipped, rt_faster = shipped["loops"][2], faster["loops"][2]
    assert rt_shipped["kind"] == rt_faster["kind"] == "real time"
    # the shipped macro loop's 2.2 dB (its K_d c1 = 40 over-cancels the back-EMF damping
    # at a small loop gain increase) against 5 dB at w_n = 40 rad/s; M_s halves
    assert 2.0 < rt_shipped["V_M"]["gain_margin_db"] < 2.4
    assert rt_faster["V_M"]["gain_margin_db"] > 4.5 and rt_faster["V_M"]["Ms"] < 2.5
    assert rt_shipped["V_M"]["Ms"] > 4.0
    path = export_config(config, 0.001, tmp_path / "designed.yaml", "a test design")
    loaded, period = load_controller_config(path)
    assert loaded == config and period == 0.001
    assert (loaded.balancing.gains.kp, loaded.balancing.gains.kd) == (1600.0, 80.0)
    from mm_control.score.command import score

    done = score("quick", [str(path)], tmp_path / "score", jobs=1, plots=False, progress=False)
    assert done["scores"][0].metrics["failed"] == 0


def test_the_nodes_run_an_exported_design(tmp_path, ros):
    from mm_control.nodes.balancing_node import BalancingNode
    from mm_control.nodes.tracking_node import TrackingNode

    config, _, _ = design(
        default_config(), 0.001, 1.0, math.radians(60.0), AxisSpec(0.1, 0.9), AxisSpec(0.1, 1.0)
    )
    path = export_config(config, 0.001, tmp_path / "designed.yaml")
    for node_class in (TrackingNode, BalancingNode):
        node = node_class(cli_args=["--ros-args", "--params-file", str(path)])
        try:
            assert node.config == config
        finally:
            node.destroy_node()


def test_a_bad_design_is_refused_before_any_analysis(capsys):
    from mm_control.design.command import main

    assert main(["--design-macro", "-1", "1"]) == 2
    assert "settling time -1.0 s" in capsys.readouterr().err
