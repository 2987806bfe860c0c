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

__all__ = ["local_boxes", "sphere_box_gaps", "sphere_gaps"]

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
    return np.linalg.norm(c1 - c2, axis=-1) - r1 - r2


def sphere_box_gaps(c: Array, r: Array, frame: tuple[Array, Array], box: tuple[Array, Array]
                    ) -> Array:
    """The distance from spheres (centres ``c`` (..., 3), radii ``r`` (...)) to boxes, less
    nothing: ``||max(|R'(c - p) - b| - h, 0)|| - r`` with the boxes' frames ``(R, p)`` (...,
    3, 3), (..., 3) and their local centres and half sizes ``(b, h)`` (..., 3), broadcast.

    Parameters
    ----------
    c : ndarray, shape (..., 3)
        The spheres' centres.
    r : ndarray, shape (...)
        Their radii.
    frame : (ndarray, ndarray)
        The boxes' frames in the world.
    box : (ndarray, ndarray)
        The boxes' centres and half sizes in their frames.

    Returns
    -------
    ndarray
        The gaps (at most ``-r`` where a centre lies in its box).
    """
    R, p = frame
    centre, half = box
    local = np.einsum("...ji,...j->...i", R, c - p) - centre
    out = np.maximum(np.abs(local) - half, 0.0)
    return np.linalg.norm(out, axis=-1) - r
