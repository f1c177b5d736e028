"""The controllers the report asks for, as plug-in laws: the observer-based controller (no
velocity sensor: the back-EMF velocity is never read) and passivity-based adaptive tracking
(Slotine-Li, the payload adapted). Each runs the same in the ROS-free loop of the sweeps and
in the lockstep graph's real nodes, and meets the report's 0.5 deg on the chapter-5 move."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import one_case_both_ways, write_sweep

from mm_control.runs.scenario_file import load_scenario
from mm_control.runs.scenario_run import run_spec

ROOT = Path(__file__).resolve().parents[1]
OBSERVER = ROOT / "config" / "controllers_observer.yaml"
SLOTINE_LI = ROOT / "config" / "controllers_slotine_li.yaml"
CHAPTER5 = ROOT / "config" / "scenarios" / "report_chapter5.yaml"


def chapter5(config: Path, **plant: float):
    spec = load_scenario(CHAPTER5)
    return dataclasses.replace(
        spec,
        controller_config=config,
        plant_overrides={**spec.plant_overrides, **plant},
        scenario=dataclasses.replace(spec.scenario, duration=4.0),
    )


@pytest.mark.parametrize("config", [OBSERVER, SLOTINE_LI], ids=["observer", "slotine_li"])
def test_the_chapter5_move_within_half_a_degree_and_the_payload_learnt(config):
    result = run_spec(chapter5(config))
    assert np.max(np.abs(np.degrees(result.error))) < 0.5
    assert abs(result.m_hat[-1] - 2.0) < 0.05 * 2.0  # 2 kg, unknown at the start (0.35 kg)
    assert result.limit_violations() == []  # (table 5-3; peak torque: 4 x the rating)


def test_the_observer_controller_never_reads_the_back_emf_velocity():
    # 100 times the back-EMF noise: the default law would feel it; behind the observer the
    # link moves exactly as without noise (the encoders' counts are all it measures)
    quiet = run_spec(chapter5(OBSERVER, back_emf_noise_std=0.0))
    loud = run_spec(chapter5(OBSERVER, back_emf_noise_std=2.0))
    assert np.array_equal(quiet.phi, loud.phi) and np.array_equal(quiet.voltages, loud.voltages)
    default_loud = run_spec(chapter5(ROOT / "config" / "controllers.yaml", back_emf_noise_std=2.0))
    assert not np.array_equal(
        default_loud.phi,
        run_spec(chapter5(ROOT / "config" / "controllers.yaml", back_emf_noise_std=0.0)).phi,
    )


pytest.importorskip("rclpy")


@pytest.mark.usefixtures("ros")
@pytest.mark.parametrize("config", [OBSERVER, SLOTINE_LI], ids=["observer", "slotine_li"])
def test_the_lockstep_graph_runs_it_as_the_sweep_loop_does(config, tmp_path, namespace):

    base = CHAPTER5.read_text().replace("duration: 6.0", "duration: 1.0")
    base = base.replace("controller_config: report_chapter5.yaml", f"controller_config: {config}")
    sweep = write_sweep(tmp_path, "grid:\n  seed: [2]\n", base=base)
    free, graph, i, j = one_case_both_ways(sweep, namespace)
    assert len(i) >= len(free.t) - 1
    for name in ("phi", "phi_d", "a", "m_hat", "voltages"):
        assert np.max(np.abs(getattr(free, name)[i] - getattr(graph, name)[j])) <= 1e-9, name
