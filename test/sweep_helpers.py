"""Helpers for the sweep tests: a short base scenario and sweep files written to tmp_path."""

from __future__ import annotations

import textwrap
from pathlib import Path

# 1.2 s: a 0.5 s move from 60 to 80 deg with the payload unknown (the chapter-5 start)
BASE_SCENARIO = """\
name: short_move
duration: 1.2
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 1.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 80, duration: 0.5}
"""


def write_sweep(tmp_path: Path, body: str, base: str = BASE_SCENARIO) -> Path:
    """A sweep file (``scenario: base.yaml`` is prepended) next to the base scenario."""
    (tmp_path / "base.yaml").write_text(base)
    path = tmp_path / "sweep.yaml"
    path.write_text("scenario: base.yaml\n" + textwrap.dedent(body))
    return path


def one_case_both_ways(sweep_path: Path, namespace: str):
    """The sweep's one case run ROS-free and in the lockstep graph: (ROS-free result, graph
    result, indices of their common sample times in each)."""
    import numpy as np

    from mm_control.runs.graph import run_graph
    from mm_control.runs.scenario_run import run_spec
    from mm_control.sweeps.cases import build_case
    from mm_control.sweeps.sweep_file import iter_cases, load_sweep

    sweep = load_sweep(sweep_path)
    (case,) = iter_cases(sweep)
    spec = build_case(sweep, case).spec
    free = run_spec(spec)
    graph = run_graph(
        spec.scenario,
        params_file=str(spec.controller_config),
        seed=spec.seed,
        namespace=namespace,
        plant_overrides=spec.plant_overrides,
        controller_overrides=spec.controller_overrides,
    )
    ns_free = np.round(free.t * 1e9).astype(np.int64)
    ns_graph = np.round(graph.t * 1e9).astype(np.int64)
    _, i, j = np.intersect1d(ns_free, ns_graph, return_indices=True)
    return free, graph, i, j
