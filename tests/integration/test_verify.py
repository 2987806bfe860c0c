"""Verified convergence: a converged result's motion, integrated independently, reaches the target.

Every check here integrates the returned controls with :mod:`motion` (SciPy's DOP853 on the
model's SymPy expressions, piece by piece at the jumps of a piecewise-constant basis), never
with endoik's kernels.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER_ITERATIONS, PAPER_LAMBDA0, PAPER_TARGETS, paper_basis
from motion import motion

import endoik as ek
from endoik.models import chained_form, get


def _true_error(res: ek.SolveResult) -> float:
    mo = motion(res.problem, res.c)
    assert mo.exists, mo.reason
    return float(np.linalg.norm(mo.y - res.target))


@pytest.mark.parametrize(("pieces", "steps"), [(7, 210), (5, 200), (3, 200), (7, 200)])
def test_piecewise_bases_reach_the_target(pieces: int, steps: int,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """The review's cases: unicycle-2R with piecewise-constant controls, target (1.2, 0.9)."""
    monkeypatch.setenv("ENDOIK_SPECIALISE", "0")  # one module for the three basis sizes
    pr = ek.Problem(get("unicycle-2r"), ek.Basis.piecewise_constant(pieces, T=1.0), steps=steps)
    assert pr.steps % pieces == 0 and pr.steps >= steps
    res = ek.solve(pr, (1.2, 0.9))
    assert res.converged, res.message
    assert _true_error(res) <= 1e-6


@pytest.mark.parametrize(("pieces", "steps"), [(5, 200), (7, 210), (7, 203), (3, 201)])
def test_piecewise_stages_lie_in_their_piece(pieces: int, steps: int) -> None:
    """Step k lies in piece (k P) // N exactly; at a jump the right limit starts the piece."""
    pr = ek.Problem(get("unicycle"), ek.Basis.piecewise_constant(pieces, T=1.0), steps=steps)
    N = pr.steps
    want = (np.arange(N) * pieces) // N
    for tab in (pr.tab1, pr.tab2, pr.tab4):
        np.testing.assert_array_equal(np.argmax(tab, axis=1), want)
        np.testing.assert_array_equal(tab.sum(axis=1), 1.0)
    jumps = np.arange(1, pieces) * (1.0 / pieces)
    np.testing.assert_array_equal(np.argmax(pr.basis.values(jumps), axis=1), np.arange(1, pieces))
    np.testing.assert_array_equal(np.argmax(pr.basis.values(jumps, side="left"), axis=1),
                                  np.arange(pieces - 1))


def test_coarse_grid_is_refined_until_the_motion_reaches_the_target() -> None:
    """The paper's problem 3 on 8 RK4 steps: the grid alone misses by 1.6e-4."""
    pr = ek.Problem(chained_form(), paper_basis(), steps=8)
    res = ek.solve(pr, PAPER_TARGETS[2], PAPER_LAMBDA0, kappa=0.5, h=0.1)
    assert res.converged, res.message
    assert res.steps > 8 and res.refinements >= 1
    assert res.final_error + res.discretisation_error <= 1e-6
    assert _true_error(res) <= 1e-6
    unverified = ek.solve(pr, PAPER_TARGETS[2], PAPER_LAMBDA0, kappa=0.5, h=0.1, verify=False)
    assert unverified.converged and _true_error(unverified) > 1e-5


@pytest.mark.parametrize(("target", "iterations"),
                         list(zip(PAPER_TARGETS, PAPER_ITERATIONS, strict=True)))
def test_verification_keeps_the_paper_iteration_counts(chained: ek.Problem, target: tuple,
                                                       iterations: int) -> None:
    res = ek.solve(chained, target, PAPER_LAMBDA0, kappa=0.5, h=0.1)
    assert res.converged and res.iterations == iterations and res.refinements == 0
    assert 0 < res.discretisation_error < 1e-8
    assert _true_error(res) <= 1e-6


@pytest.mark.parametrize("tol", [1e-8, 1e-10, 1e-12])
def test_tolerance_below_the_grid_accuracy(tol: float) -> None:
    pr = ek.Problem(get("unicycle-2r"), ek.Basis.fourier(1, T=1.0), steps=20)
    res = ek.solve(pr, (0.8, 1.1), tol=tol, max_iter=2000, h=0.5)
    assert res.converged, res.message
    assert res.steps > 20
    assert _true_error(res) <= tol


def test_a_pole_inside_the_horizon_is_never_converged() -> None:
    """The kinematic car steering through phi = pi/2, where tan(phi) has a pole."""
    pr = ek.Problem(get("kinematic-car"), ek.Basis.fourier(1, T=1.0))
    res = ek.solve(pr, [-0.1283, -0.7879, -1.3922], kappa=0.5, h=0.5)
    assert not res.converged
    assert res.status in ("discretisation", "non_finite", "singular", "stalled")
    if res.status == "discretisation":
        assert "pole" in res.message


def test_a_motion_that_ceases_to_exist_is_never_converged() -> None:
    """``q1' = u1 / q1`` from q1(0) = 1 with u1 = -3 ceases to exist at t = 1/6; RK4 steps
    over the pole and gives K(-3) = 1.569."""
    q1, u1 = sp.symbols("q1 u1")
    pr = ek.Problem(ek.Model(q=[q1], u=[u1], x=[], G=[[1 / q1]], k=[q1]),
                    ek.Basis.fourier(0, T=1.0), q0=[1.0])
    y_grid = pr.kinematics([-3.0])
    assert np.isfinite(y_grid).all() and not motion(pr, [-3.0]).exists
    res = ek.solve(pr, y_grid, [-3.0])
    assert not res.converged
    assert res.discretisation_error > 1e-3


def test_basis_with_a_pole_inside_the_horizon_is_refused() -> None:
    t = sp.Symbol("t")
    with pytest.raises(ek.ModelError, match="not continuous on"):
        ek.Basis.from_functions(["1/(t-0.123456789)"], t=t, T=1.0)


def test_basis_built_directly_is_checked() -> None:
    with pytest.raises(ek.InvalidInputError, match="Basis.fourier"):
        ek.Basis("fourier", 1, 3)
    with pytest.raises(ek.ChoiceError, match="kind"):
        ek.Basis("wavelet", 1.0, 3)


def test_batch_rows_refined_as_solve_refines_them() -> None:
    pr = ek.Problem(chained_form(), paper_basis(), steps=8)
    batch = ek.solve_many(pr, PAPER_TARGETS, PAPER_LAMBDA0)
    for i, target in enumerate(PAPER_TARGETS):
        one = ek.solve(pr, target, PAPER_LAMBDA0)
        assert batch.status[i] == one.status == "converged"
        assert batch.c[i].tobytes() == one.c.tobytes()
        assert batch.iterations[i] == one.iterations
        assert batch.discretisation_error[i] == one.discretisation_error
        assert _true_error(one) <= 1e-6
