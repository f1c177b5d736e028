"""A process asked to stop ends in bounded time with its exit code, even when a C call that
holds the GIL never returns (as rclpy's calls into the middleware hold it): the stacks are
printed first. The stuck call here is a regular expression that backtracks for ever (``re``
holds the GIL as rclpy does)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from mm_msgs_py.process_exit import TEARDOWN_DEADLINE

ROOT = Path(__file__).resolve().parents[1]
STUCK_HOLDING_THE_GIL = 're.match(r"(a+)+$", "a" * 60 + "b")'  # 2**60 steps, GIL held


def _python(script: str, timeout: float = 30.0) -> tuple[subprocess.CompletedProcess, float]:
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return done, time.monotonic() - start


@pytest.mark.parametrize("code", [0, 3])
def test_an_exit_deadline_ends_a_process_stuck_holding_the_gil_with_its_code(code):
    done, took = _python(
        f"""
        import re
        from mm_msgs_py.process_exit import ExitDeadline
        ExitDeadline(1.0, {code})
        {STUCK_HOLDING_THE_GIL}
        print("the stuck call returned")
        """
    )
    assert done.returncode == code, done.stderr
    assert 0.9 < took < 10.0  # (the interpreter's start and end included)
    assert "returned" not in done.stdout
    assert "Timeout (0:00:00" in done.stderr, done.stderr  # faulthandler's, 0.5 s ahead
    assert 'File "<string>", line 5' in done.stderr, done.stderr  # where it was stuck


def test_a_cancelled_exit_deadline_leaves_the_process_to_end_its_own_way():
    done, took = _python(
        """
        import sys, time
        from mm_msgs_py.process_exit import ExitDeadline
        deadline = ExitDeadline(0.3, 0)
        deadline.cancel()
        time.sleep(1.0)
        sys.exit(5)
        """
    )
    assert done.returncode == 5, done.stderr
    assert took >= 1.0
    assert "Timeout" not in done.stderr, done.stderr


def test_a_node_whose_teardown_is_stuck_holding_the_gil_still_exits_0_on_sigint(tmp_path):
    """A real rclpy node run by ``run_node``, stopped with SIGINT, whose ``destroy_node``
    never returns (as the plant's ``rcl_node_fini`` once did in CI): what it published is
    reported, the stacks show where it was stuck, and it exits 0, TEARDOWN_DEADLINE s in."""
    pytest.importorskip("rclpy")
    script = f"""
        import re
        from rclpy.node import Node
        from mm_msgs_py.node_runtime import run_node

        class StuckInTeardown(Node):
            def __init__(self):
                super().__init__("stuck_in_teardown")
                self.get_logger().info("up")

            def published_counts(self):
                return {{"/chatter": 7}}

            def destroy_node(self):
                {STUCK_HOLDING_THE_GIL}

        raise SystemExit(run_node(StuckInTeardown, ["node", "--ros-args", "-r",
                                                    "__ns:=/stuck_{os.getpid()}"]))
        """
    log = tmp_path / "node.log"
    with log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-c", textwrap.dedent(script)],
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        deadline = time.monotonic() + 20.0
        while "up" not in log.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.1)
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=TEARDOWN_DEADLINE + 10.0)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = log.read_text()
    assert code == 0, text
    assert TEARDOWN_DEADLINE - 0.5 < took < TEARDOWN_DEADLINE + 3.0, text
    assert '[mm_arm] published {"/chatter": 7}' in text, text
    assert "Timeout (0:00:03" in text and "in destroy_node" in text, text
