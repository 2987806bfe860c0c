"""Jacobian inverses: Theorem 3.1 (the SRI step minimises the index (12)), the pseudo-inverse
and the transpose; the compiled directions equal the NumPy ones."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import endoik as ek
from endoik.models import unicycle_3r
from endoik.solve.inverses import SingularConfigurationError, pseudo_inverse, sri, transpose

RNG = np.random.default_rng(3)


@pytest.fixture(scope="module")
def mm():
    def R(t):
        return np.array([[1.0 + t, 0.1], [0.1, 2.0]])

    W = np.diag([0.5, 2.0, 1.5])
    return ek.Problem(unicycle_3r(), ek.Basis.legendre(2, T=1.0), steps=60, metric="L2", R=R, W=W)


@pytest.mark.parametrize("kappa", [1e-3, 0.5, 3.0])
def test_theorem_3_1_sri_step_minimises_linearised_index(mm, kappa):
    """Delta = -J^SRI e minimises ||e + J Delta||^2 + kappa ||Delta||_RW^2, eqs. (12), (13)."""
    c = RNG.uniform(-0.5, 0.5, mm.s)
    y, J = mm.kinematics_and_jacobian(c)
    e = y - RNG.normal(size=mm.r)
    step = -sri(J, kappa, mm.Minv) @ e
    # independent: Tikhonov normal equations in configuration space (J'J + kappa M) D = -J'e
    normal = np.linalg.solve(J.T @ J + kappa * mm.M, -J.T @ e)
    np.testing.assert_allclose(step, normal, rtol=1e-9, atol=1e-12)

    def index(d):
        r = e + J @ d
        return r @ r + kappa * d @ mm.M @ d

    best = minimize(index, np.zeros(mm.s), method="BFGS", options={"gtol": 1e-12}).fun
    assert index(step) <= best + 1e-10


def test_pseudo_inverse_is_right_inverse_and_refuses_singular(mm):
    c = RNG.uniform(-0.5, 0.5, mm.s)
    J = mm.jacobian(c)
    np.testing.assert_allclose(J @ pseudo_inverse(J, mm.Minv), np.eye(mm.r), atol=1e-10)
    # SRI tends to the pseudo-inverse as kappa -> 0
    np.testing.assert_allclose(sri(J, 1e-10, mm.Minv), pseudo_inverse(J, mm.Minv), rtol=1e-6)
    Js = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0]])
    with pytest.raises(SingularConfigurationError, match="J: expected a regular configuration"):
        pseudo_inverse(Js)
    np.testing.assert_allclose(transpose(J, mm.Minv), mm.adjoint(c), atol=1e-13)


def test_sri_norm_bound(mm):
    """||J^SRI|| <= 1/(2 sqrt(kappa)) in the RW norm (Lemma 1 of Tchon and Malek, used in (25))."""
    L = np.linalg.cholesky(mm.M)
    for kappa in (0.01, 0.5, 4.0):
        c = RNG.uniform(-1, 1, mm.s)
        Jsri = sri(mm.jacobian(c), kappa, mm.Minv)
        assert np.linalg.norm(L.T @ Jsri, 2) <= 0.5 / np.sqrt(kappa) * (1 + 1e-12)


@pytest.mark.parametrize("inverse", ["sri", "pinv", "transpose"])
def test_compiled_direction_equals_numpy(mm, inverse):
    code = {"sri": 0, "pinv": 1, "transpose": 2}[inverse]
    c = RNG.uniform(-0.5, 0.5, mm.s)
    J = mm.jacobian(c)
    e = RNG.normal(size=mm.r)
    d = mm.engine.direction(J, e, code, 0.7, 1e-12)
    assert d is not None
    ref = {"sri": lambda: sri(J, 0.7, mm.Minv), "pinv": lambda: pseudo_inverse(J, mm.Minv),
           "transpose": lambda: transpose(J, mm.Minv)}[inverse]()
    np.testing.assert_allclose(d, ref @ e, rtol=1e-10, atol=1e-12)


def test_bad_kappa():
    with pytest.raises(ek.InvalidInputError, match="kappa: expected a number in \\(0.0, inf\\]"):
        sri(np.eye(2), 0.0)
