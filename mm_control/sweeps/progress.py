"""The sweep's progress line on stderr: cases done of the total, rate, ETA, failures.

    [##########..........] 412/1000 cases  8.3 cases/s  ETA 1m11s  passed 377  failed 2

Rewritten in place (``\\r``) at most every ``EVERY`` s, so a fast sweep does not spend its time
printing; the last state stays on its own line. (tqdm would do the same; it is not one of
the package's dependencies, and this line is all a sweep needs.)
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

EVERY = 0.25  # s between redraws
WIDTH = 20


def duration(seconds: float) -> str:
    """1h02m, 3m05s, 42s."""
    s = round(seconds)
    if s >= 3600:
        return f"{s // 3600}h{s % 3600 // 60:02d}m"
    if s >= 60:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s}s"


class Progress:
    def __init__(self, total: int, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.total, self.enabled = total, enabled
        self.stream = stream or sys.stderr
        self.done = self.passed = self.failed = 0
        self._start = time.perf_counter()
        self._drawn = 0.0

    def update(self, status: str, passed: bool) -> None:
        self.done += 1
        self.passed += passed
        self.failed += status != "ok"
        now = time.perf_counter()
        if now - self._drawn >= EVERY or self.done == self.total:
            self._drawn = now
            self._draw(now)

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self._start

    def line(self, now: float | None = None) -> str:
        elapsed = (now or time.perf_counter()) - self._start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = duration(left / rate) if rate > 0 else "?"
        filled = WIDTH * self.done // self.total if self.total else WIDTH
        return (
            f"[{'#' * filled}{'.' * (WIDTH - filled)}] {self.done}/{self.total} cases  "
            f"{rate:.2f} cases/s  ETA {eta}  passed {self.passed}  failed {self.failed}"
        )

    def _draw(self, now: float) -> None:
        if self.enabled:
            self.stream.write("\r" + self.line(now))
            self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\r" + self.line() + f"  ({duration(self.elapsed)})\n")
            self.stream.flush()


__all__ = ["Progress", "duration"]
