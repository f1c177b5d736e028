"""The Ray backend on a local Ray instance with 2 CPUs: the same rows as the process pool.

Skipped only where Ray cannot be imported (it is the optional extra ``mm_arm[ray]``; the test
set-up, scripts/setup_env.sh, installs it)."""

from __future__ import annotations

import csv

import pytest
from sweep_helpers import write_sweep

from mm_control.sweeps.backends import InlineBackend, RayBackend
from mm_control.sweeps.engine import run_sweep
from mm_control.sweeps.results import CSV_NAME
from mm_control.sweeps.sweep_file import load_sweep

ray = pytest.importorskip("ray")


def rows(out):
    with (out / CSV_NAME).open(newline="") as f:
        return sorted(
            ({k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)),
            key=lambda r: r["case_id"],
        )


def test_ray_tasks_on_a_local_two_cpu_instance_give_the_rows(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, "grid: {payload: [0.5, 2.0], seed: [0, 1]}\n"))
    assert not ray.is_initialized()
    run = run_sweep(sweep, tmp_path / "ray", RayBackend(jobs=2), progress=False, plots=False)
    assert not ray.is_initialized()  # (the backend shut down the instance it started)
    assert run.workers == 2 and run.ran == 4 and run.failed == 0
    inline = run_sweep(sweep, tmp_path / "inline", InlineBackend(), progress=False, plots=False)
    assert inline.ran == 4
    assert rows(tmp_path / "ray") == rows(tmp_path / "inline")
