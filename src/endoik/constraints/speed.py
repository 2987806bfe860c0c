"""How far a function of the motion can rise between two samples of the check grid.

The rows of a constraint are imposed at the samples of a check grid; a margin keeps them true
between samples. For a control ``u(t) = P(t) lambda``, :func:`rise` bounds the rise from
``|u''| <= M2 = sum_j |lambda_ij| max|phi_j''|`` (:func:`derivative_bounds`), at most ``M2
dt^2 / 8``. For a function ``phi(q(t), x)`` of the motion, :class:`Speed` bounds ``dphi/dt``
on each interval: on an interval of length ``dt`` where ``|dphi/dt| <= L``, ``max phi <=
(phi_a + phi_b + L dt)/2``, so imposing ``phi_j + L dt / 2 <= 0`` at both ends keeps ``phi <=
0`` on the whole interval. ``L`` is ``||dphi/dq G(q)|| * max ||u||``: the control's part is a
bound over the interval, from the coefficients' magnitudes times each basis function's maximum
there (:func:`interval_maxima`); the model's part ``||dphi/dq G(q)||`` is the larger of its
values at the interval's two ends, raised by :data:`GAIN_SLACK` (over one check interval it
varies by ``O(dt)``; this is the one factor that is not a strict bound).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["GAIN_SLACK", "SUBSAMPLES", "Speed", "derivative_bounds", "interval_maxima", "rise"]

Array = NDArray[np.float64]

#: How much the model's gain ``||dphi/dq G(q)||`` is raised over the larger of its values at
#: the ends of a check interval when it bounds the speed between them (see :class:`Speed`).
GAIN_SLACK = 1.1
#: Sub-samples per check interval at which :func:`interval_maxima` evaluates each basis
#: function before adding the derivative's bound over the half-spacing.
SUBSAMPLES = 8


def derivative_bounds(basis: Any, order: int, samples: int = 20001) -> Array:
    """``max_t |phi_j^(order)(t)|`` (order 1 or 2) for each basis function.

    Exact for Fourier (``(k w)^order``) and Legendre (attained at the ends: ``n(n+1)/2 (2/T)``
    and ``n(n-1)(n+1)(n+2)/8 (2/T)^2``); for other bases the largest of ``samples`` values,
    raised by 1 %.

    Parameters
    ----------
    basis : Basis
        The control basis.
    order : int
        The derivative's order, 1 or 2.
    samples : int
        How many times a basis without a closed form is sampled on ``[0, T]``.

    Returns
    -------
    ndarray, shape (b,)
        The bound per basis function.
    """
    b = basis.size
    if basis.kind == "fourier":
        w = 2 * math.pi / basis.T
        out = np.zeros(b)
        for kk in range(1, basis.order + 1):
            out[2 * kk - 1] = out[2 * kk] = (kk * w) ** order
        return out
    if basis.kind == "legendre":
        if order == 1:
            return np.array([n * (n + 1) / 2.0 * (2.0 / basis.T) for n in range(b)])
        return np.array([(n - 1) * n * (n + 1) * (n + 2) / 8.0 * (2.0 / basis.T) ** 2
                         for n in range(b)])
    t = sp.Symbol("t", real=True)
    out = np.zeros(b)
    ts = np.linspace(0.0, basis.T, samples)
    for j, f in enumerate(basis.functions):
        free = f.free_symbols
        tt = next(iter(free)) if free else t
        df = sp.diff(f, tt, order)
        if df == 0:
            continue
        vals = np.broadcast_to(np.asarray(sp.lambdify(tt, df, "numpy")(ts), dtype=float),
                               ts.shape)
        out[j] = 1.01 * float(np.max(np.abs(vals)))
    return out


def rise(g: Array, curvature: Array | float) -> Array:
    """Per sample, how far ``g`` can rise above its samples on the two neighbouring intervals.

    Given ``|g''| dt^2 <= c`` on an interval ``[a, b]``, the excess of ``max g`` over ``max(g_a,
    g_b)`` is at most ``(max(0, c/2 - |g_b - g_a|))^2 / (2 c)`` (``c = M2 dt^2``; ``c / 8`` for
    a flat interval, 0 once the slope is steep enough that the maximum sits at an end).

    Parameters
    ----------
    g : ndarray, shape (N,)
        The samples.
    curvature : ndarray, shape (N-1,), or float
        ``c`` per interval, or one number for all.

    Returns
    -------
    ndarray, shape (N,)
        Per sample the larger excess of its two intervals.
    """
    N = g.size
    out = np.zeros(N)
    if N < 2:
        return out
    c = np.broadcast_to(np.asarray(curvature, dtype=np.float64), (N - 1,))
    slack = np.maximum(0.0, 0.5 * c - np.abs(np.diff(g)))
    per = np.where(c > 0, slack * slack / (2.0 * np.where(c > 0, c, 1.0)), 0.0)
    out[:-1] = per
    out[1:] = np.maximum(out[1:], per)
    return out


_MAXIMA: dict[tuple[Any, ...], Array] = {}


def interval_maxima(basis: Any, t: Array) -> Array:
    """``max |phi_j(t)|`` over each interval ``[t_k, t_k+1]`` of a grid.

    Exact for a piecewise-constant basis (1 where the piece meets the interval); for the others
    the largest of :data:`SUBSAMPLES` + 1 equally spaced values on the interval plus ``max
    |phi_j'|`` times half their spacing, a bound. Kept per basis and grid.

    Parameters
    ----------
    basis : Basis
        The control basis.
    t : ndarray, shape (N+1,)
        The grid.

    Returns
    -------
    ndarray, shape (N, b)
        The bound per interval and basis function.
    """
    key = (basis.kind, basis.size, float(basis.T), basis.function_texts, t.size,
           float(t[0]), float(t[-1]))
    hit = _MAXIMA.get(key)
    if hit is not None:
        return hit
    N = t.size - 1
    b = basis.size
    if basis.kind == "piecewise":
        width = basis.T / b
        lo = np.clip(np.floor(t[:-1] / width + 1e-9), 0, b - 1).astype(np.int64)
        hi = np.clip(np.ceil(t[1:] / width - 1e-9) - 1, 0, b - 1).astype(np.int64)
        out = np.zeros((N, b))
        for k in range(N):
            out[k, lo[k]:max(hi[k], lo[k]) + 1] = 1.0
    else:
        sub = SUBSAMPLES
        frac = np.linspace(0.0, 1.0, sub + 1)
        dt = np.diff(t)
        ts = (t[:-1, None] + dt[:, None] * frac[None, :]).ravel()
        vals = np.abs(basis.values(np.clip(ts, 0.0, basis.T))).reshape(N, sub + 1, b)
        out = vals.max(axis=1) + derivative_bounds(basis, 1)[None, :] * \
            (dt[:, None] / sub) / 2.0
    if len(_MAXIMA) > 64:
        _MAXIMA.clear()
    _MAXIMA[key] = out
    return out


def _lambdified_stack(args: list[Any], exprs: list[Any]) -> Any:
    """``f(arrays...) -> (N, len(exprs))`` for SymPy ``exprs`` of ``args`` (constants
    broadcast)."""
    fn = sp.lambdify(args, exprs, "numpy")

    def call(N: int, *vals: Array) -> Array:
        res = fn(*vals)
        out = np.empty((N, len(exprs)))
        for i, val in enumerate(res):
            out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return out
    return call


class Speed:
    """How fast a function of the motion can change between two samples of the check grid.

    For ``phi(q(t), x)``, ``dphi/dt = w(t) . u(t)`` with ``w = dphi/dq G(q)`` (m,). On each
    interval ``[a, b]`` of the grid ``t`` (N+1,), :meth:`slopes` gives ``lo <= dphi/dt <= hi``:
    within ``+-||w|| max ||u||``, and within ``w_e . u_e +- (sum_i |w_e,i| max |u_i(t) -
    u_i(e)| + ||w_b - w_a|| max ||u||)`` from either end ``e``. The control's parts are bounds
    over the interval (:func:`interval_maxima` and ``max |phi_j'|``); the model's ``w`` is known
    at the ends, its variation taken as ``||w_b - w_a||``, and the variation terms are raised
    by :data:`GAIN_SLACK`. :meth:`peak` turns the slopes and the end values into a bound on
    ``max phi`` over the interval, :meth:`margin` into the back-off that the rows impose: zero
    where ``phi`` is monotone, second order in ``dt`` where it turns slowly (at a closest
    approach ``w . u`` vanishes), ``L dt / 2`` at worst.

    Parameters
    ----------
    problem : Problem
        The problem (its model's ``G(q)`` and its basis).
    t : ndarray, shape (N+1,)
        The check grid.
    """

    def __init__(self, problem: Any, t: Array) -> None:
        model = problem.model
        basis = problem.basis
        self.t = t
        self.dt = np.diff(t)
        self.n, self.m, self.b = model.n, problem.m, problem.b
        ok = t.size > 1 and self.m > 0
        self.Phi = interval_maxima(basis, t) if ok else np.zeros((max(t.size - 1, 0), self.b))
        self.P = basis.values(t) if ok else np.zeros((t.size, self.b))
        if not ok:
            self.Dphi = np.zeros_like(self.Phi)
        elif basis.kind == "piecewise":
            # a jump may fall inside an interval: |u(t) - u(e)| <= |u(t)| + |u(e)|
            self.Dphi = 2.0 * self.Phi
        else:
            self.Dphi = derivative_bounds(basis, 1)[None, :] * self.dt[:, None]
        G = sp.Matrix(model.G).subs(model.params) if self.n else sp.zeros(0, 0)
        self._G = _lambdified_stack(list(model.q), list(G)) if self.n else None

    def controls(self, lam: Array) -> Array:
        """``max ||u(t)||_2`` over each interval (a bound), shape (N,)."""
        if self.Phi.shape[0] == 0:
            return np.zeros(0)
        per = self.Phi @ np.abs(lam.reshape(self.m, self.b)).T  # (N, m): max |u_i| there
        return np.sqrt(np.einsum("ki,ki->k", per, per))

    def G(self, q: Array) -> Array:
        """``G(q_j)`` at the samples, shape (N+1, n, m)."""
        N = q.shape[0]
        assert self._G is not None
        return self._G(N, *[q[:, a] for a in range(self.n)]).reshape(N, self.n, self.m)

    def slopes(self, w: Array, lam: Array) -> tuple[Array, Array]:
        """Bounds ``lo_k <= dphi/dt <= hi_k`` (N,) on each interval, for ``w = dphi/dq G`` at
        the samples (N+1, m)."""
        if w.shape[0] < 2:
            return np.zeros(0), np.zeros(0)
        L = lam.reshape(self.m, self.b)
        U = self.controls(lam)
        u = self.P @ L.T  # (N+1, m)
        D = self.Dphi @ np.abs(L).T  # (N, m): max |u_i(t) - u_i(end)| on each interval
        wn = np.linalg.norm(w, axis=1)
        simple = GAIN_SLACK * np.maximum(wn[:-1], wn[1:]) * U
        drift = np.linalg.norm(w[1:] - w[:-1], axis=1) * U
        wu = np.einsum("jm,jm->j", w, u)
        Va = GAIN_SLACK * (np.einsum("km,km->k", np.abs(w[:-1]), D) + drift)
        Vb = GAIN_SLACK * (np.einsum("km,km->k", np.abs(w[1:]), D) + drift)
        lo = np.maximum(-simple, np.maximum(wu[:-1] - Va, wu[1:] - Vb))
        hi = np.minimum(simple, np.minimum(wu[:-1] + Va, wu[1:] + Vb))
        bad = lo > hi  # the ends disagree beyond the variation allowed: take the plain bound
        lo = np.where(bad, -simple, lo)
        hi = np.where(bad, simple, hi)
        return lo, hi

    def margin(self, lo: Array, hi: Array) -> Array:
        """Per sample the back-off ``M`` (N+1,) that keeps ``phi <= 0`` on both intervals
        beside it when ``phi <= -M`` at their ends: on an interval, ``hi (-lo) dt / (hi -
        lo)`` where ``phi`` may turn (``L dt / 2`` for ``-lo = hi = L``), 0 where it is
        monotone."""
        out = np.zeros(lo.size + 1)
        if lo.size == 0:
            return out
        width = hi - lo
        turn = (lo < 0) & (hi > 0)
        M = np.where(turn, hi * (-lo) * self.dt / np.where(width > 0, width, 1.0), 0.0)
        out[:-1] = M
        out[1:] = np.maximum(out[1:], M)
        return out

    def peak(self, phi: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
        """Per interval a bound on ``max phi`` (N,) from its end values and slope bounds (the
        lowest point where ``phi_a + hi (t - a)`` meets ``phi_b - lo (b - t)``), and the time
        of its larger end."""
        if phi.size < 2:
            return phi.copy(), self.t[:phi.size].copy()
        pa, pb = phi[:-1], phi[1:]
        width = hi - lo
        sstar = np.clip((pb - pa - lo * self.dt) / np.where(width > 0, width, 1.0), 0.0,
                        self.dt)
        top = np.where(width > 0, pa + hi * sstar, np.maximum(pa, pb))
        top = np.maximum(top, np.maximum(pa, pb))
        at = np.where(pa >= pb, self.t[:-1], self.t[1:])
        return top, at
