"""System identification: a bag of an arm whose physics the fit is not told gives them back.

The bags are emulated (the ROS-free closed loop, written as the graph's bag) and then cut to
what a real arm's bag holds: no ground truth, no diagnostics, no /clock, epoch stamps, sqlite3,
a namespace. Tolerances are the issue's targets (docs/identification.md).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from identification_helpers import TRUE_PHYSICS, as_real_arm_bag, emulate

from mm_control.bags.measured import load_measured
from mm_control.bags.reader import load_run
from mm_control.bags.run_data import BagError
from mm_control.identification.fit import Evaluator
from mm_control.identification.parameters import plant_with
from mm_control.identification.problem import COUNT_NOISE, inline_map
from mm_control.identification.session import IdentifyOptions, build_problem, identify
from mm_control.runs.scenario_file import load_scenario
from mm_msgs_py.dotted import config_from_values
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import PARAMETERS, plant_config

MEASURED = ("motors/feedback", "voltage_command", "payload/mass_estimate")
# the tolerances (relative), and the floor of the friction's (N m)
TOLERANCE = {
    "link.spring_stiffness": 0.03,
    "micro.resistance": 0.03,
    "macro.resistance": 0.03,
    "payload_mass": 0.03,
    "micro.rotor_inertia": 0.10,
    "macro.rotor_inertia": 0.10,
    "micro.viscous_damping": 0.25,
    "macro.viscous_damping": 0.25,
    "micro.coulomb_friction": 0.25,
    "macro.coulomb_friction": 0.25,
}
FRICTION_FLOOR = 0.15e-3


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the emulator's bag, the same as a real arm's bag) of 2.5 s of the mismatch scenario's
    first move on an arm with TRUE_PHYSICS and 2 kg."""
    d = tmp_path_factory.mktemp("ident")
    full = emulate("mismatch.yaml", d / "emulated", duration=2.5)
    return full, as_real_arm_bag(full, d / "real_arm", MEASURED)


def test_a_real_arm_bag_reads_as_the_emulator_wrote_it(recorded):
    full, real = recorded
    a, b = load_measured(full), load_measured(real)
    assert b.namespace == "/joint4" and b.start_stamp_ns > 10**18  # epoch stamps
    assert (Path(real) / "metadata.yaml").exists() and any(Path(real).glob("*.db3"))
    for name in ("t", "counts", "current", "command", "mass_estimate"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    # the commands on the sample grid are those the plant applied over each period
    truth = load_run(full).truth
    assert np.array_equal(a.command[:-1, 0], truth["micro_voltage_command"][1:])
    assert np.array_equal(a.command[:-1, 1], truth["macro_voltage_command"][1:])


def test_a_bag_without_feedback_is_one_clear_error(tmp_path, recorded):
    only_commands = as_real_arm_bag(recorded[0], tmp_path / "cmds", ("voltage_command",))
    with pytest.raises(BagError, match="motors/feedback"):
        load_measured(only_commands)


def test_at_the_truth_the_weighted_residuals_are_the_sensor_noise(recorded):
    """With the true physics and the windows' initial states fitted, the twin misses the
    measurements by the noise alone: the quantisation's 1/sqrt(12) count and the current
    noise, so the weighted residuals have RMS 1 on every channel."""
    _, real = recorded
    run = load_measured(real)
    options = IdentifyOptions(
        fit=("micro.resistance",),  # (held: only the windows' states are solved for)
        fixes={"payload_mass": 2.0},
        initial=plant_with(PlantParams(), TRUE_PHYSICS),
        window=0.1,
    )
    problem, _ = build_problem([run], options)
    ev = Evaluator(problem, inline_map, 1)
    ev.solve([], 10, 0)
    preds = problem.predictions([ev.z_full], inline_map, 1)[0]
    per_window = np.array(
        [
            np.sqrt(np.nanmean(np.where(mask, (pred - meas) / problem.sigma, np.nan) ** 2, 0))
            for pred, meas, mask in zip(preds, problem.measured, problem.masks, strict=True)
        ]
    )
    assert problem.sigma[0] == pytest.approx(COUNT_NOISE)
    # the median window shows the noise; the first, where the micro motor breaks away from
    # its friction at the start of the run, misses by a few counts more (its state converges
    # slowly), and it is the only one
    assert np.all(np.abs(np.median(per_window, axis=0) - 1.0) < 0.1), per_window
    assert np.count_nonzero(np.any(per_window > 2.0, axis=1)) <= 1, per_window


@pytest.mark.slow  # (ten parameters, 2.5 s of data: 29 s measured, 172 s at load average 12)
def test_identify_recovers_the_ten_parameters_within_the_targets(recorded):
    _, real = recorded
    run = load_measured(real)
    ident = identify([run], IdentifyOptions(window=0.1, jobs=2))
    fit = ident.fit
    truth = {**TRUE_PHYSICS, "payload_mass[0]": 2.0}
    report = []
    for label, value in fit.values.items():
        name = label.split("[")[0]
        true = truth[label]
        tol = TOLERANCE[name] * true
        if name.endswith("coulomb_friction"):
            tol = max(tol, FRICTION_FLOOR)
        report.append(f"{label}: truth {true:.4g}, fit {value:.4g} +- {fit.std[label]:.2g}")
        assert abs(value - true) <= tol, report[-1]
    assert 0.8 < fit.residual_variance < 2.0, fit.residual_variance


def test_the_cli_writes_the_report_and_a_params_file_the_plant_and_a_scenario_take(
    recorded, tmp_path
):
    from mm_control.cli import main

    _, real = recorded
    out, params_out = tmp_path / "fit.json", tmp_path / "plant.yaml"
    code = main(
        [
            "identify",
            str(real),
            "--fit",
            "macro.resistance,micro.resistance,stops.link_stiffness",
            "--segment",
            "0.2:1.4",
            "--validate",
            "1.4:2.5",
            "--window",
            "0.1",
            "--json",
            str(out),
            "--params-out",
            str(params_out),
            "-j",
            "1",
        ]
    )
    assert code == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"parameters", "correlations", "fit", "validation", "bags", "segments"}
    r = data["parameters"]["macro.resistance"]
    assert abs(r["value"] - TRUE_PHYSICS["macro.resistance"]) < 0.03 * 0.65
    assert r["std"] > 0 and r["initial"] == 0.605 and len(r["bounds"]) == 2
    # the link never touches its stop: its stiffness is not in the data, and the report says so
    assert any(w.startswith("stops.link_stiffness: not identifiable") for w in data["warnings"])
    assert data["correlations"]["labels"][0] == "macro.resistance"
    v = data["validation"]
    assert [h["horizon_s"] for h in v["fitted"]["horizons"]] == [0.1, 0.5]
    assert v["fitted"]["horizons"][0]["predictions"] > 0
    # the params file: mm_plant's parameters, and (without payload_mass) a scenario's physics
    values = yaml.safe_load(params_out.read_text())["/**/mm_plant"]["ros__parameters"]
    node = {name: default for name, (default, _) in PARAMETERS.items()}
    params, _ = plant_config({**node, **values})
    assert params.macro.resistance == pytest.approx(r["value"])
    physics = {k: v for k, v in values.items() if "." in k}
    assert config_from_values(PlantParams(), physics).micro.resistance == pytest.approx(
        data["parameters"]["micro.resistance"]["value"]
    )
    scenario = tmp_path / "fitted.yaml"
    raw = yaml.safe_load(
        (Path(__file__).parents[1] / "config/scenarios/mismatch.yaml").read_text()
    )
    raw["plant"]["physics"] = physics
    raw["controller_config"] = str(Path(__file__).parents[1] / "config/controllers.yaml")
    scenario.write_text(yaml.safe_dump(raw))
    assert load_scenario(scenario).plant_overrides["macro.resistance"] == pytest.approx(r["value"])


def test_bad_options_are_one_clear_error(recorded, capsys):
    from mm_control.cli import main

    _, real = recorded
    assert main(["identify", str(real), "--fit", "micro.resistanse"]) == 2
    assert "no plant parameter" in capsys.readouterr().err
    assert main(["identify", str(real), "--segment", "2:1"]) == 2
    assert "T0 < T1" in capsys.readouterr().err
    assert main(["identify", str(real), "--round-trip", "no_such_scenario.yaml"]) == 2
    assert "--round-trip" in capsys.readouterr().err
    assert math.isfinite(1.0)
