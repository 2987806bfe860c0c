"""Control bases: truncated orthogonal expansions ``u(t) = P(t) lambda`` on ``[0, T]``, Sec. 5."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError, ModelError
from endoik.expressions import parse_expression
from endoik.problem.basis_checks import check_continuous, check_no_jump, check_printable
from endoik.problem.basis_checks import time_symbol as _time

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["KINDS", "MAX_DEGREE", "MAX_SIZE", "REST_KINDS", "Basis", "kinks"]

#: The basis kinds, one name each everywhere (the command line, problem files, JSON).
KINDS = ("fourier", "legendre", "piecewise", "functions", "rest", "rest-smooth")
#: The rest-to-rest kinds: every control vanishes at 0 and T (``"rest-smooth"``: its first
#: derivative too).
REST_KINDS = ("rest", "rest-smooth")

#: Most functions in one basis (Fourier order up to 1000, piecewise constant up to 2001 pieces).
MAX_SIZE = 2001
#: Highest Legendre degree (symbolic polynomials of higher degree take long to build).
MAX_DEGREE = 60


def _call(R: Callable[[float], Any], t: float) -> Any:
    """``R(t)`` of a user's metric callable; its failure is reported as a bad ``R``."""
    try:
        return R(t)
    except Exception as exc:
        raise InvalidInputError("R", R, f"a callable R(t) returning an (m, m) matrix; R({t:g}) "
                                f"raised {type(exc).__name__}: {exc}") from exc


def _switches(f: sp.Expr) -> list[sp.Expr]:
    """The expressions whose zeros are where ``f`` may lose smoothness: the arguments of
    ``Abs`` and ``sign``, the differences of the arguments of ``Min`` and ``Max``, the sides'
    differences of a Piecewise's conditions and the bases of fractional powers."""
    out: list[sp.Expr] = []
    for a in sp.preorder_traversal(f):
        if isinstance(a, (sp.Abs, sp.sign)):
            out.append(a.args[0])
        elif isinstance(a, (sp.Min, sp.Max)):
            out += [x - y for k, x in enumerate(a.args) for y in a.args[k + 1:]]
        elif isinstance(a, sp.Piecewise):
            out += [c.lhs - c.rhs for _e, c in a.args
                    if isinstance(c, sp.core.relational.Relational)]
        elif isinstance(a, sp.Pow) and not a.exp.is_integer:
            out.append(a.base)
    return [g for g in out if g.has(_time())]


def kinks(functions: Sequence[sp.Expr], T: float) -> NDArray[np.float64]:
    """The times in ``(0, T)`` where a basis function may not be smooth (the zeros of
    :func:`_switches`, found by sign changes on 4097 points and Brent's method): an
    integrator that ends a step at each of them never straddles a kink.

    Parameters
    ----------
    functions : sequence of sympy.Expr
        The basis functions of ``t``.
    T : float
        The horizon.

    Returns
    -------
    ndarray
        The sorted times.
    """
    from scipy.optimize import brentq

    ts = np.linspace(0.0, T, 4097)
    found: list[float] = []
    for g in {g for f in functions for g in _switches(f)}:
        fn = sp.lambdify(_time(), g, modules=np)
        with np.errstate(all="ignore"):
            vals = np.broadcast_to(np.asarray(fn(ts), dtype=np.float64), ts.shape)
        found += [float(x) for x in ts[1:-1][vals[1:-1] == 0.0]]
        for k in np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0):
            found.append(float(brentq(lambda x, fn=fn: float(fn(x)), ts[k], ts[k + 1],
                                      xtol=1e-300, rtol=4 * np.finfo(float).eps)))
    out = np.unique([x for x in found if 0.0 < x < T])
    return out.astype(np.float64)


class Lambdified:
    """The basis functions of ``t`` evaluated by NumPy (:func:`sympy.lambdify`): called on
    times (N,), an array (N, b). Pickled as its expressions (a lambdified function itself
    cannot be) and made numeric again when unpickled.

    Parameters
    ----------
    functions : tuple of sympy.Expr
        The basis functions of ``t``.
    """

    def __init__(self, functions: tuple[sp.Expr, ...]) -> None:
        self.functions = functions
        # NumPy's own namespace, not modules="numpy": the same printer and functions, without
        # SymPy's ``from numpy import *``, which imports numpy.ma, f2py and testing (0.1 s)
        self.lam = sp.lambdify(_time(), list(functions), modules=np)

    def __call__(self, ts: NDArray[np.float64]) -> NDArray[np.float64]:
        vals = self.lam(ts)
        return np.stack([np.broadcast_to(np.asarray(c, dtype=np.float64), ts.shape)
                         for c in vals], axis=-1)

    @property
    def source(self) -> str:
        """The text of the NumPy function SymPy printed (see :class:`Printed`)."""
        return inspect.getsource(self.lam)

    def __reduce__(self) -> tuple[Any, ...]:
        return (Lambdified, (self.functions,))


#: The horizons a basis takes: within them ``2 pi K / T``, ``t / T`` and the tables stay
#: finite and normal.
MIN_T, MAX_T = 1e-100, 1e100


def symbolic_coefficient(c: float) -> bool:
    """Whether SymPy evaluates ``sin`` or ``cos`` of ``c pi t`` for the Float ``c``: where
    ``c`` is whole or an exact binary fraction (SymPy makes it a Rational).

    Parameters
    ----------
    c : float
        The coefficient.

    Returns
    -------
    bool
    """
    x = abs(c)
    f = x % 1.0
    return f == 0.0 or any((x * 2.0 ** k).is_integer()  # SymPy's power of two and neighbours
                           for k in range(max(0, -round(math.log2(f)) - 1),
                                          -round(math.log2(f)) + 2))


def _trig(fn: Any, arg: sp.Expr) -> sp.Expr:
    """``fn(arg)`` of ``c pi t`` as SymPy evaluates it, without its costly search for a
    multiple of pi where it finds none: a Float ``c`` that is whole or an exact binary
    fraction (:func:`symbolic_coefficient`) is evaluated, any other is left as it is."""
    c = arg.as_coeff_Mul()[0]
    if not c.is_Float or symbolic_coefficient(float(c)):
        return fn(arg)
    return fn(arg, evaluate=False)


def _horizon(T: float) -> float:
    """Refuse a horizon so small or so large that its frequencies or its time grid are not
    finite (``2 pi / 3e-308`` overflows)."""
    if not MIN_T <= T <= MAX_T:
        raise InvalidInputError("T", T, f"a horizon in [{MIN_T:g}, {MAX_T:g}]")
    return T


@dataclass(frozen=True, eq=False)
class Basis:
    """A family of b scalar functions on ``[0, T]``, shared by each of the m controls.

    Coefficients are ordered control-major: ``(lambda_u1[0..b), lambda_u2[0..b), ...)``, so
    ``u_i(t) = sum_j lambda[i*b + j] * phi_j(t)``. Use the constructors :meth:`from_functions`,
    :meth:`fourier`, :meth:`legendre`, :meth:`piecewise_constant` and :meth:`at_rest` (the
    rest-to-rest series, whose controls vanish at 0 and T).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`, set by the constructors.
    T : float
        The horizon.
    size : int
        The number b of functions.
    functions : tuple of sympy.Expr
        The functions of ``t`` (none for a piecewise-constant basis).
    order : int
        The constructor's order (harmonics, degree, pieces).

    Examples
    --------
    >>> import endoik as ek
    >>> basis = ek.Basis.fourier(1, T=1.0)
    >>> basis.size
    3
    """

    kind: str
    T: float
    size: int
    functions: tuple[sp.Expr, ...] = ()
    order: int = 0
    _numeric: Callable[[NDArray[np.float64]], NDArray[np.float64]] | None = field(
        default=None, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in KINDS:
            raise ChoiceError("kind", self.kind, KINDS)
        v.real("T", self.T, low=0.0, low_open=True)
        v.integer("size", self.size, low=1, high=MAX_SIZE)
        if self.kind != "piecewise" and (self._numeric is None
                                         or len(self.functions) != self.size):
            raise InvalidInputError(
                "Basis", f"Basis({self.kind!r}, ...)", "a basis made by Basis.fourier, "
                "Basis.legendre, Basis.piecewise_constant, Basis.at_rest or "
                "Basis.from_functions")

    # --- constructors -------------------------------------------------------------------
    @classmethod
    def from_functions(cls, functions: Sequence[Any], *, t: sp.Symbol, T: float,
                       _smooth: bool = False) -> Basis:
        """Basis of SymPy expressions in ``t``, e.g. the paper's ``[1, sin(t)]`` with T = 2*pi.

        Parameters
        ----------
        functions : sequence of SymPy expressions or expression text
            The b basis functions of ``t``; each must be finite and continuous on ``[0, T]``.
        t : sympy.Symbol
            The time symbol the functions use.
        T : float
            The horizon, T > 0.

        Raises
        ------
        ModelError
            A function uses other symbols, is complex, or has a pole or jump in ``[0, T]``.
        """
        if isinstance(T, sp.Expr):
            if T.free_symbols or not T.is_real:
                raise InvalidTypeError("T", T, "a real number (a SymPy expression without symbols)")
            T = float(T)
        T = _horizon(v.real("T", T, low=0.0, low_open=True))
        if not isinstance(t, sp.Symbol):
            raise InvalidTypeError("t", t, "a SymPy symbol")
        if isinstance(functions, (str, bytes)) or not isinstance(functions, Sequence):
            raise InvalidTypeError("functions", functions, "a sequence of SymPy expressions")
        if len(functions) > MAX_SIZE:
            raise InvalidInputError("functions", f"{len(functions)} functions",
                                    f"at most {MAX_SIZE} basis functions")
        funcs = []
        for i, f in enumerate(functions):
            try:
                # strings are data: parsed by the restricted grammar, never by sympify
                e = (parse_expression(f, {t.name: t}) if isinstance(f, str)
                     else sp.sympify(f, strict=True))
            except (sp.SympifyError, TypeError, ValueError) as exc:
                raise ModelError(f"functions[{i}]: expected a SymPy expression, got {f!r}"
                                 f" ({exc})") from exc
            if not isinstance(e, sp.Expr) or getattr(e, "is_Matrix", False):
                raise ModelError(f"functions[{i}]: expected a scalar SymPy expression, got {f!r}")
            extra = e.free_symbols - {t}
            if extra:
                raise ModelError(f"functions[{i}]: depends on {sorted(map(str, extra))}; "
                                 f"only the time symbol {t} is allowed")
            if e.has(sp.zoo, sp.oo, -sp.oo, sp.nan) or e.has(sp.I):
                raise ModelError(f"functions[{i}]: {e} is not a finite real function")
            funcs.append(e.subs(t, _time()))
        if not funcs:
            raise InvalidInputError("functions", functions, "at least one basis function")
        if not _smooth:
            for i, f in enumerate(funcs):
                check_printable(i, f)
        numeric = Lambdified(tuple(funcs))
        probe = np.linspace(0.0, T, 65)
        try:
            with np.errstate(all="ignore"):
                vals = [np.broadcast_to(np.asarray(c, dtype=np.float64), probe.shape)
                        for c in numeric.lam(probe)]
        except (NameError, TypeError, ValueError) as exc:
            raise ModelError(f"functions: {list(funcs)} cannot be evaluated by NumPy "
                             f"({type(exc).__name__}: {exc})") from exc
        for i, c in enumerate(vals):
            if not np.all(np.isfinite(np.asarray(c, dtype=np.float64))):
                raise ModelError(f"functions[{i}]: {funcs[i]} is not finite everywhere on "
                                 f"[0, {T:g}] (checked at 65 points)")
        if not _smooth:
            for i, f in enumerate(funcs):
                check_continuous(i, f, T)
                check_no_jump(i, f, T, sp.lambdify(_time(), f, modules=np))
        return cls("functions", T, len(funcs), tuple(funcs), 0, numeric)

    @classmethod
    def fourier(cls, order: int, *, T: float) -> Basis:
        """``{1, sin(w t), cos(w t), ..., sin(K w t), cos(K w t)}``, ``w = 2 pi / T``; size 2K+1."""
        order = v.integer("order", order, low=0, high=(MAX_SIZE - 1) // 2)
        T = _horizon(v.real("T", T, low=0.0, low_open=True))
        from endoik.problem.basis_record import printed, recalled, remembered

        found = recalled("fourier", order, T) or printed("fourier", order, T)
        if found is not None:
            return found
        w = 2 * sp.pi / sp.Float(T)
        funcs: list[sp.Expr] = [sp.Integer(1)]
        for kk in range(1, order + 1):
            funcs += [sp.sin(kk * w * _time()), sp.cos(kk * w * _time())]
        b = cls.from_functions(funcs, t=_time(), T=T, _smooth=True)
        return remembered(cls("fourier", T, b.size, b.functions, order, b._numeric))

    @classmethod
    def at_rest(cls, order: int, *, T: float, smooth: bool = False) -> Basis:
        """Rest to rest: ``{sin(pi t / T), ..., sin(K pi t / T)}``, size K; every control
        ``u(t) = P(t) lambda`` is 0 at ``t = 0`` and ``t = T``.

        With ``smooth=True`` the functions are ``1 - cos(2 pi k t / T)``, k = 1..K, whose
        first derivatives vanish at 0 and T as well: the motion starts and ends at rest with
        no step in acceleration either. Both are functions of ``t / T`` only, so a change of
        time scale (:func:`endoik.retime`) maps the basis on ``[0, T]`` onto the one on
        ``[0, s T]``.

        Parameters
        ----------
        order : int
            K >= 1, the number of functions per control.
        T : float
            The horizon, T > 0.
        smooth : bool
            Also make the controls' first derivatives vanish at 0 and T.

        Returns
        -------
        Basis
            Of kind ``"rest"`` (or ``"rest-smooth"``) and size K.

        Raises
        ------
        InvalidInputError
            ``order`` below 1 or above :data:`MAX_SIZE`, or ``T`` not positive.

        Examples
        --------
        >>> b = Basis.at_rest(3, T=2.0)
        >>> bool(abs(b.values([0.0, 2.0])).max() < 1e-12)
        True
        """
        order = v.integer("order", order, low=1, high=MAX_SIZE)
        T = v.real("T", T, low=0.0, low_open=True)
        if not isinstance(smooth, bool):
            raise InvalidTypeError("smooth", smooth, "True or False")
        from endoik.problem.basis_record import printed, recalled, remembered

        kind = "rest-smooth" if smooth else "rest"
        found = recalled(kind, order, T) or printed(kind, order, _horizon(T))
        if found is not None:
            return found
        tt = _time() / sp.Float(T)
        if smooth:
            funcs = [1 - _trig(sp.cos, 2 * kk * sp.pi * tt) for kk in range(1, order + 1)]
        else:
            funcs = [_trig(sp.sin, kk * sp.pi * tt) for kk in range(1, order + 1)]
        b = cls.from_functions(funcs, t=_time(), T=T, _smooth=True)
        return remembered(cls(kind, T, b.size, b.functions, order, b._numeric))

    @property
    def at_rest_ends(self) -> bool:
        """Whether every control of this basis vanishes at 0 and T (a rest-to-rest kind)."""
        return self.kind in REST_KINDS

    def rescaled(self, T: float) -> Basis:
        """The same family on ``[0, T]``: ``phi_j(t T_old / T)``, so that coefficients ``lambda``
        on the old horizon give the controls ``u(t T_old / T)`` on the new one (see
        :func:`endoik.retime`); not recorded in the kernel cache (a horizon per solve)."""
        from endoik.problem.basis_record import unrecorded

        T = v.real("T", T, low=0.0, low_open=True)
        with unrecorded():
            if self.kind == "fourier":
                return Basis.fourier(self.order, T=T)
            if self.kind == "legendre":
                return Basis.legendre(self.order, T=T)
            if self.kind in REST_KINDS:
                return Basis.at_rest(self.order, T=T, smooth=self.kind == "rest-smooth")
        if self.kind == "piecewise":
            return Basis.piecewise_constant(self.order, T=T)
        t = _time()
        funcs = [f.subs(t, t * sp.Float(self.T) / sp.Float(T)) for f in self.functions]
        return Basis.from_functions(funcs, t=t, T=T, _smooth=True)

    def derivatives(self, t: Any) -> NDArray[np.float64]:
        """First derivatives ``phi_j'(t)`` at times ``t``, shape (len(t), b) (SymPy's
        derivatives made numeric); refused for a piecewise-constant basis, whose controls
        jump."""
        if self.kind == "piecewise":
            raise InvalidInputError("basis", self, "a basis of smooth functions (a "
                                    "piecewise-constant basis has no derivative at its jumps)")
        ts = v.times("t", t)
        d = self.__dict__.get("_derivative")
        if d is None:
            d = Lambdified(tuple(sp.diff(f, _time()) for f in self.functions))
            object.__setattr__(self, "_derivative", d)
        return np.asarray(d(ts), dtype=np.float64).reshape(ts.size, self.size)

    @classmethod
    def legendre(cls, degree: int, *, T: float) -> Basis:
        """Shifted Legendre polynomials ``P_0 .. P_degree`` of ``2t/T - 1``; size degree+1."""
        degree = v.integer("degree", degree, low=0, high=MAX_DEGREE)
        T = _horizon(v.real("T", T, low=0.0, low_open=True))
        from endoik.problem.basis_record import recalled, remembered

        found = recalled("legendre", degree, T)
        if found is not None:
            return found
        funcs = [sp.legendre(kk, 2 * _time() / sp.Float(T) - 1) for kk in range(degree + 1)]
        b = cls.from_functions(funcs, t=_time(), T=T, _smooth=True)
        return remembered(cls("legendre", T, b.size, b.functions, degree, b._numeric))

    @classmethod
    def piecewise_constant(cls, pieces: int, *, T: float) -> Basis:
        """Indicator functions of ``pieces`` equal sub-intervals of ``[0, T]``."""
        pieces = v.integer("pieces", pieces, low=1, high=MAX_SIZE)
        T = _horizon(v.real("T", T, low=0.0, low_open=True))
        return cls("piecewise", T, pieces, (), pieces, None)

    # --- evaluation -----------------------------------------------------------------------
    def values(self, t: Any, *, side: str = "right") -> NDArray[np.float64]:
        """Basis values at times ``t``, shape (len(t), b).

        ``side`` matters only at the jumps of a piecewise-constant basis: ``"right"`` takes the
        limit from the right, ``"left"`` from the left.
        """
        if side not in ("right", "left"):
            raise ChoiceError("side", side, ("right", "left"))
        ts = v.times("t", t)
        if self.kind == "piecewise":
            pos = ts * (self.size / self.T)
            # a time within round-off of a jump sits exactly on it
            near = np.rint(pos)
            pos = np.where(np.abs(pos - near) <= 1e-9 * np.maximum(1.0, np.abs(near)), near, pos)
            idx = np.floor(pos) if side == "right" else np.ceil(pos) - 1
            idx = np.clip(idx, 0, self.size - 1).astype(np.int64)
            out = np.zeros((ts.size, self.size))
            out[np.arange(ts.size), idx] = 1.0
            out[(ts < 0) | (ts > self.T)] = 0.0
            return out
        assert self._numeric is not None
        return np.asarray(self._numeric(ts), dtype=np.float64).reshape(ts.size, self.size)

    def controls(self, lam: Any, t: Any, m: int) -> NDArray[np.float64]:
        """Controls ``u(t) = P(t) lambda`` at times ``t``, shape (len(t), m)."""
        m = v.integer("m", m, low=1)
        lam = v.vector("lam", lam, m * self.size)
        return self.values(t) @ lam.reshape(m, self.size).T

    def quadrature(self, panels: int = 256, nodes: int = 6) -> tuple[NDArray, NDArray]:
        """Composite Gauss-Legendre nodes and weights on ``[0, T]``, aligned with any jumps."""
        if self.kind == "piecewise":
            panels = self.size * max(1, -(-panels // self.size))
        x, w = np.polynomial.legendre.leggauss(nodes)
        edges = np.linspace(0.0, self.T, panels + 1)
        half = 0.5 * np.diff(edges)
        mid = 0.5 * (edges[1:] + edges[:-1])
        return (mid[:, None] + half[:, None] * x).ravel(), (half[:, None] * w).ravel()

    def gram(self, m: int, R: Any = None) -> NDArray[np.float64]:
        """Gram matrix ``Q = int_0^T P(t)' R(t) P(t) dt``, eq. (3), shape (m b, m b).

        ``R`` is None (identity), an (m, m) matrix, or a callable ``R(t) -> (m, m)``.
        """
        m = v.integer("m", m, low=1)
        if not callable(R):  # Q = R (x) G, G the Gram matrix of the functions themselves
            Rm = np.eye(m) if R is None else v.spd("R", R, m)
            Q = np.kron(Rm, self._functions_gram)
            return 0.5 * (Q + Q.T)
        ts, ws = self.quadrature()
        phi = self.values(ts)  # (N, b)
        Rt = np.array([v.spd("R(t)", _call(R, float(tt)), m) for tt in ts])
        # Q[(i,a),(j,c)] = sum_k w_k R_ij(t_k) phi_a(t_k) phi_c(t_k)
        Q = np.einsum("k,kij,ka,kc->iajc", ws, Rt, phi, phi).reshape(m * self.size, m * self.size)
        return 0.5 * (Q + Q.T)

    @cached_property
    def _functions_gram(self) -> NDArray[np.float64]:
        """``G = int_0^T phi(t) phi(t)' dt`` (b, b) by the quadrature, computed once: the
        problem's metric and the whitening of its loop (see :mod:`endoik.problem.whitening`) both
        read it."""
        ts, ws = self.quadrature()
        phi = self.values(ts)  # (N, b)
        G = (phi.T * ws) @ phi
        return 0.5 * (G + G.T)

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description (kind, size, T, and the functions when symbolic)."""
        out: dict[str, Any] = {"kind": self.kind, "size": self.size, "T": self.T}
        if self.kind in ("fourier", "legendre", "piecewise", *REST_KINDS):
            out["order"] = self.order
        if self.kind == "functions":
            out["functions"] = list(self.function_texts)
        return out

    @cached_property
    def edges(self) -> NDArray[np.float64]:
        """``0``, the times inside ``(0, T)`` where the controls jump (a piecewise-constant
        basis) or may have a kink (:func:`kinks`), and ``T``: the ends of the intervals on
        which the controls are smooth."""
        if self.kind == "piecewise":
            inner = np.arange(1, self.size) * (self.T / self.size)
        elif self.kind == "functions":
            inner = kinks(self.functions, self.T)
        else:
            inner = np.zeros(0)
        return np.concatenate([[0.0], inner, [self.T]])

    @cached_property
    def function_texts(self) -> tuple[str, ...]:
        """The functions as SymPy prints them (``"sin(t)"``)."""
        return tuple(str(f) for f in self.functions)

    def __repr__(self) -> str:
        return f"Basis({self.kind!r}, size={self.size}, T={self.T:g})"
