"""Section 2-5's equilibria classified by their eigenvalues, and where the full model
disagrees with the report (mm_control.design.stability)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mm_control.design.linearization import DEG, ELECTRICAL_MODELS, linearize_full, operating_point
from mm_control.design.stability import (
    ASYMPTOTICALLY_STABLE,
    MARGINALLY_STABLE,
    UNSTABLE,
    classify,
    section_2_5,
    stop_equilibrium,
)
from mm_sim.model.params import PlantParams


def _by(results, label_start, variant_part):
    (r,) = [
        x for x in results if x.case.label.startswith(label_start) and variant_part in x.variant
    ]
    return r


@pytest.fixture(scope="module")
def results():
    return section_2_5(1.0, 60 * DEG)


@pytest.mark.parametrize("electrical", ELECTRICAL_MODELS)
def test_the_three_equilibria_with_the_nut_held_are_the_reports(results, electrical):
    held = f"full, {electrical}, nut held"
    above = _by(results, "a > a* (a = 0.1420 m), phi = 0 deg", held)
    below = _by(results, "a < a* (a = 0.0420 m), phi = 180 deg", held)
    balance = _by(results, "a = a*", held)
    assert above.classification == below.classification == ASYMPTOTICALLY_STABLE
    assert balance.classification == MARGINALLY_STABLE
    # one eigenvalue at 0, the other (mechanical) one at -k_g^2 (B_m + k_i k_b/R_m)/J_link
    assert balance.eigenvalues[0] == pytest.approx(0.0, abs=1e-9)
    assert balance.eigenvalues[1].real == pytest.approx(-19.93, abs=0.03)
    # the link leaves the other rest angle (the report implies it)
    assert _by(results, "a > a* (a = 0.1420 m), phi = 180 deg", held).classification == UNSTABLE
    assert _by(results, "a < a* (a = 0.0420 m), phi = 0 deg", held).classification == UNSTABLE
    assert all(r.agrees for r in results if r.variant == held and r.agrees is not None)


@pytest.mark.parametrize("electrical", ELECTRICAL_MODELS)
def test_a_back_drivable_nut_makes_the_balance_point_unstable(results, electrical):
    # the report's marginal stability needs the nut held; with V_M held the spring back-drives
    # the screw: the potential's Hessian [[0, k r s], [k r s, k]] is indefinite (a saddle)
    free = _by(results, "a = a*", f"full, {electrical}, nut free")
    assert free.classification == UNSTABLE and free.agrees is False
    assert free.eigenvalues[0].real == pytest.approx(0.1547, rel=2e-3)  # 1/s: 6.5 s to e-fold
    assert abs(free.eigenvalues[0].imag) < 1e-12
    assert int(np.sum(free.eigenvalues.real > 0)) == 1
    lk = PlantParams().link
    krs = lk.spring_stiffness * lk.spring_radius * math.sin(60 * DEG)
    hessian = np.array([[0.0, krs], [krs, lk.spring_stiffness]])
    assert np.linalg.det(hessian) < 0


def test_the_simplified_model_has_no_damping(results):
    # eq. 3-1 lacks the motors' friction and back-EMF: never asymptotically stable
    simplified = [r for r in results if r.model == "simplified"]
    assert ASYMPTOTICALLY_STABLE not in {r.classification for r in simplified}
    up = _by(results, "a > a* (a = 0.1420 m), phi = 0 deg", "a held")
    assert up.classification == MARGINALLY_STABLE
    assert np.allclose(np.abs(up.eigenvalues.imag), 3.6486, rtol=1e-4)
    held = _by(results, "a = a*", "a held")
    assert held.classification == UNSTABLE and "Jordan" in held.reason  # a double integrator
    free = _by(results, "a = a*", "F held")
    assert np.allclose(np.sort(free.eigenvalues.real), [-3.86996, 3.86996], rtol=1e-5)


def test_the_emulators_link_rests_on_a_stop_and_is_stable_there(results):
    op = stop_equilibrium(1.0, 0.142)
    assert 9.99 < op.phi / DEG < 10.0  # the lower stop at 10 deg, a few micro-rad into it
    assert stop_equilibrium(1.0, 0.042).phi / DEG == pytest.approx(170.0, abs=0.01)
    on_stop = [r for r in results if r.case.on_stop]
    assert len(on_stop) == 8 and {r.classification for r in on_stop} == {ASYMPTOTICALLY_STABLE}


def test_classify_distinguishes_the_cases():
    assert classify(np.array([[-1.0, 0.0], [0.0, -2.0]]))[0] == ASYMPTOTICALLY_STABLE
    assert classify(np.array([[0.0, 1.0], [-4.0, 0.0]]))[0] == MARGINALLY_STABLE
    assert classify(np.array([[0.0, 0.0], [0.0, -3.0]]))[0] == MARGINALLY_STABLE
    assert classify(np.array([[0.0, 1.0], [0.0, 0.0]]))[0] == UNSTABLE  # Jordan block
    assert classify(np.array([[0.1, 0.0], [0.0, -3.0]]))[0] == UNSTABLE


def test_the_balance_point_classification_holds_over_the_ranges():
    for m in (0.35, 2.0):
        for deg in (30.0, 90.0, 150.0):
            op = operating_point(m, deg * DEG)
            held = linearize_full(op, "quasi_static", nut="position")
            free = linearize_full(op, "quasi_static", nut="free")
            assert classify(held.A)[0] == MARGINALLY_STABLE
            assert classify(free.A)[0] == UNSTABLE
