"""The parameter types of the command line: numbers read by one parser, each option once.

Every number of an option is read by :func:`endoik.expressions.parse_number` (ASCII digits,
no underscores or hexadecimal, finite, ``pi`` expressions such as ``2*pi``), the same syntax
as in files and expressions; :func:`strict_numbers` gives every ``float`` and ``int`` option
of a group these types, and :func:`once` refuses an option that takes one value given twice.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import click

__all__ = ["HORIZON", "NUMBERS", "Horizon", "Integer", "Numbers", "Real", "once",
           "param_pairs", "strict_numbers"]


def _why(exc: Exception) -> str:
    """`` (the reason)`` of a refused number text, when there is one."""
    cause = exc.__cause__
    if cause is None and getattr(exc, "expected", None):
        return f" (expected {exc.expected})"  # type: ignore[attr-defined]
    return f" ({cause})" if cause is not None and str(cause) else ""


class Numbers(click.ParamType):
    """Numbers separated by spaces or commas; ``pi`` expressions such as ``2*pi`` allowed.

    The value of an option such as ``--target``: a list of floats.
    """

    name = "NUMBERS"

    def convert(self, value: Any, param: Any, ctx: Any) -> list[float]:
        """The numbers of ``value`` (a list is taken as it is).

        Parameters
        ----------
        value : str or list of float
            The option's text, or numbers already read.
        param, ctx : click.Parameter, click.Context
            The option and its context (for click's message).

        Returns
        -------
        list of float
            The numbers.
        """
        if isinstance(value, list):
            return value
        from endoik.io.config import parse_number

        parts = [p for p in re.split(r"[,\s]+", str(value).strip()) if p]
        if not parts:
            self.fail("expected one or more numbers", param, ctx)
        try:
            return [parse_number("value", p) for p in parts]
        except ValueError as exc:
            self.fail(f"expected numbers separated by spaces or commas, got {value!r}"
                      f"{_why(exc)}", param, ctx)


class Horizon(click.ParamType):
    """A positive number or a constant expression such as ``2*pi``: the horizon ``T``."""

    name = "T"

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        """The horizon of ``value``.

        Parameters
        ----------
        value : str or float
            The option's text.
        param, ctx : click.Parameter, click.Context
            The option and its context (for click's message).

        Returns
        -------
        float
            The horizon.
        """
        from endoik.io.config import parse_number

        try:
            return parse_number("T", value)
        except ValueError as exc:
            self.fail(f"expected a number or an expression such as 2*pi, got {value!r}"
                      f"{_why(exc)}", param, ctx)


NUMBERS = Numbers()
HORIZON = Horizon()


class Real(click.ParamType):
    """A number of an option, read by :func:`endoik.expressions.parse_number`, in an interval.

    The same syntax as in files and expressions, in place of Python's ``float``, which takes
    ``٠.١`` and ``1_0``.

    Parameters
    ----------
    low, high : float or None
        The closed interval the number must lie in (None: unbounded on that side).
    """

    name = "float"

    def __init__(self, low: float | None = None, high: float | None = None) -> None:
        self.low, self.high = low, high

    def convert(self, value: Any, param: Any, ctx: Any) -> float:
        """The number of ``value``, checked against the interval.

        Parameters
        ----------
        value : str or float
            The option's text.
        param, ctx : click.Parameter, click.Context
            The option and its context (for click's message).

        Returns
        -------
        float
            The number.
        """
        from endoik.io.config import parse_number

        try:
            out = parse_number("value", value)
        except ValueError as exc:
            self.fail(f"expected a number such as 0.5, 1e-3 or 2*pi, got {value!r}"
                      f"{_why(exc)}", param, ctx)
        if (self.low is not None and out < self.low) or (self.high is not None
                                                         and out > self.high):
            self.fail(f"expected a number in [{self.low}, {self.high}], got {value!r}",
                      param, ctx)
        return out


class Integer(click.ParamType):
    """An integer of an option: ASCII digits with an optional sign, at most 30 digits.

    Python's ``int`` takes ``２００`` and ``1_000``; this type does not.

    Parameters
    ----------
    low, high : int or None
        The closed interval the integer must lie in (None: unbounded on that side).
    """

    name = "integer"
    _TEXT = re.compile(r"[+-]?[0-9]{1,30}")

    def __init__(self, low: int | None = None, high: int | None = None) -> None:
        self.low, self.high = low, high

    def convert(self, value: Any, param: Any, ctx: Any) -> int:
        """The integer of ``value``, checked against the interval.

        Parameters
        ----------
        value : str or int
            The option's text.
        param, ctx : click.Parameter, click.Context
            The option and its context (for click's message).

        Returns
        -------
        int
            The integer.
        """
        if isinstance(value, int) and not isinstance(value, bool):
            out = value
        elif isinstance(value, str) and self._TEXT.fullmatch(value.strip()):
            out = int(value.strip())
        else:
            self.fail(f"expected an integer written in ASCII digits (at most 30), got "
                      f"{value!r}", param, ctx)
        if (self.low is not None and out < self.low) or (self.high is not None
                                                         and out > self.high):
            top = "inf" if self.high is None else self.high
            self.fail(f"expected an integer in [{self.low}, {top}], got {value!r}", param, ctx)
        return out


def strict_numbers(group: click.Group) -> None:
    """Give every ``float`` or ``int`` option of every command the strict types above.

    Ranges are kept. One place, so options added later are covered too.

    Parameters
    ----------
    group : click.Group
        The group whose commands (and subgroups) are changed in place.
    """
    for command in group.commands.values():
        if isinstance(command, click.Group):
            strict_numbers(command)
        for param in command.params:
            kind = param.type
            if isinstance(kind, click.FloatRange):
                param.type = Real(kind.min, kind.max)
            elif isinstance(kind, click.IntRange):
                param.type = Integer(kind.min, kind.max)
            elif isinstance(kind, click.types.FloatParamType):
                param.type = Real()
            elif isinstance(kind, click.types.IntParamType):
                param.type = Integer()


def once(group: click.Group) -> None:
    """Refuse an option that takes one value given twice (``--json a --json b``).

    Click resolves the repetition silently to the last value: each command's arguments are
    read once more, before click reads them, to find it. One place, for options added later
    too.

    Parameters
    ----------
    group : click.Group
        The group whose commands (and subgroups) are changed in place.
    """
    for command in group.commands.values():
        if isinstance(command, click.Group):
            once(command)
            continue
        parse = command.parse_args

        def parse_args(ctx: click.Context, args: list[str], command: click.Command = command,
                       parse: Callable[..., Any] = parse) -> list[str]:
            try:
                _, _, order = command.make_parser(ctx).parse_args(args=list(args))
            except click.ClickException:
                return parse(ctx, args)  # click's own message, from its own parse
            seen: set[str] = set()
            for param in order:
                single = isinstance(param, click.Option) and not param.multiple and \
                    not param.is_flag and not param.count
                if single and param.name in seen:
                    raise click.UsageError(f"{param.opts[-1]}: expected once, given twice "
                                           "(only one value is used)", ctx)
                seen.add(str(param.name))
            return parse(ctx, args)

        command.parse_args = parse_args  # type: ignore[method-assign]


def param_pairs(_ctx: Any, _param: Any, values: tuple[str, ...]) -> dict[str, str] | None:
    """The ``--param NAME=VALUE`` options as a table (an option callback).

    Parameters
    ----------
    _ctx, _param : click.Context, click.Parameter
        Unused (click's callback signature).
    values : tuple of str
        The ``NAME=VALUE`` texts.

    Returns
    -------
    dict or None
        ``{NAME: VALUE}``, or None when none was given.

    Raises
    ------
    click.BadParameter
        A text without ``=``, a name or value, or a name given twice.
    """
    out: dict[str, str] = {}
    for item in values:
        key, sep, val = item.partition("=")
        if not sep or not key.strip() or not val.strip():
            raise click.BadParameter(f"expected NAME=VALUE, got {item!r}")
        if key.strip() in out:
            raise click.BadParameter(f"expected each parameter once, got {key.strip()!r} "
                                     "twice")
        out[key.strip()] = val.strip()
    return out or None
