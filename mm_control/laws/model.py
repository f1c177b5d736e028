"""The controllers' nominal model: the joint in the quasi-static voltage form (report eq. 2-4).

With the inductances neglected (L/R = 65 us and 316 us, far below the 1 ms control period and
the mechanical time constants), the electrical equation I = (V - k_b q') / R substituted into
the mechanics gives, on q = [beta, theta] (motor side, report eq. 4-1):

    M(m) q'' + C q' + G(q, m) = V

    M = diag( R_m/k_i (J_m + m l^2/k_g^2),   R_M J_M / k_I )                         [V s^2/rad]
    C = diag( R_m B_m/k_i + k_b,              R_M B_M / k_I + k_B )                   [V s/rad]
    G = [ R_m/(k_i k_g) (k a r - m g l) sin(phi),   R_M n/(k_I k_G) k (a - r cos(phi)) ]  [V]

    phi = beta / k_g,   a = n theta / k_G,   n = p / 2 pi

Only the micro row depends on the payload m, and it does so linearly:

    V_m = V_m(m = 0) + m Y,   Y = dV_m/dm = R_m/k_i (l^2/k_g^2 beta'' - g l/k_g sin(phi))  [V/kg]

``Y`` is the regressor both payload estimators use. The constants come from a ``PlantParams``
(by default the report's tables 5-1/5-2): the controllers' belief about the hardware, which a
test may make differ from the emulated plant's.
"""

from __future__ import annotations

import math

from mm_sim.model.params import PlantParams


class VoltageModel:
    """M(m), C, G(q, m) of eq. 4-1 and the payload regressor Y, from nominal parameters."""

    def __init__(self, params: PlantParams | None = None) -> None:
        self.params = p = params or PlantParams()
        lk, tr, mi, ma = p.link, p.transmission, p.micro, p.macro
        self.kg = tr.micro_gear_ratio
        self.kG = tr.macro_gear_ratio
        self.n = tr.screw_lead
        self.k = lk.spring_stiffness
        self.r = lk.spring_radius
        self.l = lk.link_length
        self.g = lk.gravity
        self.max_voltage = p.amplifier.max_voltage
        self.nut_min = p.stops.nut_min
        self.nut_max = p.stops.nut_max
        # micro row: V per (motor) unit, split into the payload-free part and d/dm
        self._Rki = mi.resistance / mi.torque_constant  # R_m / k_i [V/(N m)]
        self.micro_volt_per_torque = self._Rki  # motor torque [N m] -> V at stall
        self.micro_rotor_inertia = self._Rki * mi.rotor_inertia  # [V s^2/rad]
        self.micro_inertia_per_kg = self._Rki * self.l**2 / self.kg**2  # [V s^2/(rad kg)]
        self.micro_damping = self._Rki * mi.viscous_damping + mi.back_emf_constant  # [V s/rad]
        self.micro_torque_to_volt = self._Rki / self.kg  # link torque [N m] -> V at stall
        self.micro_back_emf = mi.back_emf_constant
        # products the hot paths would otherwise form every period, grouped exactly as the
        # expressions below group them (so the numbers are the same)
        self.micro_gravity_per_kg = self._Rki * self.g * self.l / self.kg  # [V/kg], sin phi = 1
        self.micro_spring_per_nut = self._Rki * self.k * self.r / self.kg  # [V/m], sin phi = 1
        self.kr = self.k * self.r  # [N]: the spring's k r of the balance point
        # macro row
        RkI = ma.resistance / ma.torque_constant
        self.macro_inertia = RkI * ma.rotor_inertia  # [V s^2/rad]
        self.macro_damping = RkI * ma.viscous_damping + ma.back_emf_constant  # [V s/rad]
        self.macro_spring_gain = RkI * self.n / self.kG * self.k  # [V/m]
        self.macro_force_to_volt = RkI * self.n / self.kG  # nut force [N] -> V at stall
        self.macro_back_emf = ma.back_emf_constant

    # --- kinematics ------------------------------------------------------------------------
    def link_angle(self, beta: float) -> float:
        return beta / self.kg

    def nut_position(self, theta: float) -> float:
        return self.n * theta / self.kG

    def macro_angle(self, a: float) -> float:
        """theta [rad] of a nut position a [m]."""
        return a * self.kG / self.n

    def balance_point(self, m: float) -> float:
        """a* = m g l / (k r) [m]: the nut position at which the spring cancels gravity."""
        return m * self.g * self.l / self.kr

    # --- eq. 4-1 terms ---------------------------------------------------------------------
    def micro_inertia(self, m: float) -> float:
        """M_11(m) = R_m/k_i (J_m + m l^2/k_g^2) [V s^2/rad]."""
        return self.micro_rotor_inertia + m * self.micro_inertia_per_kg

    def micro_gravity(self, beta: float, theta: float, m: float) -> float:
        """G_1 = R_m/(k_i k_g) (k a r - m g l) sin(phi) [V]."""
        a = self.nut_position(theta)
        unbalance = self.k * a * self.r - m * self.g * self.l
        return self.micro_torque_to_volt * unbalance * math.sin(beta / self.kg)

    def macro_gravity(self, beta: float, theta: float) -> float:
        """G_2 = R_M n/(k_I k_G) k (a - r cos(phi)) [V] (the spring's pull on the nut)."""
        a = self.nut_position(theta)
        return self.macro_spring_gain * (a - self.r * math.cos(beta / self.kg))

    def micro_regressor(self, beta: float, beta_accel: float) -> float:
        """Y = dV_m/dm = R_m/k_i (l^2/k_g^2 beta'' - g l/k_g sin(phi)) [V/kg]."""
        return self.micro_inertia_per_kg * beta_accel - self.micro_gravity_per_kg * math.sin(
            beta / self.kg
        )

    def micro_voltage(
        self, beta: float, beta_rate: float, beta_accel: float, theta: float, m: float
    ) -> float:
        """V_m = M_11 beta'' + C_11 beta' + G_1 [V] (eq. 2-4, first row).

        ``micro_inertia``, ``micro_gravity`` and ``nut_position`` written out, the same
        operations in the same order: the laws call this every period."""
        a = self.n * theta / self.kG
        unbalance = self.k * a * self.r - m * self.g * self.l
        return (
            (self.micro_rotor_inertia + m * self.micro_inertia_per_kg) * beta_accel
            + self.micro_damping * beta_rate
            + self.micro_torque_to_volt * unbalance * math.sin(beta / self.kg)
        )

    def macro_voltage(
        self, beta: float, theta: float, theta_rate: float, theta_accel: float
    ) -> float:
        """V_M = M_22 theta'' + C_22 theta' + G_2 [V] (eq. 2-4, second row; ``macro_gravity``
        written out, as in ``micro_voltage``)."""
        a = self.n * theta / self.kG
        return (
            self.macro_inertia * theta_accel
            + self.macro_damping * theta_rate
            + self.macro_spring_gain * (a - self.r * math.cos(beta / self.kg))
        )

    def clamp_voltage(self, v: float) -> float:
        """The amplifier's supply clamp, applied before a command leaves a controller."""
        v_max = self.max_voltage
        if -v_max <= v <= v_max:  # the common case first (False for NaN)
            return v
        if not math.isfinite(v):
            return 0.0
        return v_max if v > 0.0 else -v_max
