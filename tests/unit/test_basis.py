"""Control bases and their Gram matrices under R(t), eq. (3)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad

import endoik as ek


def test_paper_basis_values_and_order():
    t = sp.Symbol("t")
    b = ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
    assert b.size == 2
    assert pytest.approx(2 * np.pi) == b.T
    ts = np.array([0.0, 1.0, 2.5])
    np.testing.assert_allclose(b.values(ts), np.c_[np.ones(3), np.sin(ts)])
    # control-major order: (l1, l2) for u1, (l3, l4) for u2
    u = b.controls([1.0, 2.0, 3.0, 4.0], ts, 2)
    np.testing.assert_allclose(u, np.c_[1 + 2 * np.sin(ts), 3 + 4 * np.sin(ts)])


@pytest.mark.parametrize("basis", [ek.Basis.fourier(3, T=2.0), ek.Basis.legendre(5, T=3.0),
                                   ek.Basis.piecewise_constant(7, T=1.5)])
def test_gram_matches_scipy_quad(basis):
    m = 2

    def R(t):
        return np.array([[2.0 + np.sin(t), 0.3], [0.3, 1.0 + t]])

    Q = basis.gram(m, R)
    b = basis.size
    for (i, a), (j, c) in [((0, 0), (0, 0)), ((0, 1), (1, 1)), ((1, b - 1), (1, b - 1)),
                           ((0, b - 1), (1, 0))]:
        pts = np.linspace(0, basis.T, basis.size + 1) if basis.kind == "piecewise" \
            else None
        val = quad(lambda t, i=i, a=a, j=j, c=c: R(t)[i, j] * basis.values(t)[0, a]
                   * basis.values(t)[0, c], 0, basis.T, points=pts, limit=200)[0]
        assert Q[i * b + a, j * b + c] == pytest.approx(val, rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("basis", [ek.Basis.fourier(3, T=2.0), ek.Basis.legendre(5, T=3.0),
                                   ek.Basis.piecewise_constant(7, T=1.5)])
def test_gram_of_a_constant_R_matches_scipy_quad(basis):
    """A constant R gives ``Q = R (x) G`` from the functions' own Gram matrix."""
    R = np.array([[2.0, 0.3], [0.3, 1.0]])
    Q = basis.gram(2, R)
    b = basis.size
    pts = np.linspace(0, basis.T, basis.size + 1) if basis.kind == "piecewise" else None
    for (i, a), (j, c) in [((0, 0), (0, 0)), ((0, 1), (1, 1)), ((1, b - 1), (1, b - 1)),
                           ((0, b - 1), (1, 0)), ((1, 2), (0, 2))]:
        val = quad(lambda t, a=a, c=c: basis.values(t)[0, a] * basis.values(t)[0, c], 0,
                   basis.T, points=pts, limit=200)[0]
        assert Q[i * b + a, j * b + c] == pytest.approx(R[i, j] * val, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(Q, basis.gram(2, lambda t: R), rtol=1e-13, atol=1e-14)
    np.testing.assert_array_equal(basis.gram(1), basis.gram(1, np.eye(1)))


def test_orthogonal_families_have_diagonal_gram():
    for basis in (ek.Basis.fourier(4, T=3.0), ek.Basis.legendre(6, T=2.0),
                  ek.Basis.piecewise_constant(5, T=2.0)):
        Q = basis.gram(1)
        np.testing.assert_allclose(Q - np.diag(np.diag(Q)), 0, atol=1e-12)
    np.testing.assert_allclose(np.diag(ek.Basis.legendre(3, T=2.0).gram(1)),
                               [2 / (2 * k + 1) for k in range(4)], rtol=1e-12)


def test_piecewise_constant_sides():
    b = ek.Basis.piecewise_constant(4, T=4.0)
    assert np.argmax(b.values(1.0, side="right")) == 1
    assert np.argmax(b.values(1.0, side="left")) == 0
    assert np.argmax(b.values(4.0, side="right")) == 3


def test_bad_basis_input():
    t, s = sp.symbols("t s")
    with pytest.raises(ek.ModelError, match="only the time symbol t"):
        ek.Basis.from_functions([1, sp.sin(s)], t=t, T=1.0)
    with pytest.raises(ek.InvalidInputError, match="T: expected a number in \\(0.0, inf\\]"):
        ek.Basis.fourier(2, T=0.0)
    with pytest.raises(ek.InvalidInputError, match="pieces: expected an integer"):
        ek.Basis.piecewise_constant(0, T=1.0)
    with pytest.raises(ek.InvalidInputError, match="functions: expected at least one"):
        ek.Basis.from_functions([], t=t, T=1.0)


@pytest.mark.parametrize("smooth", [False, True])
@pytest.mark.parametrize("T", [2.0, 0.37, 5.123456789])
def test_rest_bases_derivative_bounds_are_the_maxima_of_their_derivatives(smooth, T):
    """The closed forms (k w)^order against central differences of the basis on a fine grid:
    never exceeded, and attained to the differences' accuracy."""
    from endoik.constraints.speed import derivative_bounds

    basis = ek.Basis.at_rest(5, T=T, smooth=smooth)
    ts = np.linspace(0.0, T, 200_001)
    h = ts[1] - ts[0]
    P = basis.values(ts)
    d1 = (P[2:] - P[:-2]) / (2 * h)
    d2 = (P[2:] - 2 * P[1:-1] + P[:-2]) / h**2
    for order, d in ((1, d1), (2, d2)):
        bound = derivative_bounds(basis, order)
        peak = np.abs(d).max(axis=0)
        assert np.all(peak <= bound * (1 + 1e-6))
        np.testing.assert_allclose(peak, bound, rtol=1e-4)


def test_rest_basis_expressions_are_sympys_evaluation_of_each_function():
    """The rest-to-rest functions built without SymPy's search for a multiple of pi are the
    expressions SymPy's evaluation gives, for horizons whose pi coefficients SymPy recasts
    to Rationals (whole numbers, binary fractions) and for others."""
    t = sp.Symbol("t", real=True)
    rng = np.random.default_rng(7)
    horizons = [1.0, 2.0, 0.5, 0.25, 4.0, 8.0, 3.0, 1.5, 0.125, 2 / 3, 0.1,
                *rng.uniform(0.05, 40, 12)]
    for T in horizons:
        for smooth in (False, True):
            basis = ek.Basis.at_rest(4, T=float(T), smooth=smooth)
            tt = t / sp.Float(float(T))
            want = [1 - sp.cos(2 * k * sp.pi * tt) if smooth else sp.sin(k * sp.pi * tt)
                    for k in range(1, 5)]
            assert [sp.srepr(f) for f in basis.functions] == [sp.srepr(f) for f in want], T


def test_the_timing_peaks_match_a_dense_grid_refined_by_scipy():
    """max_t |u_i(t)| for every control at once (endoik.solver.timing._peak's refinement)
    against a grid of 200,001 points refined control by control by SciPy's bounded minimiser."""
    from scipy.optimize import minimize_scalar

    from endoik.solver.timing import largest_ratio

    rng = np.random.default_rng(3)
    pr = ek.Problem(ek.models.get("unicycle-2r"), basis=ek.Basis.at_rest(4, T=3.0))
    for _ in range(5):
        c = rng.standard_normal(pr.s)
        got = largest_ratio(pr, c, velocity=1.0)["velocity"]
        lam = pr.split(c)[0].reshape(pr.m, pr.b).T
        ts = np.linspace(0.0, pr.T, 200_001)
        u = np.abs(pr.basis.values(ts) @ lam)
        for i in range(pr.m):
            t0 = ts[int(np.argmax(u[:, i]))]

            def neg(s, i=i, lam=lam):
                return -abs(float((pr.basis.values([s]) @ lam)[0, i]))

            res = minimize_scalar(neg,
                                  bounds=(max(0.0, t0 - 1e-4), min(pr.T, t0 + 1e-4)),
                                  method="bounded", options={"xatol": 1e-13})
            want = max(float(u[:, i].max()), -res.fun)
            assert got[i] == pytest.approx(want, rel=1e-14, abs=0.0)


def test_float_text_is_mpmaths_to_str_of_15_digits():
    """The coefficients' texts written out are mpmath's ``to_str(from_float(c), 15)`` (what
    SymPy prints), on doubles of every magnitude and on near-ties at the 15th digit."""
    from mpmath.libmp import from_float, to_str

    from endoik.problem.basis_record import float_text

    def want(c: float) -> str:
        text = to_str(from_float(c), 15, strip_zeros=True)
        if text.startswith("-.0"):
            text = "-0." + text[3:]
        elif text.startswith(".0"):
            text = "0." + text[2:]
        return text.removeprefix("+")

    rng = np.random.default_rng(11)
    values = [*np.exp(rng.uniform(-700, 700, 3000)), *rng.uniform(0, 50, 2000),
              *(k / 7 * 10.0 ** e for k in range(1, 40) for e in range(-7, 17)),
              0.5, 1.5e-7, 1e-5, 1e-4, 1e15, 999999999999999.5, 123456789012345.5,
              9.999999999999999e14, 20.0, 12.25, 2.0 ** -30]
    values += [-v for v in values[:200]]
    assert [float_text(float(c)) for c in values] == [want(float(c)) for c in values]


@pytest.mark.parametrize("kind", ["fourier", "rest", "rest-smooth"])
def test_a_basis_written_out_is_the_one_sympy_builds(kind):
    """A Fourier or rest-to-rest basis of a horizon no record holds (a new size, a retimed
    motion's) is written out without SymPy: its texts, the function lambdify prints, its
    values and, when read, its expressions are those SymPy builds, bit for bit, on random and
    chosen horizons (whole coefficients among them); a binary fraction goes to SymPy."""
    from endoik.problem.basis_record import Printed, unrecorded

    def make(order, T):
        if kind == "fourier":
            return ek.Basis.fourier(order, T=T)
        return ek.Basis.at_rest(max(order, 1), T=T, smooth=kind == "rest-smooth")

    rng = np.random.default_rng(2)
    chosen = [2.0, 1.0, 0.5, 2 * np.pi, 1.7320508, 2.5, 1e-3, 3e4, 1 / 3]
    horizons = [*rng.uniform(0.05, 60.0, 12), *chosen]
    printed = 0
    for T in map(float, horizons):
        order = int(rng.integers(0, 8))
        with unrecorded():
            new = make(order, T)
            retimed = make(order, 1.0).rescaled(T)  # a retimed motion's, from another horizon
        with unrecorded(), _symbolic():
            want = make(order, T)
        assert not isinstance(want._numeric, Printed)
        assert new.function_texts == want.function_texts == retimed.function_texts, T
        printed += isinstance(new._numeric, Printed)
        assert new._numeric.source == want._numeric.source
        ts = np.linspace(0.0, T, 257)
        assert np.array_equal(new.values(ts), want.values(ts))
        assert [sp.srepr(f) for f in new.functions] == [sp.srepr(f) for f in want.functions]
    assert printed >= 12 + 4  # every random horizon, and the whole and other chosen ones
    with unrecorded():
        assert not isinstance(make(2, 4.0 if kind == "fourier" else 8.0)._numeric, Printed)


def _symbolic():
    """Bases built from SymPy within (the reference the written-out texts are checked
    against)."""
    import contextlib

    from endoik.problem import basis_record

    @contextlib.contextmanager
    def ctx():
        token = basis_record._SYMBOLIC.set(True)
        try:
            yield
        finally:
            basis_record._SYMBOLIC.reset(token)
    return ctx()
