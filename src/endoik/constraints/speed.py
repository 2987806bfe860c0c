"""How far a function of the motion can rise between two samples of the check grid.

The rows of a constraint are imposed at the samples of a check grid; a margin keeps them true
between samples. For a control ``u(t) = P(t) lambda``, :func:`rise` bounds the rise from
``|u''| <= M2 = sum_j |lambda_ij| max|phi_j''|`` (:func:`derivative_bounds`), at most ``M2
dt^2 / 8``. For a function ``phi(q(t), x)`` of the motion, :class:`Speed` bounds ``dphi/dt``
on each interval: on an interval of length ``dt`` where ``|dphi/dt| <= L``, ``max phi <=
(phi_a + phi_b + L dt)/2``, so imposing ``phi_j + L dt / 2 <= 0`` at both ends keeps ``phi <=
0`` on the whole interval.

``L`` is a bound, from the controls and the model's structure (:meth:`Speed.rates`): the
control's part from the coefficients' magnitudes times each basis function's maximum on the
interval (:func:`interval_maxima`); the model's part from interval enclosures
(:mod:`endoik.constraints.enclosure`) of ``G(q)`` over a box of postures that provably holds
the motion on the interval (a Picard box: ``q_a +- dt max |G(B)| max |u|`` inside ``B``). A
state ``q_i`` moves at most ``sum_m max|G_im| max|u_m|`` (:meth:`Speed.state_slopes`); a
point ``p(q, x)`` at most ``sum_m max|u_m| (||sum_i c_i G_im|| + sum_i max||dp/dq_i||
max|G_im|)``, ``c_i`` the Jacobian's constant columns (the platform's position) and the other
columns enclosed over the motion's postures (:meth:`Speed.point_speed`). A function without
such a structure (a user's) gets :meth:`Speed.slopes`, an estimate: the model's gain
``||dphi/dq G(q)||`` at the interval's ends raised by :data:`GAIN_SLACK`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints.enclosure import Enclosure
from endoik.constraints.rates import model_rates

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["GAIN_SLACK", "PICARD_ITERATIONS", "SUBSAMPLES", "Rates", "Speed", "derivative_bounds",
           "interval_maxima", "rise"]

Array = NDArray[np.float64]

#: How much the model's gain ``||dphi/dq G(q)||`` is raised over the larger of its values at
#: the ends of a check interval in the estimate of :meth:`Speed.slopes`, for a function of the
#: motion without the structure of a state or a point (the bounds do not use it).
GAIN_SLACK = 1.1
#: How many times :meth:`Speed.rates` widens a box of postures before it takes an interval's
#: postures as unbounded.
PICARD_ITERATIONS = 12
#: Sub-samples per check interval at which :func:`interval_maxima` evaluates each basis
#: function before adding the derivative's bound over the half-spacing.
SUBSAMPLES = 8


def derivative_bounds(basis: Any, order: int, samples: int = 20001) -> Array:
    """``max_t |phi_j^(order)(t)|`` (order 1 or 2) for each basis function.

    Exact for Fourier and the rest-to-rest kinds (``(k w)^order``) and Legendre (attained at
    the ends: ``n(n+1)/2 (2/T)`` and ``n(n-1)(n+1)(n+2)/8 (2/T)^2``); for other bases the
    largest of ``samples`` values, raised by 1 % (kept per basis).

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
    if basis.kind in ("fourier", "rest", "rest-smooth"):  # 1, sin and cos of k w t
        w = (math.pi if basis.kind == "rest" else 2 * math.pi) / basis.T
        ks = [(j + 1) // 2 for j in range(b)] if basis.kind == "fourier" else range(1, b + 1)
        return np.array([(kk * w) ** order for kk in ks], dtype=np.float64)
    if basis.kind == "legendre":
        if order == 1:
            return np.array([n * (n + 1) / 2.0 * (2.0 / basis.T) for n in range(b)])
        return np.array([(n - 1) * n * (n + 1) * (n + 2) / 8.0 * (2.0 / basis.T) ** 2
                         for n in range(b)])
    key = (basis.kind, b, float(basis.T), basis.function_texts, order, samples)
    if key not in _SAMPLED:
        if len(_SAMPLED) > 64:
            _SAMPLED.clear()
        _SAMPLED[key] = _sampled_bounds(basis, order, samples)
    return _SAMPLED[key].copy()


_SAMPLED: dict[tuple[Any, ...], Array] = {}


def _sampled_bounds(basis: Any, order: int, samples: int) -> Array:
    """:func:`derivative_bounds` of a basis without a closed form, from its samples."""
    t = sp.Symbol("t", real=True)
    out = np.zeros(basis.size)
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


@dataclass
class Rates:
    """Bounds over each interval of a check grid, from the controls and the model
    (:meth:`Speed.rates`).

    Parameters
    ----------
    umax : ndarray, shape (N, m)
        ``max |u_m(t)|`` on each interval.
    lo, hi : ndarray, shape (N, n)
        A box that holds the postures on each interval.
    glo, ghi : ndarray, shape (N, n, m)
        An enclosure of ``G(q)`` over the box.
    """

    umax: Array
    lo: Array
    hi: Array
    glo: Array
    ghi: Array

    @property
    def gabs(self) -> Array:
        """``max |G_im(q)|`` over each interval's box (N, n, m)."""
        return np.maximum(np.abs(self.glo), np.abs(self.ghi))

    def state(self) -> Array:
        """``max |q_i'|`` on each interval (N, n): ``sum_m max|G_im| max|u_m|``."""
        return np.einsum("kim,km->ki", self.gabs, self.umax)


class _PointRate:
    """The parts of a point's speed bound that depend only on the model (made once per
    point): its Jacobian's constant columns folded into ``G``, and an enclosure of the
    others."""

    def __init__(self, model: Any, G: Any, jq: Any) -> None:
        n, m = model.n, G.shape[1]
        self.const = [i for i in range(n) if not jq[:, i].free_symbols]
        self.other = [i for i in range(n) if i not in self.const]
        norms = []
        for j in range(m):
            vec = sp.zeros(jq.shape[0], 1)
            for i in self.const:
                vec += jq[:, i] * G[i, j]
            sq = sp.expand(sum(e * e for e in vec))
            norms.append(sp.sqrt(sp.trigsimp(sq)) if sq.free_symbols else sp.sqrt(sq))
        self.norms = Enclosure(list(model.q), norms)
        self.args = [*model.q, *model.x]
        cols = [jq[d, i] for i in self.other for d in range(jq.shape[0])]
        self.d = jq.shape[0]
        self.jac = Enclosure(self.args, cols)

    def __call__(self, r: Rates, x: Array) -> Array:
        """The gains ``K`` (N, m) on each interval: ``max |p'| <= sum_m K_m max|u_m|``."""
        N = r.umax.shape[0]
        if not N:
            return np.zeros((0, r.umax.shape[1]))
        K = self.norms.magnitude(r.lo, r.hi)
        if self.other:
            lo = np.concatenate([r.lo.min(axis=0), x])[None, :]
            hi = np.concatenate([r.hi.max(axis=0), x])[None, :]
            mag = self.jac.magnitude(lo, hi).reshape(len(self.other), self.d)
            jsup = np.sqrt(np.sum(mag * mag, axis=1))  # (len(other),)
            with np.errstate(invalid="ignore"):
                per = jsup[None, :, None] * r.gabs[:, self.other]
            # a column that no control moves (G_im = 0) adds nothing, however large
            K = K + np.sum(np.where(np.isnan(per), 0.0, per), axis=1)
        return np.where(np.isnan(K), np.inf, K)


class Speed:
    """How fast a function of the motion can change between two samples of the check grid.

    For ``phi(q(t), x)``, ``dphi/dt = w(t) . u(t)`` with ``w = dphi/dq G(q)`` (m,). On each
    interval ``[a, b]`` of the grid ``t`` (N+1,) the bounds ``lo <= dphi/dt <= hi`` come from
    :meth:`rates` (a box that holds the postures there, an enclosure of ``G`` over it and the
    controls' maxima): :meth:`state_slopes` for a state, :meth:`point_speed` for a point, both
    bounds; :meth:`slopes` for any other function, an estimate (within ``+-||w|| max ||u||``
    and ``w_e . u_e +- (sum_i |w_e,i| max |u_i(t) - u_i(e)| + ||w_b - w_a|| max ||u||)`` from
    either end ``e``, the model's parts raised by :data:`GAIN_SLACK`). :meth:`peak` turns the
    slopes and the end values into a bound on ``max phi`` over the interval, :meth:`margin`
    into the back-off that the rows impose: zero where ``phi`` is monotone, ``L dt / 2`` at
    worst.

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
        self._rates = model_rates(model) if self.n else None
        self._G = self._rates.call if self._rates is not None else None
        self._enc = self._rates.enc if self._rates is not None else None
        self._model = model
        self._points: dict[int, tuple[Any, _PointRate]] = {}
        self._norms: dict[tuple[int, ...], Enclosure] = \
            self._rates.norms if self._rates is not None else {}
        self._const: tuple[NDArray[np.bool_], Array, Array] | None = None

    @property
    def _Gs(self) -> Any:
        """``G`` as a SymPy matrix (for the points' and rows' norms, made on first read)."""
        return self._rates.G if self._rates is not None else sp.zeros(0, 0)

    @property
    def bounded(self) -> bool:
        """Whether :meth:`rates` gives bounds (``G`` has an interval form)."""
        return self._enc is not None

    def _enclose_G(self, lo: Array, hi: Array) -> tuple[Array, Array]:
        assert self._enc is not None
        a, b = self._enc(lo, hi)
        N = lo.shape[0]
        return a.reshape(N, self.n, self.m), b.reshape(N, self.n, self.m)

    def rates(self, q: Array, lam: Array) -> Rates | None:
        """Per interval of the grid, bounds on the controls, the postures and ``G``, or None
        where ``G`` has no interval form (:class:`~endoik.constraints.enclosure.Enclosure`).

        The box is a Picard box: ``B`` with ``q_a + [-dt, dt] max|G(B)| max|u|`` strictly
        inside it holds ``q(t)`` on the whole interval (the motion cannot leave ``B`` faster
        than ``G`` on ``B`` allows); the posture box kept is that image, met with the one from
        ``q_b`` backwards. An interval whose box does not settle in
        :data:`PICARD_ITERATIONS` widenings gets an unbounded box.

        Parameters
        ----------
        q : ndarray, shape (N+1, n)
            The postures at the grid's samples.
        lam : ndarray, shape (m b,)
            The control coefficients.

        Returns
        -------
        Rates or None
            The bounds.
        """
        if self._enc is None or q.shape[0] < 2:
            return None
        umax = self.Phi @ np.abs(lam.reshape(self.m, self.b)).T  # (N, m)
        qa, qb = q[:-1], q[1:]
        dt = self.dt[:, None]
        tiny = 1e-9 * (1.0 + np.abs(qa))
        half = 1.5 * np.abs(qb - qa) + tiny
        done = np.zeros(qa.shape[0], dtype=bool)
        glo = np.empty((qa.shape[0], self.n, self.m))
        ghi = np.empty_like(glo)
        rad = np.empty_like(qa)
        for _ in range(PICARD_ITERATIONS):
            todo = np.flatnonzero(~done)
            if not todo.size:
                break
            a, b = self._enclose_G(qa[todo] - half[todo], qa[todo] + half[todo])
            r = np.einsum("kim,km->ki", np.maximum(np.abs(a), np.abs(b)), umax[todo]) * dt[todo]
            ok = np.all(r < half[todo], axis=1)
            sel = todo[ok]
            glo[sel], ghi[sel], rad[sel] = a[ok], b[ok], r[ok]
            done[sel] = True
            half[todo[~ok]] = np.maximum(half[todo[~ok]], 2.0 * r[~ok] + tiny[todo[~ok]])
        left = np.flatnonzero(~done)
        if left.size:
            inf = np.full((left.size, self.n), np.inf)
            a, b = self._enclose_G(-inf, inf)
            glo[left], ghi[left] = a, b
            with np.errstate(invalid="ignore"):
                r = np.einsum("kim,km->ki", np.maximum(np.abs(a), np.abs(b)), umax[left])
            rad[left] = np.where(np.isnan(r), np.inf, r) * dt[left]
        lo = np.maximum(qa - rad, qb - rad)
        hi = np.minimum(qa + rad, qb + rad)
        return Rates(umax, lo, hi, glo, ghi)

    def state_slopes(self, r: Rates, index: int, sign: float, w: Array, lam: Array
                     ) -> tuple[Array, Array]:
        """Bounds ``lo_k <= dphi/dt <= hi_k`` (N,) for ``phi = sign q_index + const``, with
        ``w = sign G_index(q)`` at the samples (N+1, m): within ``+- sum_m max|G_im|
        max|u_m|``, and within ``w_e . u_e +- (sum_m |w_e,m| max|u_m(t) - u_m(e)| + sum_m
        width(G_im) max|u_m|)`` from either end ``e``, ``width`` that of ``G``'s enclosure
        over the interval's box (a bound on how far ``w`` moves there)."""
        lo, hi = self.states_slopes(r, np.array([index]), w[:, None, :], lam)
        return lo[:, 0], hi[:, 0]

    def constant_rows(self, index: NDArray[np.int64]) -> tuple[Array, Array] | None:
        """The enclosures (K, m) of the rows ``index`` of ``G`` where every entry of them is
        constant (the same on every box of :meth:`rates`), else None."""
        if self._enc is None:
            return None
        const = self._const
        if const is None:
            mask, lo, hi = self._enc.constants()
            shape = (self.n, self.m)
            const = self._const = (np.asarray(mask.reshape(shape).all(axis=1)),
                                   lo.reshape(shape), hi.reshape(shape))
        rows, lo, hi = const
        return (lo[index], hi[index]) if bool(np.all(rows[index])) else None

    def states_slopes(self, r: Rates | None, index: NDArray[np.int64], w: Array, lam: Array
                      ) -> tuple[Array, Array]:
        """:meth:`state_slopes` of K states at once: ``index`` (K,) the postures, ``w``
        (N+1, K, m) each ``sign G_index(q)`` at the samples; bounds (N, K). ``r`` None where
        the rows ``index`` of ``G`` are constant (:meth:`constant_rows`): the bounds need
        only the controls' maxima then."""
        K = index.size
        if w.shape[0] < 2:
            return np.zeros((0, K)), np.zeros((0, K))
        L = lam.reshape(self.m, self.b)
        u = self.P @ L.T
        D = self.Dphi @ np.abs(L).T
        if r is None:
            const = self.constant_rows(index)
            assert const is not None
            if w.strides[0] == 0:  # w the same at every sample: (K, m) tables, not (N, K, m)
                return _constant_slopes(const, w[0], u, D, self.Phi @ np.abs(L).T)
            N = w.shape[0] - 1
            glo, ghi = (np.broadcast_to(a[None], (N, K, self.m)) for a in const)
            umax = self.Phi @ np.abs(L).T
        else:
            glo, ghi, umax = r.glo[:, index], r.ghi[:, index], r.umax
        gabs = np.maximum(np.abs(glo), np.abs(ghi))  # (N, K, m)
        with np.errstate(invalid="ignore"):
            simple = np.einsum("kim,km->ki", gabs, umax)
            drift = np.einsum("kim,km->ki", ghi - glo, umax)
        simple = np.where(np.isnan(simple), np.inf, simple)
        drift = np.where(np.isnan(drift), np.inf, drift)
        wu = np.einsum("jim,jm->ji", w, u)
        aw = np.abs(w)
        Va = np.einsum("kim,km->ki", aw[:-1], D) + drift
        Vb = np.einsum("kim,km->ki", aw[1:], D) + drift
        lo = np.maximum(-simple, np.maximum(wu[:-1] - Va, wu[1:] - Vb))
        hi = np.minimum(simple, np.minimum(wu[:-1] + Va, wu[1:] + Vb))
        return lo, hi

    def point_gains(self, r: Rates, points: Any, x: Array) -> Array:
        """The gains ``K`` (N, m) with ``|p'| <= sum_m K_m max|u_m|`` on each interval for a
        point: ``K_m = max||sum_i c_i G_im|| + sum_i max||dp/dq_i|| max|G_im|``, ``c_i`` the
        constant columns of ``dp/dq`` and the others enclosed over the motion's postures.

        Parameters
        ----------
        r : Rates
            The interval bounds (:meth:`rates`).
        points : PointFunctions
            The point ``p(q, x)``.
        x : ndarray, shape (p,)
            The static joints.

        Returns
        -------
        ndarray, shape (N, m)
            The gains.
        """
        key = id(points)
        rate = self._points.get(key)
        if rate is None:
            rate = self._points[key] = (points, _PointRate(self._model, self._Gs, points.jq))
        return rate[1](r, x)

    def point_speed(self, r: Rates, points: Any, x: Array) -> Array:
        """A bound on the speed ``|p'|`` (N,) of a point on each interval: the gains of
        :meth:`point_gains` with the controls' maxima."""
        with np.errstate(invalid="ignore"):
            out = np.einsum("km,km->k", self.point_gains(r, points, x), r.umax)
        return np.where(np.isnan(out), np.inf, out)

    def row_norms(self, r: Rates, rows: tuple[int, ...]) -> Array:
        """``max ||(G_im)_(i in rows)||`` over each interval's box (N, m), from the simplified
        norms (``||(cos theta, sin theta)|| = 1``), a bound."""
        enc = self._norms.get(rows)
        if enc is None:
            G = self._Gs
            enc = self._norms[rows] = Enclosure(list(self._model.q), [
                sp.sqrt(sp.trigsimp(sp.expand(sum(G[i, j] ** 2 for i in rows))))
                for j in range(self.m)])
        return enc.magnitude(r.lo, r.hi)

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
        """Per sample the back-off ``M`` (N+1, ...) (``lo``, ``hi`` (N, ...): each column at
        once) that keeps ``phi <= 0`` on both intervals
        beside it when ``phi <= -M`` at their ends: on an interval, ``hi (-lo) dt / (hi -
        lo)`` where ``phi`` may turn (``L dt / 2`` for ``-lo = hi = L``), 0 where it is
        monotone."""
        out = np.zeros((lo.shape[0] + 1, *lo.shape[1:]))
        if lo.shape[0] == 0:
            return out
        dt = self.dt.reshape(-1, *(1,) * (lo.ndim - 1))
        width = hi - lo
        turn = (lo < 0) & (hi > 0)
        finite = np.isfinite(width)
        with np.errstate(invalid="ignore"):
            M = np.where(turn, hi * (-lo) * dt / np.where(finite & (width > 0), width, 1.0),
                         0.0)
        M = np.where(turn & ~finite, np.inf, M)
        out[:-1] = M
        out[1:] = np.maximum(out[1:], M)
        return out

    def peak(self, phi: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
        """Per interval a bound on ``max phi`` (N,) from its end values and slope bounds (the
        lowest point where ``phi_a + hi (t - a)`` meets ``phi_b - lo (b - t)``), and the time
        of its larger end; ``phi`` (N, ...), ``lo``, ``hi`` (N-1, ...): each column at once."""
        t, dt = (x.reshape(-1, *(1,) * (phi.ndim - 1)) for x in (self.t, self.dt))
        if phi.shape[0] < 2:
            return phi.copy(), np.broadcast_to(t[:phi.shape[0]], phi.shape).copy()
        pa, pb = phi[:-1], phi[1:]
        width = hi - lo
        with np.errstate(invalid="ignore"):
            sstar = np.clip((pb - pa - lo * dt) / np.where(np.isfinite(width) & (width > 0),
                                                           width, 1.0), 0.0, dt)
        top = np.where(width > 0, pa + hi * sstar, np.maximum(pa, pb))
        top = np.maximum(top, np.maximum(pa, pb))
        top = np.where(np.isfinite(width) | (hi <= 0), top, np.inf)
        at = np.where(pa >= pb, t[:-1], t[1:])
        return top, at


def _constant_slopes(const: tuple[Array, Array], w0: Array, u: Array, D: Array, umax: Array
                     ) -> tuple[Array, Array]:
    """:meth:`Speed.states_slopes` of states whose rows of ``G`` are constant (a driven
    joint, ``q_j' = u_k``; their enclosures ``const`` (K, m)) and ``w0`` (K, m) the same at
    every sample: the sums over the controls as products of the (K, m) tables with the
    controls' (N, m), not sums over the (N, K, m) tables they would be broadcast to."""
    glo, ghi = const
    with np.errstate(invalid="ignore"):
        simple = umax @ np.maximum(np.abs(glo), np.abs(ghi)).T
        drift = umax @ (ghi - glo).T
    simple = np.where(np.isnan(simple), np.inf, simple)
    drift = np.where(np.isnan(drift), np.inf, drift)
    wu = u @ w0.T
    V = D @ np.abs(w0).T + drift
    lo = np.maximum(-simple, np.maximum(wu[:-1] - V, wu[1:] - V))
    hi = np.minimum(simple, np.minimum(wu[:-1] + V, wu[1:] + V))
    return lo, hi
