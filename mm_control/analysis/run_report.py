"""The report on a run: what the report's chapter 5 reports (``analyze`` -> ``Report``,
dataclasses; ``json.dumps(asdict(report))`` works).

Metrics (definitions in ``mm_msgs_py.metrics``; angles reported in degrees, nut in mm):

* per move (a plan with at least two knots, from its first to its last knot; cut short by the
  next plan): max and RMS of phi - phi_d, the error at its end, the max error while holding to
  the next move; the final approach (the plan's last segment to the next move) as a step
  response, python-control ``step_info`` on (phi - phi_d(start)) / (target - phi_d(start)):
  settling time (2 % band), rise time, overshoot (``metrics.step_info`` implements
  python-control's ``step_info`` definitions; the tests check it against python-control); and
  the time after the planned end until |phi - target| stays within ``settle_band_deg``. The
  approach and the hold end at the next move or payload change (the next disturbance).
* per payload interval (from the start, then after each change): the estimate's error at the
  end, its settling time into 5 % and 1 % bands of the true mass, the nut against the balance
  point a* = m g l / (k r) of the estimate and of the true mass.
* hardware ratings (report table 5-3, section 2-3-1): peak and RMS of both commanded voltages,
  true currents, motor speeds and torques k_i I, the nut speed, with the time over each rating
  and the longest uninterrupted time over it.
* amplifier limiting events, from the ground truth: the applied voltage differs from the
  (clamped) command (current limiting), commands beyond the supply or not finite, and the
  current limit in force dropping to the continuous value (surge budget used up).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mm_control.analysis.fault_report import FaultResponse, fault_responses
from mm_control.analysis.run_signals import AnalysisConfig, Signals, signals
from mm_control.bags.events import SafetyRecord
from mm_control.bags.run_data import DEG, MOTORS, PayloadChange, RunData
from mm_msgs_py import metrics


@dataclass
class MoveMetrics:
    """One move (a plan). Angles in degrees, times in seconds (absolute: sim time)."""

    index: int
    start: float
    end: float  # the planned end (last knot)
    from_deg: float  # phi_d at the start
    to_deg: float  # the last knot
    interrupted: bool  # a new plan started before the end
    max_abs_error_deg: float  # |phi - phi_d| from start to end
    rms_error_deg: float
    error_at_end_deg: float  # phi - phi_d at the end
    hold_until: float  # the next move's start or payload change (or the end of the run)
    max_abs_error_hold_deg: float  # |phi - phi_d| from the end to hold_until
    # the final approach (last segment to hold_until) as a step response, python-control
    approach_start: float
    settling_time: float  # s after approach_start, 2 % band (settling_threshold); inf: never
    rise_time: float  # s, 10 % -> 90 %
    overshoot_percent: float  # of the approach's amplitude
    overshoot_deg: float  # max excursion past the target
    settle_after_end: float  # s after ``end`` until |phi - target| <= settle_band_deg for good


@dataclass
class PayloadMetrics:
    """One interval of constant true payload: from the start, or from a pick / place."""

    start: float
    end: float  # last sample before the next change (or of the run)
    true_mass: float  # kg
    previous_mass: float | None  # kg before the change (None: the run's start)
    estimate_at_start: float  # kg
    estimate_at_end: float
    error_at_end: float  # kg, m_hat - m
    error_at_end_percent: float
    settling_time_5pct: float  # s after start into +-5 % of m for good (inf: never)
    settling_time_1pct: float
    nut_minus_estimate_balance_end_mm: float  # a - a*(m_hat) at the end
    nut_minus_true_balance_end_mm: float  # a - a*(m) at the end
    max_abs_nut_minus_estimate_balance_mm: float  # over the interval
    nut_settling_time: float  # s after start until |a - a*(m)| <= nut_band for good
    max_abs_nut_minus_estimate_balance_settled_mm: float  # from nut_settling_time to the end
    max_abs_error_deg: float  # tracking |phi - phi_d| over the interval (the pick's transient)


@dataclass
class RatingCheck:
    """Peak / RMS of one signal against one rating (report table 5-3)."""

    signal: str  # e.g. "micro current"
    unit: str
    peak: float
    rms: float
    rating: str  # what the limit is
    limit: float
    time_over: float  # s with |x| over the limit (voltage: at the supply rail)
    longest_over: float  # s, longest uninterrupted
    ok: bool
    rule: str  # what ``ok`` checks


@dataclass
class LimitingEvent:
    """A run of periods in which the amplifier limited, from the ground truth.

    output_off (0 V applied for a non-zero command: a tripped bridge or the real-time watchdog)
    / current_limited / voltage_clamped / invalid_command: ``start`` .. ``end`` are the stamps of
    the samples that end the affected periods (a row's applied and commanded voltages are those
    of the period that ends at it). surge_exhausted: the stamps at which the limit in force
    (from that sample on) is the continuous current; its peak current is over the periods that
    follow them.
    """

    motor: str
    kind: str  # output_off | current_limited | voltage_clamped | invalid_command | surge_exhausted
    start: float
    end: float
    duration: float  # s
    periods: int
    peak_current: float  # A, max |I| during the event
    max_voltage_reduction: float  # V, max |clamped command - applied|


@dataclass
class LimitingSummary:
    motor: str
    kind: str
    events: int
    total_time: float  # s


@dataclass
class TrackingSummary:
    max_abs_error_deg: float
    rms_error_deg: float
    time_over_spec: float  # s with |phi - phi_d| > tracking_spec_deg
    spec_deg: float
    max_abs_nut_minus_estimate_balance_mm: float
    rms_nut_minus_estimate_balance_mm: float
    max_abs_nut_minus_true_balance_mm: float


@dataclass
class Report:
    source: str
    namespace: str
    start: float
    end: float
    samples: int
    period: float
    messages: int
    message_counts: dict[str, int]
    tracking: TrackingSummary
    moves: list[MoveMetrics]
    payload_changes: list[PayloadChange]
    payload: list[PayloadMetrics]
    ratings: list[RatingCheck]
    within_ratings: bool
    limiting_summary: list[LimitingSummary]
    limiting_events: list[LimitingEvent]
    diagnostics: dict[str, dict[str, str]]  # status -> key -> value, the last message
    diagnostics_worst_level: dict[str, int]  # status -> highest level seen (0 OK, 1 WARN, 2 ERROR)
    notes: list[str]
    thresholds: dict[str, float]
    faults: list[FaultResponse] = field(default_factory=list)
    safety: list[SafetyRecord] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _f(x: Any) -> float:
    return float(x)


def _masked_stat(fn: Any, x: np.ndarray, mask: np.ndarray | None = None) -> float:
    """fn (peak_abs / rms) over the finite samples of 1-D ``x`` in ``mask``; NaN if none (a
    signal missing from a bag, e.g. before the first message of its topic, is NaN)."""
    m = np.isfinite(x) if mask is None else mask & np.isfinite(x)
    return float(fn(x, m)) if np.any(m) else math.nan


def _peak(x: np.ndarray) -> float:
    return _masked_stat(metrics.peak_abs, x)


def _rms(x: np.ndarray) -> float:
    return _masked_stat(metrics.rms, x)


def _step_metrics(
    t: np.ndarray, y: np.ndarray, t0: float, y0: float, target: float, threshold: float
) -> tuple[float, float, float, float]:
    """(settling time, rise time, overshoot %, overshoot in y units) of y from y0 to target:
    ``metrics.step_info`` (python-control's definitions) on the normalised response."""
    amplitude = target - y0
    if not len(t) or abs(amplitude) < 1e-9:
        return math.nan, math.nan, math.nan, math.nan
    over = max(float(np.max(np.sign(amplitude) * (y - target))), 0.0)
    info = metrics.step_info((y - y0) / amplitude, t - t0, 1.0, threshold)
    settling = info["SettlingTime"]
    return (
        math.inf if math.isnan(settling) else settling,
        info["RiseTime"],
        info["Overshoot"],
        over,
    )


def _moves(run: RunData, s: Signals, cfg: AnalysisConfig) -> list[MoveMetrics]:
    t, err = s.t, s.error
    plans = sorted((p for p in run.plans if p.is_move), key=lambda p: p.start)
    h = metrics.half_period(t)
    out = []
    for i, p in enumerate(plans):
        start, end = p.start, p.end
        next_start = plans[i + 1].start if i + 1 < len(plans) else float(t[-1])
        interrupted = next_start < end - h
        later_changes = [c.t for c in run.payload_changes if c.t > end + h]
        hold_until = min([next_start, *later_changes]) if not interrupted else next_start
        move_end = min(end, hold_until)
        w_move = metrics.window(t, start, move_end)
        w_hold = metrics.window(t, move_end, hold_until) & (t > move_end + h)
        knots = p.knots
        approach_start = knots.start_ns * 1e-9 + knots.times[-2]
        target = knots.positions[-1]
        w_app = metrics.window(t, approach_start, hold_until)
        i0 = metrics.index_at(t, approach_start)
        settle, rise, os_pct, os_rad = _step_metrics(
            t[w_app], s.phi[w_app], t[i0], s.phi_d[i0], target, cfg.settling_threshold
        )
        after = (
            metrics.settling_time(t, s.phi, target, cfg.settle_band_deg / DEG, end, hold_until)
            if not interrupted
            else math.nan
        )
        i_start = metrics.index_at(t, start)
        out.append(
            MoveMetrics(
                index=i + 1,
                start=start,
                end=end,
                from_deg=_f(s.phi_d[i_start] * DEG),
                to_deg=target * DEG,
                interrupted=interrupted,
                max_abs_error_deg=_masked_stat(metrics.peak_abs, err, w_move) * DEG,
                rms_error_deg=_masked_stat(metrics.rms, err, w_move) * DEG,
                error_at_end_deg=_f(err[metrics.index_at(t, move_end)] * DEG),
                hold_until=hold_until,
                max_abs_error_hold_deg=_masked_stat(metrics.peak_abs, err, w_hold) * DEG,
                approach_start=approach_start,
                settling_time=settle,
                rise_time=rise,
                overshoot_percent=os_pct,
                overshoot_deg=os_rad * DEG,
                settle_after_end=after,
            )
        )
    return out


def _payload(run: RunData, s: Signals, cfg: AnalysisConfig) -> list[PayloadMetrics]:
    t = s.t
    if not len(t):
        return []
    bounds = [(float(t[0]), None)] + [(c.t, c) for c in run.payload_changes]
    gain = cfg.plant.link.balance_point(1.0)  # the true arm's (cfg resolved for the run)
    out = []
    for j, (t0, change) in enumerate(bounds):
        i0 = metrics.index_at(t, t0)
        i1 = run.payload_changes[j].index - 1 if j < len(run.payload_changes) else len(t) - 1
        t1 = float(t[i1])
        m = float(s.m_true[i0])
        a_true = m * gain
        lo5, lo1 = cfg.mass_bands
        w = metrics.window(t, t0, t1)
        dev = s.a - s.a_balance_estimate
        nut_settle = metrics.settling_time(t, s.a, a_true, cfg.nut_band, t0, t1)
        w_settled = (
            metrics.window(t, t0 + nut_settle, t1) if math.isfinite(nut_settle) else w & False
        )
        out.append(
            PayloadMetrics(
                start=t0,
                end=t1,
                true_mass=m,
                previous_mass=None if change is None else change.mass_before,
                estimate_at_start=_f(s.m_hat[i0]),
                estimate_at_end=_f(s.m_hat[i1]),
                error_at_end=_f(s.m_hat[i1] - m),
                error_at_end_percent=_f(100.0 * (s.m_hat[i1] - m) / m) if m else math.nan,
                settling_time_5pct=metrics.settling_time(t, s.m_hat, m, lo5 * m, t0, t1),
                settling_time_1pct=metrics.settling_time(t, s.m_hat, m, lo1 * m, t0, t1),
                nut_minus_estimate_balance_end_mm=_f(1e3 * dev[i1]),
                nut_minus_true_balance_end_mm=_f(1e3 * (s.a[i1] - a_true)),
                max_abs_nut_minus_estimate_balance_mm=1e3 * _masked_stat(metrics.peak_abs, dev, w),
                nut_settling_time=nut_settle,
                max_abs_nut_minus_estimate_balance_settled_mm=1e3
                * _masked_stat(metrics.peak_abs, dev, w_settled),
                max_abs_error_deg=_masked_stat(metrics.peak_abs, s.error, w) * DEG,
            )
        )
    return out


def _ratings(s: Signals, cfg: AnalysisConfig) -> list[RatingCheck]:
    p, t = cfg.plant, s.t
    amp = p.amplifier
    out = []

    def add(
        signal: str,
        unit: str,
        x: np.ndarray,
        rating: str,
        limit: float,
        ok_rule: str,
        over_limit: float | None = None,
        ok: bool | None = None,
        forward: bool = False,
    ) -> None:
        over = limit if over_limit is None else over_limit
        peak, rms = _peak(x), _rms(x)
        out.append(
            RatingCheck(
                signal,
                unit,
                peak,
                rms,
                rating,
                limit,
                metrics.time_over(t, x, over, forward),
                metrics.longest_run_over(t, x, over, forward),
                bool(peak <= limit if ok is None else ok),
                ok_rule,
            )
        )

    for i, (name, motor) in enumerate((("micro", p.micro), ("macro", p.macro))):
        v = s.v_command[:, i]
        add(
            f"{name} voltage",
            "V",
            v,
            f"supply +-{amp.max_voltage:g} V",
            amp.max_voltage,
            "peak <= supply; time over = time at the rail",
            over_limit=amp.max_voltage * (1 - 1e-9),
            forward=True,
            ok=_peak(v) <= amp.max_voltage * (1 + 1e-9),
        )
        cur = s.current[:, i]
        cont = amp.continuous_current
        longest = metrics.longest_run_over(t, cur, cont * (1 + 1e-9))
        add(
            f"{name} current",
            "A",
            cur,
            f"{cont:g} A continuous",
            cont,
            f"no run over it longer than the {amp.surge_duration:g} s surge",
            over_limit=cont * (1 + 1e-9),
            ok=longest <= amp.surge_duration + 1e-9,
        )
        add(
            f"{name} current",
            "A",
            cur,
            f"{amp.surge_current:g} A surge",
            amp.surge_current,
            "peak <= surge (to rounding)",
            over_limit=amp.surge_current * (1 + 1e-6),
            ok=_peak(cur) <= amp.surge_current * (1 + 1e-6),
        )
        add(
            f"{name} speed",
            "rad/s",
            s.speed[:, i],
            f"max {motor.rated_speed:g} rad/s",
            motor.rated_speed,
            "peak <= rated speed",
        )
        tau = s.torque[:, i]
        factor = cfg.peak_torque_factor
        add(
            f"{name} torque",
            "N m",
            tau,
            f"{motor.rated_torque:g} N m continuous",
            motor.rated_torque,
            f"RMS <= rating and peak <= {factor:g} x rating",
            ok=_rms(tau) <= motor.rated_torque and _peak(tau) <= factor * motor.rated_torque,
        )
    nut_limit = p.transmission.nut_position(p.macro.rated_speed)
    add(
        "nut speed",
        "m/s",
        s.nut_speed,
        f"{nut_limit:.3g} m/s (macro rated speed)",
        nut_limit,
        "peak <= the macro's rated speed at the nut",
    )
    return out


def _limiting(s: Signals, cfg: AnalysisConfig) -> list[LimitingEvent]:
    amp = cfg.plant.amplifier
    t, dt = s.t, metrics.periods(s.t)
    out = []
    for i, motor in enumerate(MOTORS):
        cmd, applied = s.v_plant_command[:, i], s.v_applied[:, i]
        finite = np.isfinite(cmd)
        expected = np.where(
            finite, np.clip(np.nan_to_num(cmd), -amp.max_voltage, amp.max_voltage), 0.0
        )
        reduction = np.abs(expected - applied)
        # exactly 0 V for a non-zero command: the bridge is off (a trip, or the watchdog)
        off = (applied == 0.0) & (np.abs(expected) > 1e-9)
        kinds = {
            "output_off": off,
            "current_limited": (reduction > 1e-9 * (1.0 + np.abs(expected))) & ~off,
            "voltage_clamped": finite & (np.abs(np.nan_to_num(cmd)) > amp.max_voltage),
            "invalid_command": ~finite,
            "surge_exhausted": s.current_limit[:, i] < amp.surge_current * (1 - 1e-9),
        }
        for kind, mask in kinds.items():
            for i0, i1 in metrics.runs(mask):
                red = reduction[i0:i1]
                if kind == "surge_exhausted":  # the limit set at i0 acts on the next periods
                    j0, j1 = min(i0 + 1, len(t) - 1), min(i1 + 1, len(t))
                    duration = float(np.sum(dt[j0:j1]))
                else:
                    j0, j1 = i0, i1
                    duration = float(np.sum(dt[i0:i1]))
                out.append(
                    LimitingEvent(
                        motor,
                        kind,
                        float(t[i0]),
                        float(t[i1 - 1]),
                        duration,
                        i1 - i0,
                        float(np.max(np.abs(s.current[j0:j1, i]))),
                        float(np.max(red)) if kind != "surge_exhausted" else 0.0,
                    )
                )
    out.sort(key=lambda e: (e.start, e.motor, e.kind))
    return out


def _limiting_summary(events: list[LimitingEvent]) -> list[LimitingSummary]:
    out = []
    for motor in MOTORS:
        for kind in (
            "output_off",
            "current_limited",
            "voltage_clamped",
            "invalid_command",
            "surge_exhausted",
        ):
            ev = [e for e in events if e.motor == motor and e.kind == kind]
            out.append(LimitingSummary(motor, kind, len(ev), sum(e.duration for e in ev)))
    return out


def analyze(run: RunData, config: AnalysisConfig | None = None) -> Report:
    """All the metrics of the module docstring, as a ``Report``."""
    cfg = (config or AnalysisConfig()).for_run(run)
    s = signals(run, cfg)
    t, err = s.t, s.error
    events = _limiting(s, cfg)
    ratings = _ratings(s, cfg)
    dev_est = s.a - s.a_balance_estimate
    return Report(
        source=run.source,
        namespace=run.namespace,
        start=float(t[0]),
        end=float(t[-1]),
        samples=len(t),
        period=s.period,
        messages=run.message_total,
        message_counts=dict(sorted(run.message_counts.items())),
        tracking=TrackingSummary(
            max_abs_error_deg=_peak(err) * DEG,
            rms_error_deg=_rms(err) * DEG,
            time_over_spec=metrics.time_over(t, err, cfg.tracking_spec_deg / DEG),
            spec_deg=cfg.tracking_spec_deg,
            max_abs_nut_minus_estimate_balance_mm=1e3 * _peak(dev_est),
            rms_nut_minus_estimate_balance_mm=1e3 * _rms(dev_est),
            max_abs_nut_minus_true_balance_mm=1e3 * _peak(s.a - s.a_balance_true),
        ),
        moves=_moves(run, s, cfg),
        payload_changes=list(run.payload_changes),
        payload=_payload(run, s, cfg),
        ratings=ratings,
        within_ratings=all(r.ok for r in ratings),
        limiting_summary=_limiting_summary(events),
        limiting_events=events,
        diagnostics=run.diagnostics.last,
        diagnostics_worst_level=run.diagnostics.worst_level,
        notes=list(run.notes),
        faults=fault_responses(
            t, err, run.faults, run.safety, s.period, cfg.tracking_spec_deg / DEG
        ),
        safety=list(run.safety),
        thresholds={
            "tracking_spec_deg": cfg.tracking_spec_deg,
            "settling_threshold": cfg.settling_threshold,
            "settle_band_deg": cfg.settle_band_deg,
            "mass_band_5pct": cfg.mass_bands[0],
            "mass_band_1pct": cfg.mass_bands[1],
            "nut_band_m": cfg.nut_band,
            "peak_torque_factor": cfg.peak_torque_factor,
        },
    )
