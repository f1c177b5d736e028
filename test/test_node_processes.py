"""Every node runs as its own process and exits 0 within 2 s of SIGINT or SIGTERM, leaving no
thread (the process is gone) and none of the Fast DDS shared-memory files it used."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from ros_helpers import stop_processes

from mm_msgs_py.shm_cleanup import in_use_by_others, mapped_segments

pytest.importorskip("rclpy")

MODULES = [
    "mm_sim.node.plant_node",
    "mm_control.nodes.planner_node",
    "mm_control.nodes.tracking_node",
    "mm_control.nodes.balancing_node",
    "mm_control.bags.recorder_node",
    "mm_sim.node.viz_node",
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


@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="no SIGUSR1 here")
def test_sigusr1_prints_every_threads_stack_and_the_node_runs_on(tmp_path):
    """``kill -USR1 PID`` on a node that seems stuck shows where each thread is, and stops
    nothing: the node still exits 0 on SIGINT afterwards."""
    args = [sys.executable, "-m", "mm_control.nodes.tracking_node"]
    args += ["--ros-args", "-r", f"__ns:=/usr1_{os.getpid()}"]
    log = tmp_path / "tracking.log"
    with log.open("w") as out:
        proc = subprocess.Popen(args, env=dict(os.environ), stdout=out, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 20.0
        while " up: " not in log.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.1)
        proc.send_signal(signal.SIGUSR1)
        while "Current thread" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.5)
        assert proc.poll() is None, log.read_text()  # it runs on
    finally:
        codes = stop_processes({"tracking": proc})  # (SIGINT; killed if it hangs)
    assert codes == {"tracking": 0}, log.read_text()
    text = log.read_text()
    assert "Current thread" in text and "in run_nodes" in text, text  # the main thread's
    assert "in _watch" in text, text  # and the others' (ShutdownGuard's thread)


def test_a_real_time_plant_stopped_by_sigint_prints_no_traceback(tmp_path):
    """A lone real-time plant publishes from a 1 kHz timer: SIGINT must end the spin between
    two ticks, not shut the context down under one (rclpy's own handler did: "FATAL ...
    Failed to publish: publisher's context is invalid" and a traceback, 1-2 stops in 10)."""
    args = [sys.executable, "-m", "mm_sim.node.plant_node", "--ros-args"]
    args += ["-r", f"__ns:=/rt_stop_{os.getpid()}", "-p", "mode:=realtime"]
    for run in range(5):
        log = tmp_path / f"plant_{run}.log"
        with log.open("w") as out:
            proc = subprocess.Popen(args, env=dict(os.environ), stdout=out, stderr=out)
        try:
            deadline = time.monotonic() + 20.0
            while "starting realtime" not in log.read_text():
                assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
                time.sleep(0.05)
            time.sleep(0.5 + 0.1 * run)  # (ticking: the stop lands at various phases)
            proc.send_signal(signal.SIGINT)
            code = proc.wait(timeout=10.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        text = log.read_text()
        assert code == 0, text
        for word in ("Traceback", "FATAL", "context is invalid", "Error occurred"):
            assert word not in text, f"stop {run}: {word!r} in the output\n{text}"
        assert '[mm_arm] published {"' in text, text  # it reached the normal end
