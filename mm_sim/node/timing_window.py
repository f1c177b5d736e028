"""The real-time plant's timing over one diagnostics window, as plain numbers (ROS-free).

Per window (the ticks since the last ``plant/diagnostics`` message, 0.1 s of plant time):

    ticks                   timer callbacks that integrated at least one period
    integrated_periods      periods integrated (a late tick catches up several)
    published_samples       samples sent (one a tick: only the newest after a catch-up)
    fresh_<motor>_fraction  integrated periods k -> k+1 whose command in force (the newest
                            received by the period's wall time (k+1) T) arrived at most 1.5
                            periods before it: a late tick that catches up three periods
                            counts the first two stale when the commands did not come either
    <motor>_latency_p50/p99/max_periods
                            per command: its arrival - the publication of the last sample
                            sent before it, in periods. An answer to an older sample counts
                            from the newer one (the command has no stamp), so this is the
                            controller-plus-middleware response as the plant sees it; what
                            was missed is in the fresh fraction.

``integrated_periods`` - ``published_samples`` is the number of samples the controllers never
saw (skipped in a catch-up). The counts add up: ``ticks`` = ``published_samples`` of the window
(every tick publishes one), ``integrated_periods`` >= ``ticks``.
"""

from __future__ import annotations

import math
from typing import Any

MOTORS = ("micro", "macro")


def quantile(sorted_values: list[float], q: float) -> float:
    """The ``q`` quantile (0..1, linear between ranks) of ``sorted_values`` (NaN if empty)."""
    if not sorted_values:
        return math.nan
    pos = q * (len(sorted_values) - 1)
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    return sorted_values[lo] + (sorted_values[hi] - sorted_values[lo]) * (pos - lo)


class TimingWindow:
    """Counts of one window; ``take()`` gives them as diagnostic values and starts the next."""

    def __init__(self, period: float) -> None:
        self.period = period  # [s]
        self.last_sample_wall = math.nan  # monotonic time of the last sample sent
        self._reset()

    def _reset(self) -> None:
        self.ticks = 0
        self.integrated = 0
        self.published = 0
        self.fresh = [0, 0]
        self.latency: list[list[float]] = [[], []]  # [periods] per motor

    def sample_sent(self, wall: float) -> None:
        self.last_sample_wall = wall
        self.published += 1

    def command(self, motor: int, arrived: float) -> None:
        if not math.isnan(self.last_sample_wall):
            self.latency[motor].append((arrived - self.last_sample_wall) / self.period)

    def tick(self, integrated: int, fresh: tuple[int, int]) -> None:
        """A tick that integrated ``integrated`` periods, ``fresh`` of them (per motor) with
        a fresh command."""
        self.ticks += 1
        self.integrated += integrated
        for motor, n in enumerate(fresh):
            self.fresh[motor] += n

    def take(self) -> dict[str, Any]:
        """This window's values (``module docstring``) and a new window."""
        out: dict[str, Any] = {
            "window_ticks": self.ticks,
            "window_integrated_periods": self.integrated,
            "window_published_samples": self.published,
        }
        for motor, name in enumerate(MOTORS):
            out[f"window_fresh_{name}_fraction"] = (
                self.fresh[motor] / self.integrated if self.integrated else math.nan
            )
            values = sorted(self.latency[motor])
            out[f"window_{name}_commands"] = len(values)
            for label, q in (("p50", 0.5), ("p99", 0.99)):
                out[f"window_{name}_latency_{label}_periods"] = quantile(values, q)
            out[f"window_{name}_latency_max_periods"] = values[-1] if values else math.nan
        self._reset()
        return out
