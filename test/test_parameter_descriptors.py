"""What ``ros2 param describe`` shows of every node's parameters (description, range,
read-only), asked through the node's describe_parameters service as the CLI does, and the one
warning line an override naming no declared parameter gets (a typo: ``-p payload_mas:=1``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from ros_helpers import spin_until  # noqa: E402

from mm_control.bags.recorder_node import RecorderNode  # noqa: E402
from mm_control.laws.controller_config import default_config  # noqa: E402
from mm_control.laws.planner import PlannerLimits  # noqa: E402
from mm_control.nodes.balancing_node import BalancingNode  # noqa: E402
from mm_control.nodes.planner_node import PlannerNode  # noqa: E402
from mm_control.nodes.tracking_node import TrackingNode  # noqa: E402
from mm_msgs_py.dotted import flatten  # noqa: E402
from mm_msgs_py.parameters import is_ros_parameter, unknown_overrides  # noqa: E402
from mm_msgs_py.qos import STREAM_DEPTH_DOC, STREAM_DEPTH_RANGE  # noqa: E402
from mm_msgs_py.realtime_settings import DESCRIPTIONS  # noqa: E402
from mm_msgs_py.realtime_settings import PARAMETERS as REALTIME  # noqa: E402
from mm_msgs_py.units import Transmission  # noqa: E402
from mm_msgs_py.validation import spec_of  # noqa: E402
from mm_sim.model.params import InitialConditions, LinkParams, PlantParams  # noqa: E402
from mm_sim.model.plant_parameters import PARAMETERS, PHYSICS, RUNTIME_SETTABLE  # noqa: E402
from mm_sim.node.plant_node import PlantNode  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")
CONFIG = Path(__file__).resolve().parents[1] / "config"
INT64_MAX = 2**63 - 1


def described(executor, node) -> dict:
    """{name: descriptor} of every parameter of ``node`` but ROS's own, from its services."""
    client_node = Node("describe_client", namespace=node.get_namespace())
    executor.add_node(node)
    executor.add_node(client_node)
    try:
        client = AsyncParameterClient(client_node, node.get_fully_qualified_name())
        assert client.wait_for_services(timeout_sec=10.0)
        listed = client.list_parameters()
        assert spin_until(executor, listed.done, 10.0)
        names = [n for n in listed.result().result.names if not is_ros_parameter(n)]
        future = client.describe_parameters(names)
        assert spin_until(executor, future.done, 10.0)
        return {d.name: d for d in future.result().descriptors}
    finally:
        executor.remove_node(client_node)
        client_node.destroy_node()


def bounds(descriptor) -> tuple[float, float] | None:
    (r,) = list(descriptor.floating_point_range) or list(descriptor.integer_range) or [None]
    if r is None:
        return None
    assert r.step == 0
    return r.from_value, r.to_value


def spec_bounds(cls: type, name: str) -> tuple[float, float]:
    spec = spec_of(cls, name)
    return spec.low, spec.high


def test_the_plant_describes_every_parameter_and_only_payload_and_faults_are_settable(
    namespace, executor
):
    plant = PlantNode(namespace=namespace)
    d = described(executor, plant)
    assert sorted(d) == sorted([*PARAMETERS, *PHYSICS, *REALTIME, "stream_depth"])
    for name, descriptor in d.items():
        if name in REALTIME:  # thread_priority, ...: read-only, described
            assert descriptor.read_only and descriptor.description == DESCRIPTIONS[name], name
            continue
        if name == "stream_depth":  # the per-sample publishers' history
            assert descriptor.read_only and descriptor.description == STREAM_DEPTH_DOC
            assert bounds(descriptor) == STREAM_DEPTH_RANGE
            continue
        if name in PHYSICS:  # every physical parameter: read-only, with its field's range
            assert descriptor.read_only and bounds(descriptor) is not None, name
            continue
        assert descriptor.description == PARAMETERS[name][1]
        assert descriptor.read_only == (name not in RUNTIME_SETTABLE), name
        numeric = isinstance(PARAMETERS[name][0], (int, float)) and not isinstance(
            PARAMETERS[name][0], bool
        )
        assert (bounds(descriptor) is not None) == numeric, name
    assert not d["payload_mass"].read_only and not d["inject_fault"].read_only
    assert len(d["payload_mass"].floating_point_range) == 1  # (a float's range)
    assert bounds(d["payload_mass"]) == spec_bounds(InitialConditions, "payload_mass")
    assert bounds(d["initial_link_angle"]) == spec_bounds(InitialConditions, "link_angle")
    assert bounds(d["control_period"]) == spec_bounds(PlantParams, "control_period") == (1e-5, 0.1)
    assert len(d["counts_per_turn"].integer_range) == 1  # (a whole number's)
    assert bounds(d["counts_per_turn"]) == (1, 10_000_000)
    assert bounds(d["seed"]) == (0, INT64_MAX)
    assert bounds(d["thread_priority"]) == (0, 99)
    assert bounds(d["peer_timeout"]) == (0.0, float("inf"))
    assert d["peer_timeout"].additional_constraints == "> 0"
    assert d["mode"].additional_constraints == "one of lockstep, realtime"
    assert bounds(d["link.spring_stiffness"]) == spec_bounds(LinkParams, "spring_stiffness")
    assert "spring" in d["link.spring_stiffness"].description


def test_the_plant_still_names_its_own_reasons_after_the_descriptors(namespace, executor):
    plant = PlantNode(
        namespace=namespace, parameter_overrides=[Parameter("payload_mass", value=1)]
    )
    assert plant.plant.payload_mass == 1.0  # a whole number for a float: fine
    for bad in (9.0, float("nan"), 9):  # the plant's check, with the unit, not rclpy's
        res = plant.set_parameters([Parameter("payload_mass", value=bad)])[0]
        assert not res.successful
        assert res.reason.startswith(f"payload_mass = {bad!r} kg is outside the valid range")
    res = plant.set_parameters([Parameter("payload_mass", value="heavy")])[0]
    assert not res.successful and "[0.0, 5.0]" in res.reason
    assert plant.set_parameters([Parameter("payload_mass", value=4.0)])[0].successful
    res = plant.set_parameters([Parameter("seed", value=3)])[0]
    assert not res.successful and "read-only" in res.reason and "seed" in res.reason
    plant.destroy_node()


@pytest.mark.parametrize("node_class", [TrackingNode, BalancingNode])
def test_the_controllers_describe_their_config_and_all_of_it_is_read_only(
    namespace, executor, node_class
):
    node = node_class(namespace=namespace)
    d = described(executor, node)
    config = flatten(default_config())
    assert set(config) | {"control_period", "counts_per_turn", "max_feedback_age"} <= set(d)
    for name, descriptor in d.items():
        assert descriptor.description, name
        assert descriptor.read_only, name
        value = config.get(name)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            assert bounds(descriptor) is not None, name
    assert bounds(d["tracking.gains.kp"]) == (0.0, 1e7)
    assert list(d["tracking.gains.kp"].floating_point_range)
    assert list(d["measurement.resync_after"].integer_range), "a whole-number field"
    assert bounds(d["control_period"]) == (1e-5, 0.1)
    assert bounds(d["max_feedback_age"]) == (0.0, 10.0)
    assert bounds(d["counts_per_turn"]) == spec_bounds(Transmission, "counts_per_turn")
    assert bounds(d["law"]) is None
    assert not node.describe_parameter("use_sim_time").read_only  # ROS's own: settable
    assert node.set_parameters([Parameter("use_sim_time", value=True)])[0].successful


def test_the_planner_and_the_recorder_describe_theirs(namespace, executor, tmp_path):
    planner = PlannerNode(namespace=namespace)
    d = described(executor, planner)
    assert set(d) == set(flatten(PlannerLimits())) | {"counts_per_turn"}
    assert all(x.read_only and x.description for x in d.values())
    for name in flatten(PlannerLimits()):
        assert bounds(d[name]) == spec_bounds(PlannerLimits, name), name
    recorder = RecorderNode(
        namespace=namespace, parameter_overrides=[Parameter("output", value=str(tmp_path / "b"))]
    )
    try:
        d = described(executor, recorder)
        assert all(x.read_only and x.description for x in d.values())
        assert bounds(d["queue_depth"]) == (1, INT64_MAX)
        assert bounds(d["chunk_period"]) == (0.0, float("inf"))
        assert bounds(d["output"]) is None and bounds(d["topics"]) is None
        res = recorder.set_parameters([Parameter("queue_depth", value=10)])[0]
        assert not res.successful and "read-only" in res.reason
    finally:
        executor.remove_node(recorder)
        recorder.destroy_node()


@pytest.mark.parametrize(
    ("node_class", "config_file"),
    [
        (PlantNode, "plant.yaml"),
        (TrackingNode, "controllers.yaml"),
        (BalancingNode, "controllers.yaml"),
        (TrackingNode, "report_chapter5.yaml"),
        (BalancingNode, "report_chapter5.yaml"),
    ],
)
def test_the_shipped_parameter_files_name_only_declared_parameters(
    namespace, node_class, config_file
):
    node = node_class(
        namespace=namespace,
        cli_args=["--ros-args", "--params-file", str(CONFIG / config_file)],
        # ROS's own are never unknown
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("qos_overrides./clock.publisher.depth", value=5),
        ],
    )
    try:
        assert unknown_overrides(node) == []
    finally:
        node.destroy_node()


def test_an_unknown_override_in_process_is_found(namespace):
    plant = PlantNode(
        namespace=namespace,
        parameter_overrides=[Parameter("payload_mas", value=1), Parameter("zz", value=True)],
    )
    assert unknown_overrides(plant) == ["payload_mas", "zz"]
    plant.destroy_node()


def test_an_unknown_override_gets_one_warning_line_naming_it_and_the_node():
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mm_sim.node.plant_node",
            "--ros-args",
            "-r",
            f"__ns:=/typo_{os.getpid()}",
            "-p",
            "payload_mas:=1",
            "-p",
            "duration:=0.01",
        ],
        env=dict(os.environ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 30.0
        while not any("mm_plant up" in line for line in lines):  # (it waits for its peers)
            assert proc.poll() is None, "".join(lines)
            assert time.monotonic() < deadline, "".join(lines)
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10.0) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    reader.join(timeout=5.0)
    warned = [line for line in lines if "unknown parameter" in line]
    assert len(warned) == 1, "".join(lines)
    assert "[WARN]" in warned[0] and "mm_plant" in warned[0]
    assert "ignored: payload_mas (did you mean payload_mass?)" in warned[0]
    assert "duration" not in warned[0].split(";")[0]  # (a declared one is not named)
