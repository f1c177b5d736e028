"""What the plant reports on ``plant/diagnostics``, as plain data (ROS-free).

``plant_statuses(plant)`` gives one ``StatusReport`` per concern: each amplifier (trip, current
limit in force, surge budget, limited periods, clamped and invalid commands, longest run above the
continuous current), each motor's ratings (peak / RMS torque, time over the rated speed and
continuous torque) and the hard stops. The node adds its timing status and turns them into
diagnostic_msgs; the synthetic bag writer uses the same reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from mm_sim.plant import JointPlant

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
