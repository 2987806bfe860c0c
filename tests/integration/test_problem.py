"""Problem: kinematics (2), Jacobian (5), adjoint (8) and dexterity (9) against closed forms,
finite differences and an independent continuous-time computation."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import endoik as ek
from endoik.models import CATALOGUE, get, unicycle_2r

RNG = np.random.default_rng(20100810)


def chained_K(lam):
    l1, l2, l3, l4 = lam
    return 2 * np.pi * np.array([l1, l3, np.pi * l1 * l3 - l2 * l3 + l1 * l4])


def chained_J(lam):
    l1, l2, l3, l4 = lam
    return 2 * np.pi * np.array([[1, 0, 0, 0], [0, 0, 1, 0],
                                 [np.pi * l3 + l4, -l3, np.pi * l1 - l2, l1]])


def fd_jacobian(f, c, eps=1e-6):
    cols = []
    for j in range(c.size):
        d = np.zeros_like(c)
        d[j] = eps
        cols.append((f(c + d) - f(c - d)) / (2 * eps))
    return np.array(cols).T


def test_chained_form_closed_form(chained):
    """K (2) and J (5) of the RK4 map against section 5.2's closed forms on 20 draws of its
    own (the module's generator is shared by tests that run in any order), within 1e-8 of
    the magnitudes of the closed form's terms: the map's own error on 200 steps is below
    5e-10 of them, and the third output, a difference of such terms, can be near 0 where
    they are not (a tolerance relative to it failed about one draw in 50)."""
    rng = np.random.default_rng(20100810)
    for _ in range(20):
        lam = rng.uniform(-2, 2, 4)
        a1, a2, a3, a4 = np.abs(lam)
        terms_y = 2 * np.pi * np.array([a1, a3, np.pi * a1 * a3 + a2 * a3 + a1 * a4])
        terms_J = 2 * np.pi * np.array([[1, 0, 0, 0], [0, 0, 1, 0],
                                        [np.pi * a3 + a4, a3, np.pi * a1 + a2, a1]])
        y, J = chained.kinematics_and_jacobian(lam)
        assert np.all(np.abs(y - chained_K(lam)) <= 1e-8 * terms_y + 1e-13)
        assert np.all(np.abs(J - chained_J(lam)) <= 1e-8 * terms_J + 1e-13)


def test_jacobian_is_derivative_of_computed_map(chained):
    """J is the exact derivative of the RK4 map: central differences agree to round-off."""
    coarse = ek.Problem(get("chained-form"), chained.basis, steps=7)
    for _ in range(5):
        lam = RNG.uniform(-1, 1, 4)
        np.testing.assert_allclose(coarse.jacobian(lam), fd_jacobian(coarse.kinematics, lam),
                                   rtol=1e-8, atol=1e-8)


def test_planar_3r_matches_section_5_1(arm3r):
    for _ in range(20):
        x = RNG.uniform(-np.pi, np.pi, 3)
        x1, x12, x123 = np.cumsum(x)
        y_ref = [np.cos(x1) + np.cos(x12) + np.cos(x123), np.sin(x1) + np.sin(x12) + np.sin(x123)]
        J_ref = np.array([
            [-np.sin(x1) - np.sin(x12) - np.sin(x123), -np.sin(x12) - np.sin(x123),
             -np.sin(x123)],
            [np.cos(x1) + np.cos(x12) + np.cos(x123), np.cos(x12) + np.cos(x123), np.cos(x123)]])
        y, J = arm3r.kinematics_and_jacobian(x)
        np.testing.assert_allclose(y, y_ref, atol=1e-13)
        np.testing.assert_allclose(J, J_ref, atol=1e-13)
        np.testing.assert_allclose(arm3r.dexterity(x), J_ref @ J_ref.T, atol=1e-12)


def _basis_for(name):
    if name == "planar-arm":
        return None
    if name == "chained-form":
        t = sp.Symbol("t")
        return ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
    return ek.Basis.fourier(1, T=1.0)


@pytest.mark.parametrize("name", sorted(CATALOGUE))
@pytest.mark.parametrize("metric", ["coefficients", "L2"])
def test_catalogue_jacobians_against_finite_differences(name, metric):
    kw = {"R": np.diag([2.0, 0.5]), "W": None} if metric == "L2" and name != "planar-arm" else {}
    # the robots as the paper's mobile manipulators (static arm), so that R is the platform's
    model = get(name, arm="static") if name in ("tiago", "ur5-car") else get(name)
    pr = ek.Problem(model, _basis_for(name), steps=40, metric=metric, **kw)
    for _ in range(3):
        c = RNG.uniform(-0.6, 0.6, pr.s)
        J = pr.jacobian(c)
        assert J.shape == (pr.r, pr.s)
        np.testing.assert_allclose(J, fd_jacobian(pr.kinematics, c), rtol=1e-7, atol=1e-7)
        D = pr.dexterity(c)
        np.testing.assert_allclose(D, J @ np.linalg.solve(pr.M, J.T), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pr.adjoint(c), np.linalg.solve(pr.M, J.T), atol=1e-12)


def _mm_problem():
    def R(t):
        return np.array([[1.5 + 0.5 * np.sin(2 * t), 0.2], [0.2, 0.8 + 0.3 * t]])

    W = np.array([[2.0, 0.3], [0.3, 0.7]])
    basis = ek.Basis.fourier(2, T=1.5)
    return ek.Problem(unicycle_2r(), basis, q0=[0.2, -0.1, 0.3], steps=300, metric="L2",
                      R=R, W=W), R, W


def test_adjoint_identity_with_rw_metric():
    """<J* eta, v>_RW = eta' J v with the inner product (3), non-identity R(t) and W."""
    pr, _, _ = _mm_problem()
    c = RNG.uniform(-0.5, 0.5, pr.s)
    for _ in range(5):
        eta = RNG.normal(size=pr.r)
        w = RNG.normal(size=pr.s)
        lhs = pr.inner(pr.adjoint(c) @ eta, w)
        assert lhs == pytest.approx(eta @ pr.jacobian(c) @ w, rel=1e-12, abs=1e-12)


def test_adjoint_is_projection_of_continuous_adjoint():
    """Eq. (8) computed in continuous time with a costate, independently of the kernels:
    (J* eta)(t) = R^-1 B' Phi'(T, t) C' eta.  Its RW-inner products with the basis directions
    are (J' eta), and its RW-projection onto the span is the coefficient adjoint M^-1 J' eta."""
    pr, R, W = _mm_problem()
    model = pr.model
    c = RNG.uniform(-0.5, 0.5, pr.s)
    eta = RNG.normal(size=pr.r)
    subs = model.params
    f = sp.lambdify((model.q, model.u), model.f.subs(subs), "numpy")
    A = sp.lambdify((model.q, model.u), model.A.subs(subs), "numpy")
    Bf = sp.lambdify((model.q,), model.B.subs(subs), "numpy")
    Cf = sp.lambdify((model.q, model.x), model.C.subs(subs), "numpy")
    Df = sp.lambdify((model.q, model.x), model.D.subs(subs), "numpy")
    x = pr.split(c)[1]
    T = pr.T

    def u(t):
        return pr.controls(c, t)[0]

    fwd = solve_ivp(lambda t, q: np.ravel(f(q, u(t))), (0, T), pr.q0, rtol=1e-12, atol=1e-12,
                    dense_output=True)
    qT = fwd.y[:, -1]
    pT = np.asarray(Cf(qT, x), dtype=float).T @ eta
    bwd = solve_ivp(lambda t, p: -np.asarray(A(fwd.sol(t), u(t)), dtype=float).T @ p, (T, 0), pT,
                    rtol=1e-12, atol=1e-12, dense_output=True)

    def adj_u(t):  # eq. (8), control part
        return np.linalg.solve(R(t), np.asarray(Bf(fwd.sol(t)), dtype=float).T @ bwd.sol(t))

    adj_x = np.linalg.solve(W, np.asarray(Df(qT, x), dtype=float).T @ eta)
    ts, ws = pr.basis.quadrature(panels=200, nodes=6)
    phi = pr.basis.values(ts)
    m, b = pr.m, pr.b
    # <adjoint, e_j>_RW for each coefficient direction: int adj' R P e_j dt
    g = np.zeros(m * b)
    for tk, wk, ph in zip(ts, ws, phi, strict=True):
        Ra = R(tk) @ adj_u(tk)
        g += wk * np.kron(Ra, ph)
    J = pr.jacobian(c)
    np.testing.assert_allclose(g, (J.T @ eta)[: m * b], rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(W @ adj_x, (J.T @ eta)[m * b:], rtol=1e-10)
    coef = np.linalg.solve(pr.M[: m * b, : m * b], g)
    np.testing.assert_allclose(coef, (pr.adjoint(c) @ eta)[: m * b], rtol=1e-5, atol=1e-6)


def test_trajectory_ends_where_kinematics_does(chained):
    lam = RNG.uniform(-1, 1, 4)
    tr = chained.trajectory(lam)
    assert tr.q.shape == (201, 3) and tr.y.shape == (201, 3) and tr.u.shape == (201, 2)
    np.testing.assert_array_equal(tr.y[-1], chained.kinematics(lam))
    np.testing.assert_allclose(tr.t[[0, -1]], [0, 2 * np.pi])
    np.testing.assert_allclose(tr.u[:, 0], lam[0] + lam[1] * np.sin(tr.t))


def test_problem_validation(chained):
    with pytest.raises(ek.ShapeError, match="c: expected length 4, not 3"):
        chained.kinematics([0.1, 0.2, 0.3])
    with pytest.raises(ek.NonFiniteError, match="c: expected finite"):
        chained.jacobian([0.1, np.nan, 0.3, 0.4])
    with pytest.raises(ek.InvalidInputError, match="basis: expected an endoik.Basis"):
        ek.Problem(get("chained-form"))
    with pytest.raises(ek.InvalidInputError, match="basis: expected None for a stationary"):
        ek.Problem(get("planar-arm"), chained.basis)
    with pytest.raises(ek.ChoiceError, match="metric: expected one of 'coefficients', 'L2'"):
        ek.Problem(get("chained-form"), chained.basis, metric="H1")
    with pytest.raises(ek.InvalidInputError, match="steps: expected an integer"):
        ek.Problem(get("chained-form"), chained.basis, steps=0)
    with pytest.raises(ek.ShapeError, match="q0: expected length 3"):
        ek.Problem(get("chained-form"), chained.basis, q0=[0, 0])
    with pytest.raises(ek.InvalidInputError, match="W: expected a positive definite"):
        ek.Problem(get("unicycle-2r"), chained.basis, metric="L2", W=-np.eye(2))
