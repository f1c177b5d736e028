"""What one per-sample message costs in rclpy: message objects against pre-serialised CDR.

    python bench/bench_messages.py [--messages 5000] [--domain-id 78]

For ``motors/feedback`` (sensor_msgs/JointState, 2 joints) and a voltage command
(std_msgs/Float64), in one process over Fast DDS (a publisher and a subscription on two nodes,
the EventsExecutor the nodes spin on; best-effort, depth 1000 so none is lost):

* publish: building the rclpy message (``MotorFeedback.to_msg``) and ``publish(msg)``, against
  the project's encoder (``MotorFeedback.to_cdr`` / ``cdr.float64_cdr``) and ``publish(bytes)``
  (rclpy's serialised path: no Python -> C conversion of a message object);
* take: the executor taking one message and running a callback that decodes it, rclpy's
  message object (``MotorFeedback.from_msg``) against ``raw=True`` and the fast decoder
  (``motor_feedback_from_cdr`` / ``float64_from_cdr``);

each as us per message (best of 3 rounds) and the ratio. A message's time through the executor
includes the wait set of ``spin_once``; both paths pay it. Not a timed test; the 1-minute load
average is printed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

ROUNDS = 3
BATCH = 250  # messages published, then taken (the subscription's depth is 1000)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=5000, help="per round and path")
    ap.add_argument("--domain-id", type=int, default=78)
    args = ap.parse_args()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from mm_msgs_py.cdr import float64_cdr, float64_from_cdr
    from mm_msgs_py.messages import MotorFeedback, motor_feedback_from_cdr
    from mm_msgs_py.node_runtime import cheapest_executor

    rclpy.init()
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT
    )
    pub_node, sub_node = rclpy.create_node("bench_pub"), rclpy.create_node("bench_sub")
    executor = cheapest_executor()  # (the nodes' executor: the EventsExecutor)
    executor.add_node(sub_node)
    sample = MotorFeedback(1_000_000, 1234, -567, 1.5, -0.25, 0.8, -0.1)
    got: list[Any] = []
    paths: dict[str, tuple[Any, Any, Any, Any]] = {}  # name -> (pub, make, subscription)
    for kind, msg_type in (("feedback", JointState), ("command", Float64)):
        for raw in (False, True):
            topic = f"bench/{kind}_{'cdr' if raw else 'msg'}"
            pub = pub_node.create_publisher(msg_type, topic, qos)
            if kind == "feedback":
                make = (lambda: sample.to_cdr(sample.stamp_ns)) if raw else sample.to_msg
                decode = motor_feedback_from_cdr if raw else MotorFeedback.from_msg
            else:

                def make_msg() -> Any:
                    msg = Float64()
                    msg.data = 12.5
                    return msg

                make = (lambda: float64_cdr(12.5)) if raw else make_msg
                decode = float64_from_cdr if raw else (lambda m: float(m.data))
            sub = sub_node.create_subscription(
                msg_type, topic, lambda m, d=decode: got.append(d(m)), qos, raw=raw
            )
            paths[f"{kind} {'CDR bytes' if raw else 'message'}"] = (pub, make, sub, raw)
    deadline = time.monotonic() + 30.0
    while any(p.get_subscription_count() < 1 for p, *_ in paths.values()):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise SystemExit("bench_messages: the subscriptions did not match in 30 s")
    load = os.getloadavg()[0]
    print(f"bench_messages: {args.messages} messages a round, best of {ROUNDS}; load {load:.2f}")
    results: dict[str, tuple[float, float]] = {}
    n = args.messages
    for name, (pub, make, _sub, _raw) in paths.items():
        best_pub, best_take = float("inf"), float("inf")
        for _ in range(ROUNDS):
            published = taken = 0
            t_pub = t_take = 0.0
            while published < n:  # (batches the depth holds: none dropped on the way)
                got.clear()
                t0 = time.perf_counter()
                for _ in range(BATCH):
                    pub.publish(make())
                t1 = time.perf_counter()
                stop = time.monotonic() + 2.0
                while len(got) < BATCH and time.monotonic() < stop:
                    executor.spin_once(timeout_sec=0.1)
                t2 = time.perf_counter()
                published, taken = published + BATCH, taken + len(got)
                t_pub, t_take = t_pub + t1 - t0, t_take + t2 - t1
            if taken < published:
                print(f"  {name}: {published - taken} of {published} not taken")
            best_pub = min(best_pub, t_pub / published * 1e6)
            best_take = min(best_take, t_take / max(taken, 1) * 1e6)
        results[name] = (best_pub, best_take)
        print(f"  {name:20s} publish {best_pub:6.1f} us   take + decode {best_take:6.1f} us")
    for kind in ("feedback", "command"):
        (mp, mt), (cp, ct) = results[f"{kind} message"], results[f"{kind} CDR bytes"]
        print(f"  {kind}: CDR bytes / message object: publish {cp / mp:.2f}x, take {ct / mt:.2f}x")
    executor.shutdown()
    pub_node.destroy_node()
    sub_node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
