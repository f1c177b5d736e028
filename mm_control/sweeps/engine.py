"""Running a sweep: validate every case, run those not yet in OUT on a backend, stream each
row to OUT/results.csv as it finishes, then write OUT/summary.json and the figures.

    run = run_sweep(load_sweep("config/sweeps/monte_carlo.yaml"), Path("out"),
                    make_backend("process", jobs=2), resume=False)

Every case is built before the first one runs (``cases.check_all``), so a value that cannot
run is an error before any time is spent. With ``resume`` the case ids already in OUT are
skipped (the sweep file may have grown: new grid values, more samples). Ctrl-C stops the
backend (queued cases are dropped) and keeps every row written; the summary and figures are
then made from the rows there are.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from itertools import islice
from pathlib import Path
from typing import Any

from mm_control.sweeps.backends import Backend, Lost
from mm_control.sweeps.cases import check_all
from mm_control.sweeps.progress import Progress
from mm_control.sweeps.results import CSV_NAME, RowWriter, finished_ids, header, write_summary
from mm_control.sweeps.sweep_file import SweepSpec, iter_cases
from mm_control.sweeps.worker import CaseTask, failed_row, run_case

SWEEP_COPY = "sweep.yaml"  # the sweep file as run, next to its results


@dataclass(frozen=True)
class SweepRun:
    """What one ``run_sweep`` call did."""

    out_dir: Path
    cases: int  # in the sweep
    skipped: int  # already in OUT (resume)
    ran: int  # rows written by this call
    failed: int  # of those: failed or diverged
    interrupted: bool
    wall_s: float
    sim_s: float  # plant time simulated by this call
    workers: int
    summary: dict[str, Any]
    figures: tuple[Path, ...] = ()

    @property
    def throughput(self) -> float:
        """Simulated seconds per wall second (all workers)."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0


def run_sweep(
    sweep: SweepSpec,
    out_dir: Path,
    backend: Backend,
    resume: bool = False,
    limit: int | None = None,
    progress: bool = True,
    plots: bool = True,
) -> SweepRun:
    """Run ``sweep`` into ``out_dir`` (see the module docstring); ``limit``: at most this many
    new cases."""
    cases = check_all(sweep)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / CSV_NAME
    writer = RowWriter(csv_path, header(sweep), resume)
    done = finished_ids(csv_path) if resume else set()
    if sweep.source.resolve() != (out_dir / SWEEP_COPY).resolve():
        shutil.copyfile(sweep.source, out_dir / SWEEP_COPY)
    remaining = sum(1 for c in iter_cases(sweep) if c.case_id not in done)
    todo = remaining if limit is None else min(remaining, limit)
    tasks = islice((CaseTask(sweep, c) for c in iter_cases(sweep) if c.case_id not in done), todo)
    bar = Progress(todo, enabled=progress)
    wall0 = time.perf_counter()
    sim_s, failed, interrupted = 0.0, 0, False
    try:
        for task, result in backend.run(run_case, tasks):
            row = failed_row(task.case, result.message) if isinstance(result, Lost) else result
            writer.write(row)
            sim_s += row.get("sim_s") or 0.0
            failed += row["status"] != "ok"
            bar.update(row["status"], bool(row.get("passed")))
    except KeyboardInterrupt:
        interrupted = True
    finally:
        writer.close()
        bar.close()
    wall = time.perf_counter() - wall0
    timing = {
        "backend": backend.name,
        "workers": backend.workers,
        "cases_run": writer.written,
        "wall_s": round(wall, 3),
        "sim_s": round(sim_s, 3),
        "sim_s_per_wall_s": round(sim_s / wall, 2) if wall > 0 else None,
        "interrupted": interrupted,
    }
    summary = write_summary(sweep, out_dir, timing)
    figures: tuple[Path, ...] = ()
    if plots:
        from mm_control.sweeps.plots import make_figures

        figures = tuple(make_figures(sweep, out_dir))
    return SweepRun(
        out_dir,
        cases,
        cases - remaining,
        writer.written,
        failed,
        interrupted,
        wall,
        sim_s,
        backend.workers,
        summary,
        figures,
    )


__all__ = ["SWEEP_COPY", "SweepRun", "run_sweep"]
