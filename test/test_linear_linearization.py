"""Linearization (mm_control.design): the analytic Jacobians against finite differences of the
plant's own derivative function, the report's transfer functions, and bad operating points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_control.design import chapter3
from mm_control.design.finite_differences import (
    finite_difference_jacobians,
    plant_derivative_function,
)
from mm_control.design.linearization import (
    DEG,
    ELECTRICAL_MODELS,
    INPUT_KINDS,
    NUT_MODES,
    NoEquilibriumError,
    OperatingPoint,
    OperatingPointError,
    equilibrium,
    linearize,
    linearize_full,
    linearize_simplified,
    operating_point,
)
from mm_sim.model.dynamics import JointModel
from mm_sim.model.params import PlantParams

POINTS = [
    (1.0, 60.0, None),  # the balance point
    (1.0, 60.0, 0.15),  # held off balance: the micro motor holds the link
    (2.0, 120.0, 0.05),
    (0.35, 30.0, 0.2),
    (2.0, 150.0, None),
]


def _close(analytic: np.ndarray, numeric: np.ndarray, rtol: float = 1e-5) -> bool:
    scale = np.maximum(np.abs(analytic), 1e-6 * np.max(np.abs(analytic)))
    return bool(np.all(np.abs(analytic - numeric) <= rtol * scale))


@pytest.mark.parametrize("point", POINTS)
@pytest.mark.parametrize("electrical", ELECTRICAL_MODELS)
@pytest.mark.parametrize("inputs", INPUT_KINDS)
@pytest.mark.parametrize("nut", NUT_MODES)
def test_full_jacobians_are_those_of_the_plants_derivative_function(
    point, electrical, inputs, nut
):
    m, deg, a = point
    lin = linearize_full(operating_point(m, deg * DEG, a), electrical, inputs, nut)
    f = plant_derivative_function(lin)
    assert np.max(np.abs(f(lin.x0, lin.u0))) < 1e-8 * max(1.0, np.max(np.abs(lin.A)))  # held
    A, B = finite_difference_jacobians(lin)
    assert _close(lin.A, A) and _close(lin.B, B)
    # the eigenvalues follow (the test the issue names): relative to their size
    ea, en = np.sort_complex(lin.eigenvalues), np.sort_complex(np.linalg.eigvals(A))
    assert np.allclose(ea, en, rtol=1e-5, atol=1e-6 * np.max(np.abs(ea)))


def test_the_derivative_function_is_the_emulators():
    # (the same JointModel.derivatives the integrator is specified by, not a copy)
    lin = linearize_full(operating_point(1.0, 60 * DEG, 0.12), "inductive")
    jm = JointModel.from_params(PlantParams(electrical_model="inductive"), 1.0)
    x, u = lin.x0 + 0.01, lin.u0 + 0.3
    assert np.array_equal(plant_derivative_function(lin)(x, u), jm.derivatives(0.0, x, u))


def test_the_jacobian_on_a_hard_stop_includes_the_contact():
    op = OperatingPoint(1.0, 9.0 * DEG, 0.12)  # 1 deg into the lower stop
    lin = linearize_full(op, "quasi_static")
    A, B = finite_difference_jacobians(lin)
    assert _close(lin.A, A) and _close(lin.B, B)
    free = linearize_full(op, "quasi_static", stops=False)
    assert lin.A[1, 0] < free.A[1, 0] - 1e3  # the stop's stiffness K_l / (k_g^2 J)


@pytest.mark.parametrize("nut", NUT_MODES)
@pytest.mark.parametrize("point", POINTS)
def test_simplified_jacobians_against_finite_differences_of_eq_3_1(nut, point):
    m, deg, a = point
    lin = linearize_simplified(operating_point(m, deg * DEG, a), nut)
    A, B = finite_difference_jacobians(lin)
    assert np.allclose(lin.A, A, rtol=1e-6, atol=1e-7) and np.allclose(lin.B, B, atol=1e-7)


def test_the_state_space_model_gives_the_reports_transfer_functions():
    op = chapter3.design_point()  # 60 deg, 1 kg, balanced
    lin = linearize("simplified", op)
    w = 1j * np.array([0.3, 2.0, 7.0, 40.0])
    for name, tf in chapter3.transfer_functions(op).items():
        out, inp = name.split("/")
        assert np.allclose(lin.tf(out, inp)(w), tf(w), rtol=1e-9)
    # phi/tau = 1/(m l^2 s^2 - k (r sin phi)^2): poles +-r sin(phi) sqrt(k/(m l^2)) = +-3.87
    assert np.allclose(np.sort(lin.eigenvalues.real), [-3.86996, 3.86996], rtol=1e-5)


def test_outputs_are_phi_a_beta_theta():
    lin = linearize_full(operating_point(1.0, 60 * DEG), "inductive")
    assert lin.outputs == ("phi", "a", "beta", "theta")
    y0 = lin.C @ lin.x0
    assert y0[0] == pytest.approx(60 * DEG) and y0[2] == pytest.approx(410 * 60 * DEG)
    assert y0[1] == pytest.approx(lin.op.a) and y0[3] == pytest.approx(lin.x0[2])
    sys = lin.ss()
    assert sys.ninputs == 2 and sys.noutputs == 4 and sys.nstates == 6


@pytest.mark.parametrize(
    ("args", "words"),
    [
        ((2.5, 60 * DEG, None), "payload m = 2.5 kg is outside the payload range 0.35..2 kg"),
        ((1.0, 170 * DEG, None), "link angle phi = 170 deg is outside the link range 30..150"),
        ((1.0, 60 * DEG, 0.3), "nut position a = 0.3 m is outside the nut travel 0.01..0.25 m"),
        ((1.0, math.nan, None), "link angle phi = nan deg"),
    ],
)
def test_an_operating_point_outside_the_ranges_is_named(args, words):
    with pytest.raises(OperatingPointError, match=words.replace(".", r"\.")):
        operating_point(*args)


def test_a_nut_position_without_an_equilibrium_is_named():
    with pytest.raises(NoEquilibriumError) as err:
        equilibrium(1.0, 60 * DEG, 0.15)
    text = str(err.value)
    assert "a = 0.1500 m has no equilibrium at phi = 60 deg" in text
    assert "a* = m g l/(k r) = 0.0920 m" in text and "towards 0 deg" in text
    # the same nut is an equilibrium at the rest angles, and the balance point at any angle
    assert equilibrium(1.0, 0.0, 0.15).kind == "upright"
    assert equilibrium(1.0, math.pi, 0.15).kind == "hanging"
    assert equilibrium(1.0, 123 * DEG).kind == "balance"
