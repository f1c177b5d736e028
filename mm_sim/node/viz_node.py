"""``mm_viz``: the joint's 3-D scene, from the ground truth, for viewers and bags.

    mm_viz --ros-args -r __ns:=/joint4 -p rate:=30.0

Subscribes ``plant/ground_truth`` (raw), both controllers' ``~/state`` (reference, mass
estimate, safety mode) and ``plant/diagnostics`` (the plant's physics report). At ``rate``
instants a second of plant time (default 30: the first ground-truth sample at or after each
k / rate s) it publishes, stamped with that sample's stamp:

* ``viz/scene`` (visualization_msgs/MarkerArray, frame ``base``): the scene of
  ``mm_sim.viz.scene`` (base, link, payload, spring, nut and its target, screw, stops, both
  motors, a text line), written as CDR bytes (``mm_msgs_py.marker_cdr``);
* ``joint_states`` (sensor_msgs/JointState): joints ``link`` (phi [rad], phi' [rad/s]) and
  ``nut`` (a [m], a' [m/s]), the joints of ``urdf/mm_joint.urdf``;

and with the first ground-truth sample (again if the plant reports other physics)
``robot_description`` (std_msgs/String, latched): the URDF of the joint it draws. (At a
sample, not at start: in one process it goes to the recorder over the intra-process bus in
the sample's order, so a lockstep run records it at the same log time every run; it is also
written to the middleware, where a viewer that joins later gets it.)

It never slows the loop: a ground-truth sample costs a stamp read (8 bytes); only the
decimated ones are decoded and drawn. An instant waits for the tracking controller's state of
the same stamp (its reference, for the error in the text) and is published when that arrives,
or with the next ground-truth sample if it does not (no tracking controller).

The arm it draws: ``params`` given to the constructor (what ``mm_arm run`` passes: the
scenario's plant), else the report's; when the plant's physics report on
``plant/diagnostics`` differs, that is drawn from then on (logged once).
"""

from __future__ import annotations

import math
import struct
from types import SimpleNamespace
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from mm_msgs_py import topics
from mm_msgs_py.cdr import CDR_LE, JointStateCdr
from mm_msgs_py.intra_process import LocalPublisher, sample_publisher, sample_subscription
from mm_msgs_py.marker_cdr import marker_array_cdr
from mm_msgs_py.messages import (
    GroundTruth,
    MessageFormatError,
    feedback_stamp_from_cdr,
    joint_state_from_cdr,
)
from mm_msgs_py.node_runtime import run_node
from mm_msgs_py.parameters import declare, finish_parameters
from mm_msgs_py.qos import qos_for
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import params_from_physics_text
from mm_sim.viz.scene import FRAME, JointGeometry, JointScene, SceneState
from mm_sim.viz.urdf import joint_urdf

DEFAULT_RATE = 30.0  # Hz of plant time
JOINT_STATES_CDR = JointStateCdr((topics.LINK_JOINT, topics.NUT_JOINT), 2, 2, 0)
_NS = 1_000_000_000


def ground_truth_from_cdr(data: bytes) -> GroundTruth:
    """``GroundTruth`` of the CDR bytes of a ``plant/ground_truth`` sample (by row name)."""
    stamp, names, position, velocity, effort = joint_state_from_cdr(data)
    sec, nanosec = divmod(stamp, _NS)
    msg = SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec)),
        name=list(names),
        position=position,
        velocity=velocity,
        effort=effort,
    )
    return GroundTruth.from_msg(msg)


def string_cdr(text: str) -> bytes:
    """The CDR bytes of a ``std_msgs/String`` holding ``text``."""
    data = text.encode()
    return CDR_LE + struct.pack("<I", len(data) + 1) + data + b"\x00"


def is_listened(pub: LocalPublisher) -> bool:
    """Whether the bus publisher writes to the middleware itself now (a reader outside)."""
    return pub.get_subscription_count() > pub.bus.readers_in_graph(pub.topic_name)


def state_values(data: bytes | None) -> dict[str, float]:
    """{signal: value} of a controller's ``~/state`` CDR bytes ({} for None)."""
    if data is None:
        return {}
    _, names, position, _, _ = joint_state_from_cdr(data)
    return dict(zip(names, position, strict=False))


class VizNode(Node):
    """The scene publisher (see the module docstring)."""

    def __init__(self, params: PlantParams | None = None, **kwargs: Any) -> None:
        super().__init__("mm_viz", **kwargs)
        rate = declare(
            self,
            "rate",
            DEFAULT_RATE,
            "scene instants per second of plant time [Hz]",
            low=0.1,
            high=1000.0,
        )
        if not isinstance(rate, (int, float)) or not 0.1 <= rate <= 1000.0:
            raise ParameterError(f"rate = {rate!r} Hz must be a number in [0.1, 1000]")
        finish_parameters(self)
        self.period_ns = round(_NS / float(rate))
        self.params = params or PlantParams()
        self.scene = JointScene(JointGeometry.from_params(self.params))
        self.published = 0  # scene instants sent
        self._due_ns = 0
        self._pending: bytes | None = None  # a due ground-truth sample waiting for its state
        self._pending_ns = -1
        self._tracking: bytes | None = None
        self._balancing: bytes | None = None
        self._physics_reported = False
        self._scene_pub = sample_publisher(self, MarkerArray, topics.SCENE, qos_for(topics.SCENE))
        self._joints_pub = sample_publisher(
            self, JointState, topics.JOINT_STATES, qos_for(topics.JOINT_STATES)
        )
        self._description_pub = sample_publisher(
            self, String, topics.ROBOT_DESCRIPTION, qos_for(topics.ROBOT_DESCRIPTION)
        )
        self._described = False  # robot_description sent (with the first ground truth)
        self._subs = [
            sample_subscription(
                self,
                JointState,
                topics.GROUND_TRUTH,
                self._on_truth,
                qos_for(topics.GROUND_TRUTH),
            ),
            sample_subscription(
                self,
                JointState,
                topics.TRACKING_STATE,
                self._on_tracking,
                qos_for(topics.TRACKING_STATE),
            ),
            sample_subscription(
                self,
                JointState,
                topics.BALANCING_STATE,
                self._on_balancing,
                qos_for(topics.BALANCING_STATE),
            ),
            self.create_subscription(
                DiagnosticArray,
                topics.DIAGNOSTICS,
                self._on_diagnostics,
                qos_for(topics.DIAGNOSTICS),
            ),
        ]

    # --- inputs -------------------------------------------------------------------------------
    def _on_truth(self, data: bytes) -> None:
        if not self._described:
            self._publish_description()
        if self._pending is not None:  # (its state never came: no tracking controller)
            self._publish(self._pending)
        stamp = feedback_stamp_from_cdr(data)
        if stamp >= self._due_ns:
            self._pending, self._pending_ns = data, stamp
            self._due_ns = (stamp // self.period_ns + 1) * self.period_ns

    def _on_tracking(self, data: bytes) -> None:
        self._tracking = data
        if self._pending is not None and feedback_stamp_from_cdr(data) == self._pending_ns:
            self._publish(self._pending)

    def _on_balancing(self, data: bytes) -> None:
        self._balancing = data

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        if self._physics_reported:
            return
        for status in msg.status:
            if status.name != topics.PHYSICS_STATUS:
                continue
            self._physics_reported = True
            try:
                reported = params_from_physics_text({kv.key: kv.value for kv in status.values})
            except ParameterError as err:
                self.get_logger().warning(f"the plant's physics report does not parse: {err}")
                return
            if reported != self.params:
                self.get_logger().info("drawing the physics the plant reports")
                self.params = reported
                self.scene = JointScene(JointGeometry.from_params(reported))
                if self._described:
                    self._publish_description()

    # --- outputs ------------------------------------------------------------------------------
    def _publish_description(self) -> None:
        data = string_cdr(joint_urdf(self.params))
        pub = self._description_pub
        self._described = True
        if isinstance(pub, LocalPublisher) and not is_listened(pub):
            pub.publisher.publish(data)  # (latched: for a viewer that joins later)
        pub.publish(data)

    def scene_state(self, truth: GroundTruth) -> SceneState:
        """What the scene shows of a ground-truth sample and the controllers' latest state."""
        tracking = state_values(self._tracking)
        balancing = state_values(self._balancing)
        held = tracking.get("safety_mode", 0.0) != 0.0 or balancing.get("safety_mode", 0.0) != 0.0
        return SceneState(
            truth.stamp_ns,
            truth.link_angle,
            truth.nut_position,
            truth.spring_force_on_nut,
            truth.payload_mass,
            tracking.get("reference", math.nan),
            tracking.get("mass_estimate", math.nan),
            held,
        )

    def _publish(self, data: bytes) -> None:
        self._pending = None
        try:
            truth = ground_truth_from_cdr(data)
            state = self.scene_state(truth)
        except (MessageFormatError, ValueError, IndexError) as err:
            self.get_logger().error(f"ground truth or state does not decode: {err}")
            return
        stamp = state.stamp_ns
        self._scene_pub.publish(marker_array_cdr(stamp, FRAME, self.scene.shapes(state)))
        self._joints_pub.publish(
            JOINT_STATES_CDR.encode(
                stamp, (truth.link_angle, truth.nut_position, truth.link_rate, truth.nut_rate)
            )
        )
        self.published += 1


def main(args: list[str] | None = None) -> int:
    return run_node(VizNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
