"""The amplifier's current limit holds in every state of the joint: |I| <= the surge current
(6 A) at every sample, and no run above the continuous current (3 A) lasts longer than the
surge duration (0.2 s) -- with a seized rotor (the ``stuck_motor`` fault, where the integrator's
own current is not the stalled motor's), against a hard stop, and under every fault kind.

Measured as an outside observer would, from the ground-truth currents of consecutive samples.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_sim.model.faults import KINDS, Fault, FaultInjector
from mm_sim.model.params import AmplifierParams, InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

AMP = AmplifierParams()
PERIOD = 0.001
MODELS = ("inductive", "quasi_static")


def longest_run_above(currents: np.ndarray, threshold: float) -> float:
    """The longest stretch [s] of consecutive samples with |I| > threshold."""
    best = run = 0
    for above in np.abs(currents) > threshold:
        run = run + 1 if above else 0
        best = max(best, run)
    return best * PERIOD


def drive(
    plant: JointPlant, seconds: float, volts, injector: FaultInjector | None = None
) -> np.ndarray:
    """Ground-truth (micro, macro) currents of every sample; ``volts(t)`` gives the commands."""
    out = []
    for _ in range(round(seconds / PERIOD)):
        if injector is not None:
            injector.before_period(plant)
        plant.step(*volts(plant.time))
        if injector is not None:
            injector.deliver(plant.feedback)
        g = plant.ground_truth
        out.append((g.micro_current, g.macro_current))
    return np.array(out)


def assert_within_limits(currents: np.ndarray, what: str) -> None:
    peak = np.abs(currents).max(axis=0)
    assert peak.max() <= AMP.surge_current, f"{what}: peak |I| = {peak} A > 6 A"
    for motor, name in enumerate(("micro", "macro")):
        longest = longest_run_above(currents[:, motor], AMP.continuous_current)
        assert longest <= AMP.surge_duration + 1e-9, (
            f"{what}: {name} above 3 A for {longest:.3f} s > 0.2 s"
        )


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("sign", (1.0, -1.0))
def test_a_locked_macro_rotor_at_full_voltage_surges_to_6_a_for_0_2_s_then_holds_3_a(
    model: str, sign: float
):
    """The reported bug: locked at 27.5 V the macro drew 6.62 A in surge and 3.21 A for ever
    (inductive). A stalled motor has no back-EMF: I -> V/R = 45 A without the limit."""
    plant = JointPlant(PlantParams(electrical_model=model))
    plant.lock_motor(1, True)
    both = drive(plant, 3.0, lambda t: (0.0, sign * AMP.max_voltage))
    assert_within_limits(both, f"{model} locked macro")
    currents = both[:, 1]
    # the surge is used, not merely avoided: 6 A for 0.2 s, then 3 A for good: the thermal
    # (I^2 t) budget, at the RMS rating after the surge, allows no second one while the
    # motor draws its continuous current (the surge budget alone refilled in 2 s)
    magnitude = np.abs(currents)
    assert magnitude.max() == pytest.approx(6.0, abs=1e-6)
    assert longest_run_above(currents, 3.0 + 1e-6) == pytest.approx(0.2, abs=1.5e-3)
    assert np.mean(magnitude > 3.0 + 1e-6) == pytest.approx(0.2 / 3.0, abs=0.002)  # 1 surge
    assert magnitude[300:] == pytest.approx(3.0, abs=1e-6)  # held at the limit after it
    assert np.all(np.sign(currents[10:]) == sign)
    status = plant.macro_amplifier.status
    assert status.longest_run_above_continuous <= AMP.surge_duration + 1e-9
    assert status.current_limited_periods > 2900  # the limiter acted in (almost) every period
    assert status.thermal_limited


@pytest.mark.parametrize("model", MODELS)
def test_a_stalled_motor_draws_no_more_than_its_rms_rating_for_good(model: str):
    """Without the thermal budget a stalled macro got 6 A for 0.2 s every 2.2 s for ever
    (20 s RMS 3.42 A). With it, after the first surge from cold the RMS over any later
    window is the continuous rating, and the bridge's RMS estimate never passes it by more
    than one period's worth."""
    plant = JointPlant(PlantParams(electrical_model=model))
    plant.lock_motor(1, True)
    currents = drive(plant, 20.0, lambda t: (0.0, AMP.max_voltage))[:, 1]
    rms = lambda i: float(np.sqrt(np.mean(i**2)))  # noqa: E731
    assert rms(currents[5000:]) == pytest.approx(3.0, abs=1e-6)
    assert rms(currents) < 3.05  # the one surge from cold: (36 * 0.2 + 9 * 19.8) / 20
    assert plant.macro_amplifier.thermal_current < 3.0 * 1.003


@pytest.mark.parametrize("model", MODELS)
def test_the_surge_comes_back_once_the_motor_has_cooled(model: str):
    """A surge, then 0 A: the thermal estimate decays below its reset level (80 % of the
    rated I^2) well before the surge budget's 2 s, so the budget sets the next surge."""
    plant = JointPlant(PlantParams(electrical_model=model))
    plant.lock_motor(1, True)
    currents = drive(plant, 4.0, lambda t: (0.0, AMP.max_voltage if t < 0.25 else 0.0))
    assert np.abs(currents[:, 1]).max() == pytest.approx(6.0, abs=1e-6)
    status = plant.macro_amplifier.status
    assert not status.thermal_limited
    assert status.current_limit == AMP.surge_current
    assert plant.macro_amplifier.thermal_current < 3.0 * math.exp(-3.75 / (2 * 0.7)) * 1.01


@pytest.mark.parametrize("model", MODELS)
def test_a_locked_rotor_released_after_a_stall_is_still_limited(model: str):
    """Lock, stall at full voltage, release while still commanding it: the free motor then
    accelerates under the same limit (the budget is not refilled by the release)."""
    plant = JointPlant(PlantParams(electrical_model=model))
    injector = FaultInjector(plant.period, 0, (0.0212, 0.0292))
    injector.schedule(Fault("stuck_motor", start=0.1, duration=1.0, motor="macro"))
    injector.schedule(Fault("stuck_motor", start=0.1, duration=1.0, motor="micro"))
    currents = drive(plant, 2.0, lambda t: (27.5, -27.5), injector)
    assert_within_limits(currents, f"{model} stall and release")


@pytest.mark.parametrize("model", MODELS)
def test_a_stall_against_the_hard_stops_stays_within_the_limit(model: str):
    """Both motors driven at full voltage into their end stops (link at 170 deg, nut at
    0.25 m) and held there: the stop's stiff contact stalls the motor."""
    start = InitialConditions(link_angle=math.radians(165.0), nut_position=0.20)
    plant = JointPlant(PlantParams(electrical_model=model), start)
    currents = drive(plant, 3.0, lambda t: (27.5, 27.5))
    contacts = plant.status.contacts
    assert contacts.nut_contact_time > 2.5 and contacts.link_contact_time > 2.5
    assert_within_limits(currents, f"{model} hard-stop stall")
    # the macro does stall at the limit: at 3 A between its surges
    assert np.abs(currents[1000:2000, 1]) == pytest.approx(3.0, abs=1e-6)


def one_fault(kind: str) -> Fault:
    """A fault of this kind, active from 0.2 s for 1.5 s (or from 0.2 s on if instantaneous)."""
    extra = {
        "encoder_glitch": {"counts": 500},
        "back_emf_noise": {"noise_std": 0.5},
        "feedback_loss": {"probability": 0.5},
        "feedback_latency": {"samples": 5},
        "payload_drop": {"mass": 0.35},
    }.get(kind, {})
    duration = 0.0 if kind in ("overcurrent_trip", "payload_drop") else 1.5
    return Fault(kind, start=0.2, duration=duration, motor="macro", **extra)


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("kind", KINDS)
def test_every_fault_under_a_full_voltage_square_wave_keeps_the_current_limit(
    kind: str, model: str
):
    """+-27.5 V square waves on both motors (0.3 s half-period: a reversal at full speed, the
    worst current there is), with the fault on the macro motor and a second one of the same
    kind on the micro one where the kind has a motor."""
    plant = JointPlant(PlantParams(electrical_model=model))
    injector = FaultInjector(plant.period, 0, (0.0212, 0.0292))
    injector.schedule(one_fault(kind))
    if kind not in ("feedback_loss", "feedback_latency", "payload_drop"):
        micro = one_fault(kind)
        injector.schedule(Fault(**{**micro.__dict__, "motor": "micro"}))

    def square(t: float) -> tuple[float, float]:
        v = 27.5 if math.floor(t / 0.3) % 2 == 0 else -27.5
        return v, -v

    currents = drive(plant, 2.5, square, injector)
    assert_within_limits(currents, f"{model} {kind}")
    # reversals at speed do use the surge (a quasi-static current, bounded at the period's
    # start, has fallen by the period's end as the motor slows)
    assert np.abs(currents[:, 1]).max() > (5.9 if model == "inductive" else 5.0)
