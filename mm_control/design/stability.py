"""The open-loop equilibria classified by their eigenvalues (report section 2-5).

The report linearizes the first row of eq. 2-4 with the nut position a as a parameter,

    R_m/k_i (J_m k_g^2 + m l^2) phi'' + k_g^2 (R_m B_m/k_i + k_b) phi'
        + R_m/(k_i k_g) (k a r - m g l) sin(phi) = V_m

and states, with V_m = 0 (Lyapunov's first method):

1. a > a* = m g l/(k r): the link converges to 0 deg -- phi = 0 asymptotically stable;
2. a < a*: it converges to 180 deg -- phi = pi asymptotically stable;
3. a = a*: it keeps its angle -- one eigenvalue at 0, one in the LHP: marginally stable.

(and, implied, phi = pi for a > a* and phi = 0 for a < a* are unstable: the link leaves them.)

Here each equilibrium is linearized in every model: the simplified eq. 3-1 and the full model
(both electrical models), each with the nut *held* (``nut="position"``, the report's reading)
and *free* (``nut="free"``: V_M or F held, so the lead screw is back-driven by the spring's pull
through the macro motor). A free nut changes the balance point: the potential energy
V = k/2 (r^2 + a^2 - 2 a r cos phi) + m g l cos phi has the Hessian [[0, k r sin phi],
[k r sin phi, k]] at a = a*, whose determinant -(k r sin phi)^2 < 0 makes it a saddle --
with any damping the equilibrium is unstable (one real eigenvalue > 0).

The emulator adds what the report's model has not: hard stops at 10 and 170 deg. An unbalanced
link never reaches 0 or 180 deg; it rests on a stop, an equilibrium of its own
(``stop_equilibrium``), which the full model's Jacobian covers through the contact terms. The
rest angles 0 and 180 deg themselves are linearized without the stops (the report's model).

Classification of the eigenvalues lambda of A (tolerance: |Re| <= 1e-9 max(1, max|lambda|)):
all Re < 0 asymptotically stable; some Re > 0 unstable; otherwise marginally stable if the
eigenvalues on the imaginary axis are semisimple (as many eigenvectors as their multiplicity),
and unstable (a Jordan block: a drift that grows like t) if not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from mm_control.design.linearization import (
    DEG,
    ELECTRICAL_MODELS,
    NUT_MODES,
    LinearModel,
    OperatingPoint,
    balance_point,
    equilibrium,
    linearize_full,
    linearize_simplified,
    sort_eigenvalues,
)
from mm_sim.model.dynamics import JointModel
from mm_sim.model.params import PlantParams

ASYMPTOTICALLY_STABLE = "asymptotically stable"
MARGINALLY_STABLE = "marginally stable"
UNSTABLE = "unstable"
NUT_OFFSET = 0.05  # m: the off-balance nut positions are a* +- this (inside the travel)


def classify(A: np.ndarray) -> tuple[str, str]:
    """(classification, reason) of x' = A x by its eigenvalues (module docstring)."""
    lam = np.linalg.eigvals(A)
    tol = 1e-9 * max(1.0, float(np.max(np.abs(lam))))
    worst = float(np.max(lam.real))
    if worst > tol:
        return UNSTABLE, f"eigenvalue {worst:.4g} 1/s in the RHP"
    if worst < -tol:
        return ASYMPTOTICALLY_STABLE, "all eigenvalues in the LHP"
    on_axis = lam[np.abs(lam.real) <= tol]
    n = A.shape[0]
    for value in np.unique(np.round(on_axis, 9)):
        algebraic = int(np.sum(np.abs(on_axis - value) <= max(tol, 1e-9)))
        geometric = n - np.linalg.matrix_rank(A - value * np.eye(n), tol=max(tol, 1e-9))
        if geometric < algebraic:
            return UNSTABLE, f"{algebraic}-fold eigenvalue {value:.3g} with a Jordan block (drift)"
    return MARGINALLY_STABLE, f"{len(on_axis)} simple eigenvalue(s) on the imaginary axis"


@dataclass(frozen=True)
class EquilibriumCase:
    """One equilibrium of section 2-5 and what the report says of it."""

    label: str  # e.g. "a > a*, phi = 0 deg"
    op: OperatingPoint
    report_claim: str  # a classification, or "" where the report says nothing
    on_stop: bool = False  # the emulator's rest point on a hard stop (full model only)


@dataclass(frozen=True, eq=False)
class StabilityResult:
    """The eigenvalues of one equilibrium in one model variant, and the verdict."""

    case: EquilibriumCase
    model: str  # "simplified" | "full"
    electrical: str | None
    nut: str
    eigenvalues: np.ndarray  # 1/s, slowest (largest real part) first
    classification: str
    reason: str

    @property
    def agrees(self) -> bool | None:
        """Whether the classification is the report's (None: the report says nothing)."""
        if not self.case.report_claim:
            return None
        return self.classification == self.case.report_claim

    @property
    def variant(self) -> str:
        if self.model == "simplified":
            return "simplified eq. 3-1, " + ("a held" if self.nut == "position" else "F held")
        held = "nut held" if self.nut == "position" else "nut free (V_M held, back-drivable)"
        return f"full, {self.electrical}, {held}"


def stop_equilibrium(mass: float, a: float, params: PlantParams | None = None) -> OperatingPoint:
    """Where an unbalanced, unforced link of the emulator comes to rest: on the lower stop
    (a > a*) or the upper one (a < a*), at the angle where the contact's torque
    -K_l (phi - phi_stop) equals (k a r - m g l) sin(phi)."""
    p = params or PlantParams()
    jm = JointModel.from_params(p, mass)
    lk, st = p.link, p.stops
    U = lk.spring_stiffness * a * lk.spring_radius - mass * lk.gravity * lk.link_length
    if abs(U) < 1e-12:
        raise ValueError("the nut is at the balance point: the link rests anywhere")

    def h(phi: float) -> float:
        return U * math.sin(phi) - jm.link_contact_torque(phi, 0.0)

    if U > 0:  # pulled towards 0 deg: onto the lower stop
        phi = brentq(h, st.link_min - 0.2, st.link_min, xtol=1e-15)
    else:
        phi = brentq(h, st.link_max, st.link_max + 0.2, xtol=1e-15)
    return OperatingPoint(mass, phi, a)


def section_2_5_cases(
    mass: float, phi: float = 60.0 * DEG, params: PlantParams | None = None
) -> list[EquilibriumCase]:
    """The report's three sets of equilibria at payload ``mass`` (the balance point at
    ``phi``; the off-balance nut at a* +- 5 cm), both rest angles of each, and the emulator's
    rest points on its stops."""
    p = params or PlantParams()
    a_star = balance_point(mass, p)
    a_hi = min(a_star + NUT_OFFSET, p.stops.nut_max)
    a_lo = max(a_star - NUT_OFFSET, p.stops.nut_min)
    cases = [
        EquilibriumCase(
            f"a = a* = {a_star:.4f} m, phi = {phi / DEG:g} deg",
            equilibrium(mass, phi, None, p).op,
            MARGINALLY_STABLE,
        )
    ]
    for a, sign in ((a_hi, ">"), (a_lo, "<")):
        upright_claim = ASYMPTOTICALLY_STABLE if sign == ">" else UNSTABLE
        hanging_claim = UNSTABLE if sign == ">" else ASYMPTOTICALLY_STABLE
        for rest, claim in ((0.0, upright_claim), (math.pi, hanging_claim)):
            cases.append(
                EquilibriumCase(
                    f"a {sign} a* (a = {a:.4f} m), phi = {rest / DEG:g} deg",
                    equilibrium(mass, rest, a, p).op,
                    claim,
                )
            )
        stop = stop_equilibrium(mass, a, p)
        cases.append(
            EquilibriumCase(
                f"a {sign} a* (a = {a:.4f} m), on the stop at {stop.phi_deg:.4f} deg (emulator)",
                stop,
                "",
                on_stop=True,
            )
        )
    return cases


def analyse_case(
    case: EquilibriumCase,
    model: str,
    electrical: str | None,
    nut: str,
    params: PlantParams | None = None,
) -> StabilityResult:
    lin: LinearModel
    if model == "simplified":
        lin = linearize_simplified(case.op, nut)
    else:
        stops = case.on_stop  # 0 and 180 deg lie beyond the stops: the report's model there
        lin = linearize_full(
            case.op, electrical or "quasi_static", "voltage", nut, params, stops=stops
        )
    verdict, reason = classify(lin.A)
    return StabilityResult(
        case, model, lin.electrical, nut, sort_eigenvalues(lin.eigenvalues), verdict, reason
    )


def section_2_5(
    mass: float,
    phi: float = 60.0 * DEG,
    models: Sequence[str] = ("simplified", "full"),
    electrical: Sequence[str] = ELECTRICAL_MODELS,
    params: PlantParams | None = None,
) -> list[StabilityResult]:
    """Every case of ``section_2_5_cases`` in every requested model variant (the stop cases
    only in the full model: the simplified one has no stops)."""
    out = []
    for case in section_2_5_cases(mass, phi, params):
        for model in models:
            if case.on_stop and model == "simplified":
                continue
            for el in (None,) if model == "simplified" else tuple(electrical):
                for nut in NUT_MODES[::-1]:  # held first: the report's reading
                    out.append(analyse_case(case, model, el, nut, params))
    return out


def disagreements(results: Sequence[StabilityResult]) -> list[StabilityResult]:
    """The results whose classification is not the report's."""
    return [r for r in results if r.agrees is False]
