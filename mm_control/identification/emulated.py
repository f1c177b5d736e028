"""Emulated recordings: a scenario run on an arm whose physics differ from the report's,
written as the graph's bag (``mm_control.bags.synth``), to try an experiment and the fit on
known truth before the real arm (tests, bench/bench_identify.py).

    emulate(scenario, path, physics, duration=None, namespace="/joint4", seed=None)

The plant gets ``physics`` (dotted names); the controllers keep their own model (the report's
unless the scenario says otherwise), as on a real arm whose physics nobody knows yet.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from mm_control.bags.synth import RunBagWriter
from mm_control.runs.scenario_file import load_scenario
from mm_control.runs.scenario_run import run_spec


def emulate(
    scenario: str | Path,
    path: str | Path,
    physics: dict[str, float],
    duration: float | None = None,
    namespace: str = "/joint4",
    seed: int | None = None,
) -> Path:
    """Run scenario file ``scenario`` on an arm with ``physics`` and write its bag at
    ``path`` (must not exist); ``duration`` cuts it short (later events dropped)."""
    spec = load_scenario(scenario)
    overrides = {**spec.plant_overrides, **physics}
    sc = spec.scenario
    if duration is not None:
        sc = dataclasses.replace(
            sc,
            duration=duration,
            goals=tuple(g for g in sc.goals if g[0] < duration),
            payload_changes=tuple(c for c in sc.payload_changes if c[0] < duration),
        )
    spec = dataclasses.replace(
        spec, plant_overrides=overrides, scenario=sc, seed=spec.seed if seed is None else seed
    )
    writer = RunBagWriter(path, namespace)
    try:
        run_spec(spec, observer=writer)
    finally:
        writer.close()
    return Path(path)


__all__ = ["emulate"]
