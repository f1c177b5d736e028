"""Every node runs as its own process and exits 0 within 2 s of SIGINT or SIGTERM, leaving no
thread (the process is gone) and none of the Fast DDS shared-memory files it used."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from mm_msgs_py.shm_cleanup import in_use_by_others, mapped_segments

pytest.importorskip("rclpy")

MODULES = [
    "mm_sim.node.plant_node",
    "mm_control.nodes.planner_node",
    "mm_control.nodes.tracking_node",
    "mm_control.nodes.balancing_node",
    "mm_control.bags.recorder_node",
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
        deadline = time.monotonic() + 20.0  # up: its DDS participant maps its segments
        while not mapped_segments(proc.pid) and time.monotonic() < deadline:
            assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
            time.sleep(0.1)
        time.sleep(1.0)
        assert proc.poll() is None, proc.stdout.read().decode() if proc.stdout else ""
        used = mapped_segments(proc.pid)  # (empty if Fast DDS fell back to UDP)
        start = time.monotonic()
        proc.send_signal(sig)
        code = proc.wait(timeout=10.0)
        assert time.monotonic() - start < 2.0
        assert code == 0
        assert not os.path.exists(f"/proc/{proc.pid}")  # no thread of it is left
        # what is left of its segments is in use by another live process (a port segment
        # other participants on this machine share), never an orphan
        left = {p for p in used if p.exists()}
        assert sorted(left - in_use_by_others(left)) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
