"""Problems, bases, models and results pickle, and a problem solves the same after the trip:
in this process and in worker processes (what Dask, multiprocessing and joblib need)."""

from __future__ import annotations

import multiprocessing
import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER_ITERATIONS

import endoik as ek
from endoik.models import chained_form, get, planar_arm


def _trip(obj: object) -> object:
    return pickle.loads(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))


def _problems() -> dict[str, ek.Problem]:
    t = sp.Symbol("t")
    return {
        "chained form, the paper's basis": ek.Problem(
            chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)),
        "unicycle + 2R, Fourier, L2 metric with R and W": ek.Problem(
            get("unicycle-2r"), ek.Basis.fourier(1, T=2.0), steps=50, metric="L2",
            R=[[2.0, 0.5], [0.5, 1.0]], W=np.diag([1.0, 3.0])),
        "kinematic car, piecewise constant": ek.Problem(
            get("kinematic-car"), ek.Basis.piecewise_constant(3, T=2.0), steps=40),
        "planar 3R arm": ek.Problem(planar_arm([1, 1, 1])),
    }


_TARGETS = {"chained form, the paper's basis": [2.0, 3.0, 4.0],
            "unicycle + 2R, Fourier, L2 metric with R and W": [1.0, 1.0],
            "kinematic car, piecewise constant": [1.0, 0.5, 0.3],
            "planar 3R arm": [1.5, 1.0]}


@pytest.mark.parametrize("name", list(_TARGETS))
def test_an_unpickled_problem_solves_the_same_bit_for_bit(name: str) -> None:
    problem = _problems()[name]
    before = ek.solve(problem, _TARGETS[name])  # kernels loaded before the trip
    copy = _trip(problem)
    assert isinstance(copy, ek.Problem) and copy is not problem
    for key in ("tab1", "tab2", "tab4", "M", "Minv", "q0", "prm"):
        np.testing.assert_array_equal(getattr(copy, key), getattr(problem, key))
    after = ek.solve(copy, _TARGETS[name])
    assert before.status == after.status == ek.Status.CONVERGED
    assert after.iterations == before.iterations
    np.testing.assert_array_equal(after.c, before.c)
    np.testing.assert_array_equal(after.error_norms, before.error_norms)


def test_a_result_pickles_with_its_message_and_its_problem() -> None:
    problem = _problems()["unicycle + 2R, Fourier, L2 metric with R and W"]
    result = ek.solve(problem, [1.0, 1.0])
    copy = _trip(result)
    assert isinstance(copy, ek.SolveResult)
    assert copy.status == result.status
    assert copy.message == result.message  # deferred: written from the pickled arguments
    for key in ("c", "c0", "target", "error", "error_norms"):
        np.testing.assert_array_equal(getattr(copy, key), getattr(result, key))
    assert copy.details == result.details
    np.testing.assert_array_equal(copy.problem.kinematics(copy.c), problem.kinematics(result.c))


def test_a_constrained_result_and_a_batch_pickle() -> None:
    base = _problems()["unicycle + 2R, Fourier, L2 metric with R and W"]
    problem = ek.Problem(base.model, base.basis, steps=50, constraints=[ek.ControlBounds(-3, 3)])
    result = ek.solve(problem, [1.0, 1.0])
    assert result.converged
    copy = _trip(result)
    assert copy.status == result.status and copy.message == result.message
    np.testing.assert_array_equal(copy.c, result.c)
    assert len(copy.problem.constraints) == 1
    targets = np.array([[1.0, 1.0], [0.5, 1.2], [1.3, -0.4]])
    batch = ek.solve_many(base, targets)
    back = _trip(batch)
    assert isinstance(back, ek.BatchResult)
    np.testing.assert_array_equal(back.c, batch.c)
    assert list(back.status) == list(batch.status)
    assert back.messages == batch.messages


@pytest.mark.parametrize("basis", [
    ek.Basis.fourier(2, T=1.5), ek.Basis.legendre(3, T=2.0),
    ek.Basis.piecewise_constant(5, T=1.0),
    ek.Basis.from_functions(["1", "t", "exp(-t)"], t=sp.Symbol("t"), T=3.0)],
    ids=["fourier", "legendre", "piecewise", "functions"])
def test_every_kind_of_basis_pickles_to_the_same_values(basis: ek.Basis) -> None:
    copy = _trip(basis)
    assert (copy.kind, copy.size, copy.T, copy.order) == (basis.kind, basis.size, basis.T,
                                                          basis.order)
    assert copy.functions == basis.functions
    ts = np.random.default_rng(0).uniform(0.0, basis.T, 37)
    np.testing.assert_array_equal(copy.values(ts), basis.values(ts))


def test_a_model_pickles_after_its_points_were_made_numeric() -> None:
    model = get("unicycle-3r")
    q, x = np.array([0.3, -0.2, 0.7]), np.array([0.1, 0.4, -0.5])
    points = model.points_at(q, x)  # lambdified and kept: not picklable by itself
    copy = _trip(model)
    assert copy.structure_digest == model.structure_digest
    np.testing.assert_array_equal(copy.points_at(q, x), points)


@pytest.mark.slow
def test_problems_solve_in_worker_processes_as_here() -> None:
    """A fresh interpreter (spawn) unpickles the problem, loads its kernels from the cache and
    solves; the results come back pickled and equal the solves in this process."""
    problem = _problems()["chained form, the paper's basis"]
    targets = [np.array(y) for y in ([1.0, 1.0, 1.0], [-1.0, 1.0, -1.0], [2.0, 3.0, 4.0])]
    here = [ek.solve(problem, y, [0.1] * 4, kappa=0.5, h=0.1) for y in targets]
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        there = [pool.submit(ek.solve, problem, y, [0.1] * 4, kappa=0.5, h=0.1).result()
                 for y in targets]
    for a, b in zip(here, there, strict=True):
        assert b.status == a.status == ek.Status.CONVERGED
        assert b.iterations == a.iterations
        np.testing.assert_array_equal(b.c, a.c)
    # the paper's iteration counts (Section 5.2, measured and pinned in conftest)
    assert tuple(r.iterations for r in there) == PAPER_ITERATIONS


def test_a_flow_result_a_replay_and_a_trajectory_pickle() -> None:
    problem = _problems()["unicycle + 2R, Fourier, L2 metric with R and W"]
    flow = ek.solve_flow(problem, [1.0, 1.0])
    back = _trip(flow)
    assert back.status == flow.status and back.message == flow.message
    np.testing.assert_array_equal(back.c, flow.c)
    rep = ek.replay(problem, [1.0, 1.0], kappa=0.5, h=0.5, iterations=5)
    again = _trip(rep)
    assert type(again) is type(rep)
    np.testing.assert_array_equal(again.c, rep.c)
    traj = problem.trajectory(flow.c)
    moved = _trip(traj)
    for key in ("t", "q", "y", "u", "x"):
        np.testing.assert_array_equal(getattr(moved, key), getattr(traj, key))
