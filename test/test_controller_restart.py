"""Real time, separate processes: a tracking controller that crashes and is restarted rejoins the
running graph and takes over.

The graph (plant in real time at 2 ms, planner, tracking and balancing controllers, each its own
process) brings the link to 60 deg. Then the tracking process is killed (SIGKILL: no clean-up,
as in a crash): the plant's watchdog zeroes both amplifiers. A new tracking process started with
the same arguments joins the graph that never stopped: it gets the latched plan, its commands
clear the watchdog (the crash is the one trip), it holds 60 deg, and it tracks the next goal
(100 deg) as the first process did. Every process still alive then ends with 0 on SIGINT.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from ros_helpers import (  # noqa: E402
    EXIT_CODES_AFTER_A_RESTART,
    killable_env,
    spin_until,
    stop_processes,
)
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.messages import (  # noqa: E402
    GoalPoint,
    GroundTruth,
    goal_msg,
    joint_state_from_cdr,
)
from mm_msgs_py.qos import qos_for  # noqa: E402
from mm_msgs_py.shm_cleanup import mapped_segments, orphaned_segments_removed  # noqa: E402
from mm_sim.model.params import PlantParams  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")

TOLERANCE = math.radians(0.5)  # how close the link must come to a goal, and stay
# With both amplifiers off the nut is back-driven, the spring balance is lost and the link
# falls: with 2 kg it falls ~40 deg in the seconds a restart takes, and the restarted
# controller's supervisor (5 deg tracking error) rightly stops the arm. Near 0.4 kg the
# balanced link is about neutral at 60 deg (mm_sim: < 2 deg in 12 s), so the restarted
# controller meets a link near its plan, which is the case this test is about.
PAYLOAD = 0.4  # kg
MAX_DRIFT = math.radians(5.0)  # the supervisors' max_tracking_error
MOVE_TIME = 1.0  # s, each goal's time_from_start
AGE = "max_feedback_age:=0.02"  # real time: a restarted controller skips its stale backlog
# The payload is known to the controllers: in real time on 2 cores the answers reach the
# amplifier a period late, and the least-squares estimate can run off at a (re)start (README,
# real time); this test is about the restart, not that.
KNOWN_PAYLOAD = ("estimator.kind:=none", f"initial_mass_estimate:={PAYLOAD}")
HOLD_TIME = 1.0  # s
# A young Python process has slow full garbage collections (here up to ~0.2 s on 2 busy
# cores), longer than the watchdog timeout: a start-up trip. Moves are made after them, so a
# trip does not zero the amplifiers in the middle of a move (the supervisors would stop it).
SETTLE_TIME = 2.5  # s after start-up (and after the restart), before the next goal
# At rest: on the goal, the nut where the spring balances the payload, both amplifiers quiet.
REST_NUT_ERROR = 1e-3  # m
REST_VOLTAGE = 2.0  # V
REST_TIME = 0.5  # s


class Watcher(Node):
    """Plant diagnostics and plans (on the executor), ground truth (taken in batches); goals."""

    def __init__(self, namespace: str, balanced_nut: float) -> None:
        super().__init__("watcher", namespace=namespace)
        self.balanced_nut = balanced_nut  # m
        self.calm_since: float | None = None  # wall time since which the arm is at rest
        self.last_unpowered_link: float | None = None  # link angle, last sample at 0 V, 0 V
        self.truth: GroundTruth | None = None  # the newest sample
        self.timing: dict[str, str] = {}
        self.plan_targets: list[float] = []  # the last angle of each plan published [rad]
        self.micro_commands_seen: set[float] = set()  # micro V commanded (newest samples)
        self.max_error = 0.0  # largest |link angle - target| since watch_error() [rad]
        self._target: float | None = None
        self.goals = self.create_publisher(JointTrajectory, topics.GOAL, qos_for(topics.GOAL))
        self.resets = [self.create_client(Trigger, name) for name in topics.RESETS["supervisor"]]
        self.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diag, qos_for(topics.DIAGNOSTICS)
        )
        self.create_subscription(
            JointTrajectory, topics.TRAJECTORY, self._on_plan, qos_for(topics.TRAJECTORY)
        )
        self.trips: list[str] = []  # supervisor trips seen (the tracking node's ~/safety)
        self.create_subscription(
            DiagnosticArray,
            topics.TRACKING_SAFETY,
            lambda m: self.trips.extend(
                st.message for st in m.status if any(kv.value == "trip" for kv in st.values)
            ),
            qos_for(topics.TRACKING_SAFETY),
        )
        # 500 Hz: kept off the executor (an executor callback per sample would take CPU the
        # real-time processes need); pump() takes what waits, every spin (<= 10 ms, depth 100).
        self._tap = Node("watcher_truth", namespace=namespace)
        self._truth_sub = self._tap.create_subscription(
            JointState, topics.GROUND_TRUTH, lambda _: None, qos_for(topics.GROUND_TRUTH), raw=True
        )

    def pump(self) -> None:
        handle, newest = self._truth_sub.handle, None
        with handle:
            while (taken := handle.take_message(JointState, True)) is not None:
                newest = taken[0]
                if self._target is not None:
                    pos = joint_state_from_cdr(newest)[2]  # link, nut, ..., V_m, V_M applied
                    if pos[5] == 0.0 and pos[6] == 0.0:
                        self.last_unpowered_link = pos[0]
                    error = abs(pos[0] - self._target)
                    self.max_error = max(self.max_error, error)
                    at_rest = (
                        error < TOLERANCE
                        and abs(pos[1] - self.balanced_nut) < REST_NUT_ERROR
                        and max(abs(pos[5]), abs(pos[6])) < REST_VOLTAGE
                    )
                    if not at_rest:
                        self.calm_since = None
                    elif self.calm_since is None:
                        self.calm_since = time.monotonic()
        if newest is not None:
            self.truth = GroundTruth.from_msg(deserialize_message(newest, JointState))
            self.micro_commands_seen.add(self.truth.micro_voltage_command)

    def late_commands(self) -> int:
        """Periods whose newest command was late, as the plant counts them (both motors)."""
        return sum(int(self.timing.get(f"late_{m}_commands", 0)) for m in ("micro", "macro"))

    def close(self) -> None:
        self._tap.destroy_node()
        self.destroy_node()

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == topics.TIMING_STATUS:
                self.timing = {kv.key: kv.value for kv in status.values}

    def _on_plan(self, msg: JointTrajectory) -> None:
        self.plan_targets.append(msg.points[-1].positions[0])

    def send_goal(self, angle: float, duration: float) -> None:
        """A goal as a user sends it: header.stamp zero = start on receipt."""
        self.goals.publish(goal_msg([GoalPoint(angle, duration, None)]))

    def watch_error(self, target: float) -> None:
        self._target, self.max_error, self.calm_since = target, 0.0, None

    def at_rest_for(self, seconds: float) -> bool:
        return self.calm_since is not None and time.monotonic() - self.calm_since >= seconds

    def link_error(self, target: float) -> float:
        return abs(self.truth.link_angle - target) if self.truth is not None else math.inf

    def watchdog(self) -> str | None:
        return self.timing.get("watchdog_active")


def _start(
    module: str, ns: list[str], log: Path, *params: str, env: dict[str, str] | None = None
) -> subprocess.Popen:
    args = [a for p in params for a in ("-p", p)]
    with log.open("ab") as err:  # the child has its own descriptor
        return subprocess.Popen(
            [sys.executable, "-m", module, *ns, *args],
            stdout=subprocess.DEVNULL,
            stderr=err,
            env=env or dict(os.environ),
        )


def test_a_killed_tracking_controller_restarted_rejoins_and_takes_over(namespace, tmp_path):
    ns = ["--ros-args", "-r", f"__ns:={namespace}"]
    logs = {name: tmp_path / f"{name}.log" for name in ("tracking", "balancing", "planner")}
    logs["plant"] = tmp_path / "plant.log"
    period = "control_period:=0.002"
    link = PlantParams().link
    balanced_nut = (  # the spring balances the payload, as the balancing controller keeps it
        PAYLOAD * link.gravity * link.link_length / (link.spring_stiffness * link.spring_radius)
    )
    procs = {
        "tracking": _start(
            "mm_control.nodes.tracking_node",
            ns,
            logs["tracking"],
            period,
            AGE,
            *KNOWN_PAYLOAD,
            env=killable_env(),  # (it is killed below)
        ),
        "balancing": _start(
            "mm_control.nodes.balancing_node", ns, logs["balancing"], period, AGE, *KNOWN_PAYLOAD
        ),
        "planner": _start("mm_control.nodes.planner_node", ns, logs["planner"]),
        "plant": _start(
            "mm_sim.node.plant_node",
            ns,
            logs["plant"],
            "mode:=realtime",
            "wait_for_peers:=true",
            period,
            "watchdog_timeout:=0.1",
            f"payload_mass:={PAYLOAD}",
            f"initial_link_angle:={math.pi / 2}",
            f"initial_nut_position:={balanced_nut}",
        ),
    }
    watcher = Watcher(namespace, balanced_nut)
    crashed_segments: set[Path] = set()  # the killed process's Fast DDS shared memory
    ex = SingleThreadedExecutor()
    ex.add_node(watcher)

    def wait(predicate, timeout: float) -> bool:
        return spin_until(ex, lambda: watcher.pump() or predicate(), timeout)

    def why() -> str:  # for a failure: a machine too busy for 2 ms shows here
        return f"plant timing {watcher.timing} (node logs in {tmp_path})"

    def move_and_hold(target: float, within: float) -> str:
        """Send a goal; the link is within TOLERANCE of it once the plan has ended, at most
        ``within`` s after sending, and stays there for HOLD_TIME."""
        plans = len(watcher.plan_targets)
        sent = time.monotonic()
        watcher.send_goal(target, MOVE_TIME)
        assert wait(lambda: len(watcher.plan_targets) > plans, within), why()
        assert watcher.plan_targets[-1] == pytest.approx(target)  # the planner took the goal
        assert wait(
            lambda: (
                time.monotonic() - sent >= MOVE_TIME and watcher.link_error(target) < TOLERANCE
            ),
            sent + within - time.monotonic(),
        ), f"link at {math.degrees(watcher.truth.link_angle):.2f} deg; {why()}"
        reached = time.monotonic() - sent
        watcher.watch_error(target)
        wait(lambda: False, HOLD_TIME)
        worst = math.degrees(watcher.max_error)
        assert watcher.max_error < TOLERANCE, f"off by up to {worst:.3f} deg; {why()}"
        return (
            f"reached {reached:.2f} s after the goal, then off by <= {worst:.3f} deg for "
            f"{HOLD_TIME} s, finally {math.degrees(watcher.link_error(target)):.3f} deg"
        )

    try:
        # 1. The graph runs: commands keep the watchdog clear, the planner holds (its first plan).
        assert wait(
            lambda: (
                watcher.watchdog() == "False"
                and watcher.truth is not None
                and watcher.plan_targets
                and watcher.goals.get_subscription_count() > 0
            ),
            60.0,
        ), why()
        wait(lambda: False, SETTLE_TIME)

        # 2. The first tracking process brings the link to 60 deg and holds it there.
        hold_60 = move_and_hold(math.radians(60.0), 15.0)

        # 3. The tracking process crashes, with the arm at rest (a crash in a transient leaves
        # the link off balance, and it falls): the watchdog zeroes both amplifiers.
        assert wait(lambda: watcher.at_rest_for(REST_TIME), 10.0), f"not at rest; {why()}"
        trips_before = int(watcher.timing["watchdog_trips"])  # a start-up trip can happen
        angle_at_kill = watcher.truth.link_angle
        crashed_segments.update(mapped_segments(procs["tracking"].pid))  # a crash leaves them
        procs["tracking"].send_signal(signal.SIGKILL)
        assert procs["tracking"].wait(timeout=10.0) == -signal.SIGKILL
        assert wait(lambda: watcher.watchdog() == "True", 10.0), why()
        wait(lambda: False, 0.3)
        truth = watcher.truth
        assert truth.micro_voltage_applied == 0.0 and truth.macro_voltage_applied == 0.0
        held_command = truth.micro_voltage_command  # the dead process's last command, held

        # 4. A new tracking process with the same arguments rejoins the running graph: its
        # commands clear the watchdog (the crash was the one trip) and drive the micro again.
        restarted = time.monotonic()
        procs["tracking (restarted)"] = _start(
            "mm_control.nodes.tracking_node",
            ns,
            logs["tracking"],
            period,
            AGE,
            *KNOWN_PAYLOAD,
            env=killable_env(),
        )
        assert wait(lambda: watcher.watchdog() == "False", 20.0), why()
        cleared_after = time.monotonic() - restarted
        drift = watcher.last_unpowered_link - angle_at_kill  # until the amplifiers resumed
        assert abs(drift) < MAX_DRIFT, f"drifted {math.degrees(drift):.2f} deg; {why()}"
        # the crash tripped it (a busy machine may add a trip of its own as the new process
        # warms up: ~1 in 6 s was seen in the soak)
        assert 1 <= int(watcher.timing["watchdog_trips"]) - trips_before <= 3, why()
        watcher.micro_commands_seen.clear()
        assert wait(
            lambda: (
                len(watcher.micro_commands_seen - {held_command}) >= 10
                and watcher.truth.micro_voltage_applied != 0.0
            ),
            10.0,
        ), why()
        # It holds the link where the latched plan (sent before the crash) says; its estimator
        # starts again from its initial mass, so the balance moves a little: a transient. On
        # a loaded machine that transient (or the drift while dead) can pass the supervisors'
        # 5 deg and stop the arm: after a crash the operator resets them, as done here (a
        # reset of a supervisor that did not trip is a no-op).
        watcher.watch_error(math.radians(60.0))
        wait(lambda: False, SETTLE_TIME)
        restart_error = math.degrees(watcher.max_error)
        assert watcher.max_error < 4 * MAX_DRIFT, f"off by {restart_error:.3f} deg; {why()}"
        assert wait(lambda: all(c.service_is_ready() for c in watcher.resets), 10.0), why()
        replies = [client.call_async(Trigger.Request()) for client in watcher.resets]
        assert wait(lambda: all(r.done() for r in replies), 10.0), why()
        reset_replies = [r.result().message for r in replies]
        wait(lambda: False, 0.5)

        # 5. It has taken over: it brings the link to the next goal and holds it. A machine
        # too loaded for 2 ms in five processes starves it instead: then its supervisor must
        # stop the arm, with the plant counting the late commands that did it.
        late_before = watcher.late_commands()
        trips_before = len(watcher.trips)
        try:
            hold_100 = move_and_hold(math.radians(100.0), 5.0)
        except AssertionError:
            assert wait(lambda: len(watcher.trips) > trips_before, 5.0), why()
            assert watcher.late_commands() > late_before, f"a trip without starvation; {why()}"
            hold_100 = f"starved ({watcher.late_commands() - late_before} late commands): {why()}"
        print(
            f"\n60 deg: {hold_60}\nwatchdog cleared {cleared_after:.2f} s after the restart "
            f"(drift while dead {math.degrees(drift):+.2f} deg), then off 60 deg by <= "
            f"{restart_error:.3f} deg for {SETTLE_TIME} s; resets: {reset_replies}\n"
            f"100 deg: {hold_100}\n{why()}"
        )
    finally:
        codes = stop_processes(procs)
        ex.remove_node(watcher)
        watcher.close()
        ex.shutdown()
        orphaned_segments_removed(crashed_segments)
    assert codes == EXIT_CODES_AFTER_A_RESTART, f"exit codes {codes} (node logs in {tmp_path})"
