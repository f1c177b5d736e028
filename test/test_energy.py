"""Energy bookkeeping of the reference equations: the electrical energy in equals the copper
loss plus the viscous (and contact-damping) loss plus the change of the stored energy, when
``JointModel.derivatives`` is integrated with three extra states (the integrals of the three
``JointModel.power_flows``). A sign or factor slip anywhere in the equations, the stored-energy
function or the power flows breaks the balance."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from plant_helpers import ELECTRICAL_MODELS, dithered_voltages
from scipy.integrate import solve_ivp

from mm_sim.model.dynamics import BETA, THETA, JointModel
from mm_sim.model.params import PlantParams

PERIOD = 1e-3
REL_TOL = 1e-6  # of the energy put in


def _initial_state(params: PlantParams, phi_deg: float, nut: float) -> list[float]:
    tr = params.transmission
    x = [tr.micro_motor_angle(math.radians(phi_deg)), 0.0, tr.macro_motor_angle(nut), 0.0]
    return [*x, 0.0, 0.0] if params.inductive else x


def _energy_run(
    model: JointModel, x0: list[float], voltages: Sequence[tuple[float, float]]
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Integrate [x, E_in, E_copper, E_viscous] period by period with held voltages."""
    n = len(x0)

    def rhs(t: float, y: np.ndarray, u: tuple[float, float]) -> np.ndarray:
        x = y[:n]
        return np.concatenate((model.derivatives(t, x, u), model.power_flows(x, u)))

    y = np.array([*x0, 0.0, 0.0, 0.0])
    trajectory = []
    for u in voltages:
        sol = solve_ivp(rhs, (0.0, PERIOD), y, method="DOP853", args=(u,), rtol=1e-11, atol=1e-12)
        assert sol.success
        y = sol.y[:, -1]
        trajectory.append(y[:n])
    return y, trajectory


def _balance(model: JointModel, x0: list[float], y_end: np.ndarray) -> tuple[float, float]:
    n = len(x0)
    e_in, copper, viscous = y_end[n:]
    stored = model.stored_energy(y_end[:n]) - model.stored_energy(x0)
    return float(e_in), float(e_in - copper - viscous - stored)


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_energy_in_equals_losses_plus_stored_energy_change_away_from_stops(
    model_name: str,
) -> None:
    params = PlantParams(electrical_model=model_name)
    model = JointModel.from_params(params, 2.0)
    x0 = _initial_state(params, 90.0, 0.15)
    y_end, trajectory = _energy_run(model, x0, dithered_voltages(seed=1))
    # the run stays inside the travel: no contact energy involved
    st = params.stops
    phis = [model.link_angle(x) for x in trajectory]
    nuts = [model.nut_position(x) for x in trajectory]
    assert st.link_min + math.radians(10) < min(phis) and max(phis) < st.link_max - math.radians(
        10
    )
    assert st.nut_min + 0.01 < min(nuts) and max(nuts) < st.nut_max - 0.01
    e_in, residual = _balance(model, x0, y_end)
    assert e_in > 1.0  # J: a substantial amount of energy went through
    assert abs(residual) <= REL_TOL * abs(e_in)


@pytest.mark.parametrize("model_name", ELECTRICAL_MODELS)
def test_energy_balance_holds_through_hard_stop_contacts(model_name: str) -> None:
    """Both motors drive into their upper stops: contact spring energy and contact damping."""
    params = PlantParams(electrical_model=model_name)
    model = JointModel.from_params(params, 2.0)
    x0 = _initial_state(params, 160.0, 0.24)
    y_end, trajectory = _energy_run(model, x0, [(10.0, 4.0)] * 1000)
    st = params.stops
    assert max(x[BETA] for x in trajectory) > params.transmission.micro_motor_angle(st.link_max)
    assert max(x[THETA] for x in trajectory) > params.transmission.macro_motor_angle(st.nut_max)
    e_in, residual = _balance(model, x0, y_end)
    assert e_in > 1.0
    assert abs(residual) <= REL_TOL * abs(e_in)


def test_a_wrong_stored_energy_would_break_the_balance() -> None:
    """The check is sensitive: dropping the gravity term leaves a residual far above the
    tolerance (so the balance above is not trivially satisfied)."""
    params = PlantParams(electrical_model="quasi_static")
    model = JointModel.from_params(params, 2.0)
    x0 = _initial_state(params, 90.0, 0.15)
    y_end, _ = _energy_run(model, x0, dithered_voltages(seed=1, periods=300))
    lk = params.link

    def gravity(x: Sequence[float]) -> float:
        return model.payload_mass * lk.gravity * lk.link_length * math.cos(model.link_angle(x))

    e_in, residual = _balance(model, x0, y_end)
    n = len(x0)
    residual_without_gravity = residual + gravity(y_end[:n]) - gravity(x0)
    assert abs(residual) <= REL_TOL * abs(e_in)
    assert abs(residual_without_gravity) > 1e3 * REL_TOL * abs(e_in)
