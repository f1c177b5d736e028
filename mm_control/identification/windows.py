"""Shooting windows: a recording cut into short stretches, each replayed from its own start.

The balance point is unstable open loop (and the controllers are not part of the replay), so
one long open-loop simulation of a recording diverges from it whatever the parameters. The fit
therefore uses multiple shooting: each segment (``--segment T0:T1``, one payload each) is cut
into windows of ``window`` seconds; each window's initial motor angles and rates are free
variables of the fit, started from the encoder counts (a local quadratic fit of the counts
around the window's first sample) and refined with the physics. Inside a window the twin is
driven by the recorded commands alone.

    Segment(t0, t1, group)          a stretch of one recording, its payload group
    Window(run, k0, n, group, x0)   samples k0 .. k0 + n - 1 of ``run``; x0 = (beta, beta',
                                    theta, theta') from the counts at k0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mm_control.bags.measured import MeasuredRun
from mm_msgs_py.units import TWO_PI
from mm_msgs_py.validation import ParameterError

STATE_FIT_HALF_WIDTH = 12  # samples each side of a window start for its count-based state
LOCAL_NAMES = ("micro_angle", "micro_rate", "macro_angle", "macro_rate")


@dataclass(frozen=True)
class Segment:
    """Samples [k0, k1) of run ``run`` (an index into the runs); ``group``: its payload."""

    run: int
    k0: int
    k1: int
    group: int


@dataclass(frozen=True)
class Window:
    """One shooting window: samples k0 .. k0 + n - 1 of ``run`` with payload ``group``."""

    run: int
    k0: int
    n: int
    group: int
    x0: tuple[float, float, float, float]  # beta, beta', theta, theta' [rad, rad/s]


def parse_span(text: str) -> tuple[float, float]:
    """``T0:T1`` [s] -> (t0, t1); an empty end is open (``2:`` = from 2 s to the end)."""
    head, sep, tail = text.partition(":")
    try:
        t0 = float(head) if head.strip() else 0.0
        t1 = float(tail) if tail.strip() else math.inf
    except ValueError:
        raise ParameterError(f"segment {text!r}: give T0:T1 in seconds (e.g. 1.5:6.0)") from None
    if not sep or not t1 > t0 or t0 < 0:
        raise ParameterError(f"segment {text!r}: give T0:T1 with 0 <= T0 < T1 (seconds)")
    return t0, t1


def segments_of(
    runs: list[MeasuredRun], spans: list[tuple[float, float]] | None, skip: float = 0.0
) -> list[Segment]:
    """One segment per span of every run (each its own payload group), or one per run."""
    out = []
    for r, run in enumerate(runs):
        for t0, t1 in spans or [(skip, math.inf)]:
            k0 = int(np.searchsorted(run.t, t0 - 1e-9))
            k1 = int(np.searchsorted(run.t, t1 + 1e-9)) if math.isfinite(t1) else len(run)
            if k1 - k0 < 10:
                raise ParameterError(
                    f"segment {t0:g}:{t1:g} s of {run.source} holds {k1 - k0} samples (the bag "
                    f"spans 0..{run.duration:.3f} s)"
                )
            out.append(Segment(r, k0, k1, len(out)))
    return out


def count_state(counts: np.ndarray, k: int, cpt: int, period: float) -> tuple[float, float]:
    """(angle [rad], rate [rad/s]) at sample k from a quadratic fit of the counts around it
    (the centre of each count's interval: the encoder floors the angle)."""
    lo, hi = max(0, k - STATE_FIT_HALF_WIDTH), min(len(counts), k + STATE_FIT_HALF_WIDTH + 1)
    tau = (np.arange(lo, hi) - k) * period
    angle = (counts[lo:hi] + 0.5) * TWO_PI / cpt
    coef = np.polyfit(tau, angle, 2) if hi - lo > 3 else np.array([0.0, 0.0, angle[0]])
    return float(coef[2]), float(coef[1])


def windows_of(
    runs: list[MeasuredRun], segments: list[Segment], window: float, cpt: int
) -> list[Window]:
    """The shooting windows of ``segments``, ``window`` seconds each (the last of a segment
    takes up the rest if that is short)."""
    out = []
    for seg in segments:
        run = runs[seg.run]
        n = max(10, round(window / run.period))
        # (the first window starts where the count fit around it is symmetric)
        first = min(seg.k0 + STATE_FIT_HALF_WIDTH, seg.k1 - 10)
        starts = list(range(first, seg.k1 - 1, n))
        if len(starts) > 1 and seg.k1 - starts[-1] < n // 2:
            starts.pop()  # a short tail joins the window before
        for i, k0 in enumerate(starts):
            k_end = starts[i + 1] if i + 1 < len(starts) else seg.k1
            b, b_rate = count_state(run.counts[:, 0], k0, cpt, run.period)
            th, th_rate = count_state(run.counts[:, 1], k0, cpt, run.period)
            out.append(Window(seg.run, k0, k_end - k0, seg.group, (b, b_rate, th, th_rate)))
    return out


__all__ = [
    "LOCAL_NAMES",
    "Segment",
    "Window",
    "count_state",
    "parse_span",
    "segments_of",
    "windows_of",
]
