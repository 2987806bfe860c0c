"""The independent reference motion (tests/motion.py) against closed forms, and against the
compiled kernels on a fine grid."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from conftest import paper_basis
from motion import FIELD_BOUND, functions, integrate, jumps, motion

import endoik as ek
from endoik.models import get, planar_arm


def _unicycle_arc(q: np.ndarray, v: float, w: float, tau: float) -> np.ndarray:
    """Closed form of the unicycle under constant (v, w) for a time tau."""
    x, y, th = q
    if w == 0.0:
        return np.array([x + v * tau * math.cos(th), y + v * tau * math.sin(th), th])
    return np.array([x + v / w * (math.sin(th + w * tau) - math.sin(th)),
                     y - v / w * (math.cos(th + w * tau) - math.cos(th)), th + w * tau])


def test_chained_form_closed_form() -> None:
    """Basis {1, sin t}, T = 2 pi: K(lambda) = 2 pi (l1, l3, pi l1 l3 - l2 l3 + l1 l4)."""
    P = ek.Problem(get("chained-form"), paper_basis())
    rng = np.random.default_rng(1)
    for _ in range(5):
        lam = rng.uniform(-1.5, 1.5, 4)
        l1, l2, l3, l4 = lam
        exact = 2 * np.pi * np.array([l1, l3, np.pi * l1 * l3 - l2 * l3 + l1 * l4])
        mo = motion(P, lam)
        assert mo.exists and mo.decided and mo.t_end == pytest.approx(2 * np.pi, abs=0)
        np.testing.assert_allclose(mo.y, exact, rtol=0, atol=1e-10)
        np.testing.assert_allclose(mo.q, exact, rtol=0, atol=1e-10)


@pytest.mark.parametrize("pieces", [1, 3, 7])
def test_unicycle_piecewise_constant_closed_form(pieces: int) -> None:
    """Each piece is an arc of a circle (or a segment); the pieces are composed exactly."""
    T = 2.1
    q0 = np.array([0.3, -0.2, 0.4])
    P = ek.Problem(get("unicycle"), ek.Basis.piecewise_constant(pieces, T=T), q0=q0)
    rng = np.random.default_rng(pieces)
    v, w = rng.uniform(-2, 2, pieces), rng.uniform(-3, 3, pieces)
    if pieces > 1:
        w[1] = 0.0  # a straight segment among the arcs
    q = q0.copy()
    for i in range(pieces):
        q = _unicycle_arc(q, v[i], w[i], T / pieces)
    mo = motion(P, np.concatenate([v, w]))
    assert mo.exists
    np.testing.assert_allclose(mo.y, q, rtol=0, atol=1e-10)


def test_unicycle_constant_controls_on_a_fourier_basis() -> None:
    """Only the constant coefficients nonzero: one arc over the whole horizon."""
    P = ek.Problem(get("unicycle"), ek.Basis.fourier(2, T=3.0))
    c = np.zeros(P.s)
    c[0], c[5] = 1.3, -0.8  # v = 1.3, w = -0.8
    mo = motion(P, c)
    np.testing.assert_allclose(mo.y, _unicycle_arc(np.zeros(3), 1.3, -0.8, 3.0), atol=1e-10)


def test_kinematic_car_on_a_circle() -> None:
    """Steering held at phi0 (w = 0): theta' = v tan(phi0) / L, a circle."""
    L, phi0, v, T = 1.5, 0.6, 0.9, 2.0
    P = ek.Problem(get("kinematic-car", wheelbase=L), ek.Basis.fourier(0, T=T),
                   q0=[0.0, 0.0, 0.0, phi0])
    mo = motion(P, [v, 0.0])
    expect = _unicycle_arc(np.zeros(3), v, v * math.tan(phi0) / L, T)
    np.testing.assert_allclose(mo.y, expect, atol=1e-10)
    np.testing.assert_allclose(mo.q[3], phi0, atol=1e-12)


def test_kinematic_car_through_the_pole_of_tan_has_no_motion() -> None:
    """phi = 2 t reaches pi/2 at t = pi/4 < T: the heading's rate is unbounded there."""
    P = ek.Problem(get("kinematic-car"), ek.Basis.fourier(0, T=1.0))
    mo = motion(P, [1.0, 2.0])
    assert not mo.exists and mo.decided
    assert mo.t_end == pytest.approx(np.pi / 4, abs=1e-6)
    assert "vector field" in mo.reason
    assert np.all(np.isnan(mo.y))
    # steering the other way, and stopping short of the pole, the motion exists
    assert motion(P, [1.0, -1.5]).exists
    assert not motion(P, [1.0, -2.0]).exists


def test_motion_ceasing_at_one_sixth() -> None:
    """q1' = u1 / q1, q1(0) = 1, u1 = -3: q1 = sqrt(1 - 6 t), which ends at t = 1/6."""
    q1, u1 = sp.symbols("q1 u1", real=True)
    model = ek.Model(q=[q1], u=[u1], x=[], G=sp.Matrix([[1 / q1]]), k=sp.Matrix([q1]),
                     name="inverse-rate")
    short = motion(ek.Problem(model, ek.Basis.piecewise_constant(1, T=0.1), q0=[1.0]), [-3.0])
    assert short.exists
    assert short.y[0] == pytest.approx(math.sqrt(0.4), abs=1e-11)
    long = motion(ek.Problem(model, ek.Basis.piecewise_constant(1, T=0.5), q0=[1.0]), [-3.0])
    assert not long.exists and long.decided
    assert long.t_end == pytest.approx(1 / 6, abs=1e-6)


def test_a_pole_in_the_controls_ends_the_motion() -> None:
    """u1 = 1 / (t - t0) inside the horizon: q1 = log|t - t0| has no value at t0."""
    t0 = 0.123456789
    mo = integrate(get("chained-form"), np.zeros(3), [],
                   [(0.0, 1.0, lambda t: np.array([1.0 / (t - t0), 0.0]))])
    assert not mo.exists and mo.t_end == pytest.approx(t0, abs=1e-6)
    assert "beyond" in mo.reason and f"{FIELD_BOUND:g}" in mo.reason


def test_stationary_arm_is_its_output() -> None:
    P = ek.Problem(planar_arm([1.0, 0.7, 0.4]))
    x = np.array([0.3, -1.1, 2.0])
    a = np.cumsum(x)
    expect = [np.sum(np.array([1.0, 0.7, 0.4]) * np.cos(a)),
              np.sum(np.array([1.0, 0.7, 0.4]) * np.sin(a))]
    mo = motion(P, x)
    assert mo.exists and mo.nfev == 0
    np.testing.assert_allclose(mo.y, expect, atol=1e-14)


def test_jumps_are_the_ends_of_the_pieces() -> None:
    br = jumps(ek.Basis.piecewise_constant(7, T=2.1))
    assert br.shape == (8,) and br[0] == 0.0 and br[-1] == 2.1
    np.testing.assert_allclose(np.diff(br), 0.3, atol=1e-15)
    assert list(jumps(ek.Basis.legendre(3, T=2.0))) == [0.0, 2.0]


def test_functions_are_the_model_equations() -> None:
    fns = functions(get("unicycle-2r", l1=0.8, l2=0.3))
    q, x = np.array([0.5, -0.4, 0.7]), np.array([0.2, -0.9])
    np.testing.assert_allclose(fns.field(q, np.array([2.0, 3.0])),
                               [2 * math.cos(0.7), 2 * math.sin(0.7), 3.0], atol=1e-15)
    np.testing.assert_allclose(
        fns.output(q, x), [0.5 + 0.8 * math.cos(0.9) + 0.3 * math.cos(0.0),
                           -0.4 + 0.8 * math.sin(0.9) + 0.3 * math.sin(0.0)], atol=1e-15)


@pytest.mark.parametrize(("name", "basis"), [
    ("unicycle-3r", ek.Basis.legendre(2, T=1.5)),
    ("chained-form", ek.Basis.fourier(1, T=2.0)),
    ("unicycle-2r", ek.Basis.piecewise_constant(5, T=1.0)),  # b = 5: test_engine's too
])
def test_agrees_with_the_kernels_on_a_fine_grid(name: str, basis: ek.Basis) -> None:
    """Same conventions (lambda control-major, q0, parameters) as the RK4 map: on 4000 steps
    the two agree to RK4's error, O(h^4)."""
    P = ek.Problem(get(name), basis, q0=[0.1, -0.2, 0.3], steps=4000)
    c = np.random.default_rng(7).uniform(-1, 1, P.s)
    mo = motion(P, c)
    assert mo.exists
    np.testing.assert_allclose(P.kinematics(c), mo.y, rtol=0, atol=1e-9)
