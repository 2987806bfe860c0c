"""The L2 metric (3) of a basis that is not orthogonal: the compiled loop runs in the
orthonormalised basis, and what comes back is iteration (17) in the caller's coordinates."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import endoik as ek
from endoik.kernels.adapter import metric_columns
from endoik.models import unicycle_2r
from endoik.solver.inverses import sri

t = sp.Symbol("t")
q1, q2, u1, u2, x1 = sp.symbols("q1 q2 u1 u2 x1")


def monomials(T: float = 1.0) -> ek.Basis:
    return ek.Basis.from_functions([1, t, t**2], t=t, T=T)


def linear_model() -> ek.Model:
    """q' = u, y = (q1 + x1, q2): K(c) is linear in c, and RK4 integrates a quadratic u(t)
    exactly (it is Simpson's rule here)."""
    return ek.Model(q=[q1, q2], u=[u1, u2], x=[x1], G=sp.eye(2), k=sp.Matrix([q1 + x1, q2]),
                    name="integrator-with-joint")


def test_whitened_loop_gives_the_minimum_norm_solution():
    """From c0 = 0 the iterates of (17) stay in c0 + range(M^-1 J'), so on a linear K they tend
    to the M-minimum-norm solution M^-1 J' (J M^-1 J')^-1 y, here in closed form."""
    R = np.diag([1.5, 0.5])
    W = np.array([[2.0]])
    pr = ek.Problem(linear_model(), monomials(), steps=8, metric="L2", R=R, W=W)
    assert pr.whitening is not None
    np.testing.assert_array_equal(np.diag(pr.whitening.Minv),
                                  [1 / 1.5] * 3 + [1 / 0.5] * 3 + [0.5])
    H = np.array([[1.0 / (a + c + 1) for c in range(3)] for a in range(3)])  # int t^(a+c)
    M = np.zeros((7, 7))
    M[:6, :6] = np.kron(R, H)
    M[6:, 6:] = W
    row = np.array([1.0, 1 / 2, 1 / 3])  # int_0^1 t^a dt
    J = np.zeros((2, 7))
    J[0, :3], J[0, 6], J[1, 3:6] = row, 1.0, row
    np.testing.assert_allclose(pr.jacobian(np.zeros(7)), J, atol=1e-14)
    y = np.array([0.3, -0.2])
    Minv = np.linalg.inv(M)
    best = Minv @ J.T @ np.linalg.solve(J @ Minv @ J.T, y)
    res = ek.solve(pr, y, c0=np.zeros(7), tol=1e-12, inverse=ek.SRI(1e-3), step=ek.FixedStep(1.0))
    assert res.status == ek.Status.CONVERGED
    np.testing.assert_allclose(res.c, best, atol=1e-10)


def _mobile(**kw: object) -> ek.Problem:
    return ek.Problem(unicycle_2r(), monomials(T=2.0), q0=[0.1, -0.2, 0.3], steps=60,
                      metric="L2", **kw)


def test_whitened_loop_is_iteration_17_in_the_callers_coordinates():
    """The compiled loop's error history equals a NumPy iteration c <- c - h J^SRI(c) e in
    the original coefficients, with M^-1 of the original (full) Gram matrix."""
    pr = _mobile(R=FULL_R, W=FULL_W)
    assert pr.whitening is not None
    assert np.abs(pr.Minv - np.diag(np.diag(pr.Minv))).max() > 0.1  # M itself is full
    target = np.array([0.6, 0.9])
    c0 = np.full(pr.s, 0.1)
    kappa, h, its = 0.05, 0.5, 25
    res = ek.solve(pr, target, c0=c0, inverse=ek.SRI(kappa), step=ek.FixedStep(h),
                   max_iter=its, tol=1e-300, verify=False)
    assert res.iterations == its
    c = c0.copy()
    norms = []
    for k in range(its + 1):
        y, J = pr.kinematics_and_jacobian(c)
        e = y - target
        norms.append(np.linalg.norm(e))
        if k < its:
            c = c - h * sri(J, kappa, pr.Minv) @ e
    np.testing.assert_allclose(res.error_norms, norms, rtol=1e-9, atol=1e-14)
    np.testing.assert_allclose(res.c, c, rtol=1e-9, atol=1e-12)


def test_whitened_and_unwhitened_loops_agree():
    """The same problem with its loop in the original coefficients (whitening removed): the
    same status and iterations, and the same c up to rounding."""
    target = [0.5, 1.2]
    pr = _mobile()
    plain = _mobile()
    # the loop in the original coefficients: whitening removed past the Problem's guard (a
    # Problem is immutable; the engine gathers its arguments again)
    object.__setattr__(plain, "_whitening", None)
    plain._engine._loop_args = None
    plain._engine._metric = None
    a = ek.solve(pr, target, tol=1e-10)
    b = ek.solve(plain, target, tol=1e-10)
    assert a.status == b.status == ek.Status.CONVERGED
    assert a.iterations == b.iterations
    np.testing.assert_allclose(a.c, b.c, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(a.error_norms, b.error_norms, rtol=1e-7, atol=1e-13)


def test_solve_many_equals_solve_bit_for_bit_when_whitened():
    pr = _mobile(W=np.diag([0.5, 2.0]))
    targets = np.array([[0.5, 1.2], [0.8, 0.4], [-0.3, 1.0], [0.2, -0.6]])
    many = ek.solve_many(pr, targets, tol=1e-9)
    for i, y in enumerate(targets):
        one = ek.solve(pr, y, tol=1e-9)
        assert str(many.status[i]) == one.status.value
        assert many.iterations[i] == one.iterations
        np.testing.assert_array_equal(many.c[i], one.c)


def test_a_start_that_solves_comes_back_bit_for_bit():
    pr = _mobile()
    first = ek.solve(pr, [0.5, 1.2], tol=1e-9)
    assert first.status == ek.Status.CONVERGED
    again = ek.solve(pr, [0.5, 1.2], c0=first.c, tol=1e-9)
    assert again.iterations == 0
    np.testing.assert_array_equal(again.c, first.c)


def test_refined_grids_carry_the_whitened_tables():
    """A refined problem (the solver's finer grids) tabulates the orthonormalised basis on its
    own grid: the same numbers as a problem made on that grid."""
    pr = _mobile()
    fine = pr.refined(120)
    fresh = _mobile()
    fresh_fine = ek.Problem(unicycle_2r(), monomials(T=2.0), q0=[0.1, -0.2, 0.3], steps=120,
                            metric="L2")
    for a, b in zip(fine.white_tabs, fresh_fine.white_tabs, strict=True):
        np.testing.assert_array_equal(a, b)
    assert fine.white_tabs[0].shape == (120, 3)
    np.testing.assert_array_equal(fresh.white_tabs[0], pr.white_tabs[0])


def test_orthonormalised_functions_and_factor():
    """L L' is the basis's Gram matrix, and the tabulated phi~ = L^-1 phi are orthonormal
    under the basis's own quadrature."""
    basis = monomials(T=2.0)
    pr = ek.Problem(unicycle_2r(), basis, steps=60, metric="L2")
    white = pr.whitening
    assert white is not None
    np.testing.assert_allclose(white.L @ white.L.T, basis.gram(1), rtol=1e-13, atol=1e-15)
    ts, ws = basis.quadrature()
    phi = white.table(basis.values(ts))
    np.testing.assert_allclose((phi * ws[:, None]).T @ phi, np.eye(3), atol=1e-12)
    c = np.random.default_rng(5).normal(size=pr.s)
    w = c.copy()
    white.whiten(w)
    np.testing.assert_allclose(pr.norm(c), np.linalg.norm(w * np.sqrt(np.diag(np.linalg.inv(
        white.Minv)))), rtol=1e-12)
    white.colour(w)
    np.testing.assert_allclose(w, c, rtol=1e-13, atol=1e-15)


FULL_R = np.array([[2.0, 0.3], [0.3, 0.5]])
FULL_W = np.array([[1.0, 0.2], [0.2, 3.0]])


@pytest.mark.parametrize(("kw", "whitened", "nnz"), [
    ({"metric": "coefficients"}, False, 0),
    ({"metric": "L2"}, True, 6 + 2),
    ({"metric": "L2", "R": np.diag([2.0, 0.5]), "W": np.diag([1.0, 3.0])}, True, 6 + 2),
    ({"metric": "L2", "R": FULL_R}, True, 4 * 3 + 2),
    ({"metric": "L2", "W": FULL_W}, True, 6 + 4),
    ({"metric": "L2", "R": FULL_R, "W": FULL_W}, True, 4 * 3 + 4),
    ({"metric": "L2", "R": lambda s: np.diag([1.0 + s, 1.0])}, False, 2 * 9 + 2),
])
def test_which_metrics_are_whitened_and_what_the_loop_reads(kw, whitened, nnz):
    """Whitening applies to a basis that is not orthogonal with a constant R; the loop reads
    the nonzeros of M^-1 only: m^2 b + p^2 of them with constant R and W (b = 3, m = p = 2),
    m b^2 + p^2 for the time-varying diagonal R(t), whose blocks are full."""
    pr = ek.Problem(unicycle_2r(), monomials(), steps=20, **kw)
    assert (pr.whitening is not None) is whitened
    _pk, ipk = pr.engine.packs()
    assert ipk[3:5].tolist() == [0 if pr.euclid else pr.s, nnz]
    # an orthogonal basis needs none: its M^-1 is as sparse as it stands, quadrature rounding
    # off its diagonal notwithstanding
    fourier = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=20, **kw)
    assert fourier.whitening is None
    _pk, ipk = fourier.engine.packs()
    # with R(t) = diag(1 + t, 1) the first control's block int (1 + t) phi phi' dt is full
    assert ipk[4] == (nnz if "R" not in kw or not callable(kw["R"]) else 9 + 3 + 2)


def test_metric_columns_hold_every_nonzero_and_only_those():
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(2, T=1.0), steps=20, metric="L2",
                    R=FULL_R, W=FULL_W)
    mptr, mrow, mval = metric_columns(pr.Minv)
    dense = np.zeros_like(pr.Minv)
    for col in range(pr.s):
        rows = mrow[mptr[col]:mptr[col + 1]]
        assert np.all(np.diff(rows) > 0)
        dense[rows, col] = mval[mptr[col]:mptr[col + 1]]
    np.testing.assert_array_equal(dense, pr.Minv)
    assert mrow.size == 4 * 5 + 4 == np.count_nonzero(pr.Minv)
    np.testing.assert_allclose(pr.Minv @ pr.M, np.eye(pr.s), atol=1e-12)


def test_sparse_product_equals_the_dense_one():
    """The compiled direction with M^-1 by its nonzeros equals NumPy's with the dense M^-1,
    for a metric whose inverse is full (time-varying R(t)) and a sparse one."""
    for R in (lambda s: np.array([[1.0 + s, 0.1], [0.1, 2.0]]), FULL_R):
        pr = ek.Problem(unicycle_2r(), ek.Basis.legendre(2, T=1.0), steps=30, metric="L2", R=R,
                        W=FULL_W)
        c = np.random.default_rng(2).normal(size=pr.s) * 0.3
        J = pr.jacobian(c)
        e = np.array([0.3, -0.2])
        d = pr.engine.direction(J, e, 0, 0.4, 0.0)
        assert d is not None
        np.testing.assert_allclose(d, sri(J, 0.4, pr.Minv) @ e, rtol=1e-11, atol=1e-14)
