"""Helpers for the model tests: noise-free plant parameters and a test-side nut holder."""

from __future__ import annotations

import math
import random

from mm_msgs_py.messages import GroundTruth
from mm_sim.model.params import PlantParams, SensorParams

QUIET_SENSORS = SensorParams(back_emf_noise_std=0.0, current_noise_std=0.0)
ELECTRICAL_MODELS = ("inductive", "quasi_static")


def quiet_params(electrical_model: str, **kwargs: object) -> PlantParams:
    """Default plant parameters with the sensor noise off."""
    return PlantParams(electrical_model=electrical_model, sensors=QUIET_SENSORS, **kwargs)


def nut_holding_voltage(
    params: PlantParams, gt: GroundTruth, nut_position: float, kp: float = 2.0, kd: float = 0.02
) -> float:
    """Macro voltage [V] that holds the nut at ``nut_position`` (a test fixture, not a controller).

    Feed-forward of the current that balances the spring's pull on the nut,
    k_I I = (n / k_G) k (a - r cos phi), plus the back-EMF, plus a PD on the macro motor angle.
    Reads ground truth: it stands in for a mechanically clamped nut.
    """
    tr, lk, ma = params.transmission, params.link, params.macro
    n_over_kg = tr.screw_lead / tr.macro_gear_ratio
    spring = lk.spring_stiffness * (gt.nut_position - lk.spring_radius * math.cos(gt.link_angle))
    holding_current = n_over_kg * spring / ma.torque_constant
    theta_error = gt.macro_angle - tr.macro_motor_angle(nut_position)
    return (
        ma.resistance * holding_current
        + ma.back_emf_constant * gt.macro_rate
        - kp * theta_error
        - kd * gt.macro_rate
    )


def dithered_voltages(
    seed: int,
    periods: int = 2000,
    hold: int = 100,
    micro_max: float = 10.0,
    macro_max: float = 4.0,
) -> list[tuple[float, float]]:
    """Seeded piecewise-constant (micro, macro) voltages, one pair per period.

    Slow random levels, new every ``hold`` periods, plus a per-period dither; within
    +-micro_max and +-macro_max.
    """
    rng = random.Random(seed)
    out = []
    for k in range(periods):
        if k % hold == 0:
            level = (rng.uniform(-0.8, 0.8) * micro_max, rng.uniform(-0.75, 0.75) * macro_max)
        dither = (rng.uniform(-0.2, 0.2) * micro_max, rng.uniform(-0.25, 0.25) * macro_max)
        out.append((level[0] + dither[0], level[1] + dither[1]))
    return out
