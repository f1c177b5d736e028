"""Equilibria and linearized state-space models of the joint: eq. 3-1 and the plant's equations.

Two nonlinear models, each linearized analytically at an operating point (m, phi_0, a_0):

**(a) simplified** (report chapter 3, eq. 3-1, table 3-2: k_g = k_G = n = 1, no actuators)

    m l^2 phi'' + (k a r - m g l) sin(phi) = tau                                     (3-1)
    k a - k r cos(phi) = F          (massless nut: a = F/k + r cos(phi))

state x = [phi, phi'], inputs u = [tau, F] (``nut="free"``) or u = [tau, a] (``nut="position"``,
section 3-2: the nut position is the input). With U = k a_0 r - m g l (the unbalance, N m):

    free:      A = [[0, 1], [(k r^2 sin^2 phi_0 - U cos phi_0)/(m l^2), 0]]
               B = [[0, 0], [1/(m l^2), -r sin(phi_0)/(m l^2)]]
               da = dF/k - r sin(phi_0) dphi
    position:  A = [[0, 1], [-U cos(phi_0)/(m l^2), 0]]
               B = [[0, 0], [1/(m l^2), -k r sin(phi_0)/(m l^2)]]

**(b) full**: the right-hand side the emulator integrates (``mm_sim.model.dynamics``, report
eq. 2-1 .. 2-3), state x = [beta, beta', theta, theta', I_m, I_M] (``inductive``) or its first
four (``quasi_static``, I = (V - k_b q')/R, eq. 2-4), inputs u = [V_m, V_M]. With
J = J_m + m l^2/k_g^2, phi = beta/k_g, a = n theta/k_G, s = sin(phi_0), c = cos(phi_0):

    d beta''/d beta  = -U c /(k_g^2 J)          d beta''/d theta  = -k r (n/k_G) s /(k_g J)
    d theta''/d beta = -(n/k_G) k r s /(k_g J_M)  d theta''/d theta = -(n/k_G)^2 k / J_M
    d beta''/d beta' = -B_m/J,   d beta''/d I_m = k_i/J
    d I_m'/d (beta', I_m, V_m) = (-k_b, -R_m, 1)/L_m
    (quasi_static: d beta''/d beta' = -(B_m + k_i k_b/R_m)/J,  d beta''/d V_m = k_i/(R_m J))

and likewise for the macro motor; past a hard stop the contact's -K (x - x_stop) - D x' adds
-K/(k_g^2 J) and -D/(k_g^2 J) (link), -K_n (n/k_G)^2/J_M and -D_n (n/k_G)^2/J_M (nut).
``inputs="force"`` replaces the electrics by ideal current sources: u = [tau, F] with tau the
micro motor's torque at the link [N m] (k_g k_i I_m) and F the macro motor's force along the screw
[N] ((k_G/n) k_I I_M). ``nut="position"`` removes the macro motor's states and makes a an input
(the nut held, or servoed ideally: the report's section 2-5 reading, 'a' a parameter).

Outputs (both models) y = [phi, a, beta, theta] with beta = k_g phi, theta = k_G a/n.

An operating point is *held*: the inputs u_0 are those with f(x_0, u_0) = 0 (the micro torque
tau_0 = U sin(phi_0), the nut force F_0 = k (a_0 - r cos phi_0)), so any point in the ranges
linearizes. An *equilibrium* (section 2-5) is an unforced one, tau_0 = 0 (V_m = 0 with the
quasi-static currents at rest): the balance point a_0 = a* = m g l/(k r) at any angle, or the
rest angles phi_0 = 0, pi at any nut position; ``equilibrium`` refuses anything else, naming it.
The check of the Jacobians against the plant's own code: ``finite_differences``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import control as ct
import numpy as np

from mm_msgs_py.validation import Validated, quantity
from mm_sim.model.dynamics import JointModel
from mm_sim.model.params import PlantParams

DEG = math.pi / 180.0
PAYLOAD_RANGE = (0.35, 2.0)  # kg: the payloads the controllers are designed for
LINK_RANGE = (30.0 * DEG, 150.0 * DEG)  # rad: the link's working range
REST_ANGLES = (0.0, math.pi)  # rad: where an unbalanced, unforced link comes to rest
BALANCE_TOLERANCE = 1e-6  # m: a nut this close to a* is at the balance point
MODELS = ("simplified", "full")
ELECTRICAL_MODELS = ("inductive", "quasi_static")
INPUT_KINDS = ("voltage", "force")
NUT_MODES = ("free", "position")
OUTPUTS = ("phi", "a", "beta", "theta")


class OperatingPointError(ValueError):
    """An operating point outside the payload range, the link range or the nut travel."""


class NoEquilibriumError(OperatingPointError):
    """No unforced equilibrium at the requested (m, phi, a)."""


@dataclass(frozen=True)
class SimplifiedParams(Validated):
    """Report table 3-2: the simplified model of chapter 3 (no actuators, unit gearing)."""

    gravity: float = quantity(9.8, "m/s^2", 0.0, 20.0, "g")
    spring_radius: float = quantity(0.075, "m", 1e-3, 1.0, "r")
    link_length: float = quantity(0.4, "m", 1e-2, 5.0, "l")
    spring_stiffness: float = quantity(568.0, "N/m", 1.0, 1e5, "k")
    screw_lead: float = quantity(1.0, "m/rad", 1e-6, 10.0, "n (table 3-2: 1)")
    macro_gear_ratio: float = quantity(1.0, "-", 0.01, 1e3, "k_G (table 3-2: 1)")
    micro_gear_ratio: float = quantity(1.0, "-", 1.0, 1e4, "k_g (table 3-2: 1)")

    def balance_point(self, m: float) -> float:
        """a* = m g l / (k r) [m]."""
        return m * self.gravity * self.link_length / (self.spring_stiffness * self.spring_radius)


@dataclass(frozen=True)
class OperatingPoint:
    """Payload m [kg], link angle phi [rad], nut position a [m]."""

    mass: float
    phi: float
    a: float

    @property
    def phi_deg(self) -> float:
        return self.phi / DEG

    def describe(self) -> str:
        return f"m = {self.mass:g} kg, phi = {self.phi_deg:.4g} deg, a = {self.a:.4f} m"


def balance_point(m: float, params: PlantParams | None = None) -> float:
    """a* = m g l / (k r) [m] (the plant's and table 3-2's values agree)."""
    return (params or PlantParams()).link.balance_point(m)


def operating_point(
    mass: float, phi: float, a: float | None = None, params: PlantParams | None = None
) -> OperatingPoint:
    """A checked operating point (``a=None``: the balance point). The link angle must lie in
    30..150 deg or be a rest angle (0, 180 deg); the payload in 0.35..2 kg; the nut in its
    travel. A point outside raises ``OperatingPointError`` naming the value and the range."""
    p = params or PlantParams()
    lo, hi = PAYLOAD_RANGE
    if not (math.isfinite(mass) and lo <= mass <= hi):
        raise OperatingPointError(
            f"payload m = {mass:g} kg is outside the payload range {lo:g}..{hi:g} kg"
        )
    rest = any(abs(phi - r) < 1e-12 for r in REST_ANGLES)
    if not (
        math.isfinite(phi) and (LINK_RANGE[0] - 1e-12 <= phi <= LINK_RANGE[1] + 1e-12 or rest)
    ):
        raise OperatingPointError(
            f"link angle phi = {phi / DEG:g} deg is outside the link range "
            f"{LINK_RANGE[0] / DEG:g}..{LINK_RANGE[1] / DEG:g} deg (0 and 180 deg, where an "
            "unbalanced link comes to rest, are the only angles allowed outside it)"
        )
    a = balance_point(mass, p) if a is None else a
    st = p.stops
    if not (math.isfinite(a) and st.nut_min - 1e-12 <= a <= st.nut_max + 1e-12):
        raise OperatingPointError(
            f"nut position a = {a:g} m is outside the nut travel {st.nut_min:g}..{st.nut_max:g} m"
        )
    return OperatingPoint(float(mass), float(phi), float(a))


@dataclass(frozen=True, eq=False)
class LinearModel:
    """x' = A dx + B du, dy = C dx + D du about (x0, u0); y = [phi, a, beta, theta]."""

    model: str  # "simplified" | "full"
    electrical: str | None  # "inductive" | "quasi_static" | None (force inputs, simplified)
    nut: str  # "free" | "position"
    op: OperatingPoint
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    x0: np.ndarray
    u0: np.ndarray
    outputs: tuple[str, ...] = OUTPUTS
    stops: bool = True  # the emulator's hard stops are part of the model (full model)

    @property
    def name(self) -> str:
        parts = [
            self.model,
            self.electrical or "",
            f"nut {self.nut}",
            "inputs " + ",".join(self.inputs),
        ]
        return ", ".join(p for p in parts if p)

    @property
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of A [1/s], sorted by real part (slowest first: largest real part)."""
        return sort_eigenvalues(np.linalg.eigvals(self.A))

    def ss(self) -> ct.StateSpace:
        return ct.ss(
            self.A,
            self.B,
            self.C,
            self.D,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=list(self.outputs),
        )

    def tf(self, output: str, input_: str) -> ct.TransferFunction:
        """The SISO transfer function output/input, cancelled to a minimal realization."""
        sys = self.ss()[self.outputs.index(output), self.inputs.index(input_)]
        return clean_tf(ct.minreal(ct.tf(sys), tol=1e-7, verbose=False))


def clean_tf(tf: ct.TransferFunction, rel: float = 1e-12) -> ct.TransferFunction:
    """A SISO transfer function with round-off coefficients (below rel * the largest) zeroed."""
    num, den = (np.array(c[0][0], dtype=float) for c in (tf.num, tf.den))
    for c in (num, den):
        c[np.abs(c) < rel * np.max(np.abs(c))] = 0.0
    return ct.tf(num, den)


def sort_eigenvalues(values: Sequence[complex]) -> np.ndarray:
    vals = np.asarray(values, dtype=complex)
    return vals[np.lexsort((vals.imag, -vals.real))]


def _check_choice(name: str, value: object, choices: Sequence[object]) -> None:
    if value not in choices:
        raise ValueError(f"{name} = {value!r} is not one of {tuple(choices)}")


# --- (a) the simplified model, eq. 3-1 -------------------------------------------------------
def simplified_derivatives(
    x: Sequence[float],
    u: Sequence[float],
    m: float,
    nut: str = "free",
    sp: SimplifiedParams | None = None,
) -> np.ndarray:
    """Eq. 3-1 as a nonlinear ODE: x = [phi, phi'], u = [tau, F] (free) or [tau, a] (position)."""
    sp = sp or SimplifiedParams()
    k, r, g, ell = sp.spring_stiffness, sp.spring_radius, sp.gravity, sp.link_length
    phi = x[0]
    a = u[1] / k + r * math.cos(phi) if nut == "free" else u[1]
    return np.array([x[1], (u[0] - (k * a * r - m * g * ell) * math.sin(phi)) / (m * ell * ell)])


def exact_sin(phi: float) -> float:
    """sin(phi), exactly 0 at the rest angles 0 and pi (math.sin(pi) leaves 1.2e-16, which
    would couple the nut to the link where it has no lever)."""
    s = math.sin(phi)
    return 0.0 if abs(s) < 1e-12 else s


def linearize_simplified(
    op: OperatingPoint, nut: str = "free", sp: SimplifiedParams | None = None
) -> LinearModel:
    """Eq. 3-1 linearized at the held operating point (see the module docstring)."""
    _check_choice("nut", nut, NUT_MODES)
    sp = sp or SimplifiedParams()
    k, r, g, ell = sp.spring_stiffness, sp.spring_radius, sp.gravity, sp.link_length
    m, phi, a = op.mass, op.phi, op.a
    s, c = exact_sin(phi), math.cos(phi)
    J = m * ell * ell
    U = k * a * r - m * g * ell
    kg, kG, n = sp.micro_gear_ratio, sp.macro_gear_ratio, sp.screw_lead
    tau0, F0 = U * s, k * (a - r * c)
    if nut == "free":
        A = np.array([[0.0, 1.0], [(k * r * r * s * s - U * c) / J, 0.0]])
        B = np.array([[0.0, 0.0], [1.0 / J, -r * s / J]])
        a_row, a_in = np.array([-r * s, 0.0]), np.array([0.0, 1.0 / k])
        inputs, u0 = ("tau", "F"), np.array([tau0, F0])
    else:
        A = np.array([[0.0, 1.0], [-U * c / J, 0.0]])
        B = np.array([[0.0, 0.0], [1.0 / J, -k * r * s / J]])
        a_row, a_in = np.zeros(2), np.array([0.0, 1.0])
        inputs, u0 = ("tau", "a_set"), np.array([tau0, a])
    C = np.vstack([[1.0, 0.0], a_row, [kg, 0.0], a_row * kG / n])
    D = np.vstack([np.zeros(2), a_in, np.zeros(2), a_in * kG / n])
    return LinearModel(
        "simplified",
        None,
        nut,
        op,
        A,
        B,
        C,
        D,
        ("phi", "phi_rate"),
        inputs,
        np.array([phi, 0.0]),
        u0,
    )


# --- (b) the full model, the plant's equations ------------------------------------------------
def plant_params(electrical: str, params: PlantParams | None = None) -> PlantParams:
    _check_choice("electrical", electrical, ELECTRICAL_MODELS)
    return dataclasses.replace(params or PlantParams(), electrical_model=electrical)


def _contact_terms(jm: JointModel, phi: float, a: float) -> tuple[float, float, float, float]:
    """(K_l, D_l, K_n, D_n) active at (phi, a): the stop contacts' stiffness and damping."""
    st = jm.params.stops
    link = not st.link_min <= phi <= st.link_max
    nut = not st.nut_min <= a <= st.nut_max
    return (
        st.link_stiffness if link else 0.0,
        jm.link_contact_damping if link else 0.0,
        st.nut_stiffness if nut else 0.0,
        jm.nut_contact_damping if nut else 0.0,
    )


def _full_trim(jm: JointModel, phi: float, a: float, stops: bool) -> tuple[float, float]:
    """(micro motor torque k_i I_m, macro motor torque k_I I_M) [N m] holding (phi, a) at rest."""
    p = jm.params
    lk, tr = p.link, p.transmission
    kg, kG, n = tr.micro_gear_ratio, tr.macro_gear_ratio, tr.screw_lead
    U = lk.spring_stiffness * a * lk.spring_radius - jm.payload_mass * lk.gravity * lk.link_length
    tau_link = jm.link_contact_torque(phi, 0.0) if stops else 0.0
    f_stop = jm.nut_contact_force(a, 0.0) if stops else 0.0
    micro = (U * math.sin(phi) - tau_link) / kg
    macro = (n / kG) * (jm.spring_force_on_nut(phi, a) - f_stop)
    return micro, macro


def linearize_full(
    op: OperatingPoint,
    electrical: str = "quasi_static",
    inputs: str = "voltage",
    nut: str = "free",
    params: PlantParams | None = None,
    stops: bool = True,
) -> LinearModel:
    """The plant's equations (``JointModel.derivatives``) linearized analytically at the held
    operating point (formulas in the module docstring). ``stops=False``: without the
    emulator's hard stops (the report's model; needed at 0 and 180 deg, beyond the stops)."""
    _check_choice("inputs", inputs, INPUT_KINDS)
    _check_choice("nut", nut, NUT_MODES)
    p = plant_params(electrical, params)
    jm = JointModel.from_params(p, op.mass)
    lk, tr, mi, ma = p.link, p.transmission, p.micro, p.macro
    kg, kG, n = tr.micro_gear_ratio, tr.macro_gear_ratio, tr.screw_lead
    k, r = lk.spring_stiffness, lk.spring_radius
    J, JM = jm.micro_inertia, ma.rotor_inertia
    phi, a = op.phi, op.a
    s, c = math.sin(phi), math.cos(phi)
    U = k * a * r - op.mass * lk.gravity * lk.link_length
    K_l, D_l, K_n, D_n = _contact_terms(jm, phi, a) if stops else (0.0, 0.0, 0.0, 0.0)
    micro_torque, macro_torque = _full_trim(jm, phi, a, stops)
    inductive = electrical == "inductive" and inputs == "voltage"

    # mechanical rows: beta'' and theta'' as linear forms in (beta, beta', theta, theta')
    bb = -U * c / (kg * kg * J) - K_l / (kg * kg * J)
    bw = -mi.viscous_damping / J - D_l / (kg * kg * J)
    bt = -k * r * (n / kG) * s / (kg * J)
    tb = -(n / kG) * k * r * s / (kg * JM)
    tt = -((n / kG) ** 2) * k / JM - K_n * (n / kG) ** 2 / JM
    tw = -ma.viscous_damping / JM - D_n * (n / kG) ** 2 / JM
    names = ["beta", "beta_rate", "theta", "theta_rate"]
    A = np.array(
        [[0.0, 1.0, 0.0, 0.0], [bb, bw, bt, 0.0], [0.0, 0.0, 0.0, 1.0], [tb, 0.0, tt, tw]]
    )
    B = np.zeros((4, 2))
    x0 = [kg * phi, 0.0, kG * a / n, 0.0]
    if inputs == "force":  # ideal current sources: tau at the link, F along the screw
        B[1, 0], B[3, 1] = 1.0 / (kg * J), (n / kG) / JM
        u0 = [kg * micro_torque, (kG / n) * macro_torque]
        in_names = ["tau", "F"]
    elif not inductive:  # quasi-static: I = (V - k_b q')/R
        A[1, 1] -= mi.torque_constant * mi.back_emf_constant / (mi.resistance * J)
        A[3, 3] -= ma.torque_constant * ma.back_emf_constant / (ma.resistance * JM)
        B[1, 0] = mi.torque_constant / (mi.resistance * J)
        B[3, 1] = ma.torque_constant / (ma.resistance * JM)
        u0 = [
            mi.resistance * micro_torque / mi.torque_constant,
            ma.resistance * macro_torque / ma.torque_constant,
        ]
        in_names = ["V_m", "V_M"]
    else:  # inductive: currents are states
        A = np.pad(A, ((0, 2), (0, 2)))
        A[1, 4], A[3, 5] = mi.torque_constant / J, ma.torque_constant / JM
        A[4, 1], A[4, 4] = -mi.back_emf_constant / mi.inductance, -mi.resistance / mi.inductance
        A[5, 3], A[5, 5] = -ma.back_emf_constant / ma.inductance, -ma.resistance / ma.inductance
        B = np.zeros((6, 2))
        B[4, 0], B[5, 1] = 1.0 / mi.inductance, 1.0 / ma.inductance
        i_m0, i_M0 = micro_torque / mi.torque_constant, macro_torque / ma.torque_constant
        x0 += [i_m0, i_M0]
        u0 = [mi.resistance * i_m0, ma.resistance * i_M0]
        names += ["I_m", "I_M"]
        in_names = ["V_m", "V_M"]
    C = np.zeros((4, A.shape[0]))
    C[0, 0], C[1, 2], C[2, 0], C[3, 2] = 1.0 / kg, n / kG, 1.0, 1.0
    D = np.zeros((4, 2))
    if nut == "position":  # the macro states leave; a becomes the second input
        keep = [i for i, name in enumerate(names) if name in ("beta", "beta_rate", "I_m")]
        theta_col = A[keep][:, 2]
        A = A[np.ix_(keep, keep)]
        B = np.column_stack([B[keep, 0], theta_col * kG / n])
        C = np.vstack(
            [
                np.eye(len(keep))[0] / kg,
                np.zeros(len(keep)),
                np.eye(len(keep))[0],
                np.zeros(len(keep)),
            ]
        )
        D = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [0.0, kG / n]])
        names = [names[i] for i in keep]
        x0 = [x0[i] for i in keep]
        u0 = [u0[0], a]
        in_names = [in_names[0], "a_set"]
    return LinearModel(
        "full",
        None if inputs == "force" else electrical,
        nut,
        op,
        A,
        B,
        C,
        D,
        tuple(names),
        tuple(in_names),
        np.array(x0, dtype=float),
        np.array(u0, dtype=float),
        stops=stops,
    )


def linearize(
    model: str,
    op: OperatingPoint,
    electrical: str = "quasi_static",
    inputs: str = "voltage",
    nut: str = "free",
    params: PlantParams | None = None,
) -> LinearModel:
    """``linearize_simplified`` (inputs are always [tau, F] or [tau, a]) or ``linearize_full``."""
    _check_choice("model", model, MODELS)
    if model == "simplified":
        if inputs == "voltage" and electrical not in ELECTRICAL_MODELS:
            raise ValueError(f"electrical = {electrical!r} is not one of {ELECTRICAL_MODELS}")
        return linearize_simplified(op, nut)
    return linearize_full(op, electrical, inputs, nut, params)


# --- equilibria ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Equilibrium:
    """An unforced equilibrium (section 2-5): no micro torque, the nut held where it is."""

    op: OperatingPoint
    kind: str  # "balance" (a = a*, any angle) | "upright" (phi = 0) | "hanging" (phi = pi)
    balance_point: float  # a* [m]

    @property
    def offset(self) -> float:
        """a - a* [m]: > 0 the spring wins (the link is pulled to 0 deg), < 0 gravity wins."""
        return self.op.a - self.balance_point


def equilibrium(
    mass: float, phi: float, a: float | None = None, params: PlantParams | None = None
) -> Equilibrium:
    """The unforced equilibrium at (m, phi, a) (``a=None``: the balance point), or
    ``NoEquilibriumError`` naming the nut position, the angle and what would be one."""
    op = operating_point(mass, phi, a, params)
    a_star = balance_point(op.mass, params)
    if abs(op.a - a_star) <= BALANCE_TOLERANCE:
        return Equilibrium(op, "balance", a_star)
    if abs(op.phi) < 1e-12:
        return Equilibrium(op, "upright", a_star)
    if abs(op.phi - math.pi) < 1e-12:
        return Equilibrium(op, "hanging", a_star)
    falls = (
        "0 deg (a > a*: the spring wins)" if op.a > a_star else "180 deg (a < a*: gravity wins)"
    )
    raise NoEquilibriumError(
        f"nut position a = {op.a:.4f} m has no equilibrium at phi = {op.phi_deg:g} deg with "
        f"m = {op.mass:g} kg: with no micro torque the link rests only at the balance point "
        f"a* = m g l/(k r) = {a_star:.4f} m (at any angle) or at phi = 0 or 180 deg; from "
        f"{op.phi_deg:g} deg it falls towards {falls}"
    )
