"""A dense reference of one period under the amplifiers' analogue current limit, for tests and
bench/current_limit_profiles.py: ``JointModel.derivatives`` under ``solve_ivp`` (Radau, rtol
1e-10) with the limit written as a function of the state (independent of the plant's limiter):

* quasi-static: V = clamp(V_c, k w - R I_lim, k w + R I_lim), so |I| = |V - k w| / R <= I_lim;
* inductive: V = clamp(V_c, V_lo, V_hi), V_hi = k w + R I + G (I_lim - I) (V_lo mirrored), a
  current loop with L / G = 1 us, so L I' = G (I_lim - I) while it binds;
* tripped: no command, I_lim = 0: the current goes to 0 and stays there, unless (inductive)
  the back-EMF passes the supply, when the freewheel diodes clamp the terminals to +-V_max.

``constant_voltage_period`` is the same integration with one voltage held over the period
(what a bridge that sets one voltage per period applies).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from mm_sim.model.dynamics import BETA_RATE, THETA_RATE, JointModel
from mm_sim.model.plant import JointPlant

LOOP_TIME = 1e-6  # s: L / G of the reference's current loop
GRID = 4001  # points of the dense output per period


def reference_period(plant: JointPlant, x0, commands, limits, tripped):
    """(t, x(t), I(t)) of one period under the analogue limit, densely."""
    params = plant.params
    model = JointModel.from_params(params, plant.payload_mass)
    motors = (params.micro, params.macro)
    v_max = params.amplifier.max_voltage

    def volts(x) -> list[float]:
        out = []
        for j, m in enumerate(motors):
            w = x[(BETA_RATE, THETA_RATE)[j]]
            emf, lim = m.back_emf_constant * w, (0.0 if tripped[j] else limits[j])
            v_c = 0.0 if tripped[j] else commands[j]
            if params.inductive:
                i, gain = x[4 + j], m.inductance / LOOP_TIME
                hi = emf + m.resistance * i + gain * (lim - i)
                lo = emf + m.resistance * i - gain * (lim + i)
            else:
                hi, lo = emf + m.resistance * lim, emf - m.resistance * lim
            if not tripped[j]:
                out.append(min(max(v_c, lo), hi))
            elif params.inductive:  # the current to 0, or the diodes at the rails
                out.append(min(max(hi, -v_max), v_max))
            else:  # (the quasi-static model leaves out the diodes' regeneration)
                out.append(emf)
        return out

    def f(t, x):
        return model.derivatives(t, x, volts(x))

    h = plant.period
    sol = solve_ivp(
        f, (0.0, h), list(x0), method="Radau", rtol=1e-10, atol=1e-10, dense_output=True
    )
    t = np.linspace(0.0, h, GRID)
    xs = sol.sol(t)
    vs = np.array([volts(xs[:, k]) for k in range(t.size)])
    currents = np.array([model.currents(xs[:, k], vs[k]) for k in range(t.size)])
    return t, xs, currents, vs


def constant_voltage_period(params, payload_mass, period, x0, volts):
    """(t, x(t), I(t)) of one period with the voltages ``volts`` held, densely."""
    model = JointModel.from_params(params, payload_mass)

    def f(t, x):
        return model.derivatives(t, x, volts)

    sol = solve_ivp(
        f, (0.0, period), list(x0), method="Radau", rtol=1e-10, atol=1e-10, dense_output=True
    )
    t = np.linspace(0.0, period, GRID)
    xs = sol.sol(t)
    currents = np.array([model.currents(xs[:, k], volts) for k in range(t.size)])
    return t, xs, currents
