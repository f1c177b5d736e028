"""The plant node on a real rclpy executor, in-process, without launch."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import spin_until  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from mm_msgs_py.node_runtime import PeerTimeoutError  # noqa: E402
from mm_msgs_py.validation import ParameterError  # noqa: E402
from mm_sim.model.params import InitialConditions, PlantParams  # noqa: E402
from mm_sim.model.plant import JointPlant  # noqa: E402
from mm_sim.node.plant_node import PlantNode  # noqa: E402
from mm_sim.node.scripted_demo import ScriptedCommander, demo_profile  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")


def make_plant(namespace: str, **overrides: object) -> PlantNode:
    params = [Parameter(k, value=v) for k, v in overrides.items()]
    return PlantNode(namespace=namespace, parameter_overrides=params)


def test_lockstep_node_streams_the_same_samples_as_the_offline_model(namespace, executor):
    plant = make_plant(namespace, duration=0.3, seed=7, initial_link_angle=1.2)
    commander = ScriptedCommander(demo_profile, namespace=namespace)
    executor.add_node(plant)
    executor.add_node(commander)
    assert spin_until(executor, lambda: plant.finished, 60.0), "lockstep run did not finish"
    spin_until(executor, lambda: len(commander.truth) >= 301, 5.0)

    stamps = [fb.stamp_ns for fb in commander.feedback]
    # samples 0 .. 300: the last one (at the duration) is published but needs no answer
    assert stamps == [k * 1_000_000 for k in range(301)], "each sample answered exactly once"
    # The node is a thin adapter: the same parameters, seed and inputs give the same stream.
    offline = JointPlant(PlantParams(), InitialConditions(link_angle=1.2), seed=7)
    for fb in commander.feedback:
        assert fb == offline.feedback
        offline.step(*demo_profile(fb.stamp_ns * 1e-9))
    # Counts are the floor-quantized motor angles of the ground truth.
    for fb, truth in zip(commander.feedback, commander.truth, strict=False):
        assert fb.stamp_ns == truth.stamp_ns
        assert fb.micro_counts == math.floor(truth.micro_angle * 512 / (2 * math.pi))
        assert fb.macro_counts == math.floor(truth.macro_angle * 512 / (2 * math.pi))


def test_ground_truth_decimation_publishes_every_nth_sample_and_all_the_feedback(
    namespace, executor
):
    plant = make_plant(namespace, duration=0.3, ground_truth_decimation=10)
    commander = ScriptedCommander(demo_profile, namespace=namespace)
    executor.add_node(plant)
    executor.add_node(commander)
    assert spin_until(executor, lambda: plant.finished, 60.0)
    spin_until(executor, lambda: len(commander.truth) >= 31, 5.0)
    assert [fb.stamp_ns for fb in commander.feedback] == [k * 1_000_000 for k in range(301)]
    assert [t.stamp_ns for t in commander.truth] == [k * 10_000_000 for k in range(31)]
    assert plant.published_counts()[plant.resolve_topic_name("plant/ground_truth")] == 31


def test_plant_waits_for_a_late_peer_then_runs(namespace, executor):
    plant = make_plant(namespace, duration=0.05)
    executor.add_node(plant)
    spin_until(executor, lambda: False, 1.5)
    assert not plant.started and plant.plant.step_index == 0, "no step before peers exist"
    commander = ScriptedCommander(lambda t: (0.0, 0.0), namespace=namespace)
    executor.add_node(commander)
    assert spin_until(executor, lambda: plant.finished, 30.0)
    spin_until(executor, lambda: len(commander.feedback) >= 51, 5.0)
    assert [fb.stamp_ns for fb in commander.feedback] == [k * 1_000_000 for k in range(51)]


def test_missing_peer_at_start_is_a_clear_error(namespace, executor):
    plant = make_plant(namespace, startup_timeout=0.5)
    executor.add_node(plant)
    with pytest.raises(PeerTimeoutError, match="voltage_command") as err:
        spin_until(executor, lambda: False, 10.0)
    assert "motors/feedback" in str(err.value)


class MacroGoesSilent(ScriptedCommander):
    """Answers both topics for the first 10 ms of plant time, then only the micro topic."""

    def _on_feedback(self, msg) -> None:
        if msg.header.stamp.nanosec < 10_000_000:
            super()._on_feedback(msg)
        else:
            self._micro.publish(Float64(data=0.0))


def test_a_peer_that_stops_answering_is_named(namespace, executor):
    plant = make_plant(namespace, peer_timeout=1.0, resend_period=0.2)
    commander = MacroGoesSilent(lambda t: (0.0, 0.0), namespace=namespace)
    executor.add_node(plant)
    executor.add_node(commander)
    with pytest.raises(PeerTimeoutError) as err:
        spin_until(executor, lambda: False, 30.0)
    assert "macro_motor/voltage_command" in str(err.value)
    assert "micro_motor/voltage_command" not in str(err.value)
    assert plant.plant.time == pytest.approx(0.010, abs=1e-12), "stopped at the silent sample"
    assert plant.stepping.resends >= 3, "the pending sample was re-sent while waiting"


def test_payload_mass_is_settable_at_run_time_and_bad_values_are_rejected(namespace, executor):
    plant = make_plant(namespace, payload_mass=0.35)
    executor.add_node(plant)
    ok = plant.set_parameters([Parameter("payload_mass", value=2.0)])[0]
    assert ok.successful and plant.plant.payload_mass == pytest.approx(2.0, abs=1e-12)
    for bad in (-1.0, 50.0, float("nan")):
        res = plant.set_parameters([Parameter("payload_mass", value=bad)])[0]
        assert not res.successful and "payload_mass" in res.reason and "range" in res.reason
        assert plant.plant.payload_mass == pytest.approx(2.0, abs=1e-12), "old value kept"
    res = plant.set_parameters([Parameter("control_period", value=0.002)])[0]
    assert not res.successful and "read-only" in res.reason


@pytest.mark.parametrize(
    ("name", "value", "fragment"),
    [
        ("electrical_model", "capacitive", "electrical_model"),
        ("control_period", -0.001, "control_period"),
        ("initial_link_angle", 4.0, "initial_link_angle: InitialConditions.link_angle = 4.0"),
        ("mode", "fast", "mode"),
        ("counts_per_turn", 0, "counts_per_turn"),
    ],
)
def test_bad_start_parameters_name_the_parameter(namespace, name, value, fragment):
    with pytest.raises(ParameterError, match=fragment):
        make_plant(namespace, **{name: value})


def test_parameter_types_a_whole_number_is_a_float_and_a_wrong_type_is_named(namespace):
    plant = make_plant(namespace, payload_mass=1, control_period=0.002)  # `payload_mass:=1`
    assert plant.plant.payload_mass == 1.0 and isinstance(plant.plant.payload_mass, float)
    res = plant.set_parameters([Parameter("payload_mass", value=2)])[0]  # ros2 param set .. 2
    assert res.successful and plant.plant.payload_mass == 2.0
    for bad in ("heavy", True):
        res = plant.set_parameters([Parameter("payload_mass", value=bad)])[0]
        assert not res.successful
        assert (
            "payload_mass" in res.reason and repr(bad) in res.reason and "[0.0, 5.0]" in res.reason
        )
        assert plant.plant.payload_mass == 2.0, "old value kept"
    plant.destroy_node()
    for name, value, fragment in [
        ("payload_mass", "heavy", "payload_mass must be a number"),
        ("seed", -3, "seed = -3 must be an integer >= 0"),
        ("seed", 1.5, "seed = 1.5 must be a whole number"),
        ("mode", 3, "mode must be a string"),
    ]:
        with pytest.raises(ParameterError, match=fragment):
            make_plant(namespace, **{name: value})


def test_realtime_mode_holds_commands_and_the_watchdog_zeroes_the_amplifiers(namespace, executor):
    plant = make_plant(namespace, mode="realtime", watchdog_timeout=0.05)
    commander = ScriptedCommander(lambda t: (2.0, 1.0), namespace=namespace)
    executor.add_node(plant)
    executor.add_node(commander)
    assert spin_until(executor, lambda: len(commander.feedback) > 200, 20.0)
    truth = plant.plant.ground_truth
    assert truth.micro_voltage_applied == pytest.approx(2.0, abs=1e-12)
    assert truth.macro_voltage_applied == pytest.approx(1.0, abs=1e-12)
    executor.remove_node(commander)
    commander.destroy_node()
    spin_until(executor, lambda: False, 0.5)
    truth = plant.plant.ground_truth
    assert plant.stepping.watchdog_trips == 1
    assert truth.micro_voltage_applied == 0.0 and truth.macro_voltage_applied == 0.0


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["-p", "control_period:=-1"], "control_period = -1.0 s is outside the valid range"),
        (["-p", "payload_mass:=heavy"], "payload_mass must be a number"),
        (["--bogus-flag"], "cannot start: UnknownROSArgsError"),
        (["-p", "faults:=[{kind: x}]"], "give lists and mappings in a --params-file"),
    ],
)
def test_a_bad_command_line_exits_2_with_the_reason(args, fragment):
    proc = subprocess.run(
        [sys.executable, "-m", "mm_sim.node.plant_node", "--ros-args", *args],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2 and fragment in proc.stderr, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr


def test_plant_process_with_a_bad_parameter_exits_2_naming_it():
    proc = subprocess.run(
        [sys.executable, "-m", "mm_sim.node.plant_node", "--ros-args", "-p", "payload_mass:=9.0"],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert "payload_mass = 9.0 kg is outside the valid range [0.0, 5.0]" in proc.stderr


def test_a_nan_command_applies_zero_volts_is_counted_and_the_run_goes_on(namespace, executor):
    plant = make_plant(namespace, duration=0.05)
    nan_at = 0.02

    def profile(t: float) -> tuple[float, float]:
        bad = abs(t - nan_at) < 1e-9
        return (float("nan") if bad else 40.0), (float("inf") if bad else 2.0)

    commander = ScriptedCommander(profile, namespace=namespace)
    executor.add_node(plant)
    executor.add_node(commander)
    assert spin_until(executor, lambda: plant.finished, 30.0)
    spin_until(executor, lambda: len(commander.truth) >= 51, 5.0)
    after_nan = next(g for g in commander.truth if g.stamp_ns == round((nan_at + 0.001) * 1e9))
    assert after_nan.micro_voltage_applied == 0.0 and after_nan.macro_voltage_applied == 0.0
    assert commander.truth[-1].micro_voltage_applied == pytest.approx(27.5, abs=1e-12)
    assert commander.truth[-1].macro_voltage_applied == pytest.approx(2.0, abs=1e-12)
    assert plant.plant.micro_amplifier.status.invalid_commands == 1
    assert plant.plant.macro_amplifier.status.invalid_commands == 1
    assert plant.plant.micro_amplifier.status.clamped_commands == 49


def test_each_burst_of_bad_commands_is_logged_once_per_motor(namespace, executor, capfd):
    """A NaN burst on the micro and a clamped one on the macro, 20 ms of plant time apart:
    one line each (and one when the micro's commands are valid again), not one per command."""
    plant = make_plant(namespace, duration=0.2)

    def profile(t: float) -> tuple[float, float]:
        micro = float("nan") if 0.050 <= t < 0.080 else 1.0
        macro = 100.0 if 0.100 <= t < 0.120 else 1.0
        return micro, macro

    commander = ScriptedCommander(profile, namespace=namespace)
    executor.add_node(plant)
    executor.add_node(commander)
    assert spin_until(executor, lambda: plant.finished, 30.0)
    err = capfd.readouterr().err
    assert err.count("micro command nan V: 0 V applied") == 1
    assert err.count("micro commands valid again after 30 invalid") == 1
    assert err.count("macro command 100.0 V: clamped to the supply") == 1
    assert plant.plant.micro_amplifier.status.invalid_commands == 30
    assert plant.plant.macro_amplifier.status.clamped_commands == 20
