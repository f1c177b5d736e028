"""Logging bursts of bad voltage commands, once each, without flooding the log.

A burst is a run of commands of one kind on one motor: invalid (NaN/inf: the amplifier
applies 0 V) or clamped (beyond the supply). Each burst is logged at its first command, at
most once per motor every ``BURST_LOG_INTERVAL`` s (a burst started sooner is counted and
named in the next logged one), with a line when the commands are valid again. The counts per
period are the amplifier's, in ``plant/diagnostics``.
"""

from __future__ import annotations

import math
from typing import Any

BURST_LOG_INTERVAL = 0.2  # s wall: at most one logged burst of bad commands per motor
MOTOR_NAMES = ("micro", "macro")


class BadCommandLog:
    """Watches every command received; logs through ``logger`` (an rclpy logger)."""

    def __init__(self, logger: Any, max_voltage: float) -> None:
        self.logger = logger
        self.max_voltage = max_voltage
        self._burst: list[list[Any] | None] = [None, None]  # [kind, commands, logged]
        self._logged_at = [-math.inf, -math.inf]  # wall time of each motor's last burst log
        self._unlogged = [0, 0]

    def observe(self, motor: int, volts: float, now: float) -> None:
        """One command for ``motor`` (0 micro, 1 macro), received at wall time ``now``."""
        if not abs(volts) <= self.max_voltage:  # also NaN
            self._bad_command(motor, volts, now)
        elif self._burst[motor] is not None:
            self._end_burst(motor)

    def _bad_command(self, motor: int, volts: float, now: float) -> None:
        kind = "invalid" if not math.isfinite(volts) else "clamped"
        burst = self._burst[motor]
        if burst is not None and burst[0] == kind:
            burst[1] += 1
            return
        if burst is not None:
            self._end_burst(motor)
        logged = now - self._logged_at[motor] >= BURST_LOG_INTERVAL
        self._burst[motor] = [kind, 1, logged]
        if not logged:
            self._unlogged[motor] += 1
            return
        self._logged_at[motor] = now
        unlogged, self._unlogged[motor] = self._unlogged[motor], 0
        self.logger.warning(
            f"{MOTOR_NAMES[motor]} command {volts!r} V: "
            + ("0 V applied" if kind == "invalid" else "clamped to the supply")
            + " (counted in plant/diagnostics)"
            + (f"; {unlogged} short burst(s) before it not logged" if unlogged else "")
        )

    def _end_burst(self, motor: int) -> None:
        kind, count, logged = self._burst[motor]
        self._burst[motor] = None
        if logged:
            self.logger.info(
                f"{MOTOR_NAMES[motor]} commands valid again after {count} {kind} one(s)"
            )
