"""What the real arm's drivers measure: encoder counts, back-EMF velocity, motor current.

    counts     = floor(q cpt / 2 pi)                      q = beta or theta, from mechanical zero
    v_emf      = (V_applied - R I) / k_b + n_v,           n_v ~ N(0, sigma_emf / k_b)
    velocity  <- velocity + (1 - e^{-T/tau}) (v_emf - velocity)    (tau = 0: no filter)
    current    = I + n_i,                                  n_i ~ N(0, sigma_i)

In the inductive model (V - R I)/k_b = q' + L I'/k_b: the amplifier sees the inductive voltage
too, as a real back-EMF circuit does. Noise comes from one seeded generator, drawn in a fixed
order, so the same seed gives the same stream.
"""

from __future__ import annotations

import math

import numpy as np

from mm_msgs_py.units import TWO_PI
from mm_sim.model.params import MotorParams, SensorParams

NOISE_BLOCK = 4096


class GaussianStream:
    """Standard normal numbers from one seeded generator, drawn in blocks (fast, reproducible)."""

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        self._block: list[float] = []
        self._next = 0

    def draw(self) -> float:
        if self._next >= len(self._block):
            self._block = self._rng.standard_normal(NOISE_BLOCK).tolist()
            self._next = 0
        value = self._block[self._next]
        self._next += 1
        return value


class MotorSensors:
    """Encoder, back-EMF velocity and current measurement of one motor."""

    def __init__(
        self,
        motor: MotorParams,
        sensors: SensorParams,
        counts_per_turn: int,
        period: float,
        rng: GaussianStream,
    ) -> None:
        self._cpt = counts_per_turn
        self._R = motor.resistance
        self._kb = motor.back_emf_constant
        self._sigma_v = sensors.back_emf_noise_std / motor.back_emf_constant
        self._sigma_i = sensors.current_noise_std
        tau = sensors.velocity_filter_time_constant
        self._alpha = 1.0 if tau == 0.0 else 1.0 - math.exp(-period / tau)
        self._noise = rng.draw
        self._velocity: float | None = None

    def counts(self, motor_angle: float) -> int:
        # the arithmetic of Transmission.counts, so plant and contract agree on count edges
        return math.floor(motor_angle * self._cpt / TWO_PI)

    def velocity(self, v_applied: float, current: float) -> float:
        """Filtered back-EMF velocity [rad/s] for this sample."""
        v = (v_applied - self._R * current) / self._kb
        if self._sigma_v > 0.0:
            v += self._sigma_v * self._noise()
        if self._velocity is None:  # the filter starts at the first measurement
            self._velocity = v
        else:
            self._velocity += self._alpha * (v - self._velocity)
        return self._velocity

    def measure(self, v_applied: float, current: float) -> tuple[float, float]:
        """(back-EMF velocity, measured current) of this sample, in that draw order."""
        return self.velocity(v_applied, current), self.current(current)

    def current(self, current: float) -> float:
        if self._sigma_i > 0.0:
            return current + self._sigma_i * self._noise()
        return current
