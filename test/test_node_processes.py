"""Every node runs as its own process and exits 0 within 2 s of SIGINT or SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("rclpy")

MODULES = [
    "mm_sim.plant_node",
    "mm_control.planner_node",
    "mm_control.tracking_node",
    "mm_control.balancing_node",
    "mm_msgs_py.recorder_node",
]


@pytest.mark.parametrize("module", MODULES)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_node_process_exits_cleanly_on_signal(module, sig, tmp_path):
    args = [sys.executable, "-m", module, "--ros-args", "-r", f"__ns:=/proc_{os.getpid()}"]
    if module.endswith("recorder_node"):
        args += ["-p", f"output:={tmp_path / 'bag'}"]
    proc = subprocess.Popen(
        args, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT
    )
    try:
        time.sleep(2.0)
        assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
        start = time.monotonic()
        proc.send_signal(sig)
        code = proc.wait(timeout=10.0)
        assert time.monotonic() - start < 2.0
        assert code == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
