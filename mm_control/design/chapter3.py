"""Report chapter 3, sections 3-1 and 3-2: the simplified model's transfer functions, the
macro actuator's PD, its root locus (figure 3-2) and its poles over the workspace (figure 3-3).

Eq. 3-1 linearized at the balance point a = a* = m g l/(k r), any angle phi_e (the term
(k a r - m g l) cos(phi_e) vanishes there), with the inputs tau and F (section 3-2's end):

    m l^2 phi'' + k r sin(phi_e) da = tau,        k r sin(phi_e) dphi + k da = F

    phi/tau = 1 / (m l^2 s^2 - k (r sin phi_e)^2)          a/tau = -r sin(phi_e) / (same)
    phi/F   = -r sin(phi_e) / (m l^2 s^2 - k (r sin phi_e)^2)   a/F = m l^2 s^2 / (k (same))

(poles +-r sin(phi_e) sqrt(k/(m l^2)): +-3.87 rad/s at 60 deg and 1 kg -- one in the RHP).
With the nut position as the input (section 3-2, tau = 0):

    G(s) = phi(s)/a(s) = -k r sin(phi_e) / (m l^2 s^2) = -z / s^2,   z = k r sin(phi_e)/(m l^2)

and the PD C_M(s) = -k_p (k_d/k_p s + 1) = -k_p (0.3 s + 1). The report writes the closed loop
with the derivative on the measured angle, a = -k_d phi s + k_p (phi_d - phi) (its gains are
negative there: k_p -> -0.3, k_d -> -0.09):

    phi/phi_d = k_p z / (s^2 + k_d z s + k_p z)          ("measurement": no zero)

while figure 3-2's root locus is that of G(s) C_M(s) in unity feedback, the same poles with the
zero of the PD in the closed loop:

    phi/phi_d = k_p z (0.3 s + 1) / (s^2 + 0.3 k_p z s + k_p z)     ("error": zero at -3.33)

The design claim (k_p = 0.3: settling < 1.5 s, overshoot < 5 % at 60 deg, 1 kg) is checked on
both; the 1.5 s boundary of figure 3-2 is the line Re(s) = -4/1.5 (2 % settling ~ 4/sigma).

At the rest angles phi_e = 0 (upright) and pi (hanging) the nut has no lever on the link:
d tau/d a = -k r sin(phi_e) = 0, and at a* the unbalance (k a r - m g l) is zero too, so eq. 3-1
linearizes to m l^2 phi'' = tau with no gravity (nor spring) term: z = 0, G(s) = 0. The PD on
the nut then cannot move the link: both closed-loop poles stay at s = 0 for every k_p (the root
locus is one point) and the step response is flat, which ``StepMetrics.response`` says ("no
response") instead of settling figures.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import control as ct
import numpy as np

from mm_control.design.linearization import (
    DEG,
    OperatingPoint,
    SimplifiedParams,
    exact_sin,
    operating_point,
    sort_eigenvalues,
)

DESIGN_ANGLE = 60.0 * DEG  # rad: the report's design point
DESIGN_MASS = 1.0  # kg
DESIGN_KP = 0.3  # k_p of section 3-2
DESIGN_RATIO = 0.3  # k_d / k_p
SETTLING_SPEC = 1.5  # s
OVERSHOOT_SPEC = 5.0  # %
SETTLING_BAND = 0.02  # the 2 % settling band
DERIVATIVE_KINDS = ("measurement", "error")


def design_point(mass: float = DESIGN_MASS, phi: float = DESIGN_ANGLE) -> OperatingPoint:
    """The balance point a* at (m, phi), checked against the ranges."""
    return operating_point(mass, phi, None)


def settling_boundary(settling_time: float = SETTLING_SPEC) -> float:
    """Re(s) left of which a pole settles (2 %) within ``settling_time``: -4 / t_s [1/s]."""
    return -4.0 / settling_time


def _z(op: OperatingPoint, sp: SimplifiedParams) -> float:
    lever = sp.spring_stiffness * sp.spring_radius * exact_sin(op.phi)
    return lever / (op.mass * sp.link_length**2)


def nut_has_no_lever(op: OperatingPoint) -> bool:
    """At 0 and 180 deg the nut's position exerts no torque on the link (z = 0)."""
    return exact_sin(op.phi) == 0.0


def transfer_functions(
    op: OperatingPoint, sp: SimplifiedParams | None = None
) -> dict[str, ct.TransferFunction]:
    """phi/tau, a/tau, phi/F, a/F of eq. 3-1 at the balance point (the formulas above)."""
    sp = sp or SimplifiedParams()
    k, r, ell = sp.spring_stiffness, sp.spring_radius, sp.link_length
    J = op.mass * ell * ell
    rs = r * exact_sin(op.phi)
    den = [J, 0.0, -k * rs * rs]
    return {
        "phi/tau": ct.tf([1.0], den),
        "a/tau": ct.tf([-rs], den),
        "phi/F": ct.tf([-rs], den),
        "a/F": ct.tf([J, 0.0, 0.0], [k * c for c in den]),
    }


def macro_plant(op: OperatingPoint, sp: SimplifiedParams | None = None) -> ct.TransferFunction:
    """G(s) = phi/a = -k r sin(phi_e) / (m l^2 s^2) (section 3-2)."""
    return ct.tf([-_z(op, sp or SimplifiedParams())], [1.0, 0.0, 0.0])


def pd_controller(kp: float = DESIGN_KP, ratio: float = DESIGN_RATIO) -> ct.TransferFunction:
    """C_M(s) = -k_p (ratio s + 1) [m/rad]."""
    return ct.tf([-kp * ratio, -kp], [1.0])


STEP_RESPONSES = ("settles", "unstable", "undamped", "no response", "too slow")


@dataclass(frozen=True)
class StepMetrics:
    """Of a unit step: 2 % settling time [s], overshoot [%], rise time (10-90 %) [s], peak, and
    what the response does. ``response``: "settles" (the figures are python-control's
    step_info), "unstable" (a pole in the right half plane: it diverges), "undamped" (a pole on
    the imaginary axis, none to the right: it oscillates or drifts for ever), "no response" (the
    output does not move: a zero transfer function), "too slow" (stable, but not within 90 %
    of its final value by the end of the window). For all but "settles" the settling time is
    inf and overshoot and rise time are NaN (undefined); the peak is max |y| in the window."""

    settling_time: float
    overshoot: float
    rise_time: float
    peak: float
    response: str = "settles"

    def meets(self, settling: float = SETTLING_SPEC, overshoot: float = OVERSHOOT_SPEC) -> bool:
        return (
            self.response == "settles"
            and self.settling_time < settling
            and self.overshoot < overshoot
        )


def step_response(
    sys: ct.LTI, t_end: float = 20.0, dt: float = 1e-3
) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) of a unit step of a SISO system, exact at the samples (ZOH of a constant input)."""
    ss = sys if isinstance(sys, ct.StateSpace) else ct.ss(sys)
    d = ct.c2d(ss, dt, "zoh")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (d.A, d.B, d.C, d.D))
    n = round(t_end / dt) + 1
    x, y = np.zeros(A.shape[0]), np.zeros(n)
    for k in range(n):
        y[k] = (C @ x + D[:, 0])[0]
        x = A @ x + B[:, 0]
    return np.arange(n) * dt, y


def _step_kind(sys: ct.LTI, y: np.ndarray) -> tuple[str, float]:
    """What a step response does (one of ``STEP_RESPONSES``) and its final value, from the
    minimal realization (a mode the output never sees, such as a controller's integrator whose
    output has no lever on it, does not count): a pole with a real part within 1e-9 |p| (at
    least 1e-12 1/s) of zero counts as on the imaginary axis."""
    if not np.any(np.abs(y) > 0.0):
        return "no response", 0.0
    minimal = ct.minreal(ct.tf(sys), tol=1e-7, verbose=False)
    poles = np.asarray(ct.poles(minimal), dtype=complex)
    tol = 1e-9 * np.maximum(np.abs(poles), 1e-3)
    if np.any(poles.real > tol):
        return "unstable", math.nan
    if np.any(poles.real >= -tol):
        return "undamped", math.nan
    final = float(np.real(ct.dcgain(sys)))
    if not math.isfinite(final):
        final = float(np.real(ct.dcgain(minimal)))
    if not (math.isfinite(final) and final != 0.0 and np.any(y / final >= 0.9)):
        return "too slow", final
    return "settles", final


def step_metrics(sys: ct.LTI, t_end: float = 20.0, dt: float = 5e-4) -> StepMetrics:
    """Step metrics of a SISO system (python-control's step_info on our exact response:
    the 2 % band, rise 10-90 %), or what the response does where they do not exist."""
    t, y = step_response(sys, t_end, dt)
    kind, final = _step_kind(sys, y)
    if kind != "settles":
        return StepMetrics(math.inf, math.nan, math.nan, float(np.max(np.abs(y))), kind)
    info = ct.step_info(y, T=t, yfinal=final, SettlingTimeThreshold=SETTLING_BAND)
    return StepMetrics(
        float(info["SettlingTime"]),
        float(info["Overshoot"]),
        float(info["RiseTime"]),
        float(info["Peak"]),
    )


@dataclass(frozen=True, eq=False)
class PDLoop:
    """Section 3-2's closed loop phi/phi_d with C_M(s) = -k_p (ratio s + 1)."""

    op: OperatingPoint
    kp: float
    ratio: float
    derivative: str  # "measurement" (the report's closed-loop equation) | "error" (G C_M)
    closed_loop: ct.TransferFunction
    poles: np.ndarray  # 1/s
    zeros: np.ndarray
    metrics: StepMetrics

    @property
    def damping(self) -> np.ndarray:
        return damping_of(self.poles)

    @property
    def settling_estimate(self) -> float:
        """4 / sigma of the slowest pole [s]."""
        return settling_estimate(self.poles)

    @property
    def meets_claim(self) -> bool:
        return self.metrics.meets()


def damping_of(poles: Sequence[complex]) -> np.ndarray:
    """zeta = -Re(p)/|p| of each pole (1 for a real stable pole, NaN at the origin)."""
    p = np.asarray(poles, dtype=complex)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.abs(p) > 0, -p.real / np.abs(p), np.nan)


def settling_estimate(poles: Sequence[complex]) -> float:
    """4 / sigma of the slowest pole [s] (inf if a pole is not in the LHP)."""
    sigma = -float(np.max(np.asarray(poles, dtype=complex).real))
    return 4.0 / sigma if sigma > 0 else math.inf


def section_3_2_loop(
    op: OperatingPoint | None = None,
    kp: float = DESIGN_KP,
    ratio: float = DESIGN_RATIO,
    derivative: str = "measurement",
    sp: SimplifiedParams | None = None,
) -> PDLoop:
    """The macro-only PD loop of section 3-2 at ``op`` (default: 60 deg, 1 kg, balanced)."""
    if derivative not in DERIVATIVE_KINDS:
        raise ValueError(f"derivative = {derivative!r} is not one of {DERIVATIVE_KINDS}")
    op = op or design_point()
    z = _z(op, sp or SimplifiedParams())
    den = [1.0, kp * ratio * z, kp * z]
    num = [kp * z] if derivative == "measurement" else [kp * z * ratio, kp * z]
    T = ct.tf(num, den)
    return PDLoop(
        op,
        kp,
        ratio,
        derivative,
        T,
        sort_eigenvalues(np.roots(den)),
        np.roots(num) if len(num) > 1 else np.array([]),
        step_metrics(T),
    )


@dataclass(frozen=True, eq=False)
class RootLocus:
    """Roots of s^2 + k z (ratio s + 1) = 0 over the gains k_p (figure 3-2)."""

    op: OperatingPoint
    ratio: float
    gains: np.ndarray
    loci: np.ndarray  # (len(gains), 2) complex
    design_gain: float
    design_poles: np.ndarray
    boundary: float  # Re(s) of the 1.5 s settling boundary

    @property
    def gains_meeting_boundary(self) -> tuple[float, float]:
        """The range of k_p whose poles all lie left of the boundary (nan, nan if none)."""
        ok = np.all(self.loci.real < self.boundary, axis=1)
        if not ok.any():
            return math.nan, math.nan
        return float(self.gains[ok].min()), float(self.gains[ok].max())


def root_locus(
    op: OperatingPoint | None = None,
    ratio: float = DESIGN_RATIO,
    gains: Sequence[float] | None = None,
    design_gain: float = DESIGN_KP,
    sp: SimplifiedParams | None = None,
) -> RootLocus:
    """The root locus of G(s) C_M(s) = k_p z (ratio s + 1)/s^2 (python-control's map)."""
    op = op or design_point()
    z = _z(op, sp or SimplifiedParams())
    if gains is None:  # log-spaced, dense around the break-in gain 4/(ratio^2 z)
        gains = np.logspace(-4, 2, 600)
        if z != 0.0:
            k_in = 4.0 / (ratio * ratio * z)
            gains = np.unique(np.concatenate([gains, np.linspace(0.5, 2, 400) * k_in]))
    k = np.asarray(gains, dtype=float)
    if z == 0.0:  # 0 or 180 deg: G(s) = 0, s^2 = 0 for every gain (see the module docstring)
        loci = np.zeros((len(k), 2), dtype=complex)
    else:
        loop = ct.tf([z * ratio, z], [1.0, 0.0, 0.0])  # G C_M / k_p (both signs cancel)
        data = ct.root_locus_map(loop, gains=k)
        k, loci = np.asarray(data.gains), np.asarray(data.loci)
    design = sort_eigenvalues(np.roots([1.0, design_gain * ratio * z, design_gain * z]))
    return RootLocus(
        op,
        ratio,
        k,
        loci,
        design_gain,
        design,
        settling_boundary(),
    )


@dataclass(frozen=True, eq=False)
class PoleMap:
    """Closed-loop poles of section 3-2's PD over angle x mass (figure 3-3)."""

    angles: np.ndarray  # rad
    masses: np.ndarray  # kg
    poles: np.ndarray  # (len(angles), len(masses), 2) complex
    kp: float
    ratio: float

    def at(self, phi: float, mass: float) -> np.ndarray:
        i = int(np.argmin(np.abs(self.angles - phi)))
        j = int(np.argmin(np.abs(self.masses - mass)))
        return self.poles[i, j]

    @property
    def all_stable(self) -> bool:
        return bool(np.all(self.poles.real < 0))

    @property
    def slowest(self) -> complex:
        flat = self.poles.ravel()
        return complex(flat[np.argmax(flat.real)])

    @property
    def settling_range(self) -> tuple[float, float]:
        """(best, worst) 4/sigma over the map [s]."""
        est = [settling_estimate(p) for p in self.poles.reshape(-1, 2)]
        return min(est), max(est)


def pole_map(
    kp: float = DESIGN_KP,
    ratio: float = DESIGN_RATIO,
    angles: Sequence[float] | None = None,
    masses: Sequence[float] | None = None,
    sp: SimplifiedParams | None = None,
) -> PoleMap:
    """Poles over 30..150 deg x 0.35..2 kg (defaults: 10 deg steps, 12 masses)."""
    sp = sp or SimplifiedParams()
    ang = np.asarray(angles if angles is not None else np.arange(30, 151, 10) * DEG, float)
    ms = np.asarray(masses if masses is not None else np.linspace(0.35, 2.0, 12), float)
    poles = np.zeros((len(ang), len(ms), 2), dtype=complex)
    for i, phi in enumerate(ang):
        for j, m in enumerate(ms):
            z = _z(OperatingPoint(m, phi, sp.balance_point(m)), sp)
            poles[i, j] = sort_eigenvalues(np.roots([1.0, kp * ratio * z, kp * z]))
    return PoleMap(ang, ms, poles, kp, ratio)


def design_claim(op: OperatingPoint | None = None) -> dict[str, PDLoop]:
    """Section 3-2's claim at 60 deg, 1 kg: both readings of the PD (see the docstring)."""
    return {kind: section_3_2_loop(op, derivative=kind) for kind in DERIVATIVE_KINDS}
