"""Rigid transforms for the output map ``k(q, x)`` of eq. (1): SO(3)/SE(3) in SymPy and NumPy.

A serial chain is a :class:`Chain`: constant 4x4 transforms (NumPy) alternating with joints
that rotate about, or slide along, a unit axis. :meth:`Chain.forward` turns it into SymPy
expressions of the joint symbols with small expressions in mind, since kernels are generated
from them: consecutive constant transforms are multiplied numerically first, numeric entries
stay floats (round-off zeros below :data:`CHOP` are dropped), and a joint contributes only
``cos``/``sin`` of its own symbol (revolute) or the symbol itself (prismatic). Nothing is
simplified afterwards.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = [
    "CHOP",
    "Chain",
    "Frame",
    "Joint",
    "rot_x",
    "rot_z",
    "rpy_matrix",
    "sym_matrix",
    "transform",
    "translation",
]

#: Numeric entries of constant transforms with ``|v| < CHOP`` are round-off (``cos(pi/2)`` in
#: double precision is 6e-17) and become exact zeros.
CHOP = 1e-10

JOINT_KINDS = ("revolute", "prismatic")


def rpy_matrix(rpy: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
    """URDF rotation of roll-pitch-yaw angles: ``Rz(yaw) Ry(pitch) Rx(roll)``, shape (3, 3).

    Parameters
    ----------
    rpy : array_like
        Roll, pitch and yaw (3,), radians.

    Returns
    -------
    ndarray
        The rotation (3, 3).
    """
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp_, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
        [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
        [-sp_, cp * sr, cp * cr],
    ])


def transform(R: NDArray[np.float64] | None = None,
              p: Sequence[float] | NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """Homogeneous 4x4 transform of a rotation ``R`` (3, 3) and a translation ``p`` (3,).

    Parameters
    ----------
    R : ndarray, optional
        The rotation (3, 3), default identity.
    p : array_like, optional
        The translation (3,), default zero.

    Returns
    -------
    ndarray
        The transform (4, 4).
    """
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = np.asarray(p, dtype=np.float64)
    return T


def translation(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> NDArray[np.float64]:
    """Pure translation as a 4x4 transform.

    Parameters
    ----------
    x, y, z : float
        The translation.

    Returns
    -------
    ndarray
        The transform (4, 4).
    """
    return transform(None, (x, y, z))


def rot_z(angle: float) -> NDArray[np.float64]:
    """Rotation about z by ``angle`` as a 4x4 transform.

    Parameters
    ----------
    angle : float
        Radians.

    Returns
    -------
    ndarray
        The transform (4, 4).
    """
    c, s = np.cos(angle), np.sin(angle)
    return transform(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))


def rot_x(angle: float) -> NDArray[np.float64]:
    """Rotation about x by ``angle`` as a 4x4 transform.

    Parameters
    ----------
    angle : float
        Radians.

    Returns
    -------
    ndarray
        The transform (4, 4).
    """
    c, s = np.cos(angle), np.sin(angle)
    return transform(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]))


def _number(v: float) -> sp.Expr:
    """A numeric constant for SymPy: exact 0 and +-1, otherwise a float."""
    if abs(v) < CHOP:
        return sp.Integer(0)
    if v == 1.0:
        return sp.Integer(1)
    if v == -1.0:
        return sp.Integer(-1)
    return sp.Float(float(v))


def sym_matrix(a: NDArray[np.float64]) -> sp.Matrix:
    """A numeric matrix as SymPy: floats, with exact 0 and +-1 (see :data:`CHOP`).

    Parameters
    ----------
    a : ndarray
        A numeric matrix.

    Returns
    -------
    sympy.Matrix
        The same matrix in SymPy.
    """
    return sp.Matrix(a.shape[0], a.shape[1], [_number(v) for v in a.ravel()])


@dataclass(frozen=True)
class Joint:
    """One moving joint: rotation about (``revolute``) or translation along (``prismatic``)
    the unit ``axis`` (3,) of its own frame by the joint variable named ``name``.

    ``limits`` is ``(lower, upper)`` or None (a continuous joint); ``link`` names the frame
    the joint moves (the child link); ``velocity`` is the largest joint speed (a URDF's
    ``<limit velocity>``, rad/s or m/s), or None when not known.

    Parameters
    ----------
    name : str
        The joint variable's name.
    kind : {"revolute", "prismatic"}
        How the joint moves.
    axis : tuple of float
        The unit axis (3,) in the joint's frame.
    limits : tuple of float, optional
        ``(lower, upper)``; None for a continuous joint.
    link : str
        The child link.
    velocity : float, optional
        The largest joint speed.
    """

    name: str
    kind: str
    axis: tuple[float, float, float]
    limits: tuple[float, float] | None = None
    link: str = ""
    velocity: float | None = None

    def motion(self, q: sp.Symbol) -> tuple[sp.Matrix, sp.Matrix]:
        """``(R, p)`` of the joint's own motion for the joint variable ``q``."""
        a = np.asarray(self.axis, dtype=np.float64)
        if self.kind == "prismatic":
            return sp.eye(3), sp.Matrix([_number(v) for v in a]) * q
        c, s = sp.cos(q), sp.sin(q)
        K = sym_matrix(np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]))
        aa = sym_matrix(np.outer(a, a))
        # Rodrigues: c I + s [a]x + (1 - c) a a'; an axis along x, y or z gives the usual
        # three-term matrix because SymPy cancels c + (1 - c) to 1.
        R = c * sp.eye(3) + s * K + (1 - c) * aa
        return R.applyfunc(lambda e: sp.expand(e)), sp.zeros(3, 1)


@dataclass(frozen=True)
class Frame:
    """A frame of the chain in the chain's base coordinates: rotation ``R`` (3, 3) and origin
    ``p`` (3, 1) in SymPy, named by its link.

    Parameters
    ----------
    name : str
        The link.
    R : sympy.Matrix
        Rotation (3, 3) in the chain's base coordinates.
    p : sympy.Matrix
        Origin (3, 1) in the chain's base coordinates.
    """

    name: str
    R: sp.Matrix
    p: sp.Matrix


@dataclass(frozen=True)
class Chain:
    """A serial chain ``T = C0 J1(q1) C1 J2(q2) ... Jp(qp) Cp``: ``constants`` (p + 1 numeric
    4x4 transforms) around the ``joints`` (p). The same representation serves URDF and DH.

    Parameters
    ----------
    joints : tuple of Joint
        The moving joints (p).
    constants : tuple of ndarray
        The p + 1 constant 4x4 transforms around them.
    source : str
        Where the chain came from (a file name), for messages.
    base, tip : str
        The names of the first and last frames.
    """

    joints: tuple[Joint, ...]
    constants: tuple[NDArray[np.float64], ...]
    source: str = "chain"
    base: str = "base"
    tip: str = "tip"

    def __post_init__(self) -> None:
        if len(self.constants) != len(self.joints) + 1:
            raise ValueError("a chain needs one more constant transform than joints")

    def forward(self, symbols: Sequence[sp.Symbol]) -> tuple[Frame, list[tuple[str, sp.Matrix]]]:
        """The tip frame and the joint origins, in base coordinates, as SymPy expressions.

        Returns ``(tip, points)``: ``tip`` a :class:`Frame`, ``points`` a list of
        ``(link name, p (3, 1))``, the origin of each joint's child link (where its axis is).
        Rotation entries are sums of products of constants with ``cos``/``sin`` of the joint
        symbols (each joint's motion and the constant after it are multiplied first, so a
        joint costs one symbolic 3x3 product); nothing is simplified.
        """
        if len(symbols) != len(self.joints):
            raise ValueError("one symbol per joint")
        R = sym_matrix(self.constants[0][:3, :3])
        p = sym_matrix(self.constants[0][:3, 3:4])
        points: list[tuple[str, sp.Matrix]] = []
        for joint, q, C in zip(self.joints, symbols, self.constants[1:], strict=True):
            Rj, pj = joint.motion(q)
            points.append((joint.link or joint.name, p + R * pj if pj != sp.zeros(3, 1) else p))
            Rl = Rj * sym_matrix(C[:3, :3])
            pl = Rj * sym_matrix(C[:3, 3:4]) + pj
            p = p + R * pl
            R = R * Rl
        return Frame(self.tip, R, p), points

    def numeric(self, values: Sequence[float]) -> NDArray[np.float64]:
        """The tip transform (4, 4) at joint values ``values``, in NumPy (for checks)."""
        T = self.constants[0].copy()
        for joint, q, C in zip(self.joints, values, self.constants[1:], strict=True):
            a = np.asarray(joint.axis, dtype=np.float64)
            M = np.eye(4)
            if joint.kind == "prismatic":
                M[:3, 3] = a * q
            else:
                K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
                M[:3, :3] = np.eye(3) + np.sin(q) * K + (1.0 - np.cos(q)) * (K @ K)
            T = T @ M @ C
        return T
