"""The fit: bounded least squares on the weighted output error, and its uncertainty.

    fit_problem(problem, mapper, workers) -> FitResult

scipy.optimize.least_squares (trust-region reflective, ``tr_solver="lsmr"``,
``x_scale="jac"``) on the variables of ``parameters`` (scaled, within their bounds) with a
Jacobian of our own: forward differences (central ones were measured to change neither the
path nor the result), one twin run of every window per fitted parameter, and the four local
variables of all windows in four runs (windows are independent: each window's local variables
touch only its own residuals), assembled sparse. Those runs are the cost of the fit, and they
are independent: ``mapper`` runs them on the sweeps' process pool. It stops when a step lowers
the cost by less than ``FTOL`` of it.

Why scipy's and not a Levenberg-Marquardt of our own (measured against one, since deleted):
with the variables scaled by the Jacobian's columns scipy's trust region follows the narrow
valley of the correlated parameters, and it needs one residual run per iteration where the
LM's line search spent three. Measured (bench/bench_fit_methods.py, -j 2, CPU = this
process's plus the workers' twin runs), our LM / scipy lsmr / scipy exact:

    test case (mismatch.yaml, 2.5 s, 2 kg):  Jacobians 17 / 13 / 14, residual runs 54 / 12 /
        13, CPU 25.1 / 16.2 / 17.8 s, residual variance 1.610 / 0.978 / 0.978
    designed experiment (identification.yaml, 10 s): Jacobians 13 / 12 / 16, residual runs
        32 / 11 / 15, CPU 76.8 / 64.2 / 115.9 s, residual variance 2.193 / 1.392 / 1.392

all values within the issue's tolerances with each; scipy's reaches a lower cost (the LM
stopped where no step of its own lowered the cost). ``x_scale=1.0`` (the scaled variables
as they are) was measured earlier to take 24 Jacobians on 3 s and to stop at 30 evaluations
on 10 s: the Jacobian's scaling is what makes it serve.

Uncertainty, from the Jacobian J at the optimum (weighted residuals r, m rows, n variables):

    s^2 = |r|^2 / (m - n)            residual variance (1 if the model and noise are right)
    C   = s^2 (J^T J)^{-1}           covariance of z (the local variables included, so the
                                     globals' block is their marginal covariance)

each parameter's standard error never below the Newey-West one (``robust_covariance``:
residuals correlated in time), through its scaling; and the correlations of the globals. A
parameter whose standard error exceeds its value, or whose variable has no direction in J
(singular), is reported as not identifiable from the data; a pair correlated above 0.95 is
named.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import least_squares

from mm_control.identification.parameters import FD_STEP
from mm_control.identification.problem import LOCAL_STEP, Mapper, Problem

CORRELATION_WARNING = 0.95
MODEL_WARNING = 3.0  # residual variance above which the fit says the model misses the data
HAC_LAGS = 30  # samples: the residuals' correlation time the robust covariance allows
MAX_NFEV = 40  # residual evaluations of the full fit (scipy's max_nfev)
LOCAL_NFEV = 4  # of the initial states' stage
# stop when the last step lowered the cost by less than this fraction of it (the windows'
# states near a motor's breakaway from friction converge slowly: the cost still drops there
# while the parameters no longer move)
FTOL = 1e-3


@dataclass
class FitResult:
    z: np.ndarray
    values: dict[str, float]
    std: dict[str, float]
    correlation: np.ndarray
    labels: list[str]
    cost: float  # 1/2 |r|^2
    rows: int
    residual_variance: float
    rms_counts: tuple[float, float]  # counts, micro / macro, unweighted
    rms_current: tuple[float, float]  # A
    iterations: int
    evaluations: int
    status: str
    warnings: list[str] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)
    at_bound: list[str] = field(default_factory=list)


class Evaluator:
    """fun and jac for least_squares over the free variables (the others held at ``z_full``),
    sharing the twin runs (the Jacobian's base point is the last residual evaluation) and
    booking where the time goes."""

    def __init__(self, problem: Problem, mapper: Mapper, workers: int) -> None:
        self.p, self.map, self.workers = problem, mapper, workers
        self.last_z: np.ndarray | None = None
        self.last_r: np.ndarray | None = None
        self.nfev = self.njev = 0
        self.time_fun = self.time_jac = 0.0
        self.lo, self.hi = problem.bounds()
        self.z_full = problem.z0()
        self.free_globals = list(range(problem.n_global))
        self.last_jacobian_z: np.ndarray | None = None

    def full(self, x: np.ndarray) -> np.ndarray:
        z = self.z_full.copy()
        g = self.p.n_global
        z[self.free_globals] = x[: len(self.free_globals)]
        z[g:] = x[len(self.free_globals) :]
        return z

    def free(self, z: np.ndarray) -> np.ndarray:
        return np.concatenate([z[self.free_globals], z[self.p.n_global :]])

    def residual(self, z: np.ndarray) -> np.ndarray:
        if self.last_z is not None and np.array_equal(z, self.last_z):
            return self.last_r
        t = time.perf_counter()
        preds = self.p.predictions([z], self.map, self.workers)[0]
        self.last_z, self.last_r = z.copy(), self.p.residuals(preds)
        self.nfev += 1
        self.time_fun += time.perf_counter() - t
        return self.last_r

    def fun(self, x: np.ndarray) -> np.ndarray:
        return self.residual(self.full(x))

    def jacobian(self, z: np.ndarray, globals_: list[int]) -> np.ndarray:
        """d r / d z at z: the columns of ``globals_`` and of all local variables."""
        r0 = self.residual(z)
        t = time.perf_counter()
        p = self.p
        zs, steps = [], []
        for j in globals_:  # forward differences (backward at an upper bound)
            h = FD_STEP if z[j] + FD_STEP <= self.hi[j] else -FD_STEP
            zj = z.copy()
            zj[j] += h
            zs.append(zj)
            steps.append(h)
        for g in range(4):
            zg = z.copy()
            zg[p.n_global + g :: 4] += LOCAL_STEP
            zs.append(zg)
        preds = p.predictions(zs, self.map, self.workers)
        m, k = len(r0), len(globals_)
        dense = np.empty((m, k))
        for c, h in enumerate(steps):
            dense[:, c] = (p.residuals(preds[c]) - r0) / h
        local = np.empty((m, 4))
        for g in range(4):
            local[:, g] = (p.residuals(preds[k + g]) - r0) / LOCAL_STEP
        # sparse: every row has the globals' columns and its own window's four locals
        rows = np.repeat(np.arange(m), k + 4)
        window_cols = k + 4 * p.window_of_row()[:, None] + np.arange(4)[None, :]
        cols = np.hstack([np.broadcast_to(np.arange(k), (m, k)), window_cols]).ravel()
        data = np.hstack([dense, local]).ravel()
        J = sparse.csr_matrix((data, (rows, cols)), shape=(m, k + p.n_local))
        self.last_parts = dense, local
        self.last_jacobian, self.last_jacobian_z = J, z.copy()
        self.njev += 1
        self.time_jac += time.perf_counter() - t
        return J

    def jac(self, x: np.ndarray) -> np.ndarray:
        return self.jacobian(self.full(x), self.free_globals)

    def solve(
        self,
        free_globals: list[int],
        max_nfev: int,
        verbose: int,
        tr_solver: str = "lsmr",
        ftol: float = FTOL,
    ) -> Any:
        """Minimise over ``free_globals`` and the locals, from ``z_full``, with scipy's
        least_squares (trust-region reflective, bounds, variables scaled by the Jacobian's
        columns; ``max_nfev`` residual evaluations, ``ftol`` its relative cost tolerance);
        keeps the optimum in ``z_full``.
        ``tr_solver``: "lsmr" (the sparse Jacobian) or "exact" (dense: small problems)."""
        self.free_globals = free_globals
        if tr_solver not in ("lsmr", "exact"):
            raise ValueError(f"tr_solver {tr_solver!r}: give 'lsmr' or 'exact'")
        jac = self.jac if tr_solver == "lsmr" else (lambda x: self.jac(x).toarray())
        lo, hi = self.free(self.lo), self.free(self.hi)
        x0 = np.clip(self.free(self.z_full), lo + 1e-9, hi - 1e-9)
        sol = least_squares(
            self.fun,
            x0,
            jac=jac,
            bounds=(lo, hi),
            method="trf",
            tr_solver=tr_solver,
            x_scale="jac",
            max_nfev=max_nfev,
            ftol=ftol,
            xtol=1e-8,
            gtol=1e-8,
            verbose=verbose,
        )
        self.z_full = self.full(sol.x)
        if sol.status > 0:  # (0: the evaluation limit)
            sol.message = f"converged: {sol.message}"
        return sol


def fit_problem(
    problem: Problem,
    mapper: Mapper,
    workers: int,
    max_nfev: int = MAX_NFEV,
    verbose: int = 0,
    local_nfev: int = LOCAL_NFEV,
    tr_solver: str = "lsmr",
) -> FitResult:
    """Fit ``problem`` from its initial values (see the module docstring): first the windows'
    initial states alone at the initial parameters (a Jacobian costs four twin runs), then
    everything."""
    ev = Evaluator(problem, mapper, workers)
    t0 = time.perf_counter()
    ev.solve([], local_nfev, verbose, tr_solver)
    t1 = time.perf_counter()
    sol = ev.solve(list(range(problem.n_global)), max_nfev, verbose, tr_solver)
    elapsed = time.perf_counter() - t0
    z = ev.z_full
    # the uncertainty needs the Jacobian at the optimum: the last iteration's if it was
    # taken there, else one more
    if not np.array_equal(ev.last_jacobian_z, z):
        ev.jacobian(z, list(range(problem.n_global)))
    result = uncertainty(problem, z, ev.residual(z), ev.last_jacobian, ev.last_parts)
    result.iterations, result.evaluations = ev.njev, ev.nfev
    result.status = sol.message
    if not sol.message.startswith("converged"):
        result.warnings.insert(
            0,
            f"the fit stopped before it converged ({sol.message}): the values may not be the "
            "optimum (--max-iterations, or a shorter --window)",
        )
    result.timing = {
        "fit_s": elapsed,
        "initial_states_s": t1 - t0,
        "residual_runs_s": ev.time_fun,
        "jacobian_runs_s": ev.time_jac,
        "jacobians": ev.njev,
        "residual_evaluations": ev.nfev,
        "simulated_s_per_evaluation": problem.duration,
        "twin_cpu_s": problem.twin_cpu_s,
    }
    return result


def robust_covariance(
    problem: Problem, r: np.ndarray, dense: np.ndarray, local: np.ndarray
) -> np.ndarray:
    """The globals' covariance robust to serially correlated residuals (Newey-West).

    The global columns are first made orthogonal to each window's four local columns (the
    Schur complement: what is left is what the locals cannot absorb), J~; then

        C = A^-1 S A^-1,   A = J~^T J~,   S = sum_l w_l sum_t (g_t g_{t-l}^T + g_{t-l} g_t^T)/..

    with g_t = J~_t^T r_t summed over the channels of sample t, Bartlett weights
    w_l = 1 - l/(L+1) up to L = ``HAC_LAGS`` samples, within windows. For white residuals it
    is s^2 A^-1; quantised counts of a slow motor are not white (the floor's error changes
    slowly), and then it is the honest one."""
    windows = problem.window_of_row()
    tilde = dense.copy()
    for w in range(len(problem.windows)):
        rows = slice(problem.offsets[w], problem.offsets[w + 1])
        L = local[rows]
        tilde[rows] -= L @ np.linalg.lstsq(L, dense[rows], rcond=None)[0]
    A = tilde.T @ tilde
    samples = problem.sample_of_row()
    n_samples = samples[-1] + 1
    g = np.zeros((n_samples, dense.shape[1]))
    np.add.at(g, samples, tilde * r[:, None])
    sample_window = np.zeros(n_samples, int)
    sample_window[samples] = windows
    S = g.T @ g
    for lag in range(1, HAC_LAGS + 1):
        same = sample_window[lag:] == sample_window[:-lag]
        gamma = (g[lag:][same]).T @ g[:-lag][same]
        S += (1.0 - lag / (HAC_LAGS + 1)) * (gamma + gamma.T)
    A_inv = np.linalg.pinv(A, rcond=1e-12)
    return A_inv @ S @ A_inv


def uncertainty(
    problem: Problem,
    z: np.ndarray,
    r: np.ndarray,
    J: Any,
    parts: tuple[np.ndarray, np.ndarray] | None = None,
) -> FitResult:
    """Values, standard errors, correlations and warnings at ``z`` (module docstring)."""
    m, n = J.shape
    dof = max(m - n, 1)
    s2 = float(r @ r) / dof
    normal = (J.T @ J).toarray() if sparse.issparse(J) else J.T @ J
    # scaled to unit diagonal, so that "singular" means a direction the data cannot see
    d = np.sqrt(np.clip(np.diag(normal), 1e-300, None))
    eigval, eigvec = np.linalg.eigh(normal / np.outer(d, d))
    keep = eigval > eigval.max() * 1e-10
    inv = ((eigvec[:, keep] / eigval[keep]) @ eigvec[:, keep].T) / np.outer(d, d)
    cov = s2 * inv
    g = problem.n_global
    cov_g = cov[:g, :g]
    if parts is not None:  # the larger of the two: never more confident than s^2 (J^T J)^-1
        robust = robust_covariance(problem, r, *parts)
        scale = np.sqrt(np.clip(np.diag(robust), 0, None) / np.clip(np.diag(cov_g), 1e-300, None))
        scale = np.maximum(scale, 1.0)
        cov_g = cov_g * np.outer(scale, scale)
    # a global (almost) only in the directions the data cannot see
    seen = np.sum(eigvec[:g][:, keep] ** 2, axis=1)
    z_std = np.sqrt(np.clip(np.diag(cov_g), 0.0, None))
    d = np.where(z_std > 0, z_std, 1.0)
    corr = cov_g / np.outer(d, d)
    np.fill_diagonal(corr, 1.0)
    labels = [p.label for p in problem.params]
    values = problem.values(z)
    std = {}
    warnings: list[str] = []
    for i, p in enumerate(problem.params):
        v = values[p.label]
        std[p.label] = p.std(v, float(z_std[i])) if seen[i] > 0.5 else float("inf")
        if not std[p.label] < abs(v):
            warnings.append(
                f"{p.label}: not identifiable from this data (standard error "
                f"{std[p.label]:.3g} >= |value| {abs(v):.3g}): hold it (--fix) or record an "
                "experiment that excites it (config/scenarios/identification.yaml)"
            )
    for i in range(g):
        for j in range(i + 1, g):
            if abs(corr[i, j]) > CORRELATION_WARNING:
                warnings.append(
                    f"{labels[i]} and {labels[j]} are correlated {corr[i, j]:+.3f}: the data "
                    "tells mostly a combination of the two"
                )
    lo, hi = problem.bounds()
    at_bound = [
        labels[i] for i in range(g) if min(z[i] - lo[i], hi[i] - z[i]) < 1e-6 * (1 + abs(z[i]))
    ]
    if s2 > MODEL_WARNING:
        warnings.insert(
            0,
            f"residual variance {s2:.3g} (1 = the sensors' noise): the model does not explain "
            "the data (a held parameter is off, or an effect the model lacks); the standard "
            "errors are scaled by it but assume the model is right",
        )
    for label in at_bound:
        warnings.append(f"{label}: at its bound (the fit wanted more): its value is not a fit")
    # unweighted RMS per channel
    resid = r.reshape(-1)  # rows are in window order, channel interleaved by mask
    rms = _channel_rms(problem, resid)
    return FitResult(
        z=z,
        values=values,
        std=std,
        correlation=corr,
        labels=labels,
        cost=0.5 * float(r @ r),
        rows=m,
        residual_variance=s2,
        rms_counts=(rms[0], rms[1]),
        rms_current=(rms[2], rms[3]),
        iterations=0,
        evaluations=0,
        status="",
        warnings=warnings,
        at_bound=at_bound,
    )


def _channel_rms(problem: Problem, r: np.ndarray) -> list[float]:
    """RMS of the unweighted residual per channel (counts, counts, A, A)."""
    sums, counts = np.zeros(4), np.zeros(4)
    offset = 0
    for mask in problem.masks:
        k = int(mask.sum())
        block = np.zeros(mask.shape)
        block[mask] = r[offset : offset + k]
        offset += k
        sums += np.sum((block * problem.sigma) ** 2 * mask, axis=0)
        counts += mask.sum(axis=0)
    return [float(np.sqrt(s / max(c, 1))) for s, c in zip(sums, counts, strict=True)]


__all__ = ["CORRELATION_WARNING", "Evaluator", "FitResult", "fit_problem", "uncertainty"]
