"""Solver settings by key, as problem files, sweeps and the command line give them.

:func:`check_solver` checks them by the very checks of :func:`endoik.solve`, before any solve.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from endoik import _validate as v
from endoik.errors import ChoiceError
from endoik.expressions import parse_number
from endoik.solver import strategies

__all__ = ["INVERSES", "MAX_ITER", "SOLVER_KEYS", "STEPS", "check_solver", "choices"]


#: Solver settings shared by problem files and sweeps, checked by :func:`check_solver`.
SOLVER_KEYS = ("kappa", "h", "tol", "max_iter", "inverse", "step", "h_max", "grow", "shrink",
               "h_min", "rcond", "div_bound", "time_limit", "verify", "max_refinements",
               "restarts")


#: The inverses and step rules a problem file and the command line may name: the registries of
#: :mod:`endoik.solver.strategies`, in the order they were registered.
INVERSES = tuple(strategies.INVERSES)
STEPS = tuple(strategies.STEPS)


def choices(names: tuple[str, ...]) -> str:
    """The names as a message lists them: ``'a', 'b' or 'c'``.

    Parameters
    ----------
    names : tuple of str
        The choices, in order.

    Returns
    -------
    str
        The quoted names joined by commas and a last "or".

    Examples
    --------
    >>> choices(("sri", "pinv", "transpose"))
    "'sri', 'pinv' or 'transpose'"
    """
    quoted = [repr(n) for n in names]
    return quoted[0] if len(quoted) == 1 else ", ".join(quoted[:-1]) + " or " + quoted[-1]


#: Largest accepted ``max_iter`` (as :func:`endoik.solve`).
MAX_ITER = 10_000_000


def check_solver(options: Mapping[str, Any]) -> dict[str, Any]:
    """Solver settings (keys of :data:`SOLVER_KEYS`) checked by the very checks of
    :func:`endoik.solve` (the strategies and the solver's own), before any solve; returns
    them with constant texts such as ``"1/2"`` read as numbers. Errors name the key.

    Parameters
    ----------
    options : Mapping
        Solver settings by key.

    Returns
    -------
    dict
        The settings checked, None values left out, with ``inverse`` (and ``step`` where the
        step rule is given) resolved to their names.

    Raises
    ------
    ChoiceError
        A key that is not a key of :data:`SOLVER_KEYS`, or an unknown inverse or step rule.
    InvalidInputError
        A value out of range.
    """
    from endoik.solver.options import options_of

    extra = sorted(set(options) - set(SOLVER_KEYS))
    if extra:
        raise ChoiceError("solver key", extra[0], SOLVER_KEYS)
    out = {k: (val if k in ("inverse", "step", "verify", "max_iter", "max_refinements",
                            "restarts")
               else _number(k, val)) for k, val in options.items() if val is not None}
    if "restarts" in out:  # more starts where the first does not converge (endoik.solve)
        out["restarts"] = v.integer("restarts", out["restarts"], low=0, high=10_000)
    given = {k: out.get(k) for k in ("kappa", "h", "rcond", "h_max", "grow", "shrink",
                                     "h_min")}
    settings = options_of("endoik.solve", None, {
        "inverse": out.get("inverse"), "step": out.get("step"), "tol": out.get("tol", 1e-6),
        "max_iter": out.get("max_iter", 10_000), "div_bound": out.get("div_bound"),
        "time_limit": out.get("time_limit"), "verify": out.get("verify", True),
        "max_refinements": out.get("max_refinements", 4), **given}).settings
    out["inverse"] = settings.inverse.name
    # the step rule as resolved from what is given; with nothing of it given it stays unset,
    # for the solve's default (a sweep that varies h per row then gets the fixed step)
    if any(k in out for k in ("step", "h", "h_max", "grow", "shrink", "h_min")):
        out["step"] = settings.step.name
    return out


def _number(key: str, value: Any) -> Any:
    """A constant text (``"1/2"``) as a number; anything else as it is, for the checks."""
    return parse_number(key, value) if isinstance(value, str) else value
