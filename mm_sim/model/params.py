"""Plant parameters: frozen dataclasses in SI units, every field with its unit and valid range.

Defaults are the report's tables 5-1, 5-2 and 5-3 and section 2-3-1 (Delft robot arm, joint 4).
A value of the wrong type or outside its range raises ``ParameterError`` naming the field, the
value and the range (see ``mm_msgs_py.validation``). ``describe(LinkParams)`` etc. render the
tables for documentation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError, Validated, quantity

ELECTRICAL_MODELS = ("inductive", "quasi_static")


@dataclass(frozen=True)
class LinkParams(Validated):
    """The link, its payload arm and the balancing spring (report table 5-1)."""

    spring_stiffness: float = quantity(568.0, "N/m", 1.0, 1e5, "k: zero-free-length spring")
    spring_radius: float = quantity(0.075, "m", 1e-3, 1.0, "r: spring attachment on the link")
    link_length: float = quantity(0.4, "m", 1e-2, 5.0, "l: distance of the payload")
    gravity: float = quantity(9.8, "m/s^2", 0.0, 20.0, "g")

    def balance_point(self, payload_mass: float) -> float:
        """a* = m g l / (k r) [m]: the nut position at which the spring cancels gravity."""
        return (
            payload_mass
            * self.gravity
            * self.link_length
            / (self.spring_stiffness * self.spring_radius)
        )


@dataclass(frozen=True)
class MotorParams(Validated):
    """A brushed DC motor (report table 5-2, section 2-3-1). Defaults: the micro motor."""

    resistance: float = quantity(21.0, "ohm", 1e-3, 1e3, "R: armature resistance")
    inductance: float = quantity(0.00137, "H", 0.0, 1.0, "L: armature inductance")
    rotor_inertia: float = quantity(4.13e-7, "kg m^2", 1e-10, 1e-2, "J: rotor inertia")
    viscous_damping: float = quantity(5.8e-6, "N m s/rad", 0.0, 1e-2, "B: viscous damping")
    torque_constant: float = quantity(0.0212, "N m/A", 1e-4, 10.0, "k_i: torque constant")
    back_emf_constant: float = quantity(0.0212, "V s/rad", 1e-4, 10.0, "k_b: back-EMF constant")
    rated_speed: float = quantity(1026.0, "rad/s", 1.0, 1e5, "max. motor speed (a rating)")
    rated_torque: float = quantity(0.00697, "N m", 1e-6, 100.0, "max. continuous torque")
    # Coulomb friction at the shaft, smoothed so the model stays an ODE (see dynamics.py):
    # torque loss B w + tau_c tanh(w / omega_eps). 0 = the report's frictionless motor.
    coulomb_friction: float = quantity(
        0.0, "N m", 0.0, 1.0, "tau_c: Coulomb friction torque at the motor shaft"
    )
    friction_smoothing_speed: float = quantity(
        1.0, "rad/s", 1e-4, 1e3, "omega_eps: speed over which the friction's sign is smoothed"
    )

    @property
    def electrical_time_constant(self) -> float:
        """L / R [s]."""
        return self.inductance / self.resistance


MICRO_MOTOR = MotorParams()
MACRO_MOTOR = MotorParams(
    resistance=0.605,
    inductance=0.000191,
    rotor_inertia=79.2e-7,
    viscous_damping=5.8e-6,
    torque_constant=0.0292,
    back_emf_constant=0.0292,
    rated_speed=1256.0,
    rated_torque=0.0933,
)


@dataclass(frozen=True)
class HardStops(Validated):
    """Mechanical end stops, modelled as stiff linear spring-damper contacts.

    Contact torque on the link past a stop: -K_l (phi - phi_stop) - D_l phi', with
    D_l = 2 zeta sqrt(K_l J_link); likewise for the nut with the macro rotor's inertia seen at the
    nut. The stiffness keeps the penetration under about 1 mrad / 0.1 mm at full motor effort.
    """

    link_min: float = quantity(math.radians(10.0), "rad", 0.0, math.pi, "lower link stop")
    link_max: float = quantity(math.radians(170.0), "rad", 0.0, math.pi, "upper link stop")
    nut_min: float = quantity(0.01, "m", 0.0, 1.0, "lower end of nut travel")
    nut_max: float = quantity(0.25, "m", 0.0, 1.0, "upper end of nut travel")
    link_stiffness: float = quantity(1e5, "N m/rad", 1e2, 1e8, "K_l: link stop stiffness")
    nut_stiffness: float = quantity(1e7, "N/m", 1e3, 1e9, "K_n: nut stop stiffness")
    damping_ratio: float = quantity(1.0, "-", 0.0, 10.0, "zeta of the contact")

    def check_consistency(self) -> None:
        if not self.link_min < self.link_max:
            raise ParameterError(
                f"HardStops: link_min = {self.link_min} rad must be below link_max = "
                f"{self.link_max} rad"
            )
        if not self.nut_min < self.nut_max:
            raise ParameterError(
                f"HardStops: nut_min = {self.nut_min} m must be below nut_max = {self.nut_max} m"
            )


@dataclass(frozen=True)
class AmplifierParams(Validated):
    """Voltage-mode H-bridge with an analogue current limit (report section 2-3-1, table 5-3).

    The limit acts continuously: while the commanded voltage would drive |I| past the limit in
    force, the bridge holds |I| at it, V = R I_lim + k_b w(t) (so L I' = 0), and gives the
    command back as soon as it would lower |I| (``JointPlant`` integrates both phases inside
    a period). The limit in force is chosen per period:

    * surge budget: up to ``surge_current`` while the budget lasts. The budget (full =
      ``surge_duration`` seconds) drains at 1 s/s for the time |I| > continuous_current and
      refills at surge_duration / surge_recovery_time s/s for the rest. When less than one
      control period of budget is left, the limit falls to ``continuous_current`` and stays
      there until the budget is full again (hysteresis). The report gives the 6 A for 0.2 s;
      the 2 s recovery is this model's choice, not the report's: it only spaces the surges,
      the RMS rating is the thermal budget's.
    * thermal (I^2 t) budget: the RMS estimate I_th, I_th^2' = (I^2 - I_th^2) / tau_th, may not
      pass ``continuous_current`` (the RMS rating): when it reaches it the limit falls to
      ``continuous_current`` until I_th^2 is back below ``thermal_reset_level`` times
      continuous_current^2. The default tau_th, 0.7 s, is derived: from cold, at
      surge_current, I_th reaches the rating after tau_th ln(I_s^2 / (I_s^2 - I_c^2)) = 0.2 s,
      the surge duration. 0 switches the thermal budget off.
    """

    max_voltage: float = quantity(27.5, "V", 0.1, 1e3, "supply: output clamped to +-max")
    continuous_current: float = quantity(3.0, "A", 1e-3, 100.0, "max. continuous current")
    surge_current: float = quantity(6.0, "A", 1e-3, 200.0, "max. surge current")
    surge_duration: float = quantity(0.2, "s", 0.0, 10.0, "longest surge")
    surge_recovery_time: float = quantity(2.0, "s", 1e-3, 1e3, "time to refill an empty budget")
    thermal_time_constant: float = quantity(
        0.7, "s", 0.0, 1e4, "tau_th of the I^2 t (RMS) estimate; 0 = no thermal budget"
    )
    thermal_reset_level: float = quantity(
        0.8, "", 0.0, 1.0, "surge allowed again below this share of the rated I^2"
    )
    overcurrent_trip_current: float = quantity(
        0.0, "A", 0.0, 1e3, "a period whose peak |I| passes this trips the bridge; 0 = never"
    )

    def check_consistency(self) -> None:
        if self.surge_current < self.continuous_current:
            raise ParameterError(
                f"AmplifierParams: surge_current = {self.surge_current} A must be at least "
                f"continuous_current = {self.continuous_current} A"
            )


@dataclass(frozen=True)
class SensorParams(Validated):
    """What the amplifier measures besides the encoders (counts_per_turn is in Transmission).

    Back-EMF velocity = (V_applied - R I) / k_b + noise, then a first-order low-pass with time
    constant ``velocity_filter_time_constant`` (0 = no filter). Noise is seeded Gaussian.
    """

    back_emf_noise_std: float = quantity(0.02, "V", 0.0, 10.0, "noise on the back-EMF voltage")
    velocity_filter_time_constant: float = quantity(
        0.002, "s", 0.0, 1.0, "first-order filter of the back-EMF velocity"
    )
    current_noise_std: float = quantity(0.005, "A", 0.0, 10.0, "noise on the measured current")


@dataclass(frozen=True)
class PlantParams(Validated):
    """Everything that defines the emulated joint except its state and the payload mass."""

    electrical_model: str = "inductive"
    control_period: float = quantity(0.001, "s", 1e-5, 0.1, "T: sample and command period")
    link: LinkParams = field(default_factory=LinkParams)
    micro: MotorParams = MICRO_MOTOR
    macro: MotorParams = MACRO_MOTOR
    transmission: Transmission = field(default_factory=Transmission)
    stops: HardStops = field(default_factory=HardStops)
    amplifier: AmplifierParams = field(default_factory=AmplifierParams)
    sensors: SensorParams = field(default_factory=SensorParams)

    def check_consistency(self) -> None:
        if self.electrical_model not in ELECTRICAL_MODELS:
            raise ParameterError(
                f"PlantParams.electrical_model = {self.electrical_model!r} is not one of "
                f"{ELECTRICAL_MODELS}"
            )
        if self.electrical_model == "inductive":
            for name, motor in (("micro", self.micro), ("macro", self.macro)):
                if motor.inductance <= 0.0:
                    raise ParameterError(
                        f"PlantParams.{name}.inductance = {motor.inductance} H must be > 0 for "
                        "the inductive model (use electrical_model='quasi_static' for L = 0)"
                    )
        period_ns = self.control_period * 1e9
        if abs(period_ns - round(period_ns)) > 1e-6:
            raise ParameterError(
                f"PlantParams.control_period = {self.control_period} s must be a whole number "
                "of nanoseconds"
            )

    @property
    def control_period_ns(self) -> int:
        return round(self.control_period * 1e9)

    @property
    def inductive(self) -> bool:
        return self.electrical_model == "inductive"


@dataclass(frozen=True)
class InitialConditions(Validated):
    """Where the joint starts. Motor currents start at zero."""

    link_angle: float = quantity(math.pi / 2, "rad", 0.0, math.pi, "phi(0)")
    nut_position: float = quantity(0.184, "m", 0.0, 1.0, "a(0)")
    payload_mass: float = quantity(2.0, "kg", 0.0, 5.0, "m(0): true payload")
    link_rate: float = quantity(0.0, "rad/s", -10.0, 10.0, "phi'(0)")
    nut_rate: float = quantity(0.0, "m/s", -1.0, 1.0, "a'(0)")


PAYLOAD_MASS_RANGE = (0.0, 5.0)  # kg the plant accepts (the controllers assume 0.35..2)
