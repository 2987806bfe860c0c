"""The constrained iteration under constraints linear in ``c``, its step compiled.

Where every constraint is linear in the unknowns (:func:`endoik.constraints.linear.linear_rows`:
static joint limits, control bounds, limits of driven joints), the rows ``A c <= b - margin``
are fixed once per problem and each step of eq. (12) under them is the small dense QP of
:mod:`endoik.kernels.qp` (its working set started from the rows active at the previous
step). The iteration is that of :mod:`endoik.solver.constrained_iteration` (the same
step rule, acceptance test, convergence test and verification); its motion is a result only
when it converged and was verified. A solve it cannot decide (a stall, an infeasible QP, a
step below ``h_min``, the iteration limit, a grid to refine) is left to the general path,
which goes on from where this one stopped (its point, step, errors and counts) and gives
the status.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints import Rows
from endoik.constraints.linear import LinearRows, linear_rows
from endoik.solver.constrained_step import StepOptions
from endoik.solver.options import divergence_bound
from endoik.solver.result import Settings
from endoik.solver.verify import Grid, discretisation_error, next_grid
from endoik.status import Status

__all__ = ["LinearRun", "checked", "linear_run"]

Array = NDArray[np.float64]


@dataclass
class _Last:
    """The rows active at the last step (indices into :attr:`LinearRun.rows`)."""

    active: NDArray[np.int64]


class _Checked:
    """The bound list as the result reads it, its check the compiled one of ``lr``."""

    def __init__(self, lr: LinearRows) -> None:
        self.lr = lr
        self.labels, self.owner = lr.bc.labels, lr.bc.owner

    def __len__(self) -> int:
        return len(self.labels)

    def check(self, c: Array) -> tuple[Array, Array]:
        top, at = self.lr.evaluate(c)
        return top.copy(), at.copy()

    def bounds(self, c: Array, floor: float) -> tuple[Array, Array, NDArray[np.bool_]]:
        """The largest value of each component along the motion at ``c``, exact where it may
        exceed ``floor`` and elsewhere a bound at most ``floor``; its place (NaN where only
        bounded) and which are exact."""
        top, at = self.lr.evaluate(c, exact=False, floor=floor)
        return top.copy(), at.copy(), ~self.lr.lazy

    def describe(self) -> list[dict[str, Any]]:
        return self.lr.bc.describe()


def checked(lr: LinearRows) -> Any:
    """The bound list of ``lr`` as a result reads it (labels, owners, describe), its check the
    compiled one.

    Parameters
    ----------
    lr : LinearRows
        The packed rows.

    Returns
    -------
    object
        The bound list.
    """
    return _Checked(lr)


@dataclass
class LinearRun:
    """A solve of the compiled constrained path: converged and verified (``status``
    CONVERGED), read as :class:`~endoik.solver.constrained_iteration.Iteration` is read by the
    result, or stopped undecided (``status`` None), where the general path goes on from it.

    Parameters
    ----------
    problem, st, bc
        The problem, the iteration's numbers and the bound list (its check compiled).
    c, y, raw, J, yd : ndarray
        The motion's unknowns, the task output, the raw output, its Jacobian, the target.
    """

    problem: Any
    st: StepOptions
    bc: Any
    c: Array
    y: Array
    raw: Array
    J: Array
    yd: Array
    yd_task: Array
    hk: float
    hist: list[float] = field(default_factory=list)
    it: int = 0
    evals: int = 0
    status: Status | None = None
    rows: Rows | None = None
    last: _Last | None = None
    binding: list[str] = field(default_factory=list)
    why: str = ""
    obj: None = None
    M: Array = field(default_factory=lambda: np.zeros((0, 0)))
    Minv: Array = field(default_factory=lambda: np.zeros((0, 0)))
    delta: float = 0.0
    refinements: int = 0
    t0: float = 0.0
    kappa_max: float = 0.0


def linear_run(problem: Any, cons: list[Any], settings: Settings, st: StepOptions,
               yd: Array, c0: Array, lr: LinearRows | None = None) -> LinearRun | None:
    """The constrained solve on the compiled path, or None where it does not apply or cannot
    decide (see the module's text).

    Parameters
    ----------
    problem : Problem
        The problem.
    cons : list of Constraint
        The constraints, resolved.
    settings : Settings
        The settings of iteration (17) (``verify``, ``max_refinements``).
    st : StepOptions
        The iteration's numbers.
    yd, c0 : ndarray
        The target and the start.
    lr : LinearRows, optional
        The packed rows of ``cons`` (:func:`~endoik.constraints.linear.linear_rows`), where
        the caller has them.

    Returns
    -------
    LinearRun or None
        The run: converged and verified, or (``status`` None) where it stopped undecided;
        None where the path does not apply.
    """
    if not cons:
        return None
    if lr is None:
        lr = linear_rows(problem, cons, st.factor)
    if lr is None:
        return None
    lr.warm_k, lr.warm_j = np.zeros(0, np.int64), np.zeros(0, np.int64)
    task = problem.task
    yd_task = np.zeros(problem.dim) if task is not None else yd
    run = LinearRun(problem, st, checked(lr), c0.copy(), *_evaluated(problem, c0, yd),
                    yd=yd, yd_task=yd_task, hk=st.h, evals=1, kappa_max=st.kappa)
    run.M = np.ascontiguousarray(problem.M, dtype=np.float64)
    run.Minv = np.ascontiguousarray(problem.Minv, dtype=np.float64)
    tol = st.tol
    run.t0 = t0 = time.perf_counter()
    while True:
        if not _iterate(run, lr, tol, t0):
            run.status = None  # undecided (also after a tighter tol's round)
            return run
        _last_rows(run, lr)
        if not settings.verify:
            return run
        err = float(np.linalg.norm(run.y - yd_task))
        delta = discretisation_error(problem, run.c, yd)
        verdict = next_grid(Grid(problem, run.c, yd, err, delta, st.tol, run.refinements,
                                 settings.max_refinements, problem.steps),
                            count_unrefinable=False)
        run.delta = verdict.delta
        run.refinements += verdict.counted
        if verdict.done and not verdict.coarse:
            return run
        if verdict.done or verdict.steps is not None:
            run.status = None  # a finer grid (or none to be had): the general path decides
            return run
        tol = verdict.tol


def _evaluated(problem: Any, c: Array, yd: Array) -> tuple[Array, Array, Array]:
    """``(y, raw, J)`` at ``c``: with a task the task error (target zero) and its Jacobian."""
    from endoik.kernels.qp import task_step

    _, raw, J = problem.engine.forward(c, True)
    task = problem.task
    if task is None or not np.isfinite(raw).all():
        return raw, raw, J
    e = np.empty(problem.dim)
    return e, raw, task_step(task.spec, task.weights, raw, yd, J, e)


def _iterate(run: LinearRun, lr: LinearRows, tol: float, t0: float) -> bool:
    """Iterate to ``tol`` with every constraint kept; False where the path cannot decide."""
    st = run.st
    div = None
    start = len(run.hist)
    while True:
        e = run.y - run.yd_task
        err = _norm(e)
        run.hist.append(err)
        if not (math.isfinite(err) and np.isfinite(run.J).all()):
            return False
        div = divergence_bound(st.div_bound, err) if div is None else div
        top, _ = lr.evaluate(run.c, exact=False)  # an upper bound: exact where it decides
        if err > div or not np.isfinite(top).all():
            return False
        if err <= tol and float(np.max(top, initial=-math.inf)) <= st.ctol:
            run.status = Status.CONVERGED
            return True
        hist = run.hist[start:]
        if run.it >= st.max_iter or (
                st.time_limit is not None and time.perf_counter() - t0 > st.time_limit):
            return False
        if len(hist) > st.window and \
                hist[-st.window - 1] - err <= st.stall_rtol * max(err, 1e-300):
            return False  # a stall: the general path decides and settles it
        if not _advance(run, lr, e, err):  # no step: the general path decides
            return False


def _advance(run: LinearRun, lr: LinearRows, e: Array, err: float) -> bool:
    """One step: the QP step, the adaptive rule halving h until ``||e||`` falls (or the
    constraints block it); False where no step is found. With ``kappa_min`` kappa adapts as
    in :meth:`endoik.solver.constrained_iteration.Iteration._advance` (doubled before h is
    halved, halved after a step taken at its first trial), a trial taken only where the
    constraints along its motion are violated by no more than at ``c``."""
    st, pr = run.st, run.problem
    restoring = lr.max_value() > 0.0
    now = max(lr.max_value(), 0.0)  # the largest row value at the samples, or 0
    first = True
    while True:
        dc0, H, f = _free(run, e, run.hk)
        code, dc, ak, aj = lr.step(H, f, dc0, run.c)
        if code != 0 or not np.isfinite(dc).all():
            return False
        ct = run.c + dc
        yt, rawt, Jt = _evaluated(pr, ct, run.yd)
        run.evals += 1
        errt = _norm(yt - run.yd_task)
        if not st.adaptive or (math.isfinite(errt) and (
                errt < err or (_blocked(run, e, err, dc, dc0) and (restoring or errt <= err)))
                and _keeps(run, lr, ct, now)):
            break
        first = False
        if st.kappa_min is not None and st.kappa < run.kappa_max:
            run.st = st = replace(st, kappa=min(2.0 * st.kappa, run.kappa_max))
        else:
            run.hk *= st.shrink
            if run.hk < st.h_min:
                return False
    run.c, run.y, run.raw, run.J = ct, yt, rawt, Jt
    run.it += 1
    lr.warm_k, lr.warm_j = ak, aj
    if st.adaptive:
        run.hk = min(run.hk * st.grow, st.h_max)
    if first and st.kappa_min is not None:
        run.st = replace(st, kappa=max(0.5 * st.kappa, st.kappa_min))
    return True


def _keeps(run: LinearRun, lr: LinearRows, ct: Array, now: float) -> bool:
    """With ``kappa_min``, whether the constraints along the trial ``ct``'s motion are violated
    by no more than ``ctol`` or ``now`` (else always); the rows at ``c`` evaluated again
    where the trial is not taken."""
    if run.st.kappa_min is None:
        return True
    top, _ = lr.evaluate(ct)
    if not np.any(top > max(run.st.ctol, now)):
        return True
    lr.evaluate(run.c, exact=False)
    return False


def _norm(x: Array) -> float:
    """``np.linalg.norm`` of a vector, as it computes it (``sqrt(x . x)``)."""
    return math.sqrt(float(x.dot(x)))


def _blocked(run: LinearRun, e: Array, err: float, dc: Array, dc0: Array) -> bool:
    """Whether the constraints block the step ``dc``: its predicted decrease of ``||e||``
    (scaled back to ``h = 1``) at most 1 % of the free step's ``dc0``."""
    pred = err - _norm(e + run.J @ dc / run.hk)
    pred_free = err - _norm(e + run.J @ dc0 / run.hk)
    return pred <= 0.01 * max(pred_free, 0.0)


def _last_rows(run: LinearRun, lr: LinearRows) -> None:
    """The rows active at the last step (``lr.warm_k``, ``lr.warm_j``) as the result reads
    them, where a step was taken."""
    if run.it == 0:
        return
    ak, aj = lr.warm_k, lr.warm_j
    run.rows = Rows(np.zeros(ak.size), np.zeros((ak.size, run.c.size)), np.zeros(ak.size), ak,
                    lr.times(ak, aj))
    run.last = _Last(np.arange(ak.size))


def _free(run: LinearRun, e: Array, h: float) -> tuple[Array, Array, Array]:
    """The free minimiser of (12), ``kappa ||dc||_M^2 + ||J dc + h e||^2``, and the QP's
    ``(H, f)`` (the transpose: ``||dc + h M^-1 J' e||_M^2``)."""
    from endoik.kernels.qp import free_step

    st = run.st
    code = {"sri": 0, "pinv": 1, "transpose": 2}.get(st.inverse, 0)
    return free_step(np.ascontiguousarray(run.J), e, h, st.kappa, run.M, run.Minv, code)
