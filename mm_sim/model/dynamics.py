"""The joint's equations of motion (report eq. 2-1 .. 2-4): the reference ``derivatives``.

Motor-side coordinates q = [beta, theta], beta = k_g phi, theta = k_G a / n, n = p / 2 pi:

    (J_m + m l^2/k_g^2) beta'' + B_m beta' + f_m(beta') + (1/k_g)(k a r - m g l) sin(phi)
                                                                    = k_i I_m + tau_l/k_g
    J_M theta''  + B_M theta' + f_M(theta') + (n/k_G) k (a - r cos(phi)) = k_I I_M + F_n n/k_G
    L_m I_m' + R_m I_m = V_m - k_b beta'          L_M I_M' + R_M I_M = V_M - k_B theta'

f(w) = tau_c tanh(w / omega_eps) is each motor's Coulomb friction at its shaft (``MotorParams``
``coulomb_friction``, ``friction_smoothing_speed``; tau_c = 0 by default, the report's model),
smoothed over |w| ~ omega_eps so that the equations stay an ODE. Acting on the motor shaft as
the viscous term does, it reaches the link through the k_g:1 gear and the nut through the
lead screw. A load torque tau below tau_c is not held rigidly: the shaft creeps at
w = omega_eps atanh(tau / tau_c) (B w and the back-EMF braking neglected), so a small omega_eps
makes a nearly rigid hold. tau_l and F_n are the hard-stop contacts (zero inside the travel):
linear spring-dampers -K (x - x_stop) - D x' past a stop. With L = 0 (``quasi_static``) the
currents are algebraic, I = (V - k_b q') / R, which gives the report's eq. 2-4.

State layout: x = [beta, beta', theta, theta', I_m, I_M] (inductive) or the first four
(quasi_static); u = applied voltages [V_m, V_M]. ``JointModel`` holds the derived constants of
one (parameters, payload mass) pair; it is the specification that the fast integrator in
``integrator.py`` is tested against, written for clarity rather than speed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mm_sim.model.params import MotorParams, PlantParams

BETA, BETA_RATE, THETA, THETA_RATE, MICRO_CURRENT, MACRO_CURRENT = range(6)


def state_size(params: PlantParams) -> int:
    return 6 if params.inductive else 4


@dataclass(frozen=True)
class JointModel:
    """Derived constants of the joint for one payload mass, and its equations."""

    params: PlantParams
    payload_mass: float
    micro_inertia: float  # J = J_m + m l^2 / k_g^2 [kg m^2], motor side
    link_contact_damping: float  # D_l = 2 zeta sqrt(K_l J k_g^2) [N m s/rad]
    nut_contact_damping: float  # D_n = 2 zeta sqrt(K_n J_M (k_G/n)^2) [N s/m]

    @classmethod
    def from_params(cls, params: PlantParams, payload_mass: float) -> JointModel:
        tr, st = params.transmission, params.stops
        kg = tr.micro_gear_ratio
        J = params.micro.rotor_inertia + payload_mass * params.link.link_length**2 / kg**2
        nut_mass = params.macro.rotor_inertia * (tr.macro_gear_ratio / tr.screw_lead) ** 2
        zeta = st.damping_ratio
        return cls(
            params=params,
            payload_mass=payload_mass,
            micro_inertia=J,
            link_contact_damping=2.0 * zeta * math.sqrt(st.link_stiffness * J * kg * kg),
            nut_contact_damping=2.0 * zeta * math.sqrt(st.nut_stiffness * nut_mass),
        )

    # --- kinematics ----------------------------------------------------------------------
    def link_angle(self, x: Sequence[float]) -> float:
        return x[BETA] / self.params.transmission.micro_gear_ratio

    def nut_position(self, x: Sequence[float]) -> float:
        tr = self.params.transmission
        return tr.screw_lead * x[THETA] / tr.macro_gear_ratio

    def currents(self, x: Sequence[float], u: Sequence[float]) -> tuple[float, float]:
        """Motor currents [A]: states (inductive) or I = (V - k_b q') / R (quasi_static)."""
        if self.params.inductive:
            return float(x[MICRO_CURRENT]), float(x[MACRO_CURRENT])
        mi, ma = self.params.micro, self.params.macro
        return (
            (u[0] - mi.back_emf_constant * x[BETA_RATE]) / mi.resistance,
            (u[1] - ma.back_emf_constant * x[THETA_RATE]) / ma.resistance,
        )

    def link_contact_torque(self, phi: float, phi_rate: float) -> float:
        """tau_l [N m] on the link from the link stops."""
        st = self.params.stops
        stop = st.link_min if phi < st.link_min else (st.link_max if phi > st.link_max else phi)
        if stop == phi:
            return 0.0
        return -st.link_stiffness * (phi - stop) - self.link_contact_damping * phi_rate

    def nut_contact_force(self, a: float, a_rate: float) -> float:
        """F_n [N] along the screw from the ends of the nut travel."""
        st = self.params.stops
        stop = st.nut_min if a < st.nut_min else (st.nut_max if a > st.nut_max else a)
        if stop == a:
            return 0.0
        return -st.nut_stiffness * (a - stop) - self.nut_contact_damping * a_rate

    @staticmethod
    def friction_torque(motor: MotorParams, rate: float) -> float:
        """f(w) = tau_c tanh(w / omega_eps) [N m]: the motor's Coulomb friction at its shaft
        (opposing w; exactly 0.0 without friction, so the default model is the report's)."""
        if motor.coulomb_friction == 0.0:
            return 0.0
        return motor.coulomb_friction * math.tanh(rate / motor.friction_smoothing_speed)

    def spring_force_on_nut(self, phi: float, a: float) -> float:
        """k (a - r cos phi) [N]: the spring's pull on the nut along the screw."""
        lk = self.params.link
        return lk.spring_stiffness * (a - lk.spring_radius * math.cos(phi))

    # --- equations ----------------------------------------------------------------------
    def derivatives(self, t: float, x: Sequence[float], u: Sequence[float]) -> np.ndarray:
        """dx/dt for applied voltages u = [V_m, V_M] (time-invariant: t is unused)."""
        del t
        p = self.params
        lk, tr, mi, ma = p.link, p.transmission, p.micro, p.macro
        kg, kG, n = tr.micro_gear_ratio, tr.macro_gear_ratio, tr.screw_lead
        wm, wM = x[BETA_RATE], x[THETA_RATE]
        phi, a = self.link_angle(x), self.nut_position(x)
        i_m, i_M = self.currents(x, u)
        m = self.payload_mass

        unbalance = lk.spring_stiffness * a * lk.spring_radius - m * lk.gravity * lk.link_length
        tau_link = self.link_contact_torque(phi, wm / kg)
        wm_dot = (
            -mi.viscous_damping * wm
            - self.friction_torque(mi, wm)
            - unbalance * math.sin(phi) / kg
            + mi.torque_constant * i_m
            + tau_link / kg
        ) / self.micro_inertia
        f_nut = self.nut_contact_force(a, n * wM / kG)
        wM_dot = (
            -ma.viscous_damping * wM
            - self.friction_torque(ma, wM)
            - (n / kG) * self.spring_force_on_nut(phi, a)
            + ma.torque_constant * i_M
            + f_nut * n / kG
        ) / ma.rotor_inertia
        if not p.inductive:
            return np.array((wm, wm_dot, wM, wM_dot))
        di_m = (u[0] - mi.resistance * i_m - mi.back_emf_constant * wm) / mi.inductance
        di_M = (u[1] - ma.resistance * i_M - ma.back_emf_constant * wM) / ma.inductance
        return np.array((wm, wm_dot, wM, wM_dot, di_m, di_M))

    # --- energy ----------------------------------------------------------------------
    def stored_energy(self, x: Sequence[float]) -> float:
        """Kinetic + magnetic + spring + gravity + contact energy [J]."""
        p, st = self.params, self.params.stops
        lk = p.link
        phi, a = self.link_angle(x), self.nut_position(x)
        energy = 0.5 * self.micro_inertia * x[BETA_RATE] ** 2
        energy += 0.5 * p.macro.rotor_inertia * x[THETA_RATE] ** 2
        if p.inductive:
            energy += 0.5 * p.micro.inductance * x[MICRO_CURRENT] ** 2
            energy += 0.5 * p.macro.inductance * x[MACRO_CURRENT] ** 2
        r = lk.spring_radius
        energy += 0.5 * lk.spring_stiffness * (r * r + a * a - 2.0 * a * r * math.cos(phi))
        energy += self.payload_mass * lk.gravity * lk.link_length * math.cos(phi)
        pen_l = phi - min(max(phi, st.link_min), st.link_max)
        pen_n = a - min(max(a, st.nut_min), st.nut_max)
        energy += 0.5 * (st.link_stiffness * pen_l**2 + st.nut_stiffness * pen_n**2)
        return energy

    def power_flows(self, x: Sequence[float], u: Sequence[float]) -> tuple[float, float, float]:
        """(electrical power in, copper loss, viscous + friction + contact-damping loss) [W]."""
        p, st, tr = self.params, self.params.stops, self.params.transmission
        i_m, i_M = self.currents(x, u)
        p_in = u[0] * i_m + u[1] * i_M
        copper = p.micro.resistance * i_m**2 + p.macro.resistance * i_M**2
        damping = p.micro.viscous_damping * x[BETA_RATE] ** 2
        damping += p.macro.viscous_damping * x[THETA_RATE] ** 2
        damping += self.friction_torque(p.micro, x[BETA_RATE]) * x[BETA_RATE]  # f(w) w >= 0
        damping += self.friction_torque(p.macro, x[THETA_RATE]) * x[THETA_RATE]
        phi, a = self.link_angle(x), self.nut_position(x)
        if not st.link_min <= phi <= st.link_max:
            damping += self.link_contact_damping * (x[BETA_RATE] / tr.micro_gear_ratio) ** 2
        if not st.nut_min <= a <= st.nut_max:
            damping += (
                self.nut_contact_damping
                * (tr.screw_lead * x[THETA_RATE] / tr.macro_gear_ratio) ** 2
            )
        return p_in, copper, damping


def derivatives(
    t: float, x: Sequence[float], u: Sequence[float], params: PlantParams, payload_mass: float
) -> np.ndarray:
    """dx/dt of the joint (builds a JointModel each call: prefer ``JointModel.derivatives``)."""
    return JointModel.from_params(params, payload_mass).derivatives(t, x, u)
