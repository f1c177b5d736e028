"""The amplifier's current limit inside each period, measured from outside on hard profiles.

    python bench/current_limit_profiles.py [--periods 120]

For each profile and electrical model the plant runs with the sensor noise off; the periods
where the limit does most (the largest gap between commanded and mean applied voltage, the
largest currents and the largest changes of the motor's rate: impacts) are integrated again
densely from the plant's state at their start (test/current_reference.py, Radau rtol 1e-10),
and the script prints the largest |I| inside
them next to the largest |I| at the samples. On a plant whose ground truth has the per-period
rows (``macro_current_peak``) the reference applies the analogue limit to the command (what
the bridge does inside the period) and the reported peak is compared with it; on one without
them (a bridge that sets one voltage per period) the reference holds that period's applied
voltage, as the ground truth gives it. Also: a tripped bridge's applied voltage and current,
and a stalled motor's RMS current over 20 s (the thermal budget).
Profiles: ``stop`` 2 kg at 90 deg, nut from 0.20 m, macro +27.5 V for 1 s then -27.5 V (the
nut hits its stop); ``square`` a 10 Hz +-27.5 V macro square wave; ``continuous`` the same
reversals under the 3 A limit (surge_current = 3 A).
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

HERE = os.path.dirname(__file__)
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(HERE, "..", "test"))

from current_reference import constant_voltage_period, reference_period  # noqa: E402

from mm_msgs_py.messages import GroundTruth  # noqa: E402
from mm_sim.model.params import (  # noqa: E402
    AmplifierParams,
    InitialConditions,
    PlantParams,
    SensorParams,
)
from mm_sim.model.plant import JointPlant  # noqa: E402

QUIET = SensorParams(back_emf_noise_std=0.0, current_noise_std=0.0)
PERIOD_ROWS = "macro_current_peak" in GroundTruth._fields


def profile(name: str):
    """(amplifier params, initial conditions, seconds, command(t))."""
    if name == "stop":
        init = InitialConditions(link_angle=math.pi / 2, nut_position=0.20, payload_mass=2.0)
        return AmplifierParams(), init, 1.6, lambda t: (0.0, 27.5 if t < 1.0 else -27.5)
    square = lambda t: (0.0, 27.5 if math.floor(t / 0.05) % 2 == 0 else -27.5)  # noqa: E731
    if name == "square":
        return AmplifierParams(), InitialConditions(), 1.0, square
    return AmplifierParams(surge_current=3.0), InitialConditions(), 1.0, square


def measure(model: str, name: str, n_periods: int) -> tuple[float, float, float]:
    amp, init, seconds, command = profile(name)
    plant = JointPlant(PlantParams(electrical_model=model, amplifier=amp, sensors=QUIET), init)
    rows = []
    for _ in range(round(seconds / plant.period)):
        v = [max(-27.5, min(27.5, c)) for c in command(plant.time)]
        x0 = plant.state
        limits = (plant.micro_amplifier.current_limit, plant.macro_amplifier.current_limit)
        plant.step(*v)
        rows.append((x0, v, limits, plant.ground_truth))
    cut = np.array([abs(r[1][1] - r[3].macro_voltage_applied) for r in rows])
    big = np.array([abs(r[3].macro_current) for r in rows])
    # (an impact: the motor's rate changes most within the period)
    jolt = np.abs(np.diff([r[0][3] for r in rows] + [plant.state[3]]))
    picked = set(np.argsort(-cut)[:n_periods]) | set(np.argsort(-big)[: n_periods // 4])
    picked |= set(np.argsort(-jolt)[: n_periods // 4])
    at_samples = float(big.max())
    inside = reported = 0.0
    for k in sorted(picked):
        x0, v, limits, gt = rows[k]
        if PERIOD_ROWS:
            _, _, currents, _ = reference_period(plant, x0, v, limits, (False, False))
            reported = max(reported, gt.macro_current_peak)
        else:
            applied = (gt.micro_voltage_applied, gt.macro_voltage_applied)
            _, _, currents = constant_voltage_period(
                plant.params, plant.payload_mass, plant.period, x0, applied
            )
        inside = max(inside, float(np.abs(currents[:, 1]).max()))
    return at_samples, inside, reported


def tripped(model: str) -> tuple[float, float]:
    """Largest |applied V| and |I| of the macro bridge from 2 periods after a trip on."""
    plant = JointPlant(PlantParams(electrical_model=model, sensors=QUIET))
    worst_v = worst_i = 0.0
    for k in range(500):
        if k == 320:
            plant.macro_amplifier.trip("bench")
        plant.step(0.0, 27.5 if k < 300 else -27.5)
        g = plant.ground_truth
        if k > 322:
            worst_v = max(worst_v, abs(g.macro_voltage_applied))
            worst_i = max(worst_i, abs(g.macro_current))
    return worst_v, worst_i


def stalled_rms(model: str, seconds: float = 20.0) -> tuple[float, float]:
    """RMS of a stalled macro's current at 27.5 V over the whole run and its last 15 s."""
    plant = JointPlant(PlantParams(electrical_model=model, sensors=QUIET))
    plant.lock_motor(1, True)
    currents = []
    for _ in range(round(seconds / plant.period)):
        plant.step(0.0, 27.5)
        currents.append(plant.ground_truth.macro_current)
    i = np.array(currents)
    return float(np.sqrt(np.mean(i**2))), float(np.sqrt(np.mean(i[5000:] ** 2)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=int, default=120, help="periods checked per profile")
    args = parser.parse_args()
    kind = "continuous limit (per-period rows)" if PERIOD_ROWS else "one voltage per period"
    print(f"== macro current inside the periods: {kind} ==")
    print(f"{'profile':<12}{'model':<14}{'|I| samples':>12}{'|I| inside':>12}{'reported':>10}")
    for name in ("stop", "square", "continuous"):
        for model in ("quasi_static", "inductive"):
            at, inside, reported = measure(model, name, args.periods)
            rep = f"{reported:10.3f}" if PERIOD_ROWS else f"{'-':>10}"
            print(f"{name:<12}{model:<14}{at:12.3f}{inside:12.3f}{rep}")
    for model in ("quasi_static", "inductive"):
        v, i = tripped(model)
        rms, late = stalled_rms(model)
        print(
            f"{model:<14} tripped bridge: max |V applied| {v:.3f} V, max |I| {i:.3f} A;"
            f"  stalled at 27.5 V: RMS {rms:.3f} A over 20 s, {late:.3f} A over the last 15 s"
        )


if __name__ == "__main__":
    main()
