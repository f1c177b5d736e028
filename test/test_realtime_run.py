"""`mm_arm run SCENARIO --realtime`: the scenario's nodes as separate processes on the wall
clock, with a fault from the scenario, recorded and analysed like a lockstep run."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mm_msgs_py.node_runtime import published_counts_in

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
    (move,) = report["moves"]
    assert move["to_deg"] == pytest.approx(110.0)
    # The goal goes out at its time in the scenario: a goal the planner had not heard yet came
    # a DDS heartbeat (1-3 s) later, or never. 0.25 s: a starved driver process's own delay.
    assert 0.45 < move["start"] < 0.75
    # Nothing the plant published is lost by the recorder, whatever the load.
    timing = report["diagnostics"]["mm_plant: timing"]
    counts = report["message_counts"]
    log = (out / "plant_node.log").read_text()
    published = published_counts_in(log)
    assert published is not None, log[-2000:]
    assert published["/plant/ground_truth"] > 0
    for topic, n in published.items():
        assert counts[topic.lstrip("/")] == n, topic
    assert counts["goal"] == 1 and counts["plant/faults"] == 2
    # A loaded 2-core machine can starve the controllers: then the plant's watchdog and the
    # supervisors must have acted (and said so). Only a run they did not act in is held to
    # the tracking figures; rates and latencies are the benchmark's.
    late = int(timing["late_micro_commands"]) + int(timing["late_macro_commands"])
    starved = int(timing["watchdog_trips"]) > 0 or report["safety"]
    if starved:
        assert late > 0
    elif late:
        # commands came late (a starved process) without a watchdog or supervisor act: the
        # link stayed within the supervisor's 5 deg (seen once under a CPU hog: 1.26 deg
        # during the glitch, with late commands)
        assert 0.05 < fault["max_abs_error_during_deg"] < 5.0
    else:
        # the jump's first sample is implausible and not shown to the law; the next ones agree
        # with it, so the law holds the link 150 counts (0.26 deg) off for the 50 ms
        assert 0.05 < fault["max_abs_error_during_deg"] < 1.0
        assert abs(move["error_at_end_deg"]) < 1.0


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
