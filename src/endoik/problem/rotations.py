"""Rotations of the pose task (10): angles, rotation vectors, roll-pitch-yaw and poses.

The rotation component of a task compares ``R`` with ``R_d`` by the rotation vector
``log(R_d' R)``, whose exact derivative by ``R`` the solver's Jacobian needs; a pose target is
a checked 4x4 homogeneous transform.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError, NonFiniteError, ShapeError

__all__ = ["ROTATION_TOL", "pose_from_xyz_rpy", "rotation_vector", "rpy_of", "validate_pose",
           "wrap"]

#: Tolerance of :func:`validate_pose` on ``R' R = I`` and ``det R = 1``.
ROTATION_TOL = 1e-6


def wrap(angle: Any) -> Any:
    """An angle wrapped to (-pi, pi] (elementwise).

    Parameters
    ----------
    angle : float or array_like
        Radians.

    Returns
    -------
    float or ndarray
        The wrapped angle(s).
    """
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=np.float64), 2.0 * np.pi)


def _skewless_quaternion(M: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                           NDArray[np.float64]]:
    """Unnormalised quaternion ``(w, x, y, z)`` = ``2 r`` times that of ``M``, linear in
    ``M`` on each of Shepperd's four branches, and its derivative (4, 9) by ``M`` row-major."""
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    piv = int(np.argmax([tr, M[0, 0], M[1, 1], M[2, 2]]))
    Q = np.zeros((4, 9))

    def put(row: int, terms: Sequence[tuple[int, int, float]]) -> None:
        for a, b, sgn in terms:
            Q[row, 3 * a + b] += sgn

    skew = {1: [(2, 1, 1.0), (1, 2, -1.0)], 2: [(0, 2, 1.0), (2, 0, -1.0)],
            3: [(1, 0, 1.0), (0, 1, -1.0)]}
    sym = {(1, 2): [(0, 1, 1.0), (1, 0, 1.0)], (1, 3): [(0, 2, 1.0), (2, 0, 1.0)],
           (2, 3): [(1, 2, 1.0), (2, 1, 1.0)]}
    if piv == 0:
        put(0, [(0, 0, 1.0), (1, 1, 1.0), (2, 2, 1.0)])
        for i in (1, 2, 3):
            put(i, skew[i])
        const = np.array([1.0, 0.0, 0.0, 0.0])
    else:
        i = piv
        signs = [1.0 if k == i - 1 else -1.0 for k in range(3)]
        put(i, [(k, k, signs[k]) for k in range(3)])
        put(0, skew[i])
        for j in (1, 2, 3):
            if j != i:
                put(j, sym[(min(i, j), max(i, j))])
        const = np.zeros(4)
        const[i] = 1.0
    q = const + Q @ M.ravel()
    return q, Q


def _omega(q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rotation vector of the unnormalised quaternion ``q`` and its derivative (3, 4)."""
    w = q[0]
    vec = q[1:].copy()
    sgn = 1.0
    if w < 0.0:
        sgn = -1.0
        w = -w
        vec = -vec
    s = float(np.sqrt(vec @ vec))
    D = np.zeros((3, 4))
    if s < 0.05 * w:
        t = s / w
        t2 = t * t
        g = 1.0 + t2 * (-1 / 3 + t2 * (1 / 5 + t2 * (-1 / 7 + t2 * (1 / 9 + t2 * (
            -1 / 11 + t2 * (1 / 13 + t2 * (-1 / 15)))))))
        h = -2 / 3 + t2 * (4 / 5 + t2 * (-6 / 7 + t2 * (8 / 9 + t2 * (-10 / 11 + t2 * (
            12 / 13 + t2 * (-14 / 15))))))
        phi = 2.0 * g / w
        dv = phi * np.eye(3) + (2.0 * h / w**3) * np.outer(vec, vec)
    else:
        phi = 2.0 * math.atan2(s, w) / s
        dphi_ds = (2.0 * w / (s * s + w * w) - phi) / s
        dv = phi * np.eye(3) + (dphi_ds / s) * np.outer(vec, vec)
    dphi_dw = -2.0 / (s * s + w * w)
    D[:, 1:] = dv * sgn
    D[:, 0] = vec * dphi_dw * sgn
    return phi * vec, D


def rotation_vector(R: Any, Rd: Any = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Rotation vector ``log(R_d' R)`` (3,) and its exact derivative by ``R`` row-major (3, 9).

    ``R`` may be any 3x3 matrix near SO(3) (the formula extends off the group smoothly on each
    of Shepperd's branches); ``Rd`` defaults to the identity.

    Parameters
    ----------
    R : array_like
        (3, 3), near SO(3).
    Rd : array_like, optional
        (3, 3) the target rotation, default identity.

    Returns
    -------
    w : ndarray
        The rotation vector (3,).
    dw : ndarray
        Its derivative by ``R`` row-major (3, 9).
    """
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    Rd = np.eye(3) if Rd is None else np.asarray(Rd, dtype=np.float64).reshape(3, 3)
    M = Rd.T @ R
    q, Q = _skewless_quaternion(M)
    om, D = _omega(q)
    dM = D @ Q  # (3, 9) by M
    # M_ad = sum_c Rd_ca R_cd, so d/dR_cd = sum_a dM_ad Rd_ca
    dR = np.einsum("kad,ca->kcd", dM.reshape(3, 3, 3), Rd).reshape(3, 9)
    return om, dR


def pose_from_xyz_rpy(xyz: Any, rpy: Any, name: str = "target") -> NDArray[np.float64]:
    """The 4x4 pose of a position ``xyz`` and URDF's roll-pitch-yaw angles ``rpy`` (radians).

    The angles are fixed-axis X-Y-Z, as in a URDF origin: ``R = Rz(yaw) Ry(pitch) Rx(roll)``
    (roll about the world x axis first, then pitch about y, then yaw about z).

    Parameters
    ----------
    xyz : array_like
        The position (3,).
    rpy : array_like
        Roll, pitch and yaw (3,), radians.
    name : str
        The name in messages.

    Returns
    -------
    ndarray
        The pose (4, 4).

    Raises
    ------
    InvalidInputError
        ``xyz`` or ``rpy`` not three finite numbers.
    """
    p = v.vector(f"{name}.xyz", xyz, 3)
    r, pt, y = v.vector(f"{name}.rpy", rpy, 3)
    cr, sr, cp, sp_, cy, sy = (math.cos(r), math.sin(r), math.cos(pt), math.sin(pt),
                               math.cos(y), math.sin(y))
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                 [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                 [-sp_, cp * sr, cp * cr]]
    T[:3, 3] = p
    return T


def rpy_of(R: Any) -> NDArray[np.float64]:
    """URDF's roll-pitch-yaw angles ``(roll, pitch, yaw)`` of a rotation matrix (the inverse
    of :func:`pose_from_xyz_rpy`; pitch in [-pi/2, pi/2], and at pitch = +-pi/2, where only
    roll -+ yaw is defined, roll = 0).

    Parameters
    ----------
    R : array_like
        A rotation matrix (3, 3).

    Returns
    -------
    ndarray
        ``(roll, pitch, yaw)`` (3,).
    """
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if math.hypot(R[0, 0], R[1, 0]) < 1e-12:
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def validate_pose(value: Any, name: str = "target") -> NDArray[np.float64]:
    """A 4x4 homogeneous transform checked: finite, bottom row ``0 0 0 1``, rotation with
    ``||R' R - I|| <= 1e-6`` and ``det R = 1`` within 1e-6.

    Parameters
    ----------
    value : array_like
        The transform.
    name : str
        The name in messages.

    Returns
    -------
    ndarray
        The transform (4, 4).

    Raises
    ------
    InvalidInputError
        Not a 4x4 homogeneous transform with a rotation in SO(3).
    """
    if isinstance(value, (str, bytes)) or value is None:
        raise InvalidTypeError(name, value, "a 4x4 homogeneous transform")
    try:
        T = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "a 4x4 homogeneous transform") from exc
    if T.shape != (4, 4):
        raise ShapeError(name, value, f"a 4x4 homogeneous transform, not shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise NonFiniteError(name, value, "a 4x4 transform of finite numbers")
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > 1e-12:
        raise InvalidInputError(name, T[3].tolist(), "bottom row 0 0 0 1 of a 4x4 transform")
    R = T[:3, :3]
    orth = float(np.linalg.norm(R.T @ R - np.eye(3)))
    if orth > ROTATION_TOL:
        raise InvalidInputError(name, R.tolist(), f"an orthonormal rotation block "
                                f"(||R'R - I|| = {orth:.3g} > {ROTATION_TOL:g})")
    det = float(np.linalg.det(R))
    if abs(det - 1.0) > ROTATION_TOL:
        raise InvalidInputError(name, R.tolist(), f"a proper rotation (det R = {det:.6g}, "
                                "expected +1: a reflection is not a pose)")
    return np.ascontiguousarray(T)
