"""The cubic planner (appendix C): boundary conditions, continuity, replanning, rejections."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_control.laws.planner import (
    CubicPlan,
    PlannerLimits,
    PlanningError,
    ViaPoint,
    plan_cubic,
    replan,
)

DEG = math.pi / 180.0
EPS = 1e-9  # s, for one-sided limits at knots


def test_rest_to_rest_segment_matches_appendix_c_coefficients() -> None:
    p0, pf, tf = 60 * DEG, 90 * DEG, 3.0
    plan = plan_cubic(2.0, p0, 0.0, [ViaPoint(pf, tf)])
    a2 = 3.0 / tf**2 * (pf - p0)  # eq. C-10 with zero boundary velocities
    a3 = -2.0 / tf**3 * (pf - p0)  # eq. C-11
    for tau in np.linspace(0.0, tf, 31):
        ref = plan.sample(2.0 + tau)
        assert ref.pos == pytest.approx(p0 + a2 * tau**2 + a3 * tau**3, abs=1e-13)
        assert ref.vel == pytest.approx(2 * a2 * tau + 3 * a3 * tau**2, abs=1e-13)
        assert ref.acc == pytest.approx(2 * a2 + 6 * a3 * tau, abs=1e-12)
    start, end = plan.sample(2.0), plan.sample(2.0 + tf)
    assert (start.pos, start.vel) == pytest.approx((p0, 0.0), abs=1e-15)
    assert (end.pos, end.vel) == pytest.approx((pf, 0.0), abs=1e-14)


def test_given_boundary_velocities_are_met() -> None:
    plan = plan_cubic(0.0, 80 * DEG, 0.2, [ViaPoint(100 * DEG, 2.0, velocity=-0.1)])
    assert plan.sample(0.0).vel == pytest.approx(0.2, abs=1e-14)
    assert plan.sample(2.0).vel == pytest.approx(-0.1, abs=1e-14)
    assert plan.sample(2.0).pos == pytest.approx(100 * DEG, abs=1e-14)


def test_holds_the_last_point_at_rest_after_the_end_and_the_first_before_the_start() -> None:
    plan = plan_cubic(1.0, 60 * DEG, 0.0, [ViaPoint(90 * DEG, 1.5)])
    for t in (2.5 + 1e-6, 3.0, 100.0):
        ref = plan.sample(t)
        assert (ref.pos, ref.vel, ref.acc) == (90 * DEG, 0.0, 0.0)
    ref = plan.sample(0.5)
    assert (ref.pos, ref.vel, ref.acc) == (60 * DEG, 0.0, 0.0)


def test_via_points_without_velocity_are_continuous_in_position_velocity_and_acceleration() -> (
    None
):
    points = [ViaPoint(80 * DEG, 1.0), ViaPoint(120 * DEG, 2.5), ViaPoint(100 * DEG, 3.0)]
    plan = plan_cubic(0.0, 60 * DEG, 0.0, points)
    for t_via in (1.0, 2.5):
        left, right = plan.sample(t_via - EPS), plan.sample(t_via + EPS)
        assert left.pos == pytest.approx(right.pos, abs=1e-8)
        assert left.vel == pytest.approx(right.vel, abs=1e-7)
        assert left.acc == pytest.approx(right.acc, abs=1e-6)
    assert plan.sample(1.0).pos == pytest.approx(80 * DEG, abs=1e-14)
    assert plan.sample(2.5).pos == pytest.approx(120 * DEG, abs=1e-14)
    assert plan.sample(3.0).vel == pytest.approx(0.0, abs=1e-14)


def test_a_given_via_velocity_is_kept() -> None:
    points = [ViaPoint(80 * DEG, 1.0, velocity=0.0), ViaPoint(100 * DEG, 2.0)]
    plan = plan_cubic(0.0, 60 * DEG, 0.0, points)
    assert plan.sample(1.0).vel == pytest.approx(0.0, abs=1e-14)
    # with the velocity pinned, the acceleration at the via is in general discontinuous
    assert abs(plan.sample(1.0 - EPS).acc - plan.sample(1.0 + EPS).acc) > 0.1


def test_knots_reconstruct_the_plan_exactly() -> None:
    """What the tracking node does with the published knots (t, pos, vel)."""
    points = [ViaPoint(80 * DEG, 1.0), ViaPoint(140 * DEG, 2.2), ViaPoint(50 * DEG, 4.0)]
    plan = plan_cubic(0.3, 60 * DEG, 0.0, points)
    rebuilt = CubicPlan.from_points(
        [k.t for k in plan.knots], [k.pos for k in plan.knots], [k.vel for k in plan.knots]
    )
    for t in np.linspace(0.0, 5.0, 501):
        a, b = plan.sample(t), rebuilt.sample(t)
        assert (a.pos, a.vel, a.acc) == (b.pos, b.vel, b.acc)
    for k in plan.knots[:-1]:  # a knot's acc is that of the segment it starts
        assert k.acc == pytest.approx(plan.sample(k.t).acc, abs=1e-12)
    assert plan.knots[-1].acc == pytest.approx(plan.sample(plan.end_time).acc, abs=1e-12)


def test_replanning_mid_motion_starts_from_the_current_reference_without_a_jump() -> None:
    first = plan_cubic(0.0, 60 * DEG, 0.0, [ViaPoint(120 * DEG, 2.0)])
    t_now = 0.8  # mid-motion: the reference is moving fast
    assert abs(first.sample(t_now).vel) > 0.3
    second = replan(first, t_now, [ViaPoint(70 * DEG, 1.5)])
    before, after = first.sample(t_now), second.sample(t_now)
    assert after.pos == pytest.approx(before.pos, abs=1e-14)
    assert after.vel == pytest.approx(before.vel, abs=1e-14)
    # just after the switch both plans still agree to first order
    assert second.sample(t_now + 1e-3).pos == pytest.approx(
        first.sample(t_now + 1e-3).pos, abs=1e-5
    )
    end = second.sample(t_now + 1.5)
    assert (end.pos, end.vel) == pytest.approx((70 * DEG, 0.0), abs=1e-14)


@pytest.mark.parametrize(
    ("points", "reason"),
    [
        ([ViaPoint(29.9 * DEG, 1.0)], "outside the link range"),
        ([ViaPoint(150.1 * DEG, 1.0)], "outside the link range"),
        ([ViaPoint(90 * DEG, 1.0), ViaPoint(10 * DEG, 2.0)], "outside the link range"),
        ([ViaPoint(90 * DEG, 0.0)], "not positive"),
        ([ViaPoint(90 * DEG, -1.0)], "not positive"),
        ([ViaPoint(80 * DEG, 1.0), ViaPoint(90 * DEG, 1.0)], "not positive"),
        ([ViaPoint(80 * DEG, 2.0), ViaPoint(90 * DEG, 1.5)], "not positive"),
        ([ViaPoint(math.nan, 1.0)], "finite"),
        ([], "at least one point"),
        # reaches 150 deg fine, but a large end velocity makes the cubic overshoot the range
        ([ViaPoint(148 * DEG, 1.0, velocity=-3.0)], "outside 30.0..150.0 deg"),
    ],
)
def test_invalid_goals_are_rejected_with_a_reason(points: list[ViaPoint], reason: str) -> None:
    with pytest.raises(PlanningError, match=reason):
        plan_cubic(0.0, 90 * DEG, 0.0, points)


def test_limits_are_configurable() -> None:
    narrow = PlannerLimits(min_angle=45 * DEG, max_angle=135 * DEG)
    with pytest.raises(PlanningError, match="outside the link range"):
        plan_cubic(0.0, 90 * DEG, 0.0, [ViaPoint(40 * DEG, 1.0)], narrow)
    plan_cubic(0.0, 90 * DEG, 0.0, [ViaPoint(40 * DEG, 1.0)])  # fine with the default range
    with pytest.raises(PlanningError):
        PlannerLimits(min_angle=100 * DEG, max_angle=90 * DEG)


def test_peak_speed_of_a_rest_to_rest_cubic_is_one_and_a_half_times_the_mean():
    import math

    from mm_control.laws.planner import PlannerLimits, PlanningError, ViaPoint, plan_cubic

    plan = plan_cubic(0.0, math.radians(40.0), 0.0, [ViaPoint(math.radians(140.0), 1.5)])
    t, v = plan.peak_speed()
    assert t == pytest.approx(0.75, abs=1e-12)
    assert v == pytest.approx(1.5 * math.radians(100.0) / 1.5, rel=1e-12)
    with pytest.raises(PlanningError, match="faster than"):
        plan_cubic(
            0.0,
            math.radians(40.0),
            0.0,
            [ViaPoint(math.radians(140.0), 1.0)],
            PlannerLimits(max_speed=2.0),
        )
