"""The emulated joint: mechanics + electrics + amplifiers + sensors, stepped per control period.

    JointPlant(params, initial, seed)
        .feedback        MotorFeedback of the present sample (what controllers may read)
        .ground_truth    GroundTruth of the present sample (analysis only)
        .step(V_m, V_M)  hold the two voltage commands for one period T, then sample
        .set_payload_mass(m)   a pick or place: the state does not jump

Each period: the bridges clamp the commands (NaN -> 0 V); the integrator advances the state
with those voltages; a period whose currents come near a limit is integrated again with the
limit acting at every instant inside it (``current_limit.CurrentLimiter``: the current held at
the limit while the command would drive it past, the voltage then following the back-EMF).
Then the bridges book what the current did (surge and thermal budgets) and the sensors
sample. ROS-free; the node in ``plant_node.py`` wraps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from mm_msgs_py.messages import GroundTruth, MotorFeedback
from mm_msgs_py.validation import check_value, spec_of
from mm_sim.model.amplifier import HBridge
from mm_sim.model.current_limit import (
    NEAR_LIMIT,
    CurrentLimiter,
    MotorPeriod,
    time_share_above,
)
from mm_sim.model.dynamics import BETA, BETA_RATE, MACRO_CURRENT, MICRO_CURRENT, THETA, THETA_RATE
from mm_sim.model.integrator import ExponentialIntegrator
from mm_sim.model.params import InitialConditions, PlantParams
from mm_sim.model.sensors import JointSensors

# The fields of ``JointPlant.truth_sample``, in order (GroundTruth's names)
TRUTH_SAMPLE = (
    "micro_angle",
    "micro_rate",
    "macro_angle",
    "macro_rate",
    "micro_current",
    "macro_current",
    "payload_mass",
    "micro_voltage_applied",
    "macro_voltage_applied",
    "micro_current_limit",
    "macro_current_limit",
    "micro_current_peak",
    "macro_current_peak",
    "micro_time_above_continuous",
    "macro_time_above_continuous",
    "micro_thermal_current",
    "macro_thermal_current",
)
NEAR_SQUARE = NEAR_LIMIT * NEAR_LIMIT
# A GroundTruth from its 20 fields in order, skipping the NamedTuple's keyword parsing
_new_ground_truth = partial(tuple.__new__, GroundTruth)


@dataclass
class RatingMonitor:
    """Rated speed and continuous torque are ratings, not physical limits: count violations."""

    rated_speed: float
    rated_torque: float
    peak_speed: float = 0.0
    peak_torque: float = 0.0
    time_over_speed: float = 0.0
    time_over_torque: float = 0.0
    squared_torque_time: float = 0.0  # integral of torque^2 dt, for the RMS
    elapsed: float = 0.0

    def book(self, speed: float, torque: float, h: float) -> None:
        speed, torque = abs(speed), abs(torque)
        if speed > self.peak_speed:
            self.peak_speed = speed
        if torque > self.peak_torque:
            self.peak_torque = torque
        if speed > self.rated_speed:
            self.time_over_speed += h
        if torque > self.rated_torque:
            self.time_over_torque += h
        self.squared_torque_time += torque * torque * h
        self.elapsed += h

    @property
    def rms_torque(self) -> float:
        return math.sqrt(self.squared_torque_time / self.elapsed) if self.elapsed else 0.0


@dataclass
class ContactMonitor:
    link_contact: bool = False
    nut_contact: bool = False
    link_contact_time: float = 0.0
    nut_contact_time: float = 0.0


@dataclass
class PlantStatus:
    micro: RatingMonitor
    macro: RatingMonitor
    contacts: ContactMonitor = field(default_factory=ContactMonitor)


class JointPlant:
    """One macro-micro joint. Time starts at 0 and advances by whole control periods."""

    def __init__(
        self,
        params: PlantParams | None = None,
        initial: InitialConditions | None = None,
        seed: int = 0,
    ) -> None:
        self.params = params = params or PlantParams()
        initial = initial or InitialConditions()
        tr = params.transmission
        self.period = params.control_period
        self.period_ns = params.control_period_ns
        self.step_index = 0
        self._integrator = ExponentialIntegrator(params, initial.payload_mass)
        x = [
            tr.micro_motor_angle(initial.link_angle),
            tr.micro_motor_angle(initial.link_rate),
            tr.macro_motor_angle(initial.nut_position),
            tr.macro_motor_angle(initial.nut_rate),
        ]
        if params.inductive:
            x += [0.0, 0.0]
        self._x = x
        self._sensors = JointSensors(params, seed)
        self.micro_amplifier = HBridge(params.amplifier, self.period)
        self.macro_amplifier = HBridge(params.amplifier, self.period)
        self.status = PlantStatus(
            micro=RatingMonitor(params.micro.rated_speed, params.micro.rated_torque),
            macro=RatingMonitor(params.macro.rated_speed, params.macro.rated_torque),
        )
        self._limiter = CurrentLimiter(params, self._integrator)
        self._continuous = params.amplifier.continuous_current
        self._continuous_square = self._continuous**2
        # the last period's peak |I| and time above the continuous current (micro, macro)
        self._period_books = (0.0, 0.0, 0.0, 0.0)
        self._end_currents = (0.0, 0.0)
        self._locked: list[float | None] = [None, None]  # stuck rotors: the angle they hold
        self._any_locked = False
        self._applied = (0.0, 0.0)
        self._commanded = (0.0, 0.0)
        self._inductive = params.inductive
        self._electrics = (  # k_b and R of both motors, for the hot path
            params.micro.back_emf_constant,
            params.micro.resistance,
            params.macro.back_emf_constant,
            params.macro.resistance,
        )
        self._torque_constants = (params.micro.torque_constant, params.macro.torque_constant)
        # k_g, n, k_G and k_g k_i: the ground truth's conversions (a property each, else)
        self._truth_constants = (
            tr.micro_gear_ratio,
            tr.screw_lead,
            tr.macro_gear_ratio,
            tr.micro_gear_ratio * params.micro.torque_constant,
        )
        self._in_contact = False  # the contact flags in ``status`` are not both False
        # the present sample's MotorFeedback: a plain attribute (read once a period by every
        # controller loop; a property costs a Python call), set by ``step`` alone
        self.feedback: MotorFeedback = self._sensors.sample(
            0, x[BETA], x[THETA], 0.0, 0.0, *self._currents(x, 0.0, 0.0)
        )

    # --- inputs ----------------------------------------------------------------------
    @property
    def payload_mass(self) -> float:
        return self._integrator.payload_mass

    def set_payload_mass(self, payload_mass: float) -> None:
        """A pick or a place, effective from the next period; motor angles and rates are kept."""
        check_value("payload_mass", payload_mass, spec_of(InitialConditions, "payload_mass"))
        self._integrator.set_payload_mass(float(payload_mass))

    def lock_motor(self, motor: int, locked: bool) -> None:
        """A seized rotor (0 = micro, 1 = macro): from now its angle is held and its rate is 0
        at the end of every period (within a period the integrator does not know it)."""
        index = (BETA, THETA)[motor]
        if not locked:
            self._locked[motor] = None
        elif self._locked[motor] is None:
            self._locked[motor] = self._x[index]
        self._any_locked = self._locked != [None, None]

    @property
    def locked_motors(self) -> tuple[bool, bool]:
        return self._locked[0] is not None, self._locked[1] is not None

    def step(self, v_micro: float, v_macro: float) -> None:
        """Apply the two voltage commands [V] for one period, then take the next sample.

        One flat method, the rare cases aside: it runs every period, and in Python each call
        and attribute look-up saved here is a per cent of the period's cost."""
        h, x0 = self.period, self._x
        micro_amp, macro_amp = self.micro_amplifier, self.macro_amplifier
        # the bridges: clamp the commands; the current limits in force
        v_m = micro_amp.command(v_micro)
        v_M = macro_amp.command(v_macro)
        lim_m, lim_M = micro_amp.status.current_limit, macro_amp.status.current_limit
        fast = not (self._any_locked or micro_amp.status.tripped or macro_amp.status.tripped)
        if fast:
            x = self._integrator.step(x0, v_m, v_M, h)
            # the currents at both ends (inductive) and the quasi-static ones, V - k_b w over
            # R, the inductive current tends to: far from both limits, the step is the period
            kb_m, R_m, kb_M, R_M = self._electrics
            q0_m, q1_m = (v_m - kb_m * x0[BETA_RATE]) / R_m, (v_m - kb_m * x[BETA_RATE]) / R_m
            q0_M, q1_M = (v_M - kb_M * x0[THETA_RATE]) / R_M, (v_M - kb_M * x[THETA_RATE]) / R_M
            if self._inductive:
                i0_m, i0_M, i_m, i_M = x0[MICRO_CURRENT], x0[MACRO_CURRENT], x[4], x[5]
            else:
                i0_m, i0_M, i_m, i_M = q0_m, q0_M, q1_m, q1_M
            near_m, near_M = NEAR_SQUARE * lim_m * lim_m, NEAR_SQUARE * lim_M * lim_M
            fast = (  # (squares: a product costs less than a call of abs)
                q0_m * q0_m < near_m
                and q1_m * q1_m < near_m
                and i0_m * i0_m < near_m
                and i_m * i_m < near_m
                and q0_M * q0_M < near_M
                and q1_M * q1_M < near_M
                and i0_M * i0_M < near_M
                and i_M * i_M < near_M
            )
        else:
            x = None
        if fast:
            # booked from the currents at its ends, linear in between (squares again)
            cont, cont2 = self._continuous, self._continuous_square
            s0_m, s1_m, s0_M, s1_M = i0_m * i0_m, i_m * i_m, i0_M * i0_M, i_M * i_M
            peak_m = abs(i0_m) if s0_m > s1_m else abs(i_m)
            peak_M = abs(i0_M) if s0_M > s1_M else abs(i_M)
            above_m = h * time_share_above(i0_m, i_m, cont) if peak_m > cont else 0.0
            above_M = h * time_share_above(i0_M, i_M, cont) if peak_M > cont else 0.0
            half_h = 0.5 * h
            micro_amp.end_period(peak_m, above_m, half_h * (s0_m + s1_m), False, s1_m > cont2)
            macro_amp.end_period(peak_M, above_M, half_h * (s0_M + s1_M), False, s1_M > cont2)
            self._period_books = (peak_m, peak_M, above_m, above_M)
            self._end_currents = (i_m, i_M)
            sense_m, sense_M = v_m, v_M
        else:  # near a limit, a seized rotor or a tripped bridge: the limiter's period
            x, v_m, v_M, sense_m, sense_M = self._limited_period(x0, x, v_m, v_M, lim_m, lim_M)
            i_m, i_M = self._end_currents
        self._x = x
        self._applied = (v_m, v_M)
        self._commanded = (v_micro, v_macro)
        self.step_index += 1
        # the books: ratings and contacts; then the sample
        st = self.status
        kt_m, kt_M = self._torque_constants
        st.micro.book(x[BETA_RATE], kt_m * i_m, h)
        st.macro.book(x[THETA_RATE], kt_M * i_M, h)
        if self._in_contact or self._integrator.last_modes != (0, 0):
            self._book_contacts()
        self.feedback = self._sensors.sample(
            self.step_index * self.period_ns, x[BETA], x[THETA], sense_m, sense_M, i_m, i_M
        )

    def _limited_period(
        self,
        x0: list[float],
        free_step: list[float] | None,
        v_m: float,
        v_M: float,
        lim_m: float,
        lim_M: float,
    ) -> tuple[list[float], float, float, float, float]:
        """A period the limiter resolves (``free_step``: its single step, if there is one):
        the state, the mean applied voltages and the terminal voltages at its end."""
        micro_amp, macro_amp = self.micro_amplifier, self.macro_amplifier
        limits, limiter = (lim_m, lim_M), self._limiter
        if self._any_locked:
            x, books = self._step_locked(x0, (v_m, v_M), limits)
        else:
            trips = (micro_amp.status.tripped, macro_amp.status.tripped)
            x, books = limiter.resolved_period(x0, (v_m, v_M), limits, trips, free_step=free_step)
        micro, macro = books
        self._book_period(micro, macro)
        return x, micro.applied, macro.applied, micro.end_voltage, macro.end_voltage

    def _book_period(self, micro: MotorPeriod, macro: MotorPeriod) -> None:
        """Book a period the limiter resolved."""
        cont = self._continuous
        for amp, b in ((self.micro_amplifier, micro), (self.macro_amplifier, macro)):
            amp.end_period(
                b.peak, b.above, b.square_integral, b.limited, abs(b.end_current) > cont
            )
        self._period_books = (micro.peak, macro.peak, micro.above, macro.above)
        self._end_currents = (micro.end_current, macro.end_current)

    # --- outputs ----------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.step_index * self.period

    @property
    def stamp_ns(self) -> int:
        return self.step_index * self.period_ns

    @property
    def state(self) -> tuple[float, ...]:
        """The model state x (see ``dynamics``), a copy."""
        return tuple(self._x)

    @property
    def link_angle(self) -> float:
        return self._x[BETA] / self.params.transmission.micro_gear_ratio

    @property
    def nut_position(self) -> float:
        return self.params.transmission.nut_position(self._x[THETA])

    @property
    def ground_truth(self) -> GroundTruth:
        """The present sample's GroundTruth (analysis only): ``truth_sample`` and what follows
        from it, and the commands."""
        (beta, beta_rate, theta, theta_rate, i_m, i_M, m, v_m, v_M, lim_m, lim_M, *period) = (
            self.truth_sample
        )
        kg, lead, kG, link_torque_constant = self._truth_constants
        phi = beta / kg  # Transmission.link_angle and nut_position, written out
        a = lead * theta / kG
        return _new_ground_truth(
            (
                self.step_index * self.period_ns,
                phi,
                beta_rate / kg,
                a,
                lead * theta_rate / kG,
                beta,
                beta_rate,
                theta,
                theta_rate,
                i_m,
                i_M,
                link_torque_constant * i_m,
                self._integrator.model.spring_force_on_nut(phi, a),
                m,
                v_m,
                v_M,
                float(self._commanded[0]),
                float(self._commanded[1]),
                lim_m,
                lim_M,
                *period,
            )
        )

    @property
    def truth_sample(self) -> tuple[float, ...]:
        """The present sample's true numbers a recorder reads every period, the fields
        ``TRUTH_SAMPLE`` names in that order: the state, the currents, the payload, the applied
        voltages (means over the period), the current limits in force for the next period,
        and the period's peak |I|, time above the continuous current and the bridges'
        thermal RMS currents (``ground_truth`` builds on it; ``truth_columns``
        turns the samples of a run into the GroundTruth columns that follow from them)."""
        x = self._x
        v_m, v_M = self._applied
        i_m, i_M = self._end_currents
        peak_m, peak_M, above_m, above_M = self._period_books
        micro_amp, macro_amp = self.micro_amplifier, self.macro_amplifier
        return (
            x[BETA],
            x[BETA_RATE],
            x[THETA],
            x[THETA_RATE],
            i_m,
            i_M,
            self._integrator.payload_mass,
            v_m,
            v_M,
            micro_amp.status.current_limit,
            macro_amp.status.current_limit,
            peak_m,
            peak_M,
            above_m,
            above_M,
            micro_amp.thermal_current,
            macro_amp.thermal_current,
        )

    def truth_columns(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        """The GroundTruth columns of stacked ``truth_sample`` rows (N, 17), by field name:
        those of ``TRUTH_SAMPLE`` and the joint coordinates and link torque computed from them
        as ``ground_truth`` computes them, the same operations elementwise (IEEE arithmetic:
        the same numbers)."""
        cols = {name: samples[:, i] for i, name in enumerate(TRUTH_SAMPLE)}
        kg, lead, kG, link_torque_constant = self._truth_constants
        cols["link_angle"] = cols["micro_angle"] / kg
        cols["link_rate"] = cols["micro_rate"] / kg
        cols["nut_position"] = lead * cols["macro_angle"] / kG
        cols["nut_rate"] = lead * cols["macro_rate"] / kG
        cols["micro_link_torque"] = link_torque_constant * cols["micro_current"]
        return cols

    # --- internals ----------------------------------------------------------------------
    def _step_locked(
        self, x0: list[float], commands: tuple[float, float], limits: tuple[float, float]
    ) -> tuple[list[float], list[MotorPeriod]]:
        """A period with a seized rotor. The integrator does not know a rotor is held: a locked
        motor's current follows its own stall law (no back-EMF, ``stalled_period``), a free
        motor's the limiter as usual; then the held angles and the stall currents are
        imposed."""
        limiter = self._limiter
        trips = (self.micro_amplifier.status.tripped, self.macro_amplifier.status.tripped)
        free = (self._locked[0] is None, self._locked[1] is None)
        stalls = {}
        for motor in (0, 1):
            if not free[motor]:
                i0 = x0[(MICRO_CURRENT, MACRO_CURRENT)[motor]] if self._inductive else 0.0
                stalls[motor] = limiter.stalled_period(
                    motor, i0, commands[motor], limits[motor], trips[motor]
                )
        # (the seized motor's input: its stall's mean voltage, so the integrator's view of it
        # inside the period stays near the limited one; its end state is replaced below)
        inputs = tuple(stalls[m].applied if m in stalls else commands[m] for m in (0, 1))
        x, books = limiter.resolved_period(x0, inputs, limits, trips, free)
        for motor, book in stalls.items():
            books[motor] = book
        return self._hold_locked(x, books), books

    def _hold_locked(self, x: list[float], books: list[MotorPeriod]) -> list[float]:
        """A locked rotor: angle held, rate 0, and (inductive) its current the stalled one:
        no back-EMF, so the back-EMF velocity the amplifier measures is near 0."""
        x = list(x)
        states = ((BETA, BETA_RATE, MICRO_CURRENT), (THETA, THETA_RATE, MACRO_CURRENT))
        for motor, (angle, rate, current) in enumerate(states):
            held = self._locked[motor]
            if held is None:
                continue
            x[angle], x[rate] = held, 0.0
            if self._inductive:
                x[current] = books[motor].end_current
        return x

    def _currents(self, x: list[float], v_m: float, v_M: float) -> tuple[float, float]:
        if self._inductive:
            return x[MICRO_CURRENT], x[MACRO_CURRENT]
        kb_m, R_m, kb_M, R_M = self._electrics
        return (v_m - kb_m * x[BETA_RATE]) / R_m, (v_M - kb_M * x[THETA_RATE]) / R_M

    def _book_contacts(self) -> None:
        """The contact flags and times of the period that just ended (called while in contact
        and once after: out of contact nothing changes)."""
        link, nut = self._integrator.last_modes
        c, h = self.status.contacts, self.period
        c.link_contact, c.nut_contact = link != 0, nut != 0
        if link:
            c.link_contact_time += h
        if nut:
            c.nut_contact_time += h
        self._in_contact = link != 0 or nut != 0
