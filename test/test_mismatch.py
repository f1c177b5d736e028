"""The default controller on an arm that is not its model (``config/scenarios/mismatch.yaml``):
the plant's spring -10 %, link +5 %, micro resistance +20 %, Coulomb friction 0.5 / 3 mN m at
the micro / macro shafts; the controllers on the nominal (report) model.

Spec: 1.5 s moves of any payload 0.35..2 kg within 0.25 deg, and the nut ends within 2 mm of
the true static balance point m g l_true / (k_true r). The estimate is then of the effective
payload m (l/l_nom)(k_nom/k) (2.33 kg for 2 kg), which the report's 0.35..2 kg bounds would
clip: that is why the default's bounds are 0.1..3 kg (shown below with the report's bounds).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mm_control.analysis import analyze
from mm_control.analysis.run_signals import reported_physics
from mm_control.bags.reader import load_run, run_from_result
from mm_control.runs.scenario_file import load_scenario
from mm_control.runs.scenario_run import check_spec, run_spec

CONFIG = Path(__file__).resolve().parents[1] / "config"
MISMATCH = CONFIG / "scenarios" / "mismatch.yaml"
DEG = math.pi / 180.0
TRACKING_SPEC_DEG = 0.25
NUT_SPEC_MM = 2.0


def scenario_text(payload: float, start_deg: float, goal_deg: float, bounds: str = "") -> str:
    """The mismatch set on the chapter-5 start (estimate and nut at 0.35 kg), one 1.5 s move
    and a 2.5 s hold."""
    physics = {k: v for k, v in load_scenario(MISMATCH).plant_overrides.items() if "." in k}
    assert len(physics) == 5
    lines = "\n".join(f"    {k}: {v!r}" for k, v in physics.items())
    controller = f"controller: {{{bounds}}}\n" if bounds else ""
    return (
        f"name: mismatch_case\nduration: 4.0\nseed: 0\ncontroller_config: controllers.yaml\n"
        f"{controller}plant:\n  payload_mass: {payload}\n  initial_link_angle_deg: {start_deg}\n"
        f"  initial_nut_position: 0.032206572769953055\n  physics:\n{lines}\n"
        f"events:\n  - {{t: 0.0, goal_deg: {goal_deg}, duration: 1.5}}\n"
    )


def run_case(tmp_path: Path, text: str):
    path = tmp_path / "case.yaml"
    path.write_text(text)
    # (controllers.yaml next to the scenario, as the shipped ones find it)
    (tmp_path / "controllers.yaml").write_text((CONFIG / "controllers.yaml").read_text())
    spec = load_scenario(path)
    physics = check_spec(spec)
    result = run_spec(spec)
    return result, physics, analyze(run_from_result(result, physics=physics))


def test_the_shipped_mismatch_scenario_meets_the_spec_against_the_true_balance_point():
    spec = load_scenario(MISMATCH)
    physics = check_spec(spec)
    assert physics.link.spring_stiffness == pytest.approx(568.0 * 0.9)
    assert physics.micro.coulomb_friction == 0.0005 and physics.macro.coulomb_friction == 0.003
    result = run_spec(spec)
    report = analyze(run_from_result(result, physics=physics))
    assert len(report.moves) == 3
    for move in report.moves:
        assert move.max_abs_error_deg <= TRACKING_SPEC_DEG, move
    for interval in report.payload:
        m_eff = interval.true_mass * (0.42 / 0.4) * (568.0 / 511.2)
        assert interval.estimate_at_end == pytest.approx(m_eff, rel=0.03)
        assert abs(interval.nut_minus_true_balance_end_mm) <= NUT_SPEC_MM, interval
    # against the nominal model's balance point the nut would look 30 mm off: the analysis
    # used the plant's true physics
    nominal = analyze(run_from_result(result))
    assert abs(nominal.payload[0].nut_minus_true_balance_end_mm) > 25.0


@pytest.mark.parametrize("payload", (0.35, 1.2, 2.0))
@pytest.mark.parametrize(("start", "goal"), ((60, 120), (90, 30), (150, 100)))
def test_moves_of_any_payload_hold_the_spec_on_the_mismatched_arm(
    tmp_path: Path, payload: float, start: float, goal: float
):
    result, physics, report = run_case(tmp_path, scenario_text(payload, start, goal))
    (move,) = report.moves
    assert move.max_abs_error_deg <= TRACKING_SPEC_DEG
    a_true = physics.link.balance_point(payload)
    assert abs(result.a[-1] - a_true) * 1e3 <= NUT_SPEC_MM
    assert abs(report.payload[0].nut_minus_true_balance_end_mm) <= NUT_SPEC_MM


def test_with_the_reports_estimate_bounds_the_nut_stops_short_of_the_true_balance_point(
    tmp_path: Path,
):
    """2 kg on the mismatched arm is an effective 2.33 kg: clipped at 2 kg, the nut target is
    the nominal 2 kg balance point, 30 mm short of the true one."""
    bounds = "estimator.mass_min: 0.35, estimator.mass_max: 2.0"
    result, _, report = run_case(tmp_path, scenario_text(2.0, 60, 90, bounds))
    assert result.m_hat[-1] == pytest.approx(2.0, abs=1e-9)
    assert report.payload[0].nut_minus_true_balance_end_mm < -25.0
    _, _, widened = run_case(tmp_path, scenario_text(2.0, 60, 90))
    assert abs(widened.payload[0].nut_minus_true_balance_end_mm) <= NUT_SPEC_MM


def test_mm_arm_run_records_the_plants_physics_and_the_report_uses_them(tmp_path: Path):
    """Through the ROS graph and a bag: the plant node reports its physics on
    plant/diagnostics, the analysis of the bag measures the nut against the true arm."""
    pytest.importorskip("rclpy")
    text = scenario_text(2.0, 60, 90)
    (tmp_path / "case.yaml").write_text(text)
    (tmp_path / "controllers.yaml").write_text((CONFIG / "controllers.yaml").read_text())
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "mm_control.cli",
            "run",
            str(tmp_path / "case.yaml"),
            "-o",
            str(tmp_path / "out"),
            "--no-plots",
        ],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr[-2000:]
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    (interval,) = report["payload"]
    assert abs(interval["nut_minus_true_balance_end_mm"]) <= NUT_SPEC_MM
    assert report["moves"][0]["max_abs_error_deg"] <= TRACKING_SPEC_DEG
    physics = reported_physics(load_run(tmp_path / "out" / "bag"))
    assert physics == check_spec(load_scenario(tmp_path / "case.yaml"))  # exact, every field
    assert physics.link.link_length == 0.42 and physics.micro.resistance == 25.2
