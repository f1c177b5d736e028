"""The chapter-4/5 loop as a linear system: feedback linearization, continuous and sampled.

**Error dynamics** (sections 4-1, 4-2). With an exact model, V = M_hat w + C_hat q' + G_hat
(eq. 4-2) makes q'' = w, and w = q_r'' - K_d s - K_p e (s = e' + lambda e) leaves, per axis,

    e'' + c1 e' + c0 e = 0,      c1 = K_d + lambda,   c0 = K_p + lambda K_d

    poles -c1/2 +- sqrt(c1^2/4 - c0),  w_n = sqrt(c0),  zeta = c1 / (2 sqrt(c0))

the loop broken at w being L_w(s) = (c1 s + c0)/s^2 (``AxisGains.closed_loop_coefficients``).

**The voltage loop.** The plant linearized at the operating point (``linearization``, either
electrical model), the shipped law linearized there (``FeedbackLinearization.micro`` and
``.macro``, differentiated numerically: dV = K_q dq + K_v dq'_measured), closed through the
voltage commands; margins at each command (the amplifier's input) with the other axis closed.
Breaking the loop at the voltage shows what the error equation hides: the law's C_hat q' term
is positive feedback that cancels the motor's back-EMF damping, so the loop's gain can only
rise by C_11 / (C_11 - M_11 c1) before that damping is over-cancelled (a gain margin when
M_11 c1 < C_11, i.e. at low c1).

**Sampled** at the control period T (the graph): the plant held over a period (ZOH), the rates
measured as the amplifier does, v = (V_applied - R I)/k_b through its first-order filter
(tau_v = 2 ms: f_k = f_{k-1} + (1 - e^{-T/tau_v}) (v_k - f_{k-1})), and the command applied
either in the same period (lockstep: d = 0) or one period later (real time, the delay the
graph has: d = 1). Poles z_i, their s-plane equivalents ln(z_i)/T, damping and margins.

**Payload mismatch** m_hat != m (the estimator frozen): the nut sits at the estimate's balance
point a*(m_hat) (the balancing law's target); the unbalance (m_hat - m) g l sin(phi) the law
does not cancel moves the link off its reference until c0 M_11(m_hat) e = G_1(m_hat) - G_1(m):

    e_ss ~= (m - m_hat) g l sin(phi) / (c0 (J_m k_g^2 + m_hat l^2))        [rad of link]

(solved exactly by ``mismatch_equilibrium``) and, about that equilibrium, the micro pair obeys

    s^2 + rho c1 s + rho c0 + gamma = 0,   rho = (J_m k_g^2 + m_hat l^2)/(J_m k_g^2 + m l^2),
    gamma = (m_hat - m) g l cos(phi) / (J_m k_g^2 + m l^2)

(gamma > 0: the nut beyond the true balance point, the spring's stiffening pull; gamma < 0
softens the loop, and rho c0 + gamma < 0 would make it unstable).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np
from scipy.optimize import brentq

from mm_control.design.chapter3 import settling_estimate
from mm_control.design.frequency import Margins, margins_of
from mm_control.design.linearization import (
    OperatingPoint,
    _full_trim,
    balance_point,
    linearize_full,
    operating_point,
    plant_params,
    sort_eigenvalues,
)
from mm_control.design.voltage_loop import LawFunction, VoltageLoop, build_loop, law_jacobian
from mm_control.laws.controller_config import (
    ControllerConfig,
    controller_file_values,
    default_config,
)
from mm_control.laws.feedback_linearization import AxisGains, AxisReference, FeedbackLinearization
from mm_control.laws.model import VoltageModel
from mm_msgs_py.dotted import config_from_values, flatten
from mm_msgs_py.validation import ParameterError
from mm_sim.model.dynamics import JointModel
from mm_sim.model.params import PlantParams

NODE_PARAMETERS = {"control_period", "counts_per_turn", "max_feedback_age", "state_decimation"}
AXES = ("micro", "macro")


# --- the controller files ----------------------------------------------------------------
def load_controller_config(path: str | Path) -> tuple[ControllerConfig, float]:
    """(ControllerConfig, control period [s]) of a controller parameter file
    (``config/controllers.yaml`` style: sections with ``ros__parameters``), validated like
    the nodes validate it, without ROS. A bad or unknown parameter raises ``ParameterError``."""
    values = controller_file_values(path)
    if not values:
        raise ParameterError(f"{path}: no 'ros__parameters' section")
    period = float(values.pop("control_period", PlantParams().control_period))
    known = set(flatten(default_config())) | NODE_PARAMETERS
    unknown = sorted(n for n in set(values) - known if not n.startswith("model."))
    if unknown:
        raise ParameterError(f"{path}: unknown parameter(s) {', '.join(unknown)}")
    return config_from_values(default_config(), values), period


# --- error dynamics ------------------------------------------------------------------------
@dataclass(frozen=True)
class ErrorDynamics:
    """e'' + c1 e' + c0 e = 0 of one axis, and the loop broken at w."""

    axis: str
    gains: AxisGains
    c1: float  # 1/s
    c0: float  # 1/s^2
    poles: np.ndarray
    natural_frequency: float  # rad/s
    damping: float
    settling_estimate: float  # s (4 / sigma of the slower pole)
    margins: Margins  # of L_w = (c1 s + c0)/s^2


def error_dynamics(axis: str, gains: AxisGains) -> ErrorDynamics:
    c1, c0 = gains.closed_loop_coefficients
    poles = sort_eigenvalues(np.roots([1.0, c1, c0]))
    loop = ct.tf([c1, c0], [1.0, 0.0, 0.0])
    wn = math.sqrt(c0)
    return ErrorDynamics(
        axis, gains, c1, c0, poles, wn, c1 / (2 * wn), settling_estimate(poles), margins_of(loop)
    )


# --- the law ------------------------------------------------------------------------------
def fl_law(
    config: ControllerConfig, params: PlantParams, phi_d: float, a_d: float, m_hat: float
) -> LawFunction:
    """The shipped law (``FeedbackLinearization``, eq. 4-2) holding phi_d and the nut at a_d,
    with the payload m_hat, as V(beta, theta, beta', theta') (the references at rest: the
    balancing law's reference filter lies outside the loop)."""
    md = VoltageModel(params)
    law = FeedbackLinearization(md, config.tracking.gains, config.balancing.gains)
    ref_m = AxisReference(md.kg * phi_d, 0.0, 0.0)
    ref_M = AxisReference(md.macro_angle(a_d), 0.0, 0.0)

    def volts(z: np.ndarray) -> np.ndarray:
        b, t, bw, tw = z
        return np.array(
            [law.micro(b, bw, t, ref_m, m_hat).voltage, law.macro(b, t, tw, ref_M).voltage]
        )

    return volts


def fl_loop(
    config: ControllerConfig,
    op: OperatingPoint,
    m_hat: float | None = None,
    electrical: str = "quasi_static",
    period: float | None = None,
    delay_periods: int = 0,
    phi_d: float | None = None,
    params: PlantParams | None = None,
) -> VoltageLoop:
    """Plant (payload op.mass) + law (payload m_hat, default the true one) at ``op``:
    continuous (``period`` None) or sampled, lockstep (0) or one period late (1). The plant
    is linearized without the emulator's hard stops (the report's model, as the rest points
    of ``mismatch_equilibrium``): inside the link range they exert nothing, and at 0 or
    180 deg, beyond them, their contact would otherwise stand in for the link's dynamics."""
    p = plant_params(electrical, params)
    lin = linearize_full(op, electrical, "voltage", "free", p, stops=False)
    m_hat = op.mass if m_hat is None else m_hat
    law = fl_law(config, p, op.phi if phi_d is None else phi_d, op.a, m_hat)
    _, K = law_jacobian(law, np.array([lin.x0[0], lin.x0[2], 0.0, 0.0]))
    return build_loop(lin, K, p, period, delay_periods)


def mismatch_equilibrium(
    config: ControllerConfig,
    phi_d: float,
    mass: float,
    m_hat: float,
    params: PlantParams | None = None,
) -> OperatingPoint:
    """The rest point of plant (payload m) + law (payload m_hat): the nut at a*(m_hat), the
    link where the law's voltage equals the plant's holding voltage (module docstring)."""
    p = plant_params("quasi_static", params)
    md = VoltageModel(p)
    law = FeedbackLinearization(md, config.tracking.gains, config.balancing.gains)
    jm = JointModel.from_params(p, mass)
    a = balance_point(m_hat, p)
    theta = md.macro_angle(a)
    kg, R_ki = md.kg, p.micro.resistance / p.micro.torque_constant

    def residual(phi: float) -> float:
        v_law = law.micro(kg * phi, 0.0, theta, AxisReference(kg * phi_d, 0.0, 0.0), m_hat)
        return v_law.voltage - R_ki * _full_trim(jm, phi, a, stops=False)[0]

    if abs(residual(phi_d)) < 1e-12:
        return OperatingPoint(mass, phi_d, a)
    lo, hi = 1e-3, math.pi - 1e-3  # search outwards from phi_d for a sign change
    for step in np.linspace(0.01, math.pi, 300):
        for x in (phi_d + step, phi_d - step):
            if lo < x < hi and residual(x) * residual(phi_d) < 0:
                a_, b_ = sorted((phi_d, x))
                return OperatingPoint(mass, brentq(residual, a_, b_, xtol=1e-13), a)
    raise ValueError(f"no rest point for m = {mass} kg with m_hat = {m_hat} kg")


# --- both config files, mismatch -----------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FLAnalysis:
    """Everything for one controller configuration at one operating point."""

    name: str
    config: ControllerConfig
    period: float
    op: OperatingPoint
    error_dynamics: dict[str, ErrorDynamics]
    loops: list[VoltageLoop]  # continuous, lockstep, real time


def analyse(
    config: ControllerConfig,
    period: float,
    mass: float,
    phi: float,
    electrical: str = "quasi_static",
    name: str = "",
    params: PlantParams | None = None,
) -> FLAnalysis:
    if config.law != "feedback_linearization":
        raise ValueError(
            f"{name or 'the configuration'}: law {config.law!r} is not feedback linearization"
        )
    op = operating_point(mass, phi, None, params)
    p = dataclasses.replace(plant_params(electrical, params), control_period=period)
    ed = {
        "micro": error_dynamics("micro", config.tracking.gains),
        "macro": error_dynamics("macro", config.balancing.gains),
    }
    kinds = ((None, 0), (period, 0), (period, 1))  # continuous, lockstep, real time
    loops = [fl_loop(config, op, None, electrical, T, d, params=p) for T, d in kinds]
    return FLAnalysis(name, config, period, op, ed, loops)


@dataclass(frozen=True, eq=False)
class MismatchCase:
    mass: float  # true payload [kg]
    m_hat: float  # the law's [kg]
    op: OperatingPoint  # the rest point
    error_deg: float  # phi - phi_d at rest
    predicted_pair: np.ndarray  # roots of s^2 + rho c1 s + rho c0 + gamma
    continuous: VoltageLoop
    real_time: VoltageLoop

    @property
    def loop_pair(self) -> np.ndarray:
        """The continuous loop's two poles nearest the predicted micro pair."""
        return nearest(self.continuous.poles, self.predicted_pair)

    @property
    def real_time_pair(self) -> np.ndarray:
        """The real-time loop's two poles nearest the continuous micro pair."""
        return nearest(self.real_time.poles, self.loop_pair)


def nearest(poles: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """For each target the closest pole (each pole used once)."""
    left, out = list(poles), []
    for t in targets:
        i = int(np.argmin([abs(p - t) for p in left]))
        out.append(left.pop(i))
    return sort_eigenvalues(out)


def mismatch_cases(
    config: ControllerConfig,
    period: float,
    phi_d: float,
    masses: Sequence[float] = (0.35, 1.0, 2.0),
    electrical: str = "quasi_static",
    params: PlantParams | None = None,
) -> list[MismatchCase]:
    p = dataclasses.replace(plant_params(electrical, params), control_period=period)
    lk, mi = p.link, p.micro
    c1, c0 = config.tracking.gains.closed_loop_coefficients
    J0 = mi.rotor_inertia * p.transmission.micro_gear_ratio**2
    out = []
    for m in masses:
        for m_hat in masses:
            op = mismatch_equilibrium(config, phi_d, m, m_hat, p)
            rho = (J0 + m_hat * lk.link_length**2) / (J0 + m * lk.link_length**2)
            gamma = (m_hat - m) * lk.gravity * lk.link_length * math.cos(op.phi)
            gamma /= J0 + m * lk.link_length**2
            pair = sort_eigenvalues(np.roots([1.0, rho * c1, rho * c0 + gamma]))
            cont = fl_loop(config, op, m_hat, electrical, None, 0, phi_d, p)
            rt = fl_loop(config, op, m_hat, electrical, period, 1, phi_d, p)
            out.append(MismatchCase(m, m_hat, op, math.degrees(op.phi - phi_d), pair, cont, rt))
    return out
