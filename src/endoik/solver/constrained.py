"""The constrained singularity-robust step: eq. (12) minimised under the linearised constraints.

The paper's step (17) is the minimiser of the performance index (12), in coefficients

    dc = argmin  kappa ||dc||_M^2 + ||J dc + h e||^2,

whose closed form is ``-h J^SRI e`` (eq. 13). With constraints ``g(c) <= 0`` along the motion
(:mod:`endoik.constraints`), each iteration minimises the same index subject to the constraints
linearised at the check grid, ``g(c) + dg/dc dc <= -margin``: a small quadratic programme in
``s`` unknowns, solved by DAQP through ``qpsolvers``. Only rows that the unconstrained step
would violate, or that lie near their bound, enter the QP; rows the QP solution then violates
are added and it is solved again, so the answer is the QP over every row.

With a :class:`~endoik.solver.objectives.MinNorm` objective the step is, once the task Jacobian is
regular enough, ``dc = argmin ||dc + a (c - c_ref)||_W^2`` subject to ``J dc = -h e`` and the
constraints: without constraints ``-a P_N (c - c_ref) - h J^+ e`` (``P_N`` the W-orthogonal
projector onto the null space of J, ``J^+`` the W-weighted pseudo-inverse), whose fixed points
are exactly the KKT points of ``min ||c - c_ref||_W^2`` s.t. ``K(c) = y_d``, ``g(c) <= 0``.

A solve that cannot meet the constraints ends with status ``infeasible`` and names the
binding constraints; ``converged`` is returned only when ``||K(c) - y_d|| <= tol`` and every
constraint holds on the check grid (a certified bound between samples for controls).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik._kept import kept_with
from endoik._lazy import LazySequence
from endoik.constraints import BoundConstraints, Constraint, bind, resolve
from endoik.constraints.linear import LinearRows, linear_rows
from endoik.errors import InvalidTypeError
from endoik.problem.problem import Problem
from endoik.solver.constrained_iteration import Iteration, summary
from endoik.solver.constrained_linear import checked, linear_run
from endoik.solver.constrained_step import (
    ACTIVE_TOL,
    StepOptions,
    kkt_direction,
    step_options,
)
from endoik.solver.messages import Facts, constrained_message
from endoik.solver.objectives import MinNorm
from endoik.solver.options import (
    NONLINEAR_KAPPA,
    ROBOT_KAPPA,
    Options,
    options_of,
    robot_default,
    robot_options,
)
from endoik.solver.result import ConstrainedResult, Settings
from endoik.solver.strategies import SRI
from endoik.solver.verify import Grid, discretisation_error, next_grid
from endoik.status import Status

if TYPE_CHECKING:
    from typing_extensions import Unpack

    from endoik.solver.options import ConstrainedKeywords

__all__ = ["ACTIVE_TOL", "ConstrainedResult", "constrained", "solve_constrained"]

Array = NDArray[np.float64]


def solve_constrained(problem: Any, target: Any, c0: Any = None, *,
                      constraints: Sequence[Constraint] | Constraint | None = None,
                      settings: Settings | None = None, options: Options | None = None,
                      **keywords: Unpack[ConstrainedKeywords]) -> ConstrainedResult:
    """Iteration (17) with each step the minimiser of (12) under the linearised constraints.

    Parameters
    ----------
    problem, target, c0
        As for :func:`endoik.solve` (``c0`` None: ``problem.default_start()``).
    constraints : sequence, optional
        :class:`~endoik.JointLimits`, :class:`~endoik.ControlBounds`,
        :class:`~endoik.StateBounds`, :class:`~endoik.Obstacle`; None takes
        ``problem.constraints``.
    settings : Settings, optional
        The validated settings of :func:`endoik.solve`; otherwise they are built from the
        options and keywords exactly as :func:`endoik.solve` builds them.
    options : Options, optional
        The settings (see :class:`endoik.Options`); the keywords override its own.
    **keywords
        As for :func:`endoik.solve` (no ``div_bound`` or restarts), and ``objective`` (None,
        any solution, or :class:`~endoik.MinNorm`, the solution nearest to ``c_ref``, see
        :mod:`endoik.solver.objectives`), ``ctol`` (the largest accepted value of any
        constraint ``g <= 0`` along the motion), ``factor`` (the motion is checked on a grid
        ``factor``, 10 by default, times finer than the RK4 grid), ``window`` and
        ``stall_rtol`` (``infeasible`` when ``||e||`` fell by less than ``stall_rtol ||e||``
        over the last ``window`` iterations while the constraints block the step,
        ``stalled`` when they do not).

    Returns
    -------
    ConstrainedResult
        ``status`` is ``converged`` only when the motion reaches the target within ``tol``
        (``final_error + discretisation_error <= tol``, as for :func:`endoik.solve`) and every
        constraint holds along the motion; ``infeasible`` names the binding constraints in
        ``binding`` and ``message``.

    Raises
    ------
    InvalidInputError
        A parameter of the wrong type, shape or range (the exception names it).
    """
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    opts = options_of("endoik.solve_constrained", options, keywords)
    if problem.model.robot is not None:
        opts = robot_options(opts)
    if settings is None:
        settings = opts.settings
    elif not isinstance(settings, Settings):
        raise InvalidTypeError("settings", settings, "an endoik.Settings")
    return constrained(problem, target, c0, opts, settings, constraints)


def constrained(problem: Problem, target: Any, c0: Any, opts: Options, settings: Settings,
                constraints: Sequence[Constraint] | Constraint | None = None
                ) -> ConstrainedResult:
    """The constrained solve of :func:`solve_constrained` (and of :func:`endoik.solve` with
    constraints or an objective).

    Parameters
    ----------
    problem : Problem
        The problem.
    target, c0
        As for :func:`endoik.solve`.
    opts : Options
        The validated options (``objective``, ``ctol``, ``factor``, ``window``,
        ``stall_rtol``).
    settings : Settings
        The settings of iteration (17).
    constraints : sequence, optional
        The constraints (None: ``problem.constraints``).

    Returns
    -------
    ConstrainedResult
        The result.
    """
    st = step_options(settings, ctol=opts.ctol, factor=opts.factor, window=opts.window,
                      stall_rtol=opts.stall_rtol)
    objective = opts.objective
    own = constraints is None
    if constraints is None:
        constraints = tuple(problem.constraints)
    if isinstance(constraints, Constraint):
        constraints = [constraints]
    cons = _resolved(problem) if own else resolve(list(constraints), problem.model)
    obj = objective.bind(problem) if objective is not None else None
    yd = problem.target(target)
    c_start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    # the kernels loaded or generated outside the solve's time (also when loaded before)
    compile_s = problem._engine.take_load_s()
    t_start = time.perf_counter()
    fast, lr = None, None
    if obj is None:
        lr = linear_rows(problem, cons, st.factor) if cons else None
        plain = _plain(problem, cons, settings, st, (yd, c_start, t_start, compile_s), lr)
        if plain is not None:
            return plain
        fast = linear_run(problem, cons, settings, st, yd, c_start, lr) if lr is not None \
            else None
        if fast is not None and fast.status == Status.CONVERGED:  # verified, converged
            return _compiled(fast, settings, c_start, (t_start, compile_s))
        # any other stop: the iteration below goes on from where the compiled one stopped
        # and decides, where the stop is settled as every other (SLSQP to the minimum, or
        # from the same start)
    if robot_default(opts):
        # the iteration on rows linearised from nonlinear constraints (a collision's distances)
        # holds only over short steps: it starts from the paper's kappa, which bounds the step
        # of the SRI (13), ||dc|| <= ||e|| / (2 sqrt(kappa)), and with an adaptive step lowers
        # it toward the robot's while its trials keep the constraints along their motion
        settings = replace(settings, inverse=SRI(NONLINEAR_KAPPA))
        st = step_options(settings, ctol=opts.ctol, factor=opts.factor, window=opts.window,
                          stall_rtol=opts.stall_rtol)
        st = replace(st, kappa_min=ROBOT_KAPPA if st.adaptive else None)
        # another iteration: it starts again, on the compiled path where the rows are linear
        fast = linear_run(problem, cons, settings, st, yd, c_start, lr) if lr is not None \
            else None
        if fast is not None and fast.status == Status.CONVERGED:
            return _compiled(fast, settings, c_start, (t_start, compile_s))
    run = Iteration(problem, _bound(problem, cons, st.factor), obj, st, yd,
                    c_start if fast is None else fast.c)
    if fast is not None:
        run.go_on(fast.hk, fast.hist[:-1], (fast.it, fast.evals), fast.t0, fast.st.kappa)
    run.iterate(st.max_iter)
    _settle(run, lr)
    _unblocked(run, cons)
    _from_start(run, c_start, lr)
    delta, refinements = _verified(run, problem, cons, settings)
    return _result(run, settings, c_start, (time.perf_counter() - t_start, compile_s),
                   (delta, refinements), objective)


def _compiled(fast: Any, settings: Settings, c_start: Array,
              times: tuple[float, float]) -> ConstrainedResult:
    """The result of a converged, verified run of the compiled path (``times``: the solve's
    start and the kernels' load time)."""
    return _result(fast, settings, c_start, (time.perf_counter() - times[0], times[1]),
                   (fast.delta, fast.refinements), None)


#: The step radius whose rows :func:`_component_rows` gives SLSQP: every row violated or
#: within reach of a step of this norm (in c) is exact; a component with none is reported
#: as satisfied (-1, no gradient). SLSQP evaluates the rows again at each point it tries, so
#: a far row it comes near is seen there; its result is checked on the whole motion anyway.
SETTLE_RADIUS = 0.1
#: SLSQP's iterations for polishing a local minimum that the iteration's own test found (a
#: KKT point already: the polish only looks for a lower one nearby); a step that fell below
#: ``h_min`` short of a KKT point gets SLSQP's default budget.
POLISH_ITER = 25


def _settle_rows(run: Iteration, lr: LinearRows | None) -> Any:
    """The rows SLSQP reads (see :func:`_component_rows`): where the constraints are linear
    in ``c`` and the run is on their grid, each component's largest row at the samples and
    its gradient from the compiled rows (:meth:`LinearRows.largest_rows`, every component
    exact), computed once per point; else :func:`_component_rows` of the run's bound list."""
    bc = run.bc
    if lr is None or run.problem is not lr.bc.problem or bc.factor != lr.bc.factor or \
            bc.labels != lr.bc.labels:
        return _component_rows(bc)
    return _per_point(lr.largest_rows)


def _component_rows(bc: Any) -> Any:
    """``rows(c) -> (g, G)``: per constraint component its largest row and that row's
    gradient (a vector of fixed length, as SLSQP needs; -1 and no gradient for a component
    with no row within reach of a step of norm :data:`SETTLE_RADIUS`), computed once per
    point."""
    def largest(x: Array) -> tuple[Array, Array]:
        at = bc.rows(x, SETTLE_RADIUS)
        g, G = np.full(len(bc.labels), -1.0), np.zeros((len(bc.labels), x.shape[0]))
        for k in range(len(bc.labels)):
            mine = np.nonzero(at.comp == k)[0]
            if mine.size:
                j = mine[int(np.argmax(at.g[mine]))]
                g[k], G[k] = at.g[j], at.G[j]
        return g, G

    return _per_point(largest)


def _per_point(rows_at: Callable[[Array], tuple[Array, Array]]
               ) -> Callable[[Array], tuple[Array, Array]]:
    """``rows_at`` computed once per point: SLSQP asks for the values and the gradients at
    the same point apart."""
    last: list[Any] = [None, None]

    def rows(x: Array) -> tuple[Array, Array]:
        x = np.ascontiguousarray(x, dtype=np.float64)
        if last[0] != (key := x.tobytes()):
            last[:] = [key, rows_at(x)]
        return last[1]

    return rows


def _from_start(run: Iteration, c_start: Array, lr: LinearRows | None = None) -> None:
    """``stalled`` speaks of the path the iteration took from this start: where SciPy's SLSQP
    from the same start under the constraints (:func:`endoik.solver.stationary.settle`)
    reaches ``tol`` with every constraint holding along the motion, the iteration goes on
    from its point instead (and is verified as any other)."""
    from endoik.solver.stationary import settle

    bc, st = run.bc, run.st
    if run.status != Status.STALLED or not len(bc):
        return
    found = settle(run.problem, c_start, run.yd, _settle_rows(run, lr))
    if found is None or not found[1] <= st.tol or np.any(bc.check(found[0])[0] > st.ctol):
        return
    it = run.it
    run.c = found[0]
    run.rebase(run.problem, bc)
    run.it = it + 1
    run.iterate(st.max_iter)


def _settle(run: Iteration, lr: LinearRows | None = None) -> None:
    """A step that fell below ``h_min`` short of a KKT point (no slide along the bounds
    helped, as a near-singular inverse beside a bound can make it), or a local minimum by the
    iteration's own test (polished to the minimum where SLSQP goes lower, else kept as it is):
    SciPy's SLSQP from there under the constraints
    (:func:`endoik.solver.stationary.settle`). From a point of smaller
    ``||e||`` that keeps every constraint, the iteration goes on where it is within tol;
    otherwise the status says which stationary point it is (``local_minimum`` on the
    constraints' boundary, with the binding constraints, or ``stalled``), and stays
    ``step_underflow`` where the point is no KKT point either."""
    from endoik.solver.stationary import settle

    bc, st = run.bc, run.st
    if run.status not in (Status.STEP_UNDERFLOW, Status.LOCAL_MINIMUM) or not len(bc) or \
            not np.all(np.isfinite(run.c)):
        return

    found = settle(run.problem, run.c, run.yd, _settle_rows(run, lr),
                   max_iter=POLISH_ITER if run.status == Status.LOCAL_MINIMUM else 100)
    if found is None or np.any(bc.check(found[0])[0] > st.ctol):
        return
    if run.status == Status.LOCAL_MINIMUM:
        # a minimum found by the iteration's own test: polished where SLSQP goes lower
        if not found[1] < run.err:
            return
        before = (run.c.copy(), run.status, run.why, run.binding)
    else:
        before = None
    it = run.it
    run.c = found[0]
    run.rebase(run.problem, bc)
    run.it = it + 1
    if run.err <= st.tol:
        run.iterate(st.max_iter)
        return
    run.hist.append(run.err)
    at = bc.rows(run.c)
    kkt, _ = kkt_direction(run.J, run.y - run.yd_task, at)
    near = np.nonzero(at.g > -ACTIVE_TOL)[0]
    if kkt == "boundary":
        run.status = Status.LOCAL_MINIMUM
        run.binding = summary(bc, at.comp[near], at, near)
        run.why = (f": ||e|| = {run.err:.3g} above tol = {st.tol:g} at a KKT point of "
                   "||e||^2 on the constraints' boundary (positive multipliers), reached by "
                   "SciPy's SLSQP from where the iteration stopped, from this start")
    elif kkt == "interior":
        run.status = Status.STALLED
        run.why = (" at a stationary point of ||e|| with no constraint binding (SciPy's "
                   "SLSQP from where the iteration stopped)")
    elif before is not None:  # SLSQP's point passes no test: the iteration's minimum stands
        run.c = before[0]
        run.rebase(run.problem, bc)
        run.status, run.why, run.binding = before[1], before[2], before[3]
    else:
        run.status = Status.STEP_UNDERFLOW


def _unblocked(run: Iteration, cons: list[Constraint]) -> None:
    """``infeasible`` from a relaxation the linearised rows needed for ``window`` iterations,
    where the constraints' own bound along the motion (``BoundConstraints.check``) holds at
    ``c``: what could not hold is the rows' between-sample back-off, which a piecewise basis
    makes as large as ``L dt / 2`` and no step changes at a row of no gradient (``t = 0``), not
    the constraints. ``c`` within tol is then a solution (verified as every converged one is);
    otherwise, and where a row of no gradient holds but not with its back-off, the iteration
    goes on with a check grid 4 times finer, whose back-offs are 4 times smaller (twice at
    most)."""
    for _ in range(2):
        st = run.st
        if run.status != Status.INFEASIBLE or run.slack_run < st.window or \
                not np.all(np.isfinite(run.c)):
            return
        holds = bool(np.all(run.bc.check(run.c)[0] <= st.ctol))
        if holds and run.err <= st.tol:
            run.status, run.why, run.binding = Status.CONVERGED, "", []
            return
        at = run.bc.rows(run.c, 1.0)
        fixed = np.all(at.G == 0.0, axis=1) & (at.g <= st.ctol) & (at.g + at.margin > st.ctol)
        if not (holds or bool(np.any(fixed))):
            return
        run.st = replace(st, factor=4 * st.factor)
        run.rebase(run.problem, _bound(run.problem, cons, run.st.factor))
        run.iterate(run.st.max_iter)


def _verified(run: Iteration, problem: Problem, cons: list[Constraint],
              settings: Settings) -> tuple[float, int]:
    """Verification: the motion beyond the RK4 grid (the discretisation estimate of
    :func:`endoik.solve`); a grid too coarse for tol is refined and the iteration goes on
    from the current ``c`` (see :func:`endoik.solver.verify.next_grid`). Returns the final
    estimate and the refinements made."""
    st = run.st
    refinements = 0
    while True:
        pr = run.problem
        delta = discretisation_error(pr, run.c, run.yd) if settings.verify else 0.0
        if run.status != Status.CONVERGED or not settings.verify:
            return delta, refinements
        verdict = next_grid(Grid(pr, run.c, run.yd, run.err, delta, st.tol, refinements,
                                 settings.max_refinements, problem.steps),
                            count_unrefinable=False)
        delta = verdict.delta
        refinements += verdict.counted
        if verdict.done:
            if verdict.coarse:
                run.status = Status.DISCRETISATION
            return delta, refinements
        if verdict.steps is None:  # the grid is fine: iterate a little further, as solve does
            run.rebase(pr, run.bc)
        else:
            fine = problem.refined(verdict.steps)
            run.rebase(fine, _bound(fine, cons, st.factor))
        run.iterate(st.max_iter, tol=verdict.tol)


def _plain(problem: Any, cons: list[Constraint], settings: Settings, st: StepOptions,
           at: tuple[Array, Array, float, float],
           lr: LinearRows | None = None) -> ConstrainedResult | None:
    """The solve of :func:`endoik.solve` without the constraints (the compiled loop, its
    verification, refinement and ``div_bound``), when its motion keeps every constraint and
    it converged, or when no constraint comes within :data:`ACTIVE_TOL` of its bound along
    it whatever its status: where no constraint is near, the constrained solve is the plain
    one. None otherwise (the constrained iteration then runs from the start). ``lr``: the
    constraints' rows when they are linear in ``c`` (their check compiled)."""
    from endoik.solver.solver import solve_unless

    yd, c_start, t_start, compile_s = at
    res = solve_unless(problem._unconstrained(), yd, c_start, _plain_options(settings),
                       _broken(lr, st))
    if res is None or not np.all(np.isfinite(res.c)):
        return None
    if lr is not None and res.problem.steps == problem.steps:  # the compiled check
        pr, bc = problem, checked(lr)
    else:
        pr = problem.refined(res.problem.steps)
        bc = _bound(pr, cons, st.factor)
    vals, _ats = bc.check(res.c)
    kept = res.status == Status.CONVERGED and bool(np.all(vals <= st.ctol))
    if not (kept or bool(np.all(vals < -ACTIVE_TOL))):
        return None
    run = Iteration(pr, bc, None, st, yd, res.c)  # type: ignore[arg-type]
    run.status, run.it, run.evals = res.status, res.iterations, res.evaluations + run.evals
    run.hist = [float(x) for x in res.error_norms]
    run.hk = float(res.details.get("h_final", st.h))
    out = _result(run, settings, c_start, (time.perf_counter() - t_start, compile_s),
                  (res.discretisation_error, res.refinements), None)
    if res.status == Status.CONVERGED:
        return out
    return replace(out, message=f"{res.message}; every constraint holds along the motion, "
                                f"none within {ACTIVE_TOL:g} of its bound")


_PLAIN: dict[Settings, Options] = {}


def _plain_options(settings: Settings) -> Options:
    """The options of :func:`endoik.solve` with ``settings``, made once per settings."""
    try:
        found = _PLAIN.get(settings)
    except TypeError:  # unhashable settings: made each time, not kept
        return _options_of(settings)
    if found is None:
        if len(_PLAIN) >= 64:
            _PLAIN.clear()
        found = _PLAIN[settings] = _options_of(settings)
    return found


def _options_of(settings: Settings) -> Options:
    return Options(inverse=settings.inverse, step=settings.step, tol=settings.tol,
                   max_iter=settings.max_iter, div_bound=settings.div_bound,
                   time_limit=settings.time_limit, verify=settings.verify,
                   max_refinements=settings.max_refinements)


def _broken(lr: LinearRows | None, st: StepOptions) -> Callable[[Any], bool]:
    """Whether the plain solve's loop converged to a motion that breaks a constraint at a
    sample by more than ``max(1e-3, 1e3 tol)`` (``lr``'s values, exact at the samples): its
    verification moves ``c`` by about ``||J^#|| tol``, so the plain result cannot keep the
    constraints and is not finished."""
    gap = st.ctol + max(1e-3, 1e3 * st.tol)

    def broken(run: Any) -> bool:
        return lr is not None and run.status == Status.CONVERGED and \
            bool(np.all(np.isfinite(run.c))) and lr.sampled_max(run.c) > gap

    return broken


def _result(run: Iteration, settings: Settings, c_start: Array, times: tuple[float, float],
           verified: tuple[float, int], objective: MinNorm | None) -> ConstrainedResult:
    """The result of ``run``: ``times`` the seconds solving and loading kernels, ``verified`` the
    discretisation estimate and the refinements made."""
    elapsed, compile_s = times
    delta, refinements = verified
    st, bc, c = run.st, run.bc, run.c
    assert run.status is not None
    status = run.status
    e = run.y - run.yd_task
    err = _norm(e)
    finite = bool(np.all(np.isfinite(c)))
    vals, report = _account(bc, c if finite else None)
    rows, last = run.rows, run.last
    active_comps = [] if last is None or rows is None else list(rows.comp[last.active])
    near = [k for k in range(len(vals)) if vals[k] > -ACTIVE_TOL]
    binding = run.binding
    active_rows = last.active if last is not None else None
    if status == Status.CONVERGED:
        binding = summary(bc, sorted(set(active_comps) | set(near)), rows, active_rows)
    elif not binding:  # a solve that stopped short: what was active, or near, at its end
        binding = summary(bc, active_comps or near, rows, active_rows)
    violated = [bc.labels[k] for k in range(len(vals)) if vals[k] > st.ctol]
    msg = constrained_message(Facts(
        status, err=err, tol=st.tol, it=run.it, delta=delta, steps=run.problem.steps,
        y=run.raw, factor=st.factor, binding=tuple(binding), violated=tuple(violated),
        why=run.why))
    details = {"h_final": run.hk, "ctol": st.ctol, "factor": st.factor,
               "constraints": bc.describe(), "binding": list(binding),
               "objective": None if objective is None else objective.describe(),
               "window": st.window, "stall_rtol": st.stall_rtol}
    return ConstrainedResult(
        status=status, c=c, iterations=run.it, error_norms=np.array(run.hist), error=e,
        target=run.yd, c0=c_start, settings=settings, time_s=elapsed,
        evaluations=run.evals, message=msg, problem=run.problem,
        discretisation_error=float(delta), refinements=refinements, compile_s=compile_s,
        details=details, binding=tuple(binding), report=report,
        objective_value=None if run.obj is None or not finite else run.obj.value(c))


def _account(bc: Any, c: Array | None) -> tuple[Array, Sequence[dict[str, Any]]]:
    """The largest value of each constraint component along the motion of ``c`` (None: not
    finite, no values) and the result's report of them. On the compiled path a component
    held below ``-ACTIVE_TOL`` by its cheap bound keeps that bound here (neither active nor
    violated: what the status and binding read), and the report, whose exact numbers only
    it reads, is made when first read."""
    if c is None or not len(bc):
        return np.zeros(0), ()
    if not hasattr(bc, "bounds"):
        vals, ats = bc.check(c)
        return vals, _report(bc, vals, ats)
    vals, _, exact = bc.bounds(c, -ACTIVE_TOL)
    if exact.all():
        return vals, _report(bc, *bc.check(c))
    c = c.copy()
    return vals, LazySequence(len(vals), lambda: _report(bc, *bc.check(c)))


def _report(bc: Any, vals: Array, ats: Array) -> tuple[dict[str, Any], ...]:
    """The report's entry of each component from its largest value ``vals`` and where."""
    return tuple({"label": bc.labels[k], "constraint": bc.owner[k], "max": float(vals[k]),
                  "at": None if not math.isfinite(ats[k]) else float(ats[k]),
                  "active": bool(vals[k] > -ACTIVE_TOL)} for k in range(len(vals)))


def _resolved(problem: Problem) -> list[Constraint]:
    """The problem's own constraints resolved on its model (:func:`resolve`), kept: the same
    list at every solve."""
    kept = kept_with(problem, "bound constraints")
    if None not in kept:
        kept[None] = resolve(list(problem.constraints), problem.model)
    return kept[None]


def _bound(problem: Problem, cons: list[Constraint], factor: int) -> BoundConstraints:
    """``cons`` bound to ``problem`` on the check grid ``factor`` times finer (:func:`bind`),
    kept per thread while the same list is asked for (:func:`_resolved`'s at every solve)."""
    kept = kept_with(problem, "bound constraints")
    key = (int(factor), threading.get_ident())
    hit = kept.get(key)
    if hit is None or hit[0] is not cons:
        hit = kept[key] = (cons, bind(problem, cons, factor=factor))
    return hit[1]


def _norm(e: Array) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(e))
