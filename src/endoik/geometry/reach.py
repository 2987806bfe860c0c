"""How fast the points of a robot's collision bodies can move: bounds from the chain's fixed
link lengths and the distances at the samples, for the between-sample margin of
:class:`~endoik.geometry.Collision`.

A point ``w`` of a body on a chain mounted on a platform moves at ``|w'| <= |(x', y')| +
|heading'| rho + sum_j |q_j'| ell_j``, ``rho`` its planar distance from the platform's point and
``ell_j`` its distance from joint ``j``'s axis (1 for a prismatic joint): :func:`reach` bounds
both by the chain's fixed link lengths (and the prismatic joints' travel) plus the body's
extent, :func:`body_gains` lowers them to the distances at an interval's ends plus how far the
joints between can change them, and gives per control the gains whose sum with the controls'
maxima bounds the speed (:class:`~endoik.constraints.speed.Rates`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from endoik.geometry.robot import Poses, RobotGeometry

__all__ = ["body_gains", "reach"]

Array = NDArray[np.float64]


def reach(geo: RobotGeometry, extension: Array) -> tuple[Array, Array]:
    """Bounds on how far each body's points lie from what moves them, from the chain's
    fixed link lengths.

    A point ``w`` of body ``b`` (frame ``k``) lies within ``e_b = ||c_b|| + r_b`` of its
    frame's origin (``c_b``, ``r_b`` its bounding sphere in the frame); the frame's origin
    within ``sum_(j < i < k) ||C_i||`` plus the prismatic joints' travel of joint ``j``'s
    origin (``C_i`` the constant translations between joints). So ``|w - o_j| <= ell_jb``,
    a bound on the distance from joint ``j``'s axis, and ``|w - base|_xy <= rho_b`` with
    the mount's offset.

    Parameters
    ----------
    extension : ndarray, shape (K, p)
        Per box a bound on each joint's value (used for the prismatic ones).

    Returns
    -------
    rho : ndarray, shape (K, B)
        The planar distance from the platform's point to any point of each body.
    coef : ndarray, shape (K, p, B)
        Per joint and body the speed of the body's points per unit joint rate: ``ell_jb``
        for a revolute joint before the body's frame, 1 for a prismatic one, 0 after it.
    """
    K = extension.shape[0]
    p, B = len(geo.joints), len(geo.bodies)
    prism = np.array([kd == "prismatic" for kd in geo.kinds], dtype=bool)
    travel = np.where(prism[None, :], np.abs(extension), 0.0) if p else np.zeros((K, 0))
    link = np.array([float(np.linalg.norm(geo.constants[i][:3, 3])) for i in range(p)])
    extent = np.linalg.norm(geo.local_centres, axis=1) + geo.radii  # (B,)
    coef = np.zeros((K, p, B))
    rho = np.zeros((K, B))
    mount = float(np.linalg.norm(geo.mount[:2, 3]))
    for b, body in enumerate(geo.bodies):
        k = body.frame
        # from joint j's origin to frame k: the travel of joints j..k-1, links j+1..k-1
        from_j = np.zeros((K, p))
        acc = np.zeros(K)
        for j in range(k - 1, -1, -1):
            acc = acc + travel[:, j]
            from_j[:, j] = acc
            acc = acc + link[j]
        rho[:, b] = mount + acc + extent[b]
        for j in range(k):
            coef[:, j, b] = 1.0 if prism[j] else from_j[:, j] + extent[b]
    return rho, coef



def body_gains(geo: RobotGeometry, zrows: list[tuple[str, int]], bounds: tuple[Any, Any],
               xs: Array, poses: Poses) -> Array:
    """Per interval, body and control the gains ``K`` (N, B, m) whose sum with
    ``max|u_m|`` bounds the speed of every point of the body: ``K_bm = max||(G_xm,
    G_ym)|| + rho_b max|G_heading,m| + sum_j ell_jb max|G_jm|``; a static joint adds
    nothing.

    ``ell_jb`` (the distance from joint ``j``'s axis to the body's points) and ``rho_b``
    (the planar distance from the platform's point) are the lesser of :func:`reach`'s
    bounds and the distances at the interval's ends (``poses``, at the samples) plus how
    far the joints between can change them over the interval (a rotation about joint
    ``j`` or a motion of the joints before it leaves the distance from its axis as it
    is).

    Parameters
    ----------
    geo : RobotGeometry
        The geometry.
    zrows : list of (str, int)
        Each generalised coordinate as a posture or a static joint
        (:class:`~endoik.geometry.robot.BoundGeometry`).
    bounds : (Speed, Rates)
        The speed on the grid and its interval bounds at the motion.
    xs : ndarray, shape (p,)
        The static joints.
    poses : Poses
        The bodies' poses at the grid's samples.

    Returns
    -------
    ndarray, shape (N, B, m)
        The gains.
    """
    speed, rates = bounds
    N = rates.umax.shape[0]
    gabs = rates.gabs
    o = 3 if geo.platform else 0
    p = len(geo.joints)
    ext = np.zeros((N, p))
    rows = np.zeros((N, p, gabs.shape[2]))
    for j, (kind, i) in enumerate(zrows[o:]):
        if kind == "q":
            ext[:, j] = np.maximum(np.abs(rates.lo[:, i]), np.abs(rates.hi[:, i]))
            rows[:, j] = gabs[:, i]
        else:
            ext[:, j] = abs(float(xs[i]))
    rho, coef = reach(geo, ext)
    with np.errstate(invalid="ignore"):
        rate = np.einsum("kjm,km->kj", rows, rates.umax)
        coef, rho = _lever_arms(geo, poses, speed.dt, rate, (coef, rho))
        if np.all(np.isfinite(coef)) and np.all(np.isfinite(rows)):
            K = np.matmul(coef.transpose(0, 2, 1), rows)  # (N, B, m)
        else:  # an unbounded lever arm or rate: a column that no control moves adds nothing
            per = coef[:, :, :, None] * rows[:, :, None, :]  # (N, p, B, m)
            K = np.sum(np.where(np.isnan(per), 0.0, per), axis=1)
        if geo.platform:
            turn = rho[:, :, None] * gabs[:, None, 2, :]
            K = K + speed.row_norms(rates, (0, 1))[:, None, :] + \
                np.where(np.isnan(turn), 0.0, turn)
    return np.where(np.isnan(K), np.inf, K)

def _lever_arms(geo: RobotGeometry, poses: Poses, dt: Array, rate: Array,
                crude: tuple[Array, Array]) -> tuple[Array, Array]:
    """:func:`reach`'s ``(coef, rho)`` (N, p, B), (N, B) lowered to the distances at the
    interval's ends plus their drift over it (see :func:`body_gains`)."""
    coef, rho = crude
    p = rate.shape[1]
    cen = poses.centres()  # (N+1, B, 3)
    rr = geo.radii
    frames = np.array([b.frame for b in geo.bodies], dtype=np.int64)
    before = np.arange(p)[:, None] < frames[None, :]  # (p, B): joint j moves body b
    moved = np.where(np.isnan(coef * rate[:, :, None]), 0.0, coef * rate[:, :, None]) * \
        before[None]  # (N, p, B): the speed joint j gives body b, at most
    # the drift of joint j's distance: the joints after j (and before the body's frame)
    after = np.cumsum(moved[:, ::-1], axis=1)[:, ::-1] - moved  # sum over i > j
    prism = np.array([kd == "prismatic" for kd in geo.kinds], dtype=bool)
    if p:
        rel = cen[:, None, :, :] - poses.origins[:, :, None, :]  # (N+1, p, B, 3)
        ax = poses.axes[:, :, None, :]
        sq = sum((ax[..., u] * rel[..., v] - ax[..., v] * rel[..., u]) ** 2
                 for u, v in ((1, 2), (2, 0), (0, 1)))  # |a x r|^2
        dist = np.sqrt(sq) + rr[None, None, :]
        ends = np.minimum(dist[:-1], dist[1:]) + after * dt[:, None, None]
        lower = np.where(prism[None, :, None], coef, np.minimum(coef, ends))
        coef = np.where(before[None], lower, 0.0)
    if poses.base is not None:
        planar = np.linalg.norm(cen[..., :2] - poses.base[:, None, :2], axis=2) + rr[None]
        drift = np.sum(moved, axis=1) * dt[:, None]
        rho = np.minimum(rho, np.minimum(planar[:-1], planar[1:]) + drift)
    return coef, rho
