"""Rows of functions of the motion ``phi(q(t_j), x) <= 0`` on the fine check grid: the family
that state bounds, joint limits on driven joints and obstacles make.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints.base import Family, Motion, Rows
from endoik.constraints.speed import Speed

__all__ = ["MotionFunctions", "state_function"]

Array = NDArray[np.float64]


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

    def __init__(self, owner: int, s: int, mb: int, items: list[tuple[str, Any]],
                 speed: Speed | None = None) -> None:
        # items: (label, evaluator(q (N, n), x) -> (phi (N,), dphi/dq (N, n), dphi/dx (N, p)))
        self.owner = owner
        self.s, self.mb = s, mb
        self.items = items
        self.labels = [label for label, _ in items]
        self.speed = speed

    def _eval(self, mo: Motion) -> list[tuple[Array, Array, Array, tuple[Array, Array]]]:
        """Per item ``(phi, dphi/dq, dphi/dx, (lo, hi))``, the bounds on ``dphi/dt`` per
        interval (:meth:`Speed.slopes`)."""
        key = ("eval", id(self))
        if key in mo.cache:
            return mo.cache[key]
        out = []
        Gq = None
        for _, fn in self.items:
            phi, dq, dx = fn(mo.q, mo.x)
            if self.speed is not None and phi.size > 1 and mo.q.shape[1]:
                if Gq is None:
                    Gq = mo.cache.get("G")
                    if Gq is None:
                        Gq = mo.cache["G"] = self.speed.G(mo.q)
                L = self.speed.slopes(np.einsum("ja,jam->jm", dq, Gq), mo.lam)
            else:
                L = (np.zeros(max(phi.size - 1, 0)), np.zeros(max(phi.size - 1, 0)))
            out.append((phi, dq, dx, L))
        mo.cache[key] = out
        return out

    def _full(self, mo: Motion) -> list[tuple[Array, Array, Array, Array]]:
        """Per item ``(phi, G, margin, ||G||)`` on the whole check grid, kept with ``mo``."""
        key = id(self)
        if key in mo.cache:
            return mo.cache[key]
        N = mo.t.size
        out = []
        for phi, dq, dx, L in self._eval(mo):
            G = np.empty((N, self.s))
            if mo.S is not None and self.mb:
                # only the postures phi depends on (one for a joint limit): the same sum
                cols = np.flatnonzero(np.any(dq != 0.0, axis=0))
                G[:, :self.mb] = np.einsum("ja,jac->jc", dq[:, cols], mo.S[:, cols, :])
            else:
                G[:, :self.mb] = 0.0
            G[:, self.mb:] = dx
            margin = self.speed.margin(*L) if self.speed is not None and L[0].size else \
                np.zeros(N)
            out.append((phi, G, margin, np.sqrt(np.einsum("jc,jc->j", G, G))))
        mo.cache[key] = out
        return out

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        parts_g, parts_G, parts_m, parts_c, parts_t = [], [], [], [], []
        for k, (phi, G, margin, norm) in enumerate(self._full(mo)):
            keep = np.nonzero(phi + margin > -radius * norm - 1e-12)[0]
            parts_g.append(phi[keep])
            parts_G.append(G[keep])
            parts_m.append(margin[keep])
            parts_c.append(np.full(keep.size, comp0 + k))
            parts_t.append(mo.t[keep])
        return Rows(np.concatenate(parts_g), np.vstack(parts_G), np.concatenate(parts_m),
                    np.concatenate(parts_c).astype(np.int64), np.concatenate(parts_t))

    def values(self, mo: Motion) -> tuple[Array, Array]:
        """Per item the bound on ``max phi`` along the motion (between samples too) and the
        time of the worst interval's larger end."""
        out, at = [], []
        for phi, _, _, L in self._eval(mo):
            if self.speed is not None and phi.size > 1:
                top, when = self.speed.peak(phi, *L)
            else:
                top, when = phi, mo.t[:phi.size]
            j = int(np.argmax(top))
            out.append(top[j])
            at.append(when[j])
        return np.array(out), np.array(at)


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
    return fn

