"""From ``motors/feedback`` to joint coordinates and rates: all a controller may know.

    beta  = (c_micro + 1/2) 2 pi / cpt,   phi = beta / k_g          (interval centre, mm_msgs_py)
    theta = (c_macro + 1/2) 2 pi / cpt,   a   = n theta / k_G

Velocity source (``MeasurementConfig.velocity_source``):

- ``back_emf``: the amplifier's back-EMF velocity (already low-passed in the amplifier, about
  2 ms), optionally through one more first-order filter  v <- v + (1 - e^{-T/tau}) (v_emf - v).
- ``encoder``: the difference quotient of the encoder angle, (q_k - q_{k-1}) / T, through a
  first-order filter with time constant ``encoder_filter_time_constant``. One count is
  2 pi / 512 = 12 mrad of motor angle, i.e. 12 rad/s per count per millisecond, so this source
  needs its filter; it has no noise floor from the back-EMF circuit, but more lag.

Controllers never see ground truth: ``MeasurementProcessor.update`` takes a ``MotorFeedback``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from typing import NamedTuple

from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import TWO_PI, Transmission
from mm_msgs_py.validation import ParameterError, Validated, quantity

VELOCITY_SOURCES = ("back_emf", "encoder")


@dataclass(frozen=True)
class MeasurementConfig(Validated):
    """How feedback becomes rates. Time constants of 0 mean 'no extra filter'."""

    velocity_source: str = "back_emf"
    back_emf_filter_time_constant: float = quantity(
        0.0, "s", 0.0, 1.0, "extra first-order filter on the back-EMF velocity (0 = none)"
    )
    encoder_filter_time_constant: float = quantity(
        0.003, "s", 0.0, 1.0, "first-order filter on the encoder difference quotient"
    )
    max_motor_speed: float = quantity(
        4000.0, "rad/s", 1.0, 1e6, "a count change faster than this is an encoder glitch"
    )
    resync_after: int = quantity(
        10, "samples", 1, 100000, "accept the encoders again after this many glitches", True
    )

    def check_consistency(self) -> None:
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ParameterError(
                f"MeasurementConfig.velocity_source = {self.velocity_source!r} is not one of "
                f"{VELOCITY_SOURCES}"
            )


class Measurement(NamedTuple):
    """One processed sample. Angles in rad, nut in m, rates per second, currents in A.

    A NamedTuple (immutable, typed, cheap to build: the controllers make one every period)."""

    t: float
    beta: float  # micro motor angle
    beta_rate: float
    theta: float  # macro motor angle
    theta_rate: float
    phi: float  # link angle
    phi_rate: float
    a: float  # nut position
    a_rate: float
    micro_current: float
    macro_current: float


# A Measurement from its 11 fields in order: tuple.__new__ skips the NamedTuple's
# keyword-parsing constructor (the same object, a fraction of the cost).
_new_measurement = partial(tuple.__new__, Measurement)


def _alpha(dt: float, tau: float) -> float:
    """Gain of the exact discretization of a first-order low-pass (1 when tau = 0)."""
    return 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)


def non_finite(feedback: MotorFeedback) -> bool:
    """True when a velocity or current of the sample is NaN or infinite."""
    isfinite = math.isfinite  # (written out, no generator: this runs every period)
    return not (
        isfinite(feedback.micro_velocity)
        and isfinite(feedback.macro_velocity)
        and isfinite(feedback.micro_current)
        and isfinite(feedback.macro_current)
    )


def encoder_jump(
    previous: MotorFeedback,
    feedback: MotorFeedback,
    dt: float,
    config: MeasurementConfig,
    counts_per_turn: int,
) -> str | None:
    """Why the encoders of ``feedback`` cannot be real, given the previous accepted sample
    (None if they can).

    The rule: neither encoder may move more counts in dt than ``max_motor_speed`` allows
    (default 4000 rad/s: three times the faster motor's rated 1256 rad/s and the micro motor's
    1297 rad/s no-load speed at 27.5 V; at 1 kHz and 512 cpt, 326 counts), plus one count of
    quantization. A glitch of a few hundred counts is far beyond that.
    """
    limit = config.max_motor_speed * max(dt, 0.0) * counts_per_turn / (2.0 * math.pi) + 1.0
    micro = feedback.micro_counts - previous.micro_counts
    macro = feedback.macro_counts - previous.macro_counts
    if -limit <= micro <= limit and -limit <= macro <= limit:  # (every period: no loop)
        return None
    name, jump = ("micro", micro) if abs(micro) > limit else ("macro", macro)
    return f"{name} encoder jumped {jump} counts in {dt * 1e3:.3g} ms"


class MeasurementProcessor:
    """Stateful converter MotorFeedback -> Measurement (one per controller).

    ``update`` runs every period in every controller: it is written out flat, with the
    transmission's constants read once here (``Transmission`` is frozen) and the filter gain
    computed once per period length instead of per sample. The arithmetic is that of
    ``Transmission.motor_angle``, ``link_angle`` and ``nut_position``, operation for
    operation: the same numbers."""

    def __init__(
        self, config: MeasurementConfig | None = None, transmission: Transmission | None = None
    ) -> None:
        self.config = config = config or MeasurementConfig()
        self.transmission = tr = transmission or Transmission()
        # (cpt, k_g, n, k_G); n = p / 2 pi is a property: computed once here
        self._constants = (
            tr.counts_per_turn,
            tr.micro_gear_ratio,
            tr.screw_lead,
            tr.macro_gear_ratio,
        )
        self._encoder = config.velocity_source == "encoder"
        self._tau = (
            config.encoder_filter_time_constant
            if self._encoder
            else config.back_emf_filter_time_constant
        )
        self._dt = math.nan  # the period the cached gain is for (nan: none yet)
        self._gain = 1.0  # _alpha(self._dt, self._tau)
        self._started = False  # the filters start at the first sample
        self._beta = self._theta = 0.0  # the previous motor angles (encoder source)
        self._beta_rate = self._theta_rate = 0.0  # the filters' outputs

    def update(self, t: float, dt: float, feedback: MotorFeedback) -> Measurement:
        cpt, kg, lead, kG = self._constants
        beta = (feedback.micro_counts + 0.5) * TWO_PI / cpt  # Transmission.motor_angle
        theta = (feedback.macro_counts + 0.5) * TWO_PI / cpt
        if self._encoder:  # the difference quotient (q_k - q_{k-1}) / T
            if not self._started or dt <= 0.0:
                # the first sample has no predecessor: start at rest (the plant starts at rest)
                raw_m = raw_M = 0.0
            else:
                raw_m = (beta - self._beta) / dt
                raw_M = (theta - self._theta) / dt
            self._beta, self._theta = beta, theta
        else:
            raw_m, raw_M = feedback.micro_velocity, feedback.macro_velocity
        if self._started:  # v <- v + alpha (raw - v)
            if dt != self._dt:
                self._dt, self._gain = dt, _alpha(dt, self._tau)
            gain = self._gain
            beta_rate = self._beta_rate
            beta_rate += gain * (raw_m - beta_rate)
            theta_rate = self._theta_rate
            theta_rate += gain * (raw_M - theta_rate)
        else:
            beta_rate, theta_rate, self._started = raw_m, raw_M, True
        self._beta_rate, self._theta_rate = beta_rate, theta_rate
        return _new_measurement(
            (
                t,
                beta,
                beta_rate,
                theta,
                theta_rate,
                beta / kg,  # phi = beta / k_g
                beta_rate / kg,
                lead * theta / kG,  # a = n theta / k_G
                lead * theta_rate / kG,
                feedback.micro_current,
                feedback.macro_current,
            )
        )
