"""Arms from Denavit-Hartenberg tables, standard and modified, as a serial chain.

A row is ``(a, alpha, d, theta)`` with lengths in metres and angles in radians, plus its joint
kind: ``"revolute"`` (theta is the joint variable, the row's theta its offset) or
``"prismatic"`` (d is the joint variable, the row's d its offset).

- standard (distal): ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``;
- modified (proximal, Craig): ``T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i)``, the
  row holding ``(a_{i-1}, alpha_{i-1}, d_i, theta_i)``.

Both become the :class:`~endoik.models.spatial.Chain` that URDF arms use, so everything after it
(mounting, tasks, kernels) is the same.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.models.spatial import Chain, Joint, rot_x, rot_z, translation
from endoik.problem.model import Model

__all__ = ["CONVENTIONS", "DHRow", "dh_chain", "from_dh"]

CONVENTIONS = ("standard", "modified")
KINDS = ("revolute", "prismatic")

DHRow = Mapping[str, Any] | Sequence[Any]


def _row(i: int, row: DHRow) -> tuple[float, float, float, float, str, str | None,
                                      tuple[float, float] | None, float | None]:
    """``(a, alpha, d, theta, kind, name, limits, velocity)`` of one table row, checked."""
    where = f"table[{i}]"
    if isinstance(row, Mapping):
        unknown = sorted(set(row) - {"a", "alpha", "d", "theta", "kind", "name", "limits",
                                     "velocity"})
        if unknown:
            raise InvalidInputError(where, row, "keys a, alpha, d, theta, kind, name, limits, "
                                    f"velocity (unknown: {', '.join(unknown)})")
        vals = [row.get(k, 0.0) for k in ("a", "alpha", "d", "theta")]
        kind = row.get("kind", "revolute")
        name = row.get("name")
        limits = row.get("limits")
        velocity = row.get("velocity")
    elif isinstance(row, (list, tuple)) and len(row) in (4, 5):
        vals = list(row[:4])
        kind = row[4] if len(row) == 5 else "revolute"
        name, limits, velocity = None, None, None
    else:
        raise InvalidTypeError(where, row, "(a, alpha, d, theta[, kind]) or a mapping")
    try:
        nums = [float(x) for x in vals]
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(where, row, "real numbers a, alpha, d, theta") from exc
    if isinstance(vals[0], bool) or not np.all(np.isfinite(nums)):
        raise InvalidInputError(where, row, "finite numbers a, alpha, d, theta")
    if kind not in KINDS:
        raise ChoiceError(f"{where} kind", kind, KINDS)
    if name is not None and (not isinstance(name, str) or not name):
        raise InvalidTypeError(f"{where} name", name, "a non-empty string")
    if limits is not None:
        try:
            lo, hi = (float(b) for b in limits)
        except (TypeError, ValueError) as exc:
            raise InvalidTypeError(f"{where} limits", limits, "(lower, upper)") from exc
        if not lo <= hi:
            raise InvalidInputError(f"{where} limits", limits, "lower <= upper")
        limits = (lo, hi)
    if velocity is not None:
        if isinstance(velocity, bool) or not isinstance(velocity, (int, float)):
            raise InvalidTypeError(f"{where} velocity", velocity, "a positive number")
        if not 0 < float(velocity) < np.inf:
            raise InvalidInputError(f"{where} velocity", velocity, "a positive number")
        velocity = float(velocity)
    return nums[0], nums[1], nums[2], nums[3], kind, name, limits, velocity


def dh_chain(table: Sequence[DHRow], *, convention: str = "standard",
             tool: Any = None) -> Chain:
    """The serial chain of a DH table; ``tool`` an optional constant 4x4 after the last row.

    Joint names default to ``q1``, ``q2``, ...

    Parameters
    ----------
    table : sequence
        DH rows, as for :func:`from_dh`.
    convention : {"standard", "modified"}
        The DH convention of the rows.
    tool : array_like, optional
        A constant 4x4 transform after the last row.

    Returns
    -------
    Chain
        The serial chain.
    """
    if convention not in CONVENTIONS:
        raise ChoiceError("convention", convention, CONVENTIONS)
    if isinstance(table, (str, bytes)) or not isinstance(table, Sequence) or not table:
        raise InvalidTypeError("table", table, "a non-empty sequence of DH rows")
    if len(table) > 50:
        raise InvalidInputError("table", f"{len(table)} rows", "at most 50 rows")
    rows = [_row(i, row) for i, row in enumerate(table)]
    joints: list[Joint] = []
    constants = [np.eye(4)]
    z = (0.0, 0.0, 1.0)
    for i, (a, alpha, d, theta, kind, name, limits, velocity) in enumerate(rows):
        nm = name or f"q{i + 1}"
        fixed_z = translation(z=d) if kind == "revolute" else rot_z(theta)
        offset = rot_z(theta) if kind == "revolute" else translation(z=d)
        after = translation(x=a) @ rot_x(alpha)
        if convention == "modified":
            constants[-1] = constants[-1] @ after
        # the offset along/about z commutes with the joint's own motion about/along z
        joints.append(Joint(nm, kind, z, limits, f"link{i + 1}", velocity))
        constants.append(offset @ fixed_z @ (after if convention == "standard" else np.eye(4)))
    if tool is not None:
        from endoik.models.mounting import mount_transform

        constants[-1] = constants[-1] @ mount_transform(tool)
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise InvalidInputError("table", names, "distinct joint names")
    return Chain(tuple(joints), tuple(constants), source="DH table", base="base", tip="tool")


def from_dh(table: Sequence[DHRow], *, convention: str = "standard",
            platform: Any = "unicycle", mount: Any = None, task: Any = "pose",
            arm: str = "driven", tool: Any = None, name: str = "dh-arm",
            platform_velocity: Any = None, kinematics: str = "chain") -> Model:
    """A mobile manipulator (eq. 1) whose arm is given by a DH table.

    ``table`` rows are ``(a, alpha, d, theta)``, ``(a, alpha, d, theta, kind)`` or mappings
    with keys ``a``, ``alpha``, ``d``, ``theta``, ``kind``, ``name``, ``limits`` and
    ``velocity`` (the joint's largest speed, which then bounds its rate). ``platform``,
    ``mount``, ``task``, ``arm`` (default ``"driven"``) and ``platform_velocity`` as in
    :func:`~endoik.models.from_urdf`; a row's ``velocity`` limits its joint's rate.

    Parameters
    ----------
    table : sequence
        The DH rows.
    convention : {"standard", "modified"}
        The DH convention of the rows.
    platform, mount, task, arm, platform_velocity, kinematics
        As for :func:`~endoik.models.mounting.mount_chain`.
    tool : array_like, optional
        A constant 4x4 transform after the last row.
    name : str
        The model's name.

    Returns
    -------
    Model
        The mobile manipulator's kinematics.
    """
    from endoik.models.mounting import mount_chain

    chain = dh_chain(table, convention=convention, tool=tool)
    return mount_chain(chain, platform=platform, mount=mount, task=task, arm=arm, name=name,
                       description=f"{len(chain.joints)}-joint {convention} DH arm",
                       platform_velocity=platform_velocity, kinematics=kinematics)
