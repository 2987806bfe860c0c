"""More starts where the solve from ``c0`` does not converge: ``solve(..., restarts=N)``."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.problem.problem import Problem
from endoik.solver.calls import start
from endoik.solver.options import Options
from endoik.solver.result import SolveResult
from endoik.status import Status

__all__ = ["restart_starts", "restarted"]


def restart_starts(problem: Problem, c0: Any, count: int, seed: int = 0
                   ) -> NDArray[np.float64]:
    """The starts ``restarts=count`` tries after ``c0``, (count, s), deterministic by ``seed``.

    Start ``k`` keeps the layout of ``c0`` (default :meth:`Problem.default_start`): each arm
    joint ``x_i`` is drawn uniformly within its :class:`~endoik.JointLimits` among the
    problem's constraints, a side without a finite limit within ``[-pi, pi]`` of the other
    (``[-pi, pi]`` with neither), and each control coefficient is ``c0``'s plus a normal draw of
    standard deviation ``0.1 max(1, max |lambda0|)``; all from
    ``numpy.random.default_rng(seed)``, joints first.

    Parameters
    ----------
    problem : Problem
    c0 : array_like or None
    count : int
    seed : int

    Returns
    -------
    ndarray, shape (count, s)


    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> ek.restart_starts(pr, None, 2, seed=1).shape
    (2, 6)
    """
    from endoik.constraints import JointLimits

    count = v.integer("restarts", count, low=0, high=10_000)
    seed = v.integer("seed", seed, low=0)
    base = start(problem, c0)
    mb = problem.m * problem.b
    lo = np.full(problem.p, -math.inf)
    hi = np.full(problem.p, math.inf)
    names = list(problem.model.names.x)
    for con in problem.constraints:
        if not isinstance(con, JointLimits):
            continue
        joints = names if con.names is None else list(con.names)
        clo = np.broadcast_to(np.asarray(con.lower, dtype=np.float64), (len(joints),))
        chi = np.broadcast_to(np.asarray(con.upper, dtype=np.float64), (len(joints),))
        for j, name in enumerate(joints):
            if name in names:  # limits of states (a driven arm's q) bound no x
                i = names.index(name)
                lo[i], hi[i] = max(lo[i], clo[j]), min(hi[i], chi[j])
    lo = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 2.0 * math.pi, -math.pi))
    hi = np.where(np.isfinite(hi), hi, lo + 2.0 * math.pi)
    rng = np.random.default_rng(seed)
    out = np.tile(base, (count, 1))
    out[:, mb:] = rng.uniform(lo, hi, size=(count, problem.p))
    scale = 0.1 * max(1.0, float(np.max(np.abs(base[:mb]), initial=0.0)))
    out[:, :mb] += scale * rng.standard_normal((count, mb))
    return out


def restarted(problem: Problem, target: Any, c0: Any, options: Options) -> SolveResult:
    """:func:`endoik.solve` from ``c0``, then from the starts of :func:`restart_starts`.

    Parameters
    ----------
    problem : Problem
        The problem.
    target, c0
        As for :func:`endoik.solve`.
    options : Options
        The solve's options (``restarts`` and ``seed`` the starts').

    Returns
    -------
    SolveResult
        The first that converges, else the least ``final_error`` (``infeasible`` only where
        every start ended so); ``details["restarts"]`` says what was tried.
    """
    from endoik.solver.solver import solve

    seed = options.seed
    starts = restart_starts(problem, c0, options.restarts, seed)
    once = replace(options, restarts=0, seed=0)
    t0 = time.perf_counter()
    tried = [solve(problem, target, c0, options=once)]
    for c in starts:
        if tried[-1].converged:
            break
        tried.append(solve(problem, target, c, options=once))
    ok = [i for i, r in enumerate(tried) if r.converged]
    if ok:
        best = ok[0]
    else:
        feasible = [i for i, r in enumerate(tried) if r.status != Status.INFEASIBLE] or \
            list(range(len(tried)))
        best = min(feasible, key=lambda i: (not math.isfinite(tried[i].final_error),
                                            tried[i].final_error))
    res = tried[best]
    if not ok and len(tried) > 1 and all(
            r.status in (Status.LOCAL_MINIMUM, Status.INFEASIBLE) for r in tried):
        binding = "; ".join(getattr(res, "binding", ())) or "(none identified)"
        res = replace(res, status=Status.INFEASIBLE, message=(
            f"infeasible: from none of the {len(tried)} starts tried (c0 and {len(tried) - 1} "
            f"restarts, seed {seed}) does the iteration reach the target within the "
            "constraints: each ends at a minimum of ||e|| on the constraints' boundary or with "
            f"the constraints unmet (the evidence of these starts); the least ||e|| = "
            f"{res.final_error:.3g}; binding: {binding}; {Status.INFEASIBLE.fix}"))
    res.details["restarts"] = {"tried": len(tried) - 1, "returned": best, "seed": int(seed),
                               "statuses": [str(r.status) for r in tried],
                               "time_s": time.perf_counter() - t0}
    return res
