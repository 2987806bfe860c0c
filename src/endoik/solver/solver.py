"""The singularity-robust Jacobian inverse kinematics algorithm, iteration (17): :func:`solve`.

Every solve ends with a verification of the motion (:mod:`endoik.solver.verify`): the returned
``c`` is re-evaluated from ``c`` alone on its RK4 grid and on a grid twice as fine, and
``converged`` requires that the grid's error plus that discretisation estimate is within
``tol``. When the grid is too coarse it is refined and the iteration goes on from the current
``c`` (a few iterations), up to ``max_refinements`` times. Many solves at once are
:func:`endoik.solve_many` (:mod:`endoik.solver.batch`), the flow (16) :func:`endoik.solve_flow`
(:mod:`endoik.solver.flow`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.kernels.adapter import compile_seconds
from endoik.problem.problem import Problem
from endoik.solver.batch import solve_many
from endoik.solver.calls import (
    c0_of,
    check_problem,
    prepared_of,
    small,
    start,
    target_of,
    timed,
    with_compiles,
)
from endoik.solver.flow import solve_flow
from endoik.solver.iteration import Run, arm_quick, arm_solve, finished
from endoik.solver.options import (
    MAX_ITER,
    Options,
    Prepared,
    options_of,
    prepared,
    robot_options,
)
from endoik.solver.replay import Replay, replay
from endoik.solver.restarts import restart_starts, restarted
from endoik.solver.result import SolveResult
from endoik.solver.verify import discretisation_error, recheck, resolved_estimate
from endoik.status import Status

if TYPE_CHECKING:
    from typing_extensions import Unpack

    from endoik.kernels.adapter import Engine
    from endoik.solver.options import SolveKeywords

_F64 = np.dtype(np.float64)

__all__ = ["MAX_ITER", "Replay", "discretisation_error", "recheck", "replay", "resolved_estimate",
           "restart_starts", "solve", "solve_flow", "solve_many", "solve_unless"]


def solve(problem: Problem, target: Any, c0: Any = None, *, options: Options | None = None,
          **settings: Unpack[SolveKeywords]) -> SolveResult:
    """Solve ``K(c) = y_d`` by iteration (17): ``c <- c - h J^#(c) (K(c) - y_d)``.

    Parameters
    ----------
    problem : Problem
        The inverse kinematics problem.
    target : array_like, shape (r,)
        The task-space point ``y_d``.
    c0 : array_like, shape (s,), optional
        The start, default :meth:`Problem.default_start`.
    options : Options, optional
        Every setting at once (see :class:`endoik.Options`); the keywords override its own.
    **settings
        The fields of :class:`endoik.Options` a solve takes: ``inverse`` (``SRI(kappa)``, the
        default, eq. (13), ``PseudoInverse(rcond)``, ``Transpose()`` or their names),
        ``step`` (``AdaptiveStep()``, the default, or ``FixedStep(h)``, the paper's
        iteration), ``tol`` (the motion must reach the target within ``tol``), ``max_iter``,
        ``div_bound``, ``time_limit``, ``objective`` (e.g. ``MinNorm()``, see
        :mod:`endoik.solver.objectives`), ``verify``, ``max_refinements``, ``restarts`` (where
        the solve from ``c0`` does not converge, try up to ``restarts`` more starts, see
        :func:`restart_starts`, and return the first that converges, else the one of least
        ``final_error``; ``details["restarts"]`` says what was tried), ``seed`` (the
        restarts' seed) and the paper's shorthand ``kappa``, ``h``, ``rcond``, ``h_max``,
        ``grow``, ``shrink``, ``h_min``: ``kappa=0.5, h=0.1`` is exactly
        ``inverse=SRI(0.5), step=FixedStep(0.1)``. A shorthand that conflicts with an
        explicit strategy is refused.

    Returns
    -------
    SolveResult
        Its ``status`` says how the solve ended and ``message`` what to change; with
        constraints or an objective ``binding``, ``report`` and ``objective_value`` give
        their account. For a problem timed automatically (``Problem(..., T="auto")``, a
        robot's default) a converged motion is rescaled to the shortest horizon meeting the
        speed limits (:func:`endoik.retime`; ``details["timing"]``).

    Raises
    ------
    InvalidInputError
        A parameter of the wrong type, shape or range, or a keyword that is no setting of a
        solve (the exception names it).

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> res = ek.solve(pr, [1.0, 1.0, 1.0], kappa=0.5, h=0.1)
    >>> res.converged, res.final_error <= 1e-6
    (True, True)
    """
    if type(problem) is Problem and options is None:
        found = problem._small
        if found is not None and found[5] is not None:  # a plain stationary arm, seen before
            out = arm_quick(problem, found, target, c0, prepared_of("endoik.solve", settings))
            if out is not None:
                return out
    before = compile_seconds()  # Numba compiles a kernel at its first call, in the solve
    if type(problem) is not Problem:
        problem = check_problem(problem)
    opts = options_of("endoik.solve", options, settings)
    if problem.model.robot is not None:
        opts = robot_options(opts)
    prep = prepared(opts)
    if prep.alone:
        engine, r, s, _plain, arm, _c0 = small(problem)
        if arm:  # a stationary arm: only the vectors' own checks, one call of the loop
            yd = target if type(target) is np.ndarray and target.dtype is _F64 and \
                target.shape == (r,) and target.flags.carray else problem.target(target)
            c_start = c0 if type(c0) is np.ndarray and c0.dtype is _F64 and \
                c0.shape == (s,) and c0.flags.carray else start(problem, c0)
            return with_compiles(arm_solve(problem, engine, yd, c_start, prep,
                                           engine.take_load_s()), before)
    return with_compiles(_solve(problem, target, c0, opts, prep), before)


def _solve(problem: Problem, target: Any, c0: Any, opts: Options, prep: Prepared
           ) -> SolveResult:
    """:func:`solve` but for a stationary arm's, without the count of compile seconds."""
    if opts.restarts or opts.seed:
        return restarted(problem, target, c0, opts)
    engine, r, _s, _plain, _arm, _c0 = small(problem)
    yd = target_of(problem, target, r)
    c_start = c0_of(problem, c0)
    if problem.constraints or opts.objective is not None:
        from endoik.solver.constrained import constrained

        return timed(constrained(problem, yd, c_start, opts, prep.st), opts)
    out = _iterated(problem, engine, target, yd, c_start, prep)
    assert out is not None  # nothing rejects it
    return timed(out, opts)


def solve_unless(problem: Problem, target: NDArray[np.float64], c0: NDArray[np.float64],
                 options: Options, rejects: Callable[[Run], bool]) -> SolveResult | None:
    """:func:`solve` of a problem without constraints, or None where ``rejects`` the run as
    the compiled loop left it, before its stop is settled and its motion verified (a caller
    that would discard the result spares those; a stationary arm's solve is not asked).

    Parameters
    ----------
    problem : Problem
        A problem without constraints.
    target, c0 : ndarray
        The checked flat target and start.
    options : Options
        The options.
    rejects : callable
        ``rejects(run) -> bool`` of the :class:`~endoik.solver.iteration.Run` after the loop.

    Returns
    -------
    SolveResult or None
        ``solve(problem, target, c0, options=options)``, or None where rejected.
    """
    before = compile_seconds()
    prep = prepared(options)
    engine, r, _s, _plain, arm, _c0 = small(problem)
    if not prep.alone or arm:
        return solve(problem, target, c0, options=options)
    out = _iterated(problem, engine, target, target_of(problem, target, r),
                    c0_of(problem, c0), prep, rejects)
    return None if out is None else with_compiles(out, before)


def _iterated(problem: Problem, engine: Engine, target: Any, yd: NDArray[np.float64],
              c_start: NDArray[np.float64], prep: Prepared,
              rejects: Callable[[Run], bool] | None = None) -> SolveResult | None:
    """:func:`solve` of a problem without constraints: the compiled loop to the end (chunked
    under a time limit), the stop settled and the motion verified (None where ``rejects``
    the run after the loop)."""
    st, iopt, fopt = prep.st, prep.iopt, prep.fopt
    compile_s = engine.take_load_s()
    if st.time_limit is None and problem._sizes[0] == 0:  # a stationary arm: one loop call
        return arm_solve(problem, engine, yd, c_start, prep, compile_s)
    run = Run.start(problem, c_start, yd, prep, time.perf_counter())
    if st.time_limit is None:  # one call of the compiled loop to the end
        code = engine.solve_loop(run.c, yd, iopt, fopt, run.errors, run.stats, run.e, run.y)
        if code < 0:  # a target or start that is not finite: the full checks say which
            problem.target(target)
            problem.config(c_start, "c0")
        stats = run.stats
        run.status = Status.from_code(code)
        run.h, run.it, run.div, run.err = float(stats[0]), int(stats[1]), float(stats[4]), \
            float(stats[3])
    else:
        run.loop(st.tol)
    if rejects is not None and rejects(run):
        return None
    run.settle()
    run.from_start(c_start)
    run.verify()
    return finished(run, c_start, compile_s)
