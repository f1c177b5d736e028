"""Time-series measures shared by the in-memory run (``closed_loop``) and the bag analysis:
one convention, like the units, for every package that reports on a run.

Pure numpy, no ROS. Every function takes the sample times ``t`` [s] (increasing, normally one
control period apart) and arrays with one row per sample.

Conventions (the same as the emulated plant's rating monitor):

* a time window [t0, t1] includes the samples within half a period of its ends;
* "time over a limit" adds, for each sample k >= 1 whose |x| exceeds the limit, the period
  t_k - t_{k-1} that ended there (the plant books each period with its end-of-period state);
  with ``forward=True`` (a command, held over the period that starts at its sample) the period
  t_{k+1} - t_k that starts there;
* a "run" is a maximal set of consecutive samples over the limit; its length is the sum of
  those periods (so a single sample over the limit is one period long).
"""

from __future__ import annotations

import math

import numpy as np


def half_period(t: np.ndarray) -> float:
    """Half the first sampling interval (0 for fewer than two samples)."""
    return 0.5 * float(t[1] - t[0]) if len(t) > 1 else 0.0


def window(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Boolean mask of samples with t0 <= t <= t1 (with half a period of slack)."""
    h = half_period(t)
    return (t >= t0 - h) & (t <= t1 + h)


def index_at(t: np.ndarray, time: float) -> int:
    """Index of the sample nearest ``time``."""
    return int(np.argmin(np.abs(t - time)))


def settling_time(
    t: np.ndarray,
    signal: np.ndarray,
    target: float | np.ndarray,
    tol: float,
    t_from: float = 0.0,
    t_to: float | None = None,
) -> float:
    """Time after t_from from which |signal - target| <= tol up to t_to.

    0 if it is inside the band all along, ``inf`` if it is still outside at t_to (or the window
    is empty), else t(first sample after the last one outside) - t_from. ``target`` is a number
    or an array like ``signal`` (a moving target, e.g. the balance point of an estimate).
    """
    idx = np.nonzero(window(t, t_from, t[-1] if t_to is None else t_to))[0]
    if len(idx) == 0:
        return math.inf
    target_arr = np.broadcast_to(np.asarray(target, dtype=float), signal.shape)
    bad = idx[~(np.abs(signal[idx] - target_arr[idx]) <= tol)]  # NaN counts as outside
    if len(bad) == 0:
        return 0.0
    if bad[-1] == idx[-1]:
        return math.inf
    return float(t[bad[-1] + 1] - t_from)


def peak_abs(x: np.ndarray, mask: np.ndarray | None = None, axis: int = 0) -> np.ndarray:
    """max |x| along ``axis`` (over the samples in ``mask``)."""
    x = x if mask is None else x[mask]
    return np.max(np.abs(x), axis=axis)


def rms(x: np.ndarray, mask: np.ndarray | None = None, axis: int = 0) -> np.ndarray:
    """Root mean square along ``axis`` (sample mean: the samples are one period apart)."""
    x = x if mask is None else x[mask]
    return np.sqrt(np.mean(x**2, axis=axis))


def periods(t: np.ndarray, forward: bool = False) -> np.ndarray:
    """The period that ended at each sample: t_k - t_{k-1}, 0 for the first sample; with
    ``forward`` the one that starts there: t_{k+1} - t_k, 0 for the last."""
    dt = np.zeros(len(t))
    if forward:
        dt[:-1] = np.diff(t)
    else:
        dt[1:] = np.diff(t)
    return dt


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True in ``mask`` as (first, last + 1) index pairs."""
    m = np.asarray(mask, dtype=bool)
    if not m.any():
        return []
    edges = np.diff(np.concatenate(([0], m.view(np.int8), [0])))
    starts = np.nonzero(edges == 1)[0]
    ends = np.nonzero(edges == -1)[0]
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def time_over(t: np.ndarray, x: np.ndarray, limit: float, forward: bool = False) -> float:
    """Total time with |x| > limit [s] (see the module docstring)."""
    return float(np.sum(periods(t, forward)[np.abs(x) > limit]))


def longest_run_over(t: np.ndarray, x: np.ndarray, limit: float, forward: bool = False) -> float:
    """Longest uninterrupted time with |x| > limit [s]."""
    dt = periods(t, forward)
    best = 0.0
    for i0, i1 in runs(np.abs(x) > limit):
        best = max(best, float(np.sum(dt[i0:i1])))
    return best


def step_info(
    y: np.ndarray,
    t: np.ndarray,
    yfinal: float,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> dict[str, float]:
    """Step-response characteristics of a sampled response ``y(t)`` to the final value
    ``yfinal``: the definitions (and keys) of python-control's ``step_info`` for time-series
    data (the tests check it against python-control), without importing it (1-2 s of import).

    RiseTime: from the first sample at rise_limits[0] * yfinal to the first at [1]; SettlingTime:
    the first sample after the last one with |y / yfinal - 1| >= settling_threshold (NaN if the
    last sample is outside: not settled in the data); Overshoot / Undershoot in % of |yfinal|;
    Peak: max |y| and its time. A response that never reaches a rise limit gets a NaN rise
    time (python-control raises).
    """
    y = np.asarray(y, dtype=float)
    t = np.asarray(t, dtype=float)
    out = {
        k: math.nan
        for k in (
            "RiseTime",
            "SettlingTime",
            "SettlingMin",
            "SettlingMax",
            "Overshoot",
            "Undershoot",
        )
    }
    out.update(Peak=math.inf, PeakTime=math.inf, SteadyStateValue=math.nan)
    if not len(y) or not math.isfinite(yfinal):
        return out
    sgn = float(np.sign(yfinal))
    lo = np.nonzero(sgn * (y - rise_limits[0] * yfinal) >= 0)[0]
    hi = np.nonzero(sgn * (y - rise_limits[1] * yfinal) >= 0)[0]
    if len(lo) and len(hi):
        out["RiseTime"] = float(t[hi[0]] - t[lo[0]])
        out["SettlingMin"] = float(min(y[hi[0] :].min(), yfinal))
        out["SettlingMax"] = float(max(y[hi[0] :].max(), yfinal))
    outside = np.nonzero(np.abs(y / yfinal - 1) >= settling_threshold)[0]
    settled = 0 if outside.size == 0 else outside[-1] + 1
    if settled < len(t):
        out["SettlingTime"] = float(t[settled])
    dy = abs(float((sgn * y).max())) - abs(yfinal)
    out["Overshoot"] = abs(100.0 * dy / yfinal) if dy > 0 else 0.0
    y_us = y[(sgn * y).argmin()]
    out["Undershoot"] = float(-100.0 * y_us / yfinal) if sgn * y_us < 0 else 0.0
    peak = int(np.abs(y).argmax())
    out["Peak"] = float(abs(y[peak]))
    out["PeakTime"] = float(t[peak])
    out["SteadyStateValue"] = float(yfinal)
    return out
