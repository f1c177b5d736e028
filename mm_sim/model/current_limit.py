"""The amplifiers' analogue current limit, acting at every instant of a period.

Inside a period each bridge drives its (clamped) command V_c until |I| reaches the limit in
force I_lim; from then on it holds the current there, the voltage following the back-EMF,

    V(t) = R s I_lim + k_b w(t),   s = sign(I)      (so L I' = 0 in the inductive model),

and gives the command back as soon as it would lower |I|, s (V_c - R s I_lim - k_b w) < 0.
A period whose start or end comes near a limit (``NEAR_LIMIT``: a current, or the
quasi-static current (V - k_b w) / R the inductive one tends to; ``JointPlant.step`` tells
from its single step) is integrated again in dyadic substeps: as long as a substep may be
while no motor meets or leaves its limit in it and no motor that drives its command comes
near its limit (then at most 1/2^4 of the period, so that a current rising past the limit
and back inside it is seen); a substep in which a motor meets or leaves the limit is halved
(down to T / 16384 = 61 ns at T = 1 ms) until the instant is found. The integrator runs a
held motor with its current fixed (``ExponentialIntegrator.held``): a period held at the limit
throughout is one step.
A period in which no limit binds keeps the single step computed first, bit for bit.

Two more cases of the same mechanism:

* a current above the limit at a period's start (the limit in force fell from the surge to
  the continuous current) is driven down at full reverse voltage, V = -s V_max, until it is
  at the limit, as the bridge's current loop saturates;
* a tripped bridge has its output stage off: no current flows, the motor coasts. In the
  inductive model a current flowing at the trip decays through the freewheel diodes against
  the supply, V = -s V_max, to zero (tens of microseconds), and the diodes conduct again
  whenever the back-EMF passes the supply (a motor driven past its top speed regenerates);
  the quasi-static current is zero at once and always. The bridge drives no voltage: its
  applied voltage is reported as 0 V.

A seized rotor (``JointPlant.lock_motor``) has no back-EMF: its current follows the stalled
law I(t) = V/R + (I_0 - V/R) e^{-t R/L} (quasi-static: V/R), limited the same way, in closed
form (``stalled_period``).

Per period and motor the limiter reports the mean applied voltage, the peak |I|, the time
above the continuous current and the integral of I^2 over the period, from the current at
the substep points (linear in between) or, for a period far from the limits, at its ends.
ROS-free; ``JointPlant`` calls it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mm_sim.model.dynamics import BETA, BETA_RATE, MACRO_CURRENT, MICRO_CURRENT, THETA, THETA_RATE
from mm_sim.model.integrator import ExponentialIntegrator
from mm_sim.model.params import PlantParams

NEAR_LIMIT = 0.9  # a period whose currents come within this share of a limit is resolved
FINE_LEVELS = 4  # a resolved period: 2^4 substeps
EVENT_DEPTH = 10  # halvings of a substep more, to find where a current meets the limit
RTOL = 1e-9  # a current this close to the limit is at it
_TICKS = 1 << (FINE_LEVELS + EVENT_DEPTH)  # the finest substep, in ticks of a period
_COARSE = 1 << EVENT_DEPTH  # ticks of one of the 2^4 substeps
FREE, HELD, DRIVEN_DOWN = 0, 1, 2  # a motor's phase inside a period

# per motor: (angle, rate, current) indices of the state
_ROWS = ((BETA, BETA_RATE, MICRO_CURRENT), (THETA, THETA_RATE, MACRO_CURRENT))


@dataclass
class MotorPeriod:
    """What one motor's current and bridge did over a period."""

    applied: float = 0.0  # V, the mean applied voltage
    peak: float = 0.0  # A, max |I|
    above: float = 0.0  # s with |I| above the continuous current
    square_integral: float = 0.0  # A^2 s
    limited: bool = False  # held at a limit (> 0) for part of the period
    end_current: float = 0.0  # A
    end_voltage: float = 0.0  # V across the terminals at the period's end (what the
    # amplifier's back-EMF measurement sees)

    def book(self, h: float, i0: float, i1: float, continuous: float) -> None:
        """A stretch of h with the current going linearly from i0 to i1."""
        a0, a1 = abs(i0), abs(i1)
        if a1 > self.peak:
            self.peak = a1
        if a0 > self.peak:
            self.peak = a0
        self.square_integral += 0.5 * h * (i0 * i0 + i1 * i1)
        if a0 > continuous or a1 > continuous:
            self.above += h * time_share_above(i0, i1, continuous)


def time_share_above(i0: float, i1: float, level: float) -> float:
    """The share of a stretch with |I| > level, I linear from i0 to i1."""
    if i0 == i1:
        return 1.0 if abs(i0) > level else 0.0
    lo, hi = (i0, i1) if i0 < i1 else (i1, i0)
    # |I| > level where I > level or I < -level, on [lo, hi]
    share = max(0.0, hi - max(lo, level)) + max(0.0, min(hi, -level) - lo)
    return share / (hi - lo)


class CurrentLimiter:
    """A period of the joint with both bridges' current limits acting inside it."""

    def __init__(self, params: PlantParams, integrator: ExponentialIntegrator) -> None:
        self.params = params
        self.integrator = integrator
        self.period = params.control_period
        self._inductive = params.inductive
        self._v_max = params.amplifier.max_voltage
        self._continuous = params.amplifier.continuous_current
        motors = (params.micro, params.macro)
        self._kb = tuple(m.back_emf_constant for m in motors)
        self._R = tuple(m.resistance for m in motors)
        self._tau = tuple(m.electrical_time_constant for m in motors)

    # --- a resolved period --------------------------------------------------------------
    def resolved_period(
        self,
        x0: list[float],
        commands: tuple[float, float],
        limits: tuple[float, float],
        tripped: tuple[bool, bool],
        free: tuple[bool, bool] = (True, True),
        free_step: list[float] | None = None,
    ) -> tuple[list[float], list[MotorPeriod]]:
        """The state after one period and what each motor did; ``free`` marks the motors the
        integrator moves (a seized one is ``stalled_period``'s); ``free_step`` is the period's
        single step, kept if no limit binds in it."""
        h, integrator = self.period, self.integrator
        x = list(x0)
        phase, sign = [FREE, FREE], [0.0, 0.0]
        for motor in (0, 1):
            if free[motor]:
                phase[motor], sign[motor] = self._start_phase(x, motor, commands, limits, tripped)
        bound = any(p != FREE for p in phase)
        driven = [p == FREE for p in phase]  # the command driven the whole period so far
        books = [MotorPeriod(), MotorPeriod()]
        currents = [self._phase_current(x, m, phase, sign, commands, limits) for m in (0, 1)]
        ticks = 0
        while ticks < _TICKS:
            size = _TICKS  # the longest substep the period's ticks so far allow
            while ticks % size:
                size >>= 1
            inputs, held = self._inputs(phase, sign, commands, limits)
            integrator.held = held
            while True:
                hs = h * size / _TICKS
                x_new = integrator.step(x, inputs[0], inputs[1], hs)
                events = self._events(x_new, phase, sign, commands, limits, tripped, free)
                if events:
                    if size == 1:
                        break
                elif size <= _COARSE or not self._near(
                    x, x_new, phase, sign, commands, limits, free
                ):
                    break
                size >>= 1
            for motor in (0, 1):
                if not free[motor]:
                    continue
                drive = self._drive(motor, phase, sign, commands)
                i1 = self._phase_current(x_new, motor, phase, sign, commands, limits)
                if phase[motor] == HELD:
                    angle = _ROWS[motor][0]
                    volts = self._R[motor] * i1 * hs + self._kb[motor] * (x_new[angle] - x[angle])
                    books[motor].limited |= i1 != 0.0
                else:
                    volts = drive * hs
                    if motor in events:  # it meets the limit (or 0 A) at the substep's end
                        at = 0.0 if tripped[motor] else limits[motor]
                        i1 = math.copysign(at, i1)
                if not tripped[motor]:
                    books[motor].applied += volts
                books[motor].book(hs, currents[motor], i1, self._continuous)
                currents[motor] = i1
            x, ticks = x_new, ticks + size
            for motor in events:
                bound, driven[motor] = True, False
                self._switch(x, motor, phase, sign, commands, limits, tripped)
                currents[motor] = self._phase_current(x, motor, phase, sign, commands, limits)
        integrator.held = (False, False)
        if not bound and free_step is not None:
            x = free_step
        for motor in (0, 1):
            b, (_, rate, _) = books[motor], _ROWS[motor]
            if not bound:
                b.applied, b.end_voltage = commands[motor], commands[motor]
                b.end_current = self._current(x, motor, commands[motor])
                continue
            b.applied = commands[motor] if driven[motor] else b.applied / h
            b.end_current = currents[motor]
            if phase[motor] == HELD:  # the terminals follow the back-EMF
                b.end_voltage = self._R[motor] * b.end_current + self._kb[motor] * x[rate]
            else:
                b.end_voltage = self._drive(motor, phase, sign, commands)
        return x, books

    def _near(self, x0, x1, phase, sign, commands, limits, free) -> bool:
        """Whether a motor that drives its command comes near its limit over a substep from
        x0 to x1 (as ``JointPlant.step`` tells for a whole period): such a substep is cut
        to at most 1/16 of the period, so that a current that rises past its limit and
        falls back inside it is seen (a held motor's substep may be as long as it lasts)."""
        for motor in (0, 1):
            if not free[motor] or phase[motor] == HELD:
                continue
            _, rate, current = _ROWS[motor]
            kb, R = self._kb[motor], self._R[motor]
            near, v = NEAR_LIMIT * limits[motor], self._drive(motor, phase, sign, commands)
            if abs(v - kb * x0[rate]) > near * R or abs(v - kb * x1[rate]) > near * R:
                return True
            if self._inductive and (abs(x0[current]) > near or abs(x1[current]) > near):
                return True
        return False

    def _start_phase(self, x, motor, commands, limits, tripped) -> tuple[int, float]:
        """A motor's phase at the period's start (and its current set onto a limit held)."""
        _, rate, current = _ROWS[motor]
        kb, R, lim = self._kb[motor], self._R[motor], limits[motor]
        if not self._inductive:
            if tripped[motor]:
                return HELD, 0.0
            i = (commands[motor] - kb * x[rate]) / R
            return (HELD, math.copysign(1.0, i)) if abs(i) > lim else (FREE, 0.0)
        i = x[current]
        s = math.copysign(1.0, i)
        if tripped[motor]:
            emf = kb * x[rate]
            if i == 0.0 and abs(emf) > self._v_max:  # the diodes conduct: regeneration
                return DRIVEN_DOWN, -math.copysign(1.0, emf)
            return (HELD, 0.0) if i == 0.0 else (DRIVEN_DOWN, s)
        if abs(i) > lim * (1.0 + RTOL):
            return DRIVEN_DOWN, s
        if abs(i) >= lim * (1.0 - 1e-6) and s * (commands[motor] - R * i - kb * x[rate]) > 0.0:
            x[current] = s * lim
            return HELD, s
        return FREE, 0.0

    def _drive(self, motor, phase, sign, commands) -> float:
        """The voltage the bridge drives in a free or driven-down phase."""
        if phase[motor] == DRIVEN_DOWN:
            return -sign[motor] * self._v_max
        return commands[motor]

    def _phase_current(self, x, motor, phase, sign, commands, limits) -> float:
        """A motor's current in its phase (held: at the limit, or 0 A with sign 0)."""
        if phase[motor] == HELD:
            return sign[motor] * limits[motor]
        return self._current(x, motor, self._drive(motor, phase, sign, commands))

    def _current(self, x, motor, drive: float) -> float:
        if self._inductive:
            return x[_ROWS[motor][2]]
        return (drive - self._kb[motor] * x[_ROWS[motor][1]]) / self._R[motor]

    def _inputs(self, phase, sign, commands, limits):
        """The integrator's voltage inputs and held flags for the phases."""
        inputs, held = [0.0, 0.0], [False, False]
        for motor in (0, 1):
            if phase[motor] == HELD:
                held[motor] = True
                # quasi-static: the input carries R I_held (inductive: unused)
                inputs[motor] = self._R[motor] * sign[motor] * limits[motor]
            else:
                inputs[motor] = self._drive(motor, phase, sign, commands)
        return inputs, (held[0], held[1])

    def _events(self, x, phase, sign, commands, limits, tripped, free) -> list[int]:
        """The motors whose phase ends by the state x: a free current past its limit, a
        driven-down one back at it, a held one whose command would lower it."""
        out = []
        for motor in (0, 1):
            if not free[motor]:
                continue
            p, s, lim = phase[motor], sign[motor], limits[motor]
            if p == FREE:
                if abs(self._current(x, motor, commands[motor])) > lim * (1.0 + RTOL):
                    out.append(motor)
            elif p == DRIVEN_DOWN:
                if s * x[_ROWS[motor][2]] <= (0.0 if tripped[motor] else lim):
                    out.append(motor)
            elif tripped[motor]:  # held at 0 A: unless the back-EMF passes the supply
                if self._inductive and abs(self._kb[motor] * x[_ROWS[motor][1]]) > self._v_max:
                    out.append(motor)
            else:
                rate = x[_ROWS[motor][1]]
                push = commands[motor] - self._R[motor] * s * lim - self._kb[motor] * rate
                if s * push < 0.0:
                    out.append(motor)
        return out

    def _switch(self, x, motor, phase, sign, commands, limits, tripped) -> None:
        """The phase after an event (at the end of the substep that found it)."""
        _, rate, current = _ROWS[motor]
        p, lim = phase[motor], limits[motor]
        if p == FREE:  # met the limit: held there
            i = self._current(x, motor, commands[motor])
            phase[motor], sign[motor] = HELD, math.copysign(1.0, i)
            if self._inductive:
                x[current] = sign[motor] * lim
        elif p == DRIVEN_DOWN:  # back at the limit (or at 0 A, tripped)
            s = sign[motor]
            if tripped[motor]:
                x[current] = 0.0
                phase[motor], sign[motor] = HELD, 0.0
                return
            x[current] = s * lim
            push = commands[motor] - self._R[motor] * s * lim - self._kb[motor] * x[rate]
            phase[motor] = HELD if s * push > 0.0 else FREE
        elif tripped[motor]:  # the diodes conduct: a current against the back-EMF
            phase[motor], sign[motor] = DRIVEN_DOWN, -math.copysign(1.0, x[rate])
        else:  # the command lowers the current: the bridge drives it again
            phase[motor], sign[motor] = FREE, 0.0

    # --- a seized rotor -----------------------------------------------------------------
    def stalled_period(
        self, motor: int, i0: float, command: float, lim: float, tripped: bool
    ) -> MotorPeriod:
        """One period of a stalled motor (no back-EMF), in closed form: the current goes
        exponentially to V/R (instantly in the quasi-static model), held at the limit."""
        h, R, book = self.period, self._R[motor], MotorPeriod()
        if not self._inductive:
            i = 0.0 if tripped else max(-lim, min(lim, command / R))
            book.book(h, i, i, self._continuous)
            book.applied = 0.0 if tripped else i * R
            book.limited = abs(command / R) > lim and not tripped
            book.end_current, book.end_voltage = i, book.applied
            return book
        tau, t, i = self._tau[motor], 0.0, i0
        s = math.copysign(1.0, i0)
        if tripped or abs(i0) > lim * (1.0 + RTOL):  # driven down at -s V_max
            target, drive = (0.0 if tripped else s * lim), -s * self._v_max
            t = min(h, self._stall_time(i0, drive / R, target, tau))
            i = self._stall_walk(book, i0, drive / R, t, tau)
            if not tripped:
                book.applied += drive * t
            if t < h and tripped:
                book.book(h - t, 0.0, 0.0, self._continuous)
                return book  # (0 A, 0 V: the defaults)
        if t < h:
            stall = command / R
            at_limit = abs(i) >= lim * (1.0 - RTOL) and i * stall > 0.0
            if abs(stall) > lim and not at_limit:
                s = math.copysign(1.0, stall)
                t1 = min(h - t, self._stall_time(i, stall, s * lim, tau))
                i = self._stall_walk(book, i, stall, t1, tau)
                book.applied += command * t1
                t += t1
            if t < h and abs(stall) > lim:  # held at the limit
                i = math.copysign(lim, stall)
                book.book(h - t, i, i, self._continuous)
                book.applied += R * i * (h - t)
                book.limited = True
            elif t < h:  # free: towards V/R, inside the limit
                i = self._stall_walk(book, i, stall, h - t, tau)
                book.applied += command * (h - t)
        book.applied = 0.0 if tripped else book.applied / h
        book.end_current = i
        book.end_voltage = 0.0 if tripped else (R * i if book.limited else command)
        return book

    @staticmethod
    def _stall_time(i0: float, i_inf: float, target: float, tau: float) -> float:
        """When I = i_inf + (i0 - i_inf) e^{-t/tau} reaches target (inf if never)."""
        ratio = (target - i_inf) / (i0 - i_inf) if i0 != i_inf else 0.0
        return -tau * math.log(ratio) if 0.0 < ratio <= 1.0 else math.inf

    def _stall_walk(self, book: MotorPeriod, i0, i_inf, t, tau) -> float:
        """Book the stalled current's exponential over t in 8 pieces; its end value."""
        if t <= 0.0 or not math.isfinite(t):
            return i0
        i = i0
        for k in range(1, 9):
            i1 = i_inf + (i0 - i_inf) * math.exp(-t * k / 8 / tau)
            book.book(t / 8, i, i1, self._continuous)
            i = i1
        return i
