"""The poses of a robot's collision bodies at many postures, with what the collision rows
need: the point Jacobians ``dp/dz`` of points fixed to the bodies with respect to the
generalised coordinates ``z = (x, y, heading, joints)``, and per body a bound on the speed of
its points per unit control (:meth:`Poses.speed_gains`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from endoik.geometry.robot import RobotGeometry

__all__ = ["Poses", "through_samples"]

Array = NDArray[np.float64]


@dataclass
class Poses:
    """Bodies' poses at N postures, with what the point Jacobians need.

    Parameters
    ----------
    R : ndarray, shape (N, B, 3, 3)
        The bodies' orientations in the world.
    p : ndarray, shape (N, B, 3)
        Their positions.
    base : ndarray, shape (N, 3), or None
        The platform's point (None without a platform).
    axes, origins : ndarray, shape (N, p, 3)
        The joints' world axes and origins.
    geometry : RobotGeometry
        The geometry posed.
    """

    R: Array
    p: Array
    base: Array | None
    axes: Array
    origins: Array
    geometry: RobotGeometry
    _revolute: NDArray[np.bool_] = field(init=False)
    _frames: NDArray[np.int64] = field(init=False)
    _centres: Array | None = field(init=False, default=None)
    _jacobians: tuple[Array, Array] | None = field(init=False, default=None)
    _norms: Array | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        self._revolute = np.array([kd != "prismatic" for kd in self.geometry.kinds], dtype=bool)
        self._frames = np.array([b.frame for b in self.geometry.bodies], dtype=np.int64)

    def point_jacobian(self, j: int, body: int, w: Array) -> tuple[Array, Array]:
        """``dp/dz`` (3, nz) of the point at world position ``w`` (3,) fixed to ``body`` at
        sample ``j``, and the body's angular-velocity Jacobian (3, nz)."""
        geo = self.geometry
        k = geo.bodies[body].frame
        nz = geo.nz
        Jv = np.zeros((3, nz))
        Jw = np.zeros((3, nz))
        o = 0
        if self.base is not None:
            Jv[0, 0] = 1.0
            Jv[1, 1] = 1.0
            r = w - self.base[j]
            Jv[0, 2], Jv[1, 2] = -r[1], r[0]
            Jw[2, 2] = 1.0
            o = 3
        if k:
            a = self.axes[j, :k]
            r = w[None, :] - self.origins[j, :k]
            cross = a[:, [1, 2, 0]] * r[:, [2, 0, 1]] - a[:, [2, 0, 1]] * r[:, [1, 2, 0]]
            rev = self._revolute[:k]
            Jv[:, o:o + k] = np.where(rev[None, :], cross.T, a.T)
            Jw[:, o:o + k] = np.where(rev[None, :], a.T, 0.0)
        return Jv, Jw

    def point_jacobians(self, js: NDArray[np.int64], bodies: NDArray[np.int64],
                        ws: Array) -> Array:
        """``dp/dz`` (C, 3, nz) of C points at world positions ``ws`` (C, 3), each fixed to
        ``bodies[c]`` at sample ``js[c]`` (:meth:`point_jacobian`, many at once)."""
        geo = self.geometry
        C = js.size
        Jv = np.zeros((C, 3, geo.nz))
        o = 0
        if self.base is not None:
            Jv[:, 0, 0] = 1.0
            Jv[:, 1, 1] = 1.0
            r = ws - self.base[js]
            Jv[:, 0, 2], Jv[:, 1, 2] = -r[:, 1], r[:, 0]
            o = 3
        p = len(geo.joints)
        if p:
            a = self.axes[js]  # (C, p, 3)
            r = ws[:, None, :] - self.origins[js]
            active = np.arange(p)[None, :] < self._frames[bodies][:, None]
            rev, pri = active & self._revolute[None, :], active & ~self._revolute[None, :]
            for i, (u, v) in enumerate(((1, 2), (2, 0), (0, 1))):  # a x r, component i
                cross = a[..., u] * r[..., v] - a[..., v] * r[..., u]
                Jv[:, i, o:] = np.where(rev, cross, np.where(pri, a[..., i], 0.0))
        return Jv

    def speed_gains(self, Gz: Array) -> Array:
        """Per sample and body, ``||J_v(c) Gz||_2 + r ||J_w Gz||_2`` (N, B), spectral norms: a
        bound on ``||n' J_v(w) Gz||`` for any unit ``n`` and any point ``w`` of the body
        (``J_v(w) = J_v(c) - [w - c]_x J_w``), with ``c`` and ``r`` the body's bounding
        sphere; ``Gz`` (N, nz, m) is ``dz/dt`` per unit control. The norms are taken through
        the Gram matrix ``Gz Gz'`` (nz, nz) of each sample."""
        N, B = self.p.shape[:2]
        nz = self.geometry.nz
        W = np.matmul(Gz, Gz.transpose(0, 2, 1))  # (N, nz, nz)
        Jv, Jw = (J.reshape(N * B, 3, nz) for J in self._centre_jacobians())
        return (_spectral(Jv, W) + np.tile(self.geometry.radii, N) * _spectral(Jw, W)).reshape(
            N, B)

    def _centre_jacobians(self) -> tuple[Array, Array]:
        """``dp/dz`` at the bodies' sphere centres and their angular-velocity Jacobians, each
        (N, B, 3, nz), computed once."""
        if self._jacobians is None:
            N, B = self.p.shape[:2]
            nz = self.geometry.nz
            js = np.repeat(np.arange(N, dtype=np.int64), B)
            bodies = np.tile(np.arange(B, dtype=np.int64), N)
            Jv = self.point_jacobians(js, bodies, self.centres().reshape(N * B, 3))
            Jw = self._turns(js, bodies, np.ones((N * B, nz), dtype=bool))
            self._jacobians = (Jv.reshape(N, B, 3, nz), Jw.reshape(N, B, 3, nz))
        return self._jacobians

    def pair_speed_gains(self, Gz: Array, first: NDArray[np.int64],
                         second: NDArray[np.int64]) -> Array:
        """A bound (N, C) on ``||(J_v(w_1) - J_v(w_2))_own Gz_j||_2`` over the points ``w_i``
        of the bounding spheres of two bodies ``(first, second)`` (C,) of the same robot at
        every sample ``j``, ``_own`` the columns of ``z`` that are not
        :meth:`shared_columns`: how fast the two can move relative to each other other than
        as one rigid whole.

        The shared columns (the platform's, the joints before both frames) move the two
        bodies as one rigid whole, which leaves their distance unchanged (its derivative
        along them is 0, :meth:`shared_columns`); the joints between the two frames move only
        the body farther along the chain, at most :meth:`speed_gains` of those joints alone
        (spectral norms, as there). The bound depends on the pair only through that body and
        the nearer frame, so it is evaluated once per such combination."""
        geo = self.geometry
        N, nz = Gz.shape[0], geo.nz
        if not geo.joints or not first.size:
            return np.zeros((N, first.size))
        o = 3 if self.base is not None else 0
        frames = self._frames
        near = np.minimum(frames[first], frames[second])
        far = np.where(frames[second] >= frames[first], second, first)
        combos, which = np.unique(np.stack([far, near], axis=1), axis=0, return_inverse=True)
        U = combos.shape[0]
        Jv, Jw = self._centre_jacobians()  # at the farther bodies' centres
        k = np.arange(nz)[None, :] - o  # the joint of each column (negative: the platform)
        only = (k >= combos[:, 1, None]) & (k < frames[combos[:, 0]][:, None])  # (U, nz)
        Jv = (Jv[:, combos[:, 0]] * only[None, :, None, :]).reshape(N * U, 3, nz)
        Jw = (Jw[:, combos[:, 0]] * only[None, :, None, :]).reshape(N * U, 3, nz)
        W = np.matmul(Gz, Gz.transpose(0, 2, 1))  # (N, nz, nz)
        gains = _spectral(Jv, W) + np.tile(geo.radii[combos[:, 0]], N) * _spectral(Jw, W)
        return gains.reshape(N, U)[:, which.reshape(-1)]

    def displacement_gains(self, dz: Array, first: NDArray[np.int64] | None = None,
                           second: NDArray[np.int64] | None = None
                           ) -> tuple[Array, Array]:
        """Per sample and body, ``||J_v(c) dz||_2 + r ||J_w dz||_2`` (N, B): a bound on
        ``|n' J_v(w) dz|`` for any unit ``n`` and any point ``w`` of the body's bounding
        sphere (centre ``c``, radius ``r``; ``J_v(w) = J_v(c) - [w - c]_x J_w``), for the
        change ``dz`` (N, nz) of the generalised coordinates at each sample: what
        :meth:`speed_gains` bounds for every direction, for one. With two bodies of the same
        robot per pair (``first``, ``second``, (C,)), also a bound (N, C) on ``|n' (J_v(w_1)
        - J_v(w_2))_own dz|``, ``_own`` the columns that are not :meth:`shared_columns`
        (:meth:`pair_speed_gains` for one change): along them only the body farther along
        the chain moves, so it is that body's bound for those columns, the joints from the
        nearer body's frame on, here summed column by column (:meth:`_column_norms`).

        Parameters
        ----------
        dz : ndarray, shape (N, nz)
            The change of ``z`` at each sample.
        first, second : ndarray of int, shape (C,), optional
            The two bodies of each pair.

        Returns
        -------
        (ndarray, ndarray)
            The bodies' bounds (N, B) and the pairs' (N, C) (none without pairs).
        """
        Jv, Jw = self._centre_jacobians()
        rr = self.geometry.radii
        gain = np.linalg.norm(np.einsum("nbiz,nz->nbi", Jv, dz), axis=2) + rr[None, :] * \
            np.linalg.norm(np.einsum("nbiz,nz->nbi", Jw, dz), axis=2)
        if first is None or second is None or not first.size or not self.geometry.joints:
            return gain, np.zeros((dz.shape[0], 0 if first is None else first.size))
        o = 3 if self.base is not None else 0
        frames = self._frames
        near = np.minimum(frames[first], frames[second])
        far = np.where(frames[second] >= frames[first], second, first)
        col = o + near  # the first own column (past the last: no own column, 0)
        # by the triangle inequality over the columns: each column's norms times |dz|, summed
        # from each column on (N, B, nz)
        per = self._column_norms() * np.abs(dz)[:, None, :]
        tail = np.cumsum(per[:, :, ::-1], axis=2)[:, :, ::-1]
        inside = col < dz.shape[1]
        return gain, np.where(inside[None, :], tail[:, far, np.minimum(col, dz.shape[1] - 1)],
                              0.0)

    def _column_norms(self) -> Array:
        """Per sample, body and column of ``z``, ``||J_v(c)_k|| + r ||J_w,k||`` (N, B, nz)
        at the bodies' sphere centres, computed once."""
        if self._norms is None:
            Jv, Jw = self._centre_jacobians()
            self._norms = np.linalg.norm(Jv, axis=2) + self.geometry.radii[None, :, None] * \
                np.linalg.norm(Jw, axis=2)
        return self._norms

    def shared_columns(self, first: NDArray[np.int64], second: NDArray[np.int64]
                       ) -> NDArray[np.bool_]:
        """The columns (C, nz) of ``z`` that move the bodies ``first`` and ``second`` (C,) as
        one rigid whole: the platform's ``(x, y, heading)`` and the joints before both
        bodies' frames. Their distance does not change along them: with the witness points
        ``w_1 - w_2`` along the normal ``n``, ``n . (omega x (w_1 - w_2)) = 0`` for a common
        rotation and ``n . (v - v) = 0`` for a common translation.

        Parameters
        ----------
        first, second : ndarray of int, shape (C,)
            The two bodies of each pair.

        Returns
        -------
        ndarray of bool, shape (C, nz)
            True where a column moves both bodies alike.
        """
        o = 3 if self.base is not None else 0
        near = np.minimum(self._frames[first], self._frames[second])
        k = np.arange(self.geometry.nz)[None, :] - o
        return k < near[:, None]

    def _turns(self, js: NDArray[np.int64], bodies: NDArray[np.int64],
               cols: NDArray[np.bool_]) -> Array:
        """The angular-velocity Jacobians (C, 3, nz) of ``bodies`` at samples ``js``, only
        the columns ``cols`` (C, nz) kept."""
        geo = self.geometry
        Jw = np.zeros((js.size, 3, geo.nz))
        o = 0
        if self.base is not None:
            Jw[:, 2, 2] = 1.0
            o = 3
        p = len(geo.joints)
        if p:
            frames = np.array([b.frame for b in geo.bodies], dtype=np.int64)[bodies]
            turns = (np.arange(p)[None, :] < frames[:, None]) & self._revolute[None, :]
            Jw[:, :, o:] = (self.axes[js] * turns[..., None]).transpose(0, 2, 1)
        return Jw * cols[:, None, :]

    def centres(self) -> Array:
        """The bodies' bounding-sphere centres in the world (N, B, 3) (from the shapes'),
        computed once."""
        if self._centres is None:
            self._centres = self.p + np.einsum("nbij,bj->nbi", self.R,
                                               self.geometry.shape_centres)
        return self._centres


def _spectral(Jz: Array, W: Array) -> Array:
    """``||J_c Gz||_2`` (C,) for Jacobians ``J`` (C, 3, nz) at samples grouped N to a row of
    ``W = Gz Gz'`` (N, nz, nz), C = N K in sample order: the largest eigenvalue of ``J W J'``
    (3, 3), its six entries taken as sums over the columns."""
    N, nz = W.shape[0], W.shape[1]
    M = np.matmul(Jz.reshape(N, -1, nz), W).reshape(Jz.shape)
    g = {(a, b): np.einsum("ci,ci->c", M[:, a], Jz[:, b]) for a, b in
         ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))}
    return _top(g)


#: The allowance on a largest eigenvalue for its rounding, relative to the matrix's trace.
ROUNDING = 1e-9


def _top(gram: dict[tuple[int, int], Array]) -> Array:
    """The square root of the largest eigenvalue of each symmetric positive semidefinite
    Gram matrix (C of them, given by the entries ``gram[a, b]`` (C,), ``a <= b``), raised by
    :data:`ROUNDING` times the trace so that it bounds the norm it stands for (and at most
    the root of the trace, the Frobenius norm, so raised).

    The eigenvalue is the trigonometric solution of the characteristic cubic (Smith, 1961:
    ``q + 2 p cos(acos(det(B) / 2) / 3)`` with ``q = tr A / 3``, ``B = (A - q I) / p``),
    evaluated for all C at once."""
    a00, a11, a22 = gram[0, 0], gram[1, 1], gram[2, 2]
    a01, a02, a12 = gram[0, 1], gram[0, 2], gram[1, 2]
    tr = np.maximum(a00 + a11 + a22, 0.0)
    q = tr / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 +
                                                              a12 * a12)) / 6.0)
    det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + \
        a02 * (a01 * a12 - b11 * a02)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.clip(det / (2.0 * p ** 3), -1.0, 1.0)
    lam = q + 2.0 * p * np.cos(np.arccos(np.where(p > 0, r, 1.0)) / 3.0)
    return np.sqrt(np.minimum(np.maximum(lam, 0.0) + ROUNDING * tr, (1.0 + ROUNDING) * tr))


def through_samples(nJ: Array, Z: Array, js: NDArray[np.int64]) -> Array:
    """``nJ_c Z_(js_c)`` for rows at samples: one product per sample (the rows grouped by
    their sample), not a copy of ``Z`` per row.

    Parameters
    ----------
    nJ : ndarray, shape (C, nz)
        The rows (a normal times a point Jacobian ``dp/dz``).
    Z : ndarray, shape (N, nz, s)
        ``dz/dc`` at the samples.
    js : ndarray of int, shape (C,)
        The sample of each row.

    Returns
    -------
    ndarray, shape (C, s)
        The rows through ``dz/dc``.
    """
    order = np.argsort(js, kind="stable")
    sj = js[order]
    out = np.empty((js.size, Z.shape[2]))
    if not js.size:
        return out
    cuts = np.flatnonzero(np.diff(sj)) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [js.size]])
    for lo, hi in zip(starts.tolist(), ends.tolist(), strict=True):
        rows = order[lo:hi]
        out[rows] = nJ[rows] @ Z[sj[lo]]
    return out
