"""Helpers for tests that run real rclpy nodes on an executor in-process."""

from __future__ import annotations

import os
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


def print_stacks(proc: subprocess.Popen, settle: float = 1.0) -> None:
    """Ask a running node process for every thread's stack (SIGUSR1: faulthandler, which
    ``run_nodes`` registers; it writes to the process's stderr) and give it ``settle`` s."""
    if proc.poll() is None and hasattr(signal, "SIGUSR1"):
        proc.send_signal(signal.SIGUSR1)
        time.sleep(settle)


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
            print_stacks(proc)  # (into its log, for the failure report)
            proc.kill()
            codes[name] = f"hung on SIGINT, killed: {proc.wait()}"
    return codes


def killable_env() -> dict[str, str]:
    """The environment for a ROS process a test kills with SIGKILL (and for the one that
    replaces it): Fast DDS on UDP only.

    A Fast DDS process killed while it holds the lock of a peer's shared-memory port (a
    writer pushes into the reader's segment) can leave that lock taken, and the next writer to
    that port blocks on it (eProsima/Fast-DDS#1144, #6117). A precaution: once, under a CPU
    hog, a restarted controller hung in its teardown with the GIL held (cause not found; this
    is a candidate). Without shared memory the kill touches no other process's state; the
    rest of the graph talks to this process over loopback UDP."""
    return {**os.environ, "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


# The exit codes of a graph whose tracking process was SIGKILLed and started again, once
# every process left is stopped with SIGINT.
EXIT_CODES_AFTER_A_RESTART = {
    "tracking": -signal.SIGKILL,
    "balancing": 0,
    "planner": 0,
    "plant": 0,
    "tracking (restarted)": 0,
}
