"""The iteration (17) and the flow (16) on the paper's problems and the catalogue."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PAPER_E0, PAPER_ITERATIONS, PAPER_LAMBDA0, PAPER_TARGETS

import endoik as ek
from endoik.io.export import save_result
from endoik.models import unicycle_2r, unicycle_3r


@pytest.mark.parametrize(("target", "e0", "iterations"),
                         list(zip(PAPER_TARGETS, PAPER_E0, PAPER_ITERATIONS, strict=True)))
def test_paper_problems(chained, target, e0, iterations):
    res = ek.solve(chained, target, PAPER_LAMBDA0, kappa=0.5, h=0.1)
    assert round(res.error_norms[0], 6) == e0
    assert res.converged and res.status == "converged"
    assert res.final_error <= 1e-6
    assert np.linalg.norm(chained.kinematics(res.c) - np.array(target)) <= 1e-6
    # the fixed-h SRI iteration contracts the error at every step on these problems
    assert np.all(np.diff(res.error_norms) < 0)
    assert res.error_norms.shape == (res.iterations + 1,)
    assert res.iterations == iterations


def test_iteration_is_equation_17(chained):
    """Replay the first steps in NumPy: c <- c - h J*(kappa I + D)^-1 e."""
    res = ek.solve(chained, (2, 3, 4), PAPER_LAMBDA0, max_iter=3, step="fixed")
    c = np.array(PAPER_LAMBDA0)
    for _ in range(3):
        y, J = chained.kinematics_and_jacobian(c)
        c = c - 0.1 * ek.inverses.sri(J, 0.5) @ (y - [2, 3, 4])
    np.testing.assert_allclose(res.c, c, rtol=1e-13)
    assert res.status == "max_iter" and not res.converged and "raise `max_iter`" in res.message


@pytest.mark.parametrize("target", PAPER_TARGETS)
def test_singular_start_converges_with_sri(chained, target):
    """Remark 1: lambda0 = 0 is singular (rank J = 2), yet the SRI iteration converges."""
    assert np.linalg.matrix_rank(chained.jacobian(np.zeros(4))) == 2
    res = ek.solve(chained, target, np.zeros(4))
    assert res.converged
    pinv = ek.solve(chained, target, np.zeros(4), inverse="pinv")
    assert pinv.status == "singular" and "SRI(kappa)" in pinv.message


@pytest.mark.parametrize("factory", [unicycle_2r, unicycle_3r])
def test_mobile_manipulators_reach_random_targets(factory):
    pr = ek.Problem(factory(), ek.Basis.fourier(1, T=1.0), steps=100)
    rng = np.random.default_rng(7)
    c0 = pr.default_start()
    for _ in range(50):
        target = pr.kinematics(rng.uniform(-1, 1, pr.s))
        res = ek.solve(pr, target, c0, h=0.5, max_iter=5000)
        assert res.converged, res.message
        assert np.linalg.norm(pr.kinematics(res.c) - target) <= 1e-6


def test_stationary_arm(arm3r):
    res = ek.solve(arm3r, (1.5, 1.2), [0.3, 0.4, 0.5], h=0.5)
    assert res.converged
    x1, x12, x123 = np.cumsum(res.c)
    np.testing.assert_allclose([np.cos(x1) + np.cos(x12) + np.cos(x123),
                                np.sin(x1) + np.sin(x12) + np.sin(x123)], [1.5, 1.2], atol=1e-6)


def test_unreachable_target_stalls_within_bounded_iterations(arm3r):
    """The 3R arm stretched toward a target at distance 5 (reach 3): a stationary point of
    ||e||^2, reported as stalled long before max_iter, with the closest point reached."""
    res = ek.solve(arm3r, (5.0, 0.0), [0.3, 0.4, 0.5], max_iter=20_000)
    assert not res.converged and res.status == "stalled"
    assert res.iterations < 500
    assert res.final_error == pytest.approx(2.0, abs=1e-6)
    assert "out of reach" in res.message and "closest point reached" in res.message
    assert "max_iter" not in res.message
    adaptive = ek.solve(arm3r, (5.0, 0.0), [0.3, 0.4, 0.5], step="adaptive", max_iter=20_000)
    assert adaptive.status == "stalled" and "local minimum" in adaptive.message
    assert adaptive.details["curvature"] > 0.0


def test_a_transient_rise_is_not_a_stall():
    """Transpose with a large fixed step: ||e|| falls to 0.024, rises to 0.066 over a hundred
    iterations and then converges; the best error improves, so this is no stall."""
    arm = ek.Problem(ek.models.planar_arm([1.062, 0.667, 1.092]))
    res = ek.solve(arm, [0.4253078716608135, 0.7021335623622877], [0.3428, 0.222, -0.3799],
                   inverse=ek.Transpose(), step=ek.FixedStep(h=0.5), tol=1e-10, max_iter=2000)
    assert res.converged, res.message


def test_singular_start_in_the_null_space_is_a_saddle_not_a_stall(chained):
    """lambda = 0 with e in the null space of J': J* e = 0 and the SRI step is 0, but the
    Hessian of ||e||^2 has a direction of negative curvature there (a saddle): the iteration
    leaves it along that direction instead of stopping with ``stalled``."""
    res = ek.solve(chained, (0.0, 0.0, 1.0), np.zeros(4), max_iter=300)
    assert res.status != "stalled" and res.iterations > 0
    assert res.final_error < 0.5


def test_cycling_fixed_step_is_broken_by_a_smaller_step(arm3r):
    """h = 1 cycles about the closest point of an unreachable target; halving the step
    breaks the cycle, and the stop is then a local minimum (not max_iter)."""
    res = ek.solve(arm3r, (5.0, 0.0), [0.3, 0.4, 0.5], h=1.0, max_iter=20_000)
    assert res.status == "stalled" and res.iterations < 3000
    assert "local minimum" in res.message and res.details["h_final"] < 1.0
    assert res.final_error == pytest.approx(2.0, abs=1e-6)


def test_divergence_is_reported(chained):
    res = ek.solve(chained, (2, 3, 4), PAPER_LAMBDA0, inverse="transpose", h=5.0, max_iter=1000)
    assert res.status == "diverged" and "lower `h`" in res.message


def test_transpose_and_pinv_converge(chained):
    assert ek.solve(chained, (1, 1, 1), PAPER_LAMBDA0, inverse="pinv", h=0.5).converged
    assert ek.solve(chained, (1, 1, 1), PAPER_LAMBDA0, inverse="transpose", h=0.01,
                    max_iter=50_000).converged


def test_flow_16_converges_to_a_solution(chained):
    res = ek.solve_flow(chained, (2, 3, 4), PAPER_LAMBDA0, kappa=0.5)
    assert res.converged and res.final_error <= 1e-6
    short = ek.solve_flow(chained, (2, 3, 4), PAPER_LAMBDA0, theta_max=0.5)
    assert short.status == "horizon" and not short.converged


def test_result_json_round_trip(chained, tmp_path):
    res = ek.solve(chained, (1, 1, 1), PAPER_LAMBDA0)
    path = tmp_path / "r.json"
    save_result(res, path)
    data = json.loads(path.read_text())
    assert data["status"] == "converged" and data["iterations"] == res.iterations
    np.testing.assert_array_equal(data["c"], res.c)
    assert data["settings"]["inverse"] == {"name": "sri", "kappa": 0.5}
    assert data["problem"]["metric"] == "coefficients"
    assert len(data["trajectory"]["t"]) == 201
    assert len(data["error_norms"]) == res.iterations + 1
    assert data["discretisation_error"] == res.discretisation_error < 1e-8
    assert str(res).startswith("SolveResult(status='converged'")


def test_solver_settings_are_checked(chained):
    with pytest.raises(ek.InvalidInputError, match="h: expected a number in \\(0.0, inf\\]"):
        ek.solve(chained, (1, 1, 1), h=0.0)
    with pytest.raises(ek.InvalidInputError, match="kappa: expected 0 or None"):
        ek.solve(chained, (1, 1, 1), inverse="pinv", kappa=0.5)
    with pytest.raises(ek.ChoiceError, match="inverse: expected one of"):
        ek.solve(chained, (1, 1, 1), inverse="newton")
    with pytest.raises(ek.ShapeError, match="target: expected length 3"):
        ek.solve(chained, (1, 1))
    with pytest.raises(ek.InvalidInputError, match="tol: expected"):
        ek.solve(chained, (1, 1, 1), tol=-1.0)
    with pytest.raises(TypeError):
        ek.solve(chained, (1, 1, 1), kapa=0.5)


def test_compiled_loop_is_called_directly_with_its_own_types(chained):
    """After its first call, the loop's compiled function is called without Numba's dispatcher;
    a target of any other layout (unaligned, byte-swapped, strided) is copied to the one type
    first, so it gives the same numbers and no second compile."""
    target = np.array(PAPER_TARGETS[2], dtype=float)
    ref = ek.solve(chained, target, PAPER_LAMBDA0, step="fixed")
    ek.solve(chained, target, PAPER_LAMBDA0, step="fixed")
    assert type(chained.engine._loop_args[0]) is type(len)  # the compiled entry point
    raw = np.zeros(8 * 3 + 1, dtype=np.uint8)
    unaligned = raw[1:].view(np.float64)
    unaligned[:] = target
    assert not unaligned.flags.aligned
    for t in (unaligned, target.astype(">f8"), np.repeat(target, 2)[::2], list(target)):
        res = ek.solve(chained, t, PAPER_LAMBDA0, step="fixed")
        assert res.iterations == ref.iterations == 155
        assert np.array_equal(res.c, ref.c)
    assert len(chained.engine.module.solve_loop.signatures) == 1


def test_kernels_compile_once_whatever_the_arrays(chained):
    """Read-only and strided inputs, a time limit and a batch reach the compiled loop, the
    re-check and the kinematics with the one argument type each (a second type would make
    Numba compile the kernel again, seconds per kernel)."""
    target = np.array(PAPER_TARGETS[0], dtype=float)
    ek.solve(chained, target, PAPER_LAMBDA0)
    frozen = target.copy()
    frozen.setflags(write=False)
    strided = np.repeat(target, 2)[::2]
    start = np.array(PAPER_LAMBDA0, dtype=float)
    start.setflags(write=False)
    ek.solve(chained, frozen, start)
    ek.solve(chained, strided, start, time_limit=5.0)
    ek.solve_many(chained, np.vstack([frozen, strided]), start)
    chained.kinematics(start)
    chained.kinematics_and_jacobian(start)
    module = chained.engine.module
    for kernel in (module.solve_loop, module.recheck, module.forward, module.solve_batch):
        assert len(kernel.signatures) == 1, kernel.__name__
