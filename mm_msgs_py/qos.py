"""QoS profiles of the graph, defined once (imports rclpy).

| topic                 | reliability | durability      | depth | why                         |
|-----------------------|-------------|-----------------|-------|-----------------------------|
| /clock                | reliable    | volatile        | 100   | rclpy's clock sub matches   |
| motors/feedback       | reliable    | volatile        | 100   | lockstep needs every sample |
| */voltage_command     | reliable    | volatile        | 100   | one answer per sample       |
| payload/mass_estimate | reliable    | volatile        | 10    |                             |
| plant/ground_truth    | reliable    | volatile        | 100   | recorded for analysis       |
| plant/diagnostics     | reliable    | volatile        | 10    |                             |
| goal                  | reliable    | volatile        | 10    |                             |
| trajectory            | reliable    | transient local | 1     | latched for late joiners    |
| goal_status           | reliable    | transient local | 1     | the latest goal's verdict   |
| viz/scene, joint_states | reliable  | volatile        | 10    | 30 Hz plant time            |
| robot_description     | reliable    | transient local | 1     | latched, as RViz reads it   |

A plain default-QoS (reliable, volatile, keep last 10) publisher or subscriber matches every
topic but ``trajectory`` and ``goal_status``, where a subscriber needs transient local to get the
latched message.
Real-time mode uses the same profiles: every topic stays reliable so a plain default-QoS
(reliable, keep last 10) publisher or subscriber always matches; keep-last bounds the latency.
The per-sample publishers keep ``stream_depth`` samples (a node parameter: 1000, or 100 on the
loop's nodes in real time; ``publisher_qos_for``).
"""

from __future__ import annotations

from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mm_msgs_py import topics


def _reliable(depth: int) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


STREAM_QOS = _reliable(100)
EVENT_QOS = _reliable(10)
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

TOPIC_QOS: dict[str, QoSProfile] = {
    topics.CLOCK: STREAM_QOS,
    topics.MOTOR_FEEDBACK: STREAM_QOS,
    topics.MICRO_VOLTAGE_COMMAND: STREAM_QOS,
    topics.MACRO_VOLTAGE_COMMAND: STREAM_QOS,
    topics.MASS_ESTIMATE: EVENT_QOS,
    topics.GROUND_TRUTH: STREAM_QOS,
    topics.DIAGNOSTICS: EVENT_QOS,
    topics.FAULTS: EVENT_QOS,
    topics.GOAL: EVENT_QOS,
    topics.TRAJECTORY: LATCHED_QOS,
    topics.GOAL_STATUS: LATCHED_QOS,
    topics.TRACKING_STATE: STREAM_QOS,
    topics.BALANCING_STATE: STREAM_QOS,
    topics.TRACKING_SAFETY: LATCHED_QOS,
    topics.BALANCING_SAFETY: LATCHED_QOS,
    topics.SCENE: EVENT_QOS,
    topics.JOINT_STATES: EVENT_QOS,
    topics.ROBOT_DESCRIPTION: LATCHED_QOS,
}


# A publisher of a per-sample stream keeps STREAM_DEPTH samples (1 s at 1 kHz) by default: a
# reliable writer drops a sample from its history when the history is full even if a reader (a
# starved recorder) has not taken it yet, so the writer's depth, not the reader's, decides
# whether a loaded machine loses data. (Deeper costs: 5000 made a restarted process take 2-4 s
# longer to join.) In real time the loop's publishers keep REALTIME_STREAM_DEPTH: at every
# heartbeat of a reliable writer (once a second here) each reader's middleware receive thread
# works through the writer's history, ~5 us a sample: 4.9 ms for 1000 (traced with ftrace),
# a controller's answer late for ~5 periods a second per writer it reads (docs/benchmarks.md
# #real-time). 100 (0.1 s at 1 kHz) keeps that under a period and still gave a real-time
# recorder every sample; 10 lost it 5 % of them. Readers keep STREAM_QOS (100): a starved
# controller should not work through seconds of stale samples. Depth does not take part in QoS
# matching.
STREAM_DEPTH = 1000
REALTIME_STREAM_DEPTH = 100
STREAM_DEPTH_RANGE = (1, 100_000)
PER_SAMPLE_TOPICS = {
    topics.CLOCK,
    topics.MOTOR_FEEDBACK,
    topics.GROUND_TRUTH,
    topics.MICRO_VOLTAGE_COMMAND,
    topics.MACRO_VOLTAGE_COMMAND,
    topics.MASS_ESTIMATE,
    topics.TRACKING_STATE,
    topics.BALANCING_STATE,
}


def stream_publisher_qos(depth: int = STREAM_DEPTH) -> QoSProfile:
    """A per-sample publisher's QoS: reliable, volatile, keep last ``depth``."""
    return _reliable(depth)


def publisher_qos_for(topic: str, depth: int = STREAM_DEPTH) -> QoSProfile:
    """The QoS a publisher of one of the graph's topics offers: a per-sample one keeps
    ``depth`` samples (the node's ``stream_depth``), the others ``qos_for``'s."""
    return stream_publisher_qos(depth) if topic in PER_SAMPLE_TOPICS else qos_for(topic)


STREAM_DEPTH_DOC = (
    "history depth of this node's per-sample publishers (samples a reader in another process "
    "may fall behind before it loses some); real time: 100, as mm_arm up --realtime sets it "
    "(a reliable writer's heartbeat costs each reader ~5 us a sample of its history)"
)


def declare_stream_depth(node: Any, default: int = STREAM_DEPTH) -> int:
    """Declare and check the read-only ``stream_depth`` parameter on ``node``."""
    from mm_msgs_py.parameters import declare
    from mm_msgs_py.validation import ParameterError

    low, high = STREAM_DEPTH_RANGE
    depth = declare(node, "stream_depth", default, STREAM_DEPTH_DOC, low=low, high=high)
    if isinstance(depth, bool) or not isinstance(depth, int) or not low <= depth <= high:
        raise ParameterError(f"stream_depth = {depth!r} is not a whole number in [{low}, {high}]")
    return depth


def qos_for(topic: str) -> QoSProfile:
    """The QoS profile of one of the graph's topics."""
    try:
        return TOPIC_QOS[topic]
    except KeyError:
        raise KeyError(f"no QoS defined for topic {topic!r}") from None
