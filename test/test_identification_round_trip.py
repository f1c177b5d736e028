"""The round trip through the ROS graph: a recording made by `mm_arm run` on an arm whose
physics the fit is not told -> `mm_arm identify --params-out --round-trip` -> the same scenario
re-run by `mm_arm run` on the fitted twin (the params file's physics as its plant.physics):
its bag matches the recording closer than the noise does.

The noise's yardstick is the same scenario on the TRUE physics with another noise seed (a
second recording of the same arm); the nominal twin (the report's physics) is the baseline the
fit must beat.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from identification_helpers import SCENARIOS, TRUE_PHYSICS

from mm_control.identification.round_trip import (
    TwinCase,
    round_trip,
    run_scenario,
    twin_scenario,
)

# s: the designed experiment's first segment (0.5 kg: moves at two speeds, the chirp of small
# reversals). (On the mismatch scenario's first 2.5 s, one move, the fit that recovers the ten
# within the targets still leaves the macro's counts 19 RMS from the recording, where the
# noise's yardstick is 10: the nut's 60-turn run during the move follows the payload estimate,
# which a single move's friction and inertia errors shift.)
SCENARIO = "identification.yaml"
DURATION = 4.9
CHANNELS = ("rms_micro_counts", "rms_macro_counts", "rms_micro_current_A", "rms_macro_current_A")


def short_scenario(path: Path) -> Path:
    """SCENARIO cut to its first DURATION s, on an arm with TRUE_PHYSICS (the link length
    the report's: geometry is known from the drawings)."""
    raw = yaml.safe_load((SCENARIOS / SCENARIO).read_text())
    raw["name"] = "round_trip"
    raw["duration"] = DURATION
    raw["events"] = [e for e in raw["events"] if e["t"] < DURATION]
    raw["controller_config"] = str(SCENARIOS.parent / "controllers.yaml")
    path.write_text(yaml.safe_dump(raw, sort_keys=False))
    return twin_scenario(path, {**TRUE_PHYSICS, "link.link_length": 0.4}, path)


def test_twin_scenario_replaces_the_physics_and_keeps_the_scenario(tmp_path):
    from mm_control.runs.scenario_file import load_scenario

    original = load_scenario(SCENARIOS / "mismatch.yaml")
    twin = load_scenario(
        twin_scenario(
            SCENARIOS / "mismatch.yaml", {"micro.resistance": 22.5}, tmp_path / "t.yaml", seed=7
        )
    )
    assert twin.plant_overrides["micro.resistance"] == 22.5
    assert "link.spring_stiffness" not in twin.plant_overrides  # (the original's: replaced)
    assert twin.seed == 7 and twin.controller_config == original.controller_config
    assert twin.scenario.goals == original.scenario.goals
    assert twin.scenario.payload_changes == original.scenario.payload_changes


@pytest.mark.ros
@pytest.mark.slow  # (four 4.9 s graph runs and a ten-parameter fit: 45 s at load average 9)
def test_the_fitted_twin_rerun_through_the_graph_matches_the_recording_within_the_noise(
    tmp_path,
):
    from mm_control.cli import main

    scenario = short_scenario(tmp_path / "arm.yaml")
    recording = run_scenario(scenario, tmp_path / "recording")
    out, params = tmp_path / "fit.json", tmp_path / "fitted_plant.yaml"
    code = main(
        [
            "identify",
            str(recording),
            "--params-out",
            str(params),
            "--json",
            str(out),
            "--round-trip",
            str(scenario),
            "--round-trip-out",
            str(tmp_path / "twins"),
            "-j",
            "2",
        ]
    )
    assert code == 0
    data = json.loads(out.read_text())
    fitted, nominal = data["round_trip"]["fitted"], data["round_trip"]["nominal"]
    # the twin ran with the params file's physics
    twin_file = yaml.safe_load((tmp_path / "twins" / "twin_0.yaml").read_text())
    assert twin_file["plant"]["physics"]["micro.resistance"] == pytest.approx(
        data["parameters"]["micro.resistance"]["value"]
    )
    seed = yaml.safe_load(scenario.read_text())["seed"]
    noise = round_trip(
        scenario,
        recording,
        [TwinCase("noise", {**TRUE_PHYSICS, "link.link_length": 0.4}, seed + 1)],
        tmp_path / "noise",
    )["noise"].as_dict()
    table = {
        name: {c: d[c] for c in CHANNELS}
        for name, d in (("fitted", fitted), ("nominal", nominal), ("noise", noise))
    }
    assert fitted["samples"] == round(DURATION / 0.001) + 1, table
    for c in CHANNELS:
        # closer than a second recording of the same arm, and far closer than the report's
        assert fitted[c] < noise[c], (c, table)
        assert fitted[c] < 0.5 * nominal[c], (c, table)
    # the noise's yardstick is the noise: a count's quantisation and 5 mA of current noise
    # (and the closed loop's answer to them)
    assert noise["rms_micro_current_A"] > 0.005, table
    print(table)
