"""Feedback linearization on q = [beta, theta] (report eq. 4-1, 4-2, 4-4), with sliding variable.

    V = M_hat w + C_hat q' + G_hat                                          (eq. 4-2 / 4-4)

M_hat, C_hat, G_hat are eq. 4-1's terms (``VoltageModel``) at the estimated payload m_hat and
the measured q, q'. The new input w is the outer loop of section 4-2, axis by axis:

    e = q - q_d,   s = e' + lambda e,   q_r'' = q_d'' - lambda e'
    w = q_r'' - K_d s - K_p e

Our reading of the signs. Section 4-1 writes e = q_d - q and w = q_d'' + K_d e' + K_p e;
section 4-2 writes s = q' - q_d' + lambda e, which needs e = q - q_d. We use e = q - q_d
throughout; with lambda = 0 the w above *is* eq. 4-1's w. With an exact model M q'' = M_hat w,
q'' = w, and the error obeys

    e'' + (K_d + lambda) e' + (K_p + lambda K_d) e = 0     (lambda = 0: e'' + K_d e' + K_p e = 0)

which is Hurwitz for K_p, K_d > 0, lambda >= 0. With a payload error the closed loop is
(M = true, tilde = estimate - true, as in section 4-2's definitions of M~ and G~)

    M s' + M_hat K_d s + M_hat K_p e = (M_hat - M) q_r'' + (G_hat - G)

and E = 1/2 s^T M s + 1/2 e^T M_hat K_p e gives E' = -s^T M_hat K_d s - lambda e^T M_hat K_p e
+ s^T (M~ q_r'' + G~), the argument the payload estimators build on (``estimators``). Section
4-1's 'E = 1/2 e^T e' + ...' has a typo (e'^T e'); the report's 4-1 closed-loop error equation
with M~ = M - M_hat has the opposite sign to the derivation and is not used.

Voltages returned here are *unclamped*; the controllers clamp to the amplifier's +-27.5 V.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from mm_control.laws.model import VoltageModel
from mm_msgs_py.validation import Validated, quantity


@dataclass(frozen=True)
class AxisGains(Validated):
    """Outer-loop gains of one axis (the diagonal entries of K_p, K_d, lambda)."""

    kp: float = quantity(49.0, "1/s^2", 0.0, 1e7, "K_p: proportional gain on e")
    kd: float = quantity(14.0, "1/s", 0.0, 1e4, "K_d: gain on the sliding variable s")
    lam: float = quantity(0.0, "1/s", 0.0, 1e4, "lambda: s = e' + lambda e")

    @property
    def closed_loop_coefficients(self) -> tuple[float, float]:
        """(c1, c0) of e'' + c1 e' + c0 e = 0 under exact linearization."""
        return self.kd + self.lam, self.kp + self.lam * self.kd


class AxisReference(NamedTuple):
    """q_d, q_d', q_d'' of one axis in motor coordinates [rad, rad/s, rad/s^2] (NamedTuples,
    this and ``AxisOutput``: immutable and cheap to build, once a period)."""

    q: float
    q_rate: float
    q_accel: float


class AxisOutput(NamedTuple):
    """The law's result for one axis, for the command and for the ~/state topic."""

    voltage: float  # V, unclamped
    error: float  # e = q - q_d
    error_rate: float  # e'
    sliding: float  # s = e' + lambda e
    reference_accel: float  # q_r'' = q_d'' - lambda e'
    w: float  # new input (commanded acceleration) [rad/s^2]


def outer_loop(
    gains: AxisGains, q: float, q_rate: float, ref: AxisReference
) -> tuple[float, float, float, float, float]:
    """(w, e, e', s, q_r'') of section 4-2's outer loop."""
    e = q - ref.q
    e_rate = q_rate - ref.q_rate
    s = e_rate + gains.lam * e
    q_r_accel = ref.q_accel - gains.lam * e_rate
    w = q_r_accel - gains.kd * s - gains.kp * e
    return w, e, e_rate, s, q_r_accel


class FeedbackLinearization:
    """V = M_hat(m_hat) w + C_hat q' + G_hat(q, m_hat), both axes (eq. 4-2)."""

    def __init__(self, model: VoltageModel, micro: AxisGains, macro: AxisGains) -> None:
        self.model = model
        self.micro_gains = micro
        self.macro_gains = macro

    def micro(
        self, beta: float, beta_rate: float, theta: float, ref: AxisReference, m_hat: float
    ) -> AxisOutput:
        """Row 1: V_m = M_11(m_hat) w_1 + C_11 beta' + G_1(beta, theta, m_hat)."""
        w, e, e_rate, s, q_r_accel = outer_loop(self.micro_gains, beta, beta_rate, ref)
        v = self.model.micro_voltage(beta, beta_rate, w, theta, m_hat)
        return AxisOutput(v, e, e_rate, s, q_r_accel, w)

    def macro(
        self, beta: float, theta: float, theta_rate: float, ref: AxisReference
    ) -> AxisOutput:
        """Row 2: V_M = M_22 w_2 + C_22 theta' + G_2(beta, theta) (payload-free)."""
        w, e, e_rate, s, q_r_accel = outer_loop(self.macro_gains, theta, theta_rate, ref)
        v = self.model.macro_voltage(beta, theta, theta_rate, w)
        return AxisOutput(v, e, e_rate, s, q_r_accel, w)

    def voltages(
        self,
        beta: float,
        beta_rate: float,
        theta: float,
        theta_rate: float,
        micro_ref: AxisReference,
        macro_ref: AxisReference,
        m_hat: float,
    ) -> tuple[AxisOutput, AxisOutput]:
        """Both rows of eq. 4-2."""
        return (
            self.micro(beta, beta_rate, theta, micro_ref, m_hat),
            self.macro(beta, theta, theta_rate, macro_ref),
        )
