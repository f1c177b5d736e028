"""Plug-in control laws named by import path: refused with one error naming the fault before
anything runs, and the example (examples/pd_gravity.py) loaded by path in each place a law
runs: the ROS-free closed loop, a sweep (process pool), the controller nodes and the lockstep
graph (``mm_arm run``). The physics: a PD with gravity compensation for m_nom holds a heavier
payload with the static droop the PD gain predicts."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import one_case_both_ways, write_sweep

from mm_control.laws.controller_config import controller_config_from_values
from mm_control.laws.plugins import PluginLaw
from mm_control.runs.scenario_file import ScenarioError, load_scenario
from mm_control.runs.scenario_run import run_spec
from mm_msgs_py.validation import ParameterError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE_CONFIG = ROOT / "examples" / "pd_gravity.yaml"
PD = "examples.pd_gravity:PdGravityTracking"
SCENARIO = f"""\
name: plugin_move
duration: 3.0
seed: 3
controller_config: {EXAMPLE_CONFIG}
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {{t: 0.0, goal_deg: 90, duration: 1.0}}
"""


def droop_deg(kp: float, m: float, m_nom: float, phi_deg: float) -> float:
    """phi - phi_d at rest: K_p e = R_m/(k_i k_g) (m - m_nom) g l sin(phi) (table 5-1)."""
    volts = 21.0 / (0.0212 * 410.0) * (m - m_nom) * 9.8 * 0.4 * math.sin(math.radians(phi_deg))
    return math.degrees(volts / kp)


@pytest.mark.parametrize(
    ("values", "fragment"),
    [
        ({"law": "examples/pd_gravity.py"}, "not one of"),
        ({"law": "examples.pd_gravity.PdGravityTracking:"}, "not an import path"),
        ({"law": "no_such_package.laws:Law"}, "cannot import 'no_such_package.laws'"),
        ({"law": "examples.pd_gravity:PdGravity"}, "has no class 'PdGravity'"),
        ({"law": "mm_control.laws.tracking:TrackingController"}, "no Parameters, axes, reset"),
        ({"law": PD, "law_parameters.kp": -1.0}, "PdGravityParameters.kp = -1.0"),
        ({"law": PD, "law_parameters.kq": 1.0}, "law_parameters.kq: no such parameter"),
        ({"law_parameters.kp": 1.0}, "shipped law 'feedback_linearization'"),
        ({"law": PD, "scheme": "tracking_tracking"}, "balancing_tracking scheme"),
    ],
)
def test_a_bad_plugin_law_is_one_error_naming_it(values, fragment):
    with pytest.raises(ParameterError, match=re.escape(fragment)):
        controller_config_from_values(values)


def test_a_scenario_with_a_bad_plugin_parameter_is_refused_before_it_runs(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(SCENARIO + "controller: {law_parameters.payload_mass: 9.0}\n")
    with pytest.raises(ScenarioError, match=r"payload_mass = 9\.0 kg is outside"):
        load_scenario(bad)


def test_the_example_holds_a_heavier_payload_with_the_droop_its_gain_predicts(tmp_path):
    path = tmp_path / "move.yaml"
    path.write_text(SCENARIO)
    spec = load_scenario(path)
    result = run_spec(spec)
    config = controller_config_from_values({"law": PD, "law_parameters.kp": 300.0})
    assert config.law_parameters.kp == 300.0 and config.law_parameters.payload_mass == 1.0
    end = np.degrees(result.error[result.t > 2.5])
    expected = droop_deg(300.0, 2.0, 1.0, 90.0)  # 1.81 deg
    assert abs(np.mean(end) - expected) < 0.05 * expected, (np.mean(end), expected)
    # the balancing axis (shipped law) took the nut to m_nom's balance point, 1 g l / (k r)
    assert abs(result.a[-1] - 1.0 * 9.8 * 0.4 / (568 * 0.075)) < 1e-3
    assert np.all(result.m_hat == 1.0)


def test_the_example_runs_in_a_sweep_on_the_process_pool(tmp_path):
    from mm_control.sweeps.backends import make_backend
    from mm_control.sweeps.engine import run_sweep
    from mm_control.sweeps.sweep_file import load_sweep

    sweep = load_sweep(
        write_sweep(
            tmp_path, "grid:\n  payload: [1.0, 2.0]\n", base=SCENARIO.replace("3.0", "2.5")
        )
    )
    run = run_sweep(sweep, tmp_path / "out", make_backend("process", jobs=1), progress=False)
    assert run.ran == 2 and run.failed == 0
    import csv

    rows = list(csv.DictReader((tmp_path / "out" / "results.csv").open()))
    errors = {float(r["payload"]): float(r["move1_end_error_deg"]) for r in rows}
    # at the move's end the extra kilogram adds the PD's static droop (1.81 deg) to the lag
    # (0.16 deg at 1 kg; a little more with the heavier link's inertia)
    droop = droop_deg(300.0, 2.0, 1.0, 90.0)
    assert abs(errors[1.0]) < 0.25
    assert abs(errors[2.0] - errors[1.0] - droop) < 0.12 * droop


rclpy = pytest.importorskip("rclpy")


@pytest.mark.usefixtures("ros")
def test_the_nodes_load_the_law_by_path_and_refuse_a_bad_one(namespace):
    from rclpy.parameter import Parameter

    from mm_control.nodes.balancing_node import BalancingNode
    from mm_control.nodes.tracking_node import TrackingNode

    overrides = [Parameter("law", value=PD), Parameter("law_parameters.kd", value=20.0)]
    tracking = TrackingNode(namespace=namespace, parameter_overrides=overrides)
    balancing = BalancingNode(namespace=namespace, parameter_overrides=overrides)
    try:
        assert isinstance(tracking.law, PluginLaw) and tracking.law.path == PD
        assert tracking.get_parameter("law_parameters.kd").value == 20.0
        assert tracking.get_parameter("law_parameters.kp").value == 300.0  # the default
        assert tracking.config.law_parameters.kd == 20.0
        assert not isinstance(balancing.law, PluginLaw)  # the example drives tracking only
    finally:
        tracking.destroy_node()
        balancing.destroy_node()
    for bad, fragment in (
        ("examples.pd_gravity:Missing", "has no class 'Missing'"),
        ("mm_control.laws.tracking:TrackingController", "lacks the control-law protocol"),
    ):
        with pytest.raises(ParameterError, match=fragment):
            TrackingNode(namespace=namespace, parameter_overrides=[Parameter("law", value=bad)])


@pytest.mark.usefixtures("ros")
def test_the_lockstep_graph_runs_the_law_as_the_rosfree_loop_does(tmp_path, namespace):

    sweep = write_sweep(tmp_path, "grid:\n  seed: [4]\n", base=SCENARIO.replace("3.0", "1.2"))
    free, graph, i, j = one_case_both_ways(sweep, namespace)
    assert len(i) >= len(free.t) - 1
    for name in ("phi", "phi_d", "a", "m_hat", "voltages"):
        assert np.max(np.abs(getattr(free, name)[i] - getattr(graph, name)[j])) <= 1e-9, name
    assert np.max(np.abs(np.degrees(free.error))) < 5.0  # and the law really tracked
