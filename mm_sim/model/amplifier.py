"""Voltage-mode H-bridge: supply clamp, the limit in force (surge and thermal budgets), trips.

The bridge applies the commanded voltage, clamped to +-V_max. A NaN or infinite command is not
a voltage: the bridge takes it as 0 V (terminals shorted through the bridge: back-EMF braking,
its current limited as any other) and counts it. A tripped bridge (a period's peak current
passed ``overcurrent_trip_current``, or a fault tripped it) has its output stage off until
``reset``: it applies no voltage and the motor coasts with no current (``JointPlant``).

The current limit itself acts inside each period, continuously (``JointPlant`` integrates it:
the current is held at the limit while the command would drive it past). This module keeps
the limit in force for each period and its two budgets, by the law in ``AmplifierParams``,
booked from what the period's current did at every instant (``end_period``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mm_sim.model.params import AmplifierParams

# A current this close to the continuous limit counts as at it (not above): a current held at
# the limit is held to this slack.
AT_LIMIT_RTOL = 1e-9


@dataclass
class AmplifierStatus:
    """Counters and state of one bridge, for diagnostics."""

    current_limit: float  # A, the limit in force
    surge_budget: float  # s of surge left
    clamped_commands: int = 0  # commands beyond +-V_max
    invalid_commands: int = 0  # NaN / inf commands (taken as 0 V)
    current_limited_periods: int = 0  # periods in which the current was held at the limit
    time_above_continuous: float = 0.0  # s in the present run above the continuous current
    longest_run_above_continuous: float = 0.0  # s
    total_time_above_continuous: float = 0.0  # s over the whole run, at every instant
    thermal_limited: bool = False  # the thermal budget holds the limit at the continuous one
    tripped: bool = False  # output stage off until reset
    trips: int = 0
    trip_reason: str = ""


class HBridge:
    """One amplifier channel: ``command`` -> the voltage it drives; ``end_period`` books the
    period's current and sets the limit in force for the next."""

    def __init__(self, params: AmplifierParams, period: float) -> None:
        self.params = params
        self.period = period
        self._recovery_rate = params.surge_duration / params.surge_recovery_time
        self._v_max = params.max_voltage
        self._full = params.surge_duration
        self._continuous = params.continuous_current
        # (the common case of ``end_period``: a peak at most this, which trips nothing)
        self._quiet_current = min(
            params.continuous_current * (1.0 + AT_LIMIT_RTOL),
            params.overcurrent_trip_current or math.inf,
        )
        self._per_period = 1.0 / period
        self._settled = True  # the surge budget full and no thermal hold
        self._continuous_only = False
        # the thermal budget: I_th^2 relaxes to the period's mean I^2 with e^{-T/tau_th}
        tau = params.thermal_time_constant
        self._thermal_decay = math.exp(-period / tau) if tau > 0.0 else None
        # (without a thermal budget I_th^2 stays 0: mean_square * 0 per period)
        self._decay = self._thermal_decay if tau > 0.0 else 1.0
        self._thermal_square = 0.0  # I_th^2 [A^2]
        self._rated_square = params.continuous_current**2
        self._reset_square = params.thermal_reset_level * self._rated_square
        # trip threshold (inf: the bridge never trips by itself, only by an injected fault)
        self._trip_current = params.overcurrent_trip_current or math.inf
        self.status = AmplifierStatus(
            current_limit=params.surge_current, surge_budget=params.surge_duration
        )
        self._update_limit()

    def command(self, volts: float) -> float:
        """The voltage the bridge will try to apply for a command (clamped, NaN -> 0 V)."""
        if self.status.tripped:  # output stage off: no voltage driven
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
        """Latch the output off until ``reset``; a trip while tripped is not counted."""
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
    def tripped(self) -> bool:
        return self.status.tripped

    @property
    def current_limit(self) -> float:
        return self.status.current_limit

    @property
    def thermal_current(self) -> float:
        """I_th [A], the thermal budget's RMS estimate (0 without a thermal budget)."""
        return math.sqrt(self._thermal_square)

    def end_period(
        self, peak: float, above: float, square_integral: float, limited: bool, ends_above: bool
    ) -> None:
        """Book one period's current: its ``peak`` |I| [A], the time ``above`` the continuous
        current inside it [s], the integral of I^2 over it [A^2 s], whether it was held at
        the limit for part of it, and whether |I| ends it above the continuous current; then
        update the budgets and the limit in force for the next period."""
        # I_th^2 relaxes to the period's mean I^2 (decay 1 without a thermal budget: stays 0)
        mean_square = square_integral * self._per_period
        self._thermal_square = mean_square + (self._thermal_square - mean_square) * self._decay
        if peak <= self._quiet_current and self._settled and not limited:
            # the common case: a full surge budget, no thermal hold, at most the continuous
            # current (so the thermal estimate cannot have reached its rating either), and
            # no run above the continuous current to end
            return
        s, h = self.status, self.period
        if peak > self._trip_current:
            self.trip(f"over-current {peak:.3g} A > {self._trip_current:g} A")
        if limited:
            s.current_limited_periods += 1
        if above > 0.0:
            s.surge_budget = max(0.0, s.surge_budget - above)
            s.total_time_above_continuous += above
            # a run above goes on across the period's end only if the period ended above
            run = s.time_above_continuous + above
            s.longest_run_above_continuous = max(s.longest_run_above_continuous, run)
            s.time_above_continuous = run if ends_above else 0.0
        else:
            s.time_above_continuous = 0.0
        s.surge_budget = min(s.surge_budget + self._recovery_rate * (h - above), self._full)
        self._update_limit()

    def _update_limit(self) -> None:
        p, s = self.params, self.status
        # Less than one period of budget left (with rounding slack): no more surge until full.
        if s.surge_budget < self.period * (1.0 - 1e-9):
            self._continuous_only = True
        elif s.surge_budget >= p.surge_duration:
            self._continuous_only = False
        # The thermal budget ends a surge at the RMS rating, and lets none start (the surge
        # budget full again) before the estimate is down to its reset level.
        heat = self._thermal_square
        if heat >= self._rated_square * (1.0 - AT_LIMIT_RTOL):
            s.thermal_limited = True
        elif heat <= self._reset_square:
            s.thermal_limited = False
        elif s.current_limit < p.surge_current and self._thermal_decay is not None:
            s.thermal_limited = True
        limited = self._continuous_only or s.thermal_limited
        s.current_limit = p.continuous_current if limited else p.surge_current
        self._settled = s.surge_budget >= self._full and not s.thermal_limited
