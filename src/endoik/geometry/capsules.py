"""Capsules along a model's points: the collision geometry of a model without a URDF.

:class:`CapsuleGeometry` puts a capsule of one radius between consecutive points of
``Model.points``; bound to a model it gives the capsules' poses at many postures at once with
the interface of :class:`~endoik.geometry.robot.Poses` (centres, point Jacobians, speed gains).
:func:`robot_geometry` chooses a model's bodies: a shipped robot's, else these capsules.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.constraints import PointFunctions
from endoik.errors import ModelError
from endoik.geometry.robot import BoundGeometry, RobotBody, RobotGeometry
from endoik.geometry.shapes import Capsule

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["CAPSULE_RADIUS", "CapsuleGeometry", "robot_geometry"]

Array = NDArray[np.float64]


class _CapsulePoses:
    """Capsules' poses at N postures (the interface of :class:`Poses`): ``R``, ``p`` (the
    segments' midpoints, z along them), and the ends' Jacobians ``dP/dz`` (N, K, 3, nz) with
    ``z = (q, x)``."""

    def __init__(self, geometry: CapsuleGeometry, P: Array, DP: Array) -> None:
        self.geometry = geometry
        self.P, self.DP = P, DP  # (N, K, 3), (N, K, 3, nz): the points and their Jacobians
        a, b = geometry.ends
        self.a, self.b = np.array(a), np.array(b)
        d = P[:, self.b] - P[:, self.a]
        L = np.linalg.norm(d, axis=2)
        self.L = L
        z = d / np.where(L > 0, L, 1.0)[..., None]
        helper = np.where(np.abs(z[..., 0:1]) < 0.9, np.array([1.0, 0.0, 0.0]),
                          np.array([0.0, 1.0, 0.0]))
        xax = np.cross(helper, z)
        xax /= np.linalg.norm(xax, axis=2, keepdims=True)
        yax = np.cross(z, xax)
        self.R = np.stack([xax, yax, z], axis=3)
        self.p = 0.5 * (P[:, self.a] + P[:, self.b])
        self.base = None

    def centres(self) -> Array:
        return self.p

    def _ends(self, js: NDArray[np.int64], bodies: NDArray[np.int64], ws: Array) -> Array:
        Pa, Pb = self.P[js, self.a[bodies]], self.P[js, self.b[bodies]]
        d = Pb - Pa
        L2 = np.maximum(np.einsum("ci,ci->c", d, d), 1e-300)
        s = np.clip(np.einsum("ci,ci->c", ws - Pa, d) / L2, 0.0, 1.0)
        return s

    def point_jacobians(self, js: NDArray[np.int64], bodies: NDArray[np.int64],
                        ws: Array) -> Array:
        """``dp/dz`` (C, 3, nz) of the axis point nearest each witness (the capsule's surface
        point moves with it along the normal, which the distance's derivative sees)."""
        s = self._ends(js, bodies, ws)
        Ja = self.DP[js, self.a[bodies]]
        Jb = self.DP[js, self.b[bodies]]
        return (1.0 - s)[:, None, None] * Ja + s[:, None, None] * Jb

    def speed_gains(self, Gz: Array) -> Array:
        """Per sample and capsule, a bound on its points' speed per unit ``||u||``: the
        faster end's, plus the radius times the turn rate ``(v_a + v_b) / L``."""
        V = np.einsum("nkiz,nzm->nkim", self.DP, Gz)
        return self._gains(np.sqrt(np.einsum("nkij,nkij->nk", V, V)))

    def _gains(self, v: Array) -> Array:
        """Per sample and capsule, from the bounds ``v`` (N, points) on its ends' motion: the
        faster end's, plus the radius times the turn ``(v_a + v_b) / L``."""
        va, vb = v[:, self.a], v[:, self.b]
        return np.maximum(va, vb) + self.geometry.radius * (va + vb) / np.maximum(self.L, 1e-12)

    def displacement_gains(self, dz: Array, first: NDArray[np.int64] | None = None,
                           second: NDArray[np.int64] | None = None
                           ) -> tuple[Array, Array]:
        """Per sample and capsule, :meth:`speed_gains` for the one change ``dz`` (N, nz) of
        the coordinates: a bound on how far its points move to first order; per pair of
        capsules (``first``, ``second``) the sum of the two."""
        gain = self._gains(np.linalg.norm(np.einsum("nkiz,nz->nki", self.DP, dz), axis=2))
        if first is None or second is None:
            return gain, np.zeros((dz.shape[0], 0))
        return gain, gain[:, first] + gain[:, second]


@dataclass
class CapsuleGeometry:
    """Capsules of ``radius`` between consecutive points of ``Model.points`` (all of them in
    order, or the names ``points``), for a model without a URDF; planar points lie in the
    plane z = 0. The segments must keep their lengths (links between joint origins).

    Parameters
    ----------
    radius : float
        The capsules' radius, positive.
    points : sequence of str, optional
        The names of ``Model.points`` to join, in order (None: all of them).

    Raises
    ------
    InvalidInputError, InvalidTypeError
        A radius that is not a positive number.
    """

    radius: float = 0.05
    points: Sequence[str] | None = None
    ADJACENT = 1

    def __post_init__(self) -> None:
        self.radius = v.real("CapsuleGeometry.radius", self.radius, low=0.0, low_open=True)
        self._names: list[str] = []
        self.ends: tuple[list[int], list[int]] = ([], [])
        self.bodies: tuple[RobotBody, ...] = ()
        self.radii = np.zeros(0)
        self._coal: list[Any] | None = None

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_coal"] = None  # made again when it is bound to a model
        return state

    def coal_shapes(self) -> list[Any]:
        if self._coal is None:
            raise ModelError("CapsuleGeometry: bind it to a model first")
        return self._coal

    def adjacent(self, a: int, b: int) -> bool:
        """Capsules sharing a point, or one capsule apart, are not checked."""
        return abs(self.bodies[a].frame - self.bodies[b].frame) <= self.ADJACENT

    def bind(self, model: Any) -> BoundGeometry:
        """Capsules along ``model``'s points, their lengths measured at the home posture."""
        import coal

        pts = dict(getattr(model, "points", None) or {})
        names = list(self.points) if self.points is not None else list(pts)
        missing = [n for n in names if n not in pts]
        if missing:
            raise ModelError(f"CapsuleGeometry.points: {missing[0]!r} is not a point of model "
                             f"{model.name!r} ({', '.join(pts)})")
        if len(names) < 2:
            raise ModelError("CapsuleGeometry: two points or more are needed")
        funcs = []
        for n in names:
            expr = pts[n]
            mat = sp.Matrix(expr)
            mat = mat.reshape(mat.shape[0] * mat.shape[1], 1)
            if mat.shape[0] == 2:
                mat = mat.col_join(sp.zeros(1, 1))
            funcs.append(PointFunctions(model, mat))
        n, p = model.n, model.p
        nz = n + p
        q0 = np.zeros(n)
        x0 = np.full(p, 0.1)

        def points(qs: Array, xs: Array) -> tuple[Array, Array]:
            N = qs.shape[0]
            P = np.empty((N, len(funcs), 3))
            DP = np.zeros((N, len(funcs), 3, nz))
            for k, f in enumerate(funcs):
                Pk, Dq, Dx = f(qs, xs)
                P[:, k] = Pk
                DP[:, k, :, :n] = Dq
                DP[:, k, :, n:] = Dx
            return P, DP

        P0, _ = points(q0[None, :], x0)
        self.ends = (list(range(len(names) - 1)), list(range(1, len(names))))
        lengths = np.linalg.norm(P0[0, 1:] - P0[0, :-1], axis=1)
        keep = [i for i in range(len(names) - 1) if lengths[i] > 1e-9]
        self.ends = ([self.ends[0][i] for i in keep], [self.ends[1][i] for i in keep])
        self.bodies = tuple(RobotBody(f"{names[i]}-{names[i + 1]}", names[i + 1], i,
                                      Capsule(self.radius, float(lengths[i])))
                            for i in keep)
        self.radii = np.array([self.radius + 0.5 * lengths[i] for i in keep])
        self._coal = [coal.Capsule(self.radius, float(lengths[i])) for i in keep]
        self.nz = nz

        def evaluate(qs: Array, xs: Array) -> _CapsulePoses:
            P, DP = points(qs, xs)
            poses = _CapsulePoses(self, P, DP)
            want = np.array([lengths[i] for i in keep])
            if poses.L.size and not np.allclose(poses.L, want[None, :], rtol=1e-9, atol=1e-9):
                raise ModelError("CapsuleGeometry: the distance between consecutive points "
                                 "changes with the motion; capsules need rigid links")
            return poses
        ends = self.ends

        def speeds(speed: Any, rates: Any, xs: Array, poses: Any) -> Array:
            # a capsule is its segment grown by the radius: it moves (in the Hausdorff
            # distance, which bounds how fast any distance to it changes) no faster than the
            # faster of its ends, each bounded by its gains
            K = np.stack([speed.point_gains(rates, f, xs) for f in funcs], axis=1)
            return np.maximum(K[:, ends[0]], K[:, ends[1]])
        zrows = [("q", i) for i in range(n)] + [("x", j) for j in range(p)]
        return BoundGeometry(zrows, False, evaluate, (q0, x0), speeds)


def robot_geometry(model: Any) -> RobotGeometry | CapsuleGeometry:
    """The collision geometry of a model: the shipped robots' (:func:`endoik.models.tiago`,
    :func:`endoik.models.ur5_car` with their default mounts), otherwise capsules of radius
    :data:`CAPSULE_RADIUS` between consecutive ``Model.points``.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    RobotGeometry or CapsuleGeometry
        Its bodies.

    Raises
    ------
    ModelError
        A model with neither a shipped geometry nor two ``Model.points``.
    """
    name = str(getattr(model, "name", ""))
    if name.startswith("tiago"):
        return RobotGeometry.tiago()
    if name.startswith("ur5-car"):
        return RobotGeometry.ur5_car()
    if len(getattr(model, "points", None) or {}) >= 2:
        return CapsuleGeometry(radius=CAPSULE_RADIUS)
    raise ModelError(f"collision geometry: model {name!r} has neither a shipped geometry nor "
                     "two Model.points; pass robot=RobotGeometry.from_urdf(...) or "
                     "CapsuleGeometry(points=...) to Collision")


#: The radius of the capsules along ``Model.points`` for a model without a URDF.
CAPSULE_RADIUS = 0.05
