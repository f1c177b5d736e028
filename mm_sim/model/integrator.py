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

Friction. Each motor's Coulomb friction, acceleration -a tanh(w / omega_eps) with a = tau_c / J
(``dynamics``), is steep near w = 0 (slope up to d = a / omega_eps: 6e5 1/s for a nut-holding
0.05 N m at omega_eps = 0.01 rad/s, against 1/T = 1e3 1/s) and flat elsewhere. Neither simple
treatment is exact at T = 1 ms: all of it explicit (in c and r) is unstable where it is steep,
and d always in A with the rest explicit (stable for any d: the ETD amplification is then
between e^{-dT} and 1) is first-order wrong while the motor slides, where A's damping and the
explicit remainder cancel (5.8e-4 rad on phi over 2 s at 0.5 / 3 mN m, omega_eps = 1 rad/s).
So, per step and motor, A holds about the slope at the start: none while the slope times the
step is below ``STUCK_SLOPE`` (sliding: the friction explicit, so a constant +-tau_c costs no
accuracy), else 2^l d, between one and two times the slope there (a stuck or creeping motor:
stable, and the slope mismatch small enough for the explicit remainder to converge). Each
level is another constant A, so the matrix cache and block structure hold; an implicit or
Rosenbrock treatment (A linearized at each step's own slope) would need new matrix
exponentials every step, and uniform substeps thousands per period at small omega_eps. Where
a rate passes through the band |w| ~ omega_eps within a step, the step is halved (dyadic
substeps, cached matrices per size) until an error estimate (``_etd2_friction``) is below
``FRICTION_TOLERANCE``: a crossing, a breakaway or a stick is resolved in time, while a
sliding or a stuck motor costs one step. This holds phi within 3e-7 rad of a DOP853 reference
over 2 s of varied voltages, at omega_eps from 1 down to 0.001 rad/s and tau_c up to 60 mN m
(``test/test_friction.py``). The price: a friction step costs about 2.4 frictionless ones, and
a rate crossing the band about 2 per halving (to 12 halvings when omega_eps is small): at
0.5 / 3 mN m and omega_eps = 1 rad/s 2-3 steps per period, under heavy stick-slip about 8-10.
With tau_c = 0 on both motors the frictionless ``_etd2`` runs, bit for bit as before and at the
same cost (the choice is made once, in ``__init__``).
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
# Coulomb friction (the module docstring, "Friction"):
FRICTION_TOLERANCE = 1e-4  # rad/s: largest estimated friction error of a motor rate per step
FRICTION_MAX_DEPTH = 12  # halvings of a step at most (T / 4096 = 0.24 us at T = 1 ms)
STUCK_SLOPE = 0.5  # friction slope x step above which A holds (about) that slope
DIP_BAND = 5.0  # rates within DIP_BAND * omega_eps of 0: where tanh is not yet +-1
Levels = tuple[int | None, int | None]  # (micro, macro) friction levels (see ``_level``)
SLIDING: Levels = (None, None)  # neither motor's friction slope in A
Held = tuple[bool, bool]  # (micro, macro) current held at the amplifier's limit
FREE: Held = (False, False)
CACHE_LIMIT = 4096  # step matrices kept at most (about 3 kB each)


class _StepMatrices:
    """e^{AT}, T phi_1(AT) B and T phi_2(AT) B for one (mass, T, contact mode), sigma-affine.

    ``pred`` and ``corr`` are the dense matrices (the specification); ``micro`` and
    ``macro`` the same numbers regrouped for the scalar step, which skips the structural zeros:
    A is block-triangular, so the macro rows do not depend on sigma nor on the micro motor,
    and the micro rows see the macro motor only through the sigma term.
    """

    __slots__ = ("accel", "corr", "macro", "micro", "n", "pred")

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
        self.micro, self.macro = _scalar_rows(F0, F1, n)
        # the motor accelerations A x + B u (plus c), for the friction step's dip check:
        # micro (beta, beta', I_m, V_m, sigma theta), macro (theta, theta', I_M, V_M)
        cur_m, cur_M = (MICRO_CURRENT, MACRO_CURRENT) if n == 6 else (None, None)
        self.accel = (
            tuple(
                float(v)
                for v in (
                    A0[BETA_RATE, BETA],
                    A0[BETA_RATE, BETA_RATE],
                    0.0 if cur_m is None else A0[BETA_RATE, cur_m],
                    Bm[BETA_RATE, 0],
                    A1[BETA_RATE, THETA],
                )
            ),
            tuple(
                float(v)
                for v in (
                    A0[THETA_RATE, THETA],
                    A0[THETA_RATE, THETA_RATE],
                    0.0 if cur_M is None else A0[THETA_RATE, cur_M],
                    Bm[THETA_RATE, 1],
                )
            ),
        )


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


def _level(slope_h: float, sech2: float) -> int | None:
    """The friction level of a motor (``_etd2_friction``) whose friction slope times the step
    is slope_h sech2: None (all explicit) up to ``STUCK_SLOPE``, else the l <= 0 with
    2^(l - 1) <= sech2 < 2^l: A holds 2^l d_c, between 1 and 2 times the slope at the start."""
    if slope_h * sech2 <= STUCK_SLOPE:
        return None
    return min(math.frexp(sech2)[1], 0)


def _may_dip(w0: float, w1: float, d0: float, d1: float, band: float) -> bool:
    """Whether a rate going from w0 to w1 over a step, with changes d0 = h w'(0) and
    d1 = h w'(h) at its ends, may come within ``band`` of 0 inside the step though neither
    end does. Only if |w| falls at the start and rises at the end; then the two end tangents
    meet below the curve (convex dip), and their meeting point is compared with the band."""
    if w0 * w1 <= 0.0 or min(abs(w0), abs(w1)) <= band:
        return False  # a crossing or an end in the band: the other checks see those
    sign = 1.0 if w0 > 0.0 else -1.0
    if sign * d0 >= 0.0 or sign * d1 <= 0.0:
        return False  # |w| monotone, or a hump: its least value is at an end
    # tangents w0 + d0 s and w1 + d1 (s - 1) meet at s* (0 < s* < 1 when they cross there)
    s_star = (w1 - d1 - w0) / (d0 - d1)
    return sign * (w0 + d0 * min(max(s_star, 0.0), 1.0)) < band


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
        mi, ma = params.micro, params.macro
        # without friction the step is the frictionless ``_etd2``, untouched (the same
        # arithmetic, not one operation more); with it, the adaptive ``_friction_step``
        self._friction = mi.coulomb_friction != 0.0 or ma.coulomb_friction != 0.0
        self._advance = self._friction_step if self._friction else self._etd2
        st = params.stops
        self._travel = (st.link_min, st.link_max, st.nut_min, st.nut_max)
        self._cache: dict[tuple, _StepMatrices] = {}
        self._last_end: list[float] | None = None
        self.last_modes: tuple[int, int] = (0, 0)  # contact modes of the last step's end
        # per motor: its current held by the amplifier's limit for the steps to come (set by
        # the plant's limiter; the held motor's voltage input then carries R I_held in the
        # quasi-static model and is unused in the inductive one, see ``_linear_model``)
        self.held: Held = FREE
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
        # friction: tau_c / J [rad/s^2] and 1 / omega_eps per motor, and the steepest slope
        # of each friction's acceleration, d_c / J = tau_c / (omega_eps J) [1/s]
        mi, ma = self.params.micro, self.params.macro
        self._friction_constants = (
            mi.coulomb_friction / self._J,
            1.0 / mi.friction_smoothing_speed,
            ma.coulomb_friction / JM,
            1.0 / ma.friction_smoothing_speed,
        )
        self._friction_slopes = (
            mi.coulomb_friction / (mi.friction_smoothing_speed * self._J),
            ma.coulomb_friction / (ma.friction_smoothing_speed * JM),
        )
        self._cache.clear()
        self._friction_cache: dict[tuple, _StepMatrices] = {}  # by (h, modes, levels)
        self._last_key: tuple[float, tuple[int, int], Held] | None = None
        self._last_mats: _StepMatrices | None = None

    def _linear_model(
        self,
        link_contact: bool,
        nut_contact: bool,
        levels: Levels = SLIDING,
        held: Held = FREE,
    ):
        """(A at sigma = 0, d A / d sigma, B) for the given contact mode, friction levels and
        held currents (``held``: per motor, its current held by the amplifier's limit)."""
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
            # a held current: the bridge's voltage follows the back-EMF, L I' = 0
            for motor, current in enumerate((MICRO_CURRENT, MACRO_CURRENT)):
                if held[motor]:
                    A0[current, :] = 0.0
                    Bm[current, motor] = 0.0
        else:  # I = (V - k_b w) / R folded into the mechanics
            # (a held current: no back-EMF term; the voltage input carries R I_held)
            if not held[0]:
                A0[BETA_RATE, BETA_RATE] -= (
                    mi.torque_constant * mi.back_emf_constant / (mi.resistance * J)
                )
            if not held[1]:
                A0[THETA_RATE, THETA_RATE] -= (
                    ma.torque_constant * ma.back_emf_constant / (ma.resistance * JM)
                )
            Bm[BETA_RATE, 0] = mi.torque_constant / (mi.resistance * J)
            Bm[THETA_RATE, 1] = ma.torque_constant / (ma.resistance * JM)
        # friction level l: 2^l times the friction's steepest slope as viscous damping (a
        # constant: the sigma-affine block structure holds)
        if levels[0] is not None:
            A0[BETA_RATE, BETA_RATE] -= math.ldexp(self._friction_slopes[0], levels[0])
        if levels[1] is not None:
            A0[THETA_RATE, THETA_RATE] -= math.ldexp(self._friction_slopes[1], levels[1])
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

    def _matrices(
        self, h: float, link_mode: int, nut_mode: int, levels: Levels = SLIDING
    ) -> _StepMatrices:
        held = self.held
        key = (h, link_mode != 0, nut_mode != 0, levels, held)
        mats = self._cache.get(key)
        if mats is None:
            if len(self._cache) >= CACHE_LIMIT:  # (friction: sizes x levels; a safety bound)
                self._cache.clear()
            mats = _StepMatrices(*self._linear_model(key[1], key[2], levels, held), h)
            self._cache[key] = mats
        if levels is SLIDING:  # (the frictionless step's one-entry cache)
            self._last_key, self._last_mats = (h, (link_mode, nut_mode), held), mats
        return mats

    def friction_levels(self, x: list[float], h: float) -> Levels:
        """(micro, macro) friction level of a step of h from x: None where the friction is
        explicit (sliding), else l where A holds 2^l times its steepest slope (see
        ``_etd2_friction``)."""
        if not self._friction:
            return SLIDING
        _, e_m, _, e_M = self._friction_constants
        slope_m, slope_M = self._friction_slopes
        th_m, th_M = math.tanh(x[BETA_RATE] * e_m), math.tanh(x[THETA_RATE] * e_M)
        return _level(slope_m * h, 1.0 - th_m * th_m), _level(slope_M * h, 1.0 - th_M * th_M)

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
        x_new = self._advance(x, v_micro, v_macro, h, modes)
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
                x_new = self._advance(x_new, v_micro, v_macro, hs, self.contact_modes(x_new))
            end_modes = self.contact_modes(x_new)
        self._last_end, self.last_modes = x_new, end_modes
        return x_new

    def _etd2(
        self, x: list[float], v_m: float, v_M: float, h: float, modes: tuple[int, int]
    ) -> list[float]:
        """One ETD2RK step in scalar arithmetic on the rows of ``_scalar_rows`` (the same sums
        as the dense pred / corr mat-vecs without their structural zeros: a numpy mat-vec on
        vectors this small costs more in call overhead than these few dozen products)."""
        mats = (
            self._last_mats
            if (h, modes, self.held) == self._last_key
            else self._matrices(h, *modes)
        )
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

    # --- with Coulomb friction ----------------------------------------------------------------
    def _friction_step(
        self,
        x: list[float],
        v_m: float,
        v_M: float,
        h: float,
        modes: tuple[int, int],
        depth: int = 0,
    ) -> list[float]:
        """The state after h with friction: one ``_etd2_friction`` step where its error
        estimate is within ``FRICTION_TOLERANCE``, else two of h / 2, recursively (at most
        ``FRICTION_MAX_DEPTH`` halvings): a rate passing through the friction's smoothing band
        is resolved in time there, a sliding or a stuck motor costs one step."""
        x_new, error = self._etd2_friction(x, v_m, v_M, h, modes)
        if error <= FRICTION_TOLERANCE or depth >= FRICTION_MAX_DEPTH:
            return x_new
        h = 0.5 * h
        x_mid = self._friction_step(x, v_m, v_M, h, modes, depth + 1)
        return self._friction_step(x_mid, v_m, v_M, h, self.contact_modes(x_mid), depth + 1)

    def _etd2_friction(
        self, x: list[float], v_m: float, v_M: float, h: float, modes: tuple[int, int]
    ) -> tuple[list[float], float]:
        """``_etd2`` with each motor's friction; returns (x_{n+1}, its error estimate [rad/s]).

        Per motor (u = w / omega_eps, a = tau_c / J, d = a / omega_eps the steepest slope) the
        friction's acceleration is -a tanh(u). At friction level l (``_level``; k = 2^l, or
        k = 0 when sliding) A holds -k d w and the remainder N_f = a (k u - tanh(u)) is
        explicit: N_f at the start point joins the frozen accelerations c_W / c_O, its change
        to the predicted end point the residuals r_W / r_O. r_O is the theta' acceleration
        input, so, as the spring's residual, the micro rows see the macro friction's through
        sigma only (the sigma-weighted coupling column, ``bo``; the dense pred / corr matrices
        are the specification). The micro rate row is summed as predictor, then corrector,
        since N_f needs the predicted micro rate.

        The error estimate is the largest over the motors with friction of
          - ETD2's error from the curvature of N_f in w over the step (it takes N_f linear in
            time): the corrector's share of f - N_f'(w_n) (w_p - w_n), f = N_f(w_p) - N_f(w_n);
            small where tanh is straight or flat, the whole jump where a step jumps the band;
          - inf when the friction's slope at the end is far from the one A holds (a stiff step
            that should end off the band, as a breakaway, moves too little to show curvature);
          - ETD2's error from a rate not linear in time (a hump or a turn inside the step, as
            after a change of the current) through the explicit part's slope: the Hermite
            cubic with end changes d0 = h w'(0), d1 = h w'(h) departs from the chord by
            (d0 - d1) / 12 on average, and T phi_2(AT) (about T / 2; less where A is stiff)
            turns that into a rate;
          - inf when a sliding motor's rate may dip into the band inside the step (|w| falls,
            then rises again), which neither end shows.
        """
        if self._inductive:
            b, bd, t, td, im, iM = x
        else:
            b, bd, t, td = x
            im = iM = 0.0
        kg, gravity, spring_on_link, spring = self._constants
        a_m, e_m, a_M, e_M = self._friction_constants
        slope_m, slope_M = self._friction_slopes
        tanh = math.tanh
        u_m, u_M = bd * e_m, td * e_M
        th_m, th_M = tanh(u_m), tanh(u_M)
        sech2_m, sech2_M = 1.0 - th_m * th_m, 1.0 - th_M * th_M
        # the friction levels (``_level``, written out: this is the hot path with friction);
        # k: the share of d that A holds
        if slope_m * h * sech2_m > STUCK_SLOPE:
            l_m = min(math.frexp(sech2_m)[1], 0)
            k_m = math.ldexp(1.0, l_m)
        else:
            l_m, k_m = None, 0.0
        if slope_M * h * sech2_M > STUCK_SLOPE:
            l_M = min(math.frexp(sech2_M)[1], 0)
            k_M = math.ldexp(1.0, l_M)
        else:
            l_M, k_M = None, 0.0
        key = (h, modes[0], modes[1], l_m, l_M, self.held)
        mats = self._friction_cache.get(key)
        if mats is None:
            if len(self._friction_cache) >= CACHE_LIMIT:
                self._friction_cache.clear()
            mats = self._matrices(h, modes[0], modes[1], (l_m, l_M))
            self._friction_cache[key] = mats
        n_m = a_m * (k_m * u_m - th_m)
        n_M = a_M * (k_M * u_M - th_M)
        s_phi = b / kg
        s, c = math.sin(s_phi), math.cos(s_phi)
        c_w = s * gravity + n_m
        c_o = c * spring + n_M
        if modes[0]:
            c_w += self._link_stop_accel[modes[0]]
        if modes[1]:
            c_o += self._nut_stop_accel[modes[1]]
        # predictor x_p (the rows of _scalar_rows)
        (b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, bw, bo), rbd, rim = mats.micro
        (t0, t1, t2, t3, t4, to), (d0, d1, d2, d3, d4, do), riM = mats.macro
        xb = b0 * b + b1 * bd + b2 * im + b3 * v_m + b4 * c_w
        xb += s * (b5 * t + b6 * td + b7 * iM + b8 * v_M + b9 * c_o)
        xt = t0 * t + t1 * td + t2 * iM + t3 * v_M + t4 * c_o
        xtd = d0 * t + d1 * td + d2 * iM + d3 * v_M + d4 * c_o
        e0, e1, e2, e3, e4, e5, e6, e7, e8, e9, ew, eo = rbd
        xbd = e0 * b + e1 * bd + e2 * im + e3 * v_m + e4 * c_w
        xbd += s * (e5 * t + e6 * td + e7 * iM + e8 * v_M + e9 * c_o)
        # residuals at x_p: the geometry's and the friction's
        phi_p = xb / kg
        u_m, u_M = xbd * e_m, xtd * e_M
        f_w = a_m * (k_m * u_m - tanh(u_m)) - n_m
        f_o = a_M * (k_M * u_M - tanh(u_M)) - n_M
        r_w = (gravity - spring_on_link * xt) * (math.sin(phi_p) - s) + f_w
        r_o = spring * (math.cos(phi_p) - c) + f_o
        s_r_o = s * r_o
        # corrector x_{n+1} = x_p + T phi_2(AT) [r_W, r_O]
        xbd_p, xtd_p = xbd, xtd
        xb += bw * r_w + bo * s_r_o
        xt += to * r_o
        xtd += do * r_o
        xbd += ew * r_w + eo * s_r_o
        if not self._inductive:
            x_new = [xb, xbd, xt, xtd]
            xim = xiM = 0.0
        else:
            b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, bw, bo = rim
            xim = b0 * b + b1 * bd + b2 * im + b3 * v_m + b4 * c_w + bw * r_w + bo * s_r_o
            xim += s * (b5 * t + b6 * td + b7 * iM + b8 * v_M + b9 * c_o)
            t0, t1, t2, t3, t4, to = riM
            xiM = t0 * t + t1 * td + t2 * iM + t3 * v_M + t4 * c_o + to * r_o
            x_new = [xb, xbd, xt, xtd, xim, xiM]
        # the error estimate, per motor with friction (the docstring's three parts)
        error = 0.0
        if a_m:
            th = tanh(xbd * e_m)
            sech2 = 1.0 - th * th
            held, end = k_m * slope_m * h, sech2 * slope_m * h
            if end > 2.0 * held + STUCK_SLOPE or held > 4.0 * end + STUCK_SLOPE:
                return x_new, math.inf  # the end's slope: over twice or under 1/4 A's
            # curvature: the corrector's share of f - N_f'(w_n) (w_p - w_n)
            error = abs(ew * (f_w - slope_m * (k_m - sech2_m) * (xbd_p - bd)))
            # hump: the turn h (w'(0) - w'(h)) from A's rate row (c at the end differs by its
            # friction only), through the larger explicit slope at the two ends
            (g0, g1, g2, g3, g4), _ = mats.accel
            f_end = a_m * (k_m * xbd * e_m - th) - n_m
            turn = h * (
                g0 * (b - xb) + g1 * (bd - xbd) + g2 * (im - xim) + s * g4 * (t - xt) - f_end
            )
            slope = slope_m * max(abs(k_m - sech2_m), abs(k_m - sech2))
            hump = abs(ew) * slope * abs(turn) / 6.0
            if hump > error:
                error = hump
            # dip: only a sliding rate whose turn could bring it from its ends into the band
            band = DIP_BAND / e_m
            if l_m is None and bd * xbd > 0.0 and min(abs(bd), abs(xbd)) - abs(turn) < band:
                d_0 = h * (g0 * b + g1 * bd + g2 * im + g3 * v_m + s * g4 * t + c_w)
                if _may_dip(bd, xbd, d_0, d_0 - turn, band):
                    return x_new, math.inf
        if a_M:
            th = tanh(xtd * e_M)
            sech2 = 1.0 - th * th
            held, end = k_M * slope_M * h, sech2 * slope_M * h
            if end > 2.0 * held + STUCK_SLOPE or held > 4.0 * end + STUCK_SLOPE:
                return x_new, math.inf
            curvature = abs(do * (f_o - slope_M * (k_M - sech2_M) * (xtd_p - td)))
            if curvature > error:
                error = curvature
            _, (p0, p1, p2, p3) = mats.accel
            f_end = a_M * (k_M * xtd * e_M - th) - n_M
            turn = h * (p0 * (t - xt) + p1 * (td - xtd) + p2 * (iM - xiM) - f_end)
            slope = slope_M * max(abs(k_M - sech2_M), abs(k_M - sech2))
            hump = abs(do) * slope * abs(turn) / 6.0
            if hump > error:
                error = hump
            band = DIP_BAND / e_M
            if l_M is None and td * xtd > 0.0 and min(abs(td), abs(xtd)) - abs(turn) < band:
                d_0 = h * (p0 * t + p1 * td + p2 * iM + p3 * v_M + c_o)
                if _may_dip(td, xtd, d_0, d_0 - turn, band):
                    return x_new, math.inf
        return x_new, error
