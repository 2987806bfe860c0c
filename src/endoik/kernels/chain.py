"""Compiled forward kinematics of a serial chain read from arrays: ``k``, ``C``, ``D`` of eq. (6).

This file is a template, like :mod:`endoik.kernels.task_engine`: :mod:`endoik.kernels.source`
writes it into the kernel module of a model whose arm is a chain held as numbers (see
:class:`endoik.models.kinematics.ChainKinematics`), so that the module's text depends on the
sizes of the chain, never on its numbers. It is also importable on its own (tests compare it
with the symbolic model and with Pinocchio).

The chain's numbers follow the platform's parameters in ``prm``, from offset ``o``:
``prm[o]`` the number of joints p; ``prm[o+1:o+4]`` the mount's translation in the platform's
frame (for the named points); ``prm[o+4:o+16]`` the 3x4 transform ``[R | t]`` (row-major) of
the mount times the chain's first constant; then per joint 16 numbers: its kind
(:data:`CHAIN_REVOLUTE` or :data:`CHAIN_PRISMATIC`), its unit axis (3) in its own frame, and
the 3x4 constant transform after it (the last one holding the tool).

The end frame is written as 12 numbers, the position and the rotation row-major (the layout of
:meth:`endoik.problem.tasks.Task.raw_outputs`: the raw output ``i`` of a task is entry
``sel[i]`` of these 12), with its derivatives by the platform's planar pose ``(x, y,
heading)`` and by each joint, by the recursive (geometric) Jacobian: a revolute joint with
world axis ``w`` through ``o`` moves the position by ``w x (p - o)`` and the rotation by
``[w]x R``, a prismatic joint moves the position by ``w``; the heading turns about the world's
z axis through the platform's point. The cost is linear in the number of joints.
"""

import math

from numba import njit

CHAIN_REVOLUTE = 0.0
CHAIN_PRISMATIC = 1.0
#: Numbers before the first joint's, and per joint.
CHAIN_HEAD = 16
CHAIN_JOINT = 16


@njit(cache=True, inline="always")
def chain_space(p):
    """Numbers of the buffer of :func:`chain_frames` for ``p`` joints.

    Parameters
    ----------
    p : int
        The chain's joints.

    Returns
    -------
    int
    """
    return 21 + 6 * p


@njit(cache=True, _nrt=False)  # type: ignore[call-overload]
def chain_frames(px, py, th, qj, prm, o, want, end, dpose, djoint, ws):
    """End frame (12,) of the chain at platform pose ``(px, py, th)`` and joints ``qj`` (p,)
    into ``end``; with ``want``, its derivatives by the pose into ``dpose`` (12, 3) and by the
    joints into ``djoint`` (12, p). ``ws`` is a buffer of :func:`chain_space` numbers; nothing
    is allocated.

    Parameters
    ----------
    px, py, th : float
        The platform's planar pose (0 for a stationary arm).
    qj : ndarray
        The joints' values (p,).
    prm : ndarray
        The kernels' parameters, the chain's numbers from ``o`` (see the module's text).
    o : int
        Where the chain's numbers start.
    want : bool
        Whether the derivatives are wanted.
    end, dpose, djoint, ws : ndarray
        The outputs (12,), (12, 3), (12, p) and the buffer.
    """
    p = qj.shape[0]
    c = math.cos(th)
    s = math.sin(th)
    R = ws[0:9].reshape((3, 3))
    t = ws[9:12]
    M = ws[12:21].reshape((3, 3))
    W = ws[21:21 + 3 * p].reshape((p, 3))
    O = ws[21 + 3 * p:21 + 6 * p].reshape((p, 3))
    b = o + 4
    for i in range(3):
        # the platform's rotation about z times the mount and first constant
        r0 = prm[b + 4 * 0 + i]
        r1 = prm[b + 4 * 1 + i]
        R[0, i] = c * r0 - s * r1
        R[1, i] = s * r0 + c * r1
        R[2, i] = prm[b + 4 * 2 + i]
    t0 = prm[b + 3]
    t1 = prm[b + 7]
    t[0] = px + c * t0 - s * t1
    t[1] = py + s * t0 + c * t1
    t[2] = prm[b + 11]
    for j in range(p):
        a = o + CHAIN_HEAD + CHAIN_JOINT * j
        ax = prm[a + 1]
        ay = prm[a + 2]
        az = prm[a + 3]
        for i in range(3):
            W[j, i] = R[i, 0] * ax + R[i, 1] * ay + R[i, 2] * az
            O[j, i] = t[i]
        v = qj[j]
        if prm[a] == CHAIN_PRISMATIC:
            for i in range(3):
                t[i] += W[j, i] * v
        else:
            # Rodrigues: I + sin(v) K + (1 - cos(v)) K K, K = [axis]x
            sv = math.sin(v)
            cv = 1.0 - math.cos(v)
            M[0, 0] = 1.0 - cv * (ay * ay + az * az)
            M[1, 1] = 1.0 - cv * (ax * ax + az * az)
            M[2, 2] = 1.0 - cv * (ax * ax + ay * ay)
            M[0, 1] = -sv * az + cv * ax * ay
            M[1, 0] = sv * az + cv * ax * ay
            M[0, 2] = sv * ay + cv * ax * az
            M[2, 0] = -sv * ay + cv * ax * az
            M[1, 2] = -sv * ax + cv * ay * az
            M[2, 1] = sv * ax + cv * ay * az
            _chain_rotate(R, M)
        for i in range(3):
            t[i] += R[i, 0] * prm[a + 7] + R[i, 1] * prm[a + 11] + R[i, 2] * prm[a + 15]
        for i in range(3):
            M[0, i] = prm[a + 4 + i]
            M[1, i] = prm[a + 8 + i]
            M[2, i] = prm[a + 12 + i]
        _chain_rotate(R, M)
    for i in range(3):
        end[i] = t[i]
        for k in range(3):
            end[3 + 3 * i + k] = R[i, k]
    if not want:
        return
    for i in range(12):
        dpose[i, 0] = 0.0
        dpose[i, 1] = 0.0
    dpose[0, 0] = 1.0
    dpose[1, 1] = 1.0
    # the heading: rotation about world z through (px, py, 0)
    dpose[0, 2] = -(t[1] - py)
    dpose[1, 2] = t[0] - px
    dpose[2, 2] = 0.0
    for k in range(3):
        dpose[3 + k, 2] = -R[1, k]
        dpose[6 + k, 2] = R[0, k]
        dpose[9 + k, 2] = 0.0
    for j in range(p):
        a = o + CHAIN_HEAD + CHAIN_JOINT * j
        wx = W[j, 0]
        wy = W[j, 1]
        wz = W[j, 2]
        if prm[a] == CHAIN_PRISMATIC:
            djoint[0, j] = wx
            djoint[1, j] = wy
            djoint[2, j] = wz
            for i in range(9):
                djoint[3 + i, j] = 0.0
        else:
            dx = t[0] - O[j, 0]
            dy = t[1] - O[j, 1]
            dz = t[2] - O[j, 2]
            djoint[0, j] = wy * dz - wz * dy
            djoint[1, j] = wz * dx - wx * dz
            djoint[2, j] = wx * dy - wy * dx
            for k in range(3):
                djoint[3 + k, j] = wy * R[2, k] - wz * R[1, k]
                djoint[6 + k, j] = wz * R[0, k] - wx * R[2, k]
                djoint[9 + k, j] = wx * R[1, k] - wy * R[0, k]


@njit(cache=True, inline="always")
def _chain_rotate(R, M):
    """``R = R M`` in place for 3x3 ``R`` and ``M``."""
    for i in range(3):
        r0 = R[i, 0]
        r1 = R[i, 1]
        r2 = R[i, 2]
        R[i, 0] = r0 * M[0, 0] + r1 * M[1, 0] + r2 * M[2, 0]
        R[i, 1] = r0 * M[0, 1] + r1 * M[1, 1] + r2 * M[2, 1]
        R[i, 2] = r0 * M[0, 2] + r1 * M[1, 2] + r2 * M[2, 2]
