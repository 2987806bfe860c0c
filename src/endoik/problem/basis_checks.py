"""The checks of a user's basis functions: continuous on ``[0, T]``, printable as compiled
code, and without jumps, so that a control ``u(t) = P(t) lambda`` is one the verification can
integrate (see :class:`endoik.problem.basis.Basis`)."""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import ModelError

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["CONTINUOUS", "check_continuous", "check_no_jump", "check_printable", "may_jump",
           "time_symbol"]


@lru_cache(maxsize=1)
def time_symbol() -> sp.Symbol:
    """The time symbol ``t`` (real) that every basis function is written in.

    Returns
    -------
    sympy.Symbol
        ``t``, real.
    """
    return sp.Symbol("t", real=True)


def check_continuous(i: int, f: sp.Expr, T: float) -> None:
    """Refuse a basis function with a pole or jump in ``[0, T]`` (found symbolically).

    Parameters
    ----------
    i : int
        The function's place, for the message.
    f : sympy.Expr
        The function of :func:`time_symbol`.
    T : float
        The horizon.

    Raises
    ------
    ModelError
        ``f`` is not defined or not finite somewhere on ``[0, T]``.
    """
    if f.is_polynomial(time_symbol()):
        return
    try:
        from sympy.calculus.util import continuous_domain

        domain = continuous_domain(f, time_symbol(), sp.Interval(0, sp.Float(T)))
    except (NotImplementedError, ValueError, TypeError):
        return  # SymPy cannot decide: the 65-point probe above stands
    if domain != sp.Interval(0, sp.Float(T)) and not sp.Interval(0, sp.Float(T)).is_subset(
            domain):
        gaps = sp.Interval(0, sp.Float(T)) - domain
        raise ModelError(f"functions[{i}]: {f} is not continuous on [0, {T:g}] "
                         f"(not defined or not finite at {gaps})")


#: SymPy's functions that are continuous wherever they are finite (a pole is found by
#: :func:`check_continuous`, a value that is not finite by the probe): a basis function made of
#: these alone, and of sums, products and powers, cannot jump.
CONTINUOUS = ("sin", "cos", "tan", "cot", "sec", "csc", "exp", "log", "sinh", "cosh", "tanh",
               "coth", "asin", "acos", "atan", "acot", "asinh", "acosh", "atanh", "Abs", "Min",
               "Max", "erf", "erfc", "gamma", "LambertW")


def may_jump(f: sp.Expr) -> bool:
    """Whether ``f`` holds a function that can jump where it is finite: any but those of
    :data:`CONTINUOUS` (Heaviside, sign, floor, ceiling, frac, Mod, a Piecewise, ``arg``,
    ``atan2``, ``re`` and ``im`` of a complex value, ...).

    Parameters
    ----------
    f : sympy.Expr
        The function.

    Returns
    -------
    bool
    """
    names = {type(a).__name__ for a in f.atoms(sp.Function)}
    return bool(names - set(CONTINUOUS)) or f.has(sp.Piecewise)


def check_printable(i: int, f: sp.Expr) -> None:
    """Refuse a basis function that cannot be written as the compiled code the verification
    integrates the controls with (SymPy's Python printer, strict), or that is a distribution.

    Parameters
    ----------
    i : int
        The function's place, for the message.
    f : sympy.Expr
        The function of :func:`time_symbol`.

    Raises
    ------
    ModelError
        ``f`` holds a DiracDelta or cannot be printed.
    """
    from sympy.printing.pycode import pycode

    if f.has(sp.DiracDelta):
        raise ModelError(f"functions[{i}]: {f} is a distribution (DiracDelta), not a function; "
                         "a basis function must be continuous")
    try:
        pycode(f, strict=True, fully_qualified_modules=True)
    except Exception as exc:  # SymPy's printers raise several kinds for what they cannot print
        raise ModelError(f"functions[{i}]: {f} cannot be compiled ({type(exc).__name__}: "
                         f"{exc}); write it with elementary functions") from exc


def check_no_jump(i: int, f: sp.Expr, T: float, fn: Callable[[Any], Any]) -> None:
    """Refuse a basis function that jumps in ``[0, T]`` (Heaviside, sign, floor, ceiling, a
    step of a Piecewise, ``arg`` of a value crossing the negative reals, ...): where ``f``
    holds a function that may jump (:func:`may_jump`) it is sampled on 4097 points, and each
    of the intervals with the largest changes is bisected to the spacing of floating-point
    numbers; a change that does not shrink with the interval is a jump.

    Parameters
    ----------
    i : int
        The function's place, for the message.
    f : sympy.Expr
        The function of :func:`time_symbol`.
    T : float
        The horizon.
    fn : callable
        ``f`` made numeric (NumPy).

    Raises
    ------
    ModelError
        ``f`` jumps in ``[0, T]``.
    """
    if not may_jump(f):
        return

    def at(x: Any) -> NDArray[np.float64]:
        with np.errstate(all="ignore"):
            return np.broadcast_to(np.asarray(fn(x), dtype=np.float64), np.shape(x))

    ts = np.linspace(0.0, T, 4097)
    vals = at(ts)
    scale = max(float(np.max(np.abs(vals))), 1e-300)
    diffs = np.abs(np.diff(vals))
    for k in np.argsort(diffs)[::-1][:16]:
        if diffs[k] <= 1e-9 * scale:
            break
        lo, hi = float(ts[k]), float(ts[k + 1])
        flo, fhi = float(at(np.array([lo]))[0]), float(at(np.array([hi]))[0])
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if not lo < mid < hi:
                break
            fm = float(at(np.array([mid]))[0])
            if abs(fm - flo) >= abs(fhi - fm):
                hi, fhi = mid, fm
            else:
                lo, flo = mid, fm
        if abs(fhi - flo) > 1e-6 * scale:
            raise ModelError(f"functions[{i}]: {f} jumps at t = {lo:.6g} in [0, {T:g}] (by "
                             f"{fhi - flo:.3g}); a basis function must be continuous: use "
                             "Basis.piecewise_constant for steps, or split the horizon there")
