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

    def __post_init__(self) -> None:
        self._revolute = np.array([kd != "prismatic" for kd in self.geometry.kinds], dtype=bool)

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
            frames = np.array([b.frame for b in geo.bodies], dtype=np.int64)[bodies]
            a = self.axes[js]  # (C, p, 3)
            r = ws[:, None, :] - self.origins[js]
            cross = a[..., [1, 2, 0]] * r[..., [2, 0, 1]] - a[..., [2, 0, 1]] * r[..., [1, 2, 0]]
            active = np.arange(p)[None, :] < frames[:, None]
            cols = np.where(self._revolute[None, :, None], cross, a) * active[..., None]
            Jv[:, :, o:] = cols.transpose(0, 2, 1)
        return Jv

    def speed_gains(self, Gz: Array) -> Array:
        """Per sample and body, ``||J_v(c) Gz||_F + r ||J_w Gz||_F`` (N, B): a bound on the
        speed of any point of the body per unit ``||u||``, with ``c`` and ``r`` the body's
        bounding sphere; ``Gz`` (N, nz, m) is ``dz/dt`` per unit control. The norms are
        taken through the Gram matrix ``Gz Gz'`` (nz, nz) of each sample."""
        N, B = self.p.shape[:2]
        js = np.repeat(np.arange(N, dtype=np.int64), B)
        bodies = np.tile(np.arange(B, dtype=np.int64), N)
        W = np.matmul(Gz, Gz.transpose(0, 2, 1))  # (N, nz, nz)
        cols = np.ones((N * B, self.geometry.nz), dtype=bool)
        Jv = self.point_jacobians(js, bodies, self.centres().reshape(N * B, 3))
        Jw = self._turns(js, bodies, cols)
        return (_frobenius(Jv, W) + self.geometry.radii[bodies] * _frobenius(Jw, W)).reshape(
            N, B)

    def pair_speed_gains(self, Gz: Array, js: NDArray[np.int64], first: NDArray[np.int64],
                         second: NDArray[np.int64]) -> Array:
        """A bound (C,) on ``||(J_v(w_1) - J_v(w_2)) Gz_j||_F`` over the points ``w_i`` of the
        bounding spheres of two bodies ``(first, second)`` (C,) of the same robot at samples
        ``js`` (C,): how fast the two can move relative to each other.

        The platform's translation moves both alike; a rotation that moves both (the
        heading, a joint before both frames) moves ``w_1 - w_2`` at ``|w_1 - w_2| ||Omega
        Gz||_F``, ``Omega`` its angular columns and ``|w_1 - w_2| <= ||c_1 - c_2|| + r_1 +
        r_2``; the joints between the two frames move only the body farther along the
        chain, at most :meth:`speed_gains` of those joints alone."""
        geo = self.geometry
        nz = geo.nz
        o = 3 if self.base is not None else 0
        frames = np.array([b.frame for b in geo.bodies], dtype=np.int64)
        near = np.minimum(frames[first], frames[second])
        far = np.where(frames[second] >= frames[first], second, first)
        at, row = np.unique(js, return_inverse=True)  # many rows share a sample
        W = np.matmul(Gz[at], Gz[at].transpose(0, 2, 1))[row]  # (C, nz, nz)
        k = np.arange(nz)[None, :] - o  # the joint of each column (negative: the platform)
        common = ((k >= 0) & (k < near[:, None])) | (k == -1)
        only = (k >= near[:, None]) & (k < frames[far][:, None])
        c = self.centres()
        spread = np.linalg.norm(c[js, first] - c[js, second], axis=1) + geo.radii[first] + \
            geo.radii[second]
        turns = _row_frobenius(self._turns(js, first, common), W)
        if not geo.joints:
            return spread * turns
        Jv = self.point_jacobians(js, far, c[js, far]) * only[:, None, :]
        own = _row_frobenius(Jv, W) + geo.radii[far] * _row_frobenius(
            self._turns(js, far, only), W)
        return spread * turns + own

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
        """The bodies' bounding-sphere centres in the world (N, B, 3) (from the shapes')."""
        return self.p + np.einsum("nbij,bj->nbi", self.R, self.geometry.shape_centres)


def _frobenius(Jz: Array, W: Array) -> Array:
    """``||J_c Gz||_F`` (C,) for Jacobians ``J`` (C, 3, nz) at samples grouped N to a row
    of ``W = Gz Gz'`` (N, nz, nz), C = N K in sample order."""
    N, nz = W.shape[0], W.shape[1]
    Jn = Jz.reshape(N, -1, nz)
    sq = np.einsum("nri,nri->nr", np.matmul(Jn, W), Jn).reshape(N, -1, 3).sum(axis=2)
    return np.sqrt(np.maximum(sq, 0.0)).ravel()


def _row_frobenius(Jz: Array, W: Array) -> Array:
    """``||J_c Gz_c||_F`` (C,) for Jacobians ``J`` (C, 3, nz) and ``W_c = Gz_c Gz_c'``
    (C, nz, nz)."""
    sq = np.einsum("cdi,cdi->c", np.matmul(Jz, W), Jz)
    return np.sqrt(np.maximum(sq, 0.0))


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
