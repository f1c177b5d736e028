"""The current limit holds at every instant, not only at the samples.

Each checked period is integrated again, independently, from the plant's state at its start
with the period's command and the limit in force: ``JointModel.derivatives`` under
``solve_ivp`` (Radau, rtol 1e-10), with the analogue limit written as a function of the state:

* quasi-static: V = clamp(V_c, k w - R I_lim, k w + R I_lim), so |I| = |V - k w| / R <= I_lim;
* inductive: V = clamp(V_c, V_lo, V_hi), V_hi = k w + R I + G (I_lim - I) (V_lo mirrored), a
  current loop with L / G = 1 us, so L I' = G (I_lim - I) while it binds;
* tripped: I_lim = 0 and no command: the current goes to 0 and stays there, unless (inductive)
  the back-EMF passes the supply, when the freewheel diodes clamp the terminals to +-V_max.

The plant's reported peak |I| inside the period, its mean applied voltage and its state at the
period's end are compared with that reference; the profiles are the ones where the old
limiter (one voltage per period, chosen so that the current *ends* at the limit) was wrong
inside the period: a nut hitting its stop at full speed (-20.9 A inside a period that ended at
+4.7 A), a 10 Hz full-voltage square wave (16.2 A), reversals under the 3 A limit (3.26 A, and
above 3 A for 1.31 s of 1.44 s), and a tripped bridge (22.4 V applied, -6 A).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from current_reference import reference_period

from mm_sim.model.dynamics import THETA_RATE
from mm_sim.model.integrator import ExponentialIntegrator
from mm_sim.model.params import AmplifierParams, InitialConditions, PlantParams, SensorParams
from mm_sim.model.plant import JointPlant

MODELS = ("inductive", "quasi_static")
PEAK_TOL = 2e-3  # A: the plant's peak |I| against the reference's
END_CURRENT_TOL = 2e-3  # A
END_RATE_TOL = 0.05  # rad/s at the motor (the macro runs at up to ~1000 rad/s)
MEAN_VOLTAGE_TOL = 0.02  # V
QUIET = SensorParams(back_emf_noise_std=0.0, current_noise_std=0.0)


def run_profile(model: str, profile: str):
    """Step a plant through a profile; per period (state at its start, commands, limits,
    tripped, the ground truth at its end)."""
    amp = AmplifierParams()
    init = InitialConditions()
    if profile == "stop":  # 2 kg at 90 deg, nut from 0.20 m, macro +27.5 V 1 s, then -27.5 V
        init = InitialConditions(link_angle=math.pi / 2, nut_position=0.20, payload_mass=2.0)

        def commands(t):
            return 0.0, 27.5 if t < 1.0 else -27.5

        seconds = 1.6
    elif profile == "square":  # a 10 Hz +-27.5 V macro square wave

        def commands(t):
            return 0.0, 27.5 if math.floor(t / 0.05) % 2 == 0 else -27.5

        seconds = 0.6
    elif profile == "continuous":  # reversals under the 3 A limit (no surge budget)
        amp = AmplifierParams(surge_current=3.0)

        def commands(t):
            return 0.0, 27.5 if math.floor(t / 0.15) % 2 == 0 else -27.5

        seconds = 0.6
    else:  # tripped mid-reversal: the bridge off from 0.32 s

        def commands(t):
            return 0.0, 27.5 if t < 0.3 else -27.5

        seconds = 0.4
    params = PlantParams(electrical_model=model, amplifier=amp, sensors=QUIET)
    plant = JointPlant(params, init)
    periods = []
    for k in range(round(seconds / plant.period)):
        if profile == "tripped" and k == 320:
            plant.macro_amplifier.trip("test")
        v = commands(plant.time)
        x0 = plant.state
        limits = (plant.micro_amplifier.current_limit, plant.macro_amplifier.current_limit)
        tripped = (plant.micro_amplifier.tripped, plant.macro_amplifier.tripped)
        clamp = [max(-27.5, min(27.5, c)) for c in v]
        plant.step(*v)
        periods.append((x0, clamp, limits, tripped, plant.ground_truth, plant.state))
    return plant, periods


def checked(periods, every: int = 40):
    """The periods to check against the reference: each in which the macro current came
    within 10 % of its limit (or the bridge was tripped), and every 40th of the rest."""
    out = []
    for k, p in enumerate(periods):
        _, _, limits, tripped, gt, _ = p
        if tripped[1] or gt.macro_current_peak > 0.9 * limits[1] or k % every == 0:
            out.append(p)
    return out


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("profile", ("stop", "square", "continuous", "tripped"))
def test_the_current_inside_every_period_matches_a_dense_reference(model: str, profile: str):
    plant, periods = run_profile(model, profile)
    near = checked(periods)
    # the profile does drive the current to its limit (and the stop profile into the stop)
    assert sum(1 for p in periods if p[4].macro_current_peak > 0.99 * p[2][1]) > 5
    if profile == "stop":
        assert plant.status.contacts.nut_contact_time > 0.1
    rng = np.random.default_rng(0)
    if len(near) > 60:  # (Radau on a stiff period takes a while: a fixed random sample)
        near = [near[k] for k in sorted(rng.choice(len(near), 60, replace=False))]
    worst = dict.fromkeys(("peak", "end", "rate", "volts", "interior"), 0.0)
    for x0, v, limits, tripped, gt, x1 in near:
        t, xs, currents, vs = reference_period(plant, x0, v, limits, tripped)
        ref_peak = np.abs(currents[:, 1]).max()
        lim = 0.0 if tripped[1] else limits[1]
        worst["interior"] = max(worst["interior"], ref_peak - max(lim, abs(x0[-1])))
        worst["peak"] = max(worst["peak"], abs(gt.macro_current_peak - ref_peak))
        worst["end"] = max(worst["end"], abs(gt.macro_current - currents[-1, 1]))
        worst["rate"] = max(worst["rate"], abs(x1[THETA_RATE] - xs[THETA_RATE, -1]))
        if not tripped[1]:
            mean_v = np.trapezoid(vs[:, 1], t) / plant.period
            worst["volts"] = max(worst["volts"], abs(gt.macro_voltage_applied - mean_v))
        # and the plant's own books never pass the limit in force (a tripped bridge's
        # regenerating current is the diodes', not the bridge's: the reference checks it)
        if not tripped[1]:
            start = abs(x0[-1]) if model == "inductive" else 0.0
            assert gt.macro_current_peak <= max(lim, start) + 1e-9
    assert worst["peak"] < PEAK_TOL, worst
    assert worst["end"] < END_CURRENT_TOL, worst
    assert worst["rate"] < END_RATE_TOL, worst
    assert worst["volts"] < MEAN_VOLTAGE_TOL, worst


@pytest.mark.parametrize("model", MODELS)
def test_a_tripped_bridge_applies_no_voltage_and_the_motor_coasts_without_current(model: str):
    """0 V applied and no current once the trip has taken effect (the old limiter raised the
    voltage to cap a braking current: 22.4 V applied, -6 A)."""
    plant, periods = run_profile(model, "tripped")
    after = [p[4] for p in periods[322:]]
    assert all(g.macro_voltage_applied == 0.0 for g in after)
    # inductive: a flowing current decays through the freewheel diodes within ~40 us,
    # unless the back-EMF exceeds the supply (the motor overspeeding: then it regenerates)
    emf = [abs(plant.params.macro.back_emf_constant * p[5][THETA_RATE]) for p in periods[322:]]
    for g, e in zip(after, emf, strict=True):
        if e < 27.0:
            assert abs(g.macro_current) < 1e-9


@pytest.mark.parametrize("model", MODELS)
def test_the_continuous_limit_is_never_passed_inside_a_period_and_the_budget_sees_every_instant(
    model: str,
):
    """Under the 3 A limit a reversal reached 3.26 A inside periods and stayed above 3 A for
    1.31 s of 1.44 s while the surge budget counted 0.41 s."""
    plant, periods = run_profile(model, "continuous")
    peaks = np.array([p[4].macro_current_peak for p in periods])
    above = np.array([p[4].macro_time_above_continuous for p in periods])
    assert peaks.max() <= 3.0 + 1e-9
    assert above.sum() == 0.0
    assert plant.macro_amplifier.status.total_time_above_continuous == 0.0


@pytest.mark.parametrize("model", MODELS)
def test_periods_where_no_limit_binds_are_the_free_integrator_bit_for_bit(model: str):
    """Every period in which no current reached its limit ends where the integrator's single
    step from its start ends, bit for bit: also those the limiter resolved because a current
    came near a limit (within 10 %) without reaching it."""
    plant, periods = run_profile(model, "square")
    free = ExponentialIntegrator(plant.params, plant.payload_mass)
    params = plant.params.macro
    unbound = near = 0
    for x0, v, limits, _, gt, x1 in periods:
        if gt.macro_current_peak >= limits[1] * (1.0 - 1e-6):
            continue
        step = free.step(list(x0), *v, plant.period)
        assert list(x1) == step
        unbound += 1
        i_qs = [
            abs(v[1] - params.back_emf_constant * x[THETA_RATE]) / params.resistance
            for x in (x0, step)
        ]
        near += max(i_qs) > 0.9 * limits[1]
    assert unbound > 100 and near > 0  # both kinds of unbound period were checked
