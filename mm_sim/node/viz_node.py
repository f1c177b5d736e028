"""``mm_viz``: the joint's 3-D scene, from the ground truth, for viewers and bags.

    mm_viz --ros-args -r __ns:=/joint4 -p rate:=30.0

Subscribes ``plant/ground_truth`` (raw: it paces the node), the tracking controller's
``~/state`` (reference and mass estimate), both supervisors' ``~/safety`` (the arm held or
not) and ``plant/diagnostics`` (the plant's physics report). At ``rate`` instants a second of
plant time (default 30: the first ground-truth sample at or after each k / rate s) it
publishes, stamped with that sample's stamp:

* ``viz/scene`` (visualization_msgs/MarkerArray, frame ``base``): the scene of
  ``mm_sim.viz.scene`` (base, link, payload, spring, nut and its target, screw, stops, both
  motors, a text line), written as CDR bytes in one pack (``mm_sim.viz.scene_cdr``);
* ``joint_states`` (sensor_msgs/JointState): joints ``link`` (phi [rad], phi' [rad/s]) and
  ``nut`` (a [m], a' [m/s]), the joints of ``urdf/mm_joint.urdf``;

and with the first ground-truth sample (again if the plant reports other physics)
``robot_description`` (std_msgs/String, latched): the URDF of the joint it draws. (At a
sample, not at start: in one process it goes to the recorder over the intra-process bus in
the sample's order, so a lockstep run records it at the same log time every run; it is also
written to the middleware, where a viewer that joins later gets it.)

It never slows the loop: on an intra-process bus the ground truth and the state are taps
(the publisher appends to a log, no delivery); the ground truth's log is an
``InstantPicker``, whose ``append`` reads a sample's stamp (8 bytes) and keeps it only when
it is an instant's; only those are decoded and drawn, the static markers' bytes written once
(measured: bench/bench_viz.py). An instant is published with the next sample, when the
tracking controller has answered it: its state (reference, for the error in the text, and
m_hat) is then the one of the instant's stamp (in real time, where the plant sends a sample's
feedback before its ground truth, it can be the next sample's: 1 ms later).

The arm it draws: ``params`` given to the constructor (what ``mm_arm run`` passes: the
scenario's plant), else the report's; when the plant's physics report on
``plant/diagnostics`` differs, that is drawn from then on (logged; the subscription ends
with the first report: the plant's physics is read-only).
"""

from __future__ import annotations

import math
import operator
import struct
from collections import deque
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from mm_msgs_py import topics
from mm_msgs_py.cdr import CDR_LE, JointStateCdr
from mm_msgs_py.intra_process import (
    LocalPublisher,
    SparseTap,
    sample_publisher,
    sample_subscription,
)
from mm_msgs_py.messages import (
    GROUND_TRUTH_CDR,
    GroundTruth,
    MessageFormatError,
    joint_state_from_cdr,
)
from mm_msgs_py.node_runtime import LogThrottle, run_node
from mm_msgs_py.parameters import declare, finish_parameters
from mm_msgs_py.qos import qos_for
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import params_from_physics_text
from mm_sim.viz.scene import JointGeometry, JointScene, SceneState
from mm_sim.viz.scene_cdr import SceneCdr
from mm_sim.viz.urdf import joint_urdf

DEFAULT_RATE = 30.0  # Hz of plant time
JOINT_STATES_CDR = JointStateCdr((topics.LINK_JOINT, topics.NUT_JOINT), 2, 2, 0)
_NS = 1_000_000_000
_STAMP = struct.Struct("<iI")  # a stamped message's header stamp, after the encapsulation


def _truth_fields() -> dict[str, int]:
    """GroundTruth field -> its index in ``GROUND_TRUTH_CDR.decode``'s values, found by
    encoding a probe whose every field is distinct (so it follows ``mm_msgs_py.messages``)."""
    probe = GroundTruth(0, *(float(i) for i in range(1, len(GroundTruth._fields))))
    decoded = GROUND_TRUTH_CDR.decode(probe.to_cdr(0))
    assert decoded is not None
    values = decoded[1]
    return {name: values.index(float(i)) for i, name in enumerate(GroundTruth._fields) if i}


TRUTH_INDEX = _truth_fields()
_TRUTH_SHOWN = operator.itemgetter(
    *(
        TRUTH_INDEX[f]
        for f in ("link_angle", "nut_position", "spring_force_on_nut", "payload_mass")
    )
)
_TRUTH_RATES = operator.itemgetter(TRUTH_INDEX["link_rate"], TRUTH_INDEX["nut_rate"])


def ground_truth_from_cdr(data: bytes) -> GroundTruth:
    """``GroundTruth`` of the CDR bytes of a ``plant/ground_truth`` sample (any layout with
    the contract's row names)."""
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


def truth_values(data: bytes) -> tuple[int, tuple[float, ...], tuple[float, float]]:
    """(stamp, (phi, a, spring force, mass), (phi', a')) of a ground-truth sample: the plant's
    own layout in one unpack, another one (same row names) the general way."""
    fast = GROUND_TRUTH_CDR.decode(data)
    if fast is not None:
        return fast[0], _TRUTH_SHOWN(fast[1]), _TRUTH_RATES(fast[1])
    t = ground_truth_from_cdr(data)
    shown = (t.link_angle, t.nut_position, t.spring_force_on_nut, t.payload_mass)
    return t.stamp_ns, shown, (t.link_rate, t.nut_rate)


def string_cdr(text: str) -> bytes:
    """The CDR bytes of a ``std_msgs/String`` holding ``text``."""
    data = text.encode()
    return CDR_LE + struct.pack("<I", len(data) + 1) + data + b"\x00"


def is_listened(pub: LocalPublisher) -> bool:
    """Whether the bus publisher writes to the middleware itself now (a reader outside)."""
    return pub.get_subscription_count() > pub.bus.readers_in_graph(pub.topic_name)


class StateReader:
    """{signal: value} of a controller's ``~/state`` CDR bytes: the first read generically,
    then in one unpack while the layout (names, lengths) stays that of the first."""

    def __init__(self) -> None:
        self._layout: JointStateCdr | None = None

    def values(self, data: bytes | None) -> dict[str, float]:
        if data is None:
            return {}
        if self._layout is not None:
            fast = self._layout.decode(data)
            if fast is not None:
                return dict(zip(self._layout.names, fast[1], strict=False))
        _, names, position, velocity, effort = joint_state_from_cdr(data)
        self._layout = JointStateCdr(names, len(position), len(velocity), len(effort))
        return dict(zip(names, position, strict=False))


class InstantPicker(SparseTap):
    """The instants' samples of the ground truth: the first sample at or after each
    k * ``period_ns``, handed to ``draw`` with the next sample (when the tracking controller
    has answered it); ``first`` is called with the first sample.

    On a bus (a ``SparseTap``) it sets ``skip`` so the plant's publisher offers it only the
    samples from two before an instant on (the sample period from the stamps of samples it
    saw, a late sample at worst makes it look early); ``offer`` from a subscription's
    callback gets every sample and works the same.
    """

    def __init__(
        self, period_ns: int, draw: Callable[[bytes], None], first: Callable[[], None]
    ) -> None:
        self.period_ns, self.draw, self.first = period_ns, draw, first
        self.skip = 0
        self.due_ns = 0  # the next instant [ns]: a sample at or after it
        self.pending: bytes | None = None  # an instant's ground truth waiting for its state
        self.picked = 0  # instants picked
        self._last_ns: int | None = None  # the stamp of the last sample offered [ns]
        self._last_skip = 0  # what was skipped before it

    def offer(self, data: bytes) -> None:
        if self.pending is not None:  # (the instant before: answered by now)
            pending, self.pending = self.pending, None
            self.draw(pending)
        sec, nanosec = _STAMP.unpack_from(data, 4)
        stamp = sec * _NS + nanosec
        last, self._last_ns = self._last_ns, stamp
        if stamp >= self.due_ns:
            self.due_ns = (stamp // self.period_ns + 1) * self.period_ns
            self.pending = data
            self.picked += 1
            if self.picked == 1:
                self.first()
            self.skip = self._last_skip = 0  # (its next sample draws it)
            return
        # the samples between here and two before the next instant are skipped
        period = (stamp - last) // (self._last_skip + 1) if last is not None else 0
        self.skip = self._last_skip = (
            max(0, (self.due_ns - stamp) // period - 2) if period > 0 else 0
        )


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
        self._set_scene(self.params)
        self._tracking_reader = StateReader()
        self.published = 0  # scene instants sent
        # the tracking ~/state's newest (time, label, CDR bytes): a bus tap's log (a C append
        # a sample, nothing kept but the newest), or from another process its callback's
        self._tracking: deque[tuple[int, Any, bytes]] = deque(maxlen=1)
        self._held: dict[str, bool] = {}  # supervisor topic -> it holds the arm
        self._physics_reported = False
        self._bad_input_log = LogThrottle(5.0)
        self._scene_pub = sample_publisher(self, MarkerArray, topics.SCENE, qos_for(topics.SCENE))
        self._joints_pub = sample_publisher(
            self, JointState, topics.JOINT_STATES, qos_for(topics.JOINT_STATES)
        )
        self._description_pub = sample_publisher(
            self, String, topics.ROBOT_DESCRIPTION, qos_for(topics.ROBOT_DESCRIPTION)
        )
        self._described = False  # robot_description sent (with the first ground truth)
        # The ground truth paces it: on a bus the picker is a sparse tap (the plant's publisher
        # counts down its skip, and offers it the samples near the instants), from another
        # process its callback gets every sample
        self.picker = InstantPicker(self.period_ns, self._publish, self._publish_description)
        self._subs = [
            sample_subscription(
                self,
                JointState,
                topics.GROUND_TRUTH,
                self.picker.offer,
                qos_for(topics.GROUND_TRUTH),
                tap=(self.picker, None),
            ),
            sample_subscription(
                self,
                JointState,
                topics.TRACKING_STATE,
                lambda data, keep=self._tracking.append: keep((0, None, data)),
                qos_for(topics.TRACKING_STATE),
                tap=(self._tracking, None),
            ),
            *(
                self.create_subscription(
                    DiagnosticArray,
                    topic,
                    lambda msg, topic=topic: self._on_safety(topic, msg),
                    qos_for(topic),
                )
                for topic in (topics.TRACKING_SAFETY, topics.BALANCING_SAFETY)
            ),
        ]
        self._diagnostics_sub = self.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, qos_for(topics.DIAGNOSTICS)
        )

    # --- inputs -------------------------------------------------------------------------------
    def _on_safety(self, topic: str, msg: DiagnosticArray) -> None:
        for status in msg.status:
            mode = {kv.key: kv.value for kv in status.values}.get("mode")
            if mode is not None:
                self._held[topic] = mode != "ok"

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        if self._physics_reported:
            return
        for status in msg.status:
            if status.name != topics.PHYSICS_STATUS:
                continue
            self._physics_reported = True
            # (the physics is read-only in the plant: 10 Hz deliveries from now on would
            # cost the loop for nothing)
            self.destroy_subscription(self._diagnostics_sub)
            try:
                reported = params_from_physics_text({kv.key: kv.value for kv in status.values})
            except ParameterError as err:
                self.get_logger().warning(f"the plant's physics report does not parse: {err}")
                return
            if reported != self.params:
                self.get_logger().info("drawing the physics the plant reports")
                self._set_scene(reported)
                if self._described:
                    self._publish_description()

    # --- outputs ------------------------------------------------------------------------------
    def _set_scene(self, params: PlantParams) -> None:
        self.params = params
        self.scene = JointScene(JointGeometry.from_params(params))
        self._encoder = SceneCdr(self.scene)  # (the static markers' bytes once)

    def _publish_description(self) -> None:
        data = string_cdr(joint_urdf(self.params))
        pub = self._description_pub
        self._described = True
        if isinstance(pub, LocalPublisher) and not is_listened(pub):
            pub.publisher.publish(data)  # (latched: for a viewer that joins later)
        pub.publish(data)

    def _publish(self, data: bytes) -> None:
        try:
            stamp, (phi, a, force, mass), (phi_rate, a_rate) = truth_values(data)
            tracking = self._tracking_reader.values(
                self._tracking[0][2] if self._tracking else None
            )
        except (MessageFormatError, ValueError, IndexError, struct.error) as err:
            if self._bad_input_log.due():
                self.get_logger().error(
                    f"ground truth or state does not decode: {err}"
                    + self._bad_input_log.and_more()
                )
            return
        state = SceneState(
            stamp,
            phi,
            a,
            force,
            mass,
            tracking.get("reference", math.nan),
            tracking.get("mass_estimate", math.nan),
            any(self._held.values()),
        )
        self._scene_pub.publish(self._encoder.encode(state))
        self._joints_pub.publish(JOINT_STATES_CDR.encode(stamp, (phi, a, phi_rate, a_rate)))
        self.published += 1


def main(args: list[str] | None = None) -> int:
    return run_node(VizNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
