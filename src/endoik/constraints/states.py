"""Rows of functions of the motion ``phi(q(t_j), x) <= 0`` on the fine check grid: the family
that state bounds, joint limits on driven joints and obstacles make.

The between-sample margin is a bound for a state (:func:`state_function`, through
:meth:`Speed.state_slopes`) and for the distance of a point from a centre
(:func:`~endoik.constraints.points.distance_function`, through :meth:`Speed.point_speed`); a
function without either structure gets the estimate of :meth:`Speed.slopes`, and its label says
so (:data:`ESTIMATE`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints.base import Family, Motion, Rows, kept_along
from endoik.constraints.speed import Speed

__all__ = ["ESTIMATE", "MARGIN_CAP", "MotionFunctions", "state_function"]

Array = NDArray[np.float64]

#: Appended to the label of a function whose between-sample margin is an estimate.
ESTIMATE = " (between samples: an estimate, not a bound)"
#: The largest between-sample margin a row asks for (an interval whose speed has no finite
#: bound asks for this, which no row can meet).
MARGIN_CAP = 1e6


class MotionFunctions(Family):
    """Rows of functions of the motion ``phi(q(t_j), x) <= 0`` on the fine check grid, with
    gradients ``[dphi/dq S_j, dphi/dx]`` and the between-sample margin ``L dt / 2`` of
    :class:`Speed` (a bound on how far ``phi`` rises between two samples).

    Parameters
    ----------
    owner : int
        The index of the constraint in the bound list.
    s : int
        The number of unknowns ``c``.
    mb : int
        The number of control coefficients ``m b`` (the first columns of ``c``).
    items : list of (str, callable)
        Per component its label and ``fn(q (N, n), x) -> (phi (N,), dphi/dq (N, n),
        dphi/dx (N, p))``.
    speed : Speed, optional
        The speed bounds on the check grid (None: no between-sample margin, a model without
        postures).
    """

    needs_motion = True
    directional = True

    def __init__(self, owner: int, s: int, mb: int, items: list[tuple[str, Any]],
                 speed: Speed | None = None) -> None:
        # items: (label, evaluator(q (N, n), x) -> (phi (N,), dphi/dq (N, n), dphi/dx (N, p)))
        self.owner = owner
        self.s, self.mb = s, mb
        self.items = items
        self.speed = speed
        bounded = speed is not None and speed.bounded
        self.estimated = [not (bounded and (hasattr(fn, "state") or hasattr(fn, "point")))
                          and speed is not None for _, fn in items]
        self.labels = [label + (ESTIMATE if est else "") for (label, _), est in
                       zip(items, self.estimated, strict=True)]

    def _eval(self, mo: Motion) -> list[tuple[Array, Array, Array, tuple[Array, Array]]]:
        """Per item ``(phi, dphi/dq, dphi/dx, (lo, hi))``, the bounds on ``dphi/dt`` per
        interval (:meth:`Speed.slopes`); the states' bounds all at once."""
        key = ("eval", id(self))
        if key in mo.cache:
            return mo.cache[key]
        values = [fn(mo.q, mo.x) for _, fn in self.items]
        N = mo.q.shape[0]
        flat = (np.zeros(max(N - 1, 0)), np.zeros(max(N - 1, 0)))
        slopes: list[tuple[Array, Array]] = [flat] * len(self.items)
        if self.speed is not None and N > 1 and mo.q.shape[1]:
            states = [k for k, ((_, fn), est) in enumerate(zip(self.items, self.estimated,
                                                                strict=True))
                      if not est and hasattr(fn, "state") and not hasattr(fn, "point")]
            if states:
                lo, hi = self._states_slopes(mo, [self.items[k][1].state for k in states])
                for i, k in enumerate(states):
                    slopes[k] = (lo[:, i], hi[:, i])
            for k, ((_, fn), est) in enumerate(zip(self.items, self.estimated, strict=True)):
                if k not in states:
                    slopes[k] = self._slopes(mo, fn, est, values[k][1])
        out = [(phi, dq, dx, L) for (phi, dq, dx), L in zip(values, slopes, strict=True)]
        mo.cache[key] = out
        return out

    def _gq(self, mo: Motion) -> Array:
        """``G(q_j)`` at the samples (kept with the motion)."""
        assert self.speed is not None
        Gq = mo.cache.get("G")
        if Gq is None:
            Gq = mo.cache["G"] = self.speed.G(mo.q)
        return Gq

    def _states_slopes(self, mo: Motion, states: list[tuple[int, float]]
                       ) -> tuple[Array, Array]:
        """The bounds on ``dphi/dt`` (N, K) of K states ``phi = sign q_index + const``
        (:meth:`Speed.states_slopes`)."""
        speed = self.speed
        assert speed is not None
        index = np.array([i for i, _ in states], dtype=np.int64)
        sign = np.array([sg for _, sg in states], dtype=np.float64)
        if speed.constant_rows(index) is not None:
            # rows of G that are constant (a driven arm joint): no box of postures needed
            G0 = speed.G(mo.q[:1])[0, index, :]
            w = np.broadcast_to(sign[None, :, None] * G0[None], (mo.q.shape[0], *G0.shape))
            return speed.states_slopes(None, index, w, mo.lam)
        w = sign[None, :, None] * self._gq(mo)[:, index, :]
        return speed.states_slopes(self._rates(mo), index, w, mo.lam)

    def _slopes(self, mo: Motion, fn: Any, est: bool, dq: Array) -> tuple[Array, Array]:
        """The bounds on ``dphi/dt`` per interval for one item (an estimate where ``est``)."""
        speed = self.speed
        assert speed is not None
        if not est and hasattr(fn, "point"):
            rates = self._rates(mo)
            L = speed.point_speed(rates, fn.point, mo.x)
            return -L, L
        w = np.einsum("ja,jam->jm", dq, self._gq(mo))
        if est:
            return speed.slopes(w, mo.lam)
        index, sign = fn.state
        return speed.state_slopes(self._rates(mo), index, sign, w, mo.lam)

    def _rates(self, mo: Motion) -> Any:
        """The speed's interval bounds at this motion (kept with it)."""
        speed = self.speed
        assert speed is not None
        key = ("rates", id(speed))
        if key not in mo.cache:
            mo.cache[key] = speed.rates(mo.q, mo.lam)
        return mo.cache[key]

    def _full(self, mo: Motion) -> list[tuple[Array, Any, Array, Array]]:
        """Per item ``(phi, G, margin, ||G||)`` on the whole check grid, kept with ``mo``;
        ``G(rows)`` gives the gradients of the rows asked for (a state's are ``sign S_j``
        rows of the sensitivities, made only for the rows kept)."""
        key = id(self)
        if key in mo.cache:
            return mo.cache[key]
        N = mo.t.size
        out = []
        ev = self._eval(mo)
        if self.speed is not None and ev and ev[0][3][0].size:  # every item's at once
            margins = np.minimum(self.speed.margin(np.stack([L[0] for *_, L in ev], axis=1),
                                                   np.stack([L[1] for *_, L in ev], axis=1)),
                                 MARGIN_CAP).T
        else:
            margins = np.zeros((len(ev), N))
        for (_, fn), (phi, dq, dx, _), margin in zip(self.items, ev, margins, strict=True):
            if mo.S is not None and self.mb and hasattr(fn, "state") and not np.any(dx):
                index, sign = fn.state
                out.append((phi, self._state_gradient(mo, index, sign, dx), margin,
                            self._sensitivity_norms(mo)[:, index]))
                continue
            G = np.empty((N, self.s))
            if mo.S is not None and self.mb:
                # only the postures phi depends on (one for a joint limit): the same sum
                cols = np.flatnonzero(np.any(dq != 0.0, axis=0))
                G[:, :self.mb] = np.einsum("ja,jac->jc", dq[:, cols], mo.S[:, cols, :])
            else:
                G[:, :self.mb] = 0.0
            G[:, self.mb:] = dx
            out.append((phi, G.__getitem__, margin, np.sqrt(np.einsum("jc,jc->j", G, G))))
        mo.cache[key] = out
        return out

    def _state_gradient(self, mo: Motion, index: int, sign: float, dx: Array) -> Any:
        """``G(rows)`` of a state ``sign q_index``: ``[sign S_j[index], dphi/dx]``."""
        S = mo.S
        assert S is not None

        def rows(keep: NDArray[np.int64]) -> Array:
            G = np.empty((keep.size, self.s))
            G[:, :self.mb] = sign * S[keep, index, :]
            G[:, self.mb:] = dx[keep]
            return G
        return rows

    def _sensitivity_norms(self, mo: Motion) -> Array:
        """``||S_j[i]||`` (N, n), the norm of every posture's sensitivity row (kept)."""
        key = ("S norms", id(self))
        if key not in mo.cache:
            S = mo.S
            assert S is not None
            mo.cache[key] = np.sqrt(np.einsum("jic,jic->ji", S, S))
        return mo.cache[key]

    def rows(self, mo: Motion, comp0: int, radius: float, along: Array | None = None,
             floor: float = 0.0) -> Rows:
        """The rows a step of length ``radius`` could violate; with ``along``, the rows the
        step ``along`` violates to first order (``g + margin + dg/dc . along > 0``, the
        gradients' product computed exactly, a state's from its sensitivity row) and those
        within ``floor`` of their bound."""
        parts_g, parts_G, parts_m, parts_c, parts_t = [], [], [], [], []
        for k, (phi, G, margin, norm) in enumerate(self._full(mo)):
            if along is not None:
                keep = np.nonzero(kept_along(phi + margin, self._change(mo, k, G, along),
                                             floor))[0]
            else:
                reach = radius * norm if math.isfinite(radius) else \
                    np.where(norm > 0, np.inf, 0.0)
                keep = np.nonzero(phi + margin > -reach - 1e-12)[0]
            parts_g.append(phi[keep])
            parts_G.append(G(keep))
            parts_m.append(margin[keep])
            parts_c.append(np.full(keep.size, comp0 + k))
            parts_t.append(mo.t[keep])
        return Rows(np.concatenate(parts_g), np.vstack(parts_G), np.concatenate(parts_m),
                    np.concatenate(parts_c).astype(np.int64), np.concatenate(parts_t))

    def _change(self, mo: Motion, k: int, G: Any, d: Array) -> Array:
        """``dg/dc . d`` (N,) of item ``k``'s rows at every sample: a state's ``sign S_j[index]
        . d`` (its rows' gradients are made only for the rows kept), another's ``G d``."""
        fn = self.items[k][1]
        full = getattr(G, "__self__", None)
        if isinstance(full, np.ndarray):
            return full @ d
        index, sign = fn.state
        S = mo.S
        assert S is not None
        return sign * (S[:, index, :] @ d[:self.mb])

    def values(self, mo: Motion) -> tuple[Array, Array]:
        """Per item the bound on ``max phi`` along the motion (between samples too) and the
        time of the worst interval's larger end."""
        ev = self._eval(mo)
        if not ev:
            return np.zeros(0), np.zeros(0)
        phi = np.stack([e[0] for e in ev], axis=1)  # (N, K): every item's at once
        if self.speed is not None and phi.shape[0] > 1:
            top, when = self.speed.peak(phi, np.stack([e[3][0] for e in ev], axis=1),
                                        np.stack([e[3][1] for e in ev], axis=1))
        else:
            top, when = phi, np.broadcast_to(mo.t[:phi.shape[0], None], phi.shape)
        j = np.argmax(top, axis=0)
        k = np.arange(phi.shape[1])
        return top[j, k].copy(), when[j, k].copy()


def state_function(index: int, sign: float, bound: float, n: int, p: int) -> Any:
    """``phi = sign (q_index - bound)`` and its derivatives, as a function of the motion.

    Parameters
    ----------
    index : int
        The posture component.
    sign : float
        +1 for an upper bound, -1 for a lower one.
    bound : float
        The bound.
    n, p : int
        The numbers of postures and of static joints.

    Returns
    -------
    callable
        ``fn(q (N, n), x) -> (phi (N,), dphi/dq (N, n), dphi/dx (N, p))``, with
        ``fn.linear = (index, sign, bound)`` (a bound on one posture, which
        :mod:`endoik.constraints.linear` recognises).
    """
    def fn(q: Array, x: Array) -> tuple[Array, Array, Array]:
        N = q.shape[0]
        dq = np.zeros((N, n))
        dq[:, index] = sign
        return sign * (q[:, index] - bound), dq, np.zeros((N, p))
    fn.linear = (index, sign, bound)  # type: ignore[attr-defined]
    fn.state = (index, sign)  # type: ignore[attr-defined]
    return fn

