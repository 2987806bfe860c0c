"""Many independent solves of iteration (17) for one problem: :func:`solve_many`.

Row ``i`` equals :func:`endoik.solve` of ``(targets[i], c0s[i])`` bit for bit, verification
included: every row runs in the compiled batch loop on Numba's threads, is re-checked from
its ``c`` alone, and the rows whose grid proves too coarse, or whose stop needs examining,
are solved again by :func:`endoik.solve` exactly as it solves them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.problem.problem import Problem
from endoik.solver.calls import check_problem, counting_compiles, load, matrix_rows, task_targets
from endoik.solver.iteration import UNSETTLED
from endoik.solver.messages import Facts, message
from endoik.solver.options import Options, loop_options, options_of, robot_options, unsupported
from endoik.solver.result import BatchResult, Settings, SolveResult
from endoik.solver.verify import MAX_VERIFY_STEPS, integrated
from endoik.status import Status

if TYPE_CHECKING:
    from typing_extensions import Unpack

    from endoik.solver.options import ManyKeywords

__all__ = ["solve_many"]

Array = NDArray[np.float64]
#: The :class:`Status` member of each engine code, for an array of codes.
_MEMBERS = np.empty(max(x.code for x in Status) + 1, dtype=object)
for _member in Status:
    _MEMBERS[_member.code] = _member


@counting_compiles
def solve_many(problem: Problem, targets: Any, c0s: Any = None, *, options: Options | None = None,
               **settings: Unpack[ManyKeywords]) -> BatchResult:
    """Many independent solves of iteration (17) for one problem, on Numba's threads.

    The threads are :func:`numba.get_num_threads` (all cores unless ``NUMBA_NUM_THREADS`` or
    :func:`numba.set_num_threads` say otherwise). Row ``i`` equals :func:`endoik.solve` of
    ``(targets[i], c0s[i])`` with the same settings, bit for bit, verification included
    (rows whose grid proves too coarse are refined exactly as :func:`endoik.solve` refines
    them). A problem with constraints (a robot's, by default) is solved row by row with
    :func:`endoik.solve`, in this thread; one timed automatically (``T="auto"``) is refused,
    since each of its motions would get a horizon of its own.

    Parameters
    ----------
    problem : Problem
        The inverse kinematics problem.
    targets : array_like, shape (P, r)
        One target per solve.
    c0s : array_like, shape (P, s) or (s,), optional
        One start per solve, one start for all, or None (the default start).
    options : Options, optional
        The settings (see :class:`endoik.Options`); the keywords override its own.
    **settings
        As for :func:`endoik.solve` (no ``time_limit``, ``objective`` or restarts), and
        ``record``: return the error histories as ``error_norms`` (P, max_iter + 1),
        NaN-padded.

    Returns
    -------
    BatchResult
        One row per solve.

    Raises
    ------
    InvalidInputError
        A parameter of the wrong type, shape or range, or a setting ``solve_many`` does not
        take (the exception names it).

    Examples
    --------
    >>> import numpy as np
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> batch = ek.solve_many(pr, np.array([[1.0, 1.0, 1.0], [0.5, -0.2, 0.3]]))
    >>> batch.converged.tolist()
    [True, True]
    """
    problem = check_problem(problem)
    opts = options_of("endoik.solve_many", options, settings)
    if problem.model.robot is not None:
        opts = robot_options(opts)
    unsupported("endoik.solve_many", opts, ("time_limit", "objective", "restarts", "seed"))
    st, record = opts.settings, opts.record
    if getattr(problem, "timing", "fixed") == "auto":
        raise InvalidInputError("problem", problem, "a problem of a fixed horizon (T='auto' "
                                "times each motion to a horizon of its own; give the problem "
                                "its T, or solve the rows one by one with endoik.solve)")
    if problem.task is not None:
        Y = task_targets(problem, targets)
    else:
        Y = matrix_rows("targets", targets, problem.r)
    P = Y.shape[0]
    C0 = np.tile(problem.default_start(), (P, 1)) if c0s is None else \
        matrix_rows("c0s", c0s, problem.s, P)
    if problem.constraints:  # the constrained step is not compiled: each row by solve
        return _row_by_row(problem, Y, C0, opts)
    if record and P * (st.max_iter + 1) > 50_000_000:
        raise InvalidInputError("record", record, f"False for {P} solves of up to {st.max_iter} "
                                "iterations (the histories would exceed 400 MB)")
    return _compiled(problem, Y, C0, opts)


@dataclass
class _Rows:
    """The arrays of a batch, one row per solve."""

    C: Array
    errors: Array
    codes: NDArray[np.int64]
    stats: Array
    E: Array
    Yout: Array
    final: Array
    delta: Array


def _compiled(problem: Problem, Y: Array, C0: Array, opts: Options) -> BatchResult:
    """:func:`solve_many` of a problem without constraints: the compiled batch loop, the
    re-check of every row, and :func:`endoik.solve` of the rows to look at again."""
    st, record = opts.settings, opts.record
    P = Y.shape[0]
    compile_s = load(problem)
    rows = _Rows(C=C0.copy(), errors=np.full((P, st.max_iter + 1) if record else (P, 1), np.nan),
                 codes=np.zeros(P, dtype=np.int64), stats=np.zeros((P, 6)),
                 E=np.empty((P, problem.dim)), Yout=np.empty((P, problem.r)),
                 final=np.zeros(0), delta=np.zeros(P))
    div = np.full(P, -1.0 if st.div_bound is None else st.div_bound)
    lo = loop_options(st, it0=0, it_end=st.max_iter, h=st.step.h0, div=-1.0, record=record)
    t0 = time.perf_counter()
    problem.engine.solve_batch(rows.C, Y, lo, div, rows.errors, rows.codes, rows.stats, rows.E,
                               rows.Yout)
    rows.final = rows.stats[:, 3].copy()  # the norms solve reports, from the same compiled code
    if problem.n:
        # every row re-evaluated from its c alone, and against the grid twice as fine
        chk = problem.engine.recheck(rows.C, Y, problem.refined(2 * problem.steps))
        rows.final, rows.delta = chk[:, 0].copy(), chk[:, 1].copy()
        good = np.all(np.isfinite(chk[:, 2:]), axis=1)
        rows.E[good] = chk[good, 2:]
    redone: dict[int, SolveResult] = {}
    redo = _to_redo(problem, st, rows, Y)
    row_opts = _row_options(st) if redo.size else opts
    for i in redo:  # a grid too coarse, a stop to examine: exactly what solve does
        res = _solve_row(problem, Y[i], C0[i], row_opts)
        rows.codes[i], rows.C[i], rows.final[i], rows.delta[i] = \
            res.status.code, res.c, res.final_error, res.discretisation_error
        rows.stats[i, 1], rows.stats[i, 2] = res.iterations, res.evaluations
        if record:
            rows.errors[i, :] = np.nan
            rows.errors[i, : res.iterations + 1] = res.error_norms
        redone[int(i)] = res
    elapsed = time.perf_counter() - t0
    facts = _BatchFacts(st=st, codes=rows.codes, final=rows.final, stats=rows.stats,
                        delta=rows.delta, Yout=rows.Yout, steps=problem.steps, redone=redone)
    return _batch(facts, rows.C, rows.errors if record else None, elapsed, Y, C0, compile_s)


def _to_redo(problem: Problem, st: Settings, rows: _Rows, Y: Array) -> NDArray[np.intp]:
    """The rows :func:`endoik.solve` must solve again: a converged row whose grid is too
    coarse for ``tol`` (or does not resolve the basis, or whose motion integrated with error
    control misses, :func:`endoik.solver.verify.integrated`), and every stop to examine."""
    codes = rows.codes
    converged = codes == Status.CONVERGED.code
    unsettled = np.isin(codes, [x.code for x in UNSETTLED])
    if st.verify and problem.n:
        from endoik.problem.resolution import resolving_steps

        if resolving_steps(problem, MAX_VERIFY_STEPS) != problem.steps:
            unsettled |= converged  # the grid does not resolve the basis: as solve checks
        passed = converged & (rows.final + rows.delta <= st.tol) & ~unsettled
        if np.any(passed):
            err, margin, _e = integrated(problem, rows.C[passed], Y[passed], st.tol,
                                         rows.final[passed])
            passed[passed] = err + margin <= st.tol
        return np.flatnonzero((converged & ~passed) | unsettled)
    return np.flatnonzero(unsettled)


def _row_options(st: Settings) -> Options:
    """The options of :func:`endoik.solve` of one row: the batch's settings."""
    return Options(inverse=st.inverse, step=st.step, tol=st.tol, max_iter=st.max_iter,
                   div_bound=st.div_bound, verify=st.verify,
                   max_refinements=st.max_refinements)


def _solve_row(problem: Problem, target: Array, c0: Array, opts: Options) -> SolveResult:
    """:func:`endoik.solve` of one row with the options of :func:`_row_options`."""
    from endoik.solver.solver import solve

    return solve(problem, target, c0, options=opts)


def _batch(facts: _BatchFacts, C: Array, errors: Array | None, elapsed: float, Y: Array,
           C0: Array, compile_s: float) -> BatchResult:
    """The batch of ``facts`` (its messages written when first read)."""
    stats = facts.stats
    return BatchResult._deferred({
        "status": _MEMBERS[facts.codes], "iterations": stats[:, 1].astype(np.int64),
        "final_error": facts.final, "c": C, "evaluations": stats[:, 2].astype(np.int64),
        "error_norms": errors, "settings": facts.st, "time_s": elapsed,
        "targets": Y, "c0": C0, "discretisation_error": facts.delta, "compile_s": compile_s,
        "_message_source": facts})


def _row_by_row(problem: Problem, Y: Array, C0: Array, opts: Options) -> BatchResult:
    """:func:`solve_many` of a constrained problem: row ``i`` is :func:`endoik.solve` of
    ``(Y[i], C0[i])`` with the batch's settings."""
    st = opts.settings
    P = Y.shape[0]
    compile_s = load(problem)
    t0 = time.perf_counter()
    row_opts = _row_options(st)
    results = {i: _solve_row(problem, Y[i], C0[i], row_opts) for i in range(P)}
    elapsed = time.perf_counter() - t0
    rows = [results[i] for i in range(P)]
    codes = np.array([r.status.code for r in rows], dtype=np.int64)
    stats = np.zeros((P, 6))
    stats[:, 1] = [r.iterations for r in rows]
    stats[:, 2] = [r.evaluations for r in rows]
    errors = None
    if opts.record:
        errors = np.full((P, st.max_iter + 1), np.nan)
        for i, r in enumerate(rows):
            errors[i, : r.iterations + 1] = r.error_norms
    facts = _BatchFacts(st=st, codes=codes, final=np.array([r.final_error for r in rows]),
                        stats=stats, delta=np.array([r.discretisation_error for r in rows]),
                        Yout=np.zeros((P, problem.r)), steps=problem.steps, redone=results)
    return _batch(facts, np.array([r.c for r in rows]).reshape(P, problem.s), errors, elapsed,
                  Y, C0.copy(), compile_s + sum(r.compile_s for r in rows))


@dataclass(frozen=True)
class _BatchFacts:
    """What the per-row messages of a batch are made of (they are written when first read)."""

    st: Settings
    codes: NDArray[np.int64]
    final: Array
    stats: Array
    delta: Array
    Yout: Array
    steps: int
    redone: dict[int, SolveResult]

    def __call__(self) -> tuple[str, ...]:
        st = self.st
        out = []
        for i, code in enumerate(self.codes):
            if i in self.redone:
                out.append(self.redone[i].message)
                continue
            out.append(message(Facts(
                Status.from_code(int(code)), err=float(self.final[i]), tol=st.tol,
                it=int(self.stats[i, 1]), div=float(self.stats[i, 4]),
                delta=float(self.delta[i]), steps=self.steps, inverse=st.inverse,
                y=self.Yout[i], sigma=float(self.stats[i, 5]))))
        return tuple(out)
