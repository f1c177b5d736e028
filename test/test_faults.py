"""Fault injection and the safety supervisor, ROS-free: each fault does what the table in
``mm_sim.model.faults`` says, reproducibly, and the supervisor's rules trip where documented."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_control.laws.measurement import MeasurementProcessor
from mm_control.laws.supervisor import OK, STOPPING, ZEROED, SafetySupervisor, SupervisorConfig
from mm_msgs_py.messages import MotorFeedback
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError
from mm_sim.model.faults import Fault, FaultInjector, parse_faults
from mm_sim.model.params import AmplifierParams, InitialConditions, PlantParams
from mm_sim.model.plant import JointPlant

DEG = math.pi / 180.0


def run(plant: JointPlant, injector: FaultInjector, steps: int, volts=(0.0, 0.0)):
    """Step with faults; the delivered samples (None = lost)."""
    out = []
    for _ in range(steps):
        injector.before_period(plant)
        plant.step(*volts)
        out.append(injector.deliver(plant.feedback))
    return out


def make(faults: list[Fault], seed: int = 0, **params):
    plant = JointPlant(PlantParams(**params), InitialConditions(), seed=seed)
    injector = FaultInjector(plant.period, seed, (0.0212, 0.0292))
    for f in faults:
        injector.schedule(f)
    return plant, injector


def test_faults_from_yaml_are_validated_and_errors_name_the_key():
    faults = parse_faults("[{kind: encoder_glitch, t: 1.0, counts: 200}, {fault: payload_drop}]")
    assert faults[0].start == 1.0 and faults[0].counts == 200
    assert faults[1].kind == "payload_drop"
    for text, fragment in [
        ("{kind: encoder_glitch}", "non-zero count jump"),
        ("{kind: feedback_loss, probability: 1.5}", "probability"),
        ("{kind: teleport}", "teleport"),
        ("{kind: back_emf_noise, noise_std: 0.1, colour: red}", "colour"),
        ("{kind: payload_drop, duration: 1.0}", "instantaneous"),
        ("{kind: stuck_motor, motor: elbow}", "elbow"),
    ]:
        with pytest.raises(ParameterError, match=fragment):
            parse_faults(text)


def test_encoder_dropout_freezes_counts_and_glitch_jumps_them_while_truth_is_untouched():
    faults = [
        Fault("encoder_dropout", start=0.010, duration=0.020, motor="micro"),
        Fault("encoder_glitch", start=0.050, counts=300, motor="macro"),
    ]
    plant, inj = make(faults)
    truth_counts, fb = [], []
    for _ in range(80):
        inj.before_period(plant)
        plant.step(20.0, 5.0)  # both motors turn
        truth_counts.append((plant.feedback.micro_counts, plant.feedback.macro_counts))
        fb.append(inj.deliver(plant.feedback))
    t = np.array([s.stamp_ns for s in fb]) * 1e-9
    micro = np.array([s.micro_counts for s in fb])
    true_micro = np.array([c[0] for c in truth_counts])
    during = (t >= 0.010 - 1e-9) & (t < 0.030 - 1e-9)
    assert len(set(micro[during])) == 1  # frozen at the value at the start
    assert np.ptp(true_micro[during]) > 10  # while the motor turned
    assert np.array_equal(micro[~during], true_micro[~during])
    macro = np.array([s.macro_counts for s in fb]) - np.array([c[1] for c in truth_counts])
    assert list(np.flatnonzero(macro)) == [int(np.flatnonzero(np.isclose(t, 0.050))[0])]
    assert macro[macro != 0][0] == 300  # one sample, 300 counts
    assert [e.event for e in inj.drain_events()] == ["start", "end", "start", "end"]


def test_back_emf_noise_burst_has_its_std_and_leaves_the_sensor_noise_stream_alone():
    noisy, inj = make([Fault("back_emf_noise", start=0.0, duration=1.0, noise_std=0.2)])
    clean, inj0 = make([])
    a = run(noisy, inj, 1000, (5.0, 0.0))
    b = run(clean, inj0, 1000, (5.0, 0.0))
    extra = np.array([x.micro_velocity - y.micro_velocity for x, y in zip(a, b, strict=True)])
    assert np.std(extra) == pytest.approx(0.2 / 0.0212, rel=0.1)  # noise_std / k_b
    assert [x.macro_velocity for x in a] == [y.macro_velocity for y in b]


def test_feedback_loss_is_seeded_and_close_to_its_probability():
    losses = []
    for _ in range(2):
        plant, inj = make([Fault("feedback_loss", start=0.0, duration=2.0, probability=0.25)])
        losses.append([s is None for s in run(plant, inj, 2000)])
    assert losses[0] == losses[1]  # the same seed, the same losses
    assert np.mean(losses[0]) == pytest.approx(0.25, abs=0.03)


def test_feedback_latency_delivers_each_sample_n_samples_late_with_its_own_stamp():
    plant, inj = make([Fault("feedback_latency", start=0.010, duration=0.020, samples=3)])
    out = run(plant, inj, 50)
    stamps = [None if s is None else s.stamp_ns for s in out]
    period_ns = plant.period_ns
    k0 = 9  # the sample at 10 ms is out[9] (out[k] is sample k + 1)
    assert stamps[k0 : k0 + 3] == [None, None, None]  # the first 3 samples of the fault
    for k in range(k0 + 3, k0 + 20):  # then each sample 3 late
        assert stamps[k] == (k + 1 - 3) * period_ns
    delivered = [s for s in stamps if s is not None]
    assert delivered == sorted(set(delivered))  # never out of order, never twice


def test_latency_stays_n_periods_when_late_ticks_send_only_the_newest_sample():
    """Real time: a late tick integrates several periods and sends only the newest sample;
    the samples it measured but did not send still count, so 4 samples late is 4 periods."""
    plant, inj = make([Fault("feedback_latency", start=0.0, duration=1.0, samples=4)])
    lags = []
    for tick in range(60):
        steps = 3 if tick % 7 == 0 else 1  # every 7th tick is 2 periods late
        for step in range(steps):
            inj.before_period(plant)
            plant.step(0.0, 0.0)
            if step < steps - 1:
                inj.observe(plant.feedback)
        out = inj.deliver(plant.feedback)
        if out is not None:
            lags.append(plant.stamp_ns - out.stamp_ns)
    assert len(lags) > 50
    assert set(lags) == {4 * plant.period_ns}


def test_a_tripped_amplifier_applies_zero_volts_until_reset():
    plant, inj = make([Fault("overcurrent_trip", start=0.005)])
    run(plant, inj, 20, (10.0, 10.0))
    amp = plant.micro_amplifier
    assert amp.status.tripped and amp.status.trips == 1
    assert plant.ground_truth.micro_voltage_applied == 0.0
    assert plant.ground_truth.macro_voltage_applied == 10.0
    assert amp.reset() and not amp.reset()
    run(plant, inj, 1, (10.0, 10.0))
    assert plant.ground_truth.micro_voltage_applied == 10.0


def test_an_overcurrent_threshold_trips_the_bridge_by_itself():
    plant = JointPlant(
        PlantParams(amplifier=AmplifierParams(overcurrent_trip_current=0.3)), seed=0
    )
    for _ in range(50):
        plant.step(27.5, 0.0)  # stall current 27.5 V / 21 ohm = 1.3 A > 0.3 A
    assert plant.micro_amplifier.status.tripped
    assert abs(plant.ground_truth.micro_current) < 0.3


def test_a_stuck_micro_motor_holds_the_link_and_reads_stall_electrics():
    plant, inj = make(
        [Fault("stuck_motor", start=0.0, duration=0.5)], electrical_model="inductive"
    )
    phi0 = plant.link_angle
    out = run(plant, inj, 400, (10.0, 0.0))
    g = plant.ground_truth
    assert g.link_angle == phi0 and g.micro_rate == 0.0
    assert g.micro_current == pytest.approx(10.0 / 21.0, rel=1e-6)  # V / R: no back-EMF
    assert abs(out[-1].micro_velocity) < 2.0  # the back-EMF circuit sees a stalled motor
    run(plant, inj, 200, (10.0, 0.0))
    assert plant.link_angle > phi0 + 1 * DEG  # free again after 0.5 s


def test_payload_drop_changes_the_true_mass_once():
    plant, inj = make([Fault("payload_drop", start=0.003, mass=0.35)])
    run(plant, inj, 10)
    assert plant.payload_mass == 0.35


# --- the supervisor ------------------------------------------------------------------------
TR = Transmission()


def sample(k: int, micro_counts: int, micro_velocity: float = 0.0) -> MotorFeedback:
    return MotorFeedback(k * 1_000_000, micro_counts, 0, micro_velocity, 0.0, 0.0, 0.0)


def judge(sup: SafetySupervisor, samples: list[MotorFeedback], reference: float | None):
    proc = MeasurementProcessor(transmission=TR)
    verdicts = []
    for fb in samples:
        m = proc.update(fb.stamp_ns * 1e-9, 0.001, fb)
        verdicts.append(sup.update(fb.stamp_ns * 1e-9, 0.001, fb, m, reference))
    return verdicts


def counts_at(phi: float) -> int:
    return TR.counts(TR.micro_motor_angle(phi))


def test_supervisor_stops_on_a_tracking_error_beyond_the_limit_and_latches():
    sup = SafetySupervisor(SupervisorConfig(), TR)
    ok = judge(sup, [sample(k, counts_at(90 * DEG)) for k in range(5)], 90 * DEG + 4.9 * DEG)
    assert all(v.mode == OK for v in ok)
    v = judge(sup, [sample(5, counts_at(90 * DEG))], 90 * DEG + 5.2 * DEG)[0]
    assert v.mode == STOPPING and v.changed and "tracking error" in v.reason
    assert v.hold_angle == pytest.approx(90 * DEG, abs=0.001)
    later = judge(sup, [sample(6, counts_at(90 * DEG))], 90 * DEG)[0]
    assert later.mode == STOPPING and not later.changed  # latched
    assert sup.reset().mode == OK


def test_supervisor_stops_outside_the_operating_range_plus_margin():
    sup = SafetySupervisor(SupervisorConfig(range_margin=5 * DEG), TR)
    assert judge(sup, [sample(0, counts_at(26 * DEG))], None)[0].mode == OK
    v = judge(sup, [sample(1, counts_at(24 * DEG))], None)[0]
    assert v.mode == STOPPING and "outside 30..150" in v.reason


def test_supervisor_zeroes_when_the_encoder_stands_still_but_the_motor_turns():
    sup = SafetySupervisor(SupervisorConfig(dead_encoder_window=0.1, dead_encoder_speed=30.0), TR)
    c = counts_at(90 * DEG)
    # 25 rad/s of back-EMF speed is below the threshold: never dead
    assert all(v.mode == OK for v in judge(sup, [sample(k, c, 25.0) for k in range(300)], None))
    sup = SafetySupervisor(SupervisorConfig(dead_encoder_window=0.1, dead_encoder_speed=30.0), TR)
    verdicts = judge(sup, [sample(k, c, 100.0) for k in range(200)], None)
    first = next(k for k, v in enumerate(verdicts) if v.mode != OK)
    assert verdicts[first].mode == ZEROED and "micro encoder dead" in verdicts[first].reason
    assert first == 100  # 0.1 s after the count last changed (sample 0)


def test_supervisor_zeroes_when_a_controlled_stop_cannot_hold():
    cfg = SupervisorConfig(max_tracking_error=2 * DEG, stop_timeout=0.05)
    sup = SafetySupervisor(cfg, TR)
    judge(sup, [sample(0, counts_at(90 * DEG))], 93 * DEG)  # trip: hold 90 deg
    assert sup.mode == STOPPING
    drift = [sample(k, counts_at(90 * DEG + 3 * DEG), 0.0) for k in range(1, 80)]
    verdicts = judge(sup, drift, None)
    first = next(k for k, v in enumerate(verdicts) if v.mode == ZEROED)
    assert "controlled stop failed" in verdicts[first].reason
    assert first == pytest.approx(50, abs=2)  # after stop_timeout = 50 samples


def test_after_a_reset_outside_the_range_the_arm_may_be_brought_back():
    from mm_control.laws.planner import CubicPlan, ViaPoint, replan

    sup = SafetySupervisor(SupervisorConfig(range_margin=5 * DEG), TR)
    assert judge(sup, [sample(0, counts_at(170 * DEG))], None)[0].mode == STOPPING
    assert sup.reset().mode == OK
    # on the stop at 170 deg after the reset: no new trip, so a goal can move it back...
    assert judge(sup, [sample(1, counts_at(170 * DEG))], None)[0].mode == OK
    plan = replan(CubicPlan.hold(0.0, 170 * DEG), 0.0, [ViaPoint(140 * DEG, 2.0)])
    assert plan.sample(2.0).pos == pytest.approx(140 * DEG)
    # ...and once back inside 30..150 deg the range rule holds again
    assert judge(sup, [sample(2, counts_at(149 * DEG))], None)[0].mode == OK
    assert judge(sup, [sample(3, counts_at(156 * DEG))], None)[0].mode == STOPPING


def test_fault_responses_measure_the_error_the_recovery_and_the_verdict():
    from mm_control.analysis.fault_report import fault_responses
    from mm_control.bags.events import FaultRecord, SafetyRecord

    t = np.arange(0, 5.0, 0.001)
    error = np.zeros_like(t)
    error[(t >= 1.0) & (t < 1.5)] = 2.0 * DEG  # during the fault
    error[(t >= 1.5) & (t < 1.8)] = 1.0 * DEG  # the aftermath, back in the band at 1.8 s
    error[(t >= 1.9) & (t < 1.95)] = 0.6 * DEG  # a short excursion again: not yet recovered
    faults = [
        FaultRecord(0, "stuck_motor", 1.0, 1.5, {}),
        FaultRecord(1, "payload_drop", 3.0, math.inf, {}),
    ]
    safety = [SafetyRecord("mm_tracking_controller", 1.2, "stopping", "trip", "why")]
    r0, r1 = fault_responses(t, error, faults, safety, 0.001, 0.5 * DEG)
    assert r0.max_abs_error_during_deg == pytest.approx(2.0)
    assert r0.max_abs_error_after_deg == pytest.approx(1.0)
    assert r0.recovery_time == pytest.approx(1.95 - 1.5, abs=1e-9)  # in the band for 0.2 s
    assert (r0.supervisor_mode, r0.supervisor_delay) == ("stopping", pytest.approx(0.2))
    assert r1.end == pytest.approx(3.001)  # instantaneous: one period
    assert r1.recovery_time == 0.0 and r1.supervisor_mode == "ok"  # the trip was before it


def test_a_trip_is_the_answer_to_the_latest_fault_started_before_it():
    """A fault ended 0.5 s before another one starts does not get the other one's trip."""
    from mm_control.analysis.fault_report import fault_responses
    from mm_control.bags.events import FaultRecord, SafetyRecord

    t = np.arange(0, 3.0, 0.001)
    faults = [
        FaultRecord(0, "back_emf_noise", 0.3, 0.5, {}),
        FaultRecord(1, "encoder_dropout", 1.0, 1.3, {}),
    ]
    safety = [SafetyRecord("mm_tracking_controller", 1.1, "zeroed", "trip", "encoder dead")]
    r0, r1 = fault_responses(t, np.zeros_like(t), faults, safety, 0.001, 0.5 * DEG)
    assert r0.supervisor_mode == "ok" and r0.supervisor_delay is None
    assert (r1.supervisor_mode, r1.supervisor_delay) == ("zeroed", pytest.approx(0.1))


def test_an_injected_trip_lasts_until_its_amplifier_is_reset():
    plant, inj = make([Fault("overcurrent_trip", start=0.005, motor="macro")])
    run(plant, inj, 30, (5.0, 5.0))
    assert [e.event for e in inj.drain_events()] == ["start"]  # still tripped: no end
    assert plant.macro_amplifier.reset()
    reset_at = plant.stamp_ns
    run(plant, inj, 2, (5.0, 5.0))
    (end,) = inj.drain_events()
    assert end.event == "end" and end.stamp_ns == reset_at  # the first period after the reset
    assert plant.ground_truth.macro_voltage_applied > 1.0  # driving again, not re-tripped
    assert inj.active == []
