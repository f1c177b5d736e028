"""What the real arm's drivers measure: encoder counts, back-EMF velocity, motor current.

    counts     = floor(q cpt / 2 pi)                      q = beta or theta, from mechanical zero
    v_emf      = (V_applied - R I) / k_b + n_v,           n_v ~ N(0, sigma_emf / k_b)
    velocity  <- velocity + (1 - e^{-T/tau}) (v_emf - velocity)   (first-order filter, tau = 0: none)
    current    = I + n_i,                                  n_i ~ N(0, sigma_i)

In the inductive model (V - R I)/k_b = q' + L I'/k_b: the amplifier sees the inductive voltage
too, as a real back-EMF circuit does. Noise comes from one seeded generator, drawn in a fixed
order, so the same seed gives the same stream.
"""

from __future__ import annotations

import math
import random

from mm_sim.params import MotorParams, SensorParams


class MotorSensors:
    """Encoder, back-EMF velocity and current measurement of one motor."""

    def __init__(
        self,
        motor: MotorParams,
        sensors: SensorParams,
        counts_per_turn: int,
        period: float,
        rng: random.Random,
    ) -> None:
        self._scale = counts_per_turn / (2.0 * math.pi)
        self._R = motor.resistance
        self._kb = motor.back_emf_constant
        self._sigma_v = sensors.back_emf_noise_std / motor.back_emf_constant
        self._sigma_i = sensors.current_noise_std
        tau = sensors.velocity_filter_time_constant
        self._alpha = 1.0 if tau == 0.0 else 1.0 - math.exp(-period / tau)
        self._rng = rng
        self._velocity: float | None = None

    def counts(self, motor_angle: float) -> int:
        return math.floor(motor_angle * self._scale)

    def velocity(self, v_applied: float, current: float) -> float:
        """Filtered back-EMF velocity [rad/s] for this sample."""
        v = (v_applied - self._R * current) / self._kb
        if self._sigma_v > 0.0:
            v += self._rng.gauss(0.0, self._sigma_v)
        if self._velocity is None:  # the filter starts at the first measurement
            self._velocity = v
        else:
            self._velocity += self._alpha * (v - self._velocity)
        return self._velocity

    def current(self, current: float) -> float:
        if self._sigma_i > 0.0:
            return current + self._rng.gauss(0.0, self._sigma_i)
        return current
