"""Fast, accurate stepping of the joint over one control period with voltages held constant.

Split each step's dynamics x' = f(x, u) into an exactly integrated linear part and a small
residual, around the step's start point (phi_n = beta_n / k_g):

    x' = A(sigma_n, contacts) x + B [V_m, V_M, c_W, c_O] + r(x),   sigma_n = sin(phi_n)

A holds the motor electrics (the stiff part: L/R = 65 us and 316 us), damping, the screw spring,
the spring's pull on the link linearized in the nut position (k r n theta sigma_n / (k_g J)),
and the linear spring-damper of any hard stop in contact. c_W, c_O are the frozen gravity and
spring-offset accelerations. The residual r collects what changes with phi inside the step:

    r_W = -(k a r - m g l)(sin phi - sin phi_n) / (k_g J)
    r_O = (n/k_G) k r (cos phi - cos phi_n) / J_M

so r(x_n) = 0 and r stays of order phi' T. The step is the second-order exponential
time-differencing scheme ETD2RK (Cox & Matthews 2002):

    x_p     = e^{AT} x_n + T phi_1(AT) B u_n
    x_{n+1} = x_p + T phi_2(AT) [r_W(x_p), r_O(x_p)]

The linear part is exact for any stiffness, so one step per control period is enough. A is
block-upper-triangular in (micro, macro) with the only coupling sigma_n in one entry, so every
matrix function of it is affine in sigma_n: each is precomputed once at sigma = 0 and 1 (per
payload mass, step size and contact mode). Block-triangular, A also leaves most entries of
those matrices zero; the step is written out in scalar arithmetic on the rest (about 60
products, see ``_scalar_rows``), which in Python is several times cheaper than numpy mat-vecs
on vectors this small. When a step starts or ends a contact, it is redone in ``SUBSTEPS``
substeps so the contact begins within T / SUBSTEPS of the true instant.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import expm

from mm_sim.model.dynamics import (
    BETA,
    BETA_RATE,
    MACRO_CURRENT,
    MICRO_CURRENT,
    THETA,
    THETA_RATE,
    JointModel,
    state_size,
)
from mm_sim.model.params import PlantParams

SUBSTEPS = 16
N_INPUTS = 4  # V_m, V_M, c_W (micro acceleration), c_O (macro acceleration)


class _StepMatrices:
    """e^{AT}, T phi_1(AT) B and T phi_2(AT) B for one (mass, T, contact mode), sigma-affine.

    ``pred``, ``corr`` and ``sens`` are the dense matrices (the specification); ``micro`` and
    ``macro`` the same numbers regrouped for the scalar step, which skips the structural zeros:
    A is block-triangular, so the macro rows do not depend on sigma nor on the micro motor,
    and the micro rows see the macro motor only through the sigma term.
    """

    __slots__ = ("corr", "macro", "micro", "n", "pred", "sens")

    def __init__(self, A0: np.ndarray, A1: np.ndarray, Bm: np.ndarray, h: float) -> None:
        n = A0.shape[0]
        blocks = []
        for A in (A0, A0 + A1):
            Z = np.zeros((n + 2 * N_INPUTS, n + 2 * N_INPUTS))
            Z[:n, :n] = A * h
            Z[:n, n : n + N_INPUTS] = Bm * h
            Z[n : n + N_INPUTS, n + N_INPUTS :] = np.eye(N_INPUTS)
            blocks.append(expm(Z)[:n])
        F0, F1 = blocks[0], blocks[1] - blocks[0]
        self.n = n
        # predictor: rows 0..n-1 are sigma^0 terms, rows n..2n-1 the sigma^1 terms
        self.pred = np.vstack([F0[:, : n + N_INPUTS], F1[:, : n + N_INPUTS]])
        phi2 = n + N_INPUTS
        # corrector columns T phi_2(AT) e_W and e_O, as (w0, w1, o0, o1) lists over the rows
        self.corr = tuple(F[:, phi2 + j].tolist() for j in (2, 3) for F in (F0, F1))
        # d x_{n+1} / d V for the current limiter: (micro column, macro column), sigma-affine;
        # Python floats, as everything the scalar step sees (a numpy scalar would spread
        # through the state and make every later step slower)
        self.sens = (
            [(float(F0[i, n]), float(F1[i, n])) for i in range(n)],
            [(float(F0[i, n + 1]), float(F1[i, n + 1])) for i in range(n)],
        )
        self.micro, self.macro = _scalar_rows(F0, F1, n)


def _scalar_rows(F0: np.ndarray, F1: np.ndarray, n: int) -> tuple[tuple, tuple]:
    """The step's coefficients per motor row, for ``ExponentialIntegrator._etd2``.

    Each motor's inputs are u = (angle, rate, current, V, c), c = c_W for the micro motor and
    c_O for the macro one. Per micro row (beta, beta', I_m): 5 sigma^0 coefficients on u_micro,
    5 sigma^1 coefficients on u_macro, then the corrector's phi_2 entries on r_W (sigma^0) and
    on r_O (sigma^1). Per macro row (theta, theta', I_M): 5 coefficients on u_macro and the
    phi_2 entry on r_O. The quasi-static model has no current state: its current columns and
    rows are zeros. Raises if an entry left out is not zero (A lost its block structure).
    """
    r_w, r_o = n + N_INPUTS + 2, n + N_INPUTS + 3
    if n == 6:
        micro_x, macro_x = (BETA, BETA_RATE, MICRO_CURRENT), (THETA, THETA_RATE, MACRO_CURRENT)
    else:
        micro_x, macro_x = (BETA, BETA_RATE, None), (THETA, THETA_RATE, None)
    u_micro, u_macro = (*micro_x, n, n + 2), (*macro_x, n + 1, n + 3)
    rest = [F0[:, : r_o + 1].copy(), F1[:, : r_o + 1].copy()]  # what the rows do not take
    rest[0][:, n + N_INPUTS : r_w] = rest[1][:, n + N_INPUTS : r_w] = 0.0  # phi_2 of V: unused

    def take(F: int, row: int | None, columns: tuple) -> list[float]:
        out = []
        for c in columns:
            if row is None or c is None:
                out.append(0.0)
            else:
                out.append(float(rest[F][row, c]))
                rest[F][row, c] = 0.0
        return out

    micro = tuple(
        (*take(0, r, u_micro), *take(1, r, u_macro), *take(0, r, (r_w,)), *take(1, r, (r_o,)))
        for r in micro_x
    )
    macro = tuple((*take(0, r, u_macro), *take(0, r, (r_o,))) for r in macro_x)
    left = max(np.abs(rest[0]).max(), np.abs(rest[1]).max())
    if left > 1e-14 * max(np.abs(F0).max(), 1.0):
        raise RuntimeError(f"step matrices not block-triangular: {left:g} left out")
    return micro, macro


class ExponentialIntegrator:
    """Advances the state of ``dynamics.derivatives`` by one period T with constant voltages."""

    def __init__(self, params: PlantParams, payload_mass: float) -> None:
        self.params = params
        self.n = state_size(params)
        tr, lk = params.transmission, params.link
        self._kg = tr.micro_gear_ratio
        self._kG = tr.macro_gear_ratio
        self._lead = tr.screw_lead
        self._krn = lk.spring_stiffness * lk.spring_radius * self._lead / self._kG
        self._inductive = params.inductive
        st = params.stops
        self._travel = (st.link_min, st.link_max, st.nut_min, st.nut_max)
        self._cache: dict[tuple[float, int, int], _StepMatrices] = {}
        self._last_end: list[float] | None = None
        self.last_modes: tuple[int, int] = (0, 0)  # contact modes of the last step's end
        self.set_payload_mass(payload_mass)

    # --- model ----------------------------------------------------------------------
    def set_payload_mass(self, payload_mass: float) -> None:
        """Rebuild for a new payload (the state is kept: a pick does not jump the motors)."""
        lk = self.params.link
        self.model = JointModel.from_params(self.params, payload_mass)
        self.payload_mass = payload_mass
        self._J = self.model.micro_inertia
        kg, JM, st = self._kg, self.params.macro.rotor_inertia, self.params.stops
        # accelerations [rad/s^2] the step needs, precomputed for the hot path
        self._gravity_accel = payload_mass * lk.gravity * lk.link_length / (kg * self._J)
        self._spring_on_link_accel = self._krn / (kg * self._J)  # per rad of theta
        self._spring_accel = self._krn / JM  # spring's pull on the nut at cos(phi) = 1
        self._link_stop_accel = {
            m: st.link_stiffness * stop / (kg * self._J)
            for m, stop in ((-1, st.link_min), (1, st.link_max))
        }
        self._nut_stop_accel = {
            m: st.nut_stiffness * stop * self._lead / (self._kG * JM)
            for m, stop in ((-1, st.nut_min), (1, st.nut_max))
        }
        # (k_g, c_W / sigma, d r_W / d theta, c_O / cos phi): one attribute load in ``_etd2``
        self._constants = (
            kg,
            self._gravity_accel,
            self._spring_on_link_accel,
            self._spring_accel,
        )
        self._cache.clear()
        self._last_key: tuple[float, tuple[int, int]] | None = None
        self._last_mats: _StepMatrices | None = None

    def _linear_model(self, link_contact: bool, nut_contact: bool):
        """(A at sigma = 0, d A / d sigma, B) for the given contact mode."""
        p, n = self.params, self.n
        mi, ma = p.micro, p.macro
        kg, kG, lead, J, JM = self._kg, self._kG, self._lead, self._J, ma.rotor_inertia
        A0 = np.zeros((n, n))
        A1 = np.zeros((n, n))
        Bm = np.zeros((n, N_INPUTS))
        A0[BETA, BETA_RATE] = 1.0
        A0[THETA, THETA_RATE] = 1.0
        A0[BETA_RATE, BETA_RATE] = -mi.viscous_damping / J
        A0[THETA_RATE, THETA_RATE] = -ma.viscous_damping / JM
        A0[THETA_RATE, THETA] = -p.link.spring_stiffness * (lead / kG) ** 2 / JM
        A1[BETA_RATE, THETA] = -self._krn / (kg * J)
        if p.inductive:
            A0[BETA_RATE, MICRO_CURRENT] = mi.torque_constant / J
            A0[THETA_RATE, MACRO_CURRENT] = ma.torque_constant / JM
            A0[MICRO_CURRENT, MICRO_CURRENT] = -mi.resistance / mi.inductance
            A0[MICRO_CURRENT, BETA_RATE] = -mi.back_emf_constant / mi.inductance
            A0[MACRO_CURRENT, MACRO_CURRENT] = -ma.resistance / ma.inductance
            A0[MACRO_CURRENT, THETA_RATE] = -ma.back_emf_constant / ma.inductance
            Bm[MICRO_CURRENT, 0] = 1.0 / mi.inductance
            Bm[MACRO_CURRENT, 1] = 1.0 / ma.inductance
        else:  # I = (V - k_b w) / R folded into the mechanics
            A0[BETA_RATE, BETA_RATE] -= (
                mi.torque_constant * mi.back_emf_constant / (mi.resistance * J)
            )
            A0[THETA_RATE, THETA_RATE] -= (
                ma.torque_constant * ma.back_emf_constant / (ma.resistance * JM)
            )
            Bm[BETA_RATE, 0] = mi.torque_constant / (mi.resistance * J)
            Bm[THETA_RATE, 1] = ma.torque_constant / (ma.resistance * JM)
        st, model = p.stops, self.model
        if link_contact:
            A0[BETA_RATE, BETA] -= st.link_stiffness / (kg * kg * J)
            A0[BETA_RATE, BETA_RATE] -= model.link_contact_damping / (kg * kg * J)
        if nut_contact:
            A0[THETA_RATE, THETA] -= st.nut_stiffness * (lead / kG) ** 2 / JM
            A0[THETA_RATE, THETA_RATE] -= model.nut_contact_damping * (lead / kG) ** 2 / JM
        Bm[BETA_RATE, 2] = 1.0
        Bm[THETA_RATE, 3] = 1.0
        return A0, A1, Bm

    def _matrices(self, h: float, link_mode: int, nut_mode: int) -> _StepMatrices:
        key = (h, link_mode != 0, nut_mode != 0)
        mats = self._cache.get(key)
        if mats is None:
            mats = _StepMatrices(*self._linear_model(key[1], key[2]), h)
            self._cache[key] = mats
        self._last_key, self._last_mats = (h, (link_mode, nut_mode)), mats
        return mats

    # --- contact modes -------------------------------------------------------------------------
    def contact_modes(self, x: list[float]) -> tuple[int, int]:
        """(link, nut) contact mode: -1 past the lower stop, +1 past the upper one, 0 free."""
        st = self.params.stops
        phi = x[BETA] / self._kg
        a = self._lead * x[THETA] / self._kG
        link = -1 if phi < st.link_min else (1 if phi > st.link_max else 0)
        nut = -1 if a < st.nut_min else (1 if a > st.nut_max else 0)
        return link, nut

    # --- stepping ----------------------------------------------------------------------
    def step(self, x: list[float], v_micro: float, v_macro: float, h: float) -> list[float]:
        """The state after h seconds of constant applied voltages (a new list)."""
        # the modes of the state this step starts from are usually those of the last step's end
        modes = self.last_modes if x is self._last_end else self.contact_modes(x)
        x_new = self._etd2(x, v_micro, v_macro, h, modes)
        link_min, link_max, nut_min, nut_max = self._travel  # contact_modes, the usual case:
        if link_min <= x_new[BETA] / self._kg <= link_max and (
            nut_min <= self._lead * x_new[THETA] / self._kG <= nut_max
        ):
            end_modes = (0, 0)
        else:
            end_modes = self.contact_modes(x_new)
        if end_modes != modes:
            hs = h / SUBSTEPS
            x_new = x
            for _ in range(SUBSTEPS):
                x_new = self._etd2(x_new, v_micro, v_macro, hs, self.contact_modes(x_new))
            end_modes = self.contact_modes(x_new)
        self._last_end, self.last_modes = x_new, end_modes
        return x_new

    def _etd2(
        self, x: list[float], v_m: float, v_M: float, h: float, modes: tuple[int, int]
    ) -> list[float]:
        """One ETD2RK step in scalar arithmetic on the rows of ``_scalar_rows`` (the same sums
        as the dense pred / corr mat-vecs without their structural zeros: a numpy mat-vec on
        vectors this small costs more in call overhead than these few dozen products)."""
        mats = self._last_mats if (h, modes) == self._last_key else self._matrices(h, *modes)
        if self._inductive:
            b, bd, t, td, im, iM = x
        else:
            b, bd, t, td = x
            im = iM = 0.0
        kg, gravity, spring_on_link, spring = self._constants
        s_phi = b / kg
        s, c = math.sin(s_phi), math.cos(s_phi)
        c_w = s * gravity
        c_o = c * spring
        if modes[0]:
            c_w += self._link_stop_accel[modes[0]]
        if modes[1]:
            c_o += self._nut_stop_accel[modes[1]]
        # predictor x_p = e^{AT} x_n + T phi_1(AT) B u_n, row by row (layout: _scalar_rows)
        (b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, bw, bo), rbd, rim = mats.micro
        (t0, t1, t2, t3, t4, to), (d0, d1, d2, d3, d4, do), riM = mats.macro
        xb = b0 * b + b1 * bd + b2 * im + b3 * v_m + b4 * c_w
        xb += s * (b5 * t + b6 * td + b7 * iM + b8 * v_M + b9 * c_o)
        xt = t0 * t + t1 * td + t2 * iM + t3 * v_M + t4 * c_o
        xtd = d0 * t + d1 * td + d2 * iM + d3 * v_M + d4 * c_o
        # residual accelerations at the predicted end point (zero at the start point)
        phi_p = xb / kg
        r_w = (gravity - spring_on_link * xt) * (math.sin(phi_p) - s)
        r_o = spring * (math.cos(phi_p) - c)
        s_r_o = s * r_o
        # corrector x_{n+1} = x_p + T phi_2(AT) [r_W, r_O]
        xb += bw * r_w + bo * s_r_o
        xt += to * r_o
        xtd += do * r_o
        b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, bw, bo = rbd
        xbd = b0 * b + b1 * bd + b2 * im + b3 * v_m + b4 * c_w + bw * r_w + bo * s_r_o
        xbd += s * (b5 * t + b6 * td + b7 * iM + b8 * v_M + b9 * c_o)
        if not self._inductive:
            return [xb, xbd, xt, xtd]
        b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, bw, bo = rim
        xim = b0 * b + b1 * bd + b2 * im + b3 * v_m + b4 * c_w + bw * r_w + bo * s_r_o
        xim += s * (b5 * t + b6 * td + b7 * iM + b8 * v_M + b9 * c_o)
        t0, t1, t2, t3, t4, to = riM
        xiM = t0 * t + t1 * td + t2 * iM + t3 * v_M + t4 * c_o + to * r_o
        return [xb, xbd, xt, xtd, xim, xiM]

    def voltage_sensitivity(self, x: list[float], h: float, row: int, motor: int) -> float:
        """d x(t + h)[row] / d V_motor (0 = micro, 1 = macro) of a step from x, linear part."""
        mats = self._matrices(h, *self.contact_modes(x))
        g0, g1 = mats.sens[motor][row]
        return g0 + math.sin(x[BETA] / self._kg) * g1
