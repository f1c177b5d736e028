"""Injected faults: what goes wrong on a real arm, scheduled in plant time and seeded.

    Fault(kind, start, duration, motor, ...)      one fault, validated like every parameter
    parse_faults(text)                            YAML (a mapping or a list) -> [Fault]
    FaultInjector(plant, seed)
        .schedule(fault) / .schedule_now(fault, now)   add a fault (run time: from now on)
        .before_period(plant)                     plant-side faults for the period from now
        .deliver(sample) -> MotorFeedback | None  sensor faults, then the transport

| kind              | what happens while active (start <= t < start + duration)             |
|-------------------|-----------------------------------------------------------------------|
| encoder_dropout   | ``motor``'s counts freeze at their value at the start                 |
| encoder_glitch    | ``motor``'s counts jump by ``counts`` (duration 0: for one sample)     |
| back_emf_noise    | extra Gaussian noise, ``noise_std`` [V] / k_b, on ``motor``'s velocity |
| overcurrent_trip  | ``motor``'s amplifier trips at ``start``: 0 V, latched until a reset   |
| stuck_motor       | ``motor``'s rotor is locked (angle held, rate 0): a seized gear        |
| feedback_loss     | each ``motors/feedback`` sample is lost with ``probability``          |
| feedback_latency  | each sample arrives ``samples`` samples late (with its own stamp)      |
| payload_drop      | the payload becomes ``mass`` [kg] at ``start`` (it slips off)          |

A duration of 0 means "to the end of the run" (a glitch: one sample; a drop is instantaneous;
a trip is given with duration 0 and lasts until its amplifier is reset). Sensor faults change
only what ``motors/feedback`` carries: ground truth stays true. The extra noise and the losses
draw from their own generator (seeded from the plant's seed and the fault's index), so adding a
fault does not change the sensor noise stream, and the same seed gives the same faults.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.validation import ParameterError, Validated, quantity

if TYPE_CHECKING:
    from mm_sim.model.plant import JointPlant

SENSOR_KINDS = ("encoder_dropout", "encoder_glitch", "back_emf_noise")
TRANSPORT_KINDS = ("feedback_loss", "feedback_latency")
INSTANT_KINDS = ("overcurrent_trip", "payload_drop")
KINDS = (*SENSOR_KINDS, *TRANSPORT_KINDS, "overcurrent_trip", "stuck_motor", "payload_drop")
MOTORS = ("micro", "macro")
MAX_LATENCY = 1000  # samples


@dataclass(frozen=True)
class Fault(Validated):
    """One injected fault (see the module table); fields a kind does not use stay default."""

    kind: str
    start: float = quantity(0.0, "s", 0.0, 1e6, "plant time at which the fault begins")
    duration: float = quantity(0.0, "s", 0.0, 1e6, "how long it lasts; 0 = to the end")
    motor: str = "micro"
    counts: int = quantity(0, "counts", -1e7, 1e7, "encoder_glitch: the count jump", True)
    noise_std: float = quantity(0.0, "V", 0.0, 100.0, "back_emf_noise: extra back-EMF noise")
    probability: float = quantity(0.0, "-", 0.0, 1.0, "feedback_loss: chance a sample is lost")
    samples: int = quantity(0, "samples", 0, MAX_LATENCY, "feedback_latency: the delay", True)
    mass: float = quantity(0.0, "kg", 0.0, 5.0, "payload_drop: the payload after the drop")

    def check_consistency(self) -> None:
        if self.kind not in KINDS:
            raise ParameterError(f"fault kind {self.kind!r} is not one of {KINDS}")
        if self.motor not in MOTORS:
            raise ParameterError(f"fault {self.kind}: motor {self.motor!r} is not one of {MOTORS}")
        needs = {
            "encoder_glitch": ("counts", self.counts != 0, "a non-zero count jump"),
            "back_emf_noise": ("noise_std", self.noise_std > 0, "a noise_std > 0 V"),
            "feedback_loss": ("probability", self.probability > 0, "a probability > 0"),
            "feedback_latency": ("samples", self.samples >= 1, "samples >= 1"),
        }
        if self.kind in needs:
            name, ok, what = needs[self.kind]
            if not ok:
                raise ParameterError(
                    f"fault {self.kind} needs {what}, got {name} = {getattr(self, name)!r}"
                )
        if self.kind in INSTANT_KINDS and self.duration != 0.0:
            raise ParameterError(f"fault {self.kind} is instantaneous: duration must be 0")

    @property
    def end(self) -> float:
        """Plant time at which it stops acting (inf: to the end of the run)."""
        return self.start + self.duration if self.duration > 0 else math.inf

    def summary(self) -> dict[str, Any]:
        """The fields that matter for this kind, for logs and ``plant/faults``."""
        out: dict[str, Any] = {"kind": self.kind, "start": self.start, "duration": self.duration}
        if self.kind not in (*TRANSPORT_KINDS, "payload_drop"):
            out["motor"] = self.motor
        extra = {
            "encoder_glitch": "counts",
            "back_emf_noise": "noise_std",
            "feedback_loss": "probability",
            "feedback_latency": "samples",
            "payload_drop": "mass",
        }.get(self.kind)
        if extra:
            out[extra] = getattr(self, extra)
        return out


FAULT_FIELDS = {f.name for f in fields(Fault)}


def fault_from_mapping(raw: Any, where: str = "fault") -> Fault:
    """A Fault from a mapping (``t`` is accepted for ``start``); errors name the key."""
    if not isinstance(raw, dict):
        raise ParameterError(f"{where} must be a mapping, got {raw!r}")
    values = dict(raw)
    if "t" in values:
        if "start" in values:
            raise ParameterError(f"{where}: give 't' or 'start', not both")
        values["start"] = values.pop("t")
    if "kind" not in values and "fault" in values:
        values["kind"] = values.pop("fault")
    unknown = sorted(set(values) - FAULT_FIELDS)
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(FAULT_FIELDS)}")
    if not isinstance(values.get("kind"), str):
        raise ParameterError(f"{where} needs a kind, one of {KINDS}")
    for name in ("motor",):
        if name in values and not isinstance(values[name], str):
            raise ParameterError(f"{where}.{name} must be a string, got {values[name]!r}")
    for name in ("counts", "samples"):  # YAML 3.0 is a whole number too
        if isinstance(values.get(name), float) and values[name].is_integer():
            values[name] = int(values[name])
    try:
        return Fault(**values)
    except ParameterError as err:
        raise ParameterError(f"{where}: {err}") from None


def parse_faults(text: str) -> list[Fault]:
    """Faults from YAML text: one mapping or a list of them ('' = none)."""
    if not text.strip():
        return []
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ParameterError(f"faults: not YAML: {err}") from None
    items = raw if isinstance(raw, list) else [raw]
    return [fault_from_mapping(item, f"faults[{i}]") for i, item in enumerate(items)]


@dataclass
class FaultEvent:
    """A fault starting or ending, at the stamp of the first sample it concerns."""

    index: int
    fault: Fault
    event: str  # "start" | "end"
    stamp_ns: int


class FaultInjector:
    """Applies the scheduled faults to one ``JointPlant`` (see the module docstring)."""

    def __init__(self, period: float, seed: int, back_emf_constants: tuple[float, float]) -> None:
        self.period = period
        self._seed = seed
        self._kb = back_emf_constants
        self.faults: list[Fault] = []
        self._rngs: list[np.random.Generator] = []
        self._state: list[str] = []  # pending | active | ended
        self._live: list[int] = []  # indices not ended yet: the per-sample work is over them
        self._frozen: dict[int, int] = {}  # dropout index -> frozen counts
        self._tripped: set[int] = set()  # overcurrent faults that have tripped their bridge
        self._history: deque[MotorFeedback] = deque(maxlen=MAX_LATENCY + 1)
        self._last_delivered = -1
        self.events: list[FaultEvent] = []  # not yet reported (the node drains them)
        self.lost_samples = 0
        self.delayed_samples = 0

    # --- schedule ------------------------------------------------------------------------
    def schedule(self, fault: Fault) -> Fault:
        """Add ``fault`` (a start already past acts from the next sample)."""
        index = len(self.faults)
        self.faults.append(fault)
        self._rngs.append(np.random.default_rng([self._seed, index, 0x4D4D]))
        self._state.append("pending")
        self._live.append(index)
        return fault

    def schedule_now(self, fault: Fault, now: float) -> Fault:
        """Run-time injection: a fault without an explicit start begins at ``now``."""
        return self.schedule(replace(fault, start=max(fault.start, now)))

    @property
    def active(self) -> list[Fault]:
        return [self.faults[i] for i in self._live if self._state[i] == "active"]

    # --- time ------------------------------------------------------------------------------
    def _window(self, i: int, fault: Fault) -> tuple[float, float]:
        end = fault.end
        if fault.kind == "encoder_glitch" and fault.duration == 0.0:
            end = fault.start + self.period
        if fault.kind == "payload_drop":
            end = fault.start + 0.5 * self.period  # concerns one period / sample
        # (an overcurrent trip has no end in time: it lasts until its amplifier is reset)
        eps = 1e-9 * self.period
        return fault.start - eps, end - eps

    def _update_states(self, t: float, stamp_ns: int) -> None:
        for i in list(self._live):
            fault, state = self.faults[i], self._state[i]
            begin, end = self._window(i, fault)
            if state == "pending" and t >= begin:
                self._state[i] = state = "active"
                self.events.append(FaultEvent(i, fault, "start", stamp_ns))
            if state == "active" and t >= end:
                self._end(i, fault, stamp_ns)

    def _end(self, i: int, fault: Fault, stamp_ns: int) -> None:
        self._state[i] = "ended"
        self._live.remove(i)
        self._frozen.pop(i, None)
        self.events.append(FaultEvent(i, fault, "end", stamp_ns))

    # --- plant side ------------------------------------------------------------------------
    def before_period(self, plant: JointPlant) -> None:
        """Faults that act on the hardware for the period that starts now."""
        if not self._live and not any(plant.locked_motors):
            return
        self._update_states(plant.time, plant.stamp_ns)
        locked = [False, False]
        for i in list(self._live):  # (a reset trip ends here)
            fault = self.faults[i]
            if self._state[i] != "active":
                continue
            motor = MOTORS.index(fault.motor)
            if fault.kind == "overcurrent_trip":
                amp = plant.micro_amplifier if motor == 0 else plant.macro_amplifier
                if i not in self._tripped:
                    amp.trip(f"injected over-current at plant t={fault.start:g} s")
                    self._tripped.add(i)
                elif not amp.status.tripped:  # reset since the last period: the fault ends
                    self._end(i, fault, plant.stamp_ns)
            elif fault.kind == "payload_drop" and plant.payload_mass != fault.mass:
                plant.set_payload_mass(fault.mass)
            elif fault.kind == "stuck_motor":
                locked[motor] = True
        for motor in (0, 1):
            plant.lock_motor(motor, locked[motor])

    # --- sensor and transport side --------------------------------------------------------
    def deliver(self, sample: MotorFeedback) -> MotorFeedback | None:
        """The sample as ``motors/feedback`` carries it now, or None if nothing arrives."""
        if not self._live:  # none pending or active: no history is needed either
            self._last_delivered = sample.stamp_ns
            return sample
        corrupted, latency, loss = self._measure(sample)
        out: MotorFeedback | None = corrupted
        if latency:
            old = self._history[-1 - latency] if len(self._history) > latency else None
            out = old if old is not None and old.stamp_ns > self._last_delivered else None
            self.delayed_samples += 1
        for i in loss:  # one draw per sample and fault: the same seed, the same losses
            lost = float(self._rngs[i].random()) < self.faults[i].probability
            if lost and out is not None:
                out = None
                self.lost_samples += 1
        if out is not None:
            self._last_delivered = out.stamp_ns
        return out

    def observe(self, sample: MotorFeedback) -> None:
        """A sample that was measured but not sent (a late real-time tick integrates several
        periods and sends only the newest): kept, so that a latency of N samples stays N
        periods in time."""
        if self._live:
            self._measure(sample)

    def _measure(self, sample: MotorFeedback) -> tuple[MotorFeedback, int, list[int]]:
        """The sample with the sensor faults applied, appended to the history; with the
        latency and the loss faults active for it."""
        self._update_states(sample.stamp_ns * 1e-9, sample.stamp_ns)
        counts = [sample.micro_counts, sample.macro_counts]
        velocity = [sample.micro_velocity, sample.macro_velocity]
        latency, loss = 0, []
        for i in self._live:
            fault = self.faults[i]
            if self._state[i] != "active":
                continue
            motor = MOTORS.index(fault.motor)
            if fault.kind == "encoder_dropout":
                counts[motor] = self._frozen.setdefault(i, counts[motor])
            elif fault.kind == "encoder_glitch":
                counts[motor] += fault.counts
            elif fault.kind == "back_emf_noise":
                sigma = fault.noise_std / self._kb[motor]
                velocity[motor] += sigma * float(self._rngs[i].standard_normal())
            elif fault.kind == "feedback_latency":
                latency = max(latency, fault.samples)
            elif fault.kind == "feedback_loss":
                loss.append(i)
        corrupted = MotorFeedback(
            sample.stamp_ns, counts[0], counts[1], velocity[0], velocity[1], *sample[5:]
        )
        self._history.append(corrupted)
        return corrupted, latency, loss

    def drain_events(self) -> list[FaultEvent]:
        events, self.events = self.events, []
        return events
