"""``mm_arm score CONTROLLER_CONFIG [...] [--suite standard|quick|FILE.yaml] [-o DIR]
[--json OUT] [-j N]``

Ranks controllers on a scoring suite (``suite``): every case of every part runs with each
controller file in place of the scenario's (the ROS-free parts on the sweeps engine's process
pool, the graph parts, with faults and the supervisors, in the lockstep graph inside the same
pool's workers), each case is scored (``case_scores``) and the controllers are ranked
(``board``). Writes DIR (default results/score_<suite>_<time>): scoreboard.md / .csv / .json,
cases.csv, summary.md (README-ready) and the figures (``plots``); prints the table and the wall
time. A controller is named by its file's stem, or ``NAME=FILE``. Exit 0 when scored, 2 for
a bad suite, controller file or option (named, before anything runs).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mm_control.runs.scenario_file import ScenarioError, ScenarioSpec
from mm_control.runs.scenario_run import check_spec
from mm_control.score.board import rank, summarize, summary_text, write_board
from mm_control.score.case_scores import ScoreTask, check_spec_physics, score_case
from mm_control.score.suite import SuiteError, check_controller, for_controller, load_suite
from mm_control.sweeps.axes import SweepError
from mm_control.sweeps.backends import Lost, make_backend
from mm_control.sweeps.cases import check_all
from mm_control.sweeps.sweep_file import iter_cases
from mm_control.sweeps.worker import failed_row


@dataclass(frozen=True)
class GraphTask:
    """A graph part's scenario for one controller (run in a worker with its own rclpy)."""

    controller: str
    spec: ScenarioSpec


def run_task(task: ScoreTask | GraphTask) -> dict[str, Any]:
    """A worker's job: a ROS-free case, or a graph scenario (rclpy initialised once per
    worker process)."""
    if isinstance(task, ScoreTask):
        return score_case(task)
    import rclpy

    from mm_control.score.case_scores import score_graph_case

    if not rclpy.ok():  # (the nodes' warnings about the fault would flood the progress line)
        rclpy.init(args=["--ros-args", "--log-level", "error"])
    return score_graph_case(task.controller, task.spec)


def controllers_of(args: Sequence[str]) -> list[tuple[str, Path]]:
    """(name, file) of each CONTROLLER_CONFIG (``NAME=FILE`` or a file: its stem)."""
    out: list[tuple[str, Path]] = []
    for arg in args:
        name, _, file = arg.rpartition("=") if "=" in arg else ("", "", arg)
        path = Path(file).resolve()
        out.append((name or path.stem, path))
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise SuiteError(f"controller names repeat: {names} (give NAME=FILE)")
    return out


def plan(suite: Any, controllers: Sequence[tuple[str, Path]]) -> list[ScoreTask | GraphTask]:
    """Every task of the score, each case built first (``SuiteError`` naming a bad one);
    the graph scenarios first (the longest tasks)."""
    tasks: list[ScoreTask | GraphTask] = []
    for name, path in controllers:
        check_controller(path)
        for spec in suite.graph:
            mine = for_controller(spec, path, suite.plant)
            try:
                check_spec_physics(mine, check_spec)
            except ScenarioError as err:
                raise SuiteError(f"{name}: graph {spec.scenario.name}: {err}") from None
            tasks.append(GraphTask(name, mine))
    for name, path in controllers:
        for sweep in suite.sweeps:
            mine = for_controller(sweep, path, suite.plant)
            try:
                check_all(mine)
            except SweepError as err:
                raise SuiteError(f"{name}: {sweep.name}: {err}") from None
            tasks += [ScoreTask(name, sweep.name, mine, case) for case in iter_cases(mine)]
    return tasks


def score(
    suite_name: str,
    controller_args: Sequence[str],
    out_dir: Path,
    jobs: int | None = None,
    plots: bool = True,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the score (see the module docstring); what was written and measured."""
    wall0 = time.perf_counter()
    suite = load_suite(suite_name)
    controllers = controllers_of(controller_args)
    tasks = plan(suite, controllers)
    backend = make_backend("process", jobs=jobs)
    rows: list[dict[str, Any]] = []
    for task, result in backend.run(run_task, tasks):
        if isinstance(result, Lost):
            case = task.case if isinstance(task, ScoreTask) else None
            result = failed_row(case, result.message) if case else {"status": "failed"}
            result.update({"controller": task.controller})
        rows.append(result)
        if progress:
            sys.stderr.write(f"\r  scored {len(rows)} / {len(tasks)} cases")
            sys.stderr.flush()
    if progress:
        sys.stderr.write("\n")
    scores = rank(
        [
            summarize(name, str(path), [r for r in rows if r.get("controller") == name])
            for name, path in controllers
        ]
    )
    figures = []
    if plots:
        from mm_control.score.plots import make_figures

        figures = make_figures(out_dir, scores, rows)
    wall = time.perf_counter() - wall0
    timing = {
        "wall_s": round(wall, 2),
        "workers": backend.workers,
        "cases": len(tasks),
        "sim_s": round(sum(r.get("sim_s") or 0.0 for r in rows), 2),
    }
    paths = write_board(out_dir, scores, rows, suite.label, timing)
    parts = [p.name.removeprefix("score_") for p in (*suite.sweeps,)]
    parts += [g.scenario.name.removeprefix("score_") for g in suite.graph]
    (out_dir / "summary.md").write_text(summary_text(scores, suite.label, wall, parts))
    return {"scores": scores, "rows": rows, "paths": paths, "figures": figures, "timing": timing}


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="mm_arm score",
        description="Rank controller configs on a fixed, versioned suite: a table (markdown, "
        "CSV, JSON), figures and a summary.",
    )
    ap.add_argument(
        "controllers", nargs="+", metavar="CONTROLLER_CONFIG", help="FILE or NAME=FILE"
    )
    ap.add_argument("--suite", default="standard", help="standard, quick or a suite FILE.yaml")
    ap.add_argument("-o", "--output", help="results directory (default results/score_SUITE_TIME)")
    ap.add_argument("--json", metavar="OUT", help="also write the scoreboard JSON to OUT")
    ap.add_argument("-j", "--jobs", type=int, help="workers (default: all cores)")
    ap.add_argument("--no-plots", action="store_true", help="no figures")
    ap.add_argument("--quiet", action="store_true", help="no progress line")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    stamp = time.strftime("%Y%m%d_%H%M%S")
    suite_tag = Path(args.suite).stem
    out_dir = Path(args.output) if args.output else Path("results") / f"score_{suite_tag}_{stamp}"
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    try:
        done = score(
            args.suite, args.controllers, out_dir, args.jobs, not args.no_plots, not args.quiet
        )
    except (SuiteError, SweepError) as err:
        print(f"mm_arm score: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mm_arm score: interrupted", file=sys.stderr)
        return 130
    print((out_dir / "summary.md").read_text())
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(done["paths"]["json"].read_text())
    t = done["timing"]
    print(
        f"scored {len(done['scores'])} controller(s), {t['cases']} cases ({t['sim_s']:.0f} s of "
        f"plant time) in {t['wall_s']:.1f} s on {t['workers']} worker(s); written to {out_dir}"
    )
    return 0


__all__ = ["GraphTask", "controllers_of", "main", "plan", "run_task", "score"]
