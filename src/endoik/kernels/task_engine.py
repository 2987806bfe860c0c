"""Compiled task errors: ``task_error(spec, y, target, weights, e, Ey)`` in Numba, eq. (10).

This file is a template, like :mod:`endoik.kernels.engine`: :mod:`endoik.kernels.codegen` can
append it to the
generated kernels so that the compiled solve loop computes the task error ``e`` and its
Jacobian ``Ey = de/dy`` (then ``J_e = Ey J``). It is also importable on its own (tests compare
it with the NumPy formulas of :mod:`endoik.problem.tasks`, which documents them).

``spec`` (int64, (n, 4)): per component its kind code (0 linear, 1 angle, 2 yaw, 3 rotation),
first raw-output index, first target index and first error index; ``weights`` (n,).
"""

import math

import numpy as np
from numba import njit

TASK_LINEAR = 0
TASK_ANGLE = 1
TASK_YAW = 2
TASK_ROTATION = 3


@njit(cache=True, inline="always")
def _task_wrap(a):
    """``a`` wrapped to (-pi, pi]."""
    b = math.pi - a
    return math.pi - (b - 2.0 * math.pi * math.floor(b / (2.0 * math.pi)))


# allocates, so with reference counting; the task error, which does not, without (the
# engine says why)
@njit(cache=True, _nrt=True)  # type: ignore[call-overload]
def _task_rotation(y, ri, target, ti, w, e, ei, Ey):
    """``w log(R_d' R)`` into ``e[ei:ei+3]`` and its derivative by ``y[ri:ri+9]`` into ``Ey``."""
    M = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += target[ti + 3 * c + a] * y[ri + 3 * c + b]
            M[a, b] = acc
    # unnormalised quaternion, linear in M on each of Shepperd's branches: q = q0 + Q vec(M)
    tr = M[0, 0] + M[1, 1] + M[2, 2]
    piv = 0
    best = tr
    for i in range(3):
        if M[i, i] > best:
            best = M[i, i]
            piv = i + 1
    Q = np.zeros((4, 9))
    if piv == 0:
        Q[0, 0] = 1.0
        Q[0, 4] = 1.0
        Q[0, 8] = 1.0
        Q[1, 7] = 1.0
        Q[1, 5] = -1.0
        Q[2, 2] = 1.0
        Q[2, 6] = -1.0
        Q[3, 3] = 1.0
        Q[3, 1] = -1.0
    elif piv == 1:
        Q[1, 0] = 1.0
        Q[1, 4] = -1.0
        Q[1, 8] = -1.0
        Q[0, 7] = 1.0
        Q[0, 5] = -1.0
        Q[2, 1] = 1.0
        Q[2, 3] = 1.0
        Q[3, 2] = 1.0
        Q[3, 6] = 1.0
    elif piv == 2:
        Q[2, 0] = -1.0
        Q[2, 4] = 1.0
        Q[2, 8] = -1.0
        Q[0, 2] = 1.0
        Q[0, 6] = -1.0
        Q[1, 1] = 1.0
        Q[1, 3] = 1.0
        Q[3, 5] = 1.0
        Q[3, 7] = 1.0
    else:
        Q[3, 0] = -1.0
        Q[3, 4] = -1.0
        Q[3, 8] = 1.0
        Q[0, 3] = 1.0
        Q[0, 1] = -1.0
        Q[1, 2] = 1.0
        Q[1, 6] = 1.0
        Q[2, 5] = 1.0
        Q[2, 7] = 1.0
    q = np.zeros(4)
    q[piv] = 1.0
    for i in range(4):
        for j in range(9):
            q[i] += Q[i, j] * M[j // 3, j % 3]
    sgn = 1.0
    if q[0] < 0.0:
        sgn = -1.0
    wq = sgn * q[0]
    v0 = sgn * q[1]
    v1 = sgn * q[2]
    v2 = sgn * q[3]
    s = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if s < 0.05 * wq:
        t = s / wq
        t2 = t * t
        g = 1.0 + t2 * (-1.0 / 3.0 + t2 * (1.0 / 5.0 + t2 * (-1.0 / 7.0 + t2 * (
            1.0 / 9.0 + t2 * (-1.0 / 11.0 + t2 * (1.0 / 13.0 + t2 * (-1.0 / 15.0)))))))
        hh = -2.0 / 3.0 + t2 * (4.0 / 5.0 + t2 * (-6.0 / 7.0 + t2 * (8.0 / 9.0 + t2 * (
            -10.0 / 11.0 + t2 * (12.0 / 13.0 + t2 * (-14.0 / 15.0))))))
        phi = 2.0 * g / wq
        coef = 2.0 * hh / (wq * wq * wq)
    else:
        phi = 2.0 * math.atan2(s, wq) / s
        coef = (2.0 * wq / (s * s + wq * wq) - phi) / (s * s)
    dphi_dw = -2.0 / (s * s + wq * wq)
    vec = np.empty(3)
    vec[0] = v0
    vec[1] = v1
    vec[2] = v2
    D = np.zeros((3, 4))
    for k in range(3):
        e[ei + k] = w * phi * vec[k]
        D[k, 0] = sgn * vec[k] * dphi_dw
        for j in range(3):
            D[k, 1 + j] = sgn * coef * vec[k] * vec[j]
        D[k, 1 + k] += sgn * phi
    for k in range(3):
        for cc in range(3):
            for d in range(3):
                acc = 0.0
                for a in range(3):
                    dm = 0.0
                    for i in range(4):
                        dm += D[k, i] * Q[i, 3 * a + d]
                    acc += dm * target[ti + 3 * cc + a]
                Ey[ei + k, ri + 3 * cc + d] = w * acc


@njit(cache=True, _nrt=False)  # type: ignore[call-overload]
def task_error(spec, y, target, weights, e, Ey):
    """Task error ``e`` (dim,) of raw outputs ``y`` (r,) against the flat ``target``, and the
    exact ``Ey = de/dy`` (dim, r), overwritten."""
    for i in range(Ey.shape[0]):
        for j in range(Ey.shape[1]):
            Ey[i, j] = 0.0
    for c in range(spec.shape[0]):
        code = spec[c, 0]
        ri = spec[c, 1]
        ti = spec[c, 2]
        ei = spec[c, 3]
        w = weights[c]
        if code == TASK_LINEAR:
            e[ei] = w * (y[ri] - target[ti])
            Ey[ei, ri] = w
        elif code == TASK_ANGLE:
            e[ei] = w * _task_wrap(y[ri] - target[ti])
            Ey[ei, ri] = w
        elif code == TASK_YAW:
            cy = y[ri]
            sy = y[ri + 1]
            n2 = cy * cy + sy * sy
            e[ei] = w * _task_wrap(math.atan2(sy, cy) - target[ti])
            Ey[ei, ri] = -w * sy / n2
            Ey[ei, ri + 1] = w * cy / n2
        else:
            _task_rotation(y, ri, target, ti, w, e, ei, Ey)
