"""Lower bounds on the distance of two bodies from their bounding volumes, for many pairs at
many samples at once: the bodies' bounding spheres and the boxes of coal's local axis-aligned
bounding boxes (``computeLocalAABB``) in the bodies' frames.

A body lies inside its bounding sphere and inside its box, so the distance between a sphere
and a box (or two spheres) bounds the distance of the bodies from below wherever they are
apart; where the volumes overlap the bound is at most 0 and the pair is queried exactly.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["local_boxes", "own_box_gaps", "sphere_gaps", "world_box_gaps"]

Array = NDArray[np.float64]


def local_boxes(shapes: Sequence[Any]) -> tuple[Array, Array]:
    """The centres and half sizes (K, 3) of coal's local bounding boxes of ``shapes``.

    Parameters
    ----------
    shapes : sequence of coal.CollisionGeometry
        The shapes, each in its own frame.

    Returns
    -------
    (ndarray, ndarray)
        The boxes' centres and half sizes in the shapes' frames.
    """
    centres, halves = np.zeros((len(shapes), 3)), np.zeros((len(shapes), 3))
    for i, shape in enumerate(shapes):
        shape.computeLocalAABB()
        lo, hi = np.asarray(shape.aabb_local.min_), np.asarray(shape.aabb_local.max_)
        centres[i], halves[i] = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return centres, halves


def sphere_gaps(c1: Array, r1: Array, c2: Array, r2: Array) -> Array:
    """``||c_1 - c_2|| - r_1 - r_2``: the distance of two spheres (centres (..., 3), radii
    (...), broadcast).

    Parameters
    ----------
    c1, c2 : ndarray, shape (..., 3)
        The centres.
    r1, r2 : ndarray, shape (...)
        The radii.

    Returns
    -------
    ndarray
        The gaps.
    """
    d = c1 - c2
    return np.sqrt(np.einsum("...i,...i->...", d, d)) - r1 - r2


def world_box_gaps(c: Array, r: Array, frames: tuple[Array, Array], boxes: tuple[Array, Array],
                   pairs: tuple[NDArray[np.int64], NDArray[np.int64]]) -> Array:
    """The distance (N, K) from the bounding spheres of robot bodies to the boxes of world
    bodies, ``||max(|R'(c - p) - b| - h, 0)|| - r`` (at most ``-r`` where a centre lies in
    the box), for the pairs ``(robot body, world body)``.

    Parameters
    ----------
    c : ndarray, shape (N, B, 3)
        The robot bodies' sphere centres at N samples.
    r : ndarray, shape (B,)
        Their radii.
    frames : (ndarray, ndarray)
        The world bodies' orientations (W, 3, 3) and positions (W, 3).
    boxes : (ndarray, ndarray)
        Their boxes' centres and half sizes (W, 3) in their frames.
    pairs : (ndarray, ndarray)
        The robot body and the world body of each pair (K,).

    Returns
    -------
    ndarray, shape (N, K)
        The gaps.
    """
    R, p = frames
    a, w = pairs
    offset = np.einsum("wji,wj->wi", R, p) + boxes[0]  # R' p + b per world body
    local = np.tensordot(c, R, axes=([2], [1]))[:, a, w] - offset[w]  # (c' R)_i = (R' c)_i
    return _outside(local, boxes[1][w]) - r[a]


def own_box_gaps(poses: tuple[Array, Array], c: Array, r: Array, boxes: tuple[Array, Array],
                 pairs: tuple[NDArray[np.int64], NDArray[np.int64]]) -> Array:
    """For pairs ``(s, t)`` of robot bodies, the distance (N, K) from the bounding sphere of
    ``s`` to the box of ``t`` (as :func:`world_box_gaps`, the boxes posed with the bodies).

    Parameters
    ----------
    poses : (ndarray, ndarray)
        The bodies' orientations (N, B, 3, 3) and positions (N, B, 3).
    c : ndarray, shape (N, B, 3)
        Their sphere centres.
    r : ndarray, shape (B,)
        Their radii.
    boxes : (ndarray, ndarray)
        Their boxes' centres and half sizes (B, 3) in their frames.
    pairs : (ndarray, ndarray)
        The sphere's body and the box's body of each pair (K,).

    Returns
    -------
    ndarray, shape (N, K)
        The gaps.
    """
    R, p = poses
    s, t = pairs
    Rt = R.transpose(0, 1, 3, 2)
    seen = np.matmul(Rt, c.transpose(0, 2, 1)[:, None])  # (N, B, 3, B): R_t' c_s, every t, s
    offset = np.matmul(Rt, p[..., None])[..., 0] + boxes[0][None]  # (N, B, 3): R_t' p_t + b_t
    local = seen[:, t, :, s].transpose(1, 0, 2) - offset[:, t]
    return _outside(local, boxes[1][t]) - r[s]


def _outside(local: Array, half: Array) -> Array:
    """The distance (...) from points ``local`` (..., 3) to the boxes of half sizes ``half``
    about the origin (0 inside)."""
    out = np.maximum(np.abs(local) - half, 0.0)
    return np.sqrt(np.einsum("...i,...i->...", out, out))
