"""A sweep case is the system ``mm_arm run`` runs: the same case run ROS-free (what the sweep
workers do) and in the in-process lockstep graph (real nodes and topics) gives the same
samples. Same seed, sensor noise on: the noise streams are the same too, so the tolerance is
that of the arithmetic (the plans cross the trajectory topic as ns-quantized knots)."""

from __future__ import annotations

import numpy as np
import pytest
from sweep_helpers import one_case_both_ways, write_sweep

rclpy = pytest.importorskip("rclpy")


pytestmark = pytest.mark.usefixtures("ros")

# two moves and a place between them, mismatched physics and model, another controller file
BASE = """\
name: equivalence
duration: 1.5
seed: 5
controller_config: controllers.yaml
plant:
  payload_mass: 1.2
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 80, duration: 0.6}
  - {t: 0.7, payload: 0.8}
  - {t: 0.9, goal_deg: 70, duration: 0.5}
"""
SWEEP = """\
grid:
  plant.link.spring_stiffness: {relative: [0.95]}
  plant.micro.resistance: {relative: [1.05]}
  model.link.link_length: {relative: [1.02]}
  controller_config: [report_chapter5.yaml]
  initial_estimate: [0.5]
"""


def test_one_case_run_rosfree_and_in_the_lockstep_graph_gives_the_same_samples(
    tmp_path, namespace
):
    free, graph, i, j = one_case_both_ways(write_sweep(tmp_path, SWEEP, base=BASE), namespace)
    assert len(i) >= len(free.t) - 1  # (the graph's run ends one sample early)
    for name in ("phi", "phi_d", "a", "m_hat", "voltages", "currents", "speeds", "nut_speed"):
        a, b = getattr(free, name)[i], getattr(graph, name)[j]
        assert np.max(np.abs(a - b)) <= 1e-9, name
    # the true payload: the graph books the place at its sample, the loop one sample later
    changed = np.flatnonzero(free.m_true[i] != graph.m_true[j])
    assert len(changed) <= 1 and all(abs(free.t[i][k] - 0.7) < 2e-3 for k in changed)
    # and it really was a run with two moves, a place and a working controller
    assert len(free.plans) == 3 and free.m_true[-1] == 0.8
    assert np.max(np.abs(np.degrees(free.error))) < 5.0
