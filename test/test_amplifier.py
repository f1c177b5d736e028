"""The amplifiers: +-27.5 V supply clamp, 6 A surge / 3 A continuous current limit with a 0.2 s
surge budget, NaN/inf commands -> 0 V, and 0 V as back-EMF braking. Checked on the ground truth
of every sample of a JointPlant run."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from plant_helpers import ELECTRICAL_MODELS, nut_holding_voltage, quiet_params

from mm_msgs_py.messages import GroundTruth
from mm_sim.model.params import AmplifierParams, InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

V_MAX = 27.5
I_SURGE = 6.0
I_CONT = 3.0
SURGE_S = 0.2
NUT_MAX = 0.25  # m: a stall starts with the nut on its upper stop
CURRENT_TOL = 1e-6  # A
LIMIT_TOL = 1e-3  # A: "the current reached the limit"


def _run(
    plant: JointPlant, commands: Callable[[int, GroundTruth], tuple[float, float]], steps: int
) -> list[GroundTruth]:
    out = []
    for k in range(steps):
        plant.step(*commands(k, plant.ground_truth))
        out.append(plant.ground_truth)
    return out


def _longest_run_above(currents: list[float], level: float, period: float) -> float:
    """Longest contiguous time [s] with |I| > level, counted in whole sample periods."""
    longest = run = 0
    for i in currents:
        run = run + 1 if abs(i) > level else 0
        longest = max(longest, run)
    return longest * period


def _assert_within_hardware_limits(samples: list[GroundTruth], period: float) -> None:
    for gt in samples:
        assert abs(gt.micro_voltage_applied) <= V_MAX
        assert abs(gt.macro_voltage_applied) <= V_MAX
        assert abs(gt.micro_current) <= I_SURGE + CURRENT_TOL
        assert abs(gt.macro_current) <= I_SURGE + CURRENT_TOL
    for currents in ([g.micro_current for g in samples], [g.macro_current for g in samples]):
        assert _longest_run_above(currents, I_CONT + CURRENT_TOL, period) <= SURGE_S + 1e-9


def _plant(model: str, phi_deg: float, nut: float, mass: float = 2.0) -> JointPlant:
    return JointPlant(
        quiet_params(model),
        InitialConditions(link_angle=math.radians(phi_deg), nut_position=nut, payload_mass=mass),
    )


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_saturating_commands_stay_within_voltage_and_current_limits(model: str) -> None:
    """+-100 V square waves on both motors (macro reversals want ~90 A)."""
    plant = _plant(model, 90.0, 0.13)

    def commands(k: int, _: GroundTruth) -> tuple[float, float]:
        micro = 100.0 if (k // 250) % 2 == 0 else -100.0
        macro = 100.0 if (k // 300) % 2 == 0 else -100.0
        return micro, macro

    samples = _run(plant, commands, 3000)
    _assert_within_hardware_limits(samples, plant.period)
    # the clamp and the limit were actually exercised
    assert max(abs(g.micro_voltage_applied) for g in samples) == pytest.approx(V_MAX, abs=1e-12)
    # (quasi-static: the limit binds at the start of a reversal period, the sample at its end
    # is lower; inductive: the limit binds at the sample)
    assert max(abs(g.macro_current) for g in samples) > 5.0
    assert plant.micro_amplifier.status.clamped_commands == 3000
    assert plant.macro_amplifier.status.clamped_commands == 3000
    assert plant.macro_amplifier.status.current_limited_periods > 0


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_stall_against_the_nut_stop_surges_for_0_2_s_then_holds_the_continuous_current(
    model: str,
) -> None:
    plant = _plant(model, 90.0, NUT_MAX)
    samples = _run(plant, lambda k, gt: (0.0, 100.0), 1500)
    _assert_within_hardware_limits(samples, plant.period)
    currents = [g.macro_current for g in samples]
    surge = round(SURGE_S / plant.period)
    # above 3 A for exactly the surge budget, at 6 A once the current has risen (the first
    # periods end lower: the nut still moves into the stop) ...
    assert all(abs(i) > I_CONT + CURRENT_TOL for i in currents[:surge])
    assert max(abs(i - I_SURGE) for i in currents[2:surge]) < LIMIT_TOL
    # ... then never above the continuous current, and held at it once the stop settles
    assert max(abs(i) for i in currents[surge:]) <= I_CONT + CURRENT_TOL
    assert max(abs(i - I_CONT) for i in currents[-1000:]) < LIMIT_TOL
    assert samples[surge - 1].macro_current_limit == I_CONT
    assert _longest_run_above(currents, I_CONT + CURRENT_TOL, plant.period) == pytest.approx(
        SURGE_S, abs=1e-9
    )
    # the bridge lowered the voltage far below the clamp to do it, and the nut sits on its stop
    assert max(abs(g.macro_voltage_applied) for g in samples[surge:]) < 5.0
    assert samples[-1].nut_position == pytest.approx(plant.params.stops.nut_max, abs=1e-4)


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_surge_budget_refills_while_the_current_is_held_at_the_continuous_limit(
    model: str,
) -> None:
    """AmplifierParams: the budget refills at surge_duration / surge_recovery_time s/s while
    |I| <= continuous; the current limiter holds a stall exactly at 3 A, which must count."""
    plant = _plant(model, 90.0, NUT_MAX)
    amp = plant.params.amplifier
    rate = amp.surge_duration / amp.surge_recovery_time
    _run(plant, lambda k, gt: (0.0, 100.0), 1200)  # 0.2 s surge + 1.0 s at 3 A
    status = plant.macro_amplifier.status
    assert status.surge_budget == pytest.approx(1.0 * rate, abs=2e-3)
    assert status.longest_run_above_continuous <= amp.surge_duration + 1e-9


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_full_budget_allows_a_second_surge_after_the_recovery_time(model: str) -> None:
    """The surge budget's own law, the thermal budget off (with it, a motor stalled at the
    continuous current gets no second surge: test_current_limit)."""
    plant = JointPlant(
        quiet_params(model, amplifier=AmplifierParams(thermal_time_constant=0.0)),
        InitialConditions(link_angle=math.radians(90.0), nut_position=NUT_MAX, payload_mass=2.0),
    )
    samples = _run(plant, lambda k, gt: (0.0, 100.0), 2600)
    _assert_within_hardware_limits(samples, plant.period)
    above = [k for k, g in enumerate(samples) if abs(g.macro_current) > I_CONT + CURRENT_TOL]
    surge = round(SURGE_S / plant.period)
    recovery = round(plant.params.amplifier.surge_recovery_time / plant.period)
    first, second = above[:surge], above[surge:]
    assert first == list(range(surge))
    # the second surge starts once the budget is full again, recovery_time after the first ends
    assert second, "no second surge"
    assert abs(second[0] - (surge + recovery)) <= 2
    assert max(abs(samples[k].macro_current) for k in second) == pytest.approx(
        I_SURGE, abs=LIMIT_TOL
    )


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_applies_zero_volts_and_is_counted(model: str, bad: float) -> None:
    plant = _plant(model, 90.0, 0.184)
    plant.step(5.0, 1.0)
    plant.step(bad, bad)
    gt = plant.ground_truth
    assert gt.micro_voltage_applied == 0.0
    assert gt.macro_voltage_applied == 0.0
    for amp in (plant.micro_amplifier, plant.macro_amplifier):
        assert amp.status.invalid_commands == 1
        assert amp.status.clamped_commands == 0
    assert all(math.isfinite(v) for v in plant.state)
    fb = plant.feedback
    assert all(math.isfinite(v) for v in (fb.micro_velocity, fb.macro_velocity))
    # and the bridge recovers on the next valid command
    plant.step(5.0, 1.0)
    assert plant.ground_truth.micro_voltage_applied == 5.0
    assert plant.ground_truth.macro_voltage_applied == 1.0
    assert plant.micro_amplifier.status.invalid_commands == 1


def _micro_braking_rate(params: PlantParams, mass: float) -> float:
    """1/s: decay rate of the micro motor's speed with shorted terminals, link balanced."""
    mi, lk, kg = params.micro, params.link, params.transmission.micro_gear_ratio
    inertia = mi.rotor_inertia + mass * lk.link_length**2 / kg**2
    return (
        mi.torque_constant * mi.back_emf_constant / mi.resistance + mi.viscous_damping
    ) / inertia


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_zero_volts_brakes_a_spinning_micro_motor_through_its_back_emf(model: str) -> None:
    """Balanced link (nut held at a*), micro spun up at 10 V, then 0 V: the speed decays at the
    shorted-motor rate (k_i k_b / R + B) / J and the current opposes the motion."""
    mass = 2.0
    params = quiet_params(model)
    a_star = params.link.balance_point(mass)
    plant = JointPlant(
        params,
        InitialConditions(link_angle=math.radians(60), nut_position=a_star, payload_mass=2.0),
    )

    def hold(volts: float) -> Callable[[int, GroundTruth], tuple[float, float]]:
        return lambda k, gt: (volts, nut_holding_voltage(params, gt, a_star))

    spin = _run(plant, hold(10.0), 300)
    w0 = spin[-1].micro_rate
    assert w0 > 300.0  # rad/s, spinning
    brake = _run(plant, hold(0.0), 500)
    rates = [g.micro_rate for g in brake]
    assert all(b < a for a, b in zip([w0, *rates[:-1]], rates, strict=True))
    assert all(g.micro_rate > 0.0 and g.micro_current < 0.0 for g in brake[1:])
    expected = w0 * math.exp(-_micro_braking_rate(params, mass) * 0.1)
    assert rates[99] == pytest.approx(expected, rel=0.01)
    assert rates[-1] < 0.01 * w0


@pytest.mark.parametrize("model", ELECTRICAL_MODELS)
def test_zero_volts_brakes_a_spinning_macro_motor_with_opposing_current(model: str) -> None:
    plant = _plant(model, 90.0, 0.10)
    spin = _run(plant, lambda k, gt: (0.0, 3.0), 100)
    w0 = spin[-1].macro_rate
    assert w0 > 20.0  # rad/s
    brake = _run(plant, lambda k, gt: (0.0, 0.0), 30)
    assert max(g.macro_rate for g in brake) < w0
    assert brake[4].macro_rate < 0.5 * w0  # a 6 ms mechanical time constant
    for gt in brake:
        assert gt.macro_voltage_applied == 0.0
        # generator action opposes the motion (the inductive current lags by L/R = 0.3 ms, so
        # skip the instants the speed crosses zero)
        if abs(gt.macro_rate) > 0.1 * w0:
            assert gt.macro_current * gt.macro_rate < 0.0
