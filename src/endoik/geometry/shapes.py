"""Collision shapes: boxes, spheres, cylinders, capsules and meshes with a pose.

Each shape is a small frozen object with a 4x4 ``pose`` (the shape's frame in its parent's
frame: the world for a :class:`~endoik.geometry.Scene`, a link for the robot). Boxes are
centred at their frame's origin; cylinders and capsules are centred there with their axis along
the frame's z, as in URDF and coal. Distances are computed by coal (:meth:`Shape.coal` gives
the coal geometry; a mesh becomes its convex hull, read by coal's mesh loader, which reads STL,
OBJ and COLLADA files).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError, ShapeError
from endoik.models.spatial import rpy_matrix

__all__ = ["SHAPES", "Box", "Capsule", "Cylinder", "Mesh", "Shape", "Sphere", "pose_matrix"]

Array = NDArray[np.float64]


def pose_matrix(pose: Any, name: str = "pose") -> Array:
    """A 4x4 pose from None (identity), a 4x4 matrix, ``(xyz, rpy)`` or a mapping ``{xyz, rpy}``
    (either key may be left out).

    Parameters
    ----------
    pose : object
        The pose as given.
    name : str
        The argument's name, for messages.

    Returns
    -------
    ndarray, shape (4, 4)
        The homogeneous transform.

    Raises
    ------
    InvalidInputError, InvalidTypeError, ShapeError
        A value that is not a pose.
    """
    if pose is None:
        return np.eye(4)
    if isinstance(pose, Mapping):
        unknown = sorted(set(pose) - {"xyz", "rpy"})
        if unknown:
            raise InvalidInputError(name, f"key {unknown[0]!r}", "keys among xyz, rpy")
        xyz, rpy = pose.get("xyz", (0.0, 0.0, 0.0)), pose.get("rpy", (0.0, 0.0, 0.0))
    elif isinstance(pose, (tuple, list)) and len(pose) == 2 and not np.isscalar(pose[0]):
        xyz, rpy = pose
    else:
        try:
            arr = np.asarray(pose, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidTypeError(name, pose, "a 4x4 matrix, (xyz, rpy) or {xyz, rpy}") \
                from exc
        if arr.shape != (4, 4) or not np.all(np.isfinite(arr)):
            raise ShapeError(name, pose, "a finite 4x4 matrix, (xyz, rpy) or {xyz, rpy}")
        R = arr[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or not np.allclose(
                arr[3], [0, 0, 0, 1]) or np.linalg.det(R) < 0:
            raise InvalidInputError(name, pose, "a rigid transform (a rotation and a "
                                    "translation, last row 0 0 0 1)")
        return arr.copy()
    p = v.vector(f"{name}.xyz", xyz)
    r = v.vector(f"{name}.rpy", rpy)
    if p.size != 3:
        raise ShapeError(f"{name}.xyz", xyz, "3 numbers")
    if r.size != 3:
        raise ShapeError(f"{name}.rpy", rpy, "3 numbers (roll, pitch, yaw in radians)")
    out = np.eye(4)
    out[:3, :3] = rpy_matrix(r)
    out[:3, 3] = p
    return out


def _positive(name: str, value: Any) -> float:
    return v.real(name, value, low=0.0, low_open=True)


class Shape:
    """Root of the shapes.

    Parameters
    ----------
    pose : ndarray, shape (4, 4)
        The shape's frame.
    name : str
        Its name in labels (optional).
    """

    kind = "shape"
    pose: Array
    name: str

    def coal(self) -> Any:  # pragma: no cover - overridden
        """The coal collision geometry of the shape in its own frame."""
        raise NotImplementedError

    def bounding(self) -> tuple[Array, float]:  # pragma: no cover - overridden
        """A bounding sphere in the shape's frame: centre (3,) and radius."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:  # pragma: no cover - overridden
        raise NotImplementedError

    def outline(self) -> Array:
        """Points (V, 3) in the parent's frame whose convex hull is the shape (sampled for
        curved ones): what the HTML view draws."""
        return self._world(self._local_points())

    def _local_points(self) -> Array:  # pragma: no cover - overridden
        raise NotImplementedError

    def _world(self, pts: Array) -> Array:
        return pts @ self.pose[:3, :3].T + self.pose[:3, 3]

    def _pose(self) -> dict[str, Any] | list[list[float]]:
        """The pose as a file gives it: ``{xyz, rpy}`` where that reads back as this pose bit
        for bit, else the 4x4 matrix (so that a described scene is the same scene)."""
        from scipy.spatial.transform import Rotation

        out = {"xyz": self.pose[:3, 3].tolist(),
               "rpy": Rotation.from_matrix(self.pose[:3, :3]).as_euler("xyz").tolist()}
        exact = np.array_equal(pose_matrix(out), self.pose)
        return out if exact else self.pose.tolist()

    def moved(self, pose: Array) -> Shape:
        """The same shape with its pose pre-multiplied by ``pose`` (4, 4)."""
        import dataclasses

        return dataclasses.replace(self, pose=np.asarray(pose) @ self.pose)  # type: ignore


def _init_pose(obj: Any) -> None:
    object.__setattr__(obj, "pose", pose_matrix(obj.pose, f"{type(obj).__name__}.pose"))
    if not isinstance(obj.name, str):
        raise InvalidTypeError(f"{type(obj).__name__}.name", obj.name, "a string")


@dataclass(frozen=True, eq=False)
class Box(Shape):
    """A box centred at its frame's origin.

    Parameters
    ----------
    size : sequence of float
        The edge lengths ``(sx, sy, sz)``, positive.
    pose : pose, optional
        Its frame (see :func:`pose_matrix`; None: the identity).
    name : str
        Its name in labels.

    Raises
    ------
    InvalidInputError, InvalidTypeError, ShapeError
        A size or pose that is not valid.
    """

    size: Any = (1.0, 1.0, 1.0)
    pose: Any = None
    name: str = ""
    kind = "box"

    def __post_init__(self) -> None:
        size = v.vector("Box.size", self.size)
        if size.size != 3 or not np.all(size > 0):
            raise ShapeError("Box.size", self.size, "3 positive edge lengths")
        object.__setattr__(self, "size", tuple(float(a) for a in size))
        _init_pose(self)

    def coal(self) -> Any:
        import coal

        return coal.Box(*self.size)

    def bounding(self) -> tuple[Array, float]:
        return np.zeros(3), 0.5 * float(np.linalg.norm(self.size))

    def _local_points(self) -> Array:
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)],
                         dtype=np.float64)
        return 0.5 * signs * np.array(self.size)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "size": list(self.size), "pose": self._pose(),
                "name": self.name}


@dataclass(frozen=True, eq=False)
class Sphere(Shape):
    """A sphere centred at its frame's origin.

    Parameters
    ----------
    radius : float
        Its radius, positive.
    pose : pose, optional
        Its frame (see :func:`pose_matrix`; None: the identity).
    name : str
        Its name in labels.

    Raises
    ------
    InvalidInputError, InvalidTypeError, ShapeError
        A size or pose that is not valid.
    """

    radius: float = 0.5
    pose: Any = None
    name: str = ""
    kind = "sphere"

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive("Sphere.radius", self.radius))
        _init_pose(self)

    def coal(self) -> Any:
        import coal

        return coal.Sphere(self.radius)

    def bounding(self) -> tuple[Array, float]:
        return np.zeros(3), float(self.radius)

    def _local_points(self) -> Array:
        u, w = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
        return self.radius * np.column_stack([(np.cos(u) * np.sin(w)).ravel(),
                                              (np.sin(u) * np.sin(w)).ravel(),
                                              np.cos(w).ravel()])

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "radius": self.radius, "pose": self._pose(),
                "name": self.name}


@dataclass(frozen=True, eq=False)
class Cylinder(Shape):
    """A cylinder along its frame's z, centred at the origin.

    Parameters
    ----------
    radius : float
        Its radius, positive.
    length : float
        Its length, positive.
    pose : pose, optional
        Its frame (see :func:`pose_matrix`; None: the identity).
    name : str
        Its name in labels.

    Raises
    ------
    InvalidInputError, InvalidTypeError, ShapeError
        A size or pose that is not valid.
    """

    radius: float = 0.5
    length: float = 1.0
    pose: Any = None
    name: str = ""
    kind = "cylinder"

    def __post_init__(self) -> None:
        label = type(self).__name__
        object.__setattr__(self, "radius", _positive(f"{label}.radius", self.radius))
        object.__setattr__(self, "length", _positive(f"{label}.length", self.length))
        _init_pose(self)

    def coal(self) -> Any:
        import coal

        return coal.Cylinder(self.radius, self.length)

    def bounding(self) -> tuple[Array, float]:
        return np.zeros(3), math.hypot(self.radius, 0.5 * self.length)

    def _local_points(self) -> Array:
        a = np.linspace(0, 2 * np.pi, 25)[:-1]
        ring = np.column_stack([self.radius * np.cos(a), self.radius * np.sin(a),
                                np.zeros(a.size)])
        h = np.array([0.0, 0.0, 0.5 * self.length])
        return np.vstack([ring - h, ring + h])

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "radius": self.radius, "length": self.length,
                "pose": self._pose(), "name": self.name}


@dataclass(frozen=True, eq=False)
class Capsule(Cylinder):
    """A capsule: the points within ``radius`` of a segment of ``length`` along z."""

    kind = "capsule"

    def coal(self) -> Any:
        import coal

        return coal.Capsule(self.radius, self.length)

    def bounding(self) -> tuple[Array, float]:
        return np.zeros(3), self.radius + 0.5 * self.length

    def _local_points(self) -> Array:
        ball = Sphere(self.radius)._local_points()
        h = np.array([0.0, 0.0, 0.5 * self.length])
        return np.vstack([ball[ball[:, 2] <= 0] - h, ball[ball[:, 2] >= 0] + h])


_HULLS: dict[tuple[str, tuple[float, ...]], tuple[Any, Array]] = {}


@dataclass(frozen=True, eq=False)
class Mesh(Shape):
    """A mesh file (STL, OBJ, COLLADA; read by coal's mesh loader); distances use its convex
    hull.

    Parameters
    ----------
    path : str or path
        The mesh file.
    scale : float or sequence of float
        One number or three.
    pose : pose, optional
        Its frame (see :func:`pose_matrix`; None: the identity).
    name : str
        Its name in labels.

    Raises
    ------
    InvalidInputError, InvalidTypeError, ShapeError
        A missing file, a scale or pose that is not valid.
    """

    path: Any = ""
    scale: Any = 1.0
    pose: Any = None
    name: str = ""
    kind = "mesh"

    def __post_init__(self) -> None:
        if not isinstance(self.path, (str, os.PathLike)) or not str(self.path):
            raise InvalidTypeError("Mesh.path", self.path, "the path of an STL, OBJ or DAE file")
        path = Path(self.path)
        if not path.is_file():
            raise InvalidInputError("Mesh.path", str(self.path), "an existing mesh file")
        object.__setattr__(self, "path", str(path))
        sc = v.vector("Mesh.scale", self.scale) if not np.isscalar(self.scale) else \
            np.full(3, v.real("Mesh.scale", self.scale, low=0.0, low_open=True))
        if sc.size != 3 or not np.all(sc > 0):
            raise ShapeError("Mesh.scale", self.scale, "one or three positive numbers")
        object.__setattr__(self, "scale", tuple(float(a) for a in sc))
        _init_pose(self)

    def _load(self) -> tuple[Any, Array]:
        key = (str(Path(self.path).resolve()), tuple(self.scale))
        hit = _HULLS.get(key)
        if hit is None:
            import coal

            try:
                bvh = coal.MeshLoader().load(self.path, np.array(self.scale))
            except Exception as exc:  # coal raises its own C++ errors for unreadable files
                raise InvalidInputError("Mesh.path", self.path,
                                        f"a mesh file coal can read ({exc})") from exc
            if bvh.num_vertices < 4:
                raise InvalidInputError("Mesh.path", self.path, "a mesh with 4 vertices or "
                                        "more")
            verts = np.array(bvh.vertices(), dtype=np.float64).reshape(-1, 3)
            bvh.buildConvexHull(True, "Qt")
            hit = (bvh.convex, verts)
            _HULLS[key] = hit
        return hit

    def coal(self) -> Any:
        return self._load()[0]

    @property
    def vertices(self) -> Array:
        """The mesh's vertices (V, 3) in its frame, scaled."""
        return self._load()[1]

    def _local_points(self) -> Array:
        return self.vertices

    def bounding(self) -> tuple[Array, float]:
        verts = self.vertices
        lo, hi = verts.min(axis=0), verts.max(axis=0)
        center = 0.5 * (lo + hi)
        return center, float(np.max(np.linalg.norm(verts - center, axis=1))) * (1 + 1e-9)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "path": str(Path(self.path).resolve()),
                "scale": list(self.scale),
                "pose": self._pose(), "name": self.name}


#: The shape kinds by their name in a scene file.
SHAPES: dict[str, type[Shape]] = {"box": Box, "sphere": Sphere, "cylinder": Cylinder,
                                  "capsule": Capsule, "mesh": Mesh}
