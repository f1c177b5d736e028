"""The emulated joint: mechanics + electrics + amplifiers + sensors, stepped per control period.

    JointPlant(params, initial, seed)
        .feedback        MotorFeedback of the present sample (what controllers may read)
        .ground_truth    GroundTruth of the present sample (analysis only)
        .step(V_m, V_M)  hold the two voltage commands for one period T, then sample
        .set_payload_mass(m)   a pick or place: the state does not jump

Each period: the bridges clamp the commands (NaN -> 0 V); the integrator advances the state
with those voltages; if a current ends the period beyond the bridge's limit, the applied
voltage is lowered to the value at which it ends exactly at the limit (Newton on the
integrator's exact voltage-to-current gain; in the quasi-static model the current at the start
of the period is bounded too), and the period is integrated again. Then the surge budgets are
booked and the sensors sampled. ROS-free; the node in ``plant_node.py`` wraps it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from mm_msgs_py.messages import GroundTruth, MotorFeedback
from mm_msgs_py.validation import ParameterError, check_value, spec_of
from mm_sim.model.amplifier import HBridge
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
)
# A GroundTruth from its 20 fields in order, skipping the NamedTuple's keyword parsing
_new_ground_truth = partial(tuple.__new__, GroundTruth)
LIMIT_ITERATIONS = 4
LIMIT_RTOL = 1e-9  # a current this close to the limit counts as at the limit
# A limited period ends just inside the limit, never a rounding error above it: a current
# read as 3.0000000001 A would be a run above the continuous limit to anyone checking.
_OVER_LIMIT = 1.0
_LIMIT_TARGET = 1.0 - LIMIT_RTOL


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
        v_m = clamped_m = micro_amp.command(v_micro)
        v_M = clamped_M = macro_amp.command(v_macro)
        lim_m, lim_M = micro_amp.status.current_limit, macro_amp.status.current_limit
        # the period (again if a current ends it beyond its limit), then any seized rotor
        if self._any_locked:
            x, v_m, v_M, i_m, i_M = self._step_locked(x0, v_m, v_M, lim_m, lim_M)
        elif self._inductive:
            x = self._integrator.step(x0, v_m, v_M, h)
            i_m, i_M = x[MICRO_CURRENT], x[MACRO_CURRENT]
        else:  # the algebraic current jumps with V: bound it at the start too
            kb_m, R_m, kb_M, R_M = self._electrics
            v_m = _bound(v_m, kb_m * x0[BETA_RATE], R_m * lim_m)
            v_M = _bound(v_M, kb_M * x0[THETA_RATE], R_M * lim_M)
            x = self._integrator.step(x0, v_m, v_M, h)
            i_m = (v_m - kb_m * x[BETA_RATE]) / R_m  # = self._currents, inline
            i_M = (v_M - kb_M * x[THETA_RATE]) / R_M
        if abs(i_m) > lim_m * _OVER_LIMIT or abs(i_M) > lim_M * _OVER_LIMIT:
            x, v_m, v_M, i_m, i_M = self._limit_currents(x0, x, v_m, v_M, i_m, i_M)
        self._x = x
        self._applied = (v_m, v_M)
        self._commanded = (v_micro, v_macro)
        self.step_index += 1
        # the books: surge budgets, ratings and contacts; then the sample
        micro_amp.end_period(i_m, v_m != clamped_m)
        macro_amp.end_period(i_M, v_M != clamped_M)
        st = self.status
        kt_m, kt_M = self._torque_constants
        st.micro.book(x[BETA_RATE], kt_m * i_m, h)
        st.macro.book(x[THETA_RATE], kt_M * i_M, h)
        if self._in_contact or self._integrator.last_modes != (0, 0):
            self._book_contacts()
        self.feedback = self._sensors.sample(
            self.step_index * self.period_ns, x[BETA], x[THETA], v_m, v_M, i_m, i_M
        )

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
        beta, beta_rate, theta, theta_rate, i_m, i_M, m, v_m, v_M, lim_m, lim_M = self.truth_sample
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
            )
        )

    @property
    def truth_sample(self) -> tuple[float, ...]:
        """The present sample's true numbers a recorder reads every period, the fields
        ``TRUTH_SAMPLE`` names in that order: the state, the currents, the payload, the applied
        voltages and the current limits (``ground_truth`` builds on it; ``truth_columns``
        turns the samples of a run into the GroundTruth columns that follow from them)."""
        x = self._x
        v_m, v_M = self._applied
        if self._inductive:
            i_m, i_M = x[MICRO_CURRENT], x[MACRO_CURRENT]
        else:  # = self._currents, inline
            kb_m, R_m, kb_M, R_M = self._electrics
            i_m = (v_m - kb_m * x[BETA_RATE]) / R_m
            i_M = (v_M - kb_M * x[THETA_RATE]) / R_M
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
            self.micro_amplifier.status.current_limit,
            self.macro_amplifier.status.current_limit,
        )

    def truth_columns(self, samples: np.ndarray) -> dict[str, np.ndarray]:
        """The GroundTruth columns of stacked ``truth_sample`` rows (N, 11), by field name:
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
        self, x0: list[float], v_m: float, v_M: float, lim_m: float, lim_M: float
    ) -> tuple[list[float], float, float, float, float]:
        """A period with a seized rotor. The integrator does not know a rotor is held, so its
        current is not the stalled motor's: a locked motor's voltage is bounded first by its
        own stall law (no back-EMF), then a free motor's by the integrator as usual, then the
        held angles and the stall currents are imposed (x, v_m, v_M, i_m, i_M)."""
        volts, limits = [v_m, v_M], (lim_m, lim_M)
        kb_R = self._electrics
        for motor in (0, 1):
            if self._locked[motor] is not None:
                volts[motor] = self._stall_bounded(x0, motor, volts[motor], limits[motor])
            elif not self._inductive:  # a free motor's algebraic current, bounded at the start
                kb, R = kb_R[2 * motor], kb_R[2 * motor + 1]
                rate = x0[(BETA_RATE, THETA_RATE)[motor]]
                volts[motor] = _bound(volts[motor], kb * rate, R * limits[motor])
        x = self._integrator.step(x0, volts[0], volts[1], self.period)
        i_m, i_M = self._currents(x, *volts)
        # only a free motor's integrated current is its real one (a held one's is set below)
        over_m = self._locked[0] is None and abs(i_m) > lim_m * _OVER_LIMIT
        over_M = self._locked[1] is None and abs(i_M) > lim_M * _OVER_LIMIT
        if over_m or over_M:
            x, volts[0], volts[1], i_m, i_M = self._limit_currents(
                x0, x, volts[0], volts[1], i_m, i_M, (over_m, over_M)
            )
        x = self._hold_locked(x0, x, (volts[0], volts[1]))
        i_m, i_M = self._currents(x, *volts)
        return x, volts[0], volts[1], i_m, i_M

    def _stall_bounded(self, x0: list[float], motor: int, v: float, lim: float) -> float:
        """v bounded so that a stalled motor's current ends the period within +-lim.

        Stalled, I(h) = V/R (1 - e) + I0 e with e = exp(-h R/L) (inductive), or I = V/R
        (quasi-static, e = 0): increasing in V, so the bound is an interval of V."""
        m = self.params.micro if motor == 0 else self.params.macro
        i0, decay = 0.0, 0.0
        if self._inductive:
            i0 = x0[(MICRO_CURRENT, MACRO_CURRENT)[motor]]
            decay = math.exp(-self.period / m.electrical_time_constant)
        scale = m.resistance / (1.0 - decay)
        lim *= _LIMIT_TARGET
        return min(max(v, scale * (-lim - i0 * decay)), scale * (lim - i0 * decay))

    def _hold_locked(
        self, x0: list[float], x: list[float], volts: tuple[float, float]
    ) -> list[float]:
        """A locked rotor: angle held, rate 0, and (inductive) its current as a stalled motor's
        over the period, I = V/R + (I0 - V/R) e^{-h R/L}: no back-EMF, so the back-EMF
        velocity the amplifier measures is (V - R I)/k_b = L I'/k_b, near 0."""
        x = list(x)
        motors = (self.params.micro, self.params.macro)
        states = ((BETA, BETA_RATE, MICRO_CURRENT), (THETA, THETA_RATE, MACRO_CURRENT))
        for motor, (angle, rate, current) in enumerate(states):
            held = self._locked[motor]
            if held is None:
                continue
            x[angle], x[rate] = held, 0.0
            if self._inductive:
                m, v = motors[motor], volts[motor]
                stall = v / m.resistance
                decay = math.exp(-self.period / m.electrical_time_constant)
                x[current] = stall + (x0[current] - stall) * decay
        return x

    def _currents(self, x: list[float], v_m: float, v_M: float) -> tuple[float, float]:
        if self._inductive:
            return x[MICRO_CURRENT], x[MACRO_CURRENT]
        kb_m, R_m, kb_M, R_M = self._electrics
        return (v_m - kb_m * x[BETA_RATE]) / R_m, (v_M - kb_M * x[THETA_RATE]) / R_M

    def _limit_currents(
        self,
        x0: list[float],
        x: list[float],
        v_m: float,
        v_M: float,
        i_m: float,
        i_M: float,
        free: tuple[bool, bool] = (True, True),
    ) -> tuple[list[float], float, float, float, float]:
        """A current ended the period beyond its limit: lower that voltage and integrate the
        period again, until both end within the limits (x, v_m, v_M, i_m, i_M). Only the
        motors in ``free`` are limited here (a seized one is bounded by ``_stall_bounded``)."""
        h = self.period
        lim_m = self.micro_amplifier.status.current_limit
        lim_M = self.macro_amplifier.status.current_limit
        for _ in range(LIMIT_ITERATIONS):
            over_m = free[0] and abs(i_m) > lim_m * _OVER_LIMIT
            over_M = free[1] and abs(i_M) > lim_M * _OVER_LIMIT
            if not (over_m or over_M):
                break
            if over_m:
                v_m = self._limited_voltage(x0, 0, v_m, i_m, lim_m)
            if over_M:
                v_M = self._limited_voltage(x0, 1, v_M, i_M, lim_M)
            x = self._integrator.step(x0, v_m, v_M, h)
            i_m, i_M = self._currents(x, v_m, v_M)
        return x, v_m, v_M, i_m, i_M

    def _limited_voltage(
        self, x0: list[float], motor: int, v: float, i: float, lim: float
    ) -> float:
        """The voltage at which the current ends the period at +-lim (one Newton step)."""
        p, h = self.params, self.period
        m = p.micro if motor == 0 else p.macro
        if p.inductive:
            gain = self._integrator.voltage_sensitivity(
                x0, h, (MICRO_CURRENT, MACRO_CURRENT)[motor], motor
            )
        else:  # I = (V - k_b w) / R
            dw = self._integrator.voltage_sensitivity(x0, h, (BETA_RATE, THETA_RATE)[motor], motor)
            gain = (1.0 - m.back_emf_constant * dw) / m.resistance
        if gain <= 0.0:
            raise ParameterError(f"non-positive voltage-to-current gain {gain} (motor {motor})")
        v_new = v + (math.copysign(lim * _LIMIT_TARGET, i) - i) / gain
        v_max = p.amplifier.max_voltage
        return min(max(v_new, -v_max), v_max)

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


def _bound(v: float, center: float, half_width: float) -> float:
    """v clamped to center +- half_width (comparisons: cheaper than min(max()) per period)."""
    if v > center + half_width:
        return center + half_width
    if v < center - half_width:
        return center - half_width
    return v
