"""The choices a solve is made of: a Jacobian inverse and a step rule, as small frozen objects.

``solve(problem, target, c0, inverse=SRI(0.5), step=FixedStep(0.1))`` is the paper's
iteration (17); ``kappa=`` and ``h=`` stay as its shorthand (``kappa=0.5, h=0.1``). Without
a step rule or ``h`` a solve takes :class:`AdaptiveStep`. Each strategy validates its own
parameters when it is made and carries the integer code the compiled engine uses.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.kernels.codes import INVERSE_CODES
from endoik.solve import inverses as _inv

__all__ = ["SRI", "AdaptiveStep", "FixedStep", "Inverse", "PseudoInverse", "StepRule",
           "Transpose", "resolve"]

Array = NDArray[np.float64]


class Inverse:
    """A Jacobian inverse ``J^#`` of the step ``c <- c - h J^# e`` (base class)."""

    #: Engine code of the inverse.
    code: ClassVar[int]
    #: The command line's name of the inverse.
    name: ClassVar[str]

    @property
    def kappa(self) -> float:
        """The regularisation the engine adds to the dexterity matrix (0 if none)."""
        return 0.0

    @property
    def rcond(self) -> float:
        """The relative pivot below which the engine calls the dexterity matrix singular."""
        return 0.0

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """The (s, r) matrix ``J^#`` for a Jacobian ``J`` (r, s) and ``M^-1`` (s, s) or None."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description."""
        return {"name": self.name}


@dataclass(frozen=True)
class SRI(Inverse):
    """Singularity-robust inverse ``J* (kappa I + D)^-1``, eq. (13), the optimal learning operator.

    Parameters
    ----------
    kappa : float
        The regularisation parameter kappa > 0 of the performance index (12).
    """

    kappa: float = 0.5  # type: ignore[assignment]
    code: ClassVar[int] = INVERSE_CODES["sri"]
    name: ClassVar[str] = "sri"

    def __post_init__(self) -> None:
        object.__setattr__(self, "kappa", v.real("kappa", self.kappa, low=0.0, low_open=True))

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """``J^SRI = M^-1 J' (kappa I + J M^-1 J')^-1``, eq. (13), shape (s, r)."""
        return _inv.sri(np.asarray(J), self.kappa, None if Minv is None else np.asarray(Minv))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kappa": self.kappa}


@dataclass(frozen=True)
class PseudoInverse(Inverse):
    """Jacobian pseudo-inverse ``J* D^-1`` (eq. (13) with kappa = 0).

    Parameters
    ----------
    rcond : float
        A configuration is singular when a pivot of the factorisation ``D = L diag L'``
        falls below ``rcond`` times D's largest diagonal entry; the solve then ends with
        status ``singular``.
    """

    rcond: float = 1e-12  # type: ignore[assignment]
    code: ClassVar[int] = INVERSE_CODES["pinv"]
    name: ClassVar[str] = "pinv"

    def __post_init__(self) -> None:
        object.__setattr__(self, "rcond", v.real("rcond", self.rcond, low=0.0, high=1.0))

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """``J^# = M^-1 J' (J M^-1 J')^-1``, shape (s, r); refuses a singular ``J``."""
        return _inv.pseudo_inverse(np.asarray(J), None if Minv is None else np.asarray(Minv),
                                   self.rcond)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "rcond": self.rcond}


@dataclass(frozen=True)
class Transpose(Inverse):
    """Jacobian transpose, the adjoint ``J* = M^-1 J'`` of eq. (8)."""

    code: ClassVar[int] = INVERSE_CODES["transpose"]
    name: ClassVar[str] = "transpose"

    def matrix(self, J: ArrayLike, Minv: ArrayLike | None = None) -> Array:
        """``J^# = M^-1 J'``, eq. (8), shape (s, r)."""
        return _inv.transpose(np.asarray(J), None if Minv is None else np.asarray(Minv))


class StepRule:
    """How the step length h of iteration (17) is chosen (base class)."""

    name: ClassVar[str]
    adaptive: ClassVar[bool]

    @property
    def h0(self) -> float:
        """The first step length."""
        raise NotImplementedError

    def engine(self) -> tuple[float, float, float, float]:
        """``(h_max, grow, shrink, h_min)`` as the compiled loop takes them."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description."""
        return {"name": self.name}


@dataclass(frozen=True)
class FixedStep(StepRule):
    """The paper's sampled flow: ``c <- c - h J^# e`` with one h throughout, eq. (17).

    Parameters
    ----------
    h : float
        The sampling rate h > 0 of Section 4.
    """

    h: float = 0.1
    name: ClassVar[str] = "fixed"
    adaptive: ClassVar[bool] = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "h", v.real("h", self.h, low=0.0, low_open=True))

    @property
    def h0(self) -> float:
        return self.h

    def engine(self) -> tuple[float, float, float, float]:
        return self.h, 1.0, 0.5, self.h

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "h": self.h}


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
    """

    h0: float = 0.1  # type: ignore[assignment]
    h_max: float = 1.0
    grow: float = 2.0
    shrink: float = 0.5
    h_min: float = 1e-8
    name: ClassVar[str] = "adaptive"
    adaptive: ClassVar[bool] = True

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

    def engine(self) -> tuple[float, float, float, float]:
        return self.h_max, self.grow, self.shrink, self.h_min

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "h0": self.h0, "h_max": self.h_max, "grow": self.grow,
                "shrink": self.shrink, "h_min": self.h_min}


INVERSES: dict[str, type[Inverse]] = {"sri": SRI, "pinv": PseudoInverse, "transpose": Transpose}
STEPS: dict[str, type[StepRule]] = {"fixed": FixedStep, "adaptive": AdaptiveStep}

_ADAPTIVE_KEYS = ("h_max", "grow", "shrink", "h_min")


def _is_set(value: Any) -> bool:
    return value is not None


def resolve(inverse: Any = None, step: Any = None, *, kappa: Any = None, h: Any = None,
            rcond: Any = None, **adaptive: Any) -> tuple[Inverse, StepRule]:
    """The strategies of a solve from explicit objects, names and the paper's shorthand.

    ``inverse`` is an :class:`Inverse`, a name (``"sri"``, ``"pinv"``, ``"transpose"``) or
    None (SRI); ``step`` a :class:`StepRule`, ``"fixed"``, ``"adaptive"`` or None (the
    default: ``AdaptiveStep()``, or ``FixedStep(h)`` when the paper's shorthand ``h`` is given
    without adaptive settings). ``kappa``, ``h``, ``rcond`` and the adaptive settings
    (``h_max``, ``grow``, ``shrink``, ``h_min``) are shorthand: ``kappa=0.5, h=0.1`` is exactly
    ``SRI(0.5), FixedStep(0.1)``, the paper's iteration (17). A shorthand that conflicts with
    an explicit strategy, or means nothing for it, is refused.
    """
    unknown = set(adaptive) - set(_ADAPTIVE_KEYS)
    if unknown:
        raise InvalidInputError(sorted(unknown)[0], adaptive[sorted(unknown)[0]],
                                f"one of the step settings {list(_ADAPTIVE_KEYS)}")
    for key, val in (("kappa", kappa), ("h", h), ("rcond", rcond), *adaptive.items()):
        if isinstance(val, bool):
            raise InvalidTypeError(key, val, "a real number, not a bool")
    # --- the inverse
    if inverse is None or isinstance(inverse, str):
        name = "sri" if inverse is None else inverse
        if name not in INVERSES:
            raise ChoiceError("inverse", inverse, sorted(INVERSES))
        if name == "sri":
            if rcond is not None:
                raise InvalidInputError("rcond", rcond, "None with the SRI inverse (rcond "
                                        "belongs to PseudoInverse)")
            inv: Inverse = SRI(0.5 if kappa is None else kappa)
        elif name == "pinv":
            if kappa is not None and not (kappa == 0):
                raise InvalidInputError("kappa", kappa, "0 or None with inverse='pinv'")
            inv = PseudoInverse(1e-12 if rcond is None else rcond)
        else:
            if kappa is not None:
                raise InvalidInputError("kappa", kappa, "None with inverse='transpose'")
            if rcond is not None:
                raise InvalidInputError("rcond", rcond, "None with inverse='transpose'")
            inv = Transpose()
    elif isinstance(inverse, Inverse):
        inv = inverse
        if kappa is not None and not (isinstance(inv, SRI) and v.real("kappa", kappa) ==
                                      inv.kappa):
            raise InvalidInputError("kappa", kappa, f"None: the inverse is already given as "
                                    f"{inv!r}")
        if rcond is not None and not (isinstance(inv, PseudoInverse)
                                      and v.real("rcond", rcond) == inv.rcond):
            raise InvalidInputError("rcond", rcond, f"None: the inverse is already given as "
                                    f"{inv!r}")
    else:
        raise InvalidTypeError("inverse", inverse, "SRI(kappa), PseudoInverse(), Transpose() "
                               f"or one of the names {sorted(INVERSES)}")
    # --- the step rule
    given = {k: val for k, val in adaptive.items() if _is_set(val)}
    if step is None or isinstance(step, str):
        # no step named: the paper's fixed step when its shorthand h is given alone, else the
        # adaptive step (the default: it needs a few iterations where a fixed h needs hundreds)
        name = step if step is not None else ("fixed" if h is not None and not given
                                              else "adaptive")
        if name not in STEPS:
            raise ChoiceError("step", step, list(STEPS))
        if name == "fixed":
            if given:
                key = sorted(given)[0]
                raise InvalidInputError(key, given[key], "None with a fixed step (it is a "
                                        "setting of AdaptiveStep)")
            rule: StepRule = FixedStep(0.1 if h is None else h)
        else:
            h_max = v.real("h_max", given.get("h_max", 1.0), low=0.0, low_open=True)
            if h is not None and v.real("h", h, low=0.0, low_open=True) > h_max:
                raise InvalidInputError("h", h, f"at most h_max = {h_max} with step='adaptive'")
            rule = AdaptiveStep(h0=0.1 if h is None else h, **given)
    elif isinstance(step, StepRule):
        rule = step
        if h is not None and v.real("h", h) != rule.h0:
            raise InvalidInputError("h", h, f"None: the step is already given as {rule!r}")
        if given:
            key = sorted(given)[0]
            raise InvalidInputError(key, given[key], f"None: the step is already given as "
                                    f"{rule!r}")
    else:
        raise InvalidTypeError("step", step, "FixedStep(h), AdaptiveStep(...) or one of the "
                               f"names {sorted(STEPS)}")
    return inv, rule
