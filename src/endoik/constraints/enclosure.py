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

__all__ = ["ROUNDING", "UNARY", "Enclosure", "UnsupportedError"]

Array = NDArray[np.float64]
Interval = tuple[Any, Any]
Node = Callable[[list[Interval]], Interval]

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
        index = {s: i for i, s in enumerate(symbols)}
        subs, reduced = sp.cse([sp.sympify(e) for e in exprs]) if exprs else ([], [])
        steps = []
        for sym, e in subs:
            steps.append(_planned(e, index))
            index[sym] = len(index)
        self._build({"variables": len(symbols), "subs": steps,
                     "outs": [_planned(e, index) for e in reduced]})

    @classmethod
    def from_plan(cls, plan: Any) -> Enclosure:
        """The enclosure of a :attr:`plan` (read back from JSON), built without SymPy.

        Parameters
        ----------
        plan : mapping
            What :attr:`plan` gave.

        Returns
        -------
        Enclosure

        Raises
        ------
        UnsupportedError
            A plan that is not well formed.

        Examples
        --------
        >>> import numpy as np, sympy as sp
        >>> th = sp.Symbol("theta")
        >>> e = Enclosure.from_plan(Enclosure([th], [sp.cos(th)]).plan)
        >>> float(e(np.array([[-0.5]]), np.array([[0.5]]))[1][0, 0]) >= 1.0
        True
        """
        out = cls.__new__(cls)
        try:
            out._build(plan)
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise UnsupportedError(f"not an enclosure's plan: {exc}") from exc
        return out

    @property
    def plan(self) -> dict[str, Any]:
        """The enclosure as nested lists of numbers and operation names (JSON), from which
        :meth:`from_plan` builds the same enclosure, bit for bit: ``["c", value]``, ``["v",
        i]`` (the i-th variable, then the common subexpressions in order), ``["+", ...]``,
        ``["*", ...]``, ``["^", base, exponent]`` and ``[name, argument]`` for the functions
        of :data:`UNARY`."""
        return self._plan

    def _build(self, plan: Any) -> None:
        variables, subs, outs = int(plan["variables"]), list(plan["subs"]), list(plan["outs"])
        self._plan = {"variables": variables, "subs": subs, "outs": outs}
        self.variables = variables
        self.size = len(outs)
        self._subs = [_node(step, variables + i) for i, step in enumerate(subs)]
        # outputs without a variable are the same on every box: enclosed (and widened) once
        self._varying = [i for i, step in enumerate(outs) if _varies(step)]
        nodes = [_node(step, variables + len(subs)) for step in outs]
        self._outs = [nodes[i] for i in self._varying]
        const = [i for i in range(self.size) if i not in set(self._varying)]
        ends = [nodes[i]([]) for i in const]
        self._const = (np.array(const, dtype=np.int64), *_widened(
            np.array([float(a) for a, _ in ends], dtype=np.float64),
            np.array([float(b) for _, b in ends], dtype=np.float64)))

    def __call__(self, lo: Array, hi: Array) -> tuple[Array, Array]:
        """The enclosures on the boxes ``[lo_k, hi_k]`` (K, len(symbols)): lower and upper
        bounds (K, len(exprs))."""
        K = lo.shape[0]
        env: list[Interval] = [(lo[:, i], hi[:, i]) for i in range(self.variables)]
        for f in self._subs:
            env.append(f(env))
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


#: The functions of one argument with an interval form, by their names in a plan.
UNARY: dict[str, Callable[[Interval], Interval]] = {
    "cos": _cos, "sin": lambda a: _cos((a[0] - math.pi / 2, a[1] - math.pi / 2)),
    "tan": _tan, "exp": _monotone(np.exp), "atan": _monotone(np.arctan), "abs": _abs}


def _planned(e: Any, index: dict[Any, int]) -> list[Any]:
    """The plan of the SymPy expression ``e`` (see :attr:`Enclosure.plan`), its symbols the
    variables (and subexpressions) numbered by ``index``."""
    if e.is_Number or e in (sp.pi, sp.E):
        return ["c", float(e)]
    if e.is_Symbol:
        if e not in index:
            raise UnsupportedError(f"a free symbol {e} that is not a variable")
        return ["v", index[e]]
    args = [_planned(a, index) for a in e.args]
    if e.is_Add:
        return ["+", *args]
    if e.is_Mul:
        return ["*", *args]
    if e.is_Pow:
        if not e.exp.is_Number:
            raise UnsupportedError(f"a power with a variable exponent: {e}")
        return ["^", args[0], float(e.exp)]
    names = {sp.cos: "cos", sp.sin: "sin", sp.tan: "tan", sp.exp: "exp", sp.atan: "atan",
             sp.Abs: "abs"}
    name = names.get(type(e))
    if name is None:
        raise UnsupportedError(f"no interval form of {type(e).__name__}")
    return [name, args[0]]


def _varies(step: Any) -> bool:
    """Whether a plan's step reads a variable."""
    if step[0] == "c":
        return False
    if step[0] == "v":
        return True
    return any(_varies(a) for a in (step[1:2] if step[0] == "^" else step[1:]))


def _node(step: Any, known: int) -> Node:
    """The interval function of a plan's step, which reads the first ``known`` variables and
    subexpressions."""
    op = step[0]
    if op == "c":
        c = float(step[1])
        return lambda env: (c, c)
    if op == "v":
        i = int(step[1])
        if not 0 <= i < known:
            raise ValueError(f"variable {i} of {known}")
        return lambda env: env[i]
    if op == "^":
        base, ex = _node(step[1], known), float(step[2])
        return lambda env: _pow(base(env), ex)
    args = [_node(a, known) for a in step[1:]]
    if not args:
        raise ValueError(f"{op!r} without arguments")
    if op == "+":
        def add(env: list[Interval]) -> Interval:
            lo, hi = args[0](env)
            for f in args[1:]:
                a, b = f(env)
                lo, hi = lo + a, hi + b
            return lo, hi
        return add
    if op == "*":
        def mul(env: list[Interval]) -> Interval:
            out = args[0](env)
            for f in args[1:]:
                out = _mul(out, f(env))
            return out
        return mul
    fn, arg = UNARY[op], args[0]
    if len(args) != 1:
        raise ValueError(f"{op!r} of {len(args)} arguments")
    return lambda env: fn(arg(env))


def _widened(lo: Array, hi: Array) -> tuple[Array, Array]:
    """``[lo, hi]`` widened outwards by :data:`ROUNDING` relative (NaN: unbounded)."""
    with np.errstate(invalid="ignore"):
        return np.where(np.isnan(lo), -np.inf, lo - ROUNDING * (1.0 + np.abs(lo))), \
            np.where(np.isnan(hi), np.inf, hi + ROUNDING * (1.0 + np.abs(hi)))
