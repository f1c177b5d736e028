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

import itertools
import math
from collections.abc import Iterator
from functools import partial

import numpy as np

from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import TWO_PI
from mm_sim.model.params import PlantParams

NOISE_BLOCK = 4096

# A MotorFeedback from its 7 fields in order: tuple.__new__ skips the NamedTuple's
# keyword-parsing constructor (it costs as much as the rest of a sample; the same object).
_new_feedback = partial(tuple.__new__, MotorFeedback)


class GaussianStream:
    """Standard normal numbers from one seeded generator, drawn in blocks (fast, reproducible)."""

    def __init__(self, seed: int) -> None:
        self._rng = np.random.default_rng(seed)
        # ``draw`` is the iterator's C-level __next__: no Python frame per number; ``draw4``
        # the next four numbers of the same stream as a tuple, in one call
        numbers = itertools.chain.from_iterable(self._blocks())
        self.draw = numbers.__next__
        self.draw4 = zip(numbers, numbers, numbers, numbers, strict=False).__next__

    def _blocks(self) -> Iterator[list[float]]:
        while True:
            yield self._rng.standard_normal(NOISE_BLOCK).tolist()


class JointSensors:
    """Encoders, back-EMF velocities and current measurements of both motors, one sample per
    period. The noise is drawn in the order micro velocity, micro current, macro velocity,
    macro current (a noise-free channel draws nothing)."""

    def __init__(self, params: PlantParams, seed: int) -> None:
        sensors = params.sensors
        self._cpt = params.transmission.counts_per_turn
        stream = GaussianStream(seed)
        self._noise, self._noise4 = stream.draw, stream.draw4
        self._constants = tuple(  # (R, k_b, sigma_v, sigma_i) of the micro, then macro motor
            value
            for motor in (params.micro, params.macro)
            for value in (
                motor.resistance,
                motor.back_emf_constant,
                sensors.back_emf_noise_std / motor.back_emf_constant,
                sensors.current_noise_std,
            )
        )
        # every channel noisy (the usual case): the period's four numbers in one draw
        _, _, sv_m, si_m, _, _, sv_M, si_M = self._constants
        self._all_noisy = min(sv_m, si_m, sv_M, si_M) > 0.0
        tau = sensors.velocity_filter_time_constant
        self._alpha = 1.0 if tau == 0.0 else 1.0 - math.exp(-params.control_period / tau)
        self._velocity: tuple[float, float] | None = None  # the filters' outputs

    def sample(
        self,
        stamp_ns: int,
        beta: float,
        theta: float,
        v_m: float,
        v_M: float,
        i_m: float,
        i_M: float,
    ) -> MotorFeedback:
        """The sample for motor angles [rad], applied voltages [V] and true currents [A]."""
        R_m, kb_m, sv_m, si_m, R_M, kb_M, sv_M, si_M = self._constants
        w_m = (v_m - R_m * i_m) / kb_m
        w_M = (v_M - R_M * i_M) / kb_M
        if self._all_noisy:  # the same numbers in the same order as the branches below
            n_wm, n_im, n_wM, n_iM = self._noise4()
            w_m += sv_m * n_wm
            i_m += si_m * n_im
            w_M += sv_M * n_wM
            i_M += si_M * n_iM
        else:
            noise = self._noise
            if sv_m > 0.0:
                w_m += sv_m * noise()
            if si_m > 0.0:
                i_m += si_m * noise()
            if sv_M > 0.0:
                w_M += sv_M * noise()
            if si_M > 0.0:
                i_M += si_M * noise()
        if self._velocity is not None:  # the filters start at the first measurement
            f_m, f_M = self._velocity
            alpha = self._alpha
            w_m = f_m + alpha * (w_m - f_m)
            w_M = f_M + alpha * (w_M - f_M)
        self._velocity = w_m, w_M
        cpt = self._cpt  # the arithmetic of Transmission.counts: plant and contract agree
        counts_m, counts_M = math.floor(beta * cpt / TWO_PI), math.floor(theta * cpt / TWO_PI)
        return _new_feedback((stamp_ns, counts_m, counts_M, w_m, w_M, i_m, i_M))
