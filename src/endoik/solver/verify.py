"""The verification of a motion beyond its RK4 grid, shared by the plain and the constrained solve.

The returned ``c`` is re-evaluated from ``c`` alone (:func:`recheck`, one compiled pass) on
its RK4 grid and on a grid twice as fine; the grid's error plus that discretisation estimate
must be within ``tol``. That estimate is Richardson's, asymptotically exact but no bound (it
under-reports at a kink of the controls, near a pole, and sees nothing of content the grid
aliases), so ``converged`` then also requires the motion integrated independently of the
grid (:func:`integrated`: Dormand and Prince's pair 8(5,3) with step-size control, the
controls evaluated at its own stage times, :mod:`endoik.kernels.dopri`) to reach the target
within ``tol`` with its error bound added. When the grid is too coarse, or the two
integrations disagree, :func:`next_grid` says how the iteration goes on: on a finer grid, or
on the same grid to a tighter tolerance, up to ``max_refinements`` times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError
from endoik.problem.problem import Problem
from endoik.solver.result import norm

__all__ = ["INTEGRATION_FRACTION", "MAX_VERIFY_STEPS", "MIN_INTEGRATION_TOL", "Verdict",
           "discretisation_error", "finer", "integrated", "next_grid", "recheck",
           "resolved_estimate"]

#: Largest RK4 grid verification refines to.
MAX_VERIFY_STEPS = 1 << 20
#: The error-controlled integration's tolerance as a fraction of the solve's ``tol``.
INTEGRATION_FRACTION = 1e-2
#: The smallest tolerance the integration is run to (below it rounding dominates its steps).
MIN_INTEGRATION_TOL = 1e-13


def integrated(problem: Problem, C: NDArray[np.float64], targets: NDArray[np.float64],
               tol: float, grid_errors: NDArray[np.float64] | None = None
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The task errors of the motions of ``C`` integrated with error control: ``(||e||,
    margin, e)`` per row, ``e = e(K(c))`` with ``K`` integrated independently of the RK4 grid.

    The integration (:func:`endoik.kernels.verify_ode.integrate`) runs to
    ``max(min(INTEGRATION_FRACTION tol, room / 20), MIN_INTEGRATION_TOL)``, with ``room`` the
    part of tol the grid's error leaves (``tol - ||e_grid||``, at least ``tol / 100``; ``tol``
    without ``grid_errors``), and again tighter (by what should
    bring the margin under half of ``tol - err``, 10 to 10^4 times, down to the smallest) for
    rows within tol whose margin exceeds ``tol / 10`` or decides the verdict
    (``err < tol < err + margin``). The margin is the
    integration's local error estimates (and the rounding of its steps) carried to the task
    error by the linearised motion, ``|| |de/dy C(T) Phi| sum_k |Phi(t_k)^-1| |l_k| ||``
    (:class:`endoik.kernels.verify_ode.Integrated`); infinity where the integration did not
    reach T.

    Parameters
    ----------
    problem : Problem
        The problem (its RK4 grid is not read).
    C : ndarray, shape (P, s)
        The configurations.
    targets : ndarray, shape (P, t)
        Their targets (the task's flat targets).
    tol : float
        The solve's tolerance.
    grid_errors : ndarray, shape (P,), optional
        The rows' errors on their RK4 grid (they set how tight the first integration is).

    Returns
    -------
    tuple of ndarray
        ``||e||`` (P,), the margin (P,) and ``e`` (P, dim).
    """
    from endoik.kernels.verify_ode import integrate

    C = np.atleast_2d(np.asarray(C, dtype=np.float64))
    targets = np.atleast_2d(np.asarray(targets, dtype=np.float64))
    P = C.shape[0]
    err, margin, E = np.full(P, np.inf), np.full(P, np.inf), np.full((P, problem.dim), np.nan)
    todo = np.arange(P)
    room = np.full(P, tol) if grid_errors is None else np.clip(
        tol - np.nan_to_num(np.asarray(grid_errors, dtype=np.float64), nan=0.0), 1e-2 * tol, tol)
    itol = np.maximum(np.minimum(INTEGRATION_FRACTION * tol, 0.05 * room), MIN_INTEGRATION_TOL)
    while todo.size:
        # rows at about the same tolerance (a tenth of a decade) integrated together
        groups = np.round(np.log10(itol[todo]), 1)
        for group in np.unique(groups):
            rows = todo[groups == group]
            level = float(np.min(itol[rows]))
            err[rows], margin[rows], E[rows] = _bounded(
                problem, integrate(problem, C[rows], level), targets[rows])
            itol[rows] = level
        # where the margin decides the verdict, or is a large part of tol: tighter, by what
        # would bring it under half the room left (the margin is about proportional to it)
        left = tol - err[todo]
        again = (itol[todo] > MIN_INTEGRATION_TOL) & np.isfinite(margin[todo]) & (left > 0) & (
            (margin[todo] > left) | (margin[todo] > 0.1 * tol))
        todo = todo[again]
        if todo.size:
            ratio = np.clip(0.5 * left[again] / margin[todo], 1e-4, 0.1)
            itol[todo] = np.maximum(itol[todo] * ratio, MIN_INTEGRATION_TOL)
    return err, margin, E


def _bounded(problem: Problem, out: Any, targets: NDArray[np.float64]
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """``(||e||, margin, e)`` of the rows of an integration (see :func:`integrated`)."""
    P = targets.shape[0]
    if problem.task is not None:
        E = np.empty((P, problem.dim))
        gains = np.empty((P, problem.dim, problem.n))
        for k in range(P):
            E[k], Ey = problem.task.error_and_jacobian(out.y[k], targets[k])
            gains[k] = Ey @ out.dkdq[k]
    else:
        E, gains = out.y - targets, out.dkdq
    with np.errstate(invalid="ignore", over="ignore"):
        carried = np.einsum("kij,kj->ki", np.abs(np.einsum("kia,kaj->kij", gains, out.phi)),
                            out.carried)
        margin = np.linalg.norm(carried, axis=1) if problem.n else np.zeros(P)
        err = np.linalg.norm(E, axis=1)
    bound = out.bound
    bad = ~(np.all(np.isfinite(E), axis=1) & np.isfinite(bound))
    err[bad], margin[bad] = math.inf, math.inf
    return err, margin, E


def recheck(problem: Problem, c: NDArray[np.float64], target: NDArray[np.float64] | None
            ) -> tuple[float, float, NDArray[np.float64]]:
    """The motion at ``c`` re-evaluated from ``c`` alone: ``(||e||, estimate, e)``.

    RK4 is of order 4, so ``K_N - K = (16/15) (K_N - K_2N)`` to leading order; with a task
    the estimate is of the task error, ``(16/15) ||e(K_N) - e(K_2N)||``. Infinity where a value
    is not finite. For a stationary arm (no motion to integrate) the estimate is 0 and ``e``
    is that of the kinematics. Without a ``target`` (no task) ``e`` is ``K_grid(c)``.

    Parameters
    ----------
    problem : Problem
        The problem on the RK4 grid to re-check.
    c : ndarray, shape (s,)
        The endogenous configuration.
    target : ndarray or None
        The target ``y_d`` (None only for a problem without a task).

    Returns
    -------
    tuple of (float, float, ndarray)
        ``||e||`` on the grid, the estimate of ``||e(K(c)) - e(K_grid(c))||`` from the grid
        twice as fine, and ``e``.

    Raises
    ------
    InvalidInputError
        ``target`` is None for a problem with a task.
    """
    if target is None:
        if problem.task is not None:
            raise InvalidInputError("target", target, "the task's target (the estimate is of "
                                    "the task error)")
        target = np.zeros(problem.r)
    if problem.n == 0:
        e = problem.task_error(problem.kinematics(c), target)
        return norm(e), 0.0, e
    out = problem.engine.recheck(v.own(np.asarray(c, dtype=np.float64))[None, :],
                                 v.own(np.asarray(target, dtype=np.float64))[None, :],
                                 problem.refined(2 * problem.steps))
    return float(out[0, 0]), float(out[0, 1]), out[0, 2:].copy()


def discretisation_error(problem: Problem, c: NDArray[np.float64],
                         target: NDArray[np.float64] | None = None) -> float:
    """Estimate of ``||K(c) - K_grid(c)||`` from the grid twice as fine (see :func:`recheck`).

    Parameters
    ----------
    problem : Problem
        The problem on its RK4 grid.
    c : ndarray, shape (s,)
        The endogenous configuration.
    target : ndarray, optional
        The task's target (with a task the estimate is of the task error).

    Returns
    -------
    float
        The estimate.
    """
    return recheck(problem, c, target)[1]


def resolved_estimate(problem: Problem, c: NDArray[np.float64],
                      target: NDArray[np.float64], err: float, delta: float
                      ) -> tuple[float, int | None]:
    """The discretisation estimate ``delta`` of :func:`recheck` where its premise holds.

    On a grid that does not resolve the basis (:mod:`endoik.problem.resolution`) the motion
    is re-checked on the coarsest grid that does, and the estimate becomes
    ``|err_fine - err| + delta_fine`` when that is larger.

    Parameters
    ----------
    problem : Problem
        The problem on its RK4 grid.
    c : ndarray, shape (s,)
        The endogenous configuration.
    target : ndarray
        The target.
    err, delta : float
        ``||e||`` on the grid and the estimate of :func:`recheck`.

    Returns
    -------
    tuple of (float, int or None)
        The estimate and that grid's steps (the problem's own when it resolves the basis;
        None when no grid within :data:`MAX_VERIFY_STEPS` does).
    """
    from endoik.problem.resolution import resolving_steps

    fine = resolving_steps(problem, MAX_VERIFY_STEPS)
    if fine is None or fine == problem.steps:
        return delta, fine
    err2, delta2, _e = recheck(problem.refined(fine), c, target)
    return max(delta, abs(err2 - err) + delta2), fine


def finer(problem: Problem, delta: float, tol: float, base: int) -> int | None:
    """A grid whose discretisation error should be about ``tol / 10``.

    Parameters
    ----------
    problem : Problem
        The problem on its current grid.
    delta, tol : float
        The current discretisation estimate and the tolerance.
    base : int
        The steps of the grid the solve started on (at most 64 times as many are taken).

    Returns
    -------
    int or None
        The steps of the finer grid, or None past the limit.
    """
    ratio = delta / (0.1 * tol) if math.isfinite(delta) else 16.0 ** 4
    factor = min(16.0, max(2.0, ratio ** 0.25))
    steps = math.ceil(problem.steps * factor)
    if steps > min(MAX_VERIFY_STEPS, 64 * base):
        return None
    return steps


@dataclass(frozen=True)
class Verdict:
    """What verification decided about a converged motion on its grid.

    Parameters
    ----------
    done : bool
        Verification is over (the motion is verified, or its grid is too coarse).
    coarse : bool
        The grid is too coarse for ``tol``: the status becomes ``discretisation``.
    delta : float
        The discretisation estimate (made good where the grid does not resolve the basis).
    steps : int or None
        The grid to go on on (None: the current one).
    tol : float
        The tolerance to iterate to when the iteration goes on.
    counted : bool
        Whether a refinement was counted.
    """

    done: bool
    coarse: bool = False
    delta: float = 0.0
    steps: int | None = None
    tol: float = 0.0
    counted: bool = False


@dataclass(frozen=True)
class Grid:
    """The facts :func:`next_grid` decides on.

    Parameters
    ----------
    problem : Problem
        The problem on its current grid.
    c, target : ndarray
        The motion's configuration and its target.
    err, delta : float
        ``||e||`` on the grid and the discretisation estimate.
    tol : float
        The tolerance of the solve.
    refinements, max_refinements : int
        Refinements made so far, and the most allowed.
    base : int
        The steps of the grid the solve started on.
    """

    problem: Problem
    c: NDArray[np.float64]
    target: NDArray[np.float64]
    err: float
    delta: float
    tol: float
    refinements: int
    max_refinements: int
    base: int


def _disagreement(g: Grid) -> tuple[bool, float]:
    """``(True, 0)`` when the motion of ``g.c`` integrated with error control reaches the
    target within ``tol`` with its margin (:func:`integrated`); else ``False`` and the
    distance of the grid's error from that integration's, ``||e_grid - e|| + margin``."""
    if g.problem.n == 0:
        return True, 0.0
    err, margin, E = integrated(g.problem, g.c[None, :], g.target[None, :], g.tol,
                                np.array([g.err]))
    if err[0] + margin[0] <= g.tol:
        return True, 0.0
    if not np.isfinite(margin[0]):
        return False, math.inf
    e = recheck(g.problem, g.c, g.target)[2]
    return False, float(np.linalg.norm(e - E[0])) + float(margin[0])


def next_grid(g: Grid, *, count_unrefinable: bool = True) -> Verdict:
    """How a converged iteration goes on after its grid's re-check.

    Verified when ``err + delta <= tol`` on a grid that resolves the basis and the motion
    integrated with error control reaches the target within ``tol``, its margin added
    (:func:`integrated`); where that integration disagrees with the grid, ``delta`` becomes
    their distance ``||e_grid - e|| + margin`` when larger. Otherwise, within
    ``max_refinements``, on the grid that resolves the basis (to ``tol / 2``), on the same
    grid to ``tol - 2 delta`` when ``delta <= tol / 4``, or on a finer grid (see
    :func:`finer`) to ``tol / 2``; else the grid is too coarse.

    Parameters
    ----------
    g : Grid
        The facts of the re-check.
    count_unrefinable : bool
        Whether a grid that cannot be made finer counts as a refinement tried.

    Returns
    -------
    Verdict
        What to do next.
    """
    delta, fine = g.delta, g.problem.steps
    if g.err + delta <= g.tol:
        delta, resolving = resolved_estimate(g.problem, g.c, g.target, g.err, delta)
        if resolving is None:
            return Verdict(done=True, coarse=True, delta=delta)
        fine = resolving
        if g.err + delta <= g.tol:
            agree, gap = _disagreement(g)
            if agree:
                return Verdict(done=True, delta=delta)
            delta = max(delta, gap)
    if g.refinements >= g.max_refinements:
        return Verdict(done=True, coarse=True, delta=delta)
    if fine != g.problem.steps:  # the basis is not resolved
        return Verdict(done=False, delta=delta, steps=fine, tol=0.5 * g.tol, counted=True)
    if delta <= 0.25 * g.tol:  # the grid is fine: iterate a little further
        return Verdict(done=False, delta=delta, tol=g.tol - 2.0 * delta, counted=True)
    steps = finer(g.problem, delta, g.tol, g.base) if g.problem.n else None
    if steps is None:
        return Verdict(done=True, coarse=True, delta=delta, counted=count_unrefinable)
    return Verdict(done=False, delta=delta, steps=steps, tol=0.5 * g.tol, counted=True)
