"""Iteration (17) replayed in Python, step by step, keeping every iterate: :func:`replay`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.problem.problem import Problem
from endoik.solver.calls import check_problem, start
from endoik.solver.options import MAX_ITER
from endoik.solver.result import norm
from endoik.solver.strategies import Inverse, StepRule, resolve
from endoik.status import Status

__all__ = ["Replay", "replay"]


@dataclass(frozen=True)
class Replay:
    """Iterates of (17) replayed in Python: ``c`` (k+1, s), ``e`` (k+1, dim), ``norms`` (k+1,),
    ``h`` (k,) the step length of each accepted step, and how the replay ended.

    Parameters
    ----------
    c : ndarray, shape (k + 1, s)
        The iterates.
    e : ndarray, shape (k + 1, dim)
        Their errors.
    norms : ndarray, shape (k + 1,)
        Their ``||e||``.
    h : ndarray, shape (k,)
        The step length of each accepted step.
    status : Status or None
        How the replay ended (None: after ``iterations`` steps).

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> ek.replay(pr, [1.0, 1.0, 1.0], iterations=3, kappa=0.5, h=0.1).c.shape
    (4, 6)
    """

    c: NDArray[np.float64]
    e: NDArray[np.float64]
    norms: NDArray[np.float64]
    h: NDArray[np.float64]
    status: Status | None


def replay(problem: Problem, target: Any, c0: Any = None, *, iterations: int,
           inverse: Inverse | str | None = None, step: StepRule | str | None = None,
           tol: float | None = None, kappa: float | None = None, h: float | None = None,
           **adaptive: float | None) -> Replay:
    """Iteration (17) step by step, keeping every iterate: the one replay for figures and analysis.

    It uses the compiled kinematics, Jacobian and direction, so its iterates equal those of
    :func:`solve` with the same settings. It ends after ``iterations`` steps, when ``||e|| <=
    tol`` (if given), or with a status (non-finite, singular, step underflow).

    Parameters
    ----------
    problem : Problem
        The problem.
    target, c0
        As for :func:`endoik.solve`.
    iterations : int
        The most steps replayed.
    inverse, step, kappa, h, **adaptive
        The strategies, as for :func:`endoik.solve`.
    tol : float, optional
        Stop when ``||e|| <= tol``.

    Returns
    -------
    Replay
        Every iterate.

    Raises
    ------
    InvalidInputError
        A parameter of the wrong type or range (the exception names it).

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> path = ek.replay(pr, [1.0, 1.0, 1.0], iterations=5, kappa=0.5, h=0.1)
    >>> bool(path.norms[-1] < path.norms[0])
    True
    """
    problem = check_problem(problem)
    inv, rule = resolve(inverse, step, kappa=kappa, h=h, **adaptive)
    n_it = v.integer("iterations", iterations, low=0, high=MAX_ITER)
    tol_ = None if tol is None else v.real("tol", tol, low=0.0, low_open=True)
    yd = problem.target(target)
    return _Replayer(problem, yd, inv, rule).run(start(problem, c0).copy(), n_it, tol_)


class _Replayer:
    """Iteration (17) in Python for one problem, target and strategy."""

    def __init__(self, problem: Problem, yd: NDArray[np.float64], inv: Inverse,
                 rule: StepRule) -> None:
        self.problem, self.yd, self.inv, self.rule = problem, yd, inv, rule

    def task(self, ok: bool, y: NDArray[np.float64], J: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The task error and its Jacobian of the output ``y`` and its Jacobian ``J``."""
        problem = self.problem
        if problem.task is None or not ok:
            return y - self.yd if problem.task is None else np.full(problem.dim, np.nan), J
        e, Ey = problem.task.error_and_jacobian(y, self.yd)
        return e, Ey @ J

    def run(self, c: NDArray[np.float64], n_it: int, tol_: float | None) -> Replay:
        """Up to ``n_it`` steps from ``c``."""
        inv, rule, eng, task = self.inv, self.rule, self.problem.engine, self.task
        h_max, grow, shrink, h_min = rule.engine()
        ok, y, J = eng.forward(c, True)
        e0, J = task(ok, y, J)
        cs, es, hs = [c.copy()], [e0], []
        hk = rule.h0
        status: Status | None = None
        for _ in range(n_it):
            e = es[-1]
            if not ok or not np.all(np.isfinite(e)):
                status = Status.NON_FINITE
                break
            if tol_ is not None and norm(e) <= tol_:
                status = Status.CONVERGED
                break
            d = eng.direction(J, e, inv.code, inv.kappa, inv.rcond)
            if d is None:
                status = Status.SINGULAR
                break
            while True:
                ct = c - hk * d
                okt, yt, Jt = eng.forward(ct, True)
                et, Jt = task(okt, yt, Jt)
                if not rule.adaptive or (okt and norm(et) < norm(e)):
                    break
                hk *= shrink
                if hk < h_min:
                    status = Status.STEP_UNDERFLOW
                    break
            if status is not None:
                break
            hs.append(hk)
            c, ok, y, J = ct, okt, yt, Jt
            cs.append(c.copy())
            es.append(et)
            if rule.adaptive:
                hk = min(hk * grow, h_max)
        E = np.array(es)
        return Replay(c=np.array(cs), e=E, norms=np.array([norm(e) for e in E]),
                      h=np.array(hs), status=status)
