"""Numbers as a command line or a file gives them: lists of numbers, targets, poses.

Every number goes through :func:`endoik.expressions.parse_number`, the one number parser
(constant texts such as ``"2*pi"`` included, never ``eval``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from endoik.errors import InvalidInputError, InvalidTypeError, relabel
from endoik.expressions import parse_number

__all__ = ["POSE_FORMS", "numbers", "parse_number", "parse_target", "relabel"]


def numbers(name: str, value: Any) -> list[float]:
    """A list of numbers from a number, a constant text or a list of them (each read by
    :func:`endoik.expressions.parse_number`).

    Parameters
    ----------
    name : str
        The parameter an error names.
    value : number, str or list
        What was given.

    Returns
    -------
    list of float
        The numbers.

    Raises
    ------
    InvalidTypeError
        ``value`` is neither a number nor a non-empty list.
    InvalidInputError
        An entry that is not a number.
    """
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list | tuple) or not value:
        raise InvalidTypeError(name, value, "a list of numbers")
    return [parse_number(name, x) for x in value]


#: How a pose target may be written (on the command line and in problem files).
POSE_FORMS = ("16 numbers (a 4x4 homogeneous pose, row-major), 6 numbers x y z roll pitch yaw "
              "(metres, radians; URDF's fixed-axis rpy: R = Rz(yaw) Ry(pitch) Rx(roll)), or "
              "the 4x4 matrix as 4 rows")


def parse_target(problem: Any, value: Any, name: str = "target") -> Any:
    """The flat target of ``problem`` (checked by :meth:`~endoik.Problem.target`) from what a
    command line or a problem file gives.

    Any task takes its flat vector (``problem.dim`` numbers; for a pose task the 12 values
    ``(p, R row-major)`` that a result's ``target`` holds). A pose task (x, y, z and a
    rotation, such as TIAGo's) also takes 16 numbers, a 4x4 homogeneous pose row-major; 4
    rows of 4 numbers; 6 numbers ``x y z roll pitch yaw``; or a table ``{xyz = [...], rpy =
    [...]}``, with URDF's fixed-axis roll-pitch-yaw angles in radians (``R = Rz(yaw)
    Ry(pitch) Rx(roll)``, :func:`endoik.problem.tasks.pose_from_xyz_rpy`). A matrix that is not a
    rigid transform is refused by :func:`endoik.problem.tasks.validate_pose`.

    Parameters
    ----------
    problem : Problem
        The problem the target is for.
    value : list, table or matrix
        The target as given.
    name : str
        The parameter an error names.

    Returns
    -------
    ndarray
        The flat target, ``problem.dim`` numbers.

    Raises
    ------
    InvalidTypeError
        A table for a task that has no pose.
    InvalidInputError
        A table with other keys than ``xyz`` and ``rpy``, a pose that is not a rigid
        transform.
    ShapeError
        Rows of different lengths, or a number of values that is no form of the target.
    """
    import numpy as np

    from endoik.errors import ShapeError
    from endoik.problem.tasks import pose_from_xyz_rpy

    task = getattr(problem, "task", None)
    pose = task is not None and task.is_pose
    size = task.target_size if task is not None else problem.r
    if isinstance(value, Mapping):
        if not pose:
            raise InvalidTypeError(name, dict(value), f"a list of {problem.dim} numbers (a "
                                   "table {xyz, rpy} is a pose, and this task has none)")
        extra = sorted(set(value) - {"xyz", "rpy"})
        if extra or "xyz" not in value:
            raise InvalidInputError(name, dict(value), "a table { xyz = [x, y, z], rpy = "
                                    "[roll, pitch, yaw] } (rpy optional, default 0 0 0)")
        return problem.target(pose_from_xyz_rpy(numbers(f"{name}.xyz", value["xyz"]),
                                                numbers(f"{name}.rpy",
                                                         value.get("rpy", [0, 0, 0])), name),
                              name)
    if isinstance(value, list | tuple) and value and all(isinstance(r, list | tuple)
                                                         for r in value):
        rows = [numbers(f"{name}[{i}]", r) for i, r in enumerate(value)]
        if len({len(r) for r in rows}) != 1:
            raise ShapeError(name, value, "rows of equal length (a 4x4 pose: 4 rows of 4)")
        return problem.target(np.array(rows), name)
    nums = numbers(name, value)
    if pose and len(nums) == 16 and size != 16:
        return problem.target(np.array(nums).reshape(4, 4), name)
    if pose and len(nums) == 6 and size != 6:
        return problem.target(pose_from_xyz_rpy(nums[:3], nums[3:], name), name)
    if pose and len(nums) != size:
        raise ShapeError(name, nums, f"a pose: {POSE_FORMS}; or the flat target of {size} "
                         f"numbers (p, R row-major)")
    return problem.target(nums, name)  # a list: its error message shows the numbers
