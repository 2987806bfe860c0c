"""Batch solves: ``solve_many`` equals ``solve`` row by row, bit for bit, on any thread count."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from conftest import PAPER_LAMBDA0, PAPER_TARGETS

import endoik as ek
from endoik.models import unicycle_2r


@pytest.fixture(scope="module")
def mobile() -> ek.Problem:
    return ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)


def _targets(P: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ang = rng.uniform(-np.pi, np.pi, P)
    rad = rng.uniform(0.5, 2.5, P)
    return np.c_[rad * np.cos(ang), rad * np.sin(ang)]


def _same_as_solve(pr: ek.Problem, Y: np.ndarray, C0: np.ndarray, **kw: object) -> None:
    batch = ek.solve_many(pr, Y, C0, record=True, **kw)
    assert len(batch) == Y.shape[0] and batch.error_norms is not None
    for i in range(Y.shape[0]):
        one = ek.solve(pr, Y[i], C0[i], **kw)
        assert batch.status[i] == one.status
        assert batch.iterations[i] == one.iterations
        assert batch.evaluations[i] == one.evaluations
        np.testing.assert_array_equal(batch.c[i], one.c)
        assert batch.final_error[i] == one.final_error
        np.testing.assert_array_equal(batch.discretisation_error[i], one.discretisation_error)
        assert batch.messages[i] == one.message  # written when read, from the same facts
        it = one.iterations
        np.testing.assert_array_equal(batch.error_norms[i, : it + 1], one.error_norms)
        assert np.all(np.isnan(batch.error_norms[i, it + 1:]))


@pytest.mark.parametrize("step", ["fixed", "adaptive"])
def test_paper_problems_bit_for_bit(chained: ek.Problem, step: str) -> None:
    Y = np.array(PAPER_TARGETS)
    C0 = np.array([PAPER_LAMBDA0, (0.0, 0.0, 0.0, 0.0), (0.3, -0.2, 0.5, 0.1)])
    _same_as_solve(chained, Y, C0, step=step, max_iter=400)


@pytest.mark.parametrize("step", ["fixed", "adaptive"])
def test_mobile_manipulator_bit_for_bit(mobile: ek.Problem, step: str) -> None:
    Y = _targets(12, seed=2)
    C0 = np.random.default_rng(4).uniform(-0.5, 0.5, (12, mobile.s))
    _same_as_solve(mobile, Y, C0, step=step, max_iter=300, kappa=0.2)


def test_iteration_limit_and_statuses(chained: ek.Problem) -> None:
    """Rows that stop at the iteration limit report it, as solve does."""
    Y = np.array(PAPER_TARGETS)
    C0 = np.tile(PAPER_LAMBDA0, (3, 1))
    _same_as_solve(chained, Y, C0, max_iter=20, step="fixed")
    batch = ek.solve_many(chained, Y, PAPER_LAMBDA0, max_iter=20, step="fixed")
    assert list(batch.status) == ["max_iter"] * 3
    assert np.all(batch.iterations == 20)


def test_one_start_for_all_and_thread_count(mobile: ek.Problem) -> None:
    """One start broadcast to every row; one thread and all threads give identical arrays."""
    Y = _targets(16, seed=9)
    every = ek.solve_many(mobile, Y, np.full(mobile.s, 0.1), step="adaptive")
    default = ek.solve_many(mobile, Y, step="adaptive")
    np.testing.assert_array_equal(every.c, default.c)
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = ek.solve_many(mobile, Y, step="adaptive")
    finally:
        numba.set_num_threads(before)
    np.testing.assert_array_equal(single.c, every.c)
    np.testing.assert_array_equal(single.iterations, every.iterations)
    np.testing.assert_array_equal(single.final_error, every.final_error)
    assert np.all(every.converged)
    for i in range(len(every)):
        np.testing.assert_allclose(mobile.kinematics(every.c[i]), Y[i], atol=1e-6)


def test_results_copied_with_their_messages(mobile: ek.Problem) -> None:
    """Messages are written when first read; results copied before that keep them."""
    import copy

    Y = _targets(3, seed=5)
    batch = ek.solve_many(mobile, Y, max_iter=5)
    one = ek.solve(mobile, Y[0], max_iter=5)
    batch2, one2 = copy.deepcopy(batch), copy.copy(one)
    assert one2.message == one.message and "iteration limit" in one.message
    assert batch2.messages == batch.messages and len(batch.messages) == 3
    assert one2.final_error == one.final_error and str(one2.status) == "max_iter"


def test_a_constrained_problem_is_solved_row_by_row(mobile: ek.Problem) -> None:
    """A problem with constraints (a robot's problem carries its limits by default) is solved
    row by row, each row equal to solve; a batch of motions timed each to its own horizon
    (T="auto") is refused."""
    bounded = ek.Problem(mobile.model, mobile.basis, steps=50,
                         constraints=[ek.ControlBounds(-2.0, 2.0)])
    Y = _targets(3, seed=5)
    C0 = np.random.default_rng(6).uniform(-0.5, 0.5, (3, bounded.s))
    _same_as_solve(bounded, Y, C0, max_iter=300)
    timed = ek.Problem(ek.models.get("ur5-car"), T="auto")
    with pytest.raises(ek.InvalidInputError, match="a problem of a fixed horizon"):
        ek.solve_many(timed, np.tile(np.eye(4), (2, 1, 1)))
