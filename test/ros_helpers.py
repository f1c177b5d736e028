"""Helpers for tests that run real rclpy nodes on an executor in-process."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Callable
from typing import Any


def spin_until(executor: Any, predicate: Callable[[], bool], timeout: float) -> bool:
    """Spin ``executor`` until ``predicate()`` or ``timeout`` wall seconds; True if it held."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        executor.spin_once(timeout_sec=0.01)
    return predicate()


def stop_processes(procs: dict[str, Any], timeout: float = 10.0) -> dict[str, Any]:
    """SIGINT (by PID) to every process of ``procs`` still running, then wait for each.

    Returns the exit codes by name: those that had ended keep theirs; one that does not exit
    within ``timeout`` s is killed and reported as ``"hung on SIGINT, killed: <code>"``."""
    alive = {name: p for name, p in procs.items() if p.poll() is None}
    for proc in alive.values():
        proc.send_signal(signal.SIGINT)
    codes = {name: p.returncode for name, p in procs.items() if name not in alive}
    for name, proc in alive.items():
        try:
            codes[name] = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[name] = f"hung on SIGINT, killed: {proc.wait()}"
    return codes


# The exit codes of a graph whose tracking process was SIGKILLed and started again, once
# every process left is stopped with SIGINT.
EXIT_CODES_AFTER_A_RESTART = {
    "tracking": -signal.SIGKILL,
    "balancing": 0,
    "planner": 0,
    "plant": 0,
    "tracking (restarted)": 0,
}
