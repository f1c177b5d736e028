"""The safety supervisor: judges every feedback sample and decides what the controllers may do.

    verdict = supervisor.update(t, dt, feedback, measurement, reference)   # each sample
    supervisor.reset(t)                                                   # a user's reset

Modes (latched: once left, OK comes back only by ``reset``):

    OK        the controllers run their laws
    STOPPING  controlled stop: the micro holds the link where it was measured at the trip,
              the macro goes on balancing
    ZEROED    both commands are 0 V (a controlled stop cannot work)

Rules, checked in this order on the plausible samples (see ``ControllerNode``):

1. dead encoder  -> ZEROED. An encoder whose count has not changed for at least
   ``dead_encoder_window`` while that motor's back-EMF velocity, averaged over the same time,
   says it turned faster than ``dead_encoder_speed``: the encoder is dead (a stalled count can
   move at most one count per window, 12 mrad / 0.1 s = 0.12 rad/s; the default 30 rad/s is
   far above the back-EMF noise averaged over 0.1 s, about 0.3 rad/s). Without its encoder
   neither axis can hold, so both are zeroed.
2. out of range  -> STOPPING. The measured link angle is outside the operating range
   30..150 deg by more than ``range_margin`` (after a reset with the link outside, this rule
   waits until the link is back inside the range, so a goal can bring it back).
3. tracking error -> STOPPING. |phi - phi_d| > ``max_tracking_error``.
4. failed stop   -> ZEROED. In STOPPING, the error from the hold angle stays above
   ``max_tracking_error`` for ``stop_timeout`` (the micro cannot hold: its amplifier is off,
   say).

Both controller nodes run one supervisor each on the same samples and the same plan, so they
reach the same verdict at the same sample without talking to each other.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from mm_control.laws.measurement import Measurement
from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import TWO_PI, Transmission
from mm_msgs_py.validation import Validated, quantity

OK, STOPPING, ZEROED = 0, 1, 2
MODE_NAMES = ("ok", "stopping", "zeroed")
OPERATING_RANGE = (math.radians(30.0), math.radians(150.0))  # rad, the planner's range


@dataclass(frozen=True)
class SupervisorConfig(Validated):
    """Thresholds of the safety supervisor (angles in rad, speeds of the motor in rad/s)."""

    enabled: bool = True
    range_margin: float = quantity(
        math.radians(5.0), "rad", 0.0, 1.0, "the link may leave 30..150 deg by this much"
    )
    max_tracking_error: float = quantity(
        math.radians(5.0), "rad", 1e-4, math.pi, "|phi - phi_d| beyond this stops the arm"
    )
    dead_encoder_window: float = quantity(
        0.1, "s", 1e-3, 10.0, "a count unchanged this long while the motor turns: dead"
    )
    dead_encoder_speed: float = quantity(
        30.0, "rad/s", 0.1, 1e5, "back-EMF speed that a dead encoder misses"
    )
    stop_timeout: float = quantity(
        0.5, "s", 0.0, 100.0, "a controlled stop still off by the error limit after this: zero"
    )


@dataclass(frozen=True)
class Verdict:
    mode: int
    reason: str
    hold_angle: float  # rad, the link angle held in STOPPING (and after a reset)
    changed: bool  # the mode changed at this sample

    @property
    def name(self) -> str:
        return MODE_NAMES[self.mode]


class _CountWatch:
    """How long one encoder's count has not changed, and the back-EMF angle turned since."""

    def __init__(self) -> None:
        self.counts: int | None = None
        self.since = 0.0
        self.emf_angle = 0.0

    def update(self, t: float, dt: float, counts: int, velocity: float) -> float:
        """The mean back-EMF speed [rad/s] over the time the count has stood still (0 if it
        just changed)."""
        if counts != self.counts:
            self.counts, self.since, self.emf_angle = counts, t, 0.0
            return 0.0
        self.emf_angle += velocity * dt
        held = t - self.since
        return abs(self.emf_angle) / held if held > 0 else 0.0


def plant_time_text(t: float) -> str:
    """A trip's time as its reason names it, for a ``t`` that is plant time [s]."""
    return f"plant t={t:.3f} s"


class SafetySupervisor:
    """See the module docstring. ``update`` returns the verdict for this sample."""

    def __init__(self, config: SupervisorConfig, transmission: Transmission) -> None:
        self.config = config
        self._tr = transmission
        self.mode = OK
        self.reason = ""
        # how a reason names the time of a trip (a node whose t is a wall-clock stamp gives
        # plant time instead: mm_msgs_py.plant_clock.PlantClock.describe_seconds)
        self.describe_time: Callable[[float], str] = plant_time_text
        self.hold_angle = math.nan
        self.trips = 0
        self._watch = (_CountWatch(), _CountWatch())
        self._stop_off_since: float | None = None
        self._last_phi = math.nan
        self._range_armed = True
        self._steady: Verdict | None = None  # the last "nothing changed" verdict (_verdict)

    def update(
        self,
        t: float,
        dt: float,
        feedback: MotorFeedback,
        measurement: Measurement,
        reference: float | None,
    ) -> Verdict:
        """Judge one plausible sample; ``reference`` = phi_d(t) [rad] (None: no plan yet)."""
        c = self.config
        self._last_phi = phi = measurement.phi
        speeds = (
            self._watch[0].update(t, dt, feedback.micro_counts, feedback.micro_velocity),
            self._watch[1].update(t, dt, feedback.macro_counts, feedback.macro_velocity),
        )
        if not c.enabled or self.mode == ZEROED:
            return self._verdict(False)
        if max(speeds) > c.dead_encoder_speed:  # (else no encoder can be dead: most periods)
            dead = self._dead_encoder(t, phi, speeds)
            if dead is not None:
                return dead
        return self._check_motion(t, phi, reference)

    def _dead_encoder(self, t: float, phi: float, speeds: tuple[float, float]) -> Verdict | None:
        """The trip of an encoder whose count stood still too long while its motor turned."""
        c = self.config
        for name, watch, speed in zip(("micro", "macro"), self._watch, speeds, strict=True):
            if t - watch.since >= c.dead_encoder_window and speed > c.dead_encoder_speed:
                counts_missed = speed * (t - watch.since) / (TWO_PI / self._tr.counts_per_turn)
                return self._trip(
                    ZEROED,
                    t,
                    phi,
                    f"{name} encoder dead: count stuck for {t - watch.since:.3f} s while the "
                    f"back-EMF says {speed:.0f} rad/s (about {counts_missed:.0f} counts missed)",
                )
        return None

    def _check_motion(self, t: float, phi: float, reference: float | None) -> Verdict:
        """The controlled stop's progress, the operating range and the tracking error."""
        c = self.config
        if self.mode == STOPPING:
            if abs(phi - self.hold_angle) <= c.max_tracking_error:
                self._stop_off_since = None
            elif self._stop_off_since is None:
                self._stop_off_since = t
            elif t - self._stop_off_since >= c.stop_timeout:
                return self._trip(
                    ZEROED,
                    t,
                    phi,
                    f"controlled stop failed: link {math.degrees(phi - self.hold_angle):+.2f} deg "
                    f"from the hold angle for {t - self._stop_off_since:.3f} s",
                )
            return self._verdict(False)
        low, high = OPERATING_RANGE
        if not self._range_armed and low <= phi <= high:
            self._range_armed = True
        if self._range_armed and not low - c.range_margin <= phi <= high + c.range_margin:
            return self._trip(
                STOPPING,
                t,
                phi,
                f"link at {math.degrees(phi):.2f} deg, outside 30..150 deg by more than "
                f"{math.degrees(c.range_margin):g} deg",
            )
        if reference is not None and abs(phi - reference) > c.max_tracking_error:
            return self._trip(
                STOPPING,
                t,
                phi,
                f"tracking error {math.degrees(phi - reference):+.2f} deg beyond "
                f"{math.degrees(c.max_tracking_error):g} deg",
            )
        return self._verdict(False)

    def reset(self) -> Verdict:
        """Back to OK; the link is to hold where it was last measured."""
        changed = self.mode != OK
        self.mode, self.reason = OK, ""
        self.hold_angle = self._last_phi
        low, high = OPERATING_RANGE
        margin = self.config.range_margin
        self._range_armed = low - margin <= self._last_phi <= high + margin
        self._stop_off_since = None
        self._watch = (_CountWatch(), _CountWatch())
        return self._verdict(changed)

    def _trip(self, mode: int, t: float, phi: float, reason: str) -> Verdict:
        if self.mode == OK:
            self.hold_angle = phi
        self.mode, self.reason = mode, f"{self.describe_time(t)}: {reason}"
        self.trips += 1
        return self._verdict(True)

    def _verdict(self, changed: bool) -> Verdict:
        if changed:
            return Verdict(self.mode, self.reason, self.hold_angle, True)
        # nothing changed (nearly every sample): the last such verdict, if it still says so
        # (it is immutable; the hold angle is the same object until it is set again)
        steady = self._steady
        if (
            steady is None
            or steady.mode != self.mode
            or steady.reason is not self.reason
            or steady.hold_angle is not self.hold_angle
        ):
            steady = self._steady = Verdict(self.mode, self.reason, self.hold_angle, False)
        return steady
