"""The run's signals on the sample grid (``signals`` -> ``Signals``: everything the metrics
and plots use) and the thresholds of the analysis (``AnalysisConfig``).

The sample grid is the ground truth's stamps. Unstamped topics (Float64) are put on it by log
time: each sample gets the last message logged at or before its stamp (exact in lockstep, where
the recorder logs at the sample's sim time; about one period late in real time). The reference
phi_d is the tracking state's ``reference`` (the plan sampled at the sample, by the controller)
at each sample it answered; at a sample it did not (lost, delayed or implausible feedback) and
without tracking states, the recorded plans sampled at the sample times. Payload changes are
the samples at which the ground truth's mass differs from the previous sample's (a change takes
effect from the period that ends there, so it is detected within one period of the request).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from mm_control.bags.run_data import PlanRecord, RunData, Series
from mm_msgs_py import topics
from mm_sim.model.params import PlantParams
from mm_sim.model.plant_parameters import params_from_physics_text


@dataclass(frozen=True)
class AnalysisConfig:
    """Thresholds of the analysis; ``plant`` gives the limits (table 5-3) and constants."""

    # the arm that ran: None = the physics its plant reported on plant/diagnostics (the
    # "mm_plant: physics" status; see ``for_run``), else the report's
    plant: PlantParams | None = None
    # what the controllers believe: the balance point of the estimate is m_hat g l / (k r)
    # of this model (the report's, the controllers' default)
    model: PlantParams = field(default_factory=PlantParams)
    tracking_spec_deg: float = 0.5  # the report's requirement on |phi - phi_d|
    settling_threshold: float = 0.02  # step_info band, fraction of the final approach
    settle_band_deg: float = 0.05  # |phi - target| band after the planned end of a move
    mass_bands: tuple[float, float] = (0.05, 0.01)  # relative bands for the estimate
    nut_band: float = 1e-3  # m, nut to the true mass's balance point
    peak_torque_factor: float = 4.0  # report: peak torque limited to 4..5 x continuous

    def for_run(self, run: RunData) -> AnalysisConfig:
        """This configuration with ``plant`` resolved for ``run``: the physics its plant
        reported, else the report's (a bag recorded before plants reported them)."""
        if self.plant is not None:
            return self
        return replace(self, plant=reported_physics(run) or PlantParams())


def reported_physics(run: RunData) -> PlantParams | None:
    """The plant's physical parameters as it reported them in the run, if it did."""
    text = run.diagnostics.last.get(topics.PHYSICS_STATUS)
    return params_from_physics_text(text) if text else None


@dataclass
class Signals:
    """Everything the metrics and plots use, one row per ground-truth sample (SI units)."""

    t: np.ndarray
    phi: np.ndarray
    phi_d: np.ndarray
    a: np.ndarray
    m_true: np.ndarray
    m_hat: np.ndarray
    a_balance_estimate: np.ndarray
    a_balance_true: np.ndarray
    v_command: np.ndarray  # (N, 2) the controllers' answer to sample k [V]
    v_plant_command: np.ndarray  # (N, 2) the command the plant applied over the period ending at k
    v_applied: np.ndarray  # (N, 2) applied over the period ending at k
    current: np.ndarray  # (N, 2) true [A]
    current_limit: np.ndarray  # (N, 2) in force [A]
    speed: np.ndarray  # (N, 2) beta', theta' [rad/s]
    torque: np.ndarray  # (N, 2) k_i I_m, k_I I_M [N m]
    nut_speed: np.ndarray  # a' [m/s]
    period: float

    @property
    def error(self) -> np.ndarray:
        return self.phi - self.phi_d


def _on_grid(grid_ns: np.ndarray, series: Series, column: str) -> np.ndarray:
    """The column's last value at or before each grid stamp (NaN before its first message)."""
    if column not in series or len(series) == 0:
        return np.full(len(grid_ns), np.nan)
    order = np.argsort(series.ns, kind="stable")
    ns, values = series.ns[order], series[column][order]
    idx = np.searchsorted(ns, grid_ns, side="right") - 1
    out = values[np.clip(idx, 0, None)].astype(float)
    out[idx < 0] = np.nan
    return out


def _at_stamps(grid_ns: np.ndarray, series: Series, column: str) -> np.ndarray:
    """The column at each grid stamp that has a message with exactly that stamp, else NaN."""
    out = np.full(len(grid_ns), np.nan)
    if column not in series or len(series) == 0:
        return out
    order = np.argsort(series.ns, kind="stable")
    ns, values = series.ns[order], series[column][order]
    idx = np.clip(np.searchsorted(ns, grid_ns, side="left"), 0, len(ns) - 1)
    hit = ns[idx] == grid_ns
    out[hit] = values[idx[hit]]
    return out


def _reference(grid_ns: np.ndarray, t: np.ndarray, run: RunData, phi: np.ndarray) -> np.ndarray:
    """phi_d on the grid: the tracking controller's own reference at every sample it answered;
    at a sample it never saw (lost or delayed feedback) or did not show its law (implausible
    feedback), the plan in force then, or, with its supervisor tripped, the reference it
    held. Without tracking states, the recorded plans."""
    hold = phi[0] if len(phi) else math.nan  # before any plan the controller holds phi(0)
    ref = _at_stamps(grid_ns, run.tracking_state, "reference")
    missing = ~np.isfinite(ref)
    if missing.all():
        return _reference_from_plans(t, run.plans, hold)
    if missing.any():  # (the plans are sampled only where needed: a Python loop per sample)
        mode = _on_grid(grid_ns, run.tracking_state, "safety_mode")
        tripped = missing & np.isfinite(mode) & (mode != 0)
        ref[tripped] = _on_grid(grid_ns, run.tracking_state, "reference")[tripped]
        planned = missing & ~tripped
        ref[planned] = _reference_from_plans(t[planned], run.plans, hold)
    return ref


def _first_available(*arrays: np.ndarray) -> np.ndarray:
    for a in arrays:
        if np.any(np.isfinite(a)):
            return a
    return arrays[-1]


def _reference_from_plans(t: np.ndarray, plans: list[PlanRecord], hold: float) -> np.ndarray:
    """The recorded plans sampled at ``t`` (``hold`` before the first)."""
    ref = np.full(len(t), hold)
    for i, p in enumerate(plans):
        t_to = plans[i + 1].t if i + 1 < len(plans) else math.inf
        mask = (t >= p.t - 1e-12) & (t < t_to - 1e-12)
        plan = p.plan()
        ref[mask] = [plan.sample(x).pos for x in t[mask]]
    return ref


def signals(run: RunData, config: AnalysisConfig | None = None) -> Signals:
    """The run's signals on the ground-truth grid (see the module docstring for the sources)."""
    cfg = (config or AnalysisConfig()).for_run(run)
    p = cfg.plant
    assert p is not None  # (resolved by for_run)
    tr = run.truth
    grid = tr.ns
    t = tr.t
    n = len(t)
    phi = tr["link_angle"]
    ref = _reference(grid, t, run, phi)
    m_hat = _first_available(
        _on_grid(grid, run.mass_estimate, "data"),
        _on_grid(grid, run.tracking_state, "mass_estimate"),
    )

    def pair(name: str) -> np.ndarray:
        return np.column_stack([tr[f"micro_{name}"], tr[f"macro_{name}"]])

    plant_cmd = pair("voltage_command")
    shifted = np.full((n, 2), np.nan)  # truth[k+1] carries the answer to sample k
    shifted[:-1] = plant_cmd[1:]
    v_cmd = np.column_stack(
        [
            _first_available(
                _on_grid(grid, cmd, "data"), _on_grid(grid, state, "voltage"), shifted[:, i]
            )
            for i, (cmd, state) in enumerate(
                ((run.micro_command, run.tracking_state), (run.macro_command, run.balancing_state))
            )
        ]
    )
    current = pair("current")
    gain_true, gain_model = p.link.balance_point(1.0), cfg.model.link.balance_point(1.0)
    return Signals(
        t=t,
        phi=phi,
        phi_d=ref,
        a=tr["nut_position"],
        m_true=tr["payload_mass"],
        m_hat=m_hat,
        a_balance_estimate=m_hat * gain_model,
        a_balance_true=tr["payload_mass"] * gain_true,
        v_command=v_cmd,
        v_plant_command=plant_cmd,
        v_applied=pair("voltage_applied"),
        current=current,
        current_limit=pair("current_limit"),
        speed=pair("rate"),
        torque=current * np.array([p.micro.torque_constant, p.macro.torque_constant]),
        nut_speed=tr["nut_rate"],
        period=float(np.median(np.diff(t))) if n > 1 else p.control_period,
    )
