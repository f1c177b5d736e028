"""The soak's node processes: started in their own session with the repository on
PYTHONPATH (logs in OUT/<name>.log, SIGTERM if the soak dies), sampled for memory, stopped by
SIGINT by PID."""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import signal
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

REPO = Path(__file__).resolve().parent.parent
STOP_TIMEOUT = 30.0  # s wall for a node to exit after SIGINT (the recorder closes its bag)


def _die_with_parent() -> None:
    """Child side (before exec): SIGTERM if this soak process dies (no orphaned plant)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


@dataclass
class Child:
    name: str
    module: str
    proc: subprocess.Popen
    log_path: Path
    log: TextIO
    rss: list[tuple[float, float]] = field(default_factory=list)  # (s since start, MB)
    code: int | None = None

    def rss_mb(self) -> float | None:
        try:
            text = Path(f"/proc/{self.proc.pid}/status").read_text()
        except OSError:
            return None
        match = re.search(r"^VmRSS:\s+(\d+)\s+kB", text, re.MULTILINE)
        return int(match.group(1)) / 1024.0 if match else None


def ros_args(params: dict[str, Any]) -> list[str]:
    args = ["--ros-args"]
    for name, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        args += ["-p", f"{name}:={text}"]
    return args


def spawn(name: str, module: str, args: list[str], out: Path) -> Child:
    log_path = out / f"{name}.log"
    log = open(log_path, "w")  # noqa: SIM115 - lives with the process
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    proc = subprocess.Popen(
        [sys.executable, "-m", module, *args],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
        cwd=REPO,
        start_new_session=True,  # a Ctrl-C reaches this process only: it stops them in order
        preexec_fn=_die_with_parent,
    )
    return Child(name, module, proc, log_path, log)


def stop(children: list[Child], timeout: float = STOP_TIMEOUT) -> None:
    """SIGINT to each (by PID), then wait for all; a node that hangs is killed (code -9)."""
    for child in children:
        if child.proc.poll() is None:
            child.proc.send_signal(signal.SIGINT)
    for child in children:
        try:
            child.code = child.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            print(f"  {child.name} did not exit {timeout:g} s after SIGINT: killed")
            child.proc.kill()
            child.code = child.proc.wait()
        child.log.close()
