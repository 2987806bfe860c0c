"""Exceptions raised by endoik: one root, each subclass says what went wrong."""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Any

__all__ = [
    "ChoiceError",
    "EndoikError",
    "ExpressionError",
    "ImmutableError",
    "InvalidInputError",
    "InvalidTypeError",
    "KernelCacheWarning",
    "ModelError",
    "NonFiniteError",
    "ShapeError",
    "relabel",
]


def _short(value: Any) -> str:
    """The value as the message shows it: cut to 80 characters, except a file path, which a
    message must name whole (up to the 4096 of the longest path Linux opens)."""
    text = repr(value)
    limit = 4096 if isinstance(value, str | os.PathLike) and os.sep in str(value) else 80
    return text if len(text) <= limit else text[: limit - 3] + "..."


class EndoikError(Exception):
    """Root of every exception endoik raises on purpose.

    Examples
    --------
    >>> import endoik as ek
    >>> issubclass(ek.ModelError, ek.EndoikError)
    True
    """


class InvalidInputError(EndoikError, ValueError):
    """A parameter has a value outside what is accepted.

    Carries ``parameter`` (its name), ``value`` and ``expected`` (what is accepted).

    Parameters
    ----------
    parameter : str
        The parameter's name.
    value : object
        The value given.
    expected : str
        What is accepted.

    Examples
    --------
    >>> import endoik as ek
    >>> str(ek.InvalidInputError("h", -1.0, "a number in (0, 2)"))
    'h: expected a number in (0, 2), got -1.0'
    """

    def __init__(self, parameter: str, value: Any, expected: str) -> None:
        self.parameter = parameter
        self.value = value
        self.expected = expected
        super().__init__(f"{parameter}: expected {expected}, got {_short(value)}")


class InvalidTypeError(InvalidInputError, TypeError):
    """A parameter has the wrong type (a string where a number belongs, a list for a Model).

    Both a :class:`ValueError` (through :class:`InvalidInputError`) and a :class:`TypeError`.

    Examples
    --------
    >>> import endoik as ek
    >>> issubclass(ek.InvalidTypeError, TypeError)
    True
    """


class ShapeError(InvalidInputError):
    """An array has the wrong shape for the model or problem.

    Examples
    --------
    >>> import endoik as ek
    >>> issubclass(ek.ShapeError, ek.InvalidInputError)
    True
    """


class NonFiniteError(InvalidInputError):
    """An input holds NaN or infinity.

    Examples
    --------
    >>> import endoik as ek
    >>> issubclass(ek.NonFiniteError, ek.InvalidInputError)
    True
    """


class ChoiceError(InvalidInputError):
    """A named option is not one of the valid choices (listed in ``choices``).

    Parameters
    ----------
    parameter : str
        The option's name.
    value : object
        The value given.
    choices : iterable of str
        The valid choices.
    expected : str, optional
        What the message says was expected, where the bare list of ``choices`` would not
        tell the user what to give (the default: ``one of`` the choices).

    Examples
    --------
    >>> import endoik as ek
    >>> str(ek.ChoiceError("metric", "L3", ["coefficients", "L2"]))
    "metric: expected one of 'coefficients', 'L2', got 'L3'"
    """

    def __init__(self, parameter: str, value: Any, choices: Iterable[str],
                 expected: str | None = None) -> None:
        self.choices = tuple(choices)
        super().__init__(parameter, value, expected if expected is not None else
                         "one of " + ", ".join(repr(c) for c in self.choices))


class ImmutableError(InvalidInputError, AttributeError):
    """An attribute of an object that is immutable after construction was assigned (a
    :class:`~endoik.Problem`: :meth:`~endoik.Problem.refined` gives another grid)."""


class ModelError(EndoikError, ValueError):
    """A model is ill-formed: undeclared symbols, wrong matrix shapes, bad parameters.

    Examples
    --------
    >>> import endoik as ek
    >>> issubclass(ek.ModelError, ValueError)
    True
    """


class ExpressionError(ModelError):
    """A model expression given as text is refused by the restricted parser.

    Carries ``text`` (the whole expression, when known) and ``part`` (the refused piece).

    Parameters
    ----------
    message : str
        What is refused.
    text : str, optional
        The whole expression.
    part : str, optional
        The refused piece.

    Examples
    --------
    >>> import endoik as ek
    >>> err = ek.ExpressionError("k: 'open' is not allowed", text="open(1)", part="open")
    >>> (err.part, isinstance(err, ek.ModelError))
    ('open', True)
    """

    def __init__(self, message: str, *, text: str | None = None, part: str | None = None) -> None:
        self.text = text
        self.part = part
        super().__init__(message)


def relabel(exc: InvalidInputError, parameter: str) -> InvalidInputError:
    """A copy of ``exc`` (same class) naming ``parameter`` instead of ``exc.parameter``.

    Parameters
    ----------
    exc : InvalidInputError
        The error.
    parameter : str
        The name the copy gives, such as ``"sweep.toml: [solver] h"``.

    Returns
    -------
    InvalidInputError
        The copy, with its message naming ``parameter``.

    Examples
    --------
    >>> str(relabel(InvalidInputError("margin", -1, "a number at least 0"), "table.margin"))
    'table.margin: expected a number at least 0, got -1'
    """
    new = type(exc).__new__(type(exc))
    new.__dict__.update(exc.__dict__)
    new.parameter = parameter
    text = str(exc)
    prefix = f"{exc.parameter}: "
    new.args = (parameter + ": " + (text[len(prefix):] if text.startswith(prefix) else text),)
    new.__cause__ = exc.__cause__
    return new


class KernelCacheWarning(UserWarning):
    """The kernel cache folder cannot be used; kernels are compiled in a private folder.

    Examples
    --------
    >>> import endoik as ek
    >>> issubclass(ek.KernelCacheWarning, UserWarning)
    True
    """
