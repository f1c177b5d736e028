"""`mm_arm run SCENARIO --realtime`: the scenario's nodes as separate processes on the wall
clock, with a fault from the scenario, recorded and analysed like a lockstep run."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

pytest.importorskip("rclpy")


def run_cli(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mm_control.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def scenario_file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_a_realtime_run_with_a_fault_is_recorded_and_analysed(tmp_path: Path):
    scenario = scenario_file(
        tmp_path,
        """
            name: rt_fault
            duration: 3.0
            plant: {payload_mass: 1.0, initial_link_angle_deg: 60, initial_nut_position: balance,
                    control_period: 0.002}
            # the payload known: in real time on a busy 2-core machine the least-squares
            # estimator can run off at the start (late commands break its voltage model),
            # and this test is about the runner, not that
            controller: {estimator.kind: none, initial_mass_estimate: 1.0}
            events:
              - {t: 0.5, goal_deg: 110, duration: 1.5}
              - {t: 1.0, fault: encoder_glitch, motor: micro, counts: 150, duration: 0.05}
            """,
    )
    out = tmp_path / "run"
    proc = run_cli("run", str(scenario), "--realtime", "-o", str(out), "--no-plots")
    assert proc.returncode == 0, proc.stderr[-3000:] + (out / "plant_node.log").read_text()
    report = json.loads((out / "report.json").read_text())
    (fault,) = report["faults"]
    assert fault["kind"] == "encoder_glitch" and fault["parameters"]["counts"] == "150"
    # times count from the plant's t = 0, as in lockstep (not the wall clock's epoch)
    assert fault["start"] == pytest.approx(1.0, abs=0.0011)
    assert fault["end"] == pytest.approx(1.05, abs=0.0011)
    # the jump's first sample is implausible and not shown to the law; the next ones agree
    # with it, so the law holds the link 150 counts (0.26 deg) off for the 50 ms: about that
    assert 0.05 < fault["max_abs_error_during_deg"] < 1.0
    (move,) = report["moves"]
    assert move["to_deg"] == pytest.approx(110.0)
    assert move["start"] == pytest.approx(0.5, abs=0.05)  # the goal's time in the scenario
    assert abs(move["error_at_end_deg"]) < 1.0  # real time on a shared machine: loose


def test_a_realtime_run_whose_plant_fails_says_so(tmp_path: Path):
    scenario = scenario_file(
        tmp_path,
        """
            name: rt_bad
            duration: 1.0
            plant: {payload_mass: 1.0, control_period: 0.002, watchdog_timeout: -1.0}
            events: []
            """,
    )
    out = tmp_path / "run"
    proc = run_cli("run", str(scenario), "--realtime", "-o", str(out), "--no-plots")
    assert proc.returncode in (1, 2), proc.stdout[-2000:]
    assert "watchdog_timeout" in proc.stderr
