"""Every physical parameter of the plant is a node parameter under its dotted name, and the
controllers' model is theirs under ``model.``: a model mismatch from a params file, the
command line or a scenario file."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from mm_control.runs.scenario_file import ScenarioError, load_scenario
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import PARAMETERS, PHYSICS, plant_config


def node_values(**physics: object) -> dict[str, object]:
    values = {name: default for name, (default, _) in PARAMETERS.items()}
    values.update(physics)
    return values


def test_every_field_of_the_models_parameters_is_a_dotted_parameter() -> None:
    assert {"link.spring_stiffness", "micro.resistance", "macro.inductance"} <= set(PHYSICS)
    assert {"transmission.counts_per_turn", "stops.nut_max", "amplifier.surge_current"} <= set(
        PHYSICS
    )
    assert {"sensors.back_emf_noise_std"} <= set(PHYSICS)
    params, _ = plant_config(node_values())
    assert params == PlantParams()  # the defaults are the report's model


def test_a_dotted_value_reaches_the_model_and_its_balance_point() -> None:
    params, _ = plant_config(node_values(**{"link.spring_stiffness": 511.2}))
    assert params.link.spring_stiffness == 511.2
    # a* = m g l / (k r): 10 % softer spring, 11.1 % farther balance point
    assert params.link.balance_point(2.0) == pytest.approx(2 * 9.8 * 0.4 / (511.2 * 0.075))


def test_the_flat_names_keep_working_and_a_conflict_names_both() -> None:
    params, _ = plant_config(node_values(counts_per_turn=1024))
    assert params.transmission.counts_per_turn == 1024
    same, _ = plant_config(
        node_values(counts_per_turn=1024, **{"transmission.counts_per_turn": 1024})
    )
    assert same == params
    with pytest.raises(ParameterError, match=r"counts_per_turn .* transmission\.counts_per_turn"):
        plant_config(node_values(counts_per_turn=1024, **{"transmission.counts_per_turn": 2048}))


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("link.spring_stiffness", -5.0, r"spring_stiffness = -5.0 N/m.*\[1.0, 100000.0\]"),
        ("micro.resistance", "high", "micro.resistance must be a number"),
        ("stops.nut_min", 0.3, "nut_min = 0.3 m must be below nut_max"),  # stops crossing
    ],
)
def test_a_bad_physical_parameter_names_itself_its_value_and_range(name, value, fragment):
    with pytest.raises(ParameterError, match=fragment):
        plant_config(node_values(**{name: value}))


def scenario(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(textwrap.dedent(text))
    return path


def test_a_scenario_sets_the_plants_physics_and_the_controllers_model(tmp_path) -> None:
    spec = load_scenario(
        scenario(
            tmp_path,
            """
            name: mismatch
            duration: 1.0
            plant: {payload_mass: 1.0, physics: {link.spring_stiffness: 511.2}}
            controller: {model.link.link_length: 0.42}
            """,
        )
    )
    assert spec.plant_overrides["link.spring_stiffness"] == 511.2
    assert spec.controller_overrides["model.link.link_length"] == 0.42


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("plant: {physics: {link.spring_stifness: 500}}", "spring_stifness"),
        ("plant: {physics: {stops.link_min: 2.0, stops.link_max: 1.0}}", "link_min"),
        ("controller: {model.micro.resistance: 0.0}", "resistance"),
    ],
)
def test_a_scenarios_bad_physics_is_an_error_before_anything_starts(tmp_path, text, fragment):
    path = scenario(tmp_path, f"name: bad\nduration: 1.0\n{text}\n")
    with pytest.raises(ScenarioError, match=fragment):
        load_scenario(path)


pytest.importorskip("rclpy")


@pytest.mark.usefixtures("ros")
def test_the_controllers_model_is_their_model_parameters(namespace) -> None:
    from rclpy.parameter import Parameter

    from mm_control.nodes.tracking_node import TrackingNode

    node = TrackingNode(
        namespace=namespace,
        parameter_overrides=[Parameter("model.link.spring_stiffness", value=600.0)],
    )
    try:
        assert node.model_params.link.spring_stiffness == 600.0
        assert node.pair.micro.model.k == 600.0  # what the law computes with
    finally:
        node.destroy_node()


@pytest.mark.parametrize(
    ("module", "args", "fragment"),
    [
        ("mm_sim.node.plant_node", ["-p", "link.spring_stifness:=500.0"], "spring_stifness"),
        ("mm_sim.node.plant_node", ["-p", "micro.resistance:=-1.0"], "resistance"),
        ("mm_control.nodes.tracking_node", ["-p", "model.link.lenght:=0.4"], "model.link.lenght"),
    ],
)
def test_a_misspelt_or_out_of_range_physical_parameter_exits_2_naming_it(module, args, fragment):
    proc = subprocess.run(
        [sys.executable, "-m", module, "--ros-args", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ),
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert fragment in proc.stderr
