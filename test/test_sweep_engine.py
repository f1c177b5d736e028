"""The sweep engine: rows streamed to CSV, the JSON summary, failed and diverged cases, resume,
Ctrl-C, the process pool (and a worker that dies), the figures and the command line."""

from __future__ import annotations

import csv
import json
import os
import sys

import pytest
from sweep_helpers import write_sweep

from mm_control import cli
from mm_control.sweeps import worker
from mm_control.sweeps.axes import SweepError
from mm_control.sweeps.backends import InlineBackend, Lost, ProcessBackend, make_backend
from mm_control.sweeps.engine import run_sweep
from mm_control.sweeps.results import CSV_NAME, SUMMARY_NAME
from mm_control.sweeps.rows import columns
from mm_control.sweeps.sweep_file import load_sweep

GRID = """\
grid:
  payload: [0.5, 2.0]
  plant.link.spring_stiffness: {relative: [0.9, 1.1]}
"""


def rows_of(out):
    with (out / CSV_NAME).open(newline="") as f:
        return list(csv.DictReader(f))


def without_timing(rows):
    return sorted(({k: v for k, v in r.items() if k != "wall_s"} for r in rows), key=str)


@pytest.fixture(scope="module")
def inline_run(tmp_path_factory):
    """The 2 x 2 grid run in this process (shared by the tests that only read it)."""
    tmp = tmp_path_factory.mktemp("inline")
    sweep = load_sweep(write_sweep(tmp, GRID))
    run = run_sweep(sweep, tmp / "out", InlineBackend(), progress=False)
    return sweep, run


def test_rows_and_summary_are_written_with_the_columns(inline_run):
    sweep, run = inline_run
    out = run.out_dir
    with (out / CSV_NAME).open(newline="") as f:
        header = next(csv.reader(f))
    assert header == columns(sweep)
    for name in (
        "payload",
        "plant.link.spring_stiffness",
        "plant.link.spring_stiffness_factor",
        "move1_max_error_deg",
        "move1_rms_error_deg",
        "move1_end_error_deg",
        "move1_settle_s",
        "move1_overshoot_pct",
        "payload1_estimate_error_pct",
        "payload1_estimate_settle_5pct_s",
        "payload1_estimate_settle_1pct_s",
        "payload1_nut_error_true_mm",
        "micro_voltage_peak",
        "micro_current_rms",
        "macro_speed_peak",
        "micro_torque_rms",
        "micro_current_surge_ok",
        "within_ratings",
        "pass_error",
        "passed",
    ):
        assert name in header
    rows = rows_of(out)
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    for r in rows:
        # the default controller holds this short move well inside the report's 0.5 deg
        assert 0.0 < float(r["max_error_deg"]) < 0.5 and r["pass_error"] == "true"
        assert float(r["micro_voltage_peak"]) <= 27.5
        assert float(r["sim_s"]) == pytest.approx(1.2)
        factor = float(r["plant.link.spring_stiffness_factor"])
        assert float(r["plant.link.spring_stiffness"]) == pytest.approx(568.0 * factor)
    summary = json.loads((out / SUMMARY_NAME).read_text())
    assert summary["counts"] == {"cases": 4, "ok": 4, "failed": 0, "diverged": 0, "passed": 4}
    by_payload = summary["pass_fraction_by_axis"]["payload"]
    assert by_payload == {
        "0.5": {"passed": 2, "cases": 2, "fraction": 1.0},
        "2": {"passed": 2, "cases": 2, "fraction": 1.0},
    }
    assert set(summary["pass_fraction_by_axis"]) == {
        "payload",
        "plant.link.spring_stiffness_factor",
    }
    worst = summary["worst_cases"]["max_error_deg"]
    assert len(worst) == 4
    assert [float(w["max_error_deg"]) for w in worst] == sorted(
        (float(r["max_error_deg"]) for r in rows), reverse=True
    )
    assert summary["timing"]["cases_run"] == 4 and summary["timing"]["sim_s"] == 4 * 1.2


def test_the_nut_is_measured_against_the_true_physics(inline_run):
    # a softer spring moves the true balance point m g l / (k r): the nut error is against it
    _, run = inline_run
    rows = {
        (r["payload"], r["plant.link.spring_stiffness_factor"]): r for r in rows_of(run.out_dir)
    }
    soft, stiff = rows[("2", "0.9")], rows[("2", "1.1")]
    assert float(soft["payload1_nut_error_true_mm"]) != float(stiff["payload1_nut_error_true_mm"])


def test_the_heat_map_is_drawn(inline_run):
    _, run = inline_run
    (figure,) = run.figures
    assert figure.name == "heatmap_max_error_deg.png" and figure.stat().st_size > 10_000


def test_a_case_that_raises_is_a_failed_row_and_the_sweep_goes_on(tmp_path, monkeypatch):
    real = worker.run_built

    def flaky(spec, setup, observer=None):
        if spec.scenario.initial.payload_mass == 2.0:
            raise ZeroDivisionError("the law divided by zero")
        return real(spec, setup, observer)

    monkeypatch.setattr(worker, "run_built", flaky)
    sweep = load_sweep(write_sweep(tmp_path, "grid: {payload: [0.5, 2.0, 1.0]}\n"))
    run = run_sweep(sweep, tmp_path / "out", InlineBackend(), progress=False, plots=False)
    rows = {r["payload"]: r for r in rows_of(tmp_path / "out")}
    assert run.ran == 3 and run.failed == 1
    assert rows["2"]["status"] == "failed" and rows["2"]["passed"] == "false"
    assert rows["2"]["error"] == "ZeroDivisionError: the law divided by zero"
    assert rows["2"]["max_error_deg"] == ""
    assert rows["0.5"]["status"] == rows["1"]["status"] == "ok"
    summary = json.loads((tmp_path / "out" / SUMMARY_NAME).read_text())
    assert summary["errors"] == {"ZeroDivisionError: the law divided by zero": 1}


def test_a_case_that_diverges_is_a_diverged_row(tmp_path):
    # 5 kg on a spring at 30 %: neither motor can hold it, the link falls to its stop
    sweep = load_sweep(
        write_sweep(
            tmp_path, "grid: {payload: [5.0], plant.link.spring_stiffness: {relative: [0.3]}}\n"
        )
    )
    run_sweep(sweep, tmp_path / "out", InlineBackend(), progress=False, plots=False)
    (row,) = rows_of(tmp_path / "out")
    assert row["status"] == "diverged" and row["passed"] == "false"
    assert "s (> 20 deg)" in row["error"] and float(row["max_error_deg"]) > 20.0


def test_resume_skips_the_finished_rows(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, "grid: {payload: [0.5, 1.0, 1.5, 2.0]}\n"))
    out = tmp_path / "out"
    first = run_sweep(sweep, out, InlineBackend(), limit=2, progress=False, plots=False)
    assert first.ran == 2 and len(rows_of(out)) == 2
    before = rows_of(out)
    with pytest.raises(SweepError, match="exists: --resume"):
        run_sweep(sweep, out, InlineBackend(), progress=False, plots=False)
    second = run_sweep(sweep, out, InlineBackend(), resume=True, progress=False, plots=False)
    assert second.skipped == 2 and second.ran == 2
    after = rows_of(out)
    assert after[:2] == before  # (wall times too: the rows were not run again)
    assert sorted(r["payload"] for r in after) == ["0.5", "1", "1.5", "2"]
    again = run_sweep(sweep, out, InlineBackend(), resume=True, progress=False, plots=False)
    assert again.ran == 0 and len(rows_of(out)) == 4
    assert json.loads((out / SUMMARY_NAME).read_text())["counts"]["cases"] == 4


class InterruptedBackend:
    """Two results, then Ctrl-C."""

    name, workers = "interrupted", 1

    def run(self, fn, tasks):
        for i, task in enumerate(tasks):
            if i == 2:
                raise KeyboardInterrupt
            yield task, fn(task)


def test_ctrl_c_keeps_every_finished_row(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, "grid: {payload: [0.5, 1.0, 1.5, 2.0]}\n"))
    run = run_sweep(sweep, tmp_path / "out", InterruptedBackend(), progress=False, plots=False)
    assert run.interrupted and run.ran == 2 and len(rows_of(tmp_path / "out")) == 2
    summary = json.loads((tmp_path / "out" / SUMMARY_NAME).read_text())
    assert summary["counts"]["cases"] == 2 and summary["timing"]["interrupted"] is True
    rest = run_sweep(
        sweep, tmp_path / "out", InlineBackend(), resume=True, progress=False, plots=False
    )
    assert rest.ran == 2 and not rest.interrupted


def test_the_process_pool_gives_the_same_rows_as_one_process(inline_run, tmp_path):
    sweep, run = inline_run
    pool = run_sweep(sweep, tmp_path / "out", ProcessBackend(2), progress=False, plots=False)
    assert pool.workers == 2 and pool.ran == 4
    assert without_timing(rows_of(tmp_path / "out")) == without_timing(rows_of(run.out_dir))


def double_or_die(task):
    """A worker function: 'die' kills its worker process (as a segfault would)."""
    if task == "die":
        os._exit(3)
    return 2 * task


def test_a_worker_that_dies_is_retried_once_then_lost():
    results = dict(ProcessBackend(2).run(double_or_die, [1, 2, "die", 3, 4, 5]))
    assert {k: v for k, v in results.items() if k != "die"} == {1: 2, 2: 4, 3: 6, 4: 8, 5: 10}
    assert isinstance(results["die"], Lost) and "died twice" in results["die"].message


def test_the_command_line_runs_a_sweep_with_two_workers(tmp_path, capsys):
    path = write_sweep(tmp_path, "grid: {payload: [0.5, 2.0]}\n")
    out = tmp_path / "out"
    code = cli.main(["sweep", str(path), "-o", str(out), "-j", "2", "--no-plots"])
    assert code == 0
    printed = capsys.readouterr()
    assert "2 of 2 cases" in printed.out and "passed 2" in printed.out
    assert "cases/s" in printed.err and "ETA" in printed.err  # the progress line
    assert len(rows_of(out)) == 2 and (out / SUMMARY_NAME).exists()
    assert (out / "sweep.yaml").read_text() == path.read_text()


def test_the_command_line_names_a_bad_file_and_runs_nothing(tmp_path, capsys):
    path = write_sweep(tmp_path, "grid: {payload: [0.5, 9.0]}\n")
    assert cli.main(["sweep", str(path), "-o", str(tmp_path / "out")]) == 2
    assert "grid.payload[1]: 9.0 kg is outside" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_without_ray_the_cli_says_how_to_install_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # (import ray raises ImportError)
    with pytest.raises(SweepError, match=r"pip install 'mm_arm\[ray\]'"):
        make_backend("ray")
    path = write_sweep(tmp_path, "grid: {payload: [0.5]}\n")
    assert cli.main(["sweep", str(path), "--backend", "ray"]) == 2
    assert "mm_arm[ray]" in capsys.readouterr().err
