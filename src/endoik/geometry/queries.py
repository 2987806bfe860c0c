"""coal's distance queries of pairs of bodies at the samples of a motion.

:class:`PairQueries` keeps one ``coal.ComputeDistance`` functor per pair (it keeps the pair's
solver set up) and fills, for the entries ``(sample, pair)`` asked for, the signed distance, the
witness points on the two bodies and the unit normal from the first to the second; the robot
bodies' transforms are set in place for each query (setting one costs a fifth of making one).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["PairQueries"]

Array = NDArray[np.float64]


class PairQueries:
    """coal's distances of the pairs ``(a, b, self)`` (a robot body and a world body, or two
    robot bodies where ``self``), at the bodies' poses.

    Parameters
    ----------
    coal : module
        coal.
    shapes, world : sequence
        The robot bodies' and the world bodies' coal shapes.
    world_T : sequence
        The world bodies' coal transforms.
    pairs : sequence of (int, int, bool)
        The pairs.
    req : coal.DistanceRequest
        The request (its tolerances).
    """

    def __init__(self, coal: Any, shapes: Sequence[Any], world: Sequence[Any],
                 world_T: Sequence[Any], pairs: Sequence[tuple[int, int, bool]],
                 req: Any) -> None:
        self._coal = coal
        self.req = req
        self.res = coal.DistanceResult()
        self.world_T = list(world_T)
        self.functors = [coal.ComputeDistance(shapes[a], shapes[b] if sf else world[b])
                         for a, b, sf in pairs]
        self.pa = [p[0] for p in pairs]
        self.pb = [p[1] for p in pairs]
        self.pself = [p[2] for p in pairs]

    def fill(self, st: dict[str, Any], ns: NDArray[np.int64], ks: NDArray[np.int64]) -> None:
        """The entries ``(ns, ks)`` of ``st``'s ``D``, ``W1``, ``W2`` and ``NRM`` (N, P, ...)
        not yet computed (``D`` NaN), the bodies posed by ``st["poses"]``."""
        D = st["D"]
        todo = np.nonzero(np.isnan(D[ns, ks]))[0]
        if not todo.size:
            return
        W1, W2, NRM = st["W1"], st["W2"], st["NRM"]
        res, req, cds = self.res, self.req, self.functors
        R, p = st["poses"].R, st["poses"].p
        T1, T2 = self._coal.Transform3s(), self._coal.Transform3s()
        world_T, pa, pb, pself = self.world_T, self.pa, self.pb, self.pself
        for n, k in zip(ns[todo].tolist(), ks[todo].tolist(), strict=True):
            a, b = pa[k], pb[k]
            T1.setTransform(R[n, a], p[n, a])
            if pself[k]:
                T2.setTransform(R[n, b], p[n, b])
                other = T2
            else:
                other = world_T[b]
            res.clear()
            D[n, k] = cds[k](T1, other, req, res)
            W1[n, k] = res.getNearestPoint1()
            W2[n, k] = res.getNearestPoint2()
            NRM[n, k] = res.normal

    def every(self, R: Array, p: Array) -> Array:
        """The distance (N, P) of every pair at every pose ``R`` (N, B, 3, 3), ``p`` (N, B,
        3) of the robot bodies."""
        N, P = R.shape[0], len(self.functors)
        D = np.empty((N, P))
        req, res = self.req, self.res
        T = self._coal.Transform3s
        for n in range(N):
            own = [T(np.ascontiguousarray(R[n, b]), np.ascontiguousarray(p[n, b]))
                   for b in range(R.shape[1])]
            for k in range(P):
                res.clear()
                D[n, k] = self.functors[k](own[self.pa[k]], own[self.pb[k]] if self.pself[k]
                                           else self.world_T[self.pb[k]], req, res)
        return D
