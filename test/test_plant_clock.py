"""Plant time of a stamp (``mm_msgs_py.plant_clock``): what log lines and verdicts name.

In real time the stamps are wall-clock (epoch) times; a node learns the plant's t = 0 from
``plant/diagnostics`` and says ``plant t=...``, never the epoch. In lockstep (sim time) the
stamps are plant time already."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from mm_msgs_py import topics
from mm_msgs_py.messages import diagnostics_cdr
from mm_msgs_py.plant_clock import time_origin_from_diagnostics_cdr


@pytest.mark.parametrize("origin", [0, 12, 1_798_035_196_912_345_678])
@pytest.mark.parametrize("pad", ["", "a", "ab", "abc"])  # every alignment of the value
def test_the_time_origin_is_read_from_diagnostics_bytes_as_a_decode_reads_it(origin, pad):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    report = SimpleNamespace(
        name="mm_plant: timing" + pad,
        level=0,
        message="ok",
        values={"x" + pad: 1.5, topics.TIME_ORIGIN_KEY: origin, "after": "time_origin_ns"},
    )
    data = diagnostics_cdr(7, [report])
    decoded = deserialize_message(data, DiagnosticArray).status[0].values
    assert int({kv.key: kv.value for kv in decoded}[topics.TIME_ORIGIN_KEY]) == origin
    assert time_origin_from_diagnostics_cdr(data) == origin


def test_diagnostics_without_an_origin_give_none():
    report = SimpleNamespace(name="x", level=0, message=topics.TIME_ORIGIN_KEY, values={"a": 1})
    assert time_origin_from_diagnostics_cdr(diagnostics_cdr(7, [report])) is None
    assert time_origin_from_diagnostics_cdr(b"") is None


def test_a_real_time_plants_stamps_are_named_in_plant_time_not_epoch_time(executor, namespace):
    """A real-time plant and a planner on the wall clock: once the planner heard the plant's
    diagnostics, a feedback stamp (an epoch time) reads as the plant's own time, within one
    control period of ``plant.time``."""
    from rclpy.parameter import Parameter
    from ros_helpers import spin_until

    from mm_control.nodes.planner_node import PlannerNode
    from mm_sim.node.plant_node import PlantNode

    plant = PlantNode(
        namespace=namespace, parameter_overrides=[Parameter("mode", value="realtime")]
    )
    planner = PlannerNode(namespace=namespace)  # use_sim_time false: the wall clock
    executor.add_node(plant)
    executor.add_node(planner)
    clock = planner.plant_clock
    assert clock.origin_ns is None
    assert spin_until(executor, lambda: clock.origin_ns is not None, 20.0)
    assert spin_until(executor, lambda: planner._latest_feedback_ns is not None, 20.0)
    assert clock.origin_ns == plant.stepping.time_origin_ns > 10**18  # an epoch time [ns]
    stamp = plant.stepping.time_origin_ns + plant.plant.stamp_ns
    t = clock.seconds(stamp)
    assert t == pytest.approx(plant.plant.time, abs=1e-9)
    assert 0.0 <= t < 60.0
    assert clock.describe(stamp) == f"plant t={plant.plant.time:.3f} s"
    # the planner's own clock (wall time) as plant time: since sample 0, not since 1970
    now = clock.seconds(planner.get_clock().now().nanoseconds)
    assert now is not None and 0.0 <= now - plant.plant.time < 5.0


def test_a_sim_time_node_takes_its_stamps_as_plant_time(executor, namespace):
    from rclpy.parameter import Parameter

    from mm_control.nodes.planner_node import PlannerNode

    planner = PlannerNode(
        namespace=namespace, parameter_overrides=[Parameter("use_sim_time", value=True)]
    )
    executor.add_node(planner)
    assert planner.plant_clock.origin_ns == 0
    assert planner.plant_clock.describe(3_051_000_000) == "plant t=3.051 s"


def test_before_the_origin_is_heard_a_wall_clock_stamp_is_not_called_plant_time(
    executor, namespace
):
    from mm_control.nodes.planner_node import PlannerNode

    planner = PlannerNode(namespace=namespace)
    executor.add_node(planner)
    clock = planner.plant_clock
    wall = planner.get_clock().now().nanoseconds
    assert clock.seconds(wall) is None and clock.describe(wall).startswith("stamp t=")
    # stamps far from the wall clock are plant time from 0 (lockstep seen on the wall clock)
    assert clock.seconds(2_500_000_000) == pytest.approx(2.5, abs=1e-12)
    assert not math.isnan(clock.seconds(0))
