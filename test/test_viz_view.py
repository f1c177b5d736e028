"""``mm_arm view``: a Foxglove WebSocket client gets the scene, from a bag and live.

The client (``viz_helpers.FoxgloveClient``, the ``websockets`` library) subscribes to
``viz/scene`` as Foxglove does; each message it receives is the MarkerArray's CDR, and the
link angle it shows is the ground truth at its stamp: from a bag (the bag's), and live from a
lockstep graph running in this process (the graph's), while the link moves through a step.
"""

from __future__ import annotations

import math
import threading
import time

import pytest

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
pytest.importorskip("visualization_msgs")

from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from visualization_msgs.msg import MarkerArray
from viz_helpers import ROOT, FoxgloveClient, record_step_run

from mm_control.runs.graph import LockstepGraph
from mm_control.runs.scenario_file import load_scenario
from mm_control.viewer.server import BagServer, LiveServer, read_bag
from mm_control.viewer.snapshot import scene_png
from mm_sim.node.viz_node import VizNode
from mm_sim.viz.scene import angle_of_orientation


def link_angles(client: FoxgloveClient, topic: str) -> dict[int, float]:
    """stamp [ns] -> the link marker's angle [rad] of every scene the client received."""
    out = {}
    for t, _, data in client.received:
        if t != topic:
            continue
        link = next(m for m in deserialize_message(data, MarkerArray).markers if m.ns == "link")
        q = link.pose.orientation
        out[link.header.stamp.sec * 10**9 + link.header.stamp.nanosec] = angle_of_orientation(
            (q.x, q.y, q.z, q.w)
        )
    return out


def wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.02)
    return predicate()


def test_a_bag_served_to_a_websocket_client_gives_its_scene_in_order(tmp_path):
    bag = record_step_run(tmp_path)
    server = BagServer(bag, port=0, speed=4.0)  # (port 0: any free one; loopback)
    client = FoxgloveClient(server.port, {"/viz/scene"})
    try:
        assert client.subscribed.wait(10.0), client.error
        player = threading.Thread(target=server.run, daemon=True)
        player.start()
        messages, _ = read_bag(bag)
        n_scene = sum(topic == "/viz/scene" for _, topic, _ in messages)
        assert wait(lambda: len(client.received) >= n_scene, 30.0), len(client.received)
    finally:
        client.close()
        server.stop()
    assert client.channels["/viz/scene"]["schemaName"] == "visualization_msgs/msg/MarkerArray"
    assert client.channels["/viz/scene"]["encoding"] == "cdr"
    angles = link_angles(client, "/viz/scene")
    truth = {}
    for _, topic, data in messages:
        if topic == "/plant/ground_truth":
            from sensor_msgs.msg import JointState

            msg = deserialize_message(data, JointState)
            truth[msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec] = msg.position[0]
    assert len(angles) == n_scene
    assert all(abs(phi - truth[stamp]) < 1e-6 for stamp, phi in angles.items())
    log_times = [log for _, log, _ in client.received]
    assert log_times == sorted(log_times)


def test_the_live_view_streams_the_scene_of_a_running_graph(ros, namespace, tmp_path):
    live = LiveServer(namespace, port=0)
    executor = SingleThreadedExecutor()
    executor.add_node(live.node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    topic = f"{namespace}/viz/scene"
    client = FoxgloveClient(live.port, {topic})
    spec = load_scenario(ROOT / "config" / "scenarios" / "step_5deg.yaml")
    viz: list[VizNode] = []

    def make_viz() -> VizNode:
        viz.append(VizNode(namespace=namespace))
        return viz[0]

    graph = LockstepGraph(
        spec.scenario,
        params_file=str(spec.controller_config),
        namespace=namespace,
        plant_overrides=spec.plant_overrides,
        extra_nodes=[make_viz],
    )
    try:
        assert client.subscribed.wait(15.0), client.error
        # (the scene reaches the live node only once it is matched: discovery, ~3 s)
        assert wait(lambda: viz[0]._scene_pub.get_subscription_count() >= 1, 20.0)
        result = graph.run()
        # (a live view may drop a frame: the scene's QoS keeps the last 10, and the lockstep
        # graph runs several times faster than real time; every frame it shows is checked)
        assert wait(lambda: len(link_angles(client, topic)) >= 0.9 * viz[0].published, 10.0)
    finally:
        graph.shutdown()
        client.close()
        stop.set()
        spinner.join(5.0)
        executor.remove_node(live.node)
        live.stop()
        executor.shutdown()
    angles = link_angles(client, topic)
    assert viz[0].published >= 100  # 3.5 s at 30 Hz
    assert 0.9 * viz[0].published <= len(angles) <= viz[0].published
    truth = dict(zip((round(t * 1e9) for t in result.t), result.phi, strict=True))
    compared = [(phi, truth[stamp]) for stamp, phi in angles.items() if stamp in truth]
    assert len(compared) >= len(angles) - 1
    assert all(abs(a - b) < 1e-6 for a, b in compared)
    phis = [phi for phi, _ in compared]
    assert max(phis) - min(phis) > math.radians(4.0)  # it followed the 5 deg step
    # what a viewer would show of the last one (docs/visualisation.md's figure is made so)
    last = deserialize_message(client.received[-1][2], MarkerArray)
    assert scene_png(last, tmp_path / "scene.png").stat().st_size > 10_000


def test_the_bag_player_plays_by_log_time_at_its_speed_and_seeks_with_the_latched_topics():
    from mm_control.viewer.server import BagPlayer

    s = 1_000_000_000
    messages = [(k * s, "/viz/scene", b"%d" % k) for k in range(10)]
    messages.append((3 * s + 1, "/robot_description", b"urdf"))
    player = BagPlayer(messages, speed=2.0)
    due, seeked = player.advance(1.0)  # 1 s of wall at 2x: plant 0..2 s
    assert [t for t, _, _ in due] == [0, s, 2 * s] and not seeked
    player.seek(6 * s)
    due, seeked = player.advance(0.0)
    assert seeked and [t for t, _, _ in due] == [6 * s]
    assert player.latched_before(("/robot_description",)) == [
        (3 * s + 1, "/robot_description", b"urdf")
    ]
    player.playing = False
    assert player.advance(10.0) == ([], False)  # paused: nothing, the cursor stays
    player.playing = True
    due, _ = player.advance(10.0)
    assert [t for t, _, _ in due] == [7 * s, 8 * s, 9 * s] and player.ended
