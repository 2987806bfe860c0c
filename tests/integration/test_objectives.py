"""Minimum-norm motions: the closed form of the paper's chained form and CasADi + IPOPT.

For the chained form with the basis {1, sin t}, T = 2 pi, q0 = 0 (Section 5.2),
``K(lambda) = 2 pi (l1, l3, pi l1 l3 - l2 l3 + l1 l4)``. A solution has ``l1 = y1 / 2 pi = a``,
``l3 = y2 / 2 pi = b`` and ``n'(l2, l4) = d`` with ``n = (-b, a)``, ``d = y3 / 2 pi - pi a b``,
so the minimiser of ``||lambda - r||_W^2`` is the W-projection of ``r`` onto that line
(closed form below); for W = I and r = 0, ``(l2, l4) = d (-b, a) / (a^2 + b^2)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from conftest import PAPER_TARGETS

import endoik as ek
from endoik.constraints import ControlBounds, JointLimits, StateBounds
from endoik.errors import InvalidInputError, ShapeError
from endoik.models import chained_form
from endoik.solver.constrained import solve_constrained
from endoik.solver.objectives import MinNorm, objective_from_dict


def min_norm_closed_form(y: tuple[float, ...], ref: np.ndarray | None = None,
                         W: np.ndarray | None = None) -> np.ndarray:
    """argmin ||lambda - ref||_W^2 s.t. K(lambda) = y, from the closed-form K."""
    ref = np.zeros(4) if ref is None else np.asarray(ref, dtype=float)
    W = np.eye(4) if W is None else np.asarray(W, dtype=float)
    a, b = y[0] / (2 * np.pi), y[1] / (2 * np.pi)
    d = y[2] / (2 * np.pi) - np.pi * a * b
    fixed, free = [0, 2], [1, 3]
    f = np.array([a, b])
    Wuu, Wuf = W[np.ix_(free, free)], W[np.ix_(free, fixed)]
    n = np.array([-b, a])
    u0 = ref[free] - np.linalg.solve(Wuu, Wuf @ (f - ref[fixed]))
    Winv_n = np.linalg.solve(Wuu, n)
    u = u0 + Winv_n * (d - n @ u0) / (n @ Winv_n)
    return np.array([a, u[0], b, u[1]])


def _status(res: object) -> str:
    return str(getattr(res.status, "value", res.status))  # type: ignore[attr-defined]


@pytest.mark.parametrize("target", PAPER_TARGETS)
def test_min_norm_matches_the_closed_form(chained: ek.Problem, target: tuple) -> None:
    """The paper's three problems: the minimum-norm solution to 1e-6 (it lands ~1e-10)."""
    res = solve_constrained(chained, target, objective=MinNorm(tol=1e-10), tol=1e-8)
    assert _status(res) == "converged"
    np.testing.assert_allclose(res.c, min_norm_closed_form(target), rtol=0, atol=1e-6)
    assert res.objective_value == pytest.approx(float(res.c @ res.c), rel=1e-12)


def test_min_norm_with_reference_and_weight(chained: ek.Problem) -> None:
    ref = np.array([0.1, -0.3, 0.2, 0.4])
    W = np.diag([1.0, 2.0, 3.0, 0.5]) + 0.1 * (np.ones((4, 4)) - np.eye(4))
    res = solve_constrained(chained, (2.0, 3.0, 4.0), objective=MinNorm(ref, W, tol=1e-10),
                            tol=1e-8, step="adaptive", h=1.0)
    assert _status(res) == "converged"
    np.testing.assert_allclose(res.c, min_norm_closed_form((2.0, 3.0, 4.0), ref, W), rtol=0,
                               atol=1e-6)


def test_min_norm_in_the_l2_metric_uses_the_gram_matrix() -> None:
    """metric='L2': M = diag(2 pi, pi, 2 pi, pi) (the Gram matrix of {1, sin t}); the weight
    defaults to M."""
    t = sp.Symbol("t")
    pr = ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi),
                    metric="L2")
    np.testing.assert_allclose(pr.M, np.diag([2 * np.pi, np.pi, 2 * np.pi, np.pi]), atol=1e-9)
    res = solve_constrained(pr, (-1.0, 1.0, -1.0), objective=MinNorm(tol=1e-10), tol=1e-8,
                            step="adaptive", h=1.0)
    assert _status(res) == "converged"
    np.testing.assert_allclose(res.c, min_norm_closed_form((-1.0, 1.0, -1.0), None, pr.M),
                               rtol=0, atol=1e-6)


def _peer():
    pytest.importorskip("casadi")
    from nlp_peer import CasadiNLP

    return CasadiNLP


def test_min_norm_matches_ipopt_on_the_same_nlp(chained: ek.Problem) -> None:
    """CasADi + IPOPT on min ||lambda||^2 s.t. K_RK4(lambda) = y_d (the same discrete map)."""
    nlp = _peer()(chained, [])
    for target in PAPER_TARGETS:
        c_ip, info = nlp.solve(target, np.full(4, 0.1))
        assert info["success"]
        res = solve_constrained(chained, target, objective=MinNorm(tol=1e-10), tol=1e-8,
                                step="adaptive", h=1.0)
        np.testing.assert_allclose(res.c, c_ip, rtol=0, atol=1e-6)


def test_constrained_min_norm_matches_ipopt(chained: ek.Problem, arm3r: ek.Problem) -> None:
    """With a bound active the minimum-norm solution moves; IPOPT finds the same one:
    |u| <= 0.6 at (2, 3, 4); q3(t) <= 4 at (2, 3, 4) (active at t = T with the target; 50 RK4
    steps, since IPOPT takes over a thousand iterations on 200);
    the 3R arm with x <= 1.2 (c_ref = 0.1)."""
    CasadiNLP = _peer()
    coarse = ek.Problem(chained.model, chained.basis, steps=50)
    cases = [(chained, (2.0, 3.0, 4.0), [ControlBounds(-0.6, 0.6)], None, 1e-8),
             (coarse, (2.0, 3.0, 4.0), [StateBounds("q3", upper=4.0)], None, 1e-6),
             (arm3r, (1.0, 1.5), [JointLimits(-0.3, 1.2)], np.full(3, 0.1), 1e-8)]
    for pr, target, cons, ref, tol in cases:
        c_ip, info = CasadiNLP(pr, cons, ref=ref).solve(target, np.full(pr.s, 0.1))
        assert info["success"]
        res = solve_constrained(pr, target, constraints=cons, objective=MinNorm(ref, tol=1e-10),
                                tol=tol, step="adaptive", h=1.0)
        assert _status(res) == "converged"
        assert res.binding
        # the margin that keeps u below its bound between samples shifts it by ~1e-7
        np.testing.assert_allclose(res.c, c_ip, rtol=0, atol=1e-6)
    free = min_norm_closed_form((2.0, 3.0, 4.0))
    assert 0.477 + abs(free[3]) > 0.6  # the free minimum-norm u2 exceeds the bound


def test_objective_from_a_problem_file_and_bad_input() -> None:
    assert objective_from_dict("min-norm") == MinNorm()
    assert objective_from_dict({"kind": "min-norm", "ref": [0, 1], "rate": 0.5}) == \
        MinNorm(ref=[0, 1], rate=0.5)
    assert objective_from_dict(None) is None
    assert objective_from_dict("none") is None
    with pytest.raises(InvalidInputError, match="objective.kind"):
        objective_from_dict({"kind": "max-speed"})
    with pytest.raises(InvalidInputError, match="key 'gain'"):
        objective_from_dict({"kind": "min-norm", "gain": 1})
    with pytest.raises(InvalidInputError, match="MinNorm.weight"):
        MinNorm(weight=[[1, 2], [2, 1]])
    with pytest.raises(InvalidInputError, match="MinNorm.rate"):
        MinNorm(rate=0.0)
    t = sp.Symbol("t")
    pr = ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi))
    with pytest.raises(ShapeError, match="MinNorm.ref"):
        MinNorm(ref=[0, 1]).bind(pr)
    with pytest.raises(ShapeError, match="MinNorm.weight"):
        MinNorm(weight=np.eye(3)).bind(pr)


@pytest.mark.slow  # TIAGo's min-norm solves with and without the shelf, about 10 s
def test_an_objective_that_cycles_at_the_target_is_stalled_not_run_to_the_limit() -> None:
    """TIAGo's minimum-norm reach between the shelf's boards reaches the target within a
    hundred iterations, then the hand's collision rows change from step to step and the
    minimum-norm step stays near 2e-4 (MinNorm.tol 1e-6): it ends ``stalled`` with the
    target reached, saying its least norm is not shown, within a few hundred iterations
    (it ran the 10,000 of the iteration limit, 4 minutes), and SciPy's integration of the
    motion reaches the target. The same reach without the shelf
    converges: the rule does not stop an objective's iteration that converges."""
    from endoik.geometry import Collision, Scene, pose_matrix

    shelf = Scene.load(Path(__file__).resolve().parents[2] / "examples" / "scenes" /
                       "shelf.toml")
    target = pose_matrix({"xyz": (1.5, 0.0, 0.85), "rpy": (0.0, 0.0, 0.0)})
    model = ek.models.get("tiago")
    res = ek.solve(ek.Problem(model, constraints=[Collision(shelf)]), target,
                   objective=MinNorm())
    assert res.status == ek.Status.STALLED, res.message
    assert res.iterations < 1000 and res.final_error <= 1e-6
    assert "objective's optimality test is not met" in res.message
    assert "its least norm is not shown" in res.message
    # what it says, independently: SciPy's DOP853 on the SymPy model reaches the target
    from motion import motion

    ref = motion(res.problem, res.c)
    assert ref.exists, ref.reason
    np.testing.assert_allclose(res.problem.task.pose_of(ref.y), target, atol=1e-6)
    free = ek.solve(ek.Problem(model), target, objective=MinNorm())
    assert free.status == ek.Status.CONVERGED, free.message
    assert free.objective_value < res.objective_value  # the shelf's rows do bind
