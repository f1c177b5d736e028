"""What the plant reports on ``plant/diagnostics``, as plain data (ROS-free).

``plant_statuses(plant)`` gives one ``StatusReport`` per concern: each amplifier (trip, current
limit in force, surge budget, limited periods, clamped and invalid commands, longest run and
total time above the continuous current (from the current at every instant), the thermal RMS
estimate and whether it holds the limit), each motor's ratings (peak / RMS torque, time over
the rated speed and continuous torque) and the hard stops; ``timing_status`` and
``faults_status`` what the node adds. The node turns them into diagnostic_msgs; the synthetic
bag writer uses the same reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mm_msgs_py import topics
from mm_sim.model.faults import FaultInjector
from mm_sim.model.params import PlantParams
from mm_sim.model.plant import JointPlant
from mm_sim.model.plant_parameters import physics_text

OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


@dataclass(frozen=True)
class StatusReport:
    name: str
    level: int
    message: str
    values: dict[str, Any] = field(default_factory=dict)

    def key_values(self) -> list[tuple[str, str]]:
        """(key, text) pairs as DiagnosticStatus.values carries them."""
        return [
            (k, f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in self.values.items()
        ]


def plant_statuses(plant: JointPlant) -> list[StatusReport]:
    status = plant.status
    out = []
    for label, amp, rating in (
        ("micro", plant.micro_amplifier, status.micro),
        ("macro", plant.macro_amplifier, status.macro),
    ):
        s = amp.status
        warn = s.current_limit < amp.params.surge_current or s.invalid_commands
        out.append(
            StatusReport(
                f"mm_plant: {label} amplifier",
                ERROR if s.tripped else WARN if warn else OK,
                f"TRIPPED ({s.trip_reason}): output off until reset"
                if s.tripped
                else "current limit / clamp / invalid",
                {
                    "tripped": s.tripped,
                    "trips": s.trips,
                    "current_limit_A": s.current_limit,
                    "surge_budget_s": s.surge_budget,
                    "current_limited_periods": s.current_limited_periods,
                    "clamped_commands": s.clamped_commands,
                    "invalid_commands": s.invalid_commands,
                    "longest_run_above_continuous_s": s.longest_run_above_continuous,
                    "time_above_continuous_s": s.total_time_above_continuous,
                    "thermal_current_A": amp.thermal_current,
                    "thermal_limited": s.thermal_limited,
                },
            )
        )
        over = rating.time_over_speed > 0 or rating.time_over_torque > 0
        out.append(
            StatusReport(
                f"mm_plant: {label} motor ratings",
                WARN if over else OK,
                "rated speed / continuous torque exceeded" if over else "within ratings",
                {
                    "peak_speed_rad_s": rating.peak_speed,
                    "rated_speed_rad_s": rating.rated_speed,
                    "time_over_speed_s": rating.time_over_speed,
                    "peak_torque_Nm": rating.peak_torque,
                    "rms_torque_Nm": rating.rms_torque,
                    "rated_torque_Nm": rating.rated_torque,
                    "time_over_torque_s": rating.time_over_torque,
                },
            )
        )
    c = status.contacts
    contact = c.link_contact or c.nut_contact
    out.append(
        StatusReport(
            "mm_plant: hard stops",
            WARN if contact else OK,
            "in contact" if contact else "free",
            {
                "link_contact": c.link_contact,
                "nut_contact": c.nut_contact,
                "link_contact_time_s": c.link_contact_time,
                "nut_contact_time_s": c.nut_contact_time,
            },
        )
    )
    return out


def timing_status(
    mode: str, stepping: Any, samples_published: int, feedback_published: int
) -> StatusReport:
    """How the node keeps time: re-sends (lockstep), overruns, late commands and the watchdog
    (real time), what it published, and where plant t = 0 is on the node clock."""
    return StatusReport(
        topics.TIMING_STATUS,
        OK,
        mode,
        {
            "resends": stepping.resends,
            "overruns": stepping.overruns,
            "late_micro_commands": stepping.late_commands[0],
            "late_macro_commands": stepping.late_commands[1],
            "watchdog_trips": stepping.watchdog_trips,
            "watchdog_active": stepping.watchdog_active,
            "samples_published": samples_published,
            "feedback_published": feedback_published,
            topics.TIME_ORIGIN_KEY: stepping.time_origin_ns,
            # real time: this window's fresh fractions, latencies, periods (timing_window)
            **(stepping.window.take() if hasattr(stepping, "window") else {}),
        },
    )


def physics_status(params: PlantParams) -> StatusReport:
    """The physical parameters the plant runs (``plant_parameters.physics_text``)."""
    return StatusReport(
        topics.PHYSICS_STATUS, OK, "the plant's physical parameters", physics_text(params)
    )


def faults_status(injector: FaultInjector, plant: JointPlant) -> StatusReport:
    """The injected faults: how many are scheduled and active, what they did so far."""
    active = injector.active
    return StatusReport(
        "mm_plant: faults",
        WARN if active else OK,
        ", ".join(f.kind for f in active) if active else "none active",
        {
            "scheduled": len(injector.faults),
            "active": len(active),
            "lost_feedback_samples": injector.lost_samples,
            "delayed_feedback_samples": injector.delayed_samples,
            "micro_motor_stuck": plant.locked_motors[0],
            "macro_motor_stuck": plant.locked_motors[1],
        },
    )
