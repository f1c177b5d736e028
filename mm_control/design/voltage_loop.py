"""The full plant closed through a voltage law, as a linear system: continuous or sampled.

A law is a function of what the controllers measure, V = law(z), z = [beta, theta, beta',
theta'] (angles from the encoders, rates from the amplifier's back-EMF circuit), V = [V_m, V_M].
Linearized at rest (``law_jacobian``, central differences of the law's own code):

    dV = K_q [d beta, d theta] + K_v [d beta', d theta']_measured

The plant is ``linearization.linearize_full`` (x' = A x + B V, either electrical model).

**Continuous** (ideal sensing): x' = (A + B (K_q C_q + K_v C_w)) x.

**Sampled** at the control period T, as the graph runs it: the voltage is held over a period
(ZOH: x_{k+1} = A_d x_k + B_d u_k), the measured rate is the amplifier's
v_k = (V_applied - R I_k)/k_b (= beta'_k in the quasi-static model) through its first-order
filter f_k = (1 - alpha) f_{k-1} + alpha v_k, alpha = 1 - e^{-T/tau_v} (tau_v = 2 ms), and the
command V_k = K_q q_k + K_v f_k is applied in the same period (lockstep, d = 0) or one period
later (real time, d = 1: u_k = V_{k-1}). With xi = [x, f, (V_{k-1})]:

    u_k = V_k (d = 0) or w_k (d = 1),   w_{k+1} = V_k
    x_{k+1} = A_d x_k + B_d u_k,   f_{k+1} = (1 - alpha) f_k + alpha (C_v x_{k+1} + D_v u_k)

Poles are z_i and their s-plane equivalents ln(z_i)/T. Margins at each voltage command (the
amplifier's input: a gain or a delay there), the other axis closed (``frequency.margins_of``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import control as ct
import numpy as np
from scipy.linalg import expm

from mm_control.design.chapter3 import damping_of, settling_estimate
from mm_control.design.frequency import Margins, margins_of
from mm_control.design.linearization import LinearModel, sort_eigenvalues
from mm_sim.model.params import PlantParams

LawFunction = Callable[[np.ndarray], np.ndarray]  # [beta, theta, beta', theta'] -> [V_m, V_M]
KINDS = {None: "continuous", 0: "lockstep", 1: "real time"}


def law_jacobian(law: LawFunction, z0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V0, K): V = V0 + K dz, by central differences of ``law`` at z0."""
    z0 = np.asarray(z0, dtype=float)
    K = np.zeros((2, 4))
    for i in range(4):
        h = 1e-6 * max(1.0, abs(z0[i]))
        zp, zm = z0.copy(), z0.copy()
        zp[i] += h
        zm[i] -= h
        K[:, i] = (np.asarray(law(zp)) - np.asarray(law(zm))) / (2 * h)
    return np.asarray(law(z0), dtype=float), K


@dataclass(frozen=True, eq=False)
class VoltageLoop:
    """Plant + linearized law: poles (s-plane equivalents when sampled), margins at each
    voltage command, and the closed-loop matrix for responses."""

    kind: str  # "continuous" | "lockstep" | "real time"
    lin: LinearModel  # the plant at the operating point
    period: float | None  # s (None: continuous)
    delay_periods: int
    A: np.ndarray  # closed loop: xi' = A xi or xi_{k+1} = A xi_k
    C_q: np.ndarray  # rows of xi giving d beta, d theta
    poles: np.ndarray  # 1/s, slowest first
    z_poles: np.ndarray | None
    margins: dict[str, Margins]  # "V_m", "V_M"
    # the loop broken at each command (the other closed): L(s) or L(z), for Bode / Nyquist
    # plots and the sensitivity peaks
    broken: dict[str, ct.LTI] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    @property
    def damping(self) -> np.ndarray:
        return damping_of(self.poles)

    @property
    def settling_estimate(self) -> float:
        return settling_estimate(self.poles)

    def initial_response(
        self, d_beta: float, d_theta: float, duration: float, dt: float = 1e-3
    ) -> tuple[np.ndarray, np.ndarray]:
        """(t, [d beta, d theta]) from a plant displaced by (d_beta, d_theta), at rest, all
        other states (currents, filters, delay) at their equilibrium."""
        xi0 = np.zeros(self.A.shape[0])
        xi0[0], xi0[2] = d_beta, d_theta  # the plant's state starts [beta, beta', theta, ..]
        step = dt if self.period is None else self.period
        n = round(duration / step) + 1
        Phi = expm(self.A * step) if self.period is None else self.A
        out = np.zeros((n, 2))
        xi = xi0
        for k in range(n):
            out[k] = self.C_q @ xi
            xi = Phi @ xi
        return np.arange(n) * step, out


def build_loop(
    lin: LinearModel,
    K: np.ndarray,
    params: PlantParams,
    period: float | None = None,
    delay_periods: int = 0,
) -> VoltageLoop:
    """The loop of plant ``lin`` (voltage inputs, nut free) and law gain ``K``."""
    nx = lin.A.shape[0]
    Cq, Cw = np.zeros((2, nx)), np.zeros((2, nx))
    Cq[0, 0], Cq[1, 2] = 1.0, 1.0  # beta, theta
    Cw[0, 1], Cw[1, 3] = 1.0, 1.0  # their rates
    Kq, Kv = K[:, :2], K[:, 2:]
    if period is None:
        A = lin.A + lin.B @ (Kq @ Cq + Kv @ Cw)
        plant = ct.ss(lin.A, lin.B, np.vstack([Cq, Cw]), np.zeros((4, 2)))
        law = ct.ss(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((2, 0)), K)
        H = ct.series(plant, law)  # V -> the law's answer dV = K y
        margins, broken = {}, {}
        for i, name in enumerate(("V_m", "V_M")):
            mask = np.diag([0.0 if j == i else -1.0 for j in range(2)])  # close the other
            broken[name] = -ct.feedback(H, mask)[i, i]  # V = +K y: L = -H
            margins[name] = margins_of(broken[name])
        poles = sort_eigenvalues(np.linalg.eigvals(A))
        return VoltageLoop("continuous", lin, None, 0, A, Cq, poles, None, margins, broken)
    Ad, Bd = _zoh(lin.A, lin.B, period)
    Cv, Dv = Cw.copy(), np.zeros((2, 2))
    if lin.electrical == "inductive":  # v = (V - R I)/k_b with I a state
        mi, ma = params.micro, params.macro
        Cv = np.zeros((2, nx))
        Cv[0, 4] = -mi.resistance / mi.back_emf_constant
        Cv[1, 5] = -ma.resistance / ma.back_emf_constant
        Dv = np.diag([1.0 / mi.back_emf_constant, 1.0 / ma.back_emf_constant])
    tau_v = params.sensors.velocity_filter_time_constant
    alpha = 1.0 if tau_v <= 0 else 1.0 - math.exp(-period / tau_v)
    parts = (Ad, Bd, Cq, Cv, Dv, Kq, Kv, alpha, delay_periods)
    A = _sampled(*parts)[0]
    margins, broken = {}, {}
    for i, name in enumerate(("V_m", "V_M")):
        Ai, Bi, Ci = _sampled(*parts, broken=i)
        broken[name] = -ct.ss(Ai, Bi, Ci, np.zeros((1, 1)), period)
        margins[name] = margins_of(broken[name])
    z = np.linalg.eigvals(A)
    poles = sort_eigenvalues(np.log(z.astype(complex)) / period)
    C_xi = np.hstack([Cq, np.zeros((2, A.shape[0] - nx))])
    return VoltageLoop(
        KINDS[delay_periods], lin, period, delay_periods, A, C_xi, poles, z, margins, broken
    )


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """A_d = e^{A T}, B_d = int_0^T e^{A t} dt B (one matrix exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * T, B * T
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def _sampled(
    Ad: np.ndarray,
    Bd: np.ndarray,
    Cq: np.ndarray,
    Cv: np.ndarray,
    Dv: np.ndarray,
    Kq: np.ndarray,
    Kv: np.ndarray,
    alpha: float,
    delay: int,
    broken: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C) of xi_{k+1} = A xi_k + B v_k, o_k = C xi_k (module docstring). With
    ``broken`` = i the applied u_i is the input v and o is what the loop would apply."""
    nx = Ad.shape[0]
    pad = np.zeros((2, 2 * delay))
    V = np.hstack([Kq @ Cq, Kv, pad])  # V_k as rows of xi
    W = np.hstack([np.zeros((2, nx + 2)), np.eye(2)]) if delay else V
    U = W.copy()  # u_k as rows of xi
    Bv = np.zeros((2, 1))
    if broken is not None:
        U[broken] = 0.0
        Bv[broken, 0] = 1.0
    X = np.hstack([Ad, np.zeros((nx, 2 + 2 * delay))]) + Bd @ U
    F = np.hstack([np.zeros((2, nx)), (1 - alpha) * np.eye(2), pad])
    F = F + alpha * (Cv @ X + Dv @ U)
    Xv = Bd @ Bv
    Fv = alpha * (Cv @ Xv + Dv @ Bv)
    rows, rows_v = [X, F], [Xv, Fv]
    if delay:
        rows.append(V)
        rows_v.append(np.zeros((2, 1)))
    return np.vstack(rows), np.vstack(rows_v), W[[0 if broken is None else broken]]
