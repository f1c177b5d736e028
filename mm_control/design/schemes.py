"""Report chapter 3, sections 3-3 .. 3-6: the three control schemes as linear MIMO loops.

Plant: eq. 3-1 linearized at the balance point (``chapter3.transfer_functions``), inputs
u = [tau, F], outputs y = [phi, a]. Controllers (e = r - y, the report's sign):

    tracking_compensating, tracking_tracking:  tau = C_m(s) e_phi,   F = C_M(s) e_phi
    balancing_tracking:                        tau = C_m(s) e_phi,   F = C_M(s) e_a

with C(s) = K (a2 s^2 + a1 s + 1)/s = K a1 + K/s + K a2 s (PID) or K (a1 s + 1) (PD), the
gains of sections 3-3/3-5 (figures 3-10, 3-11, 3-16) and of tables 3-3 and 3-4 (table 3-4:
``mm_control.laws.linear_schemes.table_3_4_gains``, what the emulator's linear schemes run).
A PID's derivative is improper; here it is K a2 s/(tau_f s + 1) with tau_f = 1 ms, the control
period (a 1 kHz controller cannot differentiate faster), far above every crossover below.

Loop L(s) = P(s) K(s) (2 x 2, broken at the error), closed loop T = (I + L)^-1 L. Margins of a
loop broken at one plant input with the other loop closed: L_i = [K P]_ii - [K P]_ij
(1 + [K P]_jj)^-1 [K P]_ji; for the tracking schemes also at e_phi, L_phi = P_phi,tau C_m +
P_phi,F C_M (both controllers act on e_phi).

Generalized Nyquist (figure 3-16, ref. [7]): the characteristic loci are the eigenvalues
lambda_i(L(j w)); with P the number of open-loop RHP poles of L and N the number of clockwise
encirclements of -1 by the loci (= of 0 by det(I + L(s)) along the Nyquist contour, indented
to the right around poles at s = 0), the closed loop has Z = N + P RHP poles. ``nyquist_count``
evaluates det(I + L) on the contour (with refinement where its phase moves fast) and checks Z
against the closed loop's eigenvalues.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import control as ct
import numpy as np

from mm_control.design.chapter3 import StepMetrics, design_point, step_metrics
from mm_control.design.frequency import Margins, evaluate, margins_of
from mm_control.design.linearization import OperatingPoint, linearize_simplified
from mm_control.laws.linear_schemes import SCHEMES, PIDGains, table_3_4_gains

DERIVATIVE_FILTER = 1e-3  # s: tau_f of the PID's derivative (the control period)
MACRO_SHAPE = (0.33**2, 0.67)  # (a2, a1) of every macro PID of chapter 3
STEP = math.pi / 6  # rad: the step of figures 3-8, 3-13, 3-17


def _tables() -> dict[str, dict[str, tuple[PIDGains, PIDGains]]]:
    pid, pd = PIDGains.pid, PIDGains.pd
    return {
        "section": {  # sections 3-3, 3-4, 3-5 (figures 3-8, 3-13, 3-16/3-17)
            "tracking_compensating": (pd(7.0, 0.3), pid(-400.0, *MACRO_SHAPE)),
            "tracking_tracking": (pid(7.0, 0.3, 1.0), pid(-400.0, *MACRO_SHAPE)),
            "balancing_tracking": (pd(50.0, 0.3), pid(400.0, *MACRO_SHAPE)),
        },
        "3-3": {  # table 3-3 (step inputs); '0.3s + s + 1' read as 0.3 s^2 + s + 1
            "tracking_compensating": (pd(5.0, 0.3), pid(-400.0, *MACRO_SHAPE)),
            "tracking_tracking": (pid(10.0, 0.3, 1.0), pid(-400.0, *MACRO_SHAPE)),
            "balancing_tracking": (pid(10.0, 0.2, 1.0), pid(400.0, *MACRO_SHAPE)),
        },
        "3-4": {s: (table_3_4_gains(s).micro, table_3_4_gains(s).macro) for s in SCHEMES},
    }


GAIN_SETS = _tables()
FIGURE_3_10 = (PIDGains.pd(7.0, 0.3), PIDGains.pid(-400.0, *MACRO_SHAPE))
FIGURE_3_11 = (PIDGains.pd(70.0, 0.3), PIDGains.pid(-400.0, *MACRO_SHAPE))


def describe_pid(g: PIDGains) -> str:
    """The report's notation: K (a2 s^2 + a1 s + 1)/s or K (a1 s + 1)."""
    if g.ki:
        return f"{g.ki:g} ({g.kd / g.ki:.4g} s^2 + {g.kp / g.ki:.4g} s + 1)/s"
    return f"{g.kp:g} ({g.kd / g.kp:.4g} s + 1)" if g.kp else f"{g.kd:g} s"


def pid_tf(g: PIDGains, tau_f: float = DERIVATIVE_FILTER) -> ct.TransferFunction:
    """kp + ki/s + kd s/(tau_f s + 1)."""
    return ct.tf(pid_bank((g,), tau_f))


@dataclass(frozen=True)
class NyquistCount:
    """Generalized Nyquist: Z = N + P, checked against the closed loop's eigenvalues."""

    open_loop_rhp_poles: int  # P
    clockwise_encirclements: int  # N (of -1 by the loci; negative: counter-clockwise)
    closed_loop_rhp_poles: int  # from the eigenvalues of the closed loop

    @property
    def predicted_rhp_poles(self) -> int:  # Z
        return self.clockwise_encirclements + self.open_loop_rhp_poles

    @property
    def consistent(self) -> bool:
        return self.predicted_rhp_poles == self.closed_loop_rhp_poles

    @property
    def stable(self) -> bool:
        return self.closed_loop_rhp_poles == 0


def rhp_count(values: np.ndarray) -> int:
    tol = 1e-9 * max(1.0, float(np.max(np.abs(values)))) if len(values) else 0.0
    return int(np.sum(np.asarray(values).real > tol))


def _winding(f: Callable[[np.ndarray], np.ndarray], t0: float, t1: float, n: int) -> float:
    """Net change of arg f(t) over [t0, t1] / 2 pi, refining where the phase moves fast."""
    t = np.linspace(t0, t1, n)
    total = 0.0
    for _ in range(30):
        v = f(t)
        d = np.angle(v[1:] / v[:-1])
        fast = np.abs(d) > 0.2
        if not fast.any():
            total = float(np.sum(d))
            break
        mids = 0.5 * (t[:-1][fast] + t[1:][fast])
        t = np.sort(np.concatenate([t, mids]))
    else:
        raise RuntimeError("the Nyquist contour passes through a closed-loop pole")
    return total / (2.0 * math.pi)


def nyquist_count(loop: ct.StateSpace, closed: ct.StateSpace) -> NyquistCount:
    """Encirclements of 0 by det(I + L(s)) on the Nyquist contour (module docstring)."""
    n = loop.noutputs
    eye = np.eye(n)
    eps, big = 1e-6, 1e6

    def contour(t: np.ndarray) -> np.ndarray:
        s = np.empty(t.shape, dtype=complex)
        a, b, c, d = (t < 1), (t >= 1) & (t < 2), (t >= 2) & (t < 3), (t >= 3)
        s[a] = -1j * big ** (1 - t[a]) * eps ** t[a]  # up the negative imaginary axis
        s[b] = eps * np.exp(1j * (-math.pi / 2 + math.pi * (t[b] - 1)))  # around s = 0
        s[c] = 1j * eps ** (3 - t[c]) * big ** (t[c] - 2)  # up the positive imaginary axis
        s[d] = big * np.exp(1j * (math.pi / 2 - math.pi * (t[d] - 3)))  # back through the RHP
        return s

    def det(t: np.ndarray) -> np.ndarray:
        return np.linalg.det(evaluate(loop, contour(t)) + eye)

    winding = _winding(det, 0.0, 4.0, 8001)
    return NyquistCount(
        rhp_count(np.linalg.eigvals(loop.A)),
        -round(winding),
        rhp_count(np.linalg.eigvals(closed.A)),
    )


def characteristic_loci(loop: ct.StateSpace, omega: np.ndarray) -> np.ndarray:
    """lambda_i(L(j w)) for each w, (len(omega), n), branches kept continuous in w."""
    n = loop.noutputs
    out = np.linalg.eigvals(evaluate(loop, 1j * omega))
    for k in range(1, len(out)):  # order each step's eigenvalues like the previous step's
        if n == 2 and (
            abs(out[k, 0] - out[k - 1, 1]) + abs(out[k, 1] - out[k - 1, 0])
            < abs(out[k, 0] - out[k - 1, 0]) + abs(out[k, 1] - out[k - 1, 1])
        ):
            out[k] = out[k, ::-1]
    return out


@dataclass(frozen=True, eq=False)
class SchemeLoop:
    """One scheme with one pair of controllers, linearized at ``op``."""

    scheme: str
    gains: str  # "section" | "3-3" | "3-4" | a label
    micro: PIDGains
    macro: PIDGains
    op: OperatingPoint
    plant: ct.StateSpace  # u = [tau, F] -> y = [phi, a]
    controller: ct.StateSpace  # e = [e_phi, e_a] -> u
    loop: ct.StateSpace  # L = P K
    closed: ct.StateSpace  # r -> y
    effort: ct.StateSpace  # r -> u
    poles: np.ndarray
    margins: dict[str, Margins]  # "tau", "F" (at each plant input), "e_phi" (tracking)
    nyquist: NyquistCount
    step: StepMetrics  # of phi to a step of phi_d

    @property
    def stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    def describe(self) -> str:
        return f"C_m = {describe_pid(self.micro)}, C_M = {describe_pid(self.macro)}"


def plant_2x2(op: OperatingPoint) -> ct.StateSpace:
    """Eq. 3-1 at the balance point: [tau, F] -> [phi, a]."""
    lin = linearize_simplified(op, "free")
    return ct.ss(lin.A, lin.B, lin.C[:2], lin.D[:2], inputs=["tau", "F"], outputs=["phi", "a"])


def pid_bank(gains: tuple[PIDGains, ...], tau_f: float = DERIVATIVE_FILTER) -> ct.StateSpace:
    """Several PIDs on one error e, minimal: one integrator x_i' = e and one derivative filter
    x_f' = (e - x_f)/tau_f shared, u_j = kp_j e + ki_j x_i + kd_j (e - x_f)/tau_f."""
    integral = any(g.ki for g in gains)
    derivative = any(g.kd for g in gains)
    n = int(integral) + int(derivative)
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    C, D = np.zeros((len(gains), n)), np.array([[g.kp] for g in gains], dtype=float)
    if integral:
        B[0, 0] = 1.0
        C[:, 0] = [g.ki for g in gains]
    if derivative:
        f = n - 1
        A[f, f], B[f, 0] = -1.0 / tau_f, 1.0 / tau_f
        C[:, f] = [-g.kd / tau_f for g in gains]
        D[:, 0] += [g.kd / tau_f for g in gains]
    return ct.ss(A, B, C, D)


def controller_2x2(
    scheme: str, micro: PIDGains, macro: PIDGains, tau_f: float = DERIVATIVE_FILTER
) -> ct.StateSpace:
    """K(s): e = [e_phi, e_a] -> u = [tau, F] (the tracking schemes leave e_a unused)."""
    if scheme not in SCHEMES:
        raise ValueError(f"scheme {scheme!r} is not one of {SCHEMES}")
    if scheme == "balancing_tracking":
        return ct.append(pid_bank((micro,), tau_f), pid_bank((macro,), tau_f))
    bank = pid_bank((micro, macro), tau_f)
    B = np.hstack([bank.B, np.zeros((bank.nstates, 1))])
    return ct.ss(bank.A, B, bank.C, np.hstack([bank.D, np.zeros((2, 1))]))


def scheme_loop(
    scheme: str,
    gains: str | tuple[PIDGains, PIDGains] = "3-3",
    op: OperatingPoint | None = None,
    tau_f: float = DERIVATIVE_FILTER,
) -> SchemeLoop:
    """The scheme's loop, closed loop, margins, Nyquist count and step metrics at ``op``
    (default: the design point, 60 deg, 1 kg, balanced)."""
    op = op or design_point()
    label = gains if isinstance(gains, str) else "custom"
    micro, macro = GAIN_SETS[gains][scheme] if isinstance(gains, str) else gains
    P = plant_2x2(op)
    K = controller_2x2(scheme, micro, macro, tau_f)
    L = ct.series(K, P)  # e -> u -> y
    eye = np.eye(2)
    closed = ct.feedback(L, eye)
    effort = ct.feedback(K, P)
    H = ct.series(P, K)  # u -> y -> K y
    margins = {}
    for i, name in enumerate(("tau", "F")):
        mask = np.diag([0.0 if j == i else 1.0 for j in range(2)])
        margins[name] = margins_of(ct.feedback(H, mask)[i, i])
    if scheme != "balancing_tracking":
        margins["e_phi"] = margins_of(L[0, 0])
    return SchemeLoop(
        scheme,
        label,
        micro,
        macro,
        op,
        P,
        K,
        L,
        closed,
        effort,
        np.sort_complex(np.linalg.eigvals(closed.A)),
        margins,
        nyquist_count(L, closed),
        step_metrics(closed[0, 0], t_end=30.0),
    )


def all_scheme_loops(
    op: OperatingPoint | None = None, tables: tuple[str, ...] = ("section", "3-3", "3-4")
) -> list[SchemeLoop]:
    return [scheme_loop(s, t, op) for t in tables for s in SCHEMES]
