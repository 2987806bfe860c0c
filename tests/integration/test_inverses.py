"""Jacobian inverses: Theorem 3.1 (the SRI step minimises the index (12)), the pseudo-inverse
and the transpose; the compiled directions equal the NumPy ones."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.optimize import minimize

import endoik as ek
from endoik.models import unicycle_3r
from endoik.solver import strategies
from endoik.solver.inverses import SingularConfigurationError, pseudo_inverse, sri, transpose
from endoik.solver.strategies import Inverse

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


# --- a new inverse, defined here: one class -------------------------------------------------
@dataclass(frozen=True)
class DampedLeastSquares(Inverse):
    """Damped least squares ``J* (lam^2 I + D)^-1``: a damping form of its own, run by the
    engine as the SRI's direction with ``kappa = lam^2``."""

    lam: float = 0.7
    code = ek.SRI.code
    name = "dls"

    @property
    def kappa(self) -> float:
        return self.lam ** 2

    def matrix(self, J, Minv=None):
        J = np.asarray(J)
        Js = J.T if Minv is None else np.asarray(Minv) @ J.T
        return Js @ np.linalg.inv(self.lam ** 2 * np.eye(J.shape[0]) + J @ Js)


def test_a_new_inverse_solves_as_its_numpy_matrix(mm):
    """Iteration (17) with an inverse defined in this file: the compiled solve's iterates are
    those of ``c <- c - h J^# e`` with the class's own NumPy matrix."""
    inverse = DampedLeastSquares(0.8)
    c0 = np.full(mm.s, 0.1)
    target = np.array([1.0, 0.5, 0.2])[:mm.r]
    res = ek.solve(mm, target, c0, inverse=inverse, step=ek.FixedStep(0.2), max_iter=3,
                   verify=False)
    c = c0.copy()
    for _ in range(3):
        y, J = mm.kinematics_and_jacobian(c)
        c = c - 0.2 * inverse.matrix(J, mm.Minv) @ (y - target)
    np.testing.assert_allclose(res.c, c, rtol=1e-11, atol=1e-13)
    assert res.status == "max_iter" and res.settings.inverse is inverse


#: The Numba text of a compiled inverse of its own: Levenberg-Marquardt's damping
#: ``(D + lam diag D)^-1``, with the engine's factorisation ``_chol_solve``.
LM_ENGINE = '''
@njit(cache=True, inline='always')
def _direction_lm(J, JM, e, r, s, kappa, rcond, d, Dk, L, z):
    """Levenberg-Marquardt: d = M^-1 J' (D + kappa diag D)^-1 e."""
    for i in range(r):
        for j in range(i + 1):
            acc = 0.0
            for col in range(s):
                acc += JM[i, col] * J[j, col]
            Dk[i, j] = acc
            Dk[j, i] = acc
    for i in range(r):
        Dk[i, i] += kappa * Dk[i, i]
    ok = _chol_solve(Dk, e, z, L, rcond, r)
    if ok:
        for col in range(s):
            acc = 0.0
            for i in range(r):
                acc += JM[i, col] * z[i]
            d[col] = acc
    return ok
'''


@dataclass(frozen=True)
class LevenbergMarquardt(Inverse):
    """``J* (D + lam diag D)^-1``, compiled into the loop as code 7 (``engine``)."""

    lam: float = 0.1
    code = 7
    name = "lm"
    engine = LM_ENGINE

    @property
    def kappa(self) -> float:
        return self.lam

    def matrix(self, J, Minv=None):
        J = np.asarray(J)
        Js = J.T if Minv is None else np.asarray(Minv) @ J.T
        D = J @ Js
        return Js @ np.linalg.inv(D + self.lam * np.diag(np.diag(D)))


@pytest.fixture
def registries(monkeypatch, tmp_path):
    """The inverse registries and kernel cache as they were, after the test."""
    from endoik.kernels import codes

    monkeypatch.setattr(codes, "_DECLARED", dict(codes._DECLARED))
    monkeypatch.setattr(strategies, "INVERSES", dict(strategies.INVERSES))
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(tmp_path / "cache"))


@pytest.mark.slow
def test_a_new_compiled_inverse_is_one_class(registries):
    """A registered class with ``engine`` text: its name is accepted, the engine branches on
    its code, and direction and solve are those of its NumPy matrix."""
    strategies.register_inverse(LevenbergMarquardt)
    assert strategies.INVERSES["lm"] is LevenbergMarquardt
    problem = ek.Problem(unicycle_3r(), ek.Basis.legendre(1, T=1.0), steps=40)
    assert problem.kernels.INV_LM == 7
    c0 = np.full(problem.s, 0.1)
    y, J = problem.kinematics_and_jacobian(c0)
    e = RNG.normal(size=problem.r)
    d = problem.engine.direction(J, e, 7, 0.1, 0.0)
    np.testing.assert_allclose(d, LevenbergMarquardt().matrix(J) @ e, rtol=1e-10, atol=1e-12)
    target = np.array([1.0, 0.5, 0.2])[:problem.r]
    res = ek.solve(problem, target, c0, inverse="lm", step=ek.FixedStep(0.2), max_iter=3,
                   verify=False)
    c = c0.copy()
    for _ in range(3):
        y, J = problem.kinematics_and_jacobian(c)
        c = c - 0.2 * LevenbergMarquardt().matrix(J) @ (y - target)
    np.testing.assert_allclose(res.c, c, rtol=1e-11, atol=1e-13)
    with pytest.raises(ValueError, match="code 7 belongs to 'lm'"):
        codes_declare("other", 7)


def codes_declare(name: str, code: int) -> None:
    from endoik.kernels.codes import declare_inverse

    declare_inverse(name, code, LM_ENGINE.replace("_direction_lm", f"_direction_{name}"))
