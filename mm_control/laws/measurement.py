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

from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import Transmission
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


@dataclass(frozen=True)
class Measurement:
    """One processed sample. Angles in rad, nut in m, rates per second, currents in A."""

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


def _alpha(dt: float, tau: float) -> float:
    """Gain of the exact discretization of a first-order low-pass (1 when tau = 0)."""
    return 1.0 if tau <= 0.0 else 1.0 - math.exp(-dt / tau)


class _RateChannel:
    """Rate of one motor from back-EMF or from the encoder, with its filter state."""

    def __init__(self, config: MeasurementConfig) -> None:
        self._encoder = config.velocity_source == "encoder"
        self._tau = (
            config.encoder_filter_time_constant
            if self._encoder
            else config.back_emf_filter_time_constant
        )
        self._angle: float | None = None
        self._rate: float | None = None

    def update(self, dt: float, angle: float, back_emf_rate: float) -> float:
        if self._encoder:
            # the first sample has no predecessor: start at rest (the plant starts at rest)
            raw = 0.0 if self._angle is None or dt <= 0.0 else (angle - self._angle) / dt
        else:
            raw = back_emf_rate
        self._angle = angle
        if self._rate is None:
            self._rate = raw
        else:
            self._rate += _alpha(dt, self._tau) * (raw - self._rate)
        return self._rate


def non_finite(feedback: MotorFeedback) -> bool:
    """True when a velocity or current of the sample is NaN or infinite."""
    return not all(
        math.isfinite(v)
        for v in (
            feedback.micro_velocity,
            feedback.macro_velocity,
            feedback.micro_current,
            feedback.macro_current,
        )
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
    for name, before, now in (
        ("micro", previous.micro_counts, feedback.micro_counts),
        ("macro", previous.macro_counts, feedback.macro_counts),
    ):
        if abs(now - before) > limit:
            return f"{name} encoder jumped {now - before} counts in {dt * 1e3:.3g} ms"
    return None


class MeasurementProcessor:
    """Stateful converter MotorFeedback -> Measurement (one per controller)."""

    def __init__(
        self, config: MeasurementConfig | None = None, transmission: Transmission | None = None
    ) -> None:
        self.config = config or MeasurementConfig()
        self.transmission = transmission or Transmission()
        self._micro = _RateChannel(self.config)
        self._macro = _RateChannel(self.config)

    def update(self, t: float, dt: float, feedback: MotorFeedback) -> Measurement:
        tr = self.transmission
        beta = tr.motor_angle(feedback.micro_counts)
        theta = tr.motor_angle(feedback.macro_counts)
        beta_rate = self._micro.update(dt, beta, feedback.micro_velocity)
        theta_rate = self._macro.update(dt, theta, feedback.macro_velocity)
        return Measurement(
            t=t,
            beta=beta,
            beta_rate=beta_rate,
            theta=theta,
            theta_rate=theta_rate,
            phi=tr.link_angle(beta),
            phi_rate=tr.link_angle(beta_rate),
            a=tr.nut_position(theta),
            a_rate=tr.nut_position(theta_rate),
            micro_current=feedback.micro_current,
            macro_current=feedback.macro_current,
        )
