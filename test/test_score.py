"""``mm_arm score`` on the quick suite (and a one-case graph suite): controllers ranked, the
table written as markdown, CSV and JSON, figures made; a bad suite or controller file is one
error before anything runs; a graph case counts the supervisor's trips."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from mm_control.cli import main as mm_arm
from mm_control.score.command import score
from mm_control.score.suite import SuiteError, load_suite

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = str(ROOT / "config" / "controllers.yaml")
PD = f"pd={ROOT / 'examples' / 'pd_gravity.yaml'}"


def test_the_quick_suite_ranks_the_default_above_the_example_and_writes_the_table(tmp_path):
    done = score("quick", [PD, DEFAULT], tmp_path / "out", jobs=2, progress=False)
    names = [s.name for s in done["scores"]]
    assert names == ["controllers", "pd"]  # ranked, not in the order given
    best, pd = done["scores"]
    assert best.cases == pd.cases == 2 and best.metrics["failed"] == 0
    assert best.metrics["pass_fraction"] == 1.0 and pd.metrics["pass_fraction"] == 0.0
    # the PD law publishes its 1 kg: the nut ends at 1 kg's balance point, (2 - 1) g l / (k r)
    # = 92 mm short of the 2 kg payload's
    assert abs(pd.metrics["nut_error_true_mm"] - 1e3 * 9.8 * 0.4 / (568 * 0.075)) < 1.0
    assert best.metrics["nut_error_true_mm"] < 1.0
    board = json.loads((tmp_path / "out" / "scoreboard.json").read_text())
    assert [c["name"] for c in board["controllers"]] == names
    first = board["controllers"][0]
    assert first["config"] == DEFAULT and math.isclose(
        first["max_error_deg"], best.metrics["max_error_deg"]
    )
    table = (tmp_path / "out" / "scoreboard.md").read_text()
    assert "| 1 | `controllers` | 100% |" in table and "| 2 | `pd` | 0% |" in table
    csv_lines = (tmp_path / "out" / "scoreboard.csv").read_text().splitlines()
    assert csv_lines[0].startswith("rank,name,config,cases,pass_fraction") and len(csv_lines) == 3
    assert len((tmp_path / "out" / "cases.csv").read_text().splitlines()) == 1 + 4
    for figure in ("error_envelopes.png", "micro_torque.png", "criteria.png"):
        assert (tmp_path / "out" / figure).stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--suite", "nope", DEFAULT], "neither one of"),
        (["--suite", "quick", "missing.yaml"], "no such file"),
    ],
)
def test_a_bad_suite_or_controller_is_refused_naming_it(args, fragment, tmp_path, capsys):
    assert mm_arm(["score", "-o", str(tmp_path / "out"), *args]) == 2
    assert fragment in capsys.readouterr().err
    assert not (tmp_path / "out").exists()  # nothing ran


def test_a_controller_file_with_a_bad_plugin_parameter_is_refused_before_anything_runs(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        "/**:\n  ros__parameters:\n    law: examples.pd_gravity:PdGravityTracking\n"
        "    law_parameters: {kd: -3.0}\n"
    )
    with pytest.raises(SuiteError, match=r"bad\.yaml.*PdGravityParameters\.kd = -3\.0"):
        score("quick", [str(bad)], tmp_path / "out", progress=False)


def test_the_shipped_suites_are_versioned_and_load():
    standard, quick = load_suite("standard"), load_suite("quick")
    assert (standard.version, quick.version) == (1, 1)
    assert sum(s.count for s in standard.sweeps) + len(standard.graph) == 25
    assert standard.graph[0].scenario.faults[0].kind == "encoder_dropout"


pytest.importorskip("rclpy")


def test_a_graph_case_counts_the_supervisors_trip(tmp_path):
    # a 0.3 s micro encoder dropout mid-move: the supervisor sees a dead encoder and trips
    (tmp_path / "dropout.yaml").write_text(
        f"name: dropout\nduration: 1.2\nseed: 0\ncontroller_config: {DEFAULT}\n"
        "plant: {payload_mass: 1.0, initial_link_angle_deg: 60, "
        "initial_nut_position: 0.032206572769953055}\n"
        "events:\n  - {t: 0.0, goal_deg: 90, duration: 1.0}\n"
        "  - {t: 0.3, fault: encoder_dropout, motor: micro, duration: 0.3}\n"
    )
    (tmp_path / "suite.yaml").write_text("name: dropout\nversion: 1\ngraph: [dropout.yaml]\n")
    done = score(
        str(tmp_path / "suite.yaml"),
        [DEFAULT],
        tmp_path / "out",
        jobs=1,
        plots=False,
        progress=False,
    )
    (row,) = done["rows"]
    assert row["status"] == "ok", row
    assert row["supervisor_trips"] >= 1 and done["scores"][0].metrics["supervisor_trips"] >= 1
    assert not row["passed"]


def test_a_suites_plant_parameters_reach_every_case():
    from mm_control.score.suite import for_controller
    from mm_control.sweeps.cases import build_case
    from mm_control.sweeps.sweep_file import iter_cases

    suite = load_suite(ROOT / "config" / "score" / "standard_no_back_emf_noise.yaml")
    assert suite.plant == {"back_emf_noise_std": 0.0}
    for part in suite.sweeps:
        mine = for_controller(part, Path(DEFAULT), suite.plant)
        case = next(iter(iter_cases(mine)))
        spec = build_case(mine, case).spec
        assert spec.plant_overrides["back_emf_noise_std"] == 0.0
        assert spec.controller_config == Path(DEFAULT)
    (graph,) = suite.graph
    assert (
        for_controller(graph, Path(DEFAULT), suite.plant).plant_overrides["back_emf_noise_std"]
        == 0.0
    )
