"""The between-sample margin of the constraints on the motion is a bound, not an estimate.

Thin keep-out discs (radius 1.6e-4 to 2.7e-3) centred between two samples of the check grid on
the motion, and a narrow control pulse that no RK4 stage time sees: the values that
``converged`` relies on bound the constraint along the motion integrated by SciPy (DOP853,
dense output), and a pulse that lifts a bounded state over its bound is never ``converged``.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import endoik as ek
from endoik.constraints import Obstacle, StateBounds, bind, interval_maxima
from endoik.models import unicycle, unicycle_2r
from endoik.solver.constrained import solve_constrained

RADII = (1.6e-4, 5e-4, 1e-3, 2.7e-3)


def _dense(pr: ek.Problem, c: np.ndarray, pieces: list[tuple[float, float, float]]) -> object:
    """The motion of ``c`` by DOP853 (rtol 1e-12) from SymPy's G and basis, as a callable of
    t; ``pieces`` (t0, t1, max_step) cover [0, T]."""
    model = pr.model
    lam, _ = pr.split(c)
    tt = sp.Symbol("t", real=True)
    funcs = [f.subs({f.free_symbols.pop(): tt}) if f.free_symbols else f
             for f in pr.basis.functions]
    phi = sp.lambdify(tt, funcs, "numpy")
    Gf = sp.lambdify(list(model.q), model.G.subs(model.params), "numpy")
    L = lam.reshape(pr.m, pr.b)
    q = np.array(pr.q0, dtype=float)
    sols = []
    for t0, t1, hmax in pieces:
        sol = solve_ivp(lambda t, y: np.asarray(Gf(*y), float) @ (L @ np.array(phi(t), float)
                                                                    .reshape(-1)),
                        (t0, t1), q, dense_output=True, rtol=1e-12, atol=1e-13,
                        method="DOP853", max_step=hmax)
        assert sol.success
        sols.append((t0, t1, sol.sol))
        q = sol.y[:, -1]

    def at(ts: np.ndarray) -> np.ndarray:
        out = np.empty((ts.size, pr.n))
        for t0, t1, fn in sols:
            sel = (ts >= t0) & (ts <= t1)
            if sel.any():
                out[sel] = fn(ts[sel]).T
        return out
    return at


@pytest.fixture(scope="module")
def unicycle_path() -> tuple[ek.Problem, np.ndarray]:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    free = solve_constrained(pr, (2.0, 0.0), constraints=[], h=0.5, kappa=0.05)
    assert free.status == ek.Status.CONVERGED
    return pr, free.c


@pytest.mark.parametrize("factor", [1, 10])
def test_thin_discs_between_samples_are_seen(unicycle_path: tuple[ek.Problem, np.ndarray],
                                             factor: int) -> None:
    """A disc centred on the true path midway between two check samples: the reported value
    of ``r - ||p - center||`` is at least its true maximum (about r, through the centre); on
    the RK4 grid (factor 1) both samples lie outside every one of these discs."""
    pr, c = unicycle_path
    bc0 = bind(pr, [StateBounds("theta", -10, 10)], factor=factor)
    t = bc0.motion(c, sensitivities=False).t
    motion = _dense(pr, c, [(0.0, pr.T, 1e-3)])
    for r, frac in zip(RADII, (0.3, 0.45, 0.62, 0.8), strict=True):
        j = int(frac * (t.size - 1))
        tm = 0.5 * (t[j] + t[j + 1])
        center = tuple(motion(np.array([tm]))[0, :2])
        bc = bind(pr, [Obstacle(center, r)], factor=factor)
        mo = bc.motion(c, sensitivities=False)
        outside = np.hypot(mo.q[j:j + 2, 0] - center[0], mo.q[j:j + 2, 1] - center[1]) > r
        assert outside.all() or factor > 1
        ts = np.linspace(t[j], t[j + 1], 20001)
        q = motion(ts)
        true = float(np.max(r - np.hypot(q[:, 0] - center[0], q[:, 1] - center[1])))
        assert true > 0.99 * r  # the true path runs through the disc
        vals, _ = bc.check(c)
        assert vals[0] >= true - 1e-9


@pytest.mark.parametrize("r", RADII)
def test_thin_disc_solves_end_clear_or_honest(unicycle_path: tuple[ek.Problem, np.ndarray],
                                              r: float) -> None:
    """A thin disc through the unconstrained path: a converged solve's true motion (DOP853)
    stays clear of it at every one of 200,001 times; any other status says so."""
    pr, c = unicycle_path
    motion = _dense(pr, c, [(0.0, pr.T, 1e-3)])
    t = np.linspace(0.0, pr.T, 10 * pr.steps + 1)
    j = int(RADII.index(r) * 60 + 170)
    center = tuple(motion(np.array([0.5 * (t[j] + t[j + 1])]))[0, :2])
    res = solve_constrained(pr, (2.0, 0.0), constraints=[Obstacle(center, r)], h=0.5,
                            kappa=0.05)
    q = _dense(pr, res.c, [(0.0, pr.T, 1e-3)])(np.linspace(0.0, pr.T, 200001))
    clear = float(np.min(np.hypot(q[:, 0] - center[0], q[:, 1] - center[1]))) >= r
    assert (res.status == ek.Status.CONVERGED) <= clear
    if res.status != ek.Status.CONVERGED:
        assert res.message and res.status.value in res.message


def test_interval_maxima_bound_the_basis() -> None:
    """Per check interval, the bound on max |phi_j| is at least the dense maximum."""
    t = np.linspace(0.0, 1.0, 21)
    for basis in (ek.Basis.fourier(3, T=1.0), ek.Basis.legendre(4, T=1.0),
                  ek.Basis.piecewise_constant(7, T=1.0)):
        Phi = interval_maxima(basis, t)
        for k in range(t.size - 1):
            ts = np.linspace(t[k], t[k + 1], 2001)
            dense = np.abs(basis.values(ts)).max(axis=0)
            assert np.all(Phi[k] >= dense - 1e-12)


def test_narrow_pulse_is_not_converged_over_a_state_bound() -> None:
    """A control pulse of width 5e-5 between RK4 stage times lifts theta by 0.8 and lowers it
    again; the RK4 grids see none of it. With |theta| <= 0.5, the solve must not say
    ``converged``: its true motion (DOP853, steps below the pulse's width there) exceeds
    the bound."""
    t = sp.Symbol("t")
    a, w = 0.50055, 5e-5
    bump = -(t - a) / w ** 2 * sp.exp(-(t - a) ** 2 / (2 * w ** 2))
    pr = ek.Problem(unicycle(), ek.Basis.from_functions([1, t, bump], t=t, T=1.0), steps=20)
    c_true = np.array([1.0, 0.2, 0.0, 0.3, 0.1, 0.8])
    target = pr.kinematics(c_true)
    c0 = c_true + np.array([0.05, -0.05, 0.0, 0.02, 0.03, 0.0])
    res = solve_constrained(pr, target, c0, constraints=[StateBounds("theta", -0.5, 0.5)])
    motion = _dense(pr, res.c, [(0.0, a - 40 * w, 1e-3), (a - 40 * w, a + 40 * w, w / 20),
                                (a + 40 * w, 1.0, 1e-3)])
    theta = motion(np.linspace(a - 40 * w, a + 40 * w, 4001))[:, 2]
    assert np.abs(theta).max() > 0.5
    assert res.status != ek.Status.CONVERGED
    assert "theta(t) <= 0.5" in res.message
