"""Cubic polynomial trajectories between via points (report appendix C), and replanning.

Each segment i, from knot (t_i, p_i, v_i) to knot (t_{i+1}, p_{i+1}, v_{i+1}), h = t_{i+1} - t_i,
is the cubic of eq. C-1 .. C-11 with tau = t - t_i:

    p(tau) = a0 + a1 tau + a2 tau^2 + a3 tau^3
    a0 = p_i,  a1 = v_i,  a2 = 3 (p_{i+1} - p_i)/h^2 - (2 v_i + v_{i+1})/h,
    a3 = -2 (p_{i+1} - p_i)/h^3 + (v_i + v_{i+1})/h^2

i.e. the cubic Hermite interpolant of its two end knots, so a plan is fully given by its knots
(t, pos, vel): a receiver that has the knots samples it exactly. Knot velocities: given ones
are kept; the start velocity is the current reference's (default rest); the last point's
default is rest; a via point without a velocity gets the one that makes the acceleration
continuous there (a clamped cubic spline: one linear equation per such via point,

    (2 v_{j-1} + 4 v_j - 6 D_{j-1}/h_{j-1}) / h_{j-1} = (6 D_j/h_j - 4 v_j - 2 v_{j+1}) / h_j,
    D_j = p_{j+1} - p_j).

Before the first knot and after the last the plan holds that knot's position at rest. A knot's
``acc`` is the acceleration of the segment that starts there (the last knot: the end of the
last segment). A new goal replans from the current reference (position and velocity), so the
reference does not jump. Goals outside the link range (30..150 deg by default), non-positive
or non-increasing times, and segments whose cubic leaves the range raise ``PlanningError``.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mm_msgs_py.validation import Validated, quantity


class PlanningError(ValueError):
    """A goal the planner rejects; the message says why."""


@dataclass(frozen=True)
class PlannerLimits(Validated):
    """What a plan must respect: the link range (report: 30..150 deg) and the link speed the
    micro motor can give (its rated 1026 rad/s through the 410:1 gear = 2.50 rad/s; faster
    plans saturate the amplifier and cannot be tracked)."""

    min_angle: float = quantity(math.radians(30.0), "rad", 0.0, math.pi, "lowest link angle")
    max_angle: float = quantity(math.radians(150.0), "rad", 0.0, math.pi, "highest link angle")
    max_duration: float = quantity(600.0, "s", 1e-3, 1e6, "longest accepted time_from_start")
    max_speed: float = quantity(1026.0 / 410.0, "rad/s", 1e-3, 100.0, "fastest link speed")

    def check_consistency(self) -> None:
        if not self.min_angle < self.max_angle:
            raise PlanningError(
                f"PlannerLimits: min_angle = {self.min_angle} rad must be below max_angle = "
                f"{self.max_angle} rad"
            )


@dataclass(frozen=True)
class ViaPoint:
    """A goal point: position [rad] reached time_from_start [s] after the plan's start."""

    position: float
    time_from_start: float
    velocity: float | None = None  # rad/s; None = rest at the last point, continuity at vias


@dataclass(frozen=True)
class Knot:
    t: float  # s, absolute (the plan's clock)
    pos: float  # rad
    vel: float  # rad/s
    acc: float  # rad/s^2 (see the module docstring for which side)


class Reference(NamedTuple):
    """A sample of the plan: phi_d, phi_d', phi_d'' (a NamedTuple: one is made every period)."""

    pos: float
    vel: float
    acc: float


def _segment(
    h: float, p0: float, v0: float, p1: float, v1: float
) -> tuple[float, float, float, float]:
    """Coefficients (a0, a1, a2, a3) of eq. C-8 .. C-11."""
    d = p1 - p0
    return p0, v0, 3.0 * d / h**2 - (2.0 * v0 + v1) / h, -2.0 * d / h**3 + (v0 + v1) / h**2


class CubicPlan:
    """Piecewise cubic reference through knots; ``sample(t)`` is exact and cheap."""

    def __init__(self, knots: Sequence[Knot]) -> None:
        if not knots:
            raise PlanningError("a plan needs at least one knot")
        times = [k.t for k in knots]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise PlanningError(f"knot times must increase strictly, got {times}")
        self.knots: tuple[Knot, ...] = tuple(knots)
        self._times = times
        self._coeffs = [
            _segment(k1.t - k0.t, k0.pos, k0.vel, k1.pos, k1.vel)
            for k0, k1 in itertools.pairwise(self.knots)
        ]
        self._last_t = math.nan  # the last sample asked for (NaN: none yet; NaN != any t)
        self._last_reference = Reference(knots[0].pos, 0.0, 0.0)

    @classmethod
    def from_points(
        cls, times: Sequence[float], positions: Sequence[float], velocities: Sequence[float]
    ) -> CubicPlan:
        """A plan from knot (t, pos, vel) triples, e.g. received in a message; acc is derived."""
        n = len(times)
        if not n == len(positions) == len(velocities):
            raise PlanningError("times, positions and velocities differ in length")
        provisional = CubicPlan(
            [Knot(t, p, v, 0.0) for t, p, v in zip(times, positions, velocities, strict=True)]
        )
        return provisional._with_accelerations()

    @classmethod
    def hold(cls, t: float, position: float) -> CubicPlan:
        """Stay at ``position`` (at rest) from t on."""
        return cls([Knot(t, position, 0.0, 0.0)])

    def _with_accelerations(self) -> CubicPlan:
        knots = []
        for i, k in enumerate(self.knots):
            if i < len(self._coeffs):
                acc = 2.0 * self._coeffs[i][2]
            elif self._coeffs:
                _, _, a2, a3 = self._coeffs[-1]
                acc = 2.0 * a2 + 6.0 * a3 * (k.t - self.knots[-2].t)
            else:
                acc = 0.0
            knots.append(Knot(k.t, k.pos, k.vel, acc))
        return CubicPlan(knots)

    @property
    def start_time(self) -> float:
        return self.knots[0].t

    @property
    def end_time(self) -> float:
        return self.knots[-1].t

    @property
    def final_position(self) -> float:
        return self.knots[-1].pos

    def sample(self, t: float) -> Reference:
        """phi_d, phi_d', phi_d'' at t; holds the first/last position at rest outside."""
        if t == self._last_t:  # (a controller and its law ask for the same sample)
            return self._last_reference
        self._last_reference = reference = self._sample(t)
        self._last_t = t
        return reference

    def _sample(self, t: float) -> Reference:
        k = self.knots
        if t < k[0].t or len(k) == 1:
            return Reference(k[0].pos if t < k[0].t else k[-1].pos, 0.0, 0.0)
        if t > k[-1].t:
            return Reference(k[-1].pos, 0.0, 0.0)
        i = min(bisect.bisect_right(self._times, t) - 1, len(self._coeffs) - 1)
        a0, a1, a2, a3 = self._coeffs[i]
        tau = t - k[i].t
        return Reference(
            a0 + tau * (a1 + tau * (a2 + tau * a3)),
            a1 + tau * (2.0 * a2 + 3.0 * tau * a3),
            2.0 * a2 + 6.0 * a3 * tau,
        )

    def peak_speed(self) -> tuple[float, float]:
        """(t, |phi_d'|) of the fastest point of the plan (segment ends and interior peaks)."""
        best = (self.knots[0].t, abs(self.knots[0].vel))
        for (_a0, a1, a2, a3), (k0, k1) in zip(
            self._coeffs, itertools.pairwise(self.knots), strict=True
        ):
            h = k1.t - k0.t
            candidates = [0.0, h]
            if a3:  # p''(tau) = 2 a2 + 6 a3 tau = 0: the extremum of the velocity
                tau = -a2 / (3.0 * a3)
                if 0.0 < tau < h:
                    candidates.append(tau)
            for tau in candidates:
                v = abs(a1 + tau * (2.0 * a2 + 3.0 * a3 * tau))
                if v > best[1]:
                    best = (k0.t + tau, v)
        return best

    def segment_extrema(self) -> list[tuple[float, float]]:
        """(t, pos) of every interior stationary point of every segment."""
        out = []
        for (a0, a1, a2, a3), (k0, k1) in zip(
            self._coeffs, itertools.pairwise(self.knots), strict=True
        ):
            h = k1.t - k0.t
            # p'(tau) = a1 + 2 a2 tau + 3 a3 tau^2 = 0
            roots = np.roots([3.0 * a3, 2.0 * a2, a1]) if (a3 or a2) else []
            for r in roots:
                if abs(r.imag) < 1e-12 and 0.0 < r.real < h:
                    tau = float(r.real)
                    out.append((k0.t + tau, a0 + tau * (a1 + tau * (a2 + tau * a3))))
        return out


def _via_velocities(
    times: list[float], positions: list[float], given: list[float | None]
) -> list[float]:
    """Knot velocities: given ones kept, free interior ones from acceleration continuity."""
    n = len(times)
    free = [j for j in range(n) if given[j] is None]
    vel = [0.0 if g is None else float(g) for g in given]
    if not free:
        return vel
    idx = {j: c for c, j in enumerate(free)}
    A = np.zeros((len(free), len(free)))
    b = np.zeros(len(free))
    for row, j in enumerate(free):  # only interior knots are free (ends are always set)
        h0, h1 = times[j] - times[j - 1], times[j + 1] - times[j]
        d0, d1 = positions[j] - positions[j - 1], positions[j + 1] - positions[j]
        # (2 v_{j-1} + 4 v_j)/h0 + (4 v_j + 2 v_{j+1})/h1 = 6 d0/h0^2 + 6 d1/h1^2
        coeff = {j - 1: 2.0 / h0, j: 4.0 / h0 + 4.0 / h1, j + 1: 2.0 / h1}
        b[row] = 6.0 * d0 / h0**2 + 6.0 * d1 / h1**2
        for col_knot, c in coeff.items():
            if col_knot in idx:
                A[row, idx[col_knot]] += c
            else:
                b[row] -= c * vel[col_knot]
    for j, v in zip(free, np.linalg.solve(A, b), strict=True):
        vel[j] = float(v)
    return vel


def plan_cubic(
    start_time: float,
    start_position: float,
    start_velocity: float,
    points: Sequence[ViaPoint],
    limits: PlannerLimits | None = None,
) -> CubicPlan:
    """Cubic segments from the start state through ``points``; raises PlanningError."""
    limits = limits or PlannerLimits()
    if not points:
        raise PlanningError("a goal needs at least one point")
    lo, hi = limits.min_angle, limits.max_angle
    previous = 0.0
    for i, pt in enumerate(points):
        if not (math.isfinite(pt.position) and math.isfinite(pt.time_from_start)):
            raise PlanningError(f"point {i}: position and time_from_start must be finite")
        if not lo <= pt.position <= hi:
            raise PlanningError(
                f"point {i}: target {math.degrees(pt.position):.2f} deg is outside the link "
                f"range {math.degrees(lo):.1f}..{math.degrees(hi):.1f} deg"
            )
        duration = pt.time_from_start - previous
        if duration <= 0.0:
            raise PlanningError(
                f"point {i}: duration {duration:.6g} s is not positive (time_from_start "
                f"{pt.time_from_start:.6g} s after {previous:.6g} s)"
            )
        if pt.time_from_start > limits.max_duration:
            raise PlanningError(
                f"point {i}: time_from_start {pt.time_from_start:.6g} s exceeds "
                f"{limits.max_duration:.6g} s"
            )
        if pt.velocity is not None and not math.isfinite(pt.velocity):
            raise PlanningError(f"point {i}: velocity must be finite")
        previous = pt.time_from_start
    times = [start_time] + [start_time + p.time_from_start for p in points]
    positions = [start_position] + [p.position for p in points]
    given: list[float | None] = [start_velocity] + [p.velocity for p in points]
    if given[-1] is None:
        given[-1] = 0.0
    velocities = _via_velocities(times, positions, given)
    plan = CubicPlan.from_points(times, positions, velocities)
    # a plan that starts outside the range (the arm recovering from a stop) may not go further
    lo, hi = min(lo, start_position), max(hi, start_position)
    for t, pos in plan.segment_extrema():
        if not lo - 1e-9 <= pos <= hi + 1e-9:
            raise PlanningError(
                f"the cubic through these points reaches {math.degrees(pos):.2f} deg at "
                f"t = {t - start_time:.3f} s, outside {math.degrees(lo):.1f}.."
                f"{math.degrees(hi):.1f} deg (lower the via velocities or lengthen the segment)"
            )
    t_peak, v_peak = plan.peak_speed()
    if v_peak > limits.max_speed * (1.0 + 1e-9):
        raise PlanningError(
            f"the plan reaches {v_peak:.3f} rad/s at t = {t_peak - start_time:.3f} s, faster than "
            f"the {limits.max_speed:.3f} rad/s the micro motor can give (its rated speed through "
            "the gear); lengthen the move"
        )
    return plan


def replan(
    plan: CubicPlan, t_now: float, points: Sequence[ViaPoint], limits: PlannerLimits | None = None
) -> CubicPlan:
    """A new plan from the present reference of ``plan`` (no jump in position or velocity)."""
    ref = plan.sample(t_now)
    return plan_cubic(t_now, ref.pos, ref.vel, points, limits)
