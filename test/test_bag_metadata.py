"""Every kind of bag the project writes has a metadata.yaml that states its content: start,
duration, message counts per topic and in total, QoS, the file entry, as the mcap and rosbags
readers read the bag (``bag_helpers.check_bag_metadata``).

The kinds: the writer itself (a lockstep bag from plant time 0, a wall-clock bag, an empty
one), the synthetic bag (``bags/synth.py``), ``mm_arm repair`` of a truncated bag, the recorder
alone (``mm_recorder``), ``mm_stack --record``, ``mm_arm run`` and ``mm_arm up --record``.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from bag_helpers import check_bag_metadata
from rclpy.qos import DurabilityPolicy, QoSProfile

from mm_control.bags.writer import BagWriter, qos_from_rclpy
from mm_msgs_py import topics
from mm_msgs_py.cdr import clock_cdr, float64_cdr

MS = 1_000_000
RELIABLE = qos_from_rclpy(QoSProfile(depth=10))
LATCHED = qos_from_rclpy(QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
CONFIG = Path(__file__).resolve().parents[1] / "config"


def mm_arm(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mm_control.cli", *args],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


# --- the writer, ROS-free -------------------------------------------------------------------
def test_a_lockstep_bag_from_plant_time_zero_starts_at_zero_and_lasts_the_run(tmp_path):
    bag = BagWriter(tmp_path / "lockstep", chunk_bytes=4096)
    bag.add_topic(topics.CLOCK, "rosgraph_msgs/msg/Clock", [RELIABLE])
    bag.add_topic("/j/micro_motor/voltage_command", "std_msgs/msg/Float64", [RELIABLE, LATCHED])
    bag.add_topic("/j/trajectory", "trajectory_msgs/msg/JointTrajectory", [LATCHED])  # empty
    for k in range(1500):  # samples 0 .. 1.499 s, /clock first, one batch a sample
        bag.write_many(
            [(k * MS, topics.CLOCK, clock_cdr(k * MS))]
            + ([(k * MS, "/j/micro_motor/voltage_command", float64_cdr(0.1 * k))] if k % 3 else [])
        )
    bag.close()
    content = check_bag_metadata(tmp_path / "lockstep")
    assert content.first_ns == 0 and content.last_ns == 1499 * MS
    info = content.information
    assert info["starting_time"] == {"nanoseconds_since_epoch": 0}
    assert info["duration"] == {"nanoseconds": 1499 * MS}
    assert content.counts == {
        topics.CLOCK: 1500,
        "/j/micro_motor/voltage_command": 1000,
        "/j/trajectory": 0,
    }
    assert bag.chunks_written > 3  # (chunked as it went, not only at close)


def test_a_wall_clock_bag_starts_at_its_first_epoch_log_time(tmp_path):
    bag = BagWriter(tmp_path / "wall")
    bag.add_topic("/a", "std_msgs/msg/Float64", [RELIABLE])
    bag.add_topic("/b", "std_msgs/msg/Float64")
    t0 = 1_766_000_000_123_456_789
    for i in range(300):  # /b's log times run a little behind /a's: min and max are not ends
        bag.write("/a", t0 + 7 + i * MS, float64_cdr(i))
        bag.write("/b", t0 + i * MS, float64_cdr(-i))
    bag.close()
    content = check_bag_metadata(tmp_path / "wall")
    assert (content.first_ns, content.last_ns) == (t0, t0 + 7 + 299 * MS)


def test_a_bag_without_messages_starts_at_zero_and_lasts_zero(tmp_path):
    bag = BagWriter(tmp_path / "empty")
    bag.add_topic("/a", "std_msgs/msg/Float64", [RELIABLE])
    bag.close()
    content = check_bag_metadata(tmp_path / "empty")
    assert content.total == 0 and content.counts == {"/a": 0}


def test_the_synthetic_bag_states_its_content(tmp_path):
    from mm_control.bags.synth import write_run_bag
    from mm_control.runs.scenarios import pick_and_place

    scenario = dataclasses.replace(pick_and_place(), duration=0.4)
    write_run_bag(tmp_path / "synth", scenario, namespace="j2")
    content = check_bag_metadata(tmp_path / "synth")
    assert content.first_ns == 0 and content.counts["/j2/motors/feedback"] == 401


def test_repair_of_a_truncated_bag_writes_the_metadata_of_what_it_kept(tmp_path):
    source = tmp_path / "src"
    writer = BagWriter(source, chunk_bytes=4096)
    writer.add_topic("/a", "std_msgs/msg/Float64", [RELIABLE])
    writer.add_topic("/b", "std_msgs/msg/Float64", [LATCHED])
    for i in range(3000):
        writer.write("/a" if i % 4 else "/b", 5 * MS + i * MS, float64_cdr(float(i)))
    writer.abort()  # what kill -9 leaves: chunks on disk, no summary, no metadata.yaml
    data = (source / "src.mcap").read_bytes()
    bag = tmp_path / "cut"
    bag.mkdir()
    (bag / "cut.mcap").write_bytes(data[: len(data) * 2 // 3])
    proc = mm_arm("repair", str(bag), timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "repaired" in proc.stdout
    content = check_bag_metadata(bag)
    assert 1000 < content.total < 2000 and content.first_ns == 5 * MS
    assert content.last_ns == 5 * MS + (content.total - 1) * MS  # a prefix
    # a killed recorder's bag (nothing cut off but the open chunk), repaired
    whole = tmp_path / "whole"
    whole.mkdir()
    (whole / "whole.mcap").write_bytes(data)
    assert mm_arm("repair", str(whole), timeout=120).returncode == 0
    assert check_bag_metadata(whole).total > 3000 - 200


# --- the bags of the graph ------------------------------------------------------------------
@pytest.mark.usefixtures("ros")
def test_the_recorder_alone_writes_the_metadata_of_what_it_recorded(namespace, tmp_path):
    from rclpy.node import Node
    from std_msgs.msg import Float64
    from test_recorder import start_recorder, wait_for_subscriber

    from mm_msgs_py.qos import qos_for

    node = Node("metadata_talker", namespace=namespace)
    talker = node.create_publisher(
        Float64, topics.MICRO_VOLTAGE_COMMAND, qos_for(topics.MICRO_VOLTAGE_COMMAND)
    )
    bag = tmp_path / "bag"
    proc = start_recorder(namespace, bag)
    try:
        wait_for_subscriber(talker, proc)
        time.sleep(0.5)  # (both ends matched)
        for i in range(300):
            talker.publish(Float64(data=float(i)))
            time.sleep(0.001)
        time.sleep(1.0)  # (it polls every 10 ms)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=10.0) == 0, proc.stdout.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    content = check_bag_metadata(bag)
    micro = f"{namespace}/{topics.MICRO_VOLTAGE_COMMAND}"
    assert content.counts[micro] == 300
    assert content.first_ns > 1_700_000_000 * 10**9  # wall clock: epoch time
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in content.information["topics_with_message_count"]
    }
    assert [p["reliability"] for p in qos[micro]] == ["reliable"]  # the talker's offer


@pytest.mark.usefixtures("ros")
def test_the_stack_in_lockstep_writes_a_bag_with_its_metadata(namespace, tmp_path):
    from test_stack import stack

    bag = tmp_path / "bag"
    proc = stack(namespace, "--record", str(bag), ros=("-p", "duration:=0.3"))
    try:
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err[-3000:]
    content = check_bag_metadata(bag)
    ns = namespace.rstrip("/")
    assert content.counts[f"{ns}/{topics.MOTOR_FEEDBACK}"] == 301
    assert content.first_ns > 1_700_000_000 * 10**9  # (its recorder is on the wall clock)


def test_mm_arm_run_writes_a_bag_from_zero_with_its_metadata(tmp_path):
    scenario = tmp_path / "short.yaml"
    scenario.write_text(
        textwrap.dedent(
            f"""\
            name: short
            duration: 0.5
            seed: 0
            controller_config: {CONFIG / "controllers.yaml"}
            plant:
              payload_mass: 2.0
              initial_link_angle_deg: 60
              initial_nut_position: 0.032206572769953055
            events:
              - {{t: 0.0, goal_deg: 62, duration: 0.3}}
            """
        )
    )
    proc = mm_arm("run", str(scenario), "-o", str(tmp_path / "out"), "--no-plots")
    assert proc.returncode == 0, proc.stderr[-3000:]
    content = check_bag_metadata(tmp_path / "out" / "bag")
    assert content.first_ns == 0 and content.last_ns == 500 * MS
    assert content.counts["/motors/feedback"] == 501
    assert content.counts["/trajectory"] >= 1


def test_mm_arm_up_record_writes_a_wall_clock_bag_with_its_metadata(executor, namespace, tmp_path):
    from rclpy.node import Node
    from ros_helpers import spin_until
    from sensor_msgs.msg import JointState
    from test_bringup import STARTUP_TIMEOUT, STOP_TIMEOUT, Output, mm_arm_up

    from mm_msgs_py.qos import qos_for

    bag = tmp_path / "bag"
    proc = mm_arm_up("--ns", namespace, "--record", str(bag), "--log-dir", str(tmp_path / "logs"))
    out = Output(proc)
    try:
        assert out.wait_for(proc, "Ctrl-C", STARTUP_TIMEOUT), out.text
        node = Node("metadata_observer", namespace=namespace)
        executor.add_node(node)
        feedback: list[int] = []
        node.create_subscription(
            JointState,
            topics.MOTOR_FEEDBACK,
            lambda msg: feedback.append(1),
            qos_for(topics.MOTOR_FEEDBACK),
        )
        assert spin_until(executor, lambda: len(feedback) >= 100, 60.0), out.text
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=STOP_TIMEOUT) == 0, out.text
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    content = check_bag_metadata(bag)
    ns = namespace.rstrip("/")
    assert content.counts[f"{ns}/{topics.MOTOR_FEEDBACK}"] >= 100
    assert content.first_ns > 1_700_000_000 * 10**9  # (its recorder is on the wall clock)
    assert content.information["duration"]["nanoseconds"] > 0
