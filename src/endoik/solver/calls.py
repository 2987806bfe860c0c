"""What every solve call does around its iteration: its inputs checked, its kernels loaded,
its compile seconds counted and, for a problem timed automatically, its motion timed."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping
from dataclasses import replace
from typing import Any, TypeVar, cast

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidTypeError, NonFiniteError, ShapeError
from endoik.kernels.adapter import Engine, compile_seconds
from endoik.problem.problem import Problem
from endoik.solver.options import Prepared, options_of, prepared
from endoik.solver.result import BatchResult, SolveResult

__all__ = ["MEMO_SIZE", "c0_of", "check_problem", "counting_compiles", "load", "matrix_rows",
           "prepared_of", "small", "start", "target_of", "task_targets", "timed",
           "with_compiles"]

_F64 = np.dtype(np.float64)
#: How many distinct keyword sets :func:`prepared_of` keeps (it starts again when full).
MEMO_SIZE = 256


def timed(result: SolveResult, options: Any = None) -> SolveResult:
    """The result of a problem with ``timing == "auto"`` timed to its speed limits, whatever
    its status: the motion of a result that is not converged is exported, viewed and played
    too, and within the robot's speeds only on its timed horizon (the path, the end point and
    the status are the planned motion's).

    A converged motion that the rescaling cannot keep within ``tol`` (its error on the timed
    horizon above ``tol`` by rounding) is not returned untimed, with speeds its horizon does
    not keep within the limits: it is solved again from the rescaled ``c`` on the timed
    horizon with the speed limits as control bounds, and that solve's status stands.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    options : Options, optional
        The solve's options, for that second solve (without them the result is returned as
        :func:`endoik.retime` left it).

    Returns
    -------
    SolveResult
        Timed by :func:`endoik.retime`, or ``result`` itself for a problem of a fixed horizon
        or a result whose ``c`` is not finite (no motion to time).
    """
    if getattr(result.problem, "timing", "fixed") != "auto" or not np.isfinite(result.c).all():
        return result
    from endoik.solver.timing import retime

    out = retime(result)
    info = out.details["timing"]
    if not (result.converged and options is not None and out.problem is result.problem
            and info["T"] != result.problem.T):
        return out
    return _solved_on(result, info, options)


def _solved_on(result: SolveResult, info: Mapping[str, Any], options: Any) -> SolveResult:
    """The solve of :func:`timed`'s second attempt: on the horizon ``info["T"]``, from the
    rescaled ``c``, the speed limits bounding the controls."""
    from endoik.solver.solver import solve
    from endoik.solver.timing import rescaled

    fixed, c = rescaled(result.problem, result.c, info["scale"], velocity=True)
    again = solve(fixed, result.target, c, options=options)
    note = (f"{info.get('note', 'not retimed')}; solved again on T = {info['T']:g} with the "
            "speed limits as control bounds")
    return replace(again, details={**again.details, "timing": {**info, "note": note}})


def check_problem(problem: Any) -> Problem:
    """The problem of a solve, checked to be one.

    Parameters
    ----------
    problem : Problem
        What the caller passed.

    Returns
    -------
    Problem
        ``problem``.

    Raises
    ------
    InvalidTypeError
        ``problem`` is not an :class:`endoik.Problem`.
    """
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    return problem


def small(problem: Problem) -> tuple[Engine, int, int, bool, bool, NDArray[np.float64] | None]:
    """What every solve reads of ``problem``, gathered once beside it.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    tuple
        ``(engine, r, s, plain, arm, start)``: its :class:`~endoik.kernels.adapter.Engine`,
        the task space's and the configuration's dimensions, whether it is plain (no task, no
        constraints, its horizon fixed), so that a solve's target and start, already float
        vectors of the right lengths, need no other check and its result no timing, whether
        it is a plain stationary arm (``n = 0``: one call of the loop solves it) and, for a
        plain stationary arm of a model without a robot's defaults (whose options are then
        the call's own), its default start (read-only), else None.
    """
    found = problem._small
    if found is None:
        plain = problem.task is None and not problem.constraints and problem.timing != "auto"
        arm = plain and problem.n == 0
        c0 = None
        if arm and problem.model.robot is None:
            c0 = problem.default_start()
            c0.setflags(write=False)
        found = (problem._beside().engine, problem.r, problem.s, plain, arm, c0)
        problem.__dict__["_small"] = found  # not an assignment: kept until the next one
    return found


def load(problem: Problem) -> float:
    """Generate or load the problem's kernel module outside a solve's time.

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    float
        The seconds that took (now or before, when no solve reported them yet).
    """
    return problem._engine.take_load_s()


def start(problem: Problem, c0: Any) -> NDArray[np.float64]:
    """The start of a solve, checked.

    Parameters
    ----------
    problem : Problem
        The problem.
    c0 : array_like or None
        The start (None: :meth:`Problem.default_start`).

    Returns
    -------
    ndarray, shape (s,)
        The start.
    """
    return problem.default_start() if c0 is None else problem.config(c0, "c0")


_F = TypeVar("_F", bound=Callable[..., Any])
_R = TypeVar("_R", bound="SolveResult | BatchResult")


def counting_compiles(func: _F) -> _F:
    """``func`` with Numba's compile seconds during the call added to its result's ``compile_s``.

    Kernels compile at their first call, within the solve.

    Parameters
    ----------
    func : callable
        A solve function returning a SolveResult or a BatchResult.

    Returns
    -------
    callable
        The wrapped function.
    """

    @functools.wraps(func)
    def counted(*args: Any, **kwargs: Any) -> Any:
        before = compile_seconds()
        return with_compiles(func(*args, **kwargs), before)

    return cast(_F, counted)


def with_compiles(result: _R, before: float) -> _R:
    """``result`` with Numba's compile seconds since ``before`` (a reading of
    :func:`~endoik.kernels.adapter.compile_seconds`) added to its ``compile_s``.

    Parameters
    ----------
    result : SolveResult or BatchResult
        A result just made, not yet seen by anyone.
    before : float
        The compile seconds when the call began.

    Returns
    -------
    SolveResult or BatchResult
        ``result``.
    """
    spent = compile_seconds() - before
    if spent:
        object.__setattr__(result, "compile_s", result.compile_s + spent)
    return result


def target_of(problem: Problem, target: Any, r: int) -> NDArray[np.float64]:
    """The target checked (:meth:`Problem.target`).

    A writable float vector of the right length ``r`` is taken as it is, its finiteness
    checked by the compiled loop.

    Parameters
    ----------
    problem : Problem
        The problem.
    target : array_like
        The target.
    r : int
        The task space's dimension.

    Returns
    -------
    ndarray, shape (r,)
        The target.
    """
    if type(target) is np.ndarray and target.dtype is _F64 and target.shape == (r,) and \
            problem.task is None and v.owned(target):
        return target
    return problem.target(target)


def c0_of(problem: Problem, c0: Any) -> NDArray[np.float64]:
    """The start checked (:meth:`Problem.config`), as :func:`target_of`.

    Parameters
    ----------
    problem : Problem
        The problem.
    c0 : array_like or None
        The start (None: the default start).

    Returns
    -------
    ndarray, shape (s,)
        The start.
    """
    if type(c0) is np.ndarray and c0.dtype is _F64 and c0.shape == (problem.s,) and \
            v.owned(c0):
        return c0
    return start(problem, c0)


def prepared_of(func: str, settings: Mapping[str, Any]) -> Prepared:
    """``prepared(options_of(func, None, settings))`` in one look-up for keywords seen before
    (by their names, values and types, as the default options' memo), and without building
    the look-up's key for those of the last call (equal as a dict, of the same types).

    Parameters
    ----------
    func : str
        The public function called (a key of :data:`KEYWORDS`).
    settings : mapping
        The call's keywords.

    Returns
    -------
    Prepared
        The settings and first loop options of the default options with the keywords.

    Raises
    ------
    InvalidInputError
        As :func:`options_of`.
    """
    global _LAST
    last = _LAST
    try:  # the keywords of the last call again (equal values of the same types)?
        if func == last[0] and settings == last[1] and \
                [*map(type, settings.values())] == last[2]:
            return last[3]
    except (TypeError, ValueError):  # a value that does not compare: not the same
        pass
    values = tuple(settings.values())
    key = (func, tuple(settings), values, *map(type, values))
    try:
        found = _PREPARED_MEMO.get(key)
    except TypeError:  # an unhashable setting: without the memo
        return prepared(options_of(func, None, settings))
    if found is None:
        found = prepared(options_of(func, None, settings))
        if len(_PREPARED_MEMO) >= MEMO_SIZE:
            _PREPARED_MEMO.clear()
        _PREPARED_MEMO[key] = found
    _LAST = (func, dict(settings), list(map(type, values)), found)
    return found


#: :func:`prepared_of` by the key of the default options' memo.
_PREPARED_MEMO: dict[tuple[Any, ...], Prepared] = {}
#: The last call of :func:`prepared_of` found in (or added to) the memo: its function, its
#: keywords, their types and what it returned.
_LAST: tuple[str, dict[str, Any], list[type], Any] = ("", {}, [], None)


def matrix_rows(name: str, value: Any, cols: int, rows: int | None = None
                 ) -> NDArray[np.float64]:
    """A finite (P, cols) float array (one row of length cols is taken as P rows when given).

    Parameters
    ----------
    name : str
        The parameter's name, for the errors.
    value : array_like
        The rows.
    cols : int
        The length of a row.
    rows : int, optional
        The number of rows required.

    Returns
    -------
    ndarray, shape (P, cols)
        The rows, owned.

    Raises
    ------
    ShapeError, NonFiniteError
        Rows of the wrong shape, or not finite.
    """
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


def task_targets(problem: Problem, targets: Any) -> NDArray[np.float64]:
    """Rows of flat targets for a problem with a task.

    Parameters
    ----------
    problem : Problem
        A problem with a task.
    targets : sequence
        What :meth:`Problem.target` accepts (4x4 poses for a pose task), or rows already flat.

    Returns
    -------
    ndarray, shape (P, r)
        The flat targets.

    Raises
    ------
    InvalidTypeError, ShapeError
        Not a sequence of targets.
    """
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

