"""The output map ``k(q, x)`` of eq. (1) of a mounted chain, held as numbers.

A :class:`ChainKinematics` is what a :class:`~endoik.problem.model.Model` of a chain mounted on
a platform (:func:`~endoik.models.mounting.mount_chain`) holds in place of SymPy expressions
of its output: the chain's joint kinds, axes and constant transforms, the mount, the tool and
the task's layout. The compiled kernels read these as run-time numbers
(:mod:`endoik.kernels.chain`), so that their text, and the kernel cache's key, depend only on
the sizes (:attr:`ChainKinematics.layout`); a moved mount or new link lengths reuse the same
compiled module. The symbolic output and points are built only when something asks for them
(:meth:`ChainKinematics.outputs`), as the reference the compiled kernels are checked against.
"""

from __future__ import annotations

import hashlib
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.models.spatial import CHOP, Chain

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
    from endoik.problem.tasks import Task
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["ChainKinematics", "end_selection"]

#: Numbers before the first joint's and per joint (:mod:`endoik.kernels.chain`).
HEAD, PER_JOINT = 16, 16


def end_selection(task: Task) -> tuple[int, ...]:
    """The raw outputs of ``task`` as entries of the end frame's 12 numbers (position, then
    the rotation row-major), as :meth:`~endoik.problem.tasks.Task.raw_outputs` lays them out.

    Parameters
    ----------
    task : Task
        A spatial task (:meth:`~endoik.problem.tasks.Task.of`).

    Returns
    -------
    tuple of int
        One index (0..11) per raw output.

    Raises
    ------
    InvalidInputError
        A task that is not a spatial one.
    """
    out: list[int] = []
    for c in task.components:
        if c.kind == "linear" and c.name in ("x", "y", "z"):
            out.append("xyz".index(c.name))
        elif c.kind == "yaw":
            out += [3, 6]
        elif c.kind == "rotation":
            out += list(range(3, 12))
        else:
            raise InvalidInputError("task", task.name, "a spatial task (Task.of)")
    return tuple(out)


def _rows(T: NDArray[np.float64]) -> list[float]:
    """The 3x4 block ``[R | t]`` of a 4x4 transform, row-major, with round-off zeros exact
    (as :func:`~endoik.models.spatial.sym_matrix` makes them)."""
    return [_chop(v) for v in np.asarray(T, dtype=np.float64)[:3, :4].ravel()]


def _chop(v: float) -> float:
    """``v`` as a float, 0 when below :data:`~endoik.models.spatial.CHOP`."""
    return 0.0 if abs(v) < CHOP else float(v)


class ChainKinematics:
    """The output ``k`` of ``chain`` mounted at ``mount`` on ``platform`` for ``task``, as
    numbers (see the module's text).

    Parameters
    ----------
    chain : Chain
        The arm.
    platform : Model or None
        The platform (its output the planar pose), or None for a stationary arm.
    mount : ndarray
        The 4x4 transform of the arm's base in the platform's frame.
    task : Task
        What the end effector is compared with.
    arm : {"driven", "static"}
        Whether the joints are postures (after the platform's) or the constants ``x``.
    joints : list of sympy.Symbol
        The joints' symbols.
    """

    def __init__(self, chain: Chain, platform: Model | None, mount: NDArray[np.float64],
                 task: Task, arm: str, joints: list[sp.Symbol]) -> None:
        self.chain = chain
        self._platform = platform
        self.mount = np.array(mount, dtype=np.float64)
        self.task = task
        self.arm = arm
        self._joints = list(joints)
        self.selection = end_selection(task)

    @property
    def platform(self) -> Model | None:
        """The platform's model, or None for a stationary arm."""
        return self._platform

    @property
    def joints(self) -> list[sp.Symbol]:
        """The joints' symbols."""
        return self._joints

    @property
    def r(self) -> int:
        """Raw outputs of the task."""
        return len(self.selection)

    @property
    def p(self) -> int:
        """Joints of the chain."""
        return len(self.chain.joints)

    @property
    def n0(self) -> int:
        """Postures of the platform (0 for a stationary arm)."""
        return self.platform.n if self.platform is not None else 0

    @cached_property
    def numbers(self) -> NDArray[np.float64]:
        """The chain's numbers in the layout of :mod:`endoik.kernels.chain`."""
        base = self.mount @ self.chain.constants[0]
        out = [float(self.p), *(_chop(v) for v in self.mount[:3, 3]), *_rows(base)]
        for joint, C in zip(self.chain.joints, self.chain.constants[1:], strict=True):
            a = np.asarray(joint.axis, dtype=np.float64)
            out += [0.0 if joint.kind == "revolute" else 1.0, *(_chop(v) for v in a),
                    *_rows(C)]
        arr = np.array(out, dtype=np.float64)
        arr.setflags(write=False)
        return arr

    @cached_property
    def pose(self) -> sp.Matrix:
        """The platform's planar pose ``(x, y, heading)`` (3, 1) in its postures (SymPy),
        or an empty matrix for a stationary arm."""
        return sp.Matrix(self.platform.k) if self.platform is not None else sp.zeros(0, 1)

    @cached_property
    def layout(self) -> str:
        """What the compiled kernels' text depends on: the arm's mode, the task's raw outputs
        and the platform's pose expressions, never a number of the chain nor its number of
        joints (counted at run time, static or driven)."""
        text = "|".join([
            "chain", self.arm, "any",
            ",".join(map(str, self.selection)),
            sp.srepr(self.pose) if self.platform is not None else "stationary",
        ])
        return hashlib.sha256(text.encode()).hexdigest()

    def outputs(self) -> tuple[sp.Matrix, dict[str, sp.Matrix]]:
        """The symbolic output ``k`` (r, 1) and the named points, as SymPy expressions of
        the postures and joints (the reference the compiled kernels are checked against).

        Returns
        -------
        tuple
            ``(k, points)``.
        """
        from endoik.models.mounting import in_world

        R, p, pts = in_world(self.chain, self.platform, self.mount, self.joints)
        return self.task.raw_outputs(R, p), pts

    def point_names(self) -> list[str]:
        """The names of the named points, in their order (as :meth:`outputs` gives them).

        Returns
        -------
        list of str
        """
        names = ["platform"] if self.n0 else []
        names.append("mount")
        names += [j.link or j.name for j in self.chain.joints]
        names.append(self.chain.tip)
        return list(dict.fromkeys(names))

    def points_at(self, pose: Any, x: Any) -> NDArray[np.float64]:
        """The named points (number of points, 3) at the platform's planar pose ``pose``
        (3,) (ignored for a stationary arm) and joints ``x`` (p,), in NumPy.

        Parameters
        ----------
        pose : array_like
            ``(x, y, heading)`` of the platform.
        x : array_like
            The joints' values.

        Returns
        -------
        ndarray
            One row per name of :meth:`point_names`.
        """
        px, py, th = (float(v) for v in pose) if self.n0 else (0., 0., 0.)
        c, s = np.cos(th), np.sin(th)
        P = np.array([[c, -s, 0.0, px], [s, c, 0.0, py], [0.0, 0.0, 1.0, 0.0],
                      [0.0, 0.0, 0.0, 1.0]])
        B = P @ self.mount
        pts: dict[str, NDArray[np.float64]] = {}
        if self.n0:
            pts["platform"] = P[:3, 3].copy()
        pts["mount"] = B[:3, 3].copy()
        T = B @ self.chain.constants[0]
        for joint, q, C in zip(self.chain.joints, np.asarray(x, dtype=np.float64),
                               self.chain.constants[1:], strict=True):
            T = T @ _motion(joint.kind, joint.axis, float(q))
            pts[joint.link or joint.name] = T[:3, 3].copy()
            T = T @ C
        pts[self.chain.tip] = T[:3, 3].copy()
        return np.array([pts[nm] for nm in self.point_names()])


def _motion(kind: str, axis: tuple[float, float, float], q: float) -> NDArray[np.float64]:
    """The 4x4 motion of one joint by ``q``."""
    a = np.asarray(axis, dtype=np.float64)
    M = np.eye(4)
    if kind == "prismatic":
        M[:3, 3] = a * q
    else:
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        M[:3, :3] = np.eye(3) + np.sin(q) * K + (1.0 - np.cos(q)) * (K @ K)
    return M

