"""The choices a solve is made of: a Jacobian inverse and a step rule, as small frozen objects.

``solve(problem, target, c0, inverse=SRI(0.5), step=FixedStep(0.1))`` is the paper's
iteration (17); ``kappa=`` and ``h=`` stay as its shorthand (``kappa=0.5, h=0.1``). Without
a step rule or ``h`` a solve takes :class:`AdaptiveStep`. Each strategy validates its own
parameters when it is made. An inverse is one class: its NumPy matrix, the engine code it
runs as, and, for an inverse compiled in its own right, the Numba text of its direction
(``engine``), which :func:`register_inverse` declares to :mod:`endoik.kernels.codes`. A step
rule is one class too, registered by :func:`register_step`; the names :func:`resolve`
accepts are those of the registries :data:`INVERSES` and :data:`STEPS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.kernels.codes import declare_inverse
from endoik.solver import inverses as _inv

__all__ = ["INVERSES", "SRI", "STEPS", "AdaptiveStep", "FixedStep", "Inverse", "PseudoInverse",
           "StepRule", "Transpose", "register_inverse", "register_step", "resolve"]

Array = NDArray[np.float64]
#: The inverses by name (:func:`register_inverse`): the names ``inverse=`` and the command
#: line accept.
INVERSES: dict[str, type[Inverse]] = {}
#: The step rules by name (:func:`register_step`), in the order they were registered.
STEPS: dict[str, type[StepRule]] = {}
_I = TypeVar("_I", bound="Inverse")
_S = TypeVar("_S", bound="StepRule")


class Inverse:
    """A Jacobian inverse ``J^#`` of the step ``c <- c - h J^# e``, eq. (17) (base class).

    A subclass is a frozen dataclass of its parameters, registered with
    :func:`register_inverse`. It runs in the compiled loop as the inverse of its ``code``;
    one that declares ``engine`` (the Numba text of ``_direction_<name>``, see
    :class:`endoik.kernels.codes.CompiledInverse`) is compiled in its own right, one that does
    not reuses the direction of the code it inherits (with its own ``kappa`` and ``rcond``).

    Parameters
    ----------
    code : int
        Class attribute: the engine code of the inverse.
    name : str
        Class attribute: the name of the inverse (``inverse=`` and the command line).
    """

    #: Engine code of the inverse.
    code: ClassVar[int]
    #: The command line's name of the inverse.
    name: ClassVar[str]
    #: Numba text of the direction ``_direction_<name>``, for an inverse compiled in its own
    #: right (None: the direction of ``code``, declared by another class).
    engine: ClassVar[str | None] = None
    #: How the constructor reads in messages (``SRI(kappa)``).
    usage: ClassVar[str] = ""
    #: The shorthand settings of ``resolve`` (``kappa``, ``rcond``) that this inverse takes.
    shorthand: ClassVar[tuple[str, ...]] = ()

    @property
    def kappa(self) -> float:
        """The regularisation the engine adds to the dexterity matrix (0 if none)."""
        return 0.0

    @property
    def rcond(self) -> float:
        """The relative pivot below which the engine calls the dexterity matrix singular."""
        return 0.0

    @classmethod
    def from_shorthand(cls, kappa: Any = None, rcond: Any = None) -> Inverse:
        """The inverse of this class that the shorthand ``kappa`` and ``rcond`` ask for.

        Parameters
        ----------
        kappa, rcond : float or None
            The shorthand of :func:`resolve`; this base refuses both and makes ``cls()``.

        Returns
        -------
        Inverse

        Raises
        ------
        InvalidInputError
            When a setting is given that the inverse does not take.
        """
        for key, val in (("kappa", kappa), ("rcond", rcond)):
            if val is not None:
                raise InvalidInputError(key, val, f"None with inverse='{cls.name}'")
        return cls()

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """The (s, r) matrix ``J^#`` for a Jacobian ``J`` (r, s) and ``M^-1`` (s, s) or None.

        Parameters
        ----------
        J : array_like, shape (r, s)
            The Jacobian (5) in coefficients.
        Minv : array_like, shape (s, s), optional
            ``M^-1`` of the inner product (3); None for M = I.

        Returns
        -------
        ndarray, shape (s, r)
        """
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description.

        Returns
        -------
        dict
            ``name`` and the parameters.
        """
        return {"name": self.name}


def register_inverse(cls: type[_I]) -> type[_I]:
    """Register the inverse ``cls`` by its ``name``, and declare its direction when it has one.

    Parameters
    ----------
    cls : type
        A subclass of :class:`Inverse` with ``name`` and ``code``; with ``engine`` it is
        compiled into the loop as that code (:func:`endoik.kernels.codes.declare_inverse`).

    Returns
    -------
    type
        ``cls`` itself (so that this is a class decorator).

    Raises
    ------
    InvalidTypeError
        When ``cls`` is not a subclass of :class:`Inverse`.
    ValueError
        When its name belongs to another class, or its engine declaration is refused.
    """
    if not isinstance(cls, type) or not issubclass(cls, Inverse):
        raise InvalidTypeError("cls", cls, "a subclass of endoik.solver.strategies.Inverse")
    known = INVERSES.get(cls.name)
    if known is not None and known is not cls:
        raise ValueError(f"inverse name {cls.name!r} belongs to {known.__name__}")
    if vars(cls).get("engine") is not None:
        declare_inverse(cls.name, cls.code, str(cls.engine))
    INVERSES[cls.name] = cls
    return cls


@register_inverse
@dataclass(frozen=True)
class SRI(Inverse):
    """Singularity-robust inverse ``J* (kappa I + D)^-1``, eq. (13), the optimal learning operator.

    Parameters
    ----------
    kappa : float
        The regularisation parameter kappa > 0 of the performance index (12).

    Examples
    --------
    >>> SRI(0.5).matrix([[2.0, 0.0]]).round(3).tolist()
    [[0.444], [0.0]]
    """

    kappa: float = 0.5  # type: ignore[assignment]
    code = 0
    name = "sri"
    usage = "SRI(kappa)"
    shorthand = ("kappa",)
    engine = '''
@njit(cache=True, inline='always')
def _direction_sri(J, JM, e, r, s, kappa, rcond, d, Dk, L, z):
    """The SRI, eq. (13): d = M^-1 J' (kappa I + J M^-1 J')^-1 e (kappa > 0: no pivot test)."""
    return _dexterity_direction(J, JM, e, r, s, kappa, 0.0, d, Dk, L, z)
'''

    def __post_init__(self) -> None:
        object.__setattr__(self, "kappa", v.real("kappa", self.kappa, low=0.0, low_open=True))

    @classmethod
    def from_shorthand(cls, kappa: Any = None, rcond: Any = None) -> Inverse:
        if rcond is not None:
            raise InvalidInputError("rcond", rcond, "None with the SRI inverse (rcond "
                                    "belongs to PseudoInverse)")
        return cls(0.5 if kappa is None else kappa)

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """``J^SRI = M^-1 J' (kappa I + J M^-1 J')^-1``, eq. (13), shape (s, r)."""
        return _inv.sri(np.asarray(J), self.kappa, None if Minv is None else np.asarray(Minv))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kappa": self.kappa}


@register_inverse
@dataclass(frozen=True)
class PseudoInverse(Inverse):
    """Jacobian pseudo-inverse ``J* D^-1`` (eq. (13) with kappa = 0).

    Parameters
    ----------
    rcond : float
        A configuration is singular when a pivot of the factorisation ``D = L diag L'``
        falls below ``rcond`` times D's largest diagonal entry; the solve then ends with
        status ``singular``.

    Examples
    --------
    >>> PseudoInverse().matrix([[2.0, 0.0]]).tolist()
    [[0.5], [0.0]]
    """

    rcond: float = 1e-12  # type: ignore[assignment]
    code = 1
    name = "pinv"
    usage = "PseudoInverse()"
    shorthand = ("rcond",)
    engine = '''
@njit(cache=True, inline='always')
def _direction_pinv(J, JM, e, r, s, kappa, rcond, d, Dk, L, z):
    """The pseudo-inverse: d = M^-1 J' (J M^-1 J')^-1 e, False below rcond (kappa unused)."""
    return _dexterity_direction(J, JM, e, r, s, 0.0, rcond, d, Dk, L, z)
'''

    def __post_init__(self) -> None:
        object.__setattr__(self, "rcond", v.real("rcond", self.rcond, low=0.0, high=1.0))

    @classmethod
    def from_shorthand(cls, kappa: Any = None, rcond: Any = None) -> Inverse:
        if kappa is not None and not (kappa == 0):
            raise InvalidInputError("kappa", kappa, "0 or None with inverse='pinv'")
        return cls(1e-12 if rcond is None else rcond)

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """``J^# = M^-1 J' (J M^-1 J')^-1``, shape (s, r); refuses a singular ``J``."""
        return _inv.pseudo_inverse(np.asarray(J), None if Minv is None else np.asarray(Minv),
                                   self.rcond)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "rcond": self.rcond}


@register_inverse
@dataclass(frozen=True)
class Transpose(Inverse):
    """Jacobian transpose, the adjoint ``J* = M^-1 J'`` of eq. (8).

    Examples
    --------
    >>> Transpose().matrix([[2.0, 0.0]]).tolist()
    [[2.0], [0.0]]
    """

    code = 2
    name = "transpose"
    usage = "Transpose()"
    engine = '''
@njit(cache=True, inline='always')
def _direction_transpose(J, JM, e, r, s, kappa, rcond, d, Dk, L, z):
    """The transpose, the adjoint (8): d = M^-1 J' e (it always exists)."""
    for col in range(s):
        acc = 0.0
        for i in range(r):
            acc += JM[i, col] * e[i]
        d[col] = acc
    return True
'''

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """``J^# = M^-1 J'``, eq. (8), shape (s, r)."""
        return _inv.transpose(np.asarray(J), None if Minv is None else np.asarray(Minv))


class StepRule:
    """How the step length h of iteration (17) is chosen (base class).

    A subclass is a frozen dataclass of its settings, registered with :func:`register_step`;
    the compiled loop takes it as the four numbers of :meth:`engine` and its ``adaptive``
    flag.

    Parameters
    ----------
    name : str
        Class attribute: the name of the rule (``step=`` and the command line).
    adaptive : bool
        Class attribute: whether a step is accepted only when it lowers ``||e||``.
    """

    name: ClassVar[str]
    adaptive: ClassVar[bool]
    #: How the constructor reads in messages (``FixedStep(h)``).
    usage: ClassVar[str] = ""
    #: The shorthand settings of ``resolve`` besides ``h`` that this rule takes.
    settings: ClassVar[tuple[str, ...]] = ()

    @property
    def h0(self) -> float:
        """The first step length."""
        raise NotImplementedError

    @classmethod
    def from_shorthand(cls, h: Any = None, **settings: Any) -> StepRule:
        """The rule of this class that the shorthand ``h`` and ``settings`` ask for.

        Parameters
        ----------
        h : float or None
            The step length of :func:`resolve`'s shorthand.
        **settings
            The rule's other settings (those of ``settings``), each given.

        Returns
        -------
        StepRule
        """
        raise NotImplementedError

    def engine(self) -> tuple[float, float, float, float]:
        """The rule as the compiled loop takes it.

        Returns
        -------
        tuple of float
            ``(h_max, grow, shrink, h_min)``.
        """
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description.

        Returns
        -------
        dict
            ``name`` and the settings.
        """
        return {"name": self.name}


def register_step(cls: type[_S]) -> type[_S]:
    """Register the step rule ``cls`` by its ``name``.

    Parameters
    ----------
    cls : type
        A subclass of :class:`StepRule` with ``name`` and ``adaptive``.

    Returns
    -------
    type
        ``cls`` itself (so that this is a class decorator).

    Raises
    ------
    InvalidTypeError
        When ``cls`` is not a subclass of :class:`StepRule`.
    ValueError
        When its name belongs to another class.
    """
    if not isinstance(cls, type) or not issubclass(cls, StepRule):
        raise InvalidTypeError("cls", cls, "a subclass of endoik.solver.strategies.StepRule")
    known = STEPS.get(cls.name)
    if known is not None and known is not cls:
        raise ValueError(f"step rule name {cls.name!r} belongs to {known.__name__}")
    STEPS[cls.name] = cls
    return cls


@register_step
@dataclass(frozen=True)
class FixedStep(StepRule):
    """The paper's sampled flow: ``c <- c - h J^# e`` with one h throughout, eq. (17).

    Parameters
    ----------
    h : float
        The sampling rate h > 0 of Section 4.

    Examples
    --------
    >>> FixedStep(0.2).engine()
    (0.2, 1.0, 0.5, 0.2)
    """

    h: float = 0.1
    name = "fixed"
    adaptive = False
    usage = "FixedStep(h)"

    def __post_init__(self) -> None:
        object.__setattr__(self, "h", v.real("h", self.h, low=0.0, low_open=True))

    @property
    def h0(self) -> float:
        return self.h

    @classmethod
    def from_shorthand(cls, h: Any = None, **settings: Any) -> StepRule:
        if settings:
            key = sorted(settings)[0]
            raise InvalidInputError(key, settings[key], "None with a fixed step (it is a "
                                    "setting of AdaptiveStep)")
        return cls(0.1 if h is None else h)

    def engine(self) -> tuple[float, float, float, float]:
        return self.h, 1.0, 0.5, self.h

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "h": self.h}


@register_step
@dataclass(frozen=True)
class AdaptiveStep(StepRule):
    """A step accepted only when it lowers ``||e||``: h shrinks until it does, then grows.

    Parameters
    ----------
    h0 : float
        The first step length, at most ``h_max``.
    h_max : float
        The largest step length.
    grow : float
        Factor (>= 1) applied to h after an accepted step, up to ``h_max``.
    shrink : float
        Factor in (0, 1) applied to h after a rejected step.
    h_min : float
        Below this step length the solve ends with status ``step_underflow``.

    Examples
    --------
    >>> AdaptiveStep(h0=0.2, h_max=0.5).engine()
    (0.5, 2.0, 0.5, 1e-08)
    """

    h0: float = 0.1  # type: ignore[assignment]
    h_max: float = 1.0
    grow: float = 2.0
    shrink: float = 0.5
    h_min: float = 1e-8
    name = "adaptive"
    adaptive = True
    usage = "AdaptiveStep(...)"
    settings = ("h_max", "grow", "shrink", "h_min")

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "h0", v.real("h0", self.h0, low=0.0, low_open=True))
        set_(self, "h_max", v.real("h_max", self.h_max, low=0.0, low_open=True))
        set_(self, "grow", v.real("grow", self.grow, low=1.0))
        set_(self, "shrink", v.real("shrink", self.shrink, low=0.0, high=1.0, low_open=True,
                                    high_open=True))
        set_(self, "h_min", v.real("h_min", self.h_min, low=0.0, low_open=True))
        if self.h0 > self.h_max:
            raise InvalidInputError("h0", self.h0, f"at most h_max = {self.h_max}")
        if self.h_min > self.h_max:
            raise InvalidInputError("h_min", self.h_min, f"at most h_max = {self.h_max}")

    @classmethod
    def from_shorthand(cls, h: Any = None, **settings: Any) -> StepRule:
        h_max = v.real("h_max", settings.get("h_max", 1.0), low=0.0, low_open=True)
        if h is not None and v.real("h", h, low=0.0, low_open=True) > h_max:
            raise InvalidInputError("h", h, f"at most h_max = {h_max} with step='adaptive'")
        return cls(h0=0.1 if h is None else h, **settings)

    def engine(self) -> tuple[float, float, float, float]:
        return self.h_max, self.grow, self.shrink, self.h_min

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "h0": self.h0, "h_max": self.h_max, "grow": self.grow,
                "shrink": self.shrink, "h_min": self.h_min}


def _step_settings() -> list[str]:
    """The shorthand settings of the registered step rules besides ``h``, in order."""
    return list(dict.fromkeys(key for rule in STEPS.values() for key in rule.settings))


def _usages(registry: dict[str, Any]) -> str:
    """``A(x), B() or C()``: how the registered classes read in messages."""
    return ", ".join(cls.usage for cls in registry.values())


def _inverse(inverse: Any, kappa: Any, rcond: Any) -> Inverse:
    """The inverse :func:`resolve` makes of ``inverse`` and the shorthand."""
    if inverse is None or isinstance(inverse, str):
        name = "sri" if inverse is None else inverse
        if name not in INVERSES:
            raise ChoiceError("inverse", inverse, sorted(INVERSES))
        return INVERSES[name].from_shorthand(kappa=kappa, rcond=rcond)
    if isinstance(inverse, Inverse):
        for key, val in (("kappa", kappa), ("rcond", rcond)):
            if val is not None and not (key in inverse.shorthand
                                        and v.real(key, val) == getattr(inverse, key)):
                raise InvalidInputError(key, val, f"None: the inverse is already given as "
                                        f"{inverse!r}")
        return inverse
    raise InvalidTypeError("inverse", inverse, f"{_usages(INVERSES)} "
                           f"or one of the names {sorted(INVERSES)}")


def _step(step: Any, h: Any, given: dict[str, Any]) -> StepRule:
    """The step rule :func:`resolve` makes of ``step``, ``h`` and the settings ``given``."""
    if step is None or isinstance(step, str):
        # no step named: the paper's fixed step when its shorthand h is given alone, else the
        # adaptive step (the default: it needs a few iterations where a fixed h needs hundreds)
        name = step if step is not None else ("fixed" if h is not None and not given
                                              else "adaptive")
        if name not in STEPS:
            raise ChoiceError("step", step, list(STEPS))
        return STEPS[name].from_shorthand(h, **given)
    if isinstance(step, StepRule):
        if h is not None and v.real("h", h) != step.h0:
            raise InvalidInputError("h", h, f"None: the step is already given as {step!r}")
        if given:
            key = sorted(given)[0]
            raise InvalidInputError(key, given[key], f"None: the step is already given as "
                                    f"{step!r}")
        return step
    raise InvalidTypeError("step", step, f"{_usages(STEPS)} or one of the "
                           f"names {sorted(STEPS)}")


def resolve(inverse: Any = None, step: Any = None, *, kappa: Any = None, h: Any = None,
            rcond: Any = None, **adaptive: Any) -> tuple[Inverse, StepRule]:
    """The strategies of a solve from explicit objects, names and the paper's shorthand, eq. (17).

    ``kappa=0.5, h=0.1`` is exactly ``SRI(0.5), FixedStep(0.1)``, the paper's iteration (17).
    A shorthand that conflicts with an explicit strategy, or means nothing for it, is refused.

    Parameters
    ----------
    inverse : Inverse, str or None
        An :class:`Inverse`, a name of :data:`INVERSES` (``"sri"``, ``"pinv"``,
        ``"transpose"``) or None (SRI).
    step : StepRule, str or None
        A :class:`StepRule`, a name of :data:`STEPS` (``"fixed"``, ``"adaptive"``) or None:
        ``AdaptiveStep()``, or ``FixedStep(h)`` when the shorthand ``h`` is given without
        adaptive settings.
    kappa, h, rcond : float or None
        Shorthand for the inverse's kappa or rcond and the (first) step length.
    **adaptive
        The adaptive settings ``h_max``, ``grow``, ``shrink``, ``h_min``.

    Returns
    -------
    tuple of (Inverse, StepRule)

    Raises
    ------
    InvalidInputError, InvalidTypeError, ChoiceError
        For an unknown name or setting, a bool, or a shorthand that conflicts.
    """
    keys = _step_settings()
    unknown = set(adaptive) - set(keys)
    if unknown:
        raise InvalidInputError(sorted(unknown)[0], adaptive[sorted(unknown)[0]],
                                f"one of the step settings {keys}")
    for key, val in (("kappa", kappa), ("h", h), ("rcond", rcond), *adaptive.items()):
        if isinstance(val, bool):
            raise InvalidTypeError(key, val, "a real number, not a bool")
    inv = _inverse(inverse, kappa, rcond)
    given = {k: val for k, val in adaptive.items() if val is not None}
    return inv, _step(step, h, given)
