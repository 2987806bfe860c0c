"""One solve of iteration (17) across its compiled loop calls, its settling and its verification.

:class:`Run` holds a solve's state: :meth:`Run.loop` iterates in the compiled loop,
:meth:`Run.settle` examines where it stopped (a local minimum of ``||e||`` is the reach
verdict ``stalled``; elsewhere it goes on, see :mod:`endoik.solver.stationary`) and
:meth:`Run.verify` re-checks the motion beyond its grid (:mod:`endoik.solver.verify`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.kernels.adapter import Engine, compile_seconds
from endoik.problem.problem import Problem
from endoik.solver.calls import with_compiles
from endoik.solver.messages import Facts, message
from endoik.solver.options import STALL_SIGMA, Prepared, loop_options
from endoik.solver.result import Settings, SolveResult
from endoik.solver.stationary import descend, error_norm, escape, examine, polish
from endoik.solver.verify import Grid, next_grid, recheck
from endoik.status import RUNNING, Status

__all__ = ["SETTLE_ROUNDS", "UNSETTLED", "Run", "arm_quick", "arm_solve", "finished"]

#: How often a stop that is not at a local minimum is followed by an escape and more iterations.
SETTLE_ROUNDS = 12
#: Statuses that may end at a local minimum of ||e|| (see Run.settle): the reach verdict.
UNSETTLED = frozenset((Status.STALLED, Status.STEP_UNDERFLOW, Status.SINGULAR, Status.MAX_ITER))
#: Of those, the statuses that stay unless the point is a local minimum (the strategy's own
#: limits: the iteration is not continued for them).
_VERDICT_ONLY = frozenset((Status.SINGULAR, Status.MAX_ITER))
_CONVERGED = Status.CONVERGED
#: The loop's codes of the statuses in ``UNSETTLED``.
_UNSETTLED_CODES = frozenset(status.code for status in UNSETTLED)
#: The statuses by the loop's codes.
_BY_CODE = {status.code: status for status in Status if status.code > 0}
_F64 = np.dtype(np.float64)
_ARRAY = np.ndarray
_deferred = SolveResult._deferred
_clock = time.perf_counter


@dataclass
class Run:
    """The state of one solve across its loop calls and verification passes.

    Parameters
    ----------
    problem : Problem
        The problem on its current grid.
    c, target : ndarray
        The iterate (updated in place) and the target.
    st : Settings
        The settings.
    errors, stats, e, y : ndarray
        The compiled loop's buffers: ``||e||`` per iteration, its statistics, the final error
        and output.
    h : float
        The step length to go on with.
    it : int
        Iterations so far.
    div : float
        The divergence bound (-1: from ``||e0||``).
    status : Status or None
        How the last loop call ended.
    delta : float
        The discretisation estimate.
    refinements : int
        Refinements made.
    t_start : float
        When the solve began (``time.perf_counter``).
    err, curvature : float
        ``||e||`` and the second-order test's curvature.
    """

    problem: Problem
    c: NDArray[np.float64]
    target: NDArray[np.float64]
    st: Settings
    errors: NDArray[np.float64]
    stats: NDArray[np.float64]
    e: NDArray[np.float64]
    y: NDArray[np.float64]
    h: float
    it: int = 0
    div: float = -1.0
    status: Status | None = None
    delta: float = math.nan
    refinements: int = 0
    t_start: float = 0.0
    err: float = math.nan  # ||e||, from the compiled loop or the re-check
    curvature: float = math.nan  # the second-order test's, where it was run (settle)

    @classmethod
    def start(cls, problem: Problem, c_start: NDArray[np.float64],
              target: NDArray[np.float64], prep: Prepared, t_start: float) -> Run:
        """A run at ``c_start`` with new buffers, before its first loop call.

        Parameters
        ----------
        problem : Problem
            The problem.
        c_start, target : ndarray
            The start (copied) and the checked target.
        prep : Prepared
            The settings and the first loop call's options (see
            :func:`~endoik.solver.options.prepared`).
        t_start : float
            When the solve began (``time.perf_counter``).

        Returns
        -------
        Run
            The run.
        """
        st = prep.st
        sizes = problem._sizes
        self = object.__new__(cls)
        self.__dict__ = {  # the fields' defaults, as the constructor sets them
            "problem": problem, "c": c_start.copy(), "target": target, "st": st,
            "errors": np.empty(st.max_iter + 1), "stats": prep.stats0.copy(),
            "e": np.empty(sizes[4]), "y": np.empty(sizes[3]), "h": st.step.h0, "it": 0,
            "div": -1.0 if st.div_bound is None else st.div_bound, "status": None,
            "delta": math.nan, "refinements": 0, "t_start": t_start, "err": math.nan,
            "curvature": math.nan}
        return self

    def settle(self) -> None:
        """Whether the loop stopped at a local minimum of ``||e||`` (see
        :mod:`endoik.solver.stationary`): there the status is ``stalled`` whatever the strategy (one
        reach verdict); at a saddle the iteration goes on from a point of smaller ``||e||``
        along the direction of negative curvature, and where the point is not stationary (a
        cycle, a direction that does not descend) from one gradient step, with half the step
        for a fixed step. Where that goes nowhere, a least-squares descent beside the loop
        (:func:`endoik.solver.stationary.polish`) finds the nearest local minimum. ``max_iter`` and
        ``singular`` stay unless the point, or the local minimum found from it, is a local
        minimum of ``||e||`` above ``tol`` (then ``stalled`` there)."""
        st = self.st
        polished = False
        for rnd in range(SETTLE_ROUNDS + 1):
            if self.status not in UNSETTLED:
                return
            point = examine(self.problem, self.c, self.target, sigma_tol=STALL_SIGMA)
            self.curvature = point.curvature
            if point.minimum and point.err > 0.0:
                self.status = Status.STALLED
                self.stats[5] = point.sigma
                return
            moved = None
            verdict = self.status in _VERDICT_ONLY
            step = rnd < SETTLE_ROUNDS and self.it < st.max_iter and not verdict
            if step and point.direction is not None:
                moved = escape(self.problem, self.c, self.target, point)
            elif step and not point.stationary:
                moved = descend(self.problem, self.c, self.target, point)
            if moved is not None:
                self.it += 1  # the escape counts as one step
                self.errors[self.it] = moved[1]
                self.stats[1] = self.it
                if st.step.adaptive:
                    self.h = st.step.h0
                elif not point.stationary:
                    self.h *= 0.5
            elif not polished:
                # the iteration goes nowhere from here: least squares beside it says where
                # the nearest local minimum is (not counted as an iteration of (17)); after
                # the iteration limit only a local minimum found so is taken (the verdict)
                polished = True
                moved = polish(self.problem, self.c, self.target, point.err)
                found = None if moved is None else \
                    examine(self.problem, moved[0], self.target, sigma_tol=STALL_SIGMA)
                if found is not None and moved is not None and (
                        verdict or (found.minimum and found.err > st.tol)):
                    if not (found.minimum and found.err > st.tol):
                        return
                    self.c[:] = moved[0]
                    self.err = self.stats[3] = found.err
                    self.status = Status.STALLED
                    self.curvature = found.curvature
                    self.stats[5] = found.sigma
                    self._evaluate()
                    return
            if moved is None:
                return
            self.c[:] = moved[0]
            self.status = None
            self.loop(st.tol)

    def from_start(self, c_start: NDArray[np.float64]) -> None:
        """A stall at a local minimum speaks of the path the iteration took from this start:
        where least squares (:func:`endoik.solver.stationary.polish`) from the point (a
        valley too flat for the second-order test) or from the same start reaches ``tol``
        on the grid, its point is the result, verified as any converged one (a grid too
        coarse refined and iterated on), so that ``stalled`` is never returned for a target
        that method reaches."""
        st = self.st
        if self.status != Status.STALLED or c_start.shape[0] == 0:
            return
        for c in (self.c.copy(), c_start):
            moved = polish(self.problem, c, self.target,
                           error_norm(self.problem, c, self.target), max_nfev=300)
            if moved is not None and moved[1] <= st.tol:  # within tol on the grid: verify
                self.c[:] = moved[0]
                self.err = self.stats[3] = moved[1]
                self._evaluate()
                self.status = Status.CONVERGED
                return

    def _evaluate(self) -> None:
        """``e`` and ``y`` of the current ``c`` (after a point found beside the loop)."""
        _ok, y, _J = self.problem.engine.forward(self.c, False)
        self.y[:] = y
        self.e[:] = self.problem.task_error(y, self.target)

    def loop(self, tol: float) -> None:
        """Iterate on the current grid to ``tol`` (chunked when a time limit is set)."""
        st = self.st
        chunk = st.max_iter if st.time_limit is None else 8
        while True:
            it_end = min(st.max_iter, self.it + chunk)
            opts = loop_options(st, it0=self.it, it_end=it_end, h=self.h, div=self.div,
                                record=True)
            opts["tol"] = tol
            t0 = time.perf_counter()
            code = self.problem.engine.solve_loop(self.c, self.target, opts.iopt, opts.fopt,
                                                  self.errors, self.stats, self.e, self.y)
            if code < 0:  # a target or start that is not finite: the full checks say which
                self.problem.target(self.target)
                self.problem.config(self.c, "c0")
            spent = time.perf_counter() - t0
            done = int(self.stats[1]) - self.it
            self.h, self.it, self.div = float(self.stats[0]), int(self.stats[1]), \
                float(self.stats[4])
            self.err = float(self.stats[3])
            if code != RUNNING:
                self.status = Status.from_code(code)
                return
            if st.time_limit is not None:
                if time.perf_counter() - self.t_start > st.time_limit:
                    self.status = Status.TIME_LIMIT
                    return
                # size the next chunk to about a twentieth of the limit
                per = spent / max(done, 1)
                chunk = int(min(max(1, 0.05 * st.time_limit / max(per, 1e-9)), 1 << 20))

    def verify(self) -> None:
        """Re-check the returned c on the grid and against a finer grid (see
        :func:`~endoik.solver.verify.recheck`); refine and go on if the grid is too coarse for
        ``tol`` (see :func:`~endoik.solver.verify.next_grid`)."""
        st = self.st
        base = self.problem.steps
        while True:
            if self.problem.n == 0:
                self.delta = 0.0  # no motion to integrate: the loop's error is the error
                return
            err, self.delta, e = recheck(self.problem, self.c, self.target)
            self.err = err
            if np.all(np.isfinite(e)):
                self.e = e  # the error reported is the one re-evaluated from c
            if self.status != Status.CONVERGED or not st.verify:
                return
            verdict = next_grid(Grid(self.problem, self.c, self.target, err, self.delta, st.tol,
                                     self.refinements, st.max_refinements, base))
            self.delta = verdict.delta
            self.refinements += verdict.counted
            if verdict.done:
                if verdict.coarse:
                    self.status = Status.DISCRETISATION
                return
            if verdict.steps is not None:
                self.problem = self.problem.refined(verdict.steps)
            self.loop(verdict.tol)


def arm_solve(problem: Problem, engine: Engine, yd: NDArray[np.float64],
              c_start: NDArray[np.float64], prep: Prepared, compile_s: float) -> SolveResult:
    """A solve of a stationary arm (``n = 0``) without a time limit: one call of the compiled
    loop, and its result built from the loop's buffers when it stopped where nothing is left
    to settle (as :func:`finished` makes it, without a :class:`Run`); else a run made of them
    is settled and finished.

    Parameters
    ----------
    problem : Problem
        A problem without motion, constraints or task.
    engine : Engine
        Its engine.
    yd, c_start : ndarray
        The checked target and start (copied).
    prep : Prepared
        The settings and the loop's options.
    compile_s : float
        Seconds of kernel loading before the solve.

    Returns
    -------
    SolveResult
        The result.

    Raises
    ------
    NonFiniteError
        The target or the start holds NaN or infinity.
    """
    t_start = time.perf_counter()
    c, errors, stats = c_start.copy(), np.empty(prep.st.max_iter + 1), prep.stats0.copy()
    sizes = problem._sizes
    e, y = np.empty(sizes[4]), np.empty(sizes[3])
    code = engine.solve_loop(c, yd, prep.iopt, prep.fopt, errors, stats, e, y)
    return _arm_result(problem, (code, c, errors, stats, e, y), yd, c_start, prep.st, t_start,
                       compile_s)


def arm_quick(problem: Problem, small: tuple[Any, ...], target: object, c0: object,
              prep: Prepared) -> SolveResult | None:
    """:func:`arm_solve` of a plain stationary arm whose target and start are already float
    vectors of the right lengths (their finiteness is checked by the loop), its loop compiled
    and its kernels' loading reported (:meth:`~endoik.kernels.adapter.Engine.run_loop`): no
    compile is left to count but a settling's, counted; None where any of that does not hold
    (nothing is run: the full path of the solve then checks and runs it).

    Parameters
    ----------
    problem : Problem
        A plain stationary arm.
    small : tuple
        What the solve reads of it (:func:`~endoik.solver.calls.small`), its default start
        given.
    target, c0 : object
        The call's target and start (None: the default start).
    prep : Prepared
        The call's settings and the loop's options.

    Returns
    -------
    SolveResult or None
        The result.

    Raises
    ------
    NonFiniteError
        The target or the start holds NaN or infinity.
    """
    engine, r, s, _plain, _arm, start = small
    if not prep.alone or type(target) is not _ARRAY or target.dtype is not _F64 or \
            target.shape != (r,) or not target.flags.carray:
        return None
    if c0 is None:
        c0 = start.copy()
    elif type(c0) is not _ARRAY or c0.dtype is not _F64 or c0.shape != (s,) or \
            not c0.flags.carray:
        return None
    st = prep.st
    t_start = _clock()
    ran = engine.run_loop(c0, target, prep.iopt, prep.fopt, prep.stats0, st.max_iter + 1)
    if ran is None:
        return None
    if ran[0] < 0 or ran[0] in _UNSETTLED_CODES:  # checks to raise, or a stop to settle
        before = compile_seconds()
        return with_compiles(_arm_result(problem, ran, target, c0, st, t_start, 0.0), before)
    return _arm_result(problem, ran, target, c0, st, t_start, 0.0)


def _arm_result(problem: Problem, ran: tuple[int, NDArray[np.float64], NDArray[np.float64],
                                             NDArray[np.float64], NDArray[np.float64],
                                             NDArray[np.float64]],
                yd: NDArray[np.float64], c_start: NDArray[np.float64], st: Settings,
                t_start: float, compile_s: float) -> SolveResult:
    """The result of a stationary arm's loop call ``ran = (code, c, errors, stats, e, y)``
    (see :func:`arm_solve`)."""
    code, c, errors, stats, e, y = ran
    if code < 0:  # a target or start that is not finite: the full checks say which
        problem.target(yd)
        problem.config(c_start, "c0")
    if code in _UNSETTLED_CODES:
        run = Run(problem=problem, c=c, target=yd, st=st, errors=errors, stats=stats, e=e, y=y,
                  h=float(stats[0]), it=int(stats[1]), div=float(stats[4]),
                  status=Status.from_code(code), t_start=t_start, err=float(stats[3]))
        run.settle()
        run.verify()
        return finished(run, c_start, compile_s)
    _h, its, evals, err, _div, _sigma = stats.tolist()
    status = _BY_CODE[code]
    if status is _CONVERGED and not err <= st.tol:  # as finished, the estimate being 0
        status = Status.MAX_ITER
    res = _deferred((status, c, int(its), e, yd, c_start, st, _clock() - t_start,
                     int(evals), problem, err, _loop_field, errors, stats, y, math.nan))
    if compile_s:  # no discretisation estimate, no refinement: those keep their defaults
        object.__setattr__(res, "compile_s", compile_s)
    return res


def finished(run: Run, c_start: NDArray[np.float64], compile_s: float) -> SolveResult:
    """The result of a finished :class:`Run` (its message, error history and details written
    when first read).

    A converged status is only ever returned once verified (or for a stationary arm).

    Parameters
    ----------
    run : Run
        The solve, its status set.
    c_start : ndarray
        The start.
    compile_s : float
        Seconds of kernel loading before the solve.

    Returns
    -------
    SolveResult
        The result.
    """
    assert run.status is not None
    status, st, err, delta, problem = run.status, run.st, run.err, float(run.delta), run.problem
    if status is _CONVERGED and not (err <= st.tol and (
            not st.verify or err + delta <= st.tol)):
        status = Status.DISCRETISATION if err <= st.tol else Status.MAX_ITER
    stats = run.stats
    res = _deferred((status, run.c, int(stats[1]), run.e, run.target, c_start, st,
                     time.perf_counter() - run.t_start, int(stats[2]), problem, err,
                     _loop_field, run.errors, stats, run.y, run.curvature))
    for name, value in (("discretisation_error", delta), ("refinements", run.refinements),
                        ("compile_s", compile_s)):
        object.__setattr__(res, name, value)
    return res


def _loop_field(name: str, result: SolveResult, errors: NDArray[np.float64],
                stats: NDArray[np.float64], y: NDArray[np.float64], curvature: float) -> Any:
    """A deferred field of ``result`` (see :data:`~endoik.solver.result.DEFERRED`) from the
    loop's record of ``||e||``, its statistics, the final output and the second-order test's
    curvature: ``error_norms`` (the record's first ``iterations + 1``, copied), ``details``
    or ``message`` (:func:`endoik.solver.messages.message` of its facts)."""
    if name == "error_norms":
        return errors[:result.iterations + 1].copy()
    if name == "details":
        out = {"div_bound": float(stats[4]), "h_final": float(stats[0]),
               "stationarity": float(stats[5])}
        if not math.isnan(curvature):
            out["curvature"] = curvature
        return out
    st = result.settings
    assert isinstance(st, Settings)
    return message(Facts(result.status, result.final_error, st.tol, int(stats[1]),
                         float(stats[4]), result.discretisation_error, result.problem.steps,
                         st.inverse, y, float(stats[5]), curvature=curvature))
