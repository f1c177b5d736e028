"""The analytic Jacobians checked against the plant's own code, by finite differences.

``plant_derivative_function(lin)`` is f(x, u) of a ``LinearModel``'s state and inputs built on
``mm_sim.model.dynamics.JointModel.derivatives`` -- the right-hand side the emulator integrates,
not a copy: force inputs become the voltages that drive those currents (quasi-static), a held
nut is put into the full state at rest. For the simplified model it is eq. 3-1
(``linearization.simplified_derivatives``). ``finite_difference_jacobians`` differentiates it
by central differences, dz_i = 1e-6 max(1, |z_i|).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from mm_control.design.linearization import LinearModel, plant_params, simplified_derivatives
from mm_sim.model.dynamics import JointModel
from mm_sim.model.params import PlantParams


def plant_derivative_function(
    lin: LinearModel, params: PlantParams | None = None
) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """f(x, u) of ``lin``'s state and inputs, built on ``JointModel.derivatives`` (the code the
    emulator integrates): force inputs become the voltages that drive those currents
    (quasi-static), a held nut is put into the full state at rest."""
    if lin.model != "full":
        return lambda x, u: simplified_derivatives(x, u, lin.op.mass, lin.nut)
    electrical = lin.electrical or "quasi_static"
    p = plant_params(electrical, params)
    jm = JointModel.from_params(p, lin.op.mass)
    tr, mi, ma = p.transmission, p.micro, p.macro
    kg, kG, n = tr.micro_gear_ratio, tr.macro_gear_ratio, tr.screw_lead
    force = lin.inputs[0] == "tau"

    def full_state(x: np.ndarray, u: np.ndarray) -> list[float]:
        if lin.nut == "free":
            return list(x)
        theta = kG * u[1] / n
        fx = [x[0], x[1], theta, 0.0]
        if electrical == "inductive" and not force:
            fx += [x[2], 0.0]
        return fx

    def voltages(fx: list[float], u: np.ndarray) -> list[float]:
        if not force:
            return [u[0], u[1] if lin.nut == "free" else 0.0]
        i_m = u[0] / (kg * mi.torque_constant)
        i_M = (u[1] * n / kG) / ma.torque_constant if lin.nut == "free" else 0.0
        return [
            mi.resistance * i_m + mi.back_emf_constant * fx[1],
            ma.resistance * i_M + ma.back_emf_constant * fx[3],
        ]

    rows = [0, 1] + ([4] if electrical == "inductive" and not force else [])

    def f(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        fx = full_state(x, u)
        dx = jm.derivatives(0.0, fx, voltages(fx, u))
        return dx if lin.nut == "free" else dx[rows]

    return f


def finite_difference_jacobians(
    lin: LinearModel, params: PlantParams | None = None, rel_step: float = 1e-6
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) by central differences of ``plant_derivative_function(lin)`` at (x0, u0)."""
    f = plant_derivative_function(lin, params)
    x0, u0 = lin.x0.astype(float), lin.u0.astype(float)

    def jac(g: Callable[[np.ndarray], np.ndarray], z0: np.ndarray) -> np.ndarray:
        cols = []
        for i in range(len(z0)):
            h = rel_step * max(1.0, abs(z0[i]))
            zp, zm = z0.copy(), z0.copy()
            zp[i] += h
            zm[i] -= h
            cols.append((g(zp) - g(zm)) / (2.0 * h))
        return np.column_stack(cols)

    return jac(lambda x: f(x, u0), x0), jac(lambda u: f(x0, u), u0)
