"""Sweep files: validation errors name the culprit; grids, samples, relative factors, ids."""

from __future__ import annotations

import math

import pytest
from sweep_helpers import BASE_SCENARIO, write_sweep

from mm_control.sweeps.axes import SweepError, resolve_axis
from mm_control.sweeps.cases import build_case, check_all
from mm_control.sweeps.sweep_file import iter_cases, load_sweep
from mm_sim.model.plant_parameters import PHYSICS


@pytest.mark.parametrize(
    ("body", "culprit"),
    [
        ("grid: {paylod: [1.0]}\n", "unknown axis 'paylod'"),
        ("grid: {plant.link.spring_stifness: [500]}\n", "spring_stifness"),
        ("grid: {controller.tracking.gains.kq: [1.0]}\n", "tracking.gains.kq"),
        ("grid: {payload: [1.0, 7.5]}\n", "grid.payload[1]: 7.5 kg is outside"),
        ("grid: {goal_deg: [80, 170]}\n", "grid.goal_deg[1]: 170"),
        ("grid: {plant.micro.resistance: [-3.0]}\n", "grid.plant.micro.resistance[0]"),
        ("grid: {plant.link.spring_stiffness: {relative: [1.0, 0.0]}}\n", "factor 0"),
        ("grid: {electrical_model: [inductive, magnetic]}\n", "'magnetic' is not one of"),
        ("grid: {seed: [1.5]}\n", "must be a whole number"),
        ("grid: {payload: []}\n", "grid.payload: no values"),
        ("grid: {}\n", "empty sweep"),
        ("samples: 0\nrandom: {payload: {uniform: [0.35, 2.0]}}\n", "empty sweep: samples = 0"),
        ("samples: 5\nrandom: {payload: {uniform: [0.35, 9.0]}}\n", "9.0 kg is outside"),
        ("samples: 5\nrandom: {payload: {gaussian: [1, 0.1]}}\n", "unknown key(s) ['gaussian']"),
        ("grid: {payload: [1.0]}\nsamples: 3\n", "samples is for a sampled sweep"),
        ("grid: {payload: [1.0]}\nrandom: {seed: {choice: [1]}}\n", "either grid"),
        ("grid: {move_time: [0.5, 1.5]}\n", "move_time = 1.5 s: the move from t = 0 s"),
        ("grid: {controller_config: [nowhere.yaml]}\n", "'nowhere.yaml' not found"),
        ("grid: {payload: [1.0]}\nspec: {error: 0.5}\n", "spec: unknown key(s) ['error']"),
        ("grid: {payload: [1.0]}\nplots: {heatmap: {x: payload, y: seed}}\n", "not an axis"),
    ],
)
def test_a_bad_sweep_file_is_an_error_naming_the_culprit(tmp_path, body, culprit):
    with pytest.raises(SweepError) as err:
        check_all(load_sweep(write_sweep(tmp_path, body)))
    assert culprit in str(err.value)


def test_a_normal_draw_outside_the_range_names_the_axis_and_sample(tmp_path):
    sweep = load_sweep(
        write_sweep(tmp_path, "samples: 50\nrandom: {payload: {normal: [1.9, 1.0]}}\n")
    )
    with pytest.raises(SweepError, match=r"random.payload \(sample \d+\): .* is outside"):
        check_all(sweep)


def test_a_case_no_model_accepts_is_refused_before_anything_runs(tmp_path):
    # each value is in its own range, but stops that cross make no arm
    path = write_sweep(tmp_path, "grid: {plant.stops.nut_min: [0.01, 0.3]}\n")
    with pytest.raises(SweepError, match=r"case 1 \(plant.stops.nut_min = 0.3\)"):
        check_all(load_sweep(path))


def test_a_grid_is_the_cartesian_product_in_file_order(tmp_path):
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """\
            grid:
              payload: [0.35, 1.0, 2.0]
              move_time: [0.25, 0.5]
              seed: [0, 1]
              controller_config: [controllers.yaml, report_chapter5.yaml]
            """,
        )
    )
    cases = list(iter_cases(sweep))
    assert sweep.count == len(cases) == 3 * 2 * 2 * 2
    assert len({c.values for c in cases}) == 24 and len({c.case_id for c in cases}) == 24
    assert dict(cases[0].values) == {
        "payload": 0.35,
        "move_time": 0.25,
        "seed": 0,
        "controller_config": "controllers.yaml",
    }
    assert dict(cases[1].values)["controller_config"] == "report_chapter5.yaml"
    assert check_all(sweep) == 24


def test_samples_are_reproducible_with_the_seed_and_extend_stably(tmp_path):
    body = """\
        samples: {n}
        seed: {seed}
        random:
          payload: {{uniform: [0.35, 2.0]}}
          plant.micro.resistance: {{relative: {{normal: [1.0, 0.05], clip: [0.9, 1.1]}}}}
          seed: {{integers: [0, 9]}}
          electrical_model: {{choice: [inductive, quasi_static]}}
        """

    def cases(n: int, seed: int, where: str):
        folder = tmp_path / where
        folder.mkdir()
        return list(iter_cases(load_sweep(write_sweep(folder, body.format(n=n, seed=seed)))))

    a, b, c, longer = cases(20, 7, "a"), cases(20, 7, "b"), cases(20, 8, "c"), cases(30, 7, "d")
    assert [x.values for x in a] == [x.values for x in b]  # same file, same cases
    assert [x.case_id for x in a] == [x.case_id for x in b]
    assert [x.values for x in a] != [x.values for x in c]  # another seed, other cases
    assert [x.values for x in longer[:20]] == [x.values for x in a]  # more samples: same first
    payloads = [dict(x.values)["payload"] for x in longer]
    factors = [dict(x.values)["plant.micro.resistance"] for x in longer]
    assert all(0.35 <= m <= 2.0 for m in payloads) and len(set(payloads)) == 30
    assert all(0.9 <= f <= 1.1 for f in factors)
    assert {dict(x.values)["electrical_model"] for x in longer} == {"inductive", "quasi_static"}
    assert all(isinstance(dict(x.values)["seed"], int) for x in longer)


def test_relative_factors_multiply_the_base_values(tmp_path):
    # the base scenario sets the plant's spring and a controller gain
    scenario = """\
name: mismatch
duration: 1.0
plant:
  payload_mass: 1.0
  physics: {link.spring_stiffness: 500.0}
controller: {tracking.gains.kp: 1000.0}
events:
  - {t: 0.0, goal_deg: 80, duration: 0.5}
"""
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """\
            grid:
              plant.link.spring_stiffness: {relative: [0.9, 1.1]}
              plant.micro.resistance: {relative: [1.2]}
              controller.tracking.gains.kp: {relative: [2.0]}
              model.link.link_length: {relative: [0.5]}
              controller.balancing.gains.kd: {relative: [0.5]}
            """,
            base=scenario,
        )
    )
    built = [build_case(sweep, c) for c in iter_cases(sweep)]
    plant = [b.spec.plant_overrides for b in built]
    assert [p["link.spring_stiffness"] for p in plant] == pytest.approx([450.0, 550.0])
    assert plant[0]["micro.resistance"] == pytest.approx(1.2 * PHYSICS["micro.resistance"])
    ctrl = built[0].spec.controller_overrides
    assert ctrl["tracking.gains.kp"] == pytest.approx(2000.0)  # the scenario's override x 2
    assert ctrl["model.link.link_length"] == pytest.approx(0.2)  # the nominal model's 0.4 x 0.5
    assert ctrl["balancing.gains.kd"] == pytest.approx(20.0)  # controllers.yaml's 40 x 0.5
    assert built[1].inputs["plant.link.spring_stiffness"] == pytest.approx(550.0)
    assert built[1].inputs["plant.link.spring_stiffness_factor"] == 1.1
    assert check_all(sweep) == 2


def test_shorthands_set_the_scenario(tmp_path):
    sweep = load_sweep(
        write_sweep(
            tmp_path,
            """\
            duration: 2.0
            grid:
              payload: [1.5]
              move_time: [0.8]
              goal_deg: [100]
              start_deg: [50]
              initial_estimate: [0.5]
              electrical_model: [quasi_static]
              seed: [4]
            """,
        )
    )
    (case,) = iter_cases(sweep)
    spec = build_case(sweep, case).spec
    sc = spec.scenario
    assert sc.duration == 2.0 and spec.seed == 4
    assert sc.initial.payload_mass == 1.5 and spec.plant_overrides["payload_mass"] == 1.5
    assert math.degrees(sc.initial.link_angle) == pytest.approx(50.0)
    ((point),) = sc.start_goal
    assert math.degrees(point.position) == pytest.approx(100.0) and point.time_from_start == 0.8
    assert spec.plant_overrides["electrical_model"] == "quasi_static"
    assert spec.controller_overrides["initial_mass_estimate"] == 0.5


def test_angle_deg_plays_the_scenario_at_another_angle(tmp_path):
    sweep = load_sweep(write_sweep(tmp_path, "grid: {angle_deg: [30, 130]}\n"))
    specs = [build_case(sweep, c).spec.scenario for c in iter_cases(sweep)]
    starts = [math.degrees(s.initial.link_angle) for s in specs]
    goals = [math.degrees(s.start_goal[0].position) for s in specs]
    assert starts == pytest.approx([30.0, 130.0]) and goals == pytest.approx([50.0, 150.0])
    assert check_all(sweep) == 2  # 150 deg is the limit itself, not a rounding error beyond


def test_every_physics_and_controller_name_is_an_axis():
    # (a parameter added to the model is an axis without a change in the sweeps)
    for name in PHYSICS:
        assert resolve_axis(f"plant.{name}").key == name
        assert resolve_axis(f"model.{name}").key == f"model.{name}"
    assert resolve_axis("controller.estimator.ls_forgetting_time").unit == "s"


def test_case_ids_are_stable_and_change_with_the_base_scenario(tmp_path):
    body = "grid: {payload: [0.5, 1.0]}\n"
    first = [c.case_id for c in iter_cases(load_sweep(write_sweep(tmp_path, body)))]
    again = [c.case_id for c in iter_cases(load_sweep(write_sweep(tmp_path, body)))]
    assert first == again
    other = tmp_path / "other"
    other.mkdir()
    changed = write_sweep(other, body, base=BASE_SCENARIO.replace("seed: 0", "seed: 3"))
    assert [c.case_id for c in iter_cases(load_sweep(changed))] != first


def test_the_shipped_sweeps_load_and_resolve(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # (paths resolve from config/, not the working directory)
    counts = {}
    for name in ("payload_by_move_time", "report_figure_3_3", "monte_carlo"):
        sweep = load_sweep(f"config/sweeps/{name}.yaml")
        counts[name] = sweep.count
    assert counts == {"payload_by_move_time": 72, "report_figure_3_3": 108, "monte_carlo": 200}
