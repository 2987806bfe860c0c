"""Task spaces: what of the raw output ``y = K(c)`` is compared with the target, eq. (10).

A :class:`Task` maps the model's raw outputs ``y`` (r,) and a flat target vector to the error
``e`` (dim,) of eq. (10), with its exact Jacobian ``Ey = de/dy`` (dim, r), so that the
solver uses ``J_e = Ey J`` in place of ``J`` in iteration (17). A task is a sequence of
components, each reading some raw outputs:

- ``linear`` (1 raw output): ``w (y_i - t)``, a coordinate (x, y, z);
- ``angle`` (1 raw output): ``w wrap(y_i - t)``, a heading, wrapped to (-pi, pi];
- ``yaw`` (2 raw outputs ``(R00, R10)``): ``w wrap(atan2(R10, R00) - t)``, the heading of a
  frame's x axis in the ground plane;
- ``rotation`` (9 raw outputs, ``R`` row-major): ``w log(R_d' R)``, the rotation vector of
  the rotation from the target orientation ``R_d`` to ``R`` (its norm is the angle between
  them, in [0, pi]), never a difference of angles.

For the 6-D pose (:meth:`Task.pose`) the raw output is ``(p (3), R row-major (9))`` = 12 values
and ``e = (w_p (p - p_d), w_o log(R_d' R))``, a 6-vector in metres and radians. A solve has
converged when ``||e|| <= tol`` with ``e`` weighted (:meth:`Task.converged`), so the position
error is at most ``tol / w_p`` and the angle at most ``tol / w_o``, and both together satisfy
``w_p^2 |p - p_d|^2 + w_o^2 angle^2 <= tol^2``.

The rotation vector is computed through an unnormalised quaternion that is linear in
``M = R_d' R`` (Shepperd's choice of the largest pivot), ``omega = 2 atan2(|v|, w) v / |v|``
with ``w >= 0``, so that the error and its Jacobian stay finite near the angle 0 and near pi.
The same formulas are written twice: here in NumPy, and as Numba scalar functions in
:mod:`endoik.kernels.task_engine` (``task_error``) for the compiled solve loop; tests hold them
equal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import (
    ChoiceError,
    InvalidInputError,
    InvalidTypeError,
    NonFiniteError,
    ShapeError,
)
from endoik.problem.rotations import (
    pose_from_xyz_rpy,
    rotation_vector,
    rpy_of,
    validate_pose,
    wrap,
)

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = [
    "COMPONENTS",
    "KIND_CODES",
    "TASKS",
    "Component",
    "Task",
    "pose",
    "pose_from_xyz_rpy",
    "rotation_vector",
    "rpy_of",
    "validate_pose",
    "wrap",
]

#: Engine codes of the component kinds (shared with :mod:`endoik.kernels.task_engine`).
KIND_CODES = {"linear": 0, "angle": 1, "yaw": 2, "rotation": 3}
_RAW = {"linear": 1, "angle": 1, "yaw": 2, "rotation": 9}
_TARGET = {"linear": 1, "angle": 1, "yaw": 1, "rotation": 9}
_ERROR = {"linear": 1, "angle": 1, "yaw": 1, "rotation": 3}
#: Components a spatial chain offers by name, for ``Task.of(...)``.
COMPONENTS = ("x", "y", "z", "yaw", "rotation")
#: Named spatial tasks.
TASKS = {"position": ("x", "y", "z"), "pose": ("x", "y", "z", "rotation"),
         "position+yaw": ("x", "y", "yaw")}


@dataclass(frozen=True)
class Component:
    """One task component: ``kind`` (``linear``, ``angle``, ``yaw``, ``rotation``), the index
    of its first raw output, its name and its weight.

    Parameters
    ----------
    kind : {"linear", "angle", "yaw", "rotation"}
        How the component is compared with its target.
    raw : int
        Index of its first raw output.
    name : str
        Its name.
    weight : float
        Its weight in the error.
    """

    kind: str
    raw: int
    name: str
    weight: float = 1.0


class Task:
    """What is compared with the target: components over the raw outputs, eq. (10).

    ``components`` is a sequence of :class:`Component`; ``r`` the number of raw outputs the
    model provides (``k`` of the model has r rows). ``dim`` is the size of the error ``e``,
    ``target_size`` that of the flat target vector (per component: 1, or 9 for a rotation:
    ``R_d`` row-major). ``spec`` (int64, (n, 4): kind code, raw index, target index, error
    index) and ``weights`` are what the compiled ``task_error`` reads.

    Parameters
    ----------
    components : sequence of Component
        The components, over disjoint raw outputs.
    r : int
        The number of raw outputs of the model.
    name : str
        The task's name.

    Examples
    --------
    >>> from endoik.problem.tasks import Task
    >>> task = Task.of("pose")
    >>> (task.r, task.dim)
    (12, 6)
    """

    def __init__(self, components: Sequence[Component], r: int, name: str = "task") -> None:
        comps = tuple(components)
        if not comps:
            raise InvalidInputError("components", comps, "at least one task component")
        r = v.integer("r", r, low=1)
        rows, t_idx, e_idx = [], 0, 0
        for c in comps:
            if not isinstance(c, Component):
                raise InvalidTypeError("components", c, "endoik.problem.tasks.Component objects")
            if c.kind not in KIND_CODES:
                raise ChoiceError("kind", c.kind, tuple(KIND_CODES))
            if not 0 <= c.raw <= r - _RAW[c.kind]:
                raise InvalidInputError("components", c, f"raw outputs within 0..{r - 1}")
            v.real(f"weight of {c.name}", c.weight, low=0.0, low_open=True)
            rows.append((KIND_CODES[c.kind], c.raw, t_idx, e_idx))
            t_idx += _TARGET[c.kind]
            e_idx += _ERROR[c.kind]
        self.components = comps
        self.r = r
        self.name = name
        self.dim = e_idx
        self.target_size = t_idx
        self.spec = np.array(rows, dtype=np.int64).reshape(-1, 4)
        self.weights = np.array([c.weight for c in comps], dtype=np.float64)
        self.identity = all(c.kind == "linear" and c.weight == 1.0 for c in comps) and \
            [c.raw for c in comps] == list(range(r))

    # --- constructors -----------------------------------------------------------------------
    @classmethod
    def identity_of(cls, r: int) -> Task:
        """``e = y - y_d``: the paper's eq. (10) on all r raw outputs."""
        return cls([Component("linear", i, f"y{i + 1}") for i in range(r)], r, "identity")

    @classmethod
    def planar(cls, *, position_weight: float = 1.0, heading_weight: float = 1.0) -> Task:
        """``(x, y, heading)`` raw outputs (a platform's pose): the heading error is wrapped."""
        return cls([Component("linear", 0, "x", position_weight),
                    Component("linear", 1, "y", position_weight),
                    Component("angle", 2, "heading", heading_weight)], 3, "planar")

    @classmethod
    def of(cls, components: Sequence[str] | str, *, position_weight: float = 1.0,
           orientation_weight: float = 1.0) -> Task:
        """A spatial task by names: ``"pose"``, ``"position"``, ``"position+yaw"`` or a tuple
        of components from ``x``, ``y``, ``z``, ``yaw``, ``rotation``.

        The raw outputs are those :meth:`raw_outputs` builds, in the order given.
        """
        if isinstance(components, str):
            if components not in TASKS:
                raise ChoiceError("task", components, tuple(TASKS))
            name, names = components, TASKS[components]
        else:
            try:
                names = tuple(components)
            except TypeError as exc:
                raise InvalidTypeError("task", components, "a task name or a tuple of "
                                       f"components from {COMPONENTS}") from exc
            name = "+".join(map(str, names))
        if not names:
            raise InvalidInputError("task", components, "at least one component")
        for c in names:
            if c not in COMPONENTS:
                raise ChoiceError("task component", c, COMPONENTS)
        if len(set(names)) != len(names):
            raise InvalidInputError("task", components, "each component at most once")
        comps, raw = [], 0
        for c in names:
            if c == "yaw":
                comps.append(Component("yaw", raw, c, orientation_weight))
                raw += 2
            elif c == "rotation":
                comps.append(Component("rotation", raw, c, orientation_weight))
                raw += 9
            else:
                comps.append(Component("linear", raw, c, position_weight))
                raw += 1
        return cls(comps, raw, name)

    @classmethod
    def pose(cls, *, position_weight: float = 1.0, orientation_weight: float = 1.0) -> Task:
        """The 6-D pose: raw ``(p, R row-major)`` (12), ``e = (w_p (p - p_d), w_o log(R_d'R))``."""
        return cls.of("pose", position_weight=position_weight,
                      orientation_weight=orientation_weight)

    @classmethod
    def position(cls, *, weight: float = 1.0) -> Task:
        """The 3-D position of the end effector."""
        return cls.of("position", position_weight=weight)

    @classmethod
    def position_yaw(cls, *, position_weight: float = 1.0, yaw_weight: float = 1.0) -> Task:
        """Planar position ``(x, y)`` and the yaw of the end effector's x axis."""
        return cls.of("position+yaw", position_weight=position_weight,
                      orientation_weight=yaw_weight)

    # --- the raw outputs of a spatial chain -------------------------------------------------
    def raw_outputs(self, R: sp.Matrix, p: sp.Matrix) -> sp.Matrix:
        """Raw outputs (r, 1) of this task from a frame's rotation ``R`` (3, 3) and origin
        ``p`` (3, 1) (SymPy), for tasks built by :meth:`of`."""
        out: list[sp.Expr] = []
        for c in self.components:
            if c.kind == "linear" and c.name in ("x", "y", "z"):
                out.append(p["xyz".index(c.name), 0])
            elif c.kind == "yaw":
                out += [R[0, 0], R[1, 0]]
            elif c.kind == "rotation":
                out += [R[i, j] for i in range(3) for j in range(3)]
            else:
                raise InvalidInputError("task", self.name, "a spatial task (Task.of)")
        return sp.Matrix(out)

    # --- targets, errors, Jacobians ---------------------------------------------------------
    @property
    def has_rotation(self) -> bool:
        return any(c.kind == "rotation" for c in self.components)

    @property
    def is_pose(self) -> bool:
        """Whether the task has x, y, z and a rotation (a target is then a 4x4 pose, and
        :meth:`pose_of` gives one)."""
        names = {c.name for c in self.components}
        return {"x", "y", "z", "rotation"} <= names

    def target(self, value: Any, name: str = "target") -> NDArray[np.float64]:
        """The flat target vector (target_size,) of a target.

        A task with a rotation component takes a 4x4 homogeneous transform (checked by
        :func:`validate_pose`), or the flat vector itself (its rotation blocks checked the
        same way). Other tasks take a vector of ``dim`` values in component
        order (angles in radians, any value: they are wrapped), or, for spatial tasks, a 4x4
        transform whose x, y, z and yaw are read.
        """
        try:
            arr = np.asarray(value, dtype=np.float64) if not isinstance(value, (str, bytes)) \
                and value is not None else None
        except (TypeError, ValueError):
            arr = None
        if self.has_rotation and arr is not None and arr.shape == (self.target_size,) \
                and self.target_size != 16:
            return self._flat(arr, name)
        if self.has_rotation or (arr is not None and arr.shape == (4, 4)):
            if not self.has_rotation and not all(c.name in COMPONENTS
                                                 for c in self.components):
                raise ShapeError(name, value, f"a vector of length {self.dim}")
            T = validate_pose(value, name)
            out: list[float] = []
            for c in self.components:
                if c.kind == "rotation":
                    out += T[:3, :3].ravel().tolist()
                elif c.kind == "yaw":
                    out.append(math.atan2(T[1, 0], T[0, 0]))
                else:
                    out.append(T["xyz".index(c.name), 3])
            return np.array(out)
        return v.vector(name, value, self.dim)

    def _flat(self, arr: NDArray[np.float64], name: str) -> NDArray[np.float64]:
        """A flat target vector checked: finite, each rotation block a proper rotation."""
        if not np.all(np.isfinite(arr)):
            raise NonFiniteError(name, arr, "finite numbers")
        for (code, _ri, ti, _ei) in self.spec:
            if code == KIND_CODES["rotation"]:
                T = np.eye(4)
                T[:3, :3] = arr[ti:ti + 9].reshape(3, 3)
                validate_pose(T, name)
        return v.own(arr)

    def error(self, y: Any, target: Any) -> NDArray[np.float64]:
        """Error ``e`` (dim,) of raw outputs ``y`` (r,) against a flat target, eq. (10)."""
        return self._evaluate(y, target, False)[0]

    def error_jacobian(self, y: Any, target: Any) -> NDArray[np.float64]:
        """Exact ``Ey = de/dy`` (dim, r)."""
        return self._evaluate(y, target, True)[1]

    def error_and_jacobian(self, y: Any, target: Any) -> tuple[NDArray[np.float64],
                                                               NDArray[np.float64]]:
        """``(e, Ey)`` together."""
        return self._evaluate(y, target, True)

    def _evaluate(self, y: Any, target: Any, want: bool) -> tuple[NDArray[np.float64],
                                                                  NDArray[np.float64]]:
        y = np.asarray(y, dtype=np.float64)
        t = np.asarray(target, dtype=np.float64)
        if y.shape != (self.r,):
            raise ShapeError("y", y, f"length {self.r}")
        if t.shape != (self.target_size,):
            raise ShapeError("target", t, f"a flat target of length {self.target_size} "
                             "(see Task.target)")
        e = np.zeros(self.dim)
        Ey = np.zeros((self.dim, self.r))
        for (code, ri, ti, ei), w in zip(self.spec, self.weights, strict=True):
            if code == 0:
                e[ei] = w * (y[ri] - t[ti])
                Ey[ei, ri] = w
            elif code == 1:
                e[ei] = w * wrap(y[ri] - t[ti])
                Ey[ei, ri] = w
            elif code == 2:
                c_, s_ = y[ri], y[ri + 1]
                n2 = c_ * c_ + s_ * s_
                e[ei] = w * wrap(math.atan2(s_, c_) - t[ti])
                if want:
                    Ey[ei, ri] = -w * s_ / n2
                    Ey[ei, ri + 1] = w * c_ / n2
            else:
                om, dR = rotation_vector(y[ri:ri + 9], t[ti:ti + 9])
                e[ei:ei + 3] = w * om
                Ey[ei:ei + 3, ri:ri + 9] = w * dR
        return e, Ey

    def converged(self, e: Any, tol: float) -> bool:
        """Whether ``||e|| <= tol`` with the weighted error ``e`` (see the module text)."""
        return bool(np.linalg.norm(np.asarray(e, dtype=np.float64)) <= tol)

    def pose_of(self, y: Any) -> NDArray[np.float64]:
        """The 4x4 pose of raw outputs ``y`` for a task with x, y, z and rotation."""
        names = {c.name: c for c in self.components}
        if not all(k in names for k in ("x", "y", "z", "rotation")):
            raise InvalidInputError("task", self.name, "a task with x, y, z and rotation "
                                    "components (such as 'pose') to give a 4x4 pose")
        y = np.asarray(y, dtype=np.float64)
        T = np.eye(4)
        ri = names["rotation"].raw
        T[:3, :3] = y[ri:ri + 9].reshape(3, 3)
        T[:3, 3] = [y[names[k].raw] for k in "xyz"]
        return T

    def describe(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"name": self.name, "r": self.r, "dim": self.dim,
                "components": [[c.kind, c.raw, c.name, c.weight] for c in self.components]}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Task) and self.describe() == other.describe()

    def __hash__(self) -> int:
        return hash(repr(self.describe()))

    def __repr__(self) -> str:
        return f"Task({self.name!r}, dim={self.dim}, r={self.r})"


def pose(problem: Any, c: Any) -> NDArray[np.float64]:
    """End-effector pose at T as a 4x4 matrix, for a problem whose task has a position and a
    rotation (``Problem.pose``).

    Parameters
    ----------
    problem : Problem
        The problem.
    c : array_like
        The configuration (s,).

    Returns
    -------
    ndarray
        The pose (4, 4).
    """
    task = getattr(problem, "task", None)
    if not isinstance(task, Task):
        raise InvalidInputError("problem", problem, "a problem with a spatial pose task")
    return task.pose_of(problem.kinematics(c))
