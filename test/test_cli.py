"""``mm_arm`` end to end, as a user runs it: scenario in, bag + report + plots out."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
from rosbags.highlevel import AnyReader

SCENARIO = Path(__file__).resolve().parents[1] / "config" / "scenarios" / "default_controller.yaml"


def mm_arm(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "mm_control.cli", *args],
        env=dict(os.environ),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def read_stream(bag: Path) -> list[tuple[str, int, bytes]]:
    """(topic, log time, CDR bytes) of every message in order. The bytes are written again
    by rosbags from the decoded message: the middleware leaves the alignment padding after a
    string as it finds it in its buffer (seen in one run of five), which is not content."""
    with AnyReader([bag]) as reader:
        return [(c.topic, t, _canonical(reader, d, c.msgtype)) for c, t, d in reader.messages()]


def _canonical(reader: AnyReader, raw: bytes, msgtype: str) -> bytes:
    msg = reader.deserialize(raw, msgtype)
    return bytes(reader.typestore.serialize_cdr(msg, msgtype))


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    first = mm_arm("run", str(SCENARIO), "-o", str(out / "a"))
    second = mm_arm("run", str(SCENARIO), "-o", str(out / "b"), "--no-plots")
    assert first.returncode == 0, first.stderr[-2000:]
    assert second.returncode == 0, second.stderr[-2000:]
    return out, first


def test_run_writes_a_bag_a_report_and_plots(two_runs):
    out, first = two_runs
    assert (out / "a" / "bag" / "metadata.yaml").is_file()
    report = json.loads((out / "a" / "report.json").read_text())
    assert report, "report.json has content"
    plots = sorted((out / "a" / "plots").glob("*.png"))
    assert len(plots) >= 8 and all(p.stat().st_size > 10_000 for p in plots)
    assert "Tracking" in first.stdout and "bag:" in first.stdout


def test_same_scenario_and_seed_give_the_same_recorded_stream(two_runs):
    out, _ = two_runs
    a, b = read_stream(out / "a" / "bag"), read_stream(out / "b" / "bag")
    assert len(a) > 30_000
    assert a == b, "same messages, topics, log times and payload bytes, in the same order"
    feedback = [t for topic, t, _ in a if topic == "/motors/feedback"]
    assert feedback == [k * 1_000_000 for k in range(len(feedback))], "log time = sim time"


def test_analyze_and_compare_read_the_bags(two_runs, tmp_path):
    out, _ = two_runs
    res = mm_arm("analyze", str(out / "a" / "bag"), "--json", str(tmp_path / "r.json"))
    assert res.returncode == 0, res.stderr[-2000:]
    assert json.loads((tmp_path / "r.json").read_text())
    res = mm_arm("compare", str(out / "a" / "bag"), str(out / "b" / "bag"))
    assert res.returncode == 0, res.stderr[-2000:]


def test_a_bad_scenario_is_refused_before_anything_starts(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("duration: 2.0\nevents:\n  - {t: 1.0, goal_deg: 175, duration: 1.0}\n")
    res = mm_arm("run", str(bad), "-o", str(tmp_path / "out"), timeout=60)
    assert res.returncode == 2 and "outside the link range" in res.stderr
    assert not (tmp_path / "out").exists()


def test_the_help_gives_every_verb_a_one_line_description():
    result = subprocess.run(
        [sys.executable, "-m", "mm_control.cli", "--help"],
        env={**os.environ, "COLUMNS": "80"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    from mm_control.cli import VERB_HELP

    lines = result.stdout.splitlines()
    for verb in ("run", *VERB_HELP):
        (i,) = [i for i, ln in enumerate(lines) if ln.split()[:1] == [verb]]
        description = lines[i].split(None, 1)[1]
        assert len(description) > 20 and "--help" not in description, lines[i]
        assert not lines[i + 1].startswith(" " * 10), f"{verb}'s line wraps: {lines[i + 1]}"
    assert "see 'mm_arm" not in result.stdout
    assert "'mm_arm VERB --help' gives the options of each verb." in result.stdout


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["100"], "is not DEG:S"),
        (["100:x"], "is not DEG:S"),
        (["nan:2"], "finite"),
        (["100:2", "--ns", "9bad"], "not a ROS namespace"),
        (["100:2", "--timeout", "0"], "must be > 0"),
    ],
)
def test_goal_with_bad_arguments_exits_2_naming_them(args, says):
    res = mm_arm("goal", *args, timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert says in res.stderr, res.stderr


def test_goal_with_no_planner_says_so_and_exits_1(tmp_path):
    res = mm_arm("goal", "100:2", "--ns", f"nobody_{os.getpid()}", "--timeout", "2", timeout=60)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "mm_planner did not answer in 2 s" in res.stderr, res.stderr
