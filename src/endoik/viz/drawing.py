"""What is drawn of a motion: the platform's path and heading, the chain, the end effector.

A :class:`Drawing` holds it at N samples, in the platform's world or in task coordinates;
:func:`make_drawing` builds one from plain samples (a saved result), :func:`drawing` from a
result's motion.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.io.export import Motion, motion
from endoik.problem.platform import planar_pose
from endoik.solver.result import SolveResult
from endoik.viz.axes import checked_result
from endoik.viz.chain import chain_path

__all__ = ["Drawing", "drawing", "make_drawing", "pose_size", "task_labels", "triangle"]


@dataclass(frozen=True)
class Drawing:
    """What the figures, the animation and the HTML view draw of a motion, at N samples.

    ``space`` is ``"world"`` (the platform's plane, z up, and the chain's points) or ``"task"``
    (the first three task coordinates, for models whose posture is not a planar pose and that
    declare no points, such as the chained form). Arrays have ``dim`` = 2 or 3 columns:
    ``platform`` (N, dim) the reference point's path, ``heading`` (N,), ``chain``
    (N, j, dim) the links, ``effector`` (N, dim) the end effector's path, ``target`` (dim,)
    where the task's first ``dim`` coordinates are these positions; each None where absent.

    Parameters
    ----------
    space : str
        ``"world"`` or ``"task"``.
    labels : tuple of str
        The axis labels, one per column.
    t : ndarray, shape (N,)
        The sample times.
    platform : ndarray or None
        The reference point's path (N, dim).
    heading : ndarray or None
        The platform's heading (N,).
    chain : ndarray or None
        The chain's points (N, j, dim).
    chain_names : tuple of str
        The names of the chain's points.
    effector : ndarray or None
        The end effector's path (N, dim).
    target : ndarray or None
        The target (dim,).
    """

    space: str
    labels: tuple[str, ...]
    t: NDArray[np.float64]
    platform: NDArray[np.float64] | None
    heading: NDArray[np.float64] | None
    chain: NDArray[np.float64] | None
    chain_names: tuple[str, ...]
    effector: NDArray[np.float64] | None
    target: NDArray[np.float64] | None

    @property
    def dim(self) -> int:
        return len(self.labels)

    def points(self) -> NDArray[np.float64]:
        """Every drawn point, (k, dim): for limits that hold the whole motion."""
        parts = [a.reshape(-1, self.dim) for a in (self.platform, self.chain, self.effector,
                                                   self.target) if a is not None]
        P = np.vstack(parts) if parts else np.zeros((1, self.dim))
        P = P[np.all(np.isfinite(P), axis=1)]
        return P if P.size else np.zeros((1, self.dim))


def _pad(a: NDArray[np.float64] | None, d: int) -> NDArray[np.float64] | None:
    if a is None or a.shape[-1] == d:
        return a
    pad = [(0, 0)] * (a.ndim - 1) + [(0, d - a.shape[-1])]
    return np.pad(a, pad)


def _matches(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    return bool(np.all(np.abs(a - b) <= 1e-6 * (1.0 + np.abs(b))))


def task_labels(y_names: Sequence[str], y_exprs: Sequence[str] = ()) -> list[str]:
    """Axis labels of the task coordinates: the posture or joint name where ``y_i`` is one
    (the chained form's ``y = q``), else the coordinate's name.

    Parameters
    ----------
    y_names : sequence of str
        The task coordinates' names.
    y_exprs : sequence of str
        Their expressions in the model (as text).

    Returns
    -------
    list of str
        One label per coordinate.
    """
    exprs = list(y_exprs) + [""] * len(y_names)
    return [e if e.isidentifier() else str(n) for n, e in zip(y_names, exprs, strict=False)]


def make_drawing(t: Any, q_names: Sequence[str], q: Any, y: Any, target: Any,
                 y_names: Sequence[str] = (), chain: Any = None,
                 chain_names: Sequence[str] = (), y_exprs: Sequence[str] = (),
                 pose: Sequence[int] | None = None) -> Drawing:
    """A :class:`Drawing` from plain samples: times t (N,), posture q (N, n) with its names,
    task coordinates y (N, r) with their names and expressions, the target (r,), the
    chain's points (N, j, d) or None, and ``pose``: the indices in q of the platform's x, y
    and heading as the model declares them (None: read from the posture names).

    Parameters
    ----------
    t : array_like, shape (N,)
        The sample times.
    q_names : sequence of str
        The posture's names.
    q : array_like, shape (N, n)
        The posture.
    y : array_like, shape (N, r)
        The task coordinates.
    target : array_like, shape (r,)
        The target.
    y_names : sequence of str
        The task coordinates' names.
    chain : array_like, optional
        The chain's points (N, j, d).
    chain_names : sequence of str
        The names of the chain's points.
    y_exprs : sequence of str
        The task coordinates' expressions (as text).
    pose : sequence of int, optional
        The indices in q of the platform's x, y and heading.

    Returns
    -------
    Drawing
        What is drawn of the motion.
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    N = t.size
    q = np.asarray(q, dtype=np.float64).reshape(N, -1)
    y = np.asarray(y, dtype=np.float64).reshape(N, -1)
    target = np.asarray(target, dtype=np.float64).ravel()
    r = y.shape[1]
    pose = _pose_of(pose, q, q_names)
    P = None if chain is None else np.asarray(chain, dtype=np.float64)
    if P is not None and (P.ndim != 3 or P.shape[0] != N or P.shape[1] == 0):
        P = None
    if P is None and pose is None:
        d = max(2, min(r, 3))
        names = task_labels([str(s) for s in y_names] or [f"y{i}" for i in range(r)],
                            y_exprs)
        labels = tuple((names + [""] * 3)[:d])
        return Drawing("task", labels, t, None, None, None, (), _pad(y[:, :d], d),
                       _pad(target[:d], d))
    return _world(t, q_names, q, y, target, P, tuple(chain_names), pose)


def _pose_of(pose: Any, q: NDArray[np.float64], q_names: Sequence[str]
             ) -> tuple[int, int, int] | None:
    """The given pose indices where they are three indices into q, else those the posture
    names declare."""
    if isinstance(pose, list | tuple) and len(pose) == 3 and all(
            isinstance(i, int) and not isinstance(i, bool) and 0 <= i < q.shape[1]
            for i in pose):
        return (pose[0], pose[1], pose[2])
    return planar_pose(type("M", (), {"q": list(q_names)}))


def _world(t: NDArray[np.float64], q_names: Sequence[str], q: NDArray[np.float64],
           y: NDArray[np.float64], target: NDArray[np.float64], P: NDArray[np.float64] | None,
           chain_names: tuple[str, ...], pose: tuple[int, int, int] | None) -> Drawing:
    """The drawing in the platform's world (a chain ``P`` or a planar ``pose`` is known)."""
    r = y.shape[1]
    d = P.shape[2] if P is not None else 2
    platform = heading = None
    if pose is not None:
        ix, iy, ith = pose
        platform = _pad(q[:, [ix, iy]], d)
        heading = q[:, ith].copy()
    elif P is not None and q.shape[1]:
        platform = P[:, 0].copy()
    effector = P[:, -1].copy() if P is not None and (P.shape[1] > 1 or platform is None) \
        else None
    if P is not None:
        tip = P[-1, -1]
    else:
        # no chain: pose is not None (else the task drawing was returned), so the platform is
        assert platform is not None
        tip = platform[-1]
    goal = None
    for k in (d, 2):
        if r >= k and _matches(y[-1, :k], tip[:k]):
            goal = _pad(target[:k], d)
            break
    labels = ("x", "y", "z")[:d]
    if P is None and pose is not None and goal is None and r <= 3:
        # no chain, and the task is not the platform's position: read it as the end
        # effector's position in the platform's world (the case of a saved result)
        d = max(2, r)
        platform = _pad(q[:, [pose[0], pose[1]]], d)
        effector, goal, labels = _pad(y, d), _pad(target, d), ("x", "y", "z")[:d]
    elif pose is not None and P is None:
        labels = (q_names[pose[0]], q_names[pose[1]])
    return Drawing("world", labels, t, platform, heading, P, chain_names, effector, goal)


def drawing(result: SolveResult, mo: Motion | None = None) -> Drawing:
    """The :class:`Drawing` of a result's motion (default: :func:`endoik.io.export.motion`).

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    mo : Motion, optional
        The samples of its motion.

    Returns
    -------
    Drawing
        What is drawn of the motion.
    """
    result = checked_result(result)
    model = result.problem.model
    mo = motion(result) if mo is None else mo
    chain = chain_path(model, mo.q, mo.x)
    return make_drawing(mo.t, mo.q_names, mo.q, mo.y, result.target, mo.y_names,
                        None if chain is None else chain[1], () if chain is None else chain[0],
                        [str(e) for e in model.k], pose=planar_pose(model))



def triangle(xy: NDArray[np.float64], heading: float, size: float) -> NDArray[np.float64]:
    """The outline of a platform posture: a triangle pointing along ``heading``.

    Parameters
    ----------
    xy : ndarray
        The platform's position (its first two entries are used).
    heading : float
        The heading (rad).
    size : float
        The marker's size.

    Returns
    -------
    ndarray, shape (4, 2)
        The closed outline.
    """
    c, s = np.cos(heading), np.sin(heading)
    body = np.array([[2.0, 0.0], [-1.0, 0.8], [-1.0, -0.8], [2.0, 0.0]]) * size
    return xy[:2] + body @ np.array([[c, s], [-s, c]])


def pose_size(points: NDArray[np.float64]) -> float:
    """A posture marker size of about 3% of the drawing's extent.

    Parameters
    ----------
    points : ndarray, shape (k, dim)
        Every drawn point.

    Returns
    -------
    float
        The marker size.
    """
    extent = float(np.ptp(points[:, :2], axis=0).max()) if points.size else 1.0
    return max(0.03 * extent, 1e-3)

