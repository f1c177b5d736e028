"""The graph as separate processes in lockstep, started in an awkward order, driven over topics."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from ros_helpers import (  # noqa: E402
    EXIT_CODES_AFTER_A_RESTART,
    killable_env,
    print_stacks,
    spin_until,
    stop_processes,
)
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.messages import GoalPoint, GroundTruth, goal_msg, ns_to_stamp  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")


class User(Node):
    def __init__(self, namespace: str) -> None:
        super().__init__("user", namespace=namespace)
        self.goals = self.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))
        self.truth: GroundTruth | None = None
        self.plans = 0
        self.create_subscription(
            JointTrajectory, topics.TRAJECTORY, self._on_plan, qos_for(topics.TRAJECTORY)
        )
        self.create_subscription(
            JointState, topics.GROUND_TRUTH, self._on_truth, qos_for(topics.GROUND_TRUTH)
        )

    def _on_plan(self, msg: JointTrajectory) -> None:
        self.plans += 1

    def _on_truth(self, msg: JointState) -> None:
        self.truth = GroundTruth.from_msg(msg)


class NodeProcesses:
    """Starts node modules as processes in ``namespace``, each writing its own log in
    ``folder`` (``logs``: their paths, for a failure report)."""

    def __init__(self, namespace: str, folder) -> None:
        self.ns = ["--ros-args", "-r", f"__ns:={namespace}"]
        self.folder = folder
        self.logs: list = []

    def start(self, module: str, *params: str, env: dict[str, str] | None = None):
        args = [a for p in params for a in ("-p", p)]
        log = self.folder / f"{len(self.logs)}_{module.rsplit('.', 1)[-1]}.log"
        self.logs.append(log)
        with log.open("w") as out:
            return subprocess.Popen(
                [sys.executable, "-m", module, *self.ns, *args],
                env=env or dict(os.environ),
                stdout=out,
                stderr=subprocess.STDOUT,
            )

    def report(self) -> str:
        return "\n".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in self.logs)


GOAL_AHEAD = 1.0  # s plant time between the goal's sending and its start


def test_processes_started_controllers_first_track_a_goal_sent_on_the_topic(namespace, tmp_path):
    nodes = NodeProcesses(namespace, tmp_path)  # (each process's log, shown if it fails)
    start, logs = nodes.start, nodes.logs

    procs = [start("mm_control.nodes.tracking_node"), start("mm_control.nodes.balancing_node")]
    user = User(namespace)
    ex = SingleThreadedExecutor()
    ex.add_node(user)
    try:
        time.sleep(1.0)  # the plant comes after the controllers, the planner last
        procs.append(
            start(
                "mm_sim.node.plant_node",
                "payload_mass:=1.0",
                f"initial_link_angle:={math.radians(70.0)}",
                f"initial_nut_position:={1.0 * 9.8 * 0.4 / (568 * 0.075)}",
            )
        )
        time.sleep(1.0)
        procs.append(start("mm_control.nodes.planner_node"))
        assert spin_until(ex, lambda: user.truth is not None and user.truth.stamp_ns > 0, 30.0)
        assert spin_until(ex, lambda: user.goals.get_subscription_count() > 0, 30.0)
        # the planner is ready once it has made its first (hold) plan from the feedback
        assert spin_until(ex, lambda: user.plans >= 1, 30.0)
        spin_until(ex, lambda: False, 0.5)
        # The goal stamped ahead, as docs/controllers.md says to across processes: the plant
        # does not wait for a plan in flight, and under load its wall-time latency becomes
        # plant time (seen with a CPU hog: a plan 0.46 s late, the supervisors tripped).
        start_time = user.truth.stamp_ns * 1e-9 + GOAL_AHEAD
        goal = goal_msg([GoalPoint(math.radians(110.0), 1.0)])
        ns_to_stamp(round(start_time * 1e9), goal.header.stamp)
        user.goals.publish(goal)
        assert spin_until(ex, lambda: user.plans >= 2, 30.0), "the goal was planned"
        assert spin_until(ex, lambda: user.truth.stamp_ns * 1e-9 > start_time + 2.0, 60.0)
        assert math.degrees(user.truth.link_angle) == pytest.approx(110.0, abs=0.5)
        assert abs(user.truth.nut_position - 1.0 * 9.8 * 0.4 / (568 * 0.075)) < 0.01
    finally:
        codes = stop_processes(dict(zip((p.name for p in logs), procs, strict=True)))
        ex.remove_node(user)
        user.destroy_node()
        ex.shutdown()
    assert set(codes.values()) == {0}, f"exit codes {codes}\n" + nodes.report()


def test_in_lockstep_a_killed_controller_restarted_rejoins_where_the_plant_waits(
    namespace, tmp_path
):
    """Lockstep, separate processes: while the tracking controller is dead the plant waits
    (re-sending the pending sample); a new process answers it and the run goes on, holding."""
    from mm_msgs_py.shm_cleanup import mapped_segments, orphaned_segments_removed

    nodes = NodeProcesses(namespace, tmp_path)  # (each process's log, shown if it fails)
    start = nodes.start

    procs = {
        "tracking": start("mm_control.nodes.tracking_node", env=killable_env()),
        "balancing": start("mm_control.nodes.balancing_node"),
        "planner": start("mm_control.nodes.planner_node"),
        "plant": start(
            "mm_sim.node.plant_node",
            "peer_timeout:=60.0",
            "payload_mass:=0.35",
            "initial_nut_position:=0.0322066",
            "initial_link_angle:=1.5707963",
        ),
    }
    user = User(namespace)
    ex = SingleThreadedExecutor()
    ex.add_node(user)
    crashed: set = set()
    try:
        assert spin_until(ex, lambda: user.truth is not None and user.truth.stamp_ns > 1e9, 60)
        crashed |= mapped_segments(procs["tracking"].pid)
        procs["tracking"].send_signal(signal.SIGKILL)
        assert procs["tracking"].wait(timeout=10.0) == -signal.SIGKILL
        spin_until(ex, lambda: False, 0.5)
        waiting_at = user.truth.stamp_ns
        spin_until(ex, lambda: False, 1.0)
        assert user.truth.stamp_ns == waiting_at  # the plant waits for the dead peer
        procs["tracking (restarted)"] = start("mm_control.nodes.tracking_node", env=killable_env())
        rejoined = spin_until(ex, lambda: user.truth.stamp_ns > waiting_at + 2e9, 60.0)
        if not rejoined:
            print_stacks(procs["tracking (restarted)"])
        assert rejoined, nodes.report()
        assert abs(user.truth.link_angle - math.pi / 2) < math.radians(0.5)  # still holding
    finally:
        codes = stop_processes(procs)
        ex.remove_node(user)
        user.destroy_node()
        ex.shutdown()
        orphaned_segments_removed(crashed)
    assert codes == EXIT_CODES_AFTER_A_RESTART, nodes.report()
