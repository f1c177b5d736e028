"""Units and conversions between encoder counts, motor angles, link angle and nut position.

The encoders sit on the motor shafts and count absolutely from the mechanical zero (phi = 0,
a = 0), as after homing:

    counts_micro = floor(beta  * cpt / 2 pi),   beta  = k_g * phi
    counts_macro = floor(theta * cpt / 2 pi),   theta = k_G * a / n,   n = p / 2 pi

A count stands for the interval [c, c + 1) * 2 pi / cpt; the inverse conversion returns that
interval's centre, which makes the quantization error zero-mean (|error| <= pi / cpt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mm_msgs_py.validation import Validated, quantity

TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Transmission(Validated):
    """Gearing and encoder resolution of the joint; the one source of truth for conversions."""

    micro_gear_ratio: float = quantity(
        410.0, "-", 1.0, 1e4, "k_g: micro motor turns per link turn"
    )
    lead_pitch: float = quantity(0.00254, "m", 1e-4, 0.1, "p: nut travel per lead-screw turn")
    macro_gear_ratio: float = quantity(
        1.0, "-", 0.01, 1e3, "k_G: macro motor turns per screw turn"
    )
    counts_per_turn: int = quantity(512, "-", 1, 1e7, "cpt: encoder counts per motor turn", True)

    @property
    def screw_lead(self) -> float:
        """n = p / 2 pi [m/rad]: nut travel per radian of screw rotation."""
        return self.lead_pitch / TWO_PI

    # --- motor angle <-> joint coordinates -------------------------------------------------
    def link_angle(self, beta: float) -> float:
        """phi [rad] from the micro motor angle beta [rad]."""
        return beta / self.micro_gear_ratio

    def micro_motor_angle(self, phi: float) -> float:
        """beta [rad] from the link angle phi [rad]."""
        return phi * self.micro_gear_ratio

    def nut_position(self, theta: float) -> float:
        """a [m] from the macro motor angle theta [rad]."""
        return self.screw_lead * theta / self.macro_gear_ratio

    def macro_motor_angle(self, a: float) -> float:
        """theta [rad] from the nut position a [m]."""
        return a * self.macro_gear_ratio / self.screw_lead

    # --- counts <-> motor angle ------------------------------------------------------------
    def counts(self, motor_angle: float) -> int:
        """Encoder reading of a motor angle [rad]: floor(angle * cpt / 2 pi)."""
        return math.floor(motor_angle * self.counts_per_turn / TWO_PI)

    def motor_angle(self, counts: float) -> float:
        """Motor angle [rad] at the centre of the interval a count stands for."""
        return (counts + 0.5) * TWO_PI / self.counts_per_turn

    @property
    def count_resolution(self) -> float:
        """One count in motor radians."""
        return TWO_PI / self.counts_per_turn

    # --- counts <-> joint coordinates --------------------------------------------------------
    def link_angle_from_counts(self, counts: float) -> float:
        return self.link_angle(self.motor_angle(counts))

    def nut_position_from_counts(self, counts: float) -> float:
        return self.nut_position(self.motor_angle(counts))

    def micro_counts(self, phi: float) -> int:
        return self.counts(self.micro_motor_angle(phi))

    def macro_counts(self, a: float) -> int:
        return self.counts(self.macro_motor_angle(a))
