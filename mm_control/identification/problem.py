"""The output-error problem: the variables, the residuals, and the twin runs they need.

Variables z = [globals (the fitted parameters, scaled: ``parameters``), locals (four per
window: its initial micro / macro angle offset from the counts, in counts, and rate offset, in
counts per window)]. Residuals, per window and sample, the prediction of ``simulate`` minus the
measurement, each divided by its noise:

    (counts_twin - counts) / (1/sqrt(12))     the encoder's quantisation, both motors
    (I_twin - I_measured) / sigma_i           sigma_i = sensors.current_noise_std

so that at the truth the weighted residuals are about unit white noise and the sum of their
squares is a log-likelihood. A window's first ``CURRENT_SETTLE`` samples have no current
residual (the twin's currents start at zero there).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mm_control.bags.measured import MeasuredRun
from mm_control.identification.parameters import PAYLOAD, FitParameter, plant_with
from mm_control.identification.simulate import Task, run_task
from mm_control.identification.windows import Window
from mm_msgs_py.units import TWO_PI
from mm_sim.model.params import PlantParams

COUNT_NOISE = 1.0 / math.sqrt(12.0)  # counts: the quantisation error's standard deviation
MIN_CURRENT_NOISE = 1e-3  # A: a noise-free current channel is weighted as this
LOCAL_STEP = 0.05  # finite-difference step of a local variable (counts)
LOCAL_BOUND = 20.0  # counts: how far a window's start may move from its count-based estimate
FAILED = 1e3  # the weighted residual of a sample the twin could not simulate
# a window's first samples carry no current residual: the twin starts a window at zero current
# (the plant's initial conditions), and the macro's 316 us time constant leaves 4 % of the
# current's step after one period, 0.2 % after two, 1e-4 after three
CURRENT_SETTLE = 3

Mapper = Callable[[Callable[[Any], Any], list[Any]], list[Any]]


def inline_map(fn: Callable[[Any], Any], tasks: list[Any]) -> list[Any]:
    return [fn(t) for t in tasks]


@dataclass
class Problem:
    runs: list[MeasuredRun]
    windows: list[Window]
    params: list[FitParameter]
    base: PlantParams  # the held parameters (and the initial values of the fitted ones)
    payload_initial: list[float]  # per group (the value of a group whose payload is held)
    fit_rows: int | None = None  # residuals from each window's first rows only (None: all)

    def __post_init__(self) -> None:
        cpt = self.base.transmission.counts_per_turn
        self.count = TWO_PI / cpt  # rad per count
        sigma_i = max(self.base.sensors.current_noise_std, MIN_CURRENT_NOISE)
        self.sigma = np.array([COUNT_NOISE, COUNT_NOISE, sigma_i, sigma_i])
        self.commands, self.measured, self.masks = [], [], []
        for w in self.windows:
            run = self.runs[w.run]
            rows = slice(w.k0, w.k0 + w.n)
            self.commands.append(np.ascontiguousarray(run.command[rows]))
            self.measured.append(np.column_stack([run.counts[rows], run.current[rows]]))
            mask = np.ones((w.n, 4), bool)
            mask[:CURRENT_SETTLE, 2:] = False
            if self.fit_rows is not None:
                mask[self.fit_rows :] = False
            self.masks.append(mask)
        self.window_rows = [int(m.sum()) for m in self.masks]
        self.offsets = np.concatenate(([0], np.cumsum(self.window_rows)))
        self.n_global = len(self.params)
        self.n_local = 4 * len(self.windows)
        self.duration = sum(w.n for w in self.windows) * self.base.control_period
        self.twin_cpu_s = 0.0  # CPU seconds of all twin runs so far (in the workers)

    # --- variables --------------------------------------------------------------------
    @property
    def size(self) -> int:
        return self.n_global + self.n_local

    def z0(self) -> np.ndarray:
        return np.concatenate([[p.z(p.initial) for p in self.params], np.zeros(self.n_local)])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo = [p.z_bounds[0] for p in self.params] + [-LOCAL_BOUND] * self.n_local
        hi = [p.z_bounds[1] for p in self.params] + [LOCAL_BOUND] * self.n_local
        return np.array(lo), np.array(hi)

    def values(self, z: Sequence[float]) -> dict[str, float]:
        """{label: value} of the fitted parameters at z."""
        return {p.label: p.value(float(z[i])) for i, p in enumerate(self.params)}

    def plant_and_payloads(self, z: Sequence[float]) -> tuple[PlantParams, tuple[float, ...]]:
        physics, payloads = {}, list(self.payload_initial)
        for i, p in enumerate(self.params):
            if p.name == PAYLOAD:
                payloads[p.group] = p.value(float(z[i]))
            else:
                physics[p.name] = p.value(float(z[i]))
        return plant_with(self.base, physics), tuple(payloads)

    def initial_states(self, z: Sequence[float]) -> np.ndarray:
        """(windows, 4) motor-side initial states at z."""
        u = np.asarray(z[self.n_global :], float).reshape(-1, 4)
        x0 = np.array([w.x0 for w in self.windows])
        span = np.array([w.n * self.base.control_period for w in self.windows])
        x0[:, 0] += u[:, 0] * self.count
        x0[:, 2] += u[:, 2] * self.count
        x0[:, 1] += u[:, 1] * self.count / span
        x0[:, 3] += u[:, 3] * self.count / span
        return x0

    # --- the twin runs ------------------------------------------------------------------
    def tasks(self, z: Sequence[float], chunks: int, tag: Any = None) -> list[Task]:
        """The windows at z as ``chunks`` tasks of about equal length."""
        params, payloads = self.plant_and_payloads(z)
        x0 = self.initial_states(z)
        order = sorted(range(len(self.windows)), key=lambda i: -self.windows[i].n)
        bins: list[list[int]] = [[] for _ in range(max(1, min(chunks, len(order))))]
        load = [0] * len(bins)
        for i in order:  # longest first into the emptiest bin
            b = load.index(min(load))
            bins[b].append(i)
            load[b] += self.windows[i].n
        return [
            Task(
                params,
                payloads,
                tuple(
                    (i, self.windows[i].group, tuple(x0[i]), self.commands[i]) for i in sorted(b)
                ),
                tag,
            )
            for b in bins
        ]

    def predictions(self, zs: list[np.ndarray], mapper: Mapper, workers: int) -> list[list]:
        """The twin's predictions of every window at each of ``zs``."""
        chunks = workers if len(zs) < 2 * workers else 1
        tasks = [t for j, z in enumerate(zs) for t in self.tasks(z, chunks, j)]
        results = mapper(run_task, tasks)
        out: list[list] = [[None] * len(self.windows) for _ in zs]
        for task, result in zip(tasks, results, strict=True):
            self.twin_cpu_s += result.cpu_s
            for index, pred in result.predictions:
                out[task.tag][index] = pred
        return out

    def residuals(self, preds: list[np.ndarray]) -> np.ndarray:
        """The weighted residual vector of one set of window predictions."""
        parts = []
        for pred, meas, mask in zip(preds, self.measured, self.masks, strict=True):
            r = (pred - meas) / self.sigma
            r = np.where(np.isfinite(r), r, FAILED)
            parts.append(r[mask])
        return np.concatenate(parts)

    def window_of_row(self) -> np.ndarray:
        return np.repeat(np.arange(len(self.windows)), self.window_rows)

    def sample_of_row(self) -> np.ndarray:
        """The sample (numbered over all windows) each residual row belongs to."""
        parts, first = [], 0
        for mask in self.masks:
            parts.append(first + np.nonzero(mask)[0])
            first += len(mask)
        return np.concatenate(parts)


__all__ = ["COUNT_NOISE", "LOCAL_STEP", "Mapper", "Problem", "inline_map"]
