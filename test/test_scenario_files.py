"""Scenario files: the shipped ones load; a wrong key, type or event is a clear error."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mm_control.runs.scenario_file import ScenarioError, config_dir, load_scenario

SHIPPED = sorted((config_dir() / "scenarios").glob("*.yaml"))


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_shipped_scenarios_load(path):
    spec = load_scenario(path)
    assert spec.scenario.duration > 0 and spec.controller_config.is_file()


def test_pick_and_place_events_are_read_in_si_units():
    spec = load_scenario(config_dir() / "scenarios" / "pick_and_place.yaml")
    s = spec.scenario
    assert s.initial.link_angle == pytest.approx(math.pi / 2, abs=1e-12)
    assert s.initial.nut_position == pytest.approx(0.35 * 9.8 * 0.4 / (568 * 0.075), abs=1e-12)
    assert s.payload_changes == ((1.0, 2.0), (6.5, 0.35))
    assert [t for t, _ in s.goals] == [3.0, 8.5]
    assert s.goals[0][1][0].position == pytest.approx(math.radians(40.0), abs=1e-12)
    assert s.goals[0][1][0].time_from_start == 1.5


BASE = "duration: 5.0\nplant: {payload_mass: 2.0}\n"


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("duration: 5.0\nspeed: 3\n", "unknown key(s) ['speed']"),
        ("duration: five\n", "duration must be a finite number"),
        (BASE + "events:\n  - {t: 1.0, goal_deg: 170, duration: 1.0}\n", "outside the link range"),
        (BASE + "events:\n  - {t: 1.0, goal_deg: 90, duration: 0}\n", "not positive"),
        (BASE + "events:\n  - {t: 1.0, goal_deg: 90}\n", "needs a duration"),
        (BASE + "events:\n  - {t: 9.0, payload: 1.0}\n", "events[0].t = 9.0 is outside"),
        (BASE + "events:\n  - {t: 2.0, payload: 1.0}\n  - {t: 1.0, payload: 2.0}\n", "before"),
        (BASE + "events:\n  - {t: 1.0, payload: 9.0}\n", "payload = 9.0 is outside"),
        (BASE + "events:\n  - {t: 1.0, jump: 1}\n", "'fault' or 'reset'"),
        (BASE + "events:\n  - {t: 1.0, fault: encoder_glitch}\n", "non-zero count jump"),
        (BASE + "events:\n  - {t: 1.0, fault: melt}\n", "'melt' is not one of"),
        (BASE + "events:\n  - {t: 1.0, fault: stuck_motor, speed: 2}\n", "['speed']"),
        (BASE + "events:\n  - {t: 1.0, reset: everything}\n", "reset = 'everything'"),
        ("duration: 5.0\nplant: {faults: '[]'}\n", "unknown key(s) ['faults']"),
        (
            "duration: 5.0\nplant: {payload_mass: 2.0, stiffness: 3}\n",
            "unknown key(s) ['stiffness']",
        ),
        ("duration: 5.0\nplant: {electrical_model: 3}\n", "must be a string"),
        ("duration: 5.0\ncontroller_config: nope.yaml\n", "not found"),
        ("duration: 5.0\nrecord: {enable: true}\n", "unknown key(s) ['enable']"),
        ("duration: 5.0\nrecord: {topic_regex: '(['}\n", "not a valid regex"),
        (
            "duration: 5.0\ncontroller: {tracking.gains.kp: -5.0}\n",
            "tracking.gains.*: AxisGains.kp = -5.0",
        ),
        (  # a known 3.5 kg payload outside the estimate's default bounds: said, not clamped
            "duration: 5.0\ncontroller: {estimator.kind: none, initial_mass_estimate: 3.5}\n",
            "initial_mass_estimate = 3.5 kg is outside estimator.mass_min..mass_max",
        ),
        (
            "duration: 5.0\nvariants:\n  - {name: b, controller: {estimator.kind: magic}}\n",
            "variants[0]",
        ),
        (
            "duration: 5.0\nplant: {initial_link_angle_deg: 150}\n"
            "events:\n  - {t: 1.0, goal_deg: 30, duration: 0.5}\n",
            "faster than",
        ),
    ],
)
def test_bad_scenarios_are_rejected_naming_the_problem(tmp_path, text, fragment):
    """Bad files fail at load, before anything starts."""
    with pytest.raises(ScenarioError) as err:
        load_scenario(write(tmp_path, text))
    assert fragment in str(err.value)


def test_fault_events_become_the_plants_faults_parameter(tmp_path):
    from mm_sim.model.faults import parse_faults

    spec = load_scenario(
        write(
            tmp_path,
            BASE + "events:\n  - {t: 1.0, fault: feedback_loss, probability: 0.2, duration: 1}\n"
            "  - {t: 2.0, reset: all}\n",
        )
    )
    (fault,) = parse_faults(spec.plant_overrides["faults"])
    assert (fault.kind, fault.start, fault.duration, fault.probability) == (
        "feedback_loss",
        1.0,
        1.0,
        0.2,
    )
    assert spec.scenario.resets == ((2.0, "all"),)
