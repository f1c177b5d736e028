"""Static balance and the open-loop behaviour of the report's figure 2-3.

With the micro motor at 0 V and the nut held (a test-side holding voltage on the macro motor
stands in for a clamped nut): at a = a* = m g l / (k r) the link stays at any angle; with the
nut beyond a* the link falls to the lower stop (toward 0 deg), short of a* it swings up to the
upper stop (toward 180 deg).
"""

from __future__ import annotations

import itertools
import math

import pytest
from plant_helpers import ELECTRICAL_MODELS, nut_holding_voltage, quiet_params

from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

MASSES = (0.35, 2.0)


def _run_held(
    params: PlantParams, mass: float, phi0_deg: float, nut: float, duration: float
) -> tuple[list[float], list[float]]:
    """Micro at 0 V, nut held at ``nut``: (link angle [deg], nut position [m]) per sample."""
    plant = JointPlant(
        params,
        InitialConditions(link_angle=math.radians(phi0_deg), nut_position=nut, payload_mass=mass),
    )
    phis, nuts = [], []
    for _ in range(round(duration / params.control_period)):
        plant.step(0.0, nut_holding_voltage(params, plant.ground_truth, nut))
        gt = plant.ground_truth
        phis.append(math.degrees(gt.link_angle))
        nuts.append(gt.nut_position)
    return phis, nuts


def _overdamped_angle(params: PlantParams, phi0_deg: float, offset: float, t: float) -> float:
    """phi(t) [deg] of the inertia-free link with the micro motor shorted (0 V):

    D phi' = -k r (a - a*) sin(phi),  D = k_g^2 (k_i k_b / R_m + B_m)
    =>  tan(phi/2) = tan(phi0/2) exp(-k r (a - a*) t / D).
    """
    mi, lk, kg = params.micro, params.link, params.transmission.micro_gear_ratio
    damping = kg**2 * (
        mi.torque_constant * mi.back_emf_constant / mi.resistance + mi.viscous_damping
    )
    rate = lk.spring_stiffness * lk.spring_radius * offset / damping
    half = math.atan(math.tan(math.radians(phi0_deg) / 2) * math.exp(-rate * t))
    return math.degrees(2 * half)


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
@pytest.mark.parametrize("mass", MASSES)
@pytest.mark.parametrize("phi0_deg", [30.0, 60.0, 90.0, 120.0, 150.0])
def test_link_at_balance_point_holds_any_angle_with_zero_micro_voltage(
    model: str, mass: float, phi0_deg: float
) -> None:
    params = quiet_params(model)
    a_star = params.link.balance_point(mass)
    phis, nuts = _run_held(params, mass, phi0_deg, a_star, duration=2.0)
    # the fixture really holds the nut (to well under the 10 um that would tilt the balance)
    assert max(abs(a - a_star) for a in nuts) < 1e-5
    assert max(abs(p - phi0_deg) for p in phis) < 0.01


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_one_millimetre_off_balance_is_visible_within_two_seconds(model: str) -> None:
    """The 0.01 deg criterion above is sharp enough to see a 1 mm balance error."""
    params = quiet_params(model)
    a_off = params.link.balance_point(2.0) + 1e-3
    phis, _ = _run_held(params, 2.0, 90.0, a_off, duration=2.0)
    assert 90.0 - phis[-1] > 0.5  # falls toward 0 deg, about 1 deg in 2 s


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
@pytest.mark.parametrize("mass", MASSES)
def test_nut_beyond_balance_point_link_falls_to_the_lower_stop(model: str, mass: float) -> None:
    params = quiet_params(model)
    offset = 0.02
    nut = params.link.balance_point(mass) + offset
    phis, nuts = _run_held(params, mass, 90.0, nut, duration=16.0)
    stop = math.degrees(params.stops.link_min)
    assert max(abs(a - nut) for a in nuts) < 1e-5
    # falls without turning back until it reaches the stop
    reached = next(k for k, p in enumerate(phis) if p < stop + 1.0)
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(phis[: reached + 1]))
    # at the rate of the over-damped (inertia-free) link at t = 5 s ...
    assert phis[4999] == pytest.approx(_overdamped_angle(params, 90.0, offset, 5.0), abs=1.0)
    # ... and ends resting on the 10 deg stop
    assert abs(phis[-1] - stop) < 1.0
    assert max(abs(p - phis[-1]) for p in phis[-1000:]) < 1e-3


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
@pytest.mark.parametrize("mass", MASSES)
def test_nut_short_of_balance_point_link_rises_to_the_upper_stop(model: str, mass: float) -> None:
    params = quiet_params(model)
    offset = -0.02
    nut = params.link.balance_point(mass) + offset
    phis, nuts = _run_held(params, mass, 90.0, nut, duration=16.0)
    stop = math.degrees(params.stops.link_max)
    assert max(abs(a - nut) for a in nuts) < 1e-5
    reached = next(k for k, p in enumerate(phis) if p > stop - 1.0)
    assert all(b >= a - 1e-9 for a, b in itertools.pairwise(phis[: reached + 1]))
    assert phis[4999] == pytest.approx(_overdamped_angle(params, 90.0, offset, 5.0), abs=1.0)
    assert abs(phis[-1] - stop) < 1.0
    assert max(abs(p - phis[-1]) for p in phis[-1000:]) < 1e-3
