"""The 3-D scene in a recorded run: ``mm_viz``'s markers and joint states are the ground truth.

``mm_msgs_py.marker_cdr`` writes the bytes rclpy would (its messages decode to the same
fields); a lockstep run recorded as ``mm_arm run`` records it holds a MarkerArray, joint states
and the URDF, every channel ROS 2 CDR with a ros2msg schema, and at every scene stamp the
link's pose is the ground-truth angle (1e-6 rad) and the nut's position the ground-truth nut.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from viz_helpers import record_step_run

pytest.importorskip("visualization_msgs")

from geometry_msgs.msg import Point
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from visualization_msgs.msg import Marker, MarkerArray

from mm_msgs_py.marker_cdr import MarkerArrayCdr, marker_array_cdr
from mm_sim.model.params import PlantParams
from mm_sim.node.viz_node import InstantPicker
from mm_sim.viz.scene import (
    FRAME,
    JointGeometry,
    JointScene,
    SceneState,
    angle_of_orientation,
)


class CountingPicker(InstantPicker):
    """The picker, counting what it is offered."""

    offered = 0

    def offer(self, data: bytes) -> None:
        self.offered += 1
        super().offer(data)


def replace_link(params: PlantParams, **changes: float) -> PlantParams:
    return replace(params, link=replace(params.link, **changes))


def rclpy_marker_array(stamp_ns: int, shapes) -> MarkerArray:
    out = MarkerArray()
    for s in shapes:
        m = Marker(ns=s.ns, id=s.id, type=s.kind, text=s.text)
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        m.header.frame_id = FRAME
        p, q = m.pose.position, m.pose.orientation
        p.x, p.y, p.z = s.position
        q.x, q.y, q.z, q.w = s.orientation
        m.scale.x, m.scale.y, m.scale.z = s.scale
        m.color.r, m.color.g, m.color.b, m.color.a = s.color
        m.points = [Point(x=x, y=y, z=z) for x, y, z in s.points]
        out.markers.append(m)
    return out


@pytest.mark.parametrize(
    "state",
    [
        SceneState(1_500_000_000, 1.2, 0.18, 30.0, 2.0, 1.21, 1.9, False),
        SceneState(7, 0.3, 0.05, -3.0, 0.35, math.nan, math.nan, True),  # no ghost, odd text
        SceneState(123_456_789_012, 2.9, 0.25, 300.0, 1.0, 2.9, 1.234, False),
    ],
)
def test_the_marker_array_bytes_are_what_rclpy_makes_of_the_same_markers(state):
    scene = JointScene(JointGeometry.from_params(PlantParams()))
    shapes = scene.shapes(state)
    ours = marker_array_cdr(state.stamp_ns, FRAME, shapes)
    # (mm_viz's encoder: the static markers' bytes written once, their stamps set each time)
    cached = MarkerArrayCdr(FRAME, scene.static)
    cached.encode(0, scene.moving(state))
    assert cached.encode(state.stamp_ns, scene.moving(state)) == ours
    expected = rclpy_marker_array(state.stamp_ns, shapes)
    # (rclpy leaves its padding bytes unset: the layout is compared by length and fields)
    assert len(ours) == len(serialize_message(expected))
    # (float32 colours: compared as rclpy reads its own bytes back)
    assert deserialize_message(ours, MarkerArray) == deserialize_message(
        serialize_message(expected), MarkerArray
    )


def test_mm_viz_s_one_pack_scene_bytes_are_the_general_encoder_s_to_the_bit():
    from mm_sim.viz.scene_cdr import SceneCdr

    rng = np.random.default_rng(7)
    for params in (PlantParams(), replace_link(PlantParams(), link_length=0.8)):
        scene = JointScene(JointGeometry.from_params(params))
        general, fast = MarkerArrayCdr(FRAME, scene.static), SceneCdr(scene)
        states = [
            SceneState(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False),  # (signed zeros)
            SceneState(7, -0.0, -0.0, -0.0, 0.35, math.nan, math.nan, True),
            *(
                SceneState(
                    int(rng.integers(0, 10**12)),
                    float(rng.uniform(-3.2, 3.2)),
                    float(rng.uniform(-0.05, 0.3)),
                    float(rng.uniform(-400, 400)),
                    float(rng.uniform(0, 5)),
                    float(rng.uniform(-3, 3)) if k % 3 else math.nan,
                    float(rng.uniform(-1, 6)) if k % 4 else math.nan,
                    bool(k % 2),
                )
                for k in range(200)
            ),
        ]
        for state in states:
            expected = general.encode(state.stamp_ns, scene.moving(state))
            assert fast.encode(state) == expected, state


@pytest.fixture(scope="module")
def recorded_run(tmp_path_factory) -> Path:
    """``mm_arm run`` of the 5 deg step (to 2.2 s: the step at 1.5 s seen to its end)."""
    return record_step_run(tmp_path_factory.mktemp("viz_run"))


def read_topics(bag: Path, names: set[str]) -> dict[str, list]:
    out: dict[str, list] = {n: [] for n in names}
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in names]
        for conn, log_ns, raw in reader.messages(connections=conns):
            out[conn.topic].append((log_ns, reader.deserialize(raw, conn.msgtype)))
    return out


def stamp(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_the_scene_in_the_bag_is_the_ground_truth_at_the_same_stamps(recorded_run):
    got = read_topics(
        recorded_run,
        {"/viz/scene", "/joint_states", "/robot_description", "/plant/ground_truth"},
    )
    truth = {stamp(m): m for _, m in got["/plant/ground_truth"]}
    scenes = [m for _, m in got["/viz/scene"]]
    # 30 instants a second of plant time over 2.2 s (the first at 0)
    assert 64 <= len(scenes) <= 67, len(scenes)
    moved = 0.0
    for array in scenes:
        markers = {m.ns: m for m in array.markers}
        t = stamp(markers["link"])
        assert all(stamp(m) == t for m in array.markers)
        gt = truth[t]
        phi, a = gt.position[gt.name.index("link")], gt.position[gt.name.index("nut")]
        q = markers["link"].pose.orientation
        assert abs(angle_of_orientation((q.x, q.y, q.z, q.w)) - phi) < 1e-6
        assert abs(markers["nut"].pose.position.z - a) < 1e-9
        assert markers["link"].header.frame_id == FRAME
        moved = max(moved, abs(phi - math.radians(30.0)))
    assert moved > math.radians(4.0)  # the 5 deg step is in it: the angle followed the graph
    joints = [m for _, m in got["/joint_states"]]
    assert len(joints) == len(scenes)
    for js in joints:
        gt = truth[stamp(js)]
        assert list(js.name) == ["link", "nut"]
        assert js.position[0] == gt.position[0] and js.position[1] == gt.position[1]
    (description,) = [m for _, m in got["/robot_description"]]
    assert '<joint name="link" type="revolute">' in description.data


def test_every_channel_of_the_bag_is_ros2_cdr_with_a_ros2msg_schema(recorded_run):
    (mcap_file,) = recorded_run.glob("*.mcap")
    with mcap_file.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    names = {c.topic for c in summary.channels.values()}
    assert {"/viz/scene", "/joint_states", "/robot_description"} <= names
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "cdr", channel.topic
        assert schema.encoding == "ros2msg", channel.topic
    scene = next(c for c in summary.channels.values() if c.topic == "/viz/scene")
    assert summary.schemas[scene.schema_id].name == "visualization_msgs/msg/MarkerArray"


def test_the_robot_description_bytes_are_what_rclpy_makes():
    from std_msgs.msg import String

    from mm_sim.node.viz_node import string_cdr
    from mm_sim.viz.urdf import joint_urdf

    text = joint_urdf()
    assert string_cdr(text) == serialize_message(String(data=text))
    assert string_cdr("abc") == serialize_message(String(data="abc"))


def test_the_animation_of_the_run_has_a_frame_every_speed_over_fps(recorded_run, tmp_path):
    from PIL import Image

    from mm_control.analysis import load_run
    from mm_control.analysis.animation import animate, frame_png

    run = load_run(recorded_run)
    # 0.5 s of plant time at 20 fps and half speed: a frame every 25 ms, 21 frames
    path = animate(run, tmp_path / "a.mp4", fps=20, speed=0.5, start=1.4, end=1.9)
    assert path.suffix in (".mp4", ".gif") and path.stat().st_size > 10_000
    if path.suffix == ".gif":  # (no ffmpeg: Pillow's GIF, its frames countable)
        with Image.open(path) as gif:
            assert gif.n_frames == 21
    png = frame_png(run, 1.7, tmp_path / "f.png")
    with Image.open(png) as im:
        assert im.size[0] > 400 and im.size[1] > 400


@pytest.mark.parametrize("dropped", [(), (500, 501, 502, 733)])
def test_on_a_bus_the_picker_is_offered_a_few_samples_an_instant_and_picks_the_same(dropped):
    from mm_msgs_py import intra_process
    from mm_msgs_py.messages import GroundTruth

    class Publisher:  # (the rclpy side of the bus publisher: no reader outside)
        topic_name = "/plant/ground_truth"

        def get_subscription_count(self) -> int:
            return 0

    def samples():  # 2 s of 1 kHz ground truth, some samples lost (a late plant)
        for k in range(2001):
            if k not in dropped:
                rest = [0.5] * (len(GroundTruth._fields) - 2)
                yield GroundTruth(k * 10**6, 1e-3 * k, *rest).to_cdr(k * 10**6)

    period = round(1e9 / 30.0)
    every: list[bytes] = []
    picker = InstantPicker(period, every.append, lambda: None)
    for data in samples():  # (as a subscription's callback: every sample)
        picker.offer(data)
    bus = intra_process.IntraProcess()
    pub = intra_process.LocalPublisher(bus, Publisher())
    drawn: list[bytes] = []
    sparse = CountingPicker(period, drawn.append, lambda: None)
    bus.subscribe(None, Publisher.topic_name, lambda data: None, tap=(sparse, None))
    for data in samples():
        pub.publish(data)
    assert len(drawn) == len(every) == 60 and drawn == every  # the same instants
    assert sparse.offered <= 5 * len(drawn) + len(dropped)  # (of ~2000 samples)


def test_mm_viz_draws_rate_instants_a_second_of_plant_time_and_refuses_a_bad_rate(ros):
    from rclpy.parameter import Parameter

    from mm_msgs_py.messages import GroundTruth
    from mm_msgs_py.validation import ParameterError
    from mm_sim.node.viz_node import VizNode

    with pytest.raises(ParameterError, match="rate"):
        VizNode(parameter_overrides=[Parameter("rate", value=0.0)])
    node = VizNode(namespace="/viz_rate", parameter_overrides=[Parameter("rate", value=10.0)])
    sent: list[bytes] = []
    node._scene_pub.publish = sent.append  # (what it would send)
    try:
        for k in range(1001):  # 1 s of 1 kHz ground truth, the link turning
            truth = GroundTruth(
                k * 1_000_000, 1.0 + 1e-3 * k, *[0.5] * (len(GroundTruth._fields) - 2)
            )
            node.picker.offer(truth.to_cdr(k * 1_000_000))  # (as its subscription does)
    finally:
        node.destroy_node()
    arrays = [deserialize_message(data, MarkerArray) for data in sent]
    links = [next(m for m in a.markers if m.ns == "link") for a in arrays]
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in links]
    assert stamps == [k * 100_000_000 for k in range(10)]  # (1.0 s: with the next sample)
    for stamp, m in zip(stamps, links, strict=True):
        q = m.pose.orientation
        phi = angle_of_orientation((q.x, q.y, q.z, q.w))
        assert abs(phi - (1.0 + 1e-3 * stamp / 1e6)) < 1e-9
