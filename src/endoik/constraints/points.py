"""Points of the robot as numeric functions of the motion: the platform, the end effector and
the named points of ``Model.points``, with their derivatives, for the keep-out constraints
(:class:`~endoik.constraints.Obstacle`) and the capsule geometry of :mod:`endoik.geometry`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import ChoiceError, InvalidInputError, ShapeError

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["POINTS", "PointFunctions", "distance_function", "point_expr"]

Array = NDArray[np.float64]

#: The points an :class:`~endoik.constraints.Obstacle` may act on besides the names in
#: ``Model.points``.
POINTS = ("platform", "end_effector")


class PointFunctions:
    """A SymPy point ``p(q, x)`` (d,) made numeric, with ``dp/dq`` (d, n) and ``dp/dx``
    (d, p), evaluated on many postures at once.

    Parameters
    ----------
    model : Model
        The model (its postures ``q``, joints ``x`` and parameters).
    expr : sympy.Matrix
        The point, a column of ``d`` expressions.
    """

    def __init__(self, model: Any, expr: sp.Matrix) -> None:
        expr = sp.Matrix(expr).subs(model.params)
        self.d = expr.shape[0]
        self.n, self.p = model.n, model.p
        args = [*model.q, *model.x]
        self._f = sp.lambdify(args, list(expr), "numpy")
        #: ``dp/dq`` as SymPy expressions (d, n), for the speed bounds of
        #: :meth:`~endoik.constraints.speed.Speed.point_speed`.
        self.jq = expr.jacobian(model.q) if model.n else sp.zeros(self.d, 0)
        self._dq = sp.lambdify(args, list(self.jq) if model.n else [], "numpy")
        self._dx = sp.lambdify(args, list(expr.jacobian(model.x)) if model.p else [], "numpy")

    @staticmethod
    def _stack(vals: list[Any], N: int, shape: tuple[int, ...]) -> Array:
        out = np.empty((N, len(vals)))
        for i, val in enumerate(vals):
            out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return out.reshape((N, *shape))

    def __call__(self, q: Array, x: Array) -> tuple[Array, Array, Array]:
        N = q.shape[0]
        args = [q[:, a] for a in range(self.n)] + [np.full(N, xi) for xi in x]
        if not args:
            args = []
        P = self._stack(self._f(*args), N, (self.d,))
        Dq = self._stack(self._dq(*args), N, (self.d, self.n)) if self.n else \
            np.zeros((N, self.d, 0))
        Dx = self._stack(self._dx(*args), N, (self.d, self.p)) if self.p else \
            np.zeros((N, self.d, 0))
        return P, Dq, Dx




def distance_function(points: PointFunctions, center: Array, radius: float) -> Any:
    """``phi = radius - ||p(q, x) - center||`` and its derivatives, as a function of the motion.

    Parameters
    ----------
    points : PointFunctions
        The point ``p``.
    center : ndarray, shape (d,)
        The centre of the keep-out disc or ball.
    radius : float
        Its radius.

    Returns
    -------
    callable
        ``fn(q (N, n), x) -> (phi (N,), dphi/dq (N, n), dphi/dx (N, p))``.
    """
    def fn(q: Array, x: Array) -> tuple[Array, Array, Array]:
        P, Dq, Dx = points(q, x)
        diff = P - center
        dist = np.sqrt(np.sum(diff * diff, axis=1))
        unit = diff / np.maximum(dist, 1e-12)[:, None]
        return radius - dist, -np.einsum("jd,jda->ja", unit, Dq), \
            -np.einsum("jd,jda->ja", unit, Dx)
    fn.point = points  # type: ignore[attr-defined]
    return fn


def point_expr(model: Any, on: str, d: int) -> sp.Matrix:
    """The SymPy point an obstacle acts on (see :class:`~endoik.constraints.Obstacle`).

    Parameters
    ----------
    model : Model
        The model.
    on : str
        ``"platform"``, ``"end_effector"`` or a name of ``Model.points``.
    d : int
        The point's dimension, 2 or 3.

    Returns
    -------
    sympy.Matrix
        The point, a column of ``d`` expressions of ``q`` and ``x``.

    Raises
    ------
    ChoiceError, InvalidInputError, ShapeError
        A point the model does not have, or of another dimension.
    """
    points = dict(getattr(model, "points", None) or {})
    if on not in POINTS and on not in points:
        raise ChoiceError("Obstacle.on", on, [*POINTS, *points])
    if on in points:
        expr = sp.Matrix(points[on])
    elif points:
        expr = sp.Matrix(list(points.values())[0 if on == "platform" else -1])
    elif on == "platform":
        if model.n < d:
            raise InvalidInputError("Obstacle.on", on, f"a point of a model with at least {d} "
                                    f"posture components (this one has n = {model.n})")
        expr = sp.Matrix(model.q[:d])
    else:
        if model.r < d:
            raise InvalidInputError("Obstacle.center", d, f"at most r = {model.r} coordinates "
                                    "for the end effector")
        expr = sp.Matrix(model.k[:d, 0])
    expr = expr.reshape(expr.shape[0] * expr.shape[1], 1)
    if expr.shape[0] != d:
        raise ShapeError("Obstacle.center", d, f"{expr.shape[0]} coordinates, those of the "
                         f"point {on!r}")
    return expr

