"""Iteration (17) replayed in Python, step by step, keeping every iterate: :func:`replay`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.problem.problem import Problem
from endoik.solve.calls import check_problem, start
from endoik.solve.options import MAX_ITER
from endoik.solve.result import norm
from endoik.solve.strategies import Inverse, StepRule, resolve
from endoik.status import Status

__all__ = ["Replay", "replay"]


@dataclass(frozen=True)
class Replay:
    """Iterates of (17) replayed in Python: ``c`` (k+1, s), ``e`` (k+1, dim), ``norms`` (k+1,),
    ``h`` (k,) the step length of each accepted step, and how the replay ended."""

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
    """
    problem = check_problem(problem)
    inv, rule = resolve(inverse, step, kappa=kappa, h=h, **adaptive)
    n_it = v.integer("iterations", iterations, low=0, high=MAX_ITER)
    tol_ = None if tol is None else v.real("tol", tol, low=0.0, low_open=True)
    yd = problem.target(target)
    c = start(problem, c0).copy()
    h_max, grow, shrink, h_min = rule.engine()
    eng = problem.engine

    def task(ok: bool, y: NDArray[np.float64], J: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        if problem.task is None or not ok:
            return y - yd if problem.task is None else np.full(problem.dim, np.nan), J
        e, Ey = problem.task.error_and_jacobian(y, yd)
        return e, Ey @ J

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
    return Replay(c=np.array(cs), e=E, norms=np.array([norm(e) for e in E]), h=np.array(hs),
                  status=status)
