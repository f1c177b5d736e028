"""Voltage-mode H-bridge amplifier with a supply clamp and a surge-budget current limit.

The bridge applies the commanded voltage, clamped to +-V_max. A NaN or infinite command is not
a voltage: the bridge applies 0 V (which shorts the motor terminals: back-EMF braking) and
counts it. A tripped bridge (its current passed ``overcurrent_trip_current``, or a fault
tripped it) applies 0 V whatever the command, until ``reset``. The current limit acts on the
applied voltage, as a current-limited bridge does: the plant lowers |V| until the current at
the end of the period is at the limit (see ``JointPlant``). This module keeps the limit in
force and the surge budget; its law is in ``AmplifierParams``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mm_sim.model.params import AmplifierParams

# A current this close to the continuous limit counts as at it (not above): the plant's
# limiter ends a limited period at the limit only to this slack (plant.LIMIT_RTOL).
AT_LIMIT_RTOL = 1e-9


@dataclass
class AmplifierStatus:
    """Counters and state of one bridge, for diagnostics."""

    current_limit: float  # A, the limit in force
    surge_budget: float  # s of surge left
    clamped_commands: int = 0  # commands beyond +-V_max
    invalid_commands: int = 0  # NaN / inf commands (0 V applied)
    current_limited_periods: int = 0  # periods in which the current limit lowered |V|
    time_above_continuous: float = 0.0  # s in the present run above the continuous current
    longest_run_above_continuous: float = 0.0  # s
    tripped: bool = False  # over-current trip: output off (0 V) until reset
    trips: int = 0
    trip_reason: str = ""


class HBridge:
    """One amplifier channel. ``command`` -> voltage to try; ``end_period`` books the current."""

    def __init__(self, params: AmplifierParams, period: float) -> None:
        self.params = params
        self.period = period
        self._recovery_rate = params.surge_duration / params.surge_recovery_time
        self._v_max = params.max_voltage
        self._full = params.surge_duration
        self._quiet_current = params.continuous_current * (1.0 + AT_LIMIT_RTOL)
        self._continuous_only = False
        # trip threshold (inf: the bridge never trips by itself, only by an injected fault)
        self._trip_current = params.overcurrent_trip_current or math.inf
        self.status = AmplifierStatus(
            current_limit=params.surge_current, surge_budget=params.surge_duration
        )
        self._update_limit()

    def command(self, volts: float) -> float:
        """The voltage the bridge will try to apply for a command (clamped, NaN -> 0 V)."""
        if self.status.tripped:  # output stage off: the motor terminals see 0 V
            return 0.0
        v_max = self._v_max
        if -v_max <= volts <= v_max:  # the common case first (False for NaN)
            return float(volts)
        if not math.isfinite(volts):
            self.status.invalid_commands += 1
            return 0.0
        self.status.clamped_commands += 1
        return math.copysign(v_max, volts)

    def trip(self, reason: str) -> None:
        """Latch the output off (0 V) until ``reset``; a trip while tripped is not counted."""
        s = self.status
        if not s.tripped:
            s.tripped, s.trip_reason = True, reason
            s.trips += 1

    def reset(self) -> bool:
        """Clear a trip; True if the bridge was tripped."""
        was = self.status.tripped
        self.status.tripped, self.status.trip_reason = False, ""
        return was

    @property
    def current_limit(self) -> float:
        return self.status.current_limit

    def end_period(self, current: float, limited: bool) -> None:
        """Book one period that ended with ``current`` [A]; update the budget and the limit."""
        s, magnitude = self.status, abs(current)
        if magnitude > self._trip_current:
            self.trip(f"over-current {magnitude:.3g} A > {self._trip_current:g} A")
        if not limited and magnitude <= self._quiet_current and s.surge_budget >= self._full:
            s.time_above_continuous = 0.0  # the common case: nothing else changes
            return
        p, h = self.params, self.period
        if limited:
            s.current_limited_periods += 1
        if magnitude > self._quiet_current:  # above the continuous current (with the slack)
            s.surge_budget = max(0.0, s.surge_budget - h)
            s.time_above_continuous += h
            s.longest_run_above_continuous = max(
                s.longest_run_above_continuous, s.time_above_continuous
            )
        else:
            s.surge_budget = min(p.surge_duration, s.surge_budget + self._recovery_rate * h)
            s.time_above_continuous = 0.0
        self._update_limit()

    def _update_limit(self) -> None:
        p, s = self.params, self.status
        # Less than one period of budget left (with rounding slack): no more surge until full.
        if s.surge_budget < self.period * (1.0 - 1e-9):
            self._continuous_only = True
        elif s.surge_budget >= p.surge_duration:
            self._continuous_only = False
        s.current_limit = p.continuous_current if self._continuous_only else p.surge_current
