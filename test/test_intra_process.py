"""The intra-process bus: per-sample messages between the nodes of one process.

Order and budget on the bus alone; then real nodes: a subscriber outside the bus still gets
every message over the middleware, a sim-time node's clock follows the bus's ``/clock``, and
a lockstep graph gives the same physics on the bus as over the middleware.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mm_msgs_py import intra_process, topics
from mm_msgs_py.cdr import clock_cdr, float64_cdr, float64_from_cdr
from mm_msgs_py.intra_process import IntraProcess


class FakePublisher:
    """What LocalPublisher needs of an rclpy publisher (the bus logic without ROS)."""

    def __init__(self, topic_name: str, outside: int = 0) -> None:
        self.topic_name = topic_name
        self.outside = outside
        self.sent: list[bytes] = []

    def get_subscription_count(self) -> int:
        return self.outside

    def publish(self, data: bytes) -> None:
        self.sent.append(data)


def test_messages_a_callback_publishes_are_delivered_after_the_current_one_in_order():
    bus = IntraProcess()
    seen: list[tuple[str, float]] = []
    ping = intra_process.LocalPublisher(bus, FakePublisher("/ping"))
    pong = intra_process.LocalPublisher(bus, FakePublisher("/pong"))
    depth = [0, 0]  # (current, deepest) nesting of callbacks

    def on_ping(data: bytes) -> None:
        depth[0] += 1
        depth[1] = max(depth)
        value = float64_from_cdr(data)
        seen.append(("ping", value))
        if value < 500:
            pong.publish(float64_cdr(value + 1))
        depth[0] -= 1

    def on_pong(data: bytes) -> None:
        value = float64_from_cdr(data)
        seen.append(("pong", value))
        ping.publish(float64_cdr(value + 1))

    bus.subscribe(None, "/ping", on_ping)
    bus.subscribe(None, "/pong", on_pong)
    ping.publish(float64_cdr(0.0))
    bus.flush()
    assert [v for _, v in seen] == [float(i) for i in range(501)]  # none lost, in order
    assert [k for k, _ in seen[:4]] == ["ping", "pong", "ping", "pong"]
    assert depth[1] == 1  # no callback ran inside another: a FIFO, not recursion
    assert not bus.backlog and bus.delivered == 501


def test_a_drain_stops_after_its_budget_and_says_so_then_resumes_where_it_stopped():
    bus = IntraProcess()
    woken: list[int] = []
    bus.on_backlog.append(lambda: woken.append(1))
    pub = intra_process.LocalPublisher(bus, FakePublisher("/loop"))
    got: list[float] = []

    def on_loop(data: bytes) -> None:  # an endless lockstep: each message makes the next
        value = float64_from_cdr(data)
        got.append(value)
        pub.publish(float64_cdr(value + 1))

    bus.subscribe(None, "/loop", on_loop)
    pub.publish(float64_cdr(0.0))  # returns: the drain ran out of its budget
    assert bus.backlog and woken == [1]
    first = len(got)
    assert first > 10
    bus.resume()
    assert len(got) > first and got == [float(i) for i in range(len(got))]


def test_a_tap_hears_what_a_delivery_would_in_the_same_order_until_it_ends():
    bus = IntraProcess()
    ping = intra_process.LocalPublisher(bus, FakePublisher("/ping"))
    pong = intra_process.LocalPublisher(bus, FakePublisher("/pong"))
    delivered: list[tuple[str, float]] = []  # what a callback subscription of both hears
    log: list[tuple[int, object, bytes]] = []

    def on_ping(data: bytes) -> None:
        delivered.append(("ping", float64_from_cdr(data)))
        if float64_from_cdr(data) < 50:
            pong.publish(float64_cdr(float64_from_cdr(data) + 1))
            pong.publish(float64_cdr(-1.0))  # two in one callback

    def on_pong(data: bytes) -> None:
        delivered.append(("pong", float64_from_cdr(data)))
        if float64_from_cdr(data) >= 0:
            ping.publish(float64_cdr(float64_from_cdr(data) + 1))

    bus.subscribe(None, "/ping", on_ping)
    bus.subscribe(None, "/pong", on_pong)
    taps = [
        bus.subscribe(None, t, lambda data: None, tap=(log, t[1:])) for t in ("/ping", "/pong")
    ]
    ping.publish(float64_cdr(0.0))
    bus.flush()
    heard = [(label, float64_from_cdr(data)) for _, label, data in log]
    assert len(heard) == len(delivered) > 70 and heard == delivered  # the same sequence
    assert all(a[0] <= b[0] for a, b in itertools.pairwise(log))  # times in order
    assert len(bus.readers("/ping")) == 1  # (the callback subscription: its own list)
    for tap in taps:
        tap.end_tap()
    ping.publish(float64_cdr(100.0))
    bus.flush()
    assert len(log) == len(heard) and delivered[-1] == ("ping", 100.0)
    taps[0].destroy()  # (a tap that ended unsubscribes cleanly)
    assert bus.taps("/ping") == [] and len(bus.readers("/ping")) == 1


class EveryThird(intra_process.SparseTap):
    def __init__(self) -> None:
        self.offered: list[float] = []

    def offer(self, data: bytes) -> None:
        self.offered.append(float64_from_cdr(data))
        self.skip = 2


def test_a_sparse_tap_is_offered_the_messages_its_skip_lets_through_until_it_ends():
    bus = IntraProcess()
    pub = intra_process.LocalPublisher(bus, FakePublisher("/truth"))
    tap = EveryThird()
    sub = bus.subscribe(None, "/truth", lambda data: None, tap=(tap, None))
    assert bus.sparse_taps("/truth") == [(tap, None)] and bus.taps("/truth") == []
    for k in range(10):
        pub.publish(float64_cdr(float(k)))
    assert tap.offered == [0.0, 3.0, 6.0, 9.0]
    sub.end_tap()
    pub.publish(float64_cdr(10.0))
    assert tap.offered[-1] == 9.0 and bus.sparse_taps("/truth") == []


def test_the_middleware_gets_a_message_only_when_a_subscriber_outside_the_bus_listens():
    bus = IntraProcess()
    lonely = FakePublisher("/a", outside=0)
    heard = FakePublisher("/b", outside=1)
    local = []
    bus.subscribe(None, "/a", local.append)
    a = intra_process.LocalPublisher(bus, lonely)
    b = intra_process.LocalPublisher(bus, heard)
    for i in range(3):
        a.publish(float64_cdr(i))
        b.publish(float64_cdr(i))
    assert lonely.sent == [] and len(local) == 3
    assert [float64_from_cdr(d) for d in heard.sent] == [0.0, 1.0, 2.0]


@pytest.fixture
def bus_nodes(ros, namespace):
    from rclpy.node import Node

    made: list = []

    def make(*args, **kwargs):
        node = Node(*args, namespace=namespace, **kwargs)
        made.append(node)
        return node

    yield make
    for node in made:
        node.destroy_node()


def test_an_outside_subscriber_gets_every_sample_a_bus_publisher_sends(bus_nodes):
    from rclpy.executors import SingleThreadedExecutor
    from ros_helpers import spin_until
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from mm_msgs_py.qos import qos_for

    topic = topics.MICRO_VOLTAGE_COMMAND
    with intra_process.enabled():
        sender = bus_nodes("bus_sender")
        pub = intra_process.sample_publisher(sender, Float64, topic, qos_for(topic))
        receiver = bus_nodes("bus_receiver")
        inside: list[float] = []
        sub = intra_process.sample_subscription(
            receiver, Float64, topic, lambda d: inside.append(float64_from_cdr(d)), qos_for(topic)
        )
        # a topic that is not per-sample stays on the middleware
        other = intra_process.sample_subscription(
            receiver, JointState, "not_a_sample_topic", lambda d: None, qos_for(topic)
        )
    assert isinstance(pub, intra_process.LocalPublisher)
    assert isinstance(sub, intra_process.LocalSubscription)
    assert not isinstance(other, intra_process.LocalSubscription)
    # the bus subscription keeps its reader in the ROS graph, as when the node runs alone
    assert {s.topic_name for s in receiver.subscriptions} == {
        sub.topic_name,
        other.topic_name,
    }
    outsider = bus_nodes("outside_listener")  # made outside the bus: a DDS subscription
    outside: list[float] = []
    outsider.create_subscription(Float64, topic, lambda m: outside.append(m.data), qos_for(topic))
    ex = SingleThreadedExecutor()
    ex.add_node(outsider)
    ex.add_node(receiver)  # (what its graph reader takes runs here)
    # the bus subscription's own reader and the outsider
    assert spin_until(ex, lambda: pub.get_subscription_count() == 2, 15.0)
    for i in range(50):
        pub.publish(float64_cdr(float(i)))
    assert spin_until(ex, lambda: len(outside) >= 50, 10.0)
    spin_until(ex, lambda: False, 0.3)  # (a duplicate over the middleware would land now)
    # each message once inside (over the bus, not again from the middleware), all outside
    assert inside == outside == [float(i) for i in range(50)]
    for node in (outsider, receiver):
        ex.remove_node(node)
    ex.shutdown()


def test_a_bus_subscription_hears_another_process_when_this_one_has_no_publisher(bus_nodes):
    from rclpy.executors import SingleThreadedExecutor
    from ros_helpers import spin_until
    from std_msgs.msg import Float64

    from mm_msgs_py.qos import qos_for

    topic = topics.MASS_ESTIMATE
    with intra_process.enabled():
        listener = bus_nodes("bus_listener")
        heard: list[float] = []
        intra_process.sample_subscription(
            listener, Float64, topic, lambda d: heard.append(float64_from_cdr(d)), qos_for(topic)
        )
    elsewhere = bus_nodes("plain_publisher")  # not on the bus: stands for another process
    pub = elsewhere.create_publisher(Float64, topic, qos_for(topic))
    ex = SingleThreadedExecutor()
    ex.add_node(listener)
    assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 15.0)
    for i in range(20):  # (one at a time: the topic's queue keeps the last few)
        pub.publish(Float64(data=float(i)))
        assert spin_until(ex, lambda i=i: len(heard) > i, 10.0)
    assert heard == [float(i) for i in range(20)]
    ex.remove_node(listener)
    ex.shutdown()


def test_a_sim_time_node_on_the_bus_follows_the_bus_clock_without_its_own_subscription(
    bus_nodes,
):
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock

    from mm_msgs_py.qos import publisher_qos_for

    with intra_process.enabled() as bus:
        plant = bus_nodes("bus_clock_source")
        clock_pub = intra_process.sample_publisher(
            plant, Clock, topics.CLOCK, publisher_qos_for(topics.CLOCK)
        )
        follower = bus_nodes(
            "bus_clock_follower", parameter_overrides=[Parameter("use_sim_time", value=True)]
        )

    def clock_readers():
        return [s for s in follower.subscriptions if s.topic_name == topics.CLOCK]

    assert len(clock_readers()) == 1 and not clock_readers()[0].raw  # rclpy's TimeSource's
    assert bus.follow_clock(follower)
    # in its place a raw reader (for a /clock from elsewhere); the bus sets the clock
    assert len(clock_readers()) == 1 and clock_readers()[0].raw
    assert not bus.follow_clock(follower)  # (once)
    assert not bus.follow_clock(plant)  # not on sim time: nothing to do
    for ns in (1_000_000, 2_500_000_000, 7_000_000_123):
        clock_pub.publish(clock_cdr(ns))
        assert follower.get_clock().now().nanoseconds == ns


def test_a_lockstep_graph_on_the_bus_gives_the_physics_it_gives_over_the_middleware(
    ros, namespace
):
    from mm_control.runs.graph import run_graph
    from mm_control.runs.scenarios import chapter5_move

    scenario = chapter5_move(0.8, hold=0.2)
    on_bus = run_graph(scenario, namespace=namespace + "_bus", intra_process=True)
    over_dds = run_graph(scenario, namespace=namespace + "_dds", intra_process=False)
    assert len(on_bus.t) == len(over_dds.t) >= 990  # (1 kHz for 1 s)
    # the same samples answered with the same commands, in the same order: the same run
    for signal in ("t", "phi", "a", "voltages", "currents", "m_hat"):
        np.testing.assert_array_equal(getattr(on_bus, signal), getattr(over_dds, signal))


@pytest.mark.parametrize("budget", [intra_process.BUDGET, math.inf], ids=["2ms", "unbounded"])
def test_the_plants_diagnostics_count_every_sample_before_theirs_however_long_a_drain(
    ros, namespace, budget
):
    """A sample published outside a drain (the runner releasing one held for a plan) runs
    the next samples inside its publish: the plant counts each sample before publishing it,
    so the diagnostics of sample k say k samples and k feedback messages went out before it,
    in every run (the recorded bag of a lockstep graph is the same bytes run after run)."""
    from mm_control.runs.graph import LockstepGraph
    from mm_control.runs.scenarios import chapter5_move

    graph = LockstepGraph(chapter5_move(0.5, hold=0.1), namespace=namespace)
    graph.bus.budget = budget  # unbounded: the whole run inside the first release
    plant = graph.plant
    seen: list[tuple[int, int, int]] = []
    publish = plant._publish_diagnostics

    def counted(stamp_ns: int) -> None:
        seen.append((plant.plant.step_index, plant.samples_published, plant.feedback_published))
        publish(stamp_ns)

    plant._publish_diagnostics = counted
    try:
        graph.run()
    finally:
        graph.shutdown()
    assert len(seen) >= 6  # every 0.1 s of plant time
    assert all(samples == k + 1 and feedback == k for k, samples, feedback in seen), seen
