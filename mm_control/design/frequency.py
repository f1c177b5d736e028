"""Frequency responses and stability margins of linear loops (continuous or sampled).

``evaluate`` computes C (p I - A)^-1 B + D at many complex points in one batched solve.
``margins_of`` reads a SISO loop's margins off its frequency response on a fine logarithmic
grid (1e-3 .. 1e5 rad/s, or up to the Nyquist frequency pi/T of a sampled loop), with the
crossings interpolated in log w. The loop is L in negative feedback (closed loop L/(1 + L)):

    gain margin      the factor k > 1 (in dB) at which k L(j w) passes through -1
    lower margin     the factor k < 1 at which it does (open-loop unstable loops need a
                     minimum gain: the Nyquist curve must encircle -1)
    phase margin     the least rotation of L(j w_c) onto -1 at a gain crossover |L| = 1
    delay margin     the least pure delay tau, a lag w_c tau, that takes L(j w_c) onto -1
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control as ct
import numpy as np


@dataclass(frozen=True)
class Margins:
    """Of a SISO loop L (negative feedback, stable closed loop): the gain margin [dB] (the
    gain increase that puts L(jw) on -1; inf: none), the lower gain margin [dB] (the decrease
    that does, for a loop that is open-loop unstable; -inf: none), the phase margin [deg]
    (the least rotation, either way, of L at a gain crossover onto -1) and that crossover
    [rad/s], the phase crossover [rad/s], the least distance of L to -1 and the delay margin
    [s] (the least extra delay, a pure lag, that reaches -1)."""

    gain_margin_db: float
    lower_gain_margin_db: float
    phase_margin_deg: float
    gain_crossover: float
    phase_crossover: float
    stability_margin: float
    delay_margin: float


def frequency_grid(dt: float | None = None) -> np.ndarray:
    """1e-3 .. 1e5 rad/s (continuous) or .. the Nyquist frequency pi/T (sampled)."""
    top = 1e5 if not dt else math.pi / dt * (1 - 1e-9)
    return np.logspace(-3, math.log10(top), 20000)


def evaluate(sys: ct.LTI, points: np.ndarray) -> np.ndarray:
    """C (p I - A)^-1 B + D at each complex point p, shape (len(points), outputs, inputs):
    through the eigendecomposition A = V diag(lambda) V^-1 when it is well conditioned, else
    one batched solve (python-control's per-point evaluation is slow without slycot)."""
    ss = sys if isinstance(sys, ct.StateSpace) else ct.ss(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    pts = np.asarray(points, dtype=complex).reshape(-1)
    if A.shape[0] == 0:
        return np.broadcast_to(D, (len(pts), *D.shape)).astype(complex)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        CV, WB = C @ V, np.linalg.solve(V, B)
        inv = 1.0 / (pts[:, None] - lam[None, :])  # (N, n)
        return np.einsum("ok,nk,ki->noi", CV, inv, WB) + D
    M = pts[:, None, None] * np.eye(A.shape[0]) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(pts), *B.shape)))
    return C @ X + D


def loop_response(loop: ct.LTI, omega: np.ndarray) -> np.ndarray:
    """L(j w) of a SISO loop (z = e^{j w T} when the loop is sampled)."""
    dt = loop.dt if ct.isdtime(loop, strict=True) else None
    s = np.exp(1j * omega * dt) if dt else 1j * omega
    return evaluate(loop, s)[:, 0, 0]


def margins_of(loop: ct.LTI, omega: np.ndarray | None = None) -> Margins:
    """The margins read off the frequency response on a fine grid (crossings interpolated in
    log w): robust where a polynomial solution meets round-off at huge frequencies."""
    dt = loop.dt if ct.isdtime(loop, strict=True) else None
    w = frequency_grid(dt) if omega is None else omega
    L = loop_response(loop, w)
    with np.errstate(divide="ignore"):  # L = 0 (no lever, 0 or 180 deg): log 0 = -inf, no crossing
        lw, lmag, ph = np.log(w), np.log(np.abs(L)), np.unwrap(np.angle(L))

    def crossings(f: np.ndarray) -> list[tuple[int, float]]:
        idx = np.nonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)[0]
        return [(int(i), float(f[i] / (f[i] - f[i + 1]))) for i in idx]

    def at(arr: np.ndarray, i: int, frac: float) -> float:
        return float(arr[i] + frac * (arr[i + 1] - arr[i]))

    pms, delays, gcs = [], [], []
    for i, frac in crossings(lmag):
        wc = math.exp(at(lw, i, frac))
        lag = (math.degrees(at(ph, i, frac)) + 180.0) % 360.0  # extra lag that reaches -1
        pms.append(min(lag, 360.0 - lag))  # the least rotation, either way
        gcs.append(wc)
        delays.append(math.radians(lag) / wc)
    factors, pcs = [], []
    for i, frac in crossings(np.sin(ph)):  # the phase is a multiple of 180 deg ...
        if math.cos(at(ph, i, frac)) < 0:  # ... and L is on the negative real axis
            factors.append(-at(lmag, i, frac) / math.log(10) * 20.0)
            pcs.append(math.exp(at(lw, i, frac)))
    ups = [f for f in factors if f > 0]
    downs = [f for f in factors if f < 0]
    k = int(np.argmin(np.abs(pms))) if pms else -1
    j = int(np.argmin(np.abs(factors))) if factors else -1
    return Margins(
        min(ups) if ups else math.inf,
        max(downs) if downs else -math.inf,
        pms[k] if pms else math.inf,
        gcs[k] if pms else math.nan,
        pcs[j] if factors else math.nan,
        float(np.min(np.abs(1.0 + L))),
        min(delays) if delays else math.inf,
    )
