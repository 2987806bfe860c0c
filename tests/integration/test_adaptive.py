"""The adaptive step: the same tolerance in a small fraction of the fixed-h iterations."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PAPER_LAMBDA0, PAPER_TARGETS

import endoik as ek
from endoik.models import unicycle_2r

TOL = 1e-6


def _check_pair(fixed: ek.SolveResult, adaptive: ek.SolveResult, fraction: float) -> None:
    assert fixed.converged and adaptive.converged
    assert adaptive.final_error <= max(fixed.final_error, TOL)
    assert adaptive.iterations <= fraction * fixed.iterations
    # every accepted step lowers the error norm, and h stays within (0, h_max]
    assert np.all(np.diff(adaptive.error_norms) < 0)
    assert 0 < adaptive.details["h_final"] <= adaptive.settings.step.h_max


@pytest.mark.parametrize("target", PAPER_TARGETS)
def test_paper_problems(chained: ek.Problem, target: tuple[float, float, float]) -> None:
    """Section 5.2's problems (kappa = 0.5, h = 0.1): the fixed step needs 150-190 iterations."""
    fixed = ek.solve(chained, target, PAPER_LAMBDA0, kappa=0.5, h=0.1, tol=TOL)
    adaptive = ek.solve(chained, target, PAPER_LAMBDA0, kappa=0.5, h=0.1, tol=TOL,
                        step="adaptive")
    assert 150 <= fixed.iterations <= 190
    _check_pair(fixed, adaptive, 0.12)
    np.testing.assert_allclose(chained.kinematics(adaptive.c), target, atol=TOL)


def test_adaptive_step_is_the_default_and_h_alone_is_the_paper(chained: ek.Problem) -> None:
    """Without options the step is adaptive; the paper's shorthand ``h=0.1`` alone is its
    iteration (17) with h = 0.1: e_{k+1} from e_k exactly."""
    res = ek.solve(chained, PAPER_TARGETS[2], PAPER_LAMBDA0)
    assert res.settings.step == ek.AdaptiveStep() and res.settings.inverse == ek.SRI(0.5)
    paper = ek.solve(chained, PAPER_TARGETS[2], PAPER_LAMBDA0, kappa=0.5, h=0.1)
    assert paper.settings.step == ek.FixedStep(0.1) and paper.settings.inverse == ek.SRI(0.5)
    assert res.converged and paper.converged and res.iterations < paper.iterations
    c = np.array(PAPER_LAMBDA0)
    for _ in range(3):
        y, J = chained.kinematics_and_jacobian(c)
        e = y - np.array(PAPER_TARGETS[2])
        c = c - 0.1 * J.T @ np.linalg.solve(0.5 * np.eye(3) + J @ J.T, e)
    short = ek.solve(chained, PAPER_TARGETS[2], PAPER_LAMBDA0, max_iter=3, h=0.1)
    np.testing.assert_allclose(short.c, c, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("target", PAPER_TARGETS)
def test_singular_start(chained: ek.Problem, target: tuple[float, float, float]) -> None:
    """lambda0 = 0 is singular (rank J = 2); the SRI still converges, fixed and adaptive."""
    J0 = chained.jacobian(np.zeros(4))
    assert np.linalg.matrix_rank(J0, tol=1e-9) == 2
    fixed = ek.solve(chained, target, np.zeros(4), tol=TOL, step="fixed")
    adaptive = ek.solve(chained, target, np.zeros(4), tol=TOL, step="adaptive")
    _check_pair(fixed, adaptive, 0.12)
    pinv = ek.solve(chained, target, np.zeros(4), inverse="pinv", step="adaptive")
    assert pinv.status == "singular"


def test_random_mobile_manipulator_targets() -> None:
    """Unicycle + 2R arm, 40 random targets (seeded): all converge, in a fraction of the
    iterations, never with a larger final error than the fixed step."""
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    rng = np.random.default_rng(2024)
    ang = rng.uniform(-np.pi, np.pi, 40)
    rad = rng.uniform(0.3, 3.0, 40)
    Y = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    fixed = ek.solve_many(pr, Y, tol=TOL, max_iter=5000, step="fixed")
    adaptive = ek.solve_many(pr, Y, tol=TOL, max_iter=5000, step="adaptive")
    assert np.all(fixed.converged) and np.all(adaptive.converged)
    assert np.all(adaptive.final_error <= np.maximum(fixed.final_error, TOL))
    assert np.median(adaptive.iterations) <= 0.15 * np.median(fixed.iterations)
    assert np.sum(adaptive.iterations) <= 0.25 * np.sum(fixed.iterations)
    for i in range(Y.shape[0]):
        assert np.linalg.norm(pr.kinematics(adaptive.c[i]) - Y[i]) <= TOL


def test_adaptive_backtracks_from_a_too_large_step(chained: ek.Problem) -> None:
    """From h = h_max = 1: a rejected trial halves h (one more evaluation than accepted steps
    plus the start), and every accepted step still lowers the error."""
    res = ek.solve(chained, (1.0, 1.0, 10.0), PAPER_LAMBDA0, h=1.0, step="adaptive")
    assert res.converged
    assert res.evaluations > res.iterations + 1
    assert np.all(np.diff(res.error_norms) < 0)
