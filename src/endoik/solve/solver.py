"""The singularity-robust Jacobian inverse kinematics algorithm: iteration (17) and flow (16).

Every solve ends with a verification of the motion: the returned ``c`` is re-evaluated from
``c`` alone (:func:`recheck`, one compiled pass) on its RK4 grid and on a grid twice as fine,
and ``converged`` requires that the grid's error plus that discretisation estimate is within
``tol``. When the grid is too coarse it is refined and the iteration goes on
from the current ``c`` (a few iterations), up to ``max_refinements`` times.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, NamedTuple, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import (
    ChoiceError,
    InvalidInputError,
    InvalidTypeError,
    NonFiniteError,
    ShapeError,
)
from endoik.kernels.adapter import LoopOptions, compile_timer
from endoik.problem.problem import Problem
from endoik.solve.result import BatchResult, FlowSettings, Settings, SolveResult, norm
from endoik.solve.stationary import descend, escape, examine, polish
from endoik.solve.strategies import SRI, Inverse, PseudoInverse, StepRule, resolve
from endoik.status import _BY_CODE, RUNNING, Status

__all__ = ["MAX_ITER", "Replay", "replay", "restart_starts", "solve", "solve_flow", "solve_many"]

#: Largest accepted ``max_iter`` (the error history alone then takes 80 MB).
MAX_ITER = 10_000_000
#: Largest RK4 grid verification refines to.
MAX_VERIFY_STEPS = 1 << 20
FLOW_METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")
#: Stalled test (see engine.solve_loop): window, stationarity bound, relative progress bound.
STALL_WINDOW = 100
STALL_SIGMA = 1e-4
STALL_PROGRESS = 1e-6
#: How often a stop that is not at a local minimum is followed by an escape and more iterations.
SETTLE_ROUNDS = 12
#: Statuses that may end at a local minimum of ||e|| (see _Run.settle): the reach verdict.
_UNSETTLED = frozenset((Status.STALLED, Status.STEP_UNDERFLOW, Status.SINGULAR, Status.MAX_ITER))
#: Of those, the statuses that stay unless the point is a local minimum (the strategy's own
#: limits: the iteration is not continued for them).
_VERDICT_ONLY = frozenset((Status.SINGULAR, Status.MAX_ITER))
_CONVERGED = Status.CONVERGED
_F64 = np.dtype(np.float64)


def _settings(inverse: Any, step: Any, *, kappa: Any, h: Any, rcond: Any, tol: Any,
              max_iter: Any, div_bound: Any, time_limit: Any, verify: Any,
              max_refinements: Any, h_max: Any = None, grow: Any = None, shrink: Any = None,
              h_min: Any = None) -> Settings:
    """The validated :class:`Settings` of these arguments (memoised: see :func:`_prepared`)."""
    return _prepared(inverse, step, kappa, h, rcond, tol, max_iter, div_bound, time_limit,
                     verify, max_refinements, h_max, grow, shrink, h_min).st


class _Prepared(NamedTuple):
    """Settings and the first loop call's option arrays (never written by the kernels)."""

    st: Settings
    iopt: NDArray[np.int64]
    fopt: NDArray[np.float64]
    stats0: NDArray[np.float64]  # the loop's statistics before its first call


@lru_cache(maxsize=64, typed=True)
def _memo(*args: Any) -> _Prepared:
    return _prepare(*args)


def _prepared(*args: Any) -> _Prepared:
    """Settings and loop options of ``(inverse, step, kappa, h, rcond, tol, max_iter,
    div_bound, time_limit, verify, max_refinements, h_max, grow, shrink, h_min)``, validated
    once per distinct (typed) arguments: a small solve's Python layer is then one look-up."""
    try:
        return _memo(*args)
    except TypeError as exc:
        if isinstance(exc, InvalidInputError):
            raise
        return _prepare(*args)  # an unhashable argument: validated without the memo


def _prepare(inverse: Any, step: Any, kappa: Any, h: Any, rcond: Any, tol: Any, max_iter: Any,
             div_bound: Any, time_limit: Any, verify: Any, max_refinements: Any, h_max: Any,
             grow: Any, shrink: Any, h_min: Any) -> _Prepared:
    adaptive = {k: x for k, x in (("h_max", h_max), ("grow", grow), ("shrink", shrink),
                                  ("h_min", h_min)) if x is not None}
    st = _validated_settings(inverse, step, kappa=kappa, h=h, rcond=rcond, tol=tol,
                             max_iter=max_iter, div_bound=div_bound, time_limit=time_limit,
                             verify=verify, max_refinements=max_refinements, **adaptive)
    opts = _options(st, it0=0, it_end=st.max_iter, h=st.step.h0,
                          div=-1.0 if st.div_bound is None else st.div_bound, record=True)
    # iopt and fopt stay writable (the kernels never write them): every loop call then has
    # the same argument types, and Numba compiles the loop once
    stats0 = np.array((st.step.h0, 0.0, 0.0, 0.0, 0.0, 1.0))
    stats0.setflags(write=False)
    return _Prepared(st, opts.iopt, opts.fopt, stats0)


def _validated_settings(inverse: Any, step: Any, *, kappa: Any, h: Any, rcond: Any, tol: Any,
                        max_iter: Any, div_bound: Any, time_limit: Any, verify: Any,
                        max_refinements: Any, **adaptive: Any) -> Settings:
    inv, rule = resolve(inverse, step, kappa=kappa, h=h, rcond=rcond, **adaptive)
    if not isinstance(verify, bool):
        raise InvalidTypeError("verify", verify, "True or False")
    return Settings(
        inverse=inv, step=rule, tol=v.real("tol", tol, low=0.0, low_open=True),
        max_iter=v.integer("max_iter", max_iter, low=0, high=MAX_ITER),
        div_bound=None if div_bound is None else v.real("div_bound", div_bound, low=0.0,
                                                         low_open=True),
        time_limit=None if time_limit is None else v.real("time_limit", time_limit, low=0.0,
                                                           low_open=True),
        verify=verify,
        max_refinements=v.integer("max_refinements", max_refinements, low=0, high=20))


def _options(st: Settings, *, it0: int, it_end: int, h: float, div: float,
                   record: bool) -> LoopOptions:
    h_max, grow, shrink, h_min = st.step.engine()
    return LoopOptions(
        inverse=st.inverse.code, adaptive=st.step.adaptive, it0=it0, it_end=it_end,
        max_iter=st.max_iter, record=record, stall_window=STALL_WINDOW, kappa=st.inverse.kappa,
        h=h, tol=st.tol, div_bound=div, h_max=h_max, grow=grow, shrink=shrink, h_min=h_min,
        rcond=st.inverse.rcond, stall_sigma=STALL_SIGMA, stall_progress=STALL_PROGRESS)


def _timed(result: SolveResult) -> SolveResult:
    """A converged result of a problem with ``timing == "auto"`` timed to its speed limits
    (:func:`endoik.retime`); any other result as it is."""
    if getattr(result.problem, "timing", "fixed") != "auto" or result.status != _CONVERGED:
        return result
    from endoik.solve.timing import retime

    return retime(result)


def _check_problem(problem: Any) -> Problem:
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    return problem


def _load(problem: Problem) -> float:
    """Generate or load the problem's kernel module outside a solve's time; the seconds that
    took (now or before, when no solve reported them yet)."""
    return problem._engine.take_load_s()


def _start(problem: Problem, c0: Any) -> NDArray[np.float64]:
    return problem.default_start() if c0 is None else problem.config(c0, "c0")


def recheck(problem: Problem, c: NDArray[np.float64], target: NDArray[np.float64] | None
            ) -> tuple[float, float, NDArray[np.float64]]:
    """The motion at ``c`` re-evaluated from ``c`` alone: ``(||e||, estimate, e)`` on the RK4
    grid, with the estimate of ``||e(K(c)) - e(K_grid(c))||`` from the grid twice as fine.

    RK4 is of order 4, so ``K_N - K = (16/15) (K_N - K_2N)`` to leading order; with a task
    the estimate is of the task error, ``(16/15) ||e(K_N) - e(K_2N)||``. Infinity where a value
    is not finite. For a stationary arm (no motion to integrate) the estimate is 0 and ``e``
    is that of the kinematics. Without a ``target`` (no task) ``e`` is ``K_grid(c)``.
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
    """Estimate of ``||K(c) - K_grid(c)||`` (of the task error with a task and its
    ``target``) from the grid twice as fine: see :func:`recheck`."""
    return recheck(problem, c, target)[1]


def resolved_estimate(problem: Problem, c: NDArray[np.float64],
                      target: NDArray[np.float64], err: float, delta: float
                      ) -> tuple[float, int | None]:
    """The discretisation estimate ``delta`` of :func:`recheck` where its premise holds: on a
    grid that does not resolve the basis (:mod:`endoik.problem.resolution`) the motion is re-checked
    on the coarsest grid that does, and the estimate becomes ``|err_fine - err| + delta_fine``
    when that is larger. Returns the estimate and that grid's steps (the problem's own when
    it resolves the basis; None when no grid within :data:`MAX_VERIFY_STEPS` does)."""
    from endoik.problem.resolution import resolving_steps

    fine = resolving_steps(problem, MAX_VERIFY_STEPS)
    if fine is None or fine == problem.steps:
        return delta, fine
    err2, delta2, _e = recheck(problem.refined(fine), c, target)
    return max(delta, abs(err2 - err) + delta2), fine


def _finer(problem: Problem, delta: float, tol: float, base: int) -> int | None:
    """A grid whose discretisation error should be about tol / 10, or None past the limit."""
    ratio = delta / (0.1 * tol) if math.isfinite(delta) else 16.0 ** 4
    factor = min(16.0, max(2.0, ratio ** 0.25))
    steps = math.ceil(problem.steps * factor)
    if steps > min(MAX_VERIFY_STEPS, 64 * base):
        return None
    return steps


@dataclass
class _Run:
    """The state of one solve across its loop calls and verification passes."""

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

    def settle(self) -> None:
        """Whether the loop stopped at a local minimum of ``||e||`` (see
        :mod:`endoik.solve.stationary`): there the status is ``stalled`` whatever the strategy (one
        reach verdict); at a saddle the iteration goes on from a point of smaller ``||e||``
        along the direction of negative curvature, and where the point is not stationary (a
        cycle, a direction that does not descend) from one gradient step, with half the step
        for a fixed step. Where that goes nowhere, a least-squares descent beside the loop
        (:func:`endoik.solve.stationary.polish`) finds the nearest local minimum. ``max_iter`` and
        ``singular`` stay unless the point, or the local minimum found from it, is a local
        minimum of ``||e||`` above ``tol`` (then ``stalled`` there)."""
        st = self.st
        polished = False
        for rnd in range(SETTLE_ROUNDS + 1):
            if self.status not in _UNSETTLED:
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
            opts = _options(st, it0=self.it, it_end=it_end, h=self.h, div=self.div,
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
        """Re-check the returned c on the grid and against a finer grid (see :func:`recheck`);
        refine and go on if the grid is too coarse for ``tol``."""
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
            fine: int | None = self.problem.steps
            if err + self.delta <= st.tol:
                self.delta, fine = resolved_estimate(self.problem, self.c, self.target, err,
                                                     self.delta)
                if fine is None:
                    self.status = Status.DISCRETISATION
                    return
                if err + self.delta <= st.tol:
                    return
            if self.refinements >= st.max_refinements:
                self.status = Status.DISCRETISATION
                return
            self.refinements += 1
            if fine is not None and fine != self.problem.steps:  # the basis is not resolved
                self.problem = self.problem.refined(fine)
                tol = 0.5 * st.tol
            elif self.delta <= 0.25 * st.tol:
                tol = st.tol - 2.0 * self.delta  # the grid is fine: iterate a little further
            else:
                steps = _finer(self.problem, self.delta, st.tol, base)
                if steps is None:
                    self.status = Status.DISCRETISATION
                    return
                self.problem = self.problem.refined(steps)
                tol = 0.5 * st.tol
            self.loop(tol)


def _message(status: Status, *, err: float, tol: float, it: int, div: float = 0.0,
             delta: float = 0.0, steps: int = 0, inverse: Inverse | None = None,
             y: NDArray[np.float64] | None = None, sigma: float = 1.0, theta: float = 0.0,
             flow: bool = False, curvature: float = math.nan) -> str:
    """The status in words, with facts that do not contradict the settings."""
    what = "integrator steps" if flow else "iterations"
    if status == Status.CONVERGED:
        return (f"converged: ||e|| = {err:.3g} on {steps} RK4 steps, discretisation estimate "
                f"{delta:.2g}, within tol = {tol:g} after {it} {what}")
    if status == Status.MAX_ITER:
        return (f"iteration limit reached ({it} iterations, ||e|| = {err:.3g}); "
                f"{status.fix}")
    if status == Status.DIVERGED:
        return f"diverged: ||e|| = {err:.3g} grew past div_bound = {div:g}; {status.fix}"
    if status == Status.NON_FINITE:
        return (f"non-finite: the model produced NaN or infinity at iteration {it}; "
                f"{status.fix}")
    if status == Status.SINGULAR:
        if isinstance(inverse, PseudoInverse):
            return (f"singular configuration at iteration {it}: the dexterity matrix D has "
                    f"rank below r, so the pseudo-inverse does not exist; {status.fix}")
        kappa = inverse.kappa if isinstance(inverse, SRI) else 0.0
        return (f"numerically singular at iteration {it}: kappa I + D (kappa = {kappa:g}) "
                "could not be factorised, so the Jacobian's entries are too large to be "
                "represented (the configuration is near a pole of the model, such as tan at "
                "pi/2); check the model's domain or start elsewhere")
    if status == Status.STEP_UNDERFLOW:
        return (f"no step size reduced ||e|| = {err:.3g} at iteration {it} (the step fell "
                f"below h_min); {status.fix}")
    if status == Status.STALLED:
        if sigma >= STALL_SIGMA:
            return (f"stalled at iteration {it}: ||e|| = {err:.3g} stopped decreasing though "
                    f"the point is not stationary (||J* e|| / (|J| ||e||) = {sigma:.2g}): the "
                    "iteration cycles; lower `h` or use step=AdaptiveStep()")
        point = "" if y is None else f"; the closest point reached is K(c) = {np.round(y, 6)}"
        if math.isnan(curvature):
            return (f"stalled at iteration {it}: ||e|| = {err:.3g} stopped decreasing at a "
                    f"stationary point of ||e||^2 (||J* e|| / (|J| ||e||) = {sigma:.1e}); the "
                    f"target may be out of reach from this start{point}")
        return (f"stalled at iteration {it}: ||e|| = {err:.3g} at a local minimum of ||e|| "
                f"(||J* e|| / (|J| ||e||) = {sigma:.1e}, no direction of negative curvature: "
                f"smallest relative curvature {curvature:.2g}); the target is out of reach "
                f"from this start{point}")
    if status == Status.TIME_LIMIT:
        return (f"wall-time limit reached after {it} iterations (||e|| = {err:.3g}); "
                f"{status.fix}")
    if status == Status.HORIZON:
        return (f"flow horizon reached (theta = {theta:g}, ||e|| = {err:.3g}); {status.fix}")
    if status == Status.DISCRETISATION:
        return (f"discretisation: ||e|| = {err:.3g} on the RK4 grid of {steps} steps, but the "
                f"motion's error estimate {delta:.2g} keeps ||e|| + estimate above tol = "
                f"{tol:g} after refining; {status.fix}")
    return f"{status}: {status.fix}"


def _result(run: _Run, c_start: NDArray[np.float64], compile_s: float) -> SolveResult:
    assert run.status is not None
    return _finished(run.problem, run.status, run.c, c_start, run.target, run.st, run.errors,
                     run.stats, run.e, run.y, run.err, float(run.delta), run.refinements,
                     compile_s, run.t_start, run.curvature)


def _constrained(problem: Problem, objective: Any) -> bool:
    return bool(problem.constraints) or objective is not None


_F = TypeVar("_F", bound=Callable[..., Any])


def _counting_compiles(func: _F) -> _F:
    """``func`` whose result (a SolveResult or BatchResult) has Numba's compile seconds during
    the call added to its ``compile_s`` (kernels compile at their first call, in the solve)."""

    @functools.wraps(func)
    def counted(*args: Any, **kwargs: Any) -> Any:
        with compile_timer() as jit:
            result = func(*args, **kwargs)
        if jit.seconds:  # the result is new and not yet seen by anyone
            object.__setattr__(result, "compile_s", result.compile_s + jit.seconds)
        return result

    return cast(_F, counted)


@_counting_compiles
def solve(problem: Problem, target: Any, c0: Any = None, *, inverse: Inverse | str | None = None,
          step: StepRule | str | None = None, tol: float = 1e-6, max_iter: int = 10_000,
          div_bound: float | None = None, time_limit: float | None = None,
          objective: Any = None, verify: bool = True, max_refinements: int = 4,
          kappa: float | None = None, h: float | None = None, rcond: float | None = None,
          h_max: float | None = None, grow: float | None = None, shrink: float | None = None,
          h_min: float | None = None, restarts: int = 0, seed: int = 0) -> SolveResult:
    """Solve ``K(c) = y_d`` by iteration (17): ``c <- c - h J^#(c) (K(c) - y_d)``.

    Parameters
    ----------
    problem : Problem
        The inverse kinematics problem.
    target : array_like, shape (r,)
        The task-space point ``y_d``.
    c0 : array_like, shape (s,), optional
        The start, default :meth:`Problem.default_start`.
    inverse : Inverse or str, optional
        ``SRI(kappa)`` (default, eq. (13)), ``PseudoInverse(rcond)`` or ``Transpose()``, or
        the names ``"sri"``, ``"pinv"``, ``"transpose"``.
    step : StepRule or str, optional
        ``AdaptiveStep()`` (the default) or ``FixedStep(h)`` (the paper's iteration, also
        what the shorthand ``h=`` alone gives), or the names ``"adaptive"``, ``"fixed"``.
    tol : float
        The motion must reach the target within ``tol`` (Euclidean norm of e).
    max_iter : int
        Iteration limit, all grids together.
    div_bound : float, optional
        ``||e||`` past which the solve has diverged, default ``1e8 max(1, ||e0||)``.
    time_limit : float, optional
        Wall-time limit in seconds, honoured within a few percent.
    objective : optional
        An objective among the solutions, e.g. ``MinNorm()`` (see :mod:`endoik.solve.objectives`).
    verify : bool
        Verify the motion beyond the RK4 grid (default True); without it, ``converged`` means
        only that the grid's map is within ``tol``.
    max_refinements : int
        How often verification may refine the grid or tighten the tolerance.
    restarts : int
        Where the solve from ``c0`` does not converge, try up to ``restarts`` more starts
        (see :func:`restart_starts`) and return the first that converges, else the one of
        least ``final_error``; ``details["restarts"]`` says how many were tried and which
        was returned. ``infeasible`` is returned only when every start ended so.
    seed : int
        The seed of the restarts' starts (the same seed, the same starts).
    kappa, h, rcond, h_max, grow, shrink, h_min : float, optional
        The paper's shorthand: ``kappa=0.5, h=0.1`` is exactly ``inverse=SRI(0.5),
        step=FixedStep(0.1)``; the adaptive settings go with ``step="adaptive"``. A shorthand
        that conflicts with an explicit strategy is refused.

    Returns
    -------
    SolveResult
        Its ``status`` says how the solve ended and ``message`` what to change. For a
        problem timed automatically (``Problem(..., T="auto")``, a robot's default) a
        converged motion is rescaled to the shortest horizon meeting the speed limits
        (:func:`endoik.retime`; ``details["timing"]``).

    Raises
    ------
    InvalidInputError
        A parameter of the wrong type, shape or range (the exception names it).
    """
    if type(problem) is not Problem:
        problem = _check_problem(problem)
    if restarts or seed:
        return _restarted(problem, target, c0, restarts, seed, {
            "inverse": inverse, "step": step, "tol": tol, "max_iter": max_iter,
            "div_bound": div_bound, "time_limit": time_limit, "objective": objective,
            "verify": verify, "max_refinements": max_refinements, "kappa": kappa, "h": h,
            "rcond": rcond, "h_max": h_max, "grow": grow, "shrink": shrink, "h_min": h_min})
    st, iopt, fopt, stats0 = _prepared(inverse, step, kappa, h, rcond, tol, max_iter,
                                       div_bound, time_limit, verify, max_refinements, h_max,
                                       grow, shrink, h_min)
    n, _m, _p, r, dim = problem._sizes
    yd = _target(problem, target, r)
    c_start = _c0(problem, c0)
    if problem.constraints or objective is not None:
        from endoik.solve.constrained import solve_constrained

        return _timed(solve_constrained(problem, yd, c_start, settings=st,
                                        objective=objective))
    engine = problem._engine
    compile_s = engine.take_load_s()
    t_start = time.perf_counter()
    c = c_start.copy()
    errors = np.empty(st.max_iter + 1)
    stats = stats0.copy()
    e = np.empty(dim)
    y = np.empty(r)
    if st.time_limit is None:  # one call of the compiled loop to the end
        code = engine.solve_loop(c, yd, iopt, fopt, errors, stats, e, y)
        if code < 0:  # a target or start that is not finite: the full checks say which
            problem.target(target)
            problem.config(c_start, "c0")
        status = _BY_CODE[code]
        if n == 0 and status not in _UNSETTLED:  # no motion: the loop's error is the error
            return _timed(_finished(problem, status, c, c_start, yd, st, errors, stats, e,
                                    y, float(stats[3]), 0.0, 0, compile_s, t_start))
        run = _Run(problem=problem, c=c, target=yd, st=st, errors=errors, stats=stats, e=e,
                   y=y, h=float(stats[0]), it=int(stats[1]), div=float(stats[4]),
                   status=status, t_start=t_start, err=float(stats[3]))
    else:
        run = _Run(problem=problem, c=c, target=yd, st=st, errors=errors, stats=stats, e=e,
                   y=y, h=st.step.h0, div=-1.0 if st.div_bound is None else st.div_bound,
                   t_start=t_start)
        run.loop(st.tol)
    run.settle()
    run.verify()
    return _timed(_result(run, c_start, compile_s))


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
    """
    from endoik.constraints import JointLimits

    count = v.integer("restarts", count, low=0, high=10_000)
    seed = v.integer("seed", seed, low=0)
    base = _start(problem, c0)
    mb = problem.m * problem.b
    lo = np.full(problem.p, -math.inf)
    hi = np.full(problem.p, math.inf)
    names = [str(x) for x in problem.model.x]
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


def _restarted(problem: Problem, target: Any, c0: Any, restarts: Any, seed: Any,
               kw: dict[str, Any]) -> SolveResult:
    """:func:`solve` from ``c0``, then from the starts of :func:`restart_starts` until one
    converges; the first converged, else the least ``final_error`` (``infeasible`` only where
    every start ended so)."""
    starts = restart_starts(problem, c0, restarts, seed)
    t0 = time.perf_counter()
    tried = [solve(problem, target, c0, **kw)]
    for c in starts:
        if tried[-1].converged:
            break
        tried.append(solve(problem, target, c, **kw))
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


def _target(problem: Problem, target: Any, r: int) -> NDArray[np.float64]:
    """The target checked (:meth:`Problem.target`); a writable float vector of the right
    length ``r`` is taken as it is, its finiteness checked by the compiled loop."""
    if type(target) is np.ndarray and target.dtype is _F64 and target.shape == (r,) and \
            problem.task is None and v.owned(target):
        return target
    return problem.target(target)


def _c0(problem: Problem, c0: Any) -> NDArray[np.float64]:
    """The start checked (:meth:`Problem.config`), as :func:`_target`; None is the default."""
    if type(c0) is np.ndarray and c0.dtype is _F64 and c0.shape == (problem.s,) and \
            v.owned(c0):
        return c0
    return _start(problem, c0)


def _finished(problem: Problem, status: Status, c: NDArray[np.float64],
              c_start: NDArray[np.float64], yd: NDArray[np.float64], st: Settings,
              errors: NDArray[np.float64], stats: NDArray[np.float64], e: NDArray[np.float64],
              y: NDArray[np.float64], err: float, delta: float, refinements: int,
              compile_s: float, t_start: float, curvature: float = math.nan) -> SolveResult:
    """The result of a solve (its message written when first read)."""
    # a converged status is only ever returned once verified (or for a stationary arm)
    if status is _CONVERGED and not (err <= st.tol and (
            not st.verify or err + delta <= st.tol)):
        status = Status.DISCRETISATION if err <= st.tol else Status.MAX_ITER
    h_final, its, evals, _err, div, sigma = stats.tolist()
    it = int(its)
    return SolveResult._deferred({
        "status": status, "c": c, "iterations": it, "error_norms": errors[: it + 1].copy(),
        "error": e, "target": yd, "c0": c_start, "settings": st,
        "time_s": time.perf_counter() - t_start, "evaluations": int(evals),
        "problem": problem, "discretisation_error": delta, "refinements": refinements,
        "_final_error": err,
        "compile_s": compile_s,
        "details": {"div_bound": div, "h_final": h_final, "stationarity": sigma,
                    **({} if math.isnan(curvature) else {"curvature": curvature})},
        "_message_source": (_message_of, status, err, st.tol, it, div, delta, problem.steps,
                            st.inverse, y, sigma, curvature)})


def _message_of(status: Status, err: float, tol: float, it: int, div: float, delta: float,
                steps: int, inverse: Inverse, y: NDArray[np.float64], sigma: float,
                curvature: float) -> str:
    return _message(status, err=err, tol=tol, it=it, div=div, delta=delta, steps=steps,
                    inverse=inverse, y=y, sigma=sigma, curvature=curvature)


def _matrix_rows(name: str, value: Any, cols: int, rows: int | None = None
                 ) -> NDArray[np.float64]:
    """A finite (P, cols) float array (one row of length cols is taken as P rows when given)."""
    arr = v.array(name, value)
    if arr.ndim == 1 and rows is not None:
        arr = np.tile(v.vector(name, arr, cols), (rows, 1))
    want = f"shape ({rows if rows is not None else 'P'}, {cols})" + \
        (f" or ({cols},)" if rows is not None else " with P >= 1")
    if arr.ndim != 2 or arr.shape[1] != cols or arr.shape[0] < 1 or \
            (rows is not None and arr.shape[0] != rows):
        raise ShapeError(name, f"array of shape {arr.shape}", want)
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, "array with NaN or infinity", "finite numbers")
    return v.own(arr)


@_counting_compiles
def solve_many(problem: Problem, targets: Any, c0s: Any = None, *,
               inverse: Inverse | str | None = None, step: StepRule | str | None = None,
               tol: float = 1e-6, max_iter: int = 10_000, div_bound: float | None = None,
               verify: bool = True, max_refinements: int = 4, record: bool = False,
               kappa: float | None = None, h: float | None = None, rcond: float | None = None,
               h_max: float | None = None, grow: float | None = None,
               shrink: float | None = None, h_min: float | None = None) -> BatchResult:
    """Many independent solves of iteration (17) for one problem, on Numba's number of threads
    (:func:`numba.get_num_threads`: all cores unless ``NUMBA_NUM_THREADS`` or
    :func:`numba.set_num_threads` say otherwise).

    Row ``i`` equals :func:`solve` of ``(targets[i], c0s[i])`` with the same settings, bit
    for bit, verification included (rows whose grid proves too coarse are refined exactly as
    :func:`solve` refines them). A problem with constraints (a robot's, by default) is solved
    row by row with :func:`solve`, in this thread; one timed automatically (``T="auto"``) is
    refused, since each of its motions would get a horizon of its own.

    Parameters
    ----------
    problem : Problem
        The inverse kinematics problem.
    targets : array_like, shape (P, r)
        One target per solve.
    c0s : array_like, shape (P, s) or (s,), optional
        One start per solve, one start for all, or None (the default start).
    record : bool
        Return the error histories as ``error_norms`` (P, max_iter + 1), NaN-padded.
    **settings
        As for :func:`solve` (no ``time_limit`` or ``objective``).

    Returns
    -------
    BatchResult
    """
    problem = _check_problem(problem)
    st = _settings(inverse, step, kappa=kappa, h=h, rcond=rcond, tol=tol, max_iter=max_iter,
                   div_bound=div_bound, time_limit=None, verify=verify,
                   max_refinements=max_refinements, h_max=h_max, grow=grow, shrink=shrink,
                   h_min=h_min)
    if not isinstance(record, bool):
        raise InvalidTypeError("record", record, "True or False")
    if getattr(problem, "timing", "fixed") == "auto":
        raise InvalidInputError("problem", problem, "a problem of a fixed horizon (T='auto' "
                                "times each motion to a horizon of its own; give the problem "
                                "its T, or solve the rows one by one with endoik.solve)")
    if problem.task is not None:
        Y = _task_targets(problem, targets)
    else:
        Y = _matrix_rows("targets", targets, problem.r)
    P = Y.shape[0]
    C0 = np.tile(problem.default_start(), (P, 1)) if c0s is None else \
        _matrix_rows("c0s", c0s, problem.s, P)
    if problem.constraints:  # the constrained step is not compiled: each row by solve
        return _row_by_row(problem, Y, C0, st, record)
    if record and P * (st.max_iter + 1) > 50_000_000:
        raise InvalidInputError("record", record, f"False for {P} solves of up to {st.max_iter} "
                                "iterations (the histories would exceed 400 MB)")
    compile_s = _load(problem)
    C = C0.copy()
    errors = np.full((P, st.max_iter + 1) if record else (P, 1), np.nan)
    statuses = np.zeros(P, dtype=np.int64)
    stats = np.zeros((P, 6))
    E = np.empty((P, problem.dim))
    Yout = np.empty((P, problem.r))
    div = np.full(P, -1.0 if st.div_bound is None else st.div_bound)
    opts = _options(st, it0=0, it_end=st.max_iter, h=st.step.h0, div=-1.0, record=record)
    t0 = time.perf_counter()
    problem.engine.solve_batch(C, Y, opts, div, errors, statuses, stats, E, Yout)
    final = stats[:, 3].copy()  # the norms solve reports, from the same compiled code
    delta = np.zeros(P)
    if problem.n:
        # every row re-evaluated from its c alone, and against the grid twice as fine
        chk = problem.engine.recheck(C, Y, problem.refined(2 * problem.steps))
        final, delta = chk[:, 0].copy(), chk[:, 1].copy()
        good = np.all(np.isfinite(chk[:, 2:]), axis=1)
        E[good] = chk[good, 2:]
    codes = statuses.copy()
    converged = codes == Status.CONVERGED.code
    unsettled = np.isin(codes, [x.code for x in _UNSETTLED])
    if st.verify and problem.n:
        from endoik.problem.resolution import resolving_steps

        if resolving_steps(problem, MAX_VERIFY_STEPS) != problem.steps:
            unsettled |= converged  # the grid does not resolve the basis: as solve checks
        redo = np.flatnonzero((converged & ~(final + delta <= st.tol)) | unsettled)
    else:
        redo = np.flatnonzero(unsettled)
    redone: dict[int, SolveResult] = {}
    for i in redo:  # a grid too coarse, a stop to examine: exactly what solve does
        res = solve(problem, Y[i], C0[i], inverse=st.inverse, step=st.step, tol=st.tol,
                    max_iter=st.max_iter, div_bound=st.div_bound, verify=st.verify,
                    max_refinements=st.max_refinements)
        codes[i], C[i], final[i], delta[i] = res.status.code, res.c, res.final_error, \
            res.discretisation_error
        stats[i, 1], stats[i, 2] = res.iterations, res.evaluations
        if record:
            errors[i, :] = np.nan
            errors[i, : res.iterations + 1] = res.error_norms
        redone[int(i)] = res
    elapsed = time.perf_counter() - t0
    facts = _BatchFacts(st=st, codes=codes, final=final, stats=stats, delta=delta, Yout=Yout,
                        steps=problem.steps, redone=redone)
    return BatchResult._deferred({
        "status": Status.names(codes), "iterations": stats[:, 1].astype(np.int64),
        "final_error": final, "c": C, "evaluations": stats[:, 2].astype(np.int64),
        "error_norms": errors if record else None, "settings": st, "time_s": elapsed,
        "targets": Y, "c0": C0, "discretisation_error": delta, "compile_s": compile_s,
        "_message_source": facts})


def _row_by_row(problem: Problem, Y: NDArray[np.float64], C0: NDArray[np.float64],
                st: Settings, record: bool) -> BatchResult:
    """:func:`solve_many` of a constrained problem: row ``i`` is :func:`solve` of
    ``(Y[i], C0[i])`` with the settings ``st``."""
    P = Y.shape[0]
    compile_s = _load(problem)
    t0 = time.perf_counter()
    results = {i: solve(problem, Y[i], C0[i], inverse=st.inverse, step=st.step, tol=st.tol,
                        max_iter=st.max_iter, div_bound=st.div_bound, verify=st.verify,
                        max_refinements=st.max_refinements) for i in range(P)}
    elapsed = time.perf_counter() - t0
    rows = [results[i] for i in range(P)]
    codes = np.array([r.status.code for r in rows], dtype=np.int64)
    final = np.array([r.final_error for r in rows])
    delta = np.array([r.discretisation_error for r in rows])
    stats = np.zeros((P, 6))
    stats[:, 1] = [r.iterations for r in rows]
    stats[:, 2] = [r.evaluations for r in rows]
    errors = None
    if record:
        errors = np.full((P, st.max_iter + 1), np.nan)
        for i, r in enumerate(rows):
            errors[i, : r.iterations + 1] = r.error_norms
    facts = _BatchFacts(st=st, codes=codes, final=final, stats=stats, delta=delta,
                        Yout=np.zeros((P, problem.r)), steps=problem.steps, redone=results)
    return BatchResult._deferred({
        "status": Status.names(codes), "iterations": stats[:, 1].astype(np.int64),
        "final_error": final, "c": np.array([r.c for r in rows]).reshape(P, problem.s),
        "evaluations": stats[:, 2].astype(np.int64), "error_norms": errors, "settings": st,
        "time_s": elapsed, "targets": Y, "c0": C0.copy(), "discretisation_error": delta,
        "compile_s": compile_s + sum(r.compile_s for r in rows), "_message_source": facts})


@dataclass(frozen=True)
class _BatchFacts:
    """What the per-row messages of a batch are made of (they are written when first read)."""

    st: Settings
    codes: NDArray[np.int64]
    final: NDArray[np.float64]
    stats: NDArray[np.float64]
    delta: NDArray[np.float64]
    Yout: NDArray[np.float64]
    steps: int
    redone: dict[int, SolveResult]

    def __call__(self) -> tuple[str, ...]:
        st = self.st
        out = []
        for i, code in enumerate(self.codes):
            if i in self.redone:
                out.append(self.redone[i].message)
                continue
            out.append(_message(Status.from_code(int(code)), err=float(self.final[i]),
                                tol=st.tol, it=int(self.stats[i, 1]),
                                div=float(self.stats[i, 4]), delta=float(self.delta[i]),
                                steps=self.steps, inverse=st.inverse, y=self.Yout[i],
                                sigma=float(self.stats[i, 5])))
        return tuple(out)


def _task_targets(problem: Problem, targets: Any) -> NDArray[np.float64]:
    """Rows of flat targets for a problem with a task: a sequence of what
    :meth:`Problem.target` accepts (4x4 poses for a pose task), or rows already flat."""
    if isinstance(targets, (str, bytes)):
        raise InvalidTypeError("targets", targets, "a sequence of targets")
    try:
        arr = np.asarray(targets, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError("targets", targets, "a sequence of targets") from exc
    if arr.ndim < 2 or arr.shape[0] < 1:
        raise ShapeError("targets", f"array of shape {arr.shape}", "a sequence of targets")
    rows = [problem.target(row, f"targets[{i}]") for i, row in enumerate(arr)]
    return np.ascontiguousarray(np.array(rows, dtype=np.float64))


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
    problem = _check_problem(problem)
    inv, rule = resolve(inverse, step, kappa=kappa, h=h, **adaptive)
    n_it = v.integer("iterations", iterations, low=0, high=MAX_ITER)
    tol_ = None if tol is None else v.real("tol", tol, low=0.0, low_open=True)
    yd = problem.target(target)
    c = _start(problem, c0).copy()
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


@_counting_compiles
def solve_flow(problem: Problem, target: Any, c0: Any = None, *,
               inverse: SRI | None = None, kappa: float | None = None, gamma: float = 1.0,
               tol: float = 1e-6, theta_max: float = 200.0, rtol: float = 1e-8,
               atol: float = 1e-10, method: str = "LSODA", verify: bool = True) -> SolveResult:
    """Integrate the flow (16) ``dc/dtheta = -gamma J^SRI(c) (K(c) - y_d)`` with SciPy.

    Parameters
    ----------
    problem : Problem
    target : array_like, shape (r,)
    c0 : array_like, shape (s,), optional
    inverse : SRI, optional
        The inverse of the flow; ``kappa=`` is its shorthand (default 0.5).
    gamma : float
        The gain gamma > 0 of (16).
    tol : float
        Stop when ``||e|| <= tol``; ``converged`` also requires the motion's verification.
    theta_max : float
        Flow horizon (status ``horizon`` when reached).
    rtol, atol, method
        SciPy ``solve_ivp`` settings.
    verify : bool
        Verify the motion beyond the RK4 grid (no refinement: a grid too coarse ends with
        status ``discretisation``).

    Returns
    -------
    SolveResult
        ``iterations`` counts the integrator's accepted steps, ``evaluations`` its
        right-hand-side evaluations, ``error_norms`` holds ``||e||`` at the accepted steps.
    """
    from scipy.integrate import solve_ivp

    problem = _check_problem(problem)
    if problem.constraints:
        raise InvalidInputError("problem", problem, "a problem without constraints (solve "
                                "it with endoik.solve; the flow does not keep constraints)")
    inv, _rule = resolve(inverse, None, kappa=kappa)
    if not isinstance(inv, SRI):
        raise InvalidInputError("inverse", inverse, "SRI(kappa): the flow (16) uses the "
                                "singularity-robust inverse")
    gamma = v.real("gamma", gamma, low=0.0, low_open=True)
    tol = v.real("tol", tol, low=0.0, low_open=True)
    theta_max = v.real("theta_max", theta_max, low=0.0, low_open=True)
    rtol = v.real("rtol", rtol, low=1e-13, high=1.0)
    atol = v.real("atol", atol, low=0.0, low_open=True)
    if not isinstance(method, str) or method not in FLOW_METHODS:
        raise ChoiceError("method", method, FLOW_METHODS)
    if not isinstance(verify, bool):
        raise InvalidTypeError("verify", verify, "True or False")
    st = FlowSettings(inverse=inv, gamma=gamma, tol=tol, theta_max=theta_max, rtol=rtol,
                      atol=atol, method=method, verify=verify)
    yd = problem.target(target)
    c_start = _start(problem, c0)
    compile_s = _load(problem)
    eng = problem.engine
    evals = [0]
    last: dict[str, Any] = {"c": c_start.copy(), "theta": 0.0}

    class _NonFiniteFlowError(Exception):
        """The model produced NaN or infinity: the flow cannot go on."""

    def rhs(_theta: float, c: NDArray[np.float64]) -> NDArray[np.float64]:
        evals[0] += 1
        if not np.all(np.isfinite(c)):
            raise _NonFiniteFlowError
        ok, y, J = eng.forward(c, True)
        if ok and problem.task is not None:
            e, Ey = problem.task.error_and_jacobian(y, yd)
            J = Ey @ J
        else:
            e = y - yd
        d = eng.direction(J, e, inv.code, inv.kappa, 0.0) if ok else None
        if d is None:
            raise _NonFiniteFlowError
        return -gamma * d

    def reached(theta: float, c: NDArray[np.float64]) -> float:
        if not np.all(np.isfinite(c)):
            raise _NonFiniteFlowError
        ok, y, _J = eng.forward(c, False)
        err_c = norm(problem.task_error(y, yd))
        if not ok or not math.isfinite(err_c):
            raise _NonFiniteFlowError
        if theta >= last["theta"]:
            last["c"], last["theta"] = c.copy(), float(theta)
        # fire at half the tolerance so that the root finder's overshoot stays below tol
        return err_c - 0.5 * tol

    reached.terminal = True  # type: ignore[attr-defined]
    t_run = time.perf_counter()
    try:
        sol = solve_ivp(rhs, (0.0, theta_max), c_start, method=method, rtol=rtol, atol=atol,
                        events=reached)
    except _NonFiniteFlowError:
        sol = None
    if sol is None or not np.all(np.isfinite(sol.y)):
        status = Status.NON_FINITE
        c = np.asarray(last["c"])
        theta_final = float(last["theta"])
        norms = np.array([norm(problem.task_error(problem.kinematics(c), yd)), math.nan])
        steps_taken = 0
    else:
        c = sol.y[:, -1].copy()
        theta_final = float(sol.t[-1])
        norms = np.array([
            norm(problem.task_error(eng.forward(sol.y[:, i].copy(), False)[1], yd))
            for i in range(sol.y.shape[1])])
        steps_taken = sol.y.shape[1] - 1
        status = Status.CONVERGED if norms[-1] <= tol else Status.HORIZON
        if not np.isfinite(norms[-1]):
            status = Status.NON_FINITE
    _ok, y, _J = eng.forward(c, False)
    e = problem.task_error(y, yd)
    err = norm(e)
    delta = discretisation_error(problem, c, yd)
    if status == Status.CONVERGED and verify and not err + delta <= tol:
        status = Status.DISCRETISATION
    msg = _message(status, err=err, tol=tol, it=steps_taken, delta=delta, steps=problem.steps,
                   inverse=inv, y=y, theta=theta_final, flow=True)
    return SolveResult(status=status, c=c, iterations=steps_taken, error_norms=norms, error=e,
                       target=yd, c0=c_start, settings=st,
                       time_s=time.perf_counter() - t_run, evaluations=evals[0], message=msg,
                       problem=problem, discretisation_error=delta, compile_s=compile_s,
                       details={"theta_final": theta_final})
