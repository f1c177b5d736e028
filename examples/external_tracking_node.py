"""A tracking controller in a process of its own, on the topic contract alone (README "The
graph"): plain rclpy and standard messages, nothing of mm_arm imported, so the same node can
be written in any language with a ROS 2 client library. It replaces ``mm_tracking_controller``:

    mm_arm up --without mm_tracking_controller &
    python examples/external_tracking_node.py        # (or with --ros-args -r __ns:=/joint4)

Per ``motors/feedback`` sample (sensor_msgs/JointState: position = raw encoder counts,
velocity = back-EMF velocity [rad/s, motor side]) it sends one ``micro_motor/voltage_command``
(std_msgs/Float64, volts): PD + gravity compensation on the report's nominal model,

    V_m = K_p (phi_d - phi) + K_d (phi_d' - phi') + k_b k_g phi_d' + G_1(phi, a, m_nom)

phi_d from the latched ``trajectory`` (cubic Hermite segments between its knots), and
``payload/mass_estimate`` = m_nom so the balancing controller keeps the nut at its balance
point. The lockstep plant steps only when both commands for a sample are in: answer each
stamp exactly once, and none before the plant subscribes (an answer sent then is lost).
"""

from __future__ import annotations

import itertools
import math

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

STREAM = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
# the report's nominal model (table 5-1) and the encoders (512 counts per motor turn)
CPT, KG, N_SCREW = 512, 410.0, 0.00254 / (2 * math.pi)
R_M, K_I, K_B = 21.0, 0.0212, 0.0212
K_SPRING, R_SPRING, LENGTH, GRAVITY = 568.0, 0.075, 0.4, 9.8
KP, KD, M_NOM, V_MAX = 300.0, 15.0, 1.0, 27.5  # V/rad, V s/rad, kg, V


def angle(counts: float) -> float:
    """Motor angle [rad] at the centre of the count's interval."""
    return (counts + 0.5) * 2 * math.pi / CPT


class ExternalTracking(Node):
    def __init__(self) -> None:
        super().__init__("mm_tracking_controller")
        self.command = self.create_publisher(Float64, "micro_motor/voltage_command", STREAM)
        self.mass = self.create_publisher(Float64, "payload/mass_estimate", 10)
        self.create_subscription(JointState, "motors/feedback", self.on_feedback, STREAM)
        self.create_subscription(JointTrajectory, "trajectory", self.on_trajectory, LATCHED)
        self.knots: list[tuple[float, float, float]] = []  # (t [s], phi [rad], phi' [rad/s])
        self.last_stamp = -1

    def on_trajectory(self, msg: JointTrajectory) -> None:
        start = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        self.knots = [
            (
                start + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9,
                p.positions[0],
                p.velocities[0] if p.velocities else 0.0,
            )
            for p in msg.points
        ]

    def reference(self, t: float, hold: float) -> tuple[float, float]:
        """(phi_d, phi_d') of the plan at t: cubic Hermite between knots, held outside."""
        k = self.knots
        if not k:
            return hold, 0.0
        if t <= k[0][0]:
            return k[0][1], 0.0
        for (t0, p0, v0), (t1, p1, v1) in itertools.pairwise(k):
            if t <= t1:
                h, s = t1 - t0, (t - t0) / (t1 - t0)
                pos = (2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * h * v0
                pos += (-2 * s**3 + 3 * s**2) * p1 + (s**3 - s**2) * h * v1
                vel = (6 * s**2 - 6 * s) * p0 / h + (3 * s**2 - 4 * s + 1) * v0
                vel += (-6 * s**2 + 6 * s) * p1 / h + (3 * s**2 - 2 * s) * v1
                return pos, vel
        return k[-1][1], 0.0

    def on_feedback(self, msg: JointState) -> None:
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if stamp <= self.last_stamp or self.command.get_subscription_count() == 0:
            return  # a re-sent sample (answered already), or nobody to hear the answer yet
        self.last_stamp = stamp
        i, j = msg.name.index("micro_motor"), msg.name.index("macro_motor")
        phi, phi_rate = angle(msg.position[i]) / KG, msg.velocity[i] / KG
        a = N_SCREW * angle(msg.position[j])  # nut position [m] (k_G = 1)
        phi_d, phi_d_rate = self.reference(stamp * 1e-9, phi)
        unbalance = K_SPRING * a * R_SPRING - M_NOM * GRAVITY * LENGTH  # [N m] at the link
        volts = KP * (phi_d - phi) + KD * (phi_d_rate - phi_rate) + K_B * KG * phi_d_rate
        volts += R_M / (K_I * KG) * unbalance * math.sin(phi)
        self.mass.publish(Float64(data=M_NOM))
        self.command.publish(Float64(data=max(-V_MAX, min(V_MAX, volts))))


def main() -> None:
    rclpy.init()
    node = ExternalTracking()
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
