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
