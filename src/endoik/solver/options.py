"""Every setting of a solve, once: :class:`Options`, validated in one place.

:func:`endoik.solve`, :func:`endoik.solve_many`, :func:`endoik.solve_flow` and
:func:`endoik.solve_constrained` take ``options=Options(...)`` and the same settings as
keywords (the paper's shorthand ``kappa=``, ``h=``), which override the options' own. The
compiled loop's option arrays are packed by name from one table (:data:`LOOP_FIELDS`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, NamedTuple, TypedDict

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.kernels.adapter import LoopOptions
from endoik.solver.objectives import MinNorm
from endoik.solver.result import Settings
from endoik.solver.strategies import SRI, Inverse, StepRule, resolve

__all__ = [
    "FLOW_METHODS",
    "KEYWORDS",
    "LOOP_FIELDS",
    "MAX_ITER",
    "ConstrainedKeywords",
    "FlowKeywords",
    "IterationKeywords",
    "ManyKeywords",
    "Options",
    "Prepared",
    "SolveKeywords",
    "UnknownSettingError",
    "divergence_bound",
    "loop_options",
    "options_of",
    "prepared",
    "unsupported",
]

#: Largest accepted ``max_iter`` (the error history alone then takes 80 MB).
MAX_ITER = 10_000_000
FLOW_METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")
#: Stalled test (see engine.solve_loop): window, stationarity bound, relative progress bound.
STALL_WINDOW = 100
STALL_SIGMA = 1e-4
STALL_PROGRESS = 1e-6
_ADAPTIVE = ("h_max", "grow", "shrink", "h_min")


def divergence_bound(div_bound: float | None, err0: float) -> float:
    """The ``||e||`` past which a solve has diverged, as the compiled loop sets it.

    Parameters
    ----------
    div_bound : float or None
        The setting (None: the default).
    err0 : float
        ``||e||`` at the start.

    Returns
    -------
    float
        ``div_bound``, or ``1e8 max(1, ||e0||)``.
    """
    return div_bound if div_bound is not None else 1e8 * max(1.0, err0)


@dataclass(frozen=True)
class Options:
    """The settings of a solve, validated when made.

    Parameters
    ----------
    inverse : Inverse or str, optional
        ``SRI(kappa)`` (default, eq. (13)), ``PseudoInverse(rcond)``, ``Transpose()`` or
        their names ``"sri"``, ``"pinv"``, ``"transpose"``.
    step : StepRule or str, optional
        ``AdaptiveStep()`` (default) or ``FixedStep(h)``, or ``"adaptive"``, ``"fixed"``.
    kappa, h, rcond, h_max, grow, shrink, h_min : float, optional
        The paper's shorthand: ``kappa=0.5, h=0.1`` is ``SRI(0.5), FixedStep(0.1)``.
    tol : float
        The motion must reach the target within ``tol``.
    max_iter : int
        Iteration limit, all grids together.
    div_bound : float, optional
        ``||e||`` past which the solve has diverged (default ``1e8 max(1, ||e0||)``).
    time_limit : float, optional
        Wall-time limit in seconds.
    verify : bool
        Verify the motion beyond the RK4 grid.
    max_refinements : int
        How often verification may refine the grid or tighten the tolerance.
    restarts, seed : int
        More starts where the first does not converge, and their seed.
    objective : MinNorm, optional
        An objective among the solutions.
    record : bool
        :func:`endoik.solve_many`: keep the error histories.
    gamma, theta_max, rtol, atol, method
        :func:`endoik.solve_flow`: the gain of (16), its horizon and SciPy's settings.
    ctol, factor, window, stall_rtol
        :func:`endoik.solve_constrained`: the constraints' tolerance, the check grid's
        refinement and the stall test.

    Raises
    ------
    InvalidInputError
        A setting of the wrong type or range (the exception names it).

    Examples
    --------
    >>> import endoik as ek
    >>> opts = ek.Options(kappa=0.5, h=0.1, tol=1e-8)
    >>> opts.settings.step
    FixedStep(h=0.1)
    >>> ek.Options(tol=-1.0)
    Traceback (most recent call last):
    ...
    endoik.errors.InvalidInputError: tol: expected a number in (0.0, inf], got -1.0
    """

    inverse: Inverse | str | None = None
    step: StepRule | str | None = None
    kappa: float | None = None
    h: float | None = None
    rcond: float | None = None
    h_max: float | None = None
    grow: float | None = None
    shrink: float | None = None
    h_min: float | None = None
    tol: float = 1e-6
    max_iter: int = 10_000
    div_bound: float | None = None
    time_limit: float | None = None
    verify: bool = True
    max_refinements: int = 4
    restarts: int = 0
    seed: int = 0
    objective: MinNorm | None = None
    record: bool = False
    gamma: float = 1.0
    theta_max: float = 200.0
    rtol: float = 1e-8
    atol: float = 1e-10
    method: str = "LSODA"
    ctol: float = 1e-9
    factor: int = 10
    window: int = 30
    stall_rtol: float = 1e-5
    settings: Settings = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "settings", _validated(self))
        v.integer("restarts", self.restarts, low=0, high=10_000)
        v.integer("seed", self.seed, low=0)
        if self.objective is not None and not isinstance(self.objective, MinNorm):
            raise InvalidTypeError("objective", self.objective, "None or endoik.MinNorm(...)")
        if not isinstance(self.record, bool):
            raise InvalidTypeError("record", self.record, "True or False")
        v.real("gamma", self.gamma, low=0.0, low_open=True)
        v.real("theta_max", self.theta_max, low=0.0, low_open=True)
        v.real("rtol", self.rtol, low=1e-13, high=1.0)
        v.real("atol", self.atol, low=0.0, low_open=True)
        if not isinstance(self.method, str) or self.method not in FLOW_METHODS:
            raise ChoiceError("method", self.method, FLOW_METHODS)
        v.real("ctol", self.ctol, low=0.0)
        v.integer("factor", self.factor, low=1, high=1000)
        v.integer("window", self.window, low=2, high=1_000_000)
        v.real("stall_rtol", self.stall_rtol, low=0.0)


def _validated(o: Options) -> Settings:
    """The :class:`Settings` of iteration (17) in ``o``: the strategies resolved from the
    objects, names and shorthand, and the solver's own checks."""
    adaptive = {k: getattr(o, k) for k in _ADAPTIVE if getattr(o, k) is not None}
    inv, rule = resolve(o.inverse, o.step, kappa=o.kappa, h=o.h, rcond=o.rcond, **adaptive)
    if not isinstance(o.verify, bool):
        raise InvalidTypeError("verify", o.verify, "True or False")
    return Settings(
        inverse=inv, step=rule, tol=v.real("tol", o.tol, low=0.0, low_open=True),
        max_iter=v.integer("max_iter", o.max_iter, low=0, high=MAX_ITER),
        div_bound=None if o.div_bound is None else v.real("div_bound", o.div_bound, low=0.0,
                                                          low_open=True),
        time_limit=None if o.time_limit is None else v.real("time_limit", o.time_limit,
                                                            low=0.0, low_open=True),
        verify=o.verify,
        max_refinements=v.integer("max_refinements", o.max_refinements, low=0, high=20))


class IterationKeywords(TypedDict, total=False):
    """The keywords of the iteration (17) that :func:`endoik.solve`, :func:`endoik.solve_many`
    and :func:`endoik.solve_constrained` all take: the strategies, their shorthand, ``tol``
    and ``max_iter``.

    Parameters
    ----------
    **settings
        The fields of :class:`Options` of the same names.
    """

    inverse: Inverse | str | None
    step: StepRule | str | None
    kappa: float | None
    h: float | None
    rcond: float | None
    h_max: float | None
    grow: float | None
    shrink: float | None
    h_min: float | None
    tol: float
    max_iter: int


class SolveKeywords(IterationKeywords, total=False):
    """The keywords of :func:`endoik.solve` (the fields of :class:`Options`).

    Parameters
    ----------
    **settings
        The fields of :class:`Options` of the same names.
    """

    div_bound: float | None
    time_limit: float | None
    verify: bool
    max_refinements: int
    restarts: int
    seed: int
    objective: MinNorm | None


class ManyKeywords(IterationKeywords, total=False):
    """The keywords of :func:`endoik.solve_many`.

    Parameters
    ----------
    **settings
        The fields of :class:`Options` of the same names.
    """

    div_bound: float | None
    verify: bool
    max_refinements: int
    record: bool


class FlowKeywords(TypedDict, total=False):
    """The keywords of :func:`endoik.solve_flow`.

    Parameters
    ----------
    **settings
        The fields of :class:`Options` of the same names.
    """

    inverse: Inverse | str | None
    kappa: float | None
    gamma: float
    tol: float
    theta_max: float
    rtol: float
    atol: float
    method: str
    verify: bool


class ConstrainedKeywords(IterationKeywords, total=False):
    """The keywords of :func:`endoik.solve_constrained`.

    Parameters
    ----------
    **settings
        The fields of :class:`Options` of the same names.
    """

    time_limit: float | None
    verify: bool
    max_refinements: int
    objective: MinNorm | None
    ctol: float
    factor: int
    window: int
    stall_rtol: float


#: The keywords each solve function takes.
KEYWORDS: dict[str, frozenset[str]] = {
    "endoik.solve": SolveKeywords.__optional_keys__,
    "endoik.solve_many": ManyKeywords.__optional_keys__,
    "endoik.solve_flow": FlowKeywords.__optional_keys__,
    "endoik.solve_constrained": ConstrainedKeywords.__optional_keys__,
}
_DEFAULT = Options()


class UnknownSettingError(InvalidTypeError):
    """A keyword that is no setting of the solve function called (a :class:`TypeError`, as
    Python's own for an unexpected keyword argument, and an :class:`InvalidInputError`).

    Parameters
    ----------
    func : str
        The function called.
    parameter : str
        The keyword.
    value : object
        Its value.
    """

    def __init__(self, func: str, parameter: str, value: Any) -> None:
        super().__init__(parameter, value, f"a keyword of {func}, one of "
                         f"{sorted(KEYWORDS[func])}")
        self.func = func
        self.args = (f"{func}() got an unexpected keyword argument {parameter!r} (its "
                     f"settings: {', '.join(sorted(KEYWORDS[func]))})",)

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.func, self.parameter, self.value))


def options_of(func: str, options: Any, settings: Mapping[str, Any]) -> Options:
    """The :class:`Options` of a call of ``func``: ``options`` (default ``Options()``) with
    the keywords ``settings`` in place of its own (memoised by the keywords and their types).

    Parameters
    ----------
    func : str
        The public function called (a key of :data:`KEYWORDS`).
    options : Options or None
        The call's ``options=``.
    settings : mapping
        The call's other keywords.

    Returns
    -------
    Options
        The validated options.

    Raises
    ------
    InvalidTypeError
        ``options`` is not an :class:`Options`.
    UnknownSettingError
        A keyword is not a setting of ``func``.
    """
    if options is None:
        options = _DEFAULT
    elif type(options) is not Options:
        raise InvalidTypeError("options", options, "an endoik.Options")
    if not settings:
        return options
    key: tuple[Any, ...] | None = None
    if options is _DEFAULT:  # the common call: one look-up by the keywords, their types too
        values = tuple(settings.values())
        key = (func, tuple(settings), values, *map(type, values))
        try:
            found = _DEFAULT_MEMO.get(key)
        except TypeError:  # an unhashable setting: without the memo
            found = key = None
        if found is not None:
            return found
    allowed = KEYWORDS[func]
    for name in settings:
        if name not in allowed:
            raise UnknownSettingError(func, name, settings[name])
    if options is _DEFAULT:
        made = replace(options, **settings)
        if key is not None:
            if len(_DEFAULT_MEMO) >= _MEMO_SIZE:
                _DEFAULT_MEMO.clear()
            _DEFAULT_MEMO[key] = made
        return made
    typed: Any = tuple((k, type(x), x) for k, x in settings.items())
    try:
        return _memo(options, typed)
    except TypeError as exc:
        if isinstance(exc, InvalidInputError):
            raise
        return replace(options, **settings)  # an unhashable setting: without the memo


#: How many distinct keyword sets each memo keeps (it starts again when full).
_MEMO_SIZE = 256
#: ``Options()`` with a call's keywords, by ``(function, names, values, their types)``: the
#: keywords are known to be the function's when found.
_DEFAULT_MEMO: dict[tuple[Any, ...], Options] = {}


@lru_cache(maxsize=64)
def _memo(options: Options, items: Any) -> Options:
    return replace(options, **{k: x for k, _t, x in items})


#: The regularisation kappa of the SRI (13) a robot's solve takes when no inverse is given.
#: Along an eigenvector of the dexterity matrix (9) of eigenvalue ``lambda`` a step of
#: iteration (17) leaves about ``kappa / (kappa + lambda)`` of the error; a robot's pose task
#: has directions of small ``lambda``, along which the paper's kappa = 0.5 takes hundreds of
#: steps, or the iteration limit (docs/benchmarks.md, "A robot's default inverse"); the
#: adaptive step keeps the smaller kappa's longer steps safe.
ROBOT_KAPPA = 1e-3
_ROBOT_INVERSE = SRI(ROBOT_KAPPA)
#: The kappa of a robot's constrained iteration on rows linearised from nonlinear constraints
#: (:class:`endoik.solver.constrained_iteration.Iteration`) when no inverse is given: the
#: paper's, whose bound on the step, ``||dc|| <= ||e|| / (2 sqrt(kappa))``, keeps each step
#: where the linearised rows hold.
NONLINEAR_KAPPA = 0.5


def robot_options(options: Options) -> Options:
    """The options of a solve of a robot's problem (``Model.robot``): ``SRI(ROBOT_KAPPA)``
    (eq. (13)) where no inverse is given, the other settings as they are.

    Parameters
    ----------
    options : Options
        The call's options.

    Returns
    -------
    Options
        ``options`` itself where ``inverse``, ``kappa`` or ``rcond`` is given, else the
        same with ``inverse=SRI(ROBOT_KAPPA)``.
    """
    if options.inverse is not None or options.kappa is not None or options.rcond is not None:
        return options
    try:
        return _robot_memo(options)
    except TypeError:  # an unhashable setting: without the memo
        return replace(options, inverse=_ROBOT_INVERSE)


@lru_cache(maxsize=64)
def _robot_memo(options: Options) -> Options:
    return replace(options, inverse=_ROBOT_INVERSE)


def robot_default(options: Options) -> bool:
    """Whether the inverse of ``options`` is the one :func:`robot_options` chose (none was
    given), not one the caller gave (even an equal one).

    Parameters
    ----------
    options : Options
        The options after :func:`robot_options`.

    Returns
    -------
    bool
    """
    return options.inverse is _ROBOT_INVERSE


def unsupported(func: str, options: Options, names: tuple[str, ...]) -> None:
    """Refuse the settings ``names`` that ``func`` does not take when they differ from their
    defaults in ``options``.

    Parameters
    ----------
    func : str
        The public function called.
    options : Options
        Its options.
    names : tuple of str
        The settings it does not take.

    Raises
    ------
    InvalidInputError
        A setting among ``names`` is not its default.
    """
    for name in names:
        value = getattr(options, name)
        if value != getattr(_DEFAULT, name):
            raise InvalidInputError(name, value, f"{getattr(_DEFAULT, name)!r} for {func}")


#: The compiled loop's options read from the settings, by name (see engine.solve_loop); the
#: rest (``it0``, ``it_end``, ``h``, ``div_bound``, ``record``) are each call's own.
LOOP_FIELDS: dict[str, Callable[[Settings], float]] = {
    "inverse": lambda st: st.inverse.code,
    "adaptive": lambda st: st.step.adaptive,
    "max_iter": lambda st: st.max_iter,
    "stall_window": lambda st: STALL_WINDOW,
    "kappa": lambda st: st.inverse.kappa,
    "tol": lambda st: st.tol,
    "h_max": lambda st: st.step.engine()[0],
    "grow": lambda st: st.step.engine()[1],
    "shrink": lambda st: st.step.engine()[2],
    "h_min": lambda st: st.step.engine()[3],
    "rcond": lambda st: st.inverse.rcond,
    "stall_sigma": lambda st: STALL_SIGMA,
    "stall_progress": lambda st: STALL_PROGRESS,
}


def loop_options(st: Settings, *, it0: int, it_end: int, h: float, div: float,
                 record: bool) -> LoopOptions:
    """The compiled loop's option arrays for one call, packed by name.

    Parameters
    ----------
    st : Settings
        The solve's settings (see :data:`LOOP_FIELDS`).
    it0, it_end : int
        The iterations the call starts at and stops by.
    h, div : float
        The step length to start with and the divergence bound (-1: from ``||e0||``).
    record : bool
        Whether the loop records ``||e||`` per iteration.

    Returns
    -------
    LoopOptions
        The arrays.
    """
    return LoopOptions(**{name: read(st) for name, read in LOOP_FIELDS.items()},
                       it0=it0, it_end=it_end, h=h, div_bound=div, record=record)


class Prepared(NamedTuple):
    """Settings and the first loop call's option arrays (never written by the kernels).

    Parameters
    ----------
    st : Settings
        The settings.
    iopt, fopt : ndarray
        The loop's integer and float options.
    stats0 : ndarray
        The loop's statistics before its first call (read-only).
    alone : bool
        Whether a solve of these options is the compiled loop alone: no restarts, seed,
        objective or time limit.
    """

    st: Settings
    iopt: NDArray[np.int64]
    fopt: NDArray[np.float64]
    stats0: NDArray[np.float64]  # the loop's statistics before its first call
    alone: bool


def prepared(options: Options) -> Prepared:
    """The settings and first loop options of ``options``, made once per distinct options.

    Parameters
    ----------
    options : Options
        The validated options.

    Returns
    -------
    Prepared
        What a solve's first loop call runs on: a small solve's Python layer is then one
        look-up.
    """
    done = options.__dict__.get("_prepared")
    if done is None:
        done = _prepare(options)
        object.__setattr__(options, "_prepared", done)
    return done


def _prepare(options: Options) -> Prepared:
    st = options.settings
    opts = loop_options(st, it0=0, it_end=st.max_iter, h=st.step.h0,
                        div=-1.0 if st.div_bound is None else st.div_bound, record=True)
    # iopt and fopt stay writable (the kernels never write them): every loop call then has
    # the same argument types, and Numba compiles the loop once
    stats0 = np.array((st.step.h0, 0.0, 0.0, 0.0, 0.0, 1.0))
    stats0.setflags(write=False)
    alone = not (options.restarts or options.seed) and options.objective is None and \
        st.time_limit is None
    return Prepared(st, opts.iopt, opts.fopt, stats0, alone)
