"""The recorder (mm_recorder) and bag repair: real rclpy nodes, real bags, real signals."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import yaml

rclpy = pytest.importorskip("rclpy")
pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import killable_env, spin_until  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

from mm_control.bags.recorder_node import RecorderNode  # noqa: E402
from mm_control.bags.repair import repair_bag  # noqa: E402
from mm_control.bags.writer import BagWriter  # noqa: E402
from mm_msgs_py import topics  # noqa: E402
from mm_msgs_py.qos import qos_for  # noqa: E402
from mm_msgs_py.validation import ParameterError  # noqa: E402
from mm_sim.node.plant_node import PlantNode  # noqa: E402
from mm_sim.node.scripted_demo import ScriptedCommander, demo_profile  # noqa: E402

pytestmark = pytest.mark.usefixtures("ros")
MS = 1_000_000


def count_publishes(node: Node, counts: Counter) -> None:
    """Wrap every publisher of ``node`` so ``counts[topic]`` counts what it publishes."""
    for pub in node.publishers:
        original = pub.publish

        def publish(msg, _original=original, _topic=pub.topic_name) -> None:
            counts[_topic] += 1
            _original(msg)

        pub.publish = publish


def read_with_rosbags(bag: Path) -> list[tuple[str, int, object]]:
    """(topic, log time, decoded message) of every message, in the reader's order."""
    with AnyReader([bag]) as reader:
        return [
            (conn.topic, t, reader.deserialize(raw, conn.msgtype))
            for conn, t, raw in reader.messages()
        ]


def read_with_mcap(bag: Path) -> tuple[Counter, int]:
    """Per-topic counts of the messages the mcap + mcap-ros2-support readers decode."""
    (mcap_file,) = bag.glob("*.mcap")
    counts: Counter = Counter()
    with mcap_file.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            counts[channel.topic] += 1
        stats = reader.get_summary().statistics.message_count
    return counts, stats


def metadata_counts(bag: Path) -> tuple[int, dict[str, int]]:
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    per_topic = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    return info["message_count"], per_topic


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


# --- 1. the full lockstep graph, 10 s at 1 kHz -----------------------------------------------
def test_ten_second_lockstep_run_is_recorded_completely_in_sim_time(namespace, executor, tmp_path):
    bag = tmp_path / "run"
    plant = PlantNode(namespace=namespace, parameter_overrides=[Parameter("duration", value=10.0)])
    commander = ScriptedCommander(demo_profile, namespace=namespace)
    recorder = RecorderNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("output", value=str(bag)),
        ],
    )
    published: Counter = Counter()
    count_publishes(plant, published)
    count_publishes(commander, published)
    for node in (recorder, plant, commander):
        executor.add_node(node)

    start = time.monotonic()
    assert spin_until(executor, lambda: plant.finished, 120.0), "lockstep run did not finish"
    run_wall = time.monotonic() - start
    recorded = [t for t in published if t in recorder.received]
    assert spin_until(
        executor, lambda: all(recorder.received[t] == published[t] for t in recorded), 10.0
    ), f"received {recorder.received} != published {dict(published)}"
    spin_until(executor, lambda: False, 0.2)  # nothing more may arrive
    recorder.close()

    ns = namespace
    feedback, truth = f"{ns}/{topics.MOTOR_FEEDBACK}", f"{ns}/{topics.GROUND_TRUTH}"
    micro, macro = f"{ns}/{topics.MICRO_VOLTAGE_COMMAND}", f"{ns}/{topics.MACRO_VOLTAGE_COMMAND}"
    diagnostics = f"{ns}/{topics.DIAGNOSTICS}"
    # What was published: samples 0..10000 (one feedback + truth + clock each, plus a feedback
    # per re-send), diagnostics every 100 samples, both commands once per answered sample.
    samples = 10_001
    assert published[topics.CLOCK] == samples
    assert published[truth] == samples
    assert published[feedback] == samples + plant.stepping.resends
    assert published[diagnostics] == 101
    assert published[micro] == published[macro] == len(commander.feedback) == samples

    # Written == received == published, per topic; silent graph topics are in the bag, empty.
    expected = {t: published[t] for t in recorder.received}
    assert recorder.received == expected
    assert recorder.written == expected
    total, per_topic = metadata_counts(bag)
    assert per_topic == expected
    assert set(per_topic) == {recorder.resolve_topic_name(t) for t in topics.TOPIC_TYPES}, (
        "every graph topic, /clock absolute"
    )
    assert (
        total == sum(published[t] for t in recorded) == 5 * samples + 101 + plant.stepping.resends
    )

    # rosbags reads and decodes every message; log times are sim times.
    messages = read_with_rosbags(bag)
    assert Counter(t for t, _, _ in messages) == {t: n for t, n in expected.items() if n}
    log_times = [t for _, t, _ in messages]
    assert log_times == sorted(log_times), "log times are monotone"
    assert log_times[0] == 0 and log_times[-1] == 10_000 * MS
    by_topic: dict[str, list[tuple[int, object]]] = {}
    for topic, t, msg in messages:
        by_topic.setdefault(topic, []).append((t, msg))
    first_feedback_time, first_feedback = by_topic[feedback][0]
    assert first_feedback_time == 0 and stamp_ns(first_feedback) == 0
    for topic in (feedback, truth, diagnostics):
        assert all(t == stamp_ns(m) for t, m in by_topic[topic]), f"{topic}: log time = stamp"
    clock_times = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for _, c in by_topic["/clock"]]
    assert [t for t, _ in by_topic["/clock"]] == clock_times == [k * MS for k in range(samples)]
    assert sorted({stamp_ns(m) for _, m in by_topic[feedback]}) == clock_times
    # The command answering sample k arrives at sim time k and carries the profile's value.
    for k, ((t_m, m), (t_M, M)) in enumerate(zip(by_topic[micro], by_topic[macro], strict=True)):
        assert t_m == t_M == k * MS
        assert (m.data, M.data) == demo_profile(k * 1e-3)

    # The mcap + mcap-ros2-support readers decode every message too.
    mcap_counts, mcap_total = read_with_mcap(bag)
    assert mcap_counts == Counter({t: n for t, n in expected.items() if n})
    assert mcap_total == total
    print(
        f"\n10 s lockstep run: {total} messages in {run_wall:.1f} s wall "
        f"({total / run_wall:.0f} msg/s recorded), {recorder.bag.chunks_written} chunks, "
        f"resends {plant.stepping.resends}; per topic {dict(expected)}"
    )


def test_under_the_events_executor_the_recording_is_complete_and_in_sim_time(namespace, tmp_path):
    """rclpy's EventsExecutor ignores callback groups: the callbacks queue for ``poll``."""
    from rclpy.experimental import EventsExecutor

    bag = tmp_path / "ev"
    plant = PlantNode(namespace=namespace, parameter_overrides=[Parameter("duration", value=1.0)])
    commander = ScriptedCommander(demo_profile, namespace=namespace)
    recorder = RecorderNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("use_sim_time", value=True),
            Parameter("output", value=str(bag)),
        ],
    )
    published: Counter = Counter()
    count_publishes(plant, published)
    count_publishes(commander, published)
    executor = EventsExecutor()
    try:
        for node in (recorder, plant, commander):
            executor.add_node(node)
        assert spin_until(executor, lambda: plant.finished, 60.0)
        spin_until(executor, lambda: False, 0.3)
        recorder.close()
    finally:
        for node in (recorder, plant, commander):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
    expected = {t: published[t] for t in recorder.received}
    assert recorder.written == expected
    assert expected[f"{namespace}/{topics.MOTOR_FEEDBACK}"] == 1001 + plant.stepping.resends
    assert metadata_counts(bag)[1] == expected
    messages = read_with_rosbags(bag)
    assert len(messages) == sum(expected.values()) == 5 * 1001 + 11 + plant.stepping.resends
    for topic, t, msg in messages:
        if hasattr(msg, "header"):
            assert t == stamp_ns(msg), f"{topic}: log time {t} != stamp {stamp_ns(msg)}"


# --- topic selection ---------------------------------------------------------------------
def test_topic_list_and_regex_select_what_is_recorded_including_discovered_topics(
    namespace, executor, tmp_path
):
    bag = tmp_path / "sel"
    plant = PlantNode(namespace=namespace, parameter_overrides=[Parameter("duration", value=0.2)])
    commander = ScriptedCommander(demo_profile, namespace=namespace)
    extra = Node("extra_talker", namespace=namespace)
    extra_pub = extra.create_publisher(String, "extra/voltage_command_log", 10)
    recorder = RecorderNode(
        namespace=namespace,
        parameter_overrides=[
            Parameter("output", value=str(bag)),
            Parameter("topics", value=["plant/ground_truth"]),
            Parameter("topic_regex", value="voltage_command"),
            Parameter("discovery_period", value=0.1),
        ],
    )
    for node in (recorder, plant, commander, extra):
        executor.add_node(node)
    extra_topic = f"{namespace}/extra/voltage_command_log"
    assert spin_until(executor, lambda: extra_topic in recorder.received, 10.0), "discovered"
    assert spin_until(executor, lambda: extra_pub.get_subscription_count() > 0, 10.0)
    for i in range(3):
        extra_pub.publish(String(data=f"line {i}"))
    assert spin_until(executor, lambda: plant.finished, 60.0)
    spin_until(executor, lambda: recorder.received[extra_topic] == 3, 5.0)
    spin_until(executor, lambda: False, 0.2)
    recorder.close()

    _, per_topic = metadata_counts(bag)
    assert per_topic == {
        f"{namespace}/plant/ground_truth": 201,
        f"{namespace}/micro_motor/voltage_command": 201,
        f"{namespace}/macro_motor/voltage_command": 201,
        extra_topic: 3,
    }
    strings = [m.data for t, _, m in read_with_rosbags(bag) if t == extra_topic]
    assert strings == ["line 0", "line 1", "line 2"]
    # Wall-clock log times when use_sim_time is off: the DDS reception times, in this decade.
    log_times = [t for _, t, _ in read_with_rosbags(bag)]
    assert all(1.5e18 < t < 2.5e18 for t in log_times)


def test_an_existing_output_directory_is_a_configuration_error(namespace, tmp_path):
    with pytest.raises(ParameterError, match="exists already"):
        RecorderNode(
            namespace=namespace, parameter_overrides=[Parameter("output", value=str(tmp_path))]
        )


# --- 2./3. the recorder as a process -------------------------------------------------------
def start_recorder(namespace: str, bag: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mm_control.bags.recorder_node",
            "--ros-args",
            "-r",
            f"__ns:={namespace}",
            "-p",
            f"output:={bag}",
        ],
        env=killable_env(),  # (one test kills it with SIGKILL)
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )


@pytest.fixture
def talker(namespace):
    """A test-side node publishing on the micro voltage topic (the contract's QoS)."""
    node = Node("talker", namespace=namespace)
    pub = node.create_publisher(
        Float64, topics.MICRO_VOLTAGE_COMMAND, qos_for(topics.MICRO_VOLTAGE_COMMAND)
    )
    yield pub
    node.destroy_node()


def wait_for_subscriber(pub, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while pub.get_subscription_count() == 0:
        assert proc.poll() is None, proc.stdout.read().decode()
        assert time.monotonic() < deadline, "the recorder never subscribed"
        time.sleep(0.05)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_recorder_process_closes_a_complete_bag_on_signal_within_two_seconds(
    sig, namespace, talker, tmp_path
):
    bag = tmp_path / "bag"
    proc = start_recorder(namespace, bag)
    try:
        wait_for_subscriber(talker, proc)
        time.sleep(0.5)  # both ends matched
        for i in range(500):
            talker.publish(Float64(data=float(i)))
            time.sleep(0.001)
        time.sleep(1.0)  # let it take them (it polls every 10 ms)
        start = time.monotonic()
        proc.send_signal(sig)
        code = proc.wait(timeout=10.0)
        elapsed = time.monotonic() - start
        output = proc.stdout.read().decode()
        assert code == 0, output
        assert elapsed < 2.0, f"took {elapsed:.2f} s to exit"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    micro = f"{namespace}/{topics.MICRO_VOLTAGE_COMMAND}"
    total, per_topic = metadata_counts(bag)
    mcap_counts, mcap_total = read_with_mcap(bag)
    assert total == mcap_total == sum(mcap_counts.values()) == 500
    assert per_topic[micro] == mcap_counts[micro] == 500
    values = [m.data for t, _, m in read_with_rosbags(bag) if t == micro]
    assert values == [float(i) for i in range(500)]
    assert f"{micro}: received 500, written 500" in output
    assert repair_bag(bag).was_complete, "nothing to repair after a signal"


def test_after_kill_9_the_repaired_bag_holds_a_prefix_of_what_was_published(
    namespace, talker, tmp_path
):
    bag = tmp_path / "bag"
    proc = start_recorder(namespace, bag)
    sent_at: list[float] = []
    try:
        wait_for_subscriber(talker, proc)
        time.sleep(0.5)
        start = time.monotonic()
        while time.monotonic() - start < 3.0:  # ~1 kHz for 3 s
            talker.publish(Float64(data=float(len(sent_at))))
            sent_at.append(time.monotonic())
            time.sleep(0.001)
        kill_time = time.monotonic()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not (bag / "metadata.yaml").exists(), "a killed recorder writes no metadata"
    from mm_control.bags.reader import load_run
    from mm_control.bags.run_data import BagError

    with pytest.raises(BagError, match="run `mm_arm repair"):  # the analysis says what to do
        load_run(bag)

    report = repair_bag(bag)
    assert report.repaired and report.chunks >= 1
    micro = f"{namespace}/{topics.MICRO_VOLTAGE_COMMAND}"
    values = [m.data for t, _, m in read_with_rosbags(bag) if t == micro]
    recovered = len(values)
    assert values == [float(i) for i in range(recovered)], "a prefix, in order, without gaps"
    older_than_1s = sum(1 for t in sent_at if t <= kill_time - 1.0)
    assert recovered >= older_than_1s, (
        f"recovered {recovered} of {len(sent_at)}; {older_than_1s} were sent > 1 s before kill"
    )
    total, per_topic = metadata_counts(bag)
    mcap_counts, mcap_total = read_with_mcap(bag)
    assert total == mcap_total == report.messages == recovered
    assert per_topic[micro] == mcap_counts[micro] == recovered
    lost = len(sent_at) - recovered
    lost_s = kill_time - sent_at[recovered - 1] if recovered else float("inf")
    print(
        f"\nkill -9: {recovered} of {len(sent_at)} messages recovered in {report.chunks} chunks; "
        f"lost {lost} (the last {lost_s:.2f} s before the kill)"
    )
    assert repair_bag(bag).was_complete, "a repaired bag needs no second repair"


# --- repair, ROS-free --------------------------------------------------------------------
def test_repair_recovers_every_complete_chunk_of_a_file_cut_anywhere(tmp_path):
    source = tmp_path / "src"
    writer = BagWriter(source, chunk_bytes=4096)
    writer.add_topic("/a", "std_msgs/msg/Float64")
    writer.add_topic("/b", "std_msgs/msg/Float64")
    float64 = __import__("struct").Struct("<4sd")
    for i in range(2000):
        writer.write("/a" if i % 3 else "/b", i * MS, float64.pack(b"\x00\x01\x00\x00", float(i)))
    writer.abort()  # what kill -9 leaves: chunks on disk, no summary, no metadata.yaml
    data = (source / "src.mcap").read_bytes()
    assert not (source / "metadata.yaml").exists()

    recovered_before = -1
    for cut in (len(data), len(data) - 1, len(data) * 2 // 3, len(data) // 3, 5000, 100, 3, 0):
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / "cut.mcap").write_bytes(data[:cut])
        report = repair_bag(bag)
        values = [m.data for _, _, m in read_with_rosbags(bag)] if report.messages else []
        assert values == [float(i) for i in range(report.messages)], f"cut at {cut}: a prefix"
        assert report.bytes_scanned + report.bytes_discarded == cut
        assert (bag / "cut.mcap.damaged").read_bytes() == data[:cut], "the damaged file is kept"
        if recovered_before >= 0:
            assert report.messages <= recovered_before
        recovered_before = report.messages
        if cut == len(data):  # all but the chunk that was still open (<= 4 KiB of records)
            assert report.messages == sum(1 for _ in _complete_messages(data)) > 2000 - 100
    assert recovered_before == 0


def _complete_messages(data: bytes):
    from io import BytesIO

    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    try:
        for record in StreamReader(BytesIO(data)).records:
            if isinstance(record, Message):
                yield record
    except Exception:  # the end of an unfinished file
        return


def test_repair_command_line_reports_and_leaves_a_complete_bag_alone(tmp_path):
    bag = tmp_path / "ok"
    writer = BagWriter(bag)
    writer.add_topic("/a", "std_msgs/msg/Float64")
    writer.write("/a", 5, b"\x00\x01\x00\x00" + b"\x00" * 8)
    writer.close()
    before = (bag / "ok.mcap").read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "mm_control.bags.repair", str(bag)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert "complete, nothing to repair (1 messages)" in proc.stdout
    assert (bag / "ok.mcap").read_bytes() == before
    proc = subprocess.run(
        [sys.executable, "-m", "mm_control.bags.repair", str(tmp_path / "missing")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1 and "no such bag directory" in proc.stderr
