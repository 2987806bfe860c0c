"""The chain's named points along a motion: the links that figures, animation and view draw.

A model may declare its chain's named points (``model.points``: name -> SymPy (d, 1) matrix in
q, x and the parameters, from the platform's reference point to the end effector); figures,
the animation and the HTML view draw its links from them. Models without points fall back to
:data:`ARM_GEOMETRY`: a function (model, q, x) -> points (j, 2 or 3) registered by model name.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.io.export import task_path

__all__ = ["ARM_GEOMETRY", "ArmGeometry", "arm_points", "chain_path", "end_effector",
           "register_arm"]

ArmGeometry = Callable[[Any, NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


def _param(model: Any, name: str) -> float:
    for sym, val in model.params.items():
        if str(sym) == name:
            return float(val)
    raise KeyError(name)


def _planar_arm(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    ls = np.array([_param(model, f"l{i + 1}") for i in range(x.size)])
    ang = np.cumsum(x)
    pts = np.zeros((x.size + 1, 2))
    pts[1:, 0] = np.cumsum(ls * np.cos(ang))
    pts[1:, 1] = np.cumsum(ls * np.sin(ang))
    return pts


def _unicycle_2r(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    px, py, th = q
    l1, l2 = _param(model, "l1"), _param(model, "l2")
    a = th + x[0]
    elbow = np.array([px + l1 * np.cos(a), py + l1 * np.sin(a)])
    ee = elbow + l2 * np.array([np.cos(a + x[1]), np.sin(a + x[1])])
    return np.array([[px, py], elbow, ee])


def _unicycle_3r(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    px, py, th = q
    h, l2, l3 = _param(model, "h"), _param(model, "l2"), _param(model, "l3")
    yaw = th + x[0]
    d = np.array([np.cos(yaw), np.sin(yaw)])
    r1, z1 = l2 * np.cos(x[1]), h + l2 * np.sin(x[1])
    r2, z2 = r1 + l3 * np.cos(x[1] + x[2]), z1 + l3 * np.sin(x[1] + x[2])
    return np.array([[px, py, 0.0], [px, py, h], [px + r1 * d[0], py + r1 * d[1], z1],
                     [px + r2 * d[0], py + r2 * d[1], z2]])


ARM_GEOMETRY: dict[str, ArmGeometry] = {
    "unicycle-2r": _unicycle_2r,
    "unicycle-3r": _unicycle_3r,
}
_PLANAR_ARM = re.compile(r"planar-arm-\d+r")


def register_arm(name: str, geometry: ArmGeometry) -> None:
    """Register the link geometry of models named ``name`` (for models without ``points``).

    ``geometry(model, q, x)`` returns the points (j, 2) or (j, 3) of the chain from the arm's
    base to its end effector, for platform posture ``q`` (n,) and joints ``x`` (p,).

    Parameters
    ----------
    name : str
        The model name.
    geometry : callable
        ``geometry(model, q, x) -> points``, shape (j, 2) or (j, 3).

    Raises
    ------
    InvalidInputError
        An empty name, or a geometry that is not callable.
    """
    if not isinstance(name, str) or not name:
        raise InvalidInputError("name", name, "a non-empty model name")
    if not callable(geometry):
        raise InvalidInputError("geometry", geometry, "a callable (model, q, x) -> points")
    ARM_GEOMETRY[name] = geometry


def end_effector(model: Any, q: Any, x: Any) -> NDArray[np.float64]:
    """End-effector coordinates ``k(q, x)``, eq. (1), shape (r,).

    Parameters
    ----------
    model : Model
        The model.
    q : array_like, shape (n,)
        The platform's posture.
    x : array_like, shape (p,)
        The arm's joints.

    Returns
    -------
    ndarray, shape (r,)
        The task coordinates.
    """
    q = np.asarray(q, dtype=np.float64).reshape(1, model.n)
    x = np.asarray(x, dtype=np.float64).reshape(1, model.p)
    return task_path(model, q, x)[0]


def _declared_points(model: Any) -> dict[str, Any]:
    pts = getattr(model, "points", None)
    try:
        return dict(pts) if pts else {}
    except (TypeError, ValueError):
        return {}


@lru_cache(maxsize=64)
def _points_numeric(model: Any) -> tuple[tuple[str, ...], int, Callable[..., Any]]:
    import sympy as sp

    pts = _declared_points(model)
    names = tuple(str(k) for k in pts)
    mats = [sp.Matrix(m) for m in pts.values()]
    d = max(m.shape[0] for m in mats)
    flat = []
    for m in mats:
        flat += [e for e in m.subs(model.params)] + [sp.S.Zero] * (d - m.shape[0])
    func = sp.lambdify([list(model.q), list(model.x)], flat, modules="numpy")
    return names, d, func


def chain_path(model: Any, q: Any, x: Any) -> tuple[tuple[str, ...], NDArray[np.float64]] | None:
    """The chain's named points along a motion: names and positions (N, j, d), d = 2 or 3.

    From the model's ``points`` (the chain from the platform's reference point to the end
    effector), else from :data:`ARM_GEOMETRY` (names ``p0 ..``); None when neither knows the
    chain. ``q`` (N, n) and ``x`` (N, p) are the posture and joints at N samples.

    Parameters
    ----------
    model : Model
        The model.
    q : array_like, shape (N, n)
        Postures along the motion.
    x : array_like, shape (N, p)
        Joints along the motion.

    Returns
    -------
    tuple or None
        The point names and their positions (N, j, d); None when the chain is unknown.
    """
    Q, X = np.asarray(q, dtype=np.float64), np.asarray(x, dtype=np.float64)
    N = Q.shape[0] if Q.ndim == 2 else 1
    Q, X = Q.reshape(N, model.n), X.reshape(N, model.p)
    if _declared_points(model):
        names, d, func = _points_numeric(model)
        vals = func(list(Q.T), list(X.T))
        P = np.empty((N, len(names) * d))
        for i, val in enumerate(vals):
            P[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return names, P.reshape(N, len(names), d)
    geom = ARM_GEOMETRY.get(model.name)
    if geom is None and _PLANAR_ARM.fullmatch(model.name):
        geom = _planar_arm
    if geom is None:
        return None
    P = np.array([np.asarray(geom(model, Q[i], X[i]), dtype=np.float64) for i in range(N)])
    return tuple(f"p{j}" for j in range(P.shape[1])), P


def arm_points(model: Any, q: Any, x: Any) -> NDArray[np.float64] | None:
    """The chain's points (j, d) at one posture ``q`` (n,) and joints ``x`` (p,), or None.

    See :func:`chain_path`.

    Parameters
    ----------
    model : Model
        The model.
    q : array_like, shape (n,)
        The platform's posture.
    x : array_like, shape (p,)
        The arm's joints.

    Returns
    -------
    ndarray or None
        The chain's points (j, d); None when the chain is unknown.
    """
    chain = chain_path(model, np.asarray(q, dtype=np.float64).reshape(1, model.n),
                       np.asarray(x, dtype=np.float64).reshape(1, model.p))
    return None if chain is None else chain[1][0]

