"""Interval enclosures of SymPy expressions: bounds on a model's ``G(q)`` and on its points'
Jacobians over a box of postures, from which :class:`~endoik.constraints.speed.Speed` bounds
how fast a constrained quantity can move between two samples.

:class:`Enclosure` evaluates expressions in interval arithmetic, many boxes at once: sums,
products, integer and real powers, ``sin``, ``cos``, ``tan``, ``exp``, ``atan``, ``Abs``. Each
operation returns an interval that contains every value the operation takes on its arguments'
intervals, so the result contains every value of the expression on the box (it may be wider:
interval arithmetic does not see that two occurrences of a symbol are one value). The results
are widened outwards by :data:`ROUNDING` relative (each bound by its own magnitude) to cover
the floating-point rounding of the operations. An expression with another function raises
:class:`UnsupportedError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["ROUNDING", "Enclosure", "UnsupportedError"]

Array = NDArray[np.float64]
Interval = tuple[Any, Any]
Node = Callable[[dict[Any, Interval]], Interval]

#: How much the enclosures are widened, relative to their magnitude, against rounding.
ROUNDING = 1e-12


class UnsupportedError(ValueError):
    """An expression with a function that :class:`Enclosure` has no interval form of."""


def _mul(a: Interval, b: Interval) -> Interval:
    with np.errstate(invalid="ignore"):
        ps = [a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]]
    # 0 * inf: one factor is exactly 0 there, so the product is 0
    ps = [np.where(np.isnan(p), 0.0, p) for p in ps]
    return np.minimum(np.minimum(ps[0], ps[1]), np.minimum(ps[2], ps[3])), \
        np.maximum(np.maximum(ps[0], ps[1]), np.maximum(ps[2], ps[3]))


def _recip(a: Interval) -> Interval:
    lo, hi = np.asarray(a[0], dtype=float), np.asarray(a[1], dtype=float)
    safe = (lo > 0) | (hi < 0)
    with np.errstate(divide="ignore"):
        return np.where(safe, 1.0 / np.where(safe, hi, 1.0), -np.inf), \
            np.where(safe, 1.0 / np.where(safe, lo, 1.0), np.inf)


def _pow(a: Interval, e: float) -> Interval:
    lo, hi = np.asarray(a[0], dtype=float), np.asarray(a[1], dtype=float)
    if float(e).is_integer():
        k = int(e)
        if k < 0:
            return _recip(_pow(a, -k))
        if k == 0:
            return np.ones_like(lo), np.ones_like(hi)
        pl, ph = lo ** k, hi ** k
        if k % 2:
            return pl, ph
        straddle = (lo < 0) & (hi > 0)
        return np.where(straddle, 0.0, np.minimum(pl, ph)), np.maximum(pl, ph)
    # a real power is defined for a base >= 0 only, where it is monotone
    lo, hi = np.maximum(lo, 0.0), np.maximum(hi, 0.0)
    if e > 0:
        return lo ** e, hi ** e
    with np.errstate(divide="ignore"):
        return hi ** e, np.where(lo > 0, lo ** e, np.inf)


def _cos(a: Interval) -> Interval:
    lo, hi = np.asarray(a[0], dtype=float), np.asarray(a[1], dtype=float)
    finite = np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 2 * math.pi)
    lo_f, hi_f = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
    cl, ch = np.cos(lo_f), np.cos(hi_f)
    k0 = np.ceil(lo_f / math.pi)
    k1 = np.floor(hi_f / math.pi)
    has = k0 <= k1
    even = np.mod(k0, 2) == 0
    two = k0 + 1 <= k1
    top = np.where(has & (even | two), 1.0, np.maximum(cl, ch))
    bottom = np.where(has & (~even | two), -1.0, np.minimum(cl, ch))
    return np.where(finite, bottom, -1.0), np.where(finite, top, 1.0)


def _tan(a: Interval) -> Interval:
    lo, hi = np.asarray(a[0], dtype=float), np.asarray(a[1], dtype=float)
    finite = np.isfinite(lo) & np.isfinite(hi)
    lo_f, hi_f = np.where(finite, lo, 0.0), np.where(finite, hi, 0.0)
    # a pole (pi/2 + k pi) inside the interval: no bound
    pole = np.floor((lo_f - math.pi / 2) / math.pi) != np.floor((hi_f - math.pi / 2) / math.pi)
    ok = finite & ~pole
    return np.where(ok, np.tan(lo_f), -np.inf), np.where(ok, np.tan(hi_f), np.inf)


def _monotone(f: Callable[[Any], Any]) -> Callable[[Interval], Interval]:
    def g(a: Interval) -> Interval:
        with np.errstate(over="ignore"):
            return f(a[0]), f(a[1])
    return g


def _abs(a: Interval) -> Interval:
    lo, hi = np.asarray(a[0], dtype=float), np.asarray(a[1], dtype=float)
    straddle = (lo < 0) & (hi > 0)
    return np.where(straddle, 0.0, np.minimum(np.abs(lo), np.abs(hi))), \
        np.maximum(np.abs(lo), np.abs(hi))


class Enclosure:
    """Interval enclosures of expressions of ``symbols``, evaluated on many boxes at once.

    Parameters
    ----------
    symbols : sequence of sympy.Symbol
        The variables; each gets an interval per box.
    exprs : sequence of sympy.Expr
        The expressions (numbers substituted for every other symbol).

    Raises
    ------
    UnsupportedError
        An expression with a function or a symbol that has no interval form here.

    Examples
    --------
    >>> import numpy as np, sympy as sp
    >>> th = sp.Symbol("theta")
    >>> lo, hi = Enclosure([th], [sp.cos(th)])(np.array([[-0.5]]), np.array([[0.5]]))
    >>> float(lo[0, 0]) > 0.877, float(hi[0, 0]) >= 1.0
    (True, True)
    """

    def __init__(self, symbols: Sequence[Any], exprs: Sequence[Any]) -> None:
        self.symbols = tuple(symbols)
        self.size = len(exprs)
        subs, reduced = sp.cse([sp.sympify(e) for e in exprs]) if exprs else ([], [])
        self._subs: list[tuple[Any, Node]] = []
        known = set(self.symbols)
        for sym, e in subs:
            self._subs.append((sym, self._compile(e, known)))
            known.add(sym)
        # outputs without a variable are the same on every box: enclosed (and widened) once
        self._varying = [i for i, e in enumerate(reduced) if e.free_symbols]
        nodes = [self._compile(e, known) for e in reduced]
        self._outs = [nodes[i] for i in self._varying]
        const = [i for i in range(self.size) if i not in set(self._varying)]
        ends = [nodes[i]({}) for i in const]
        self._const = (np.array(const, dtype=np.int64), *_widened(
            np.array([float(a) for a, _ in ends], dtype=np.float64),
            np.array([float(b) for _, b in ends], dtype=np.float64)))

    def _compile(self, e: Any, known: set[Any]) -> Node:
        if e.is_Number or e in (sp.pi, sp.E):
            c = float(e)
            return lambda env: (c, c)
        if e.is_Symbol:
            if e not in known:
                raise UnsupportedError(f"a free symbol {e} that is not a variable")
            return lambda env: env[e]
        args = [self._compile(a, known) for a in e.args]
        if e.is_Add:
            def add(env: dict[Any, Interval]) -> Interval:
                lo, hi = args[0](env)
                for f in args[1:]:
                    a, b = f(env)
                    lo, hi = lo + a, hi + b
                return lo, hi
            return add
        if e.is_Mul:
            def mul(env: dict[Any, Interval]) -> Interval:
                out = args[0](env)
                for f in args[1:]:
                    out = _mul(out, f(env))
                return out
            return mul
        if e.is_Pow:
            if not e.exp.is_Number:
                raise UnsupportedError(f"a power with a variable exponent: {e}")
            ex = float(e.exp)
            base = args[0]
            return lambda env: _pow(base(env), ex)
        unary = {sp.cos: _cos, sp.sin: lambda a: _cos((a[0] - math.pi / 2, a[1] - math.pi / 2)),
                 sp.tan: _tan, sp.exp: _monotone(np.exp), sp.atan: _monotone(np.arctan),
                 sp.Abs: _abs}
        fn = unary.get(type(e))
        if fn is None:
            raise UnsupportedError(f"no interval form of {type(e).__name__}")
        arg = args[0]
        return lambda env: fn(arg(env))

    def __call__(self, lo: Array, hi: Array) -> tuple[Array, Array]:
        """The enclosures on the boxes ``[lo_k, hi_k]`` (K, len(symbols)): lower and upper
        bounds (K, len(exprs))."""
        K = lo.shape[0]
        env: dict[Any, Interval] = {s: (lo[:, i], hi[:, i]) for i, s in enumerate(self.symbols)}
        for sym, f in self._subs:
            env[sym] = f(env)
        out_lo = np.empty((K, self.size))
        out_hi = np.empty((K, self.size))
        cols, c_lo, c_hi = self._const
        out_lo[:, cols] = c_lo[None, :]
        out_hi[:, cols] = c_hi[None, :]
        if self._varying:
            v_lo = np.empty((K, len(self._varying)))
            v_hi = np.empty_like(v_lo)
            for i, f in enumerate(self._outs):
                a, b = f(env)
                v_lo[:, i] = np.broadcast_to(np.asarray(a, dtype=np.float64), (K,))
                v_hi[:, i] = np.broadcast_to(np.asarray(b, dtype=np.float64), (K,))
            out_lo[:, self._varying], out_hi[:, self._varying] = _widened(v_lo, v_hi)
        return out_lo, out_hi

    def constants(self) -> tuple[NDArray[np.bool_], Array, Array]:
        """Which outputs have no variable (K,), and their enclosures (the same on every box,
        as :meth:`__call__` gives them; NaN for the others).

        Returns
        -------
        tuple of ndarray
            The mask and the lower and upper bounds, shape (len(exprs),) each.
        """
        cols, c_lo, c_hi = self._const
        mask = np.zeros(self.size, dtype=bool)
        mask[cols] = True
        lo, hi = np.full(self.size, np.nan), np.full(self.size, np.nan)
        lo[cols], hi[cols] = c_lo, c_hi
        return mask, lo, hi

    def magnitude(self, lo: Array, hi: Array) -> Array:
        """``max |expr|`` over each box (K, len(exprs)), a bound."""
        a, b = self(lo, hi)
        return np.maximum(np.abs(a), np.abs(b))


def _widened(lo: Array, hi: Array) -> tuple[Array, Array]:
    """``[lo, hi]`` widened outwards by :data:`ROUNDING` relative (NaN: unbounded)."""
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(lo), -np.inf, lo - ROUNDING * (1.0 + np.abs(lo))), \
            np.where(np.isnan(hi), np.inf, hi + ROUNDING * (1.0 + np.abs(hi)))
