"""The motion (1) integrated with error control: Dormand and Prince's embedded pair 8(5,3).

This module is the integrator, the same for every model: :mod:`endoik.kernels.verify_ode`
loads its text as one generated module (so that Numba's cache of it is signed like a model's)
and compiles it once. A model's part is three small compiled functions of its own module
(:func:`endoik.kernels.verify_ode.model_source`), passed in as first-class functions of the
types :data:`STAGE`, :data:`OUTPUT` and :data:`BASIS`: ``stage`` (``G(q) u`` and
``A = df/dq``), ``output`` (``k(q(T), x)`` and ``dk/dq``) and ``basis`` (the functions of a
basis made from SymPy expressions). The integrator never reads the RK4 grid: the controls
``u(t) = P(t) lambda`` are evaluated at the integrator's own stage times, from the basis's
closed form (Fourier, Legendre, rest-to-rest) or its printed functions; the horizon is
integrated interval after interval of the basis's ``edges``, so that no step straddles a jump
of a piecewise-constant basis (each piece has its constant control) or a kink of a basis of
expressions (where an embedded estimate under-reports).

The coefficients are SciPy's DOP853 (Hairer's): the eighth-order solution is propagated, and
the local error estimate is the difference from the embedded fifth-order one, ``h K' E5``
(not damped by the third-order estimate as in SciPy's controller: the undamped difference
is the error of a fifth-order solution, a margin over the eighth-order one propagated). A step
is accepted when that estimate, weighted by ``atol + rtol |q|`` (root mean square), is at most
``h / T``: the estimates of all steps then sum to about the weight, whatever their number.
Along the integration a bound of the global error of the posture is carried,
``B <- exp(h mu) B + l``, with ``l`` the step's estimate in the max norm and ``mu`` the
largest logarithmic max-norm of ``A = df/dq`` at the step's stages (the linearised flow of one
step grows a difference by at most ``exp(h mu)``).

``dopri_motion(stage, output, basis_fn, C, q0, prm, m, b, basis, edges, tab_a, tab_b, tab_c,
tab_e5, tols, out)`` writes, per row ``c`` of ``C``, ``q(T)`` (n), ``y = k(q(T), x)`` (r),
``dk/dq`` at ``q(T)`` (r n, row-major), the bound ``B``, the accepted steps and a code (0:
reached T; 1: a value not finite; 2: the step fell below the spacing of times or the steps
ran out).
"""

import math

import numpy as np
from numba import njit, types

_V = types.float64[::1]
_M = types.float64[:, ::1]
_I = types.int64
#: ``stage(q, u, eye, tab, b, prm, dk, n, f)``: ``f = G(q) u`` (n,) and ``dk = A`` (n, n).
STAGE = types.FunctionType(types.void(_V, _V, _M, _M, _I, _V, _M, _I, _V))
#: ``output(q, x, S, prm, mb, y, J)``: ``y = k(q, x)`` (r,), ``J = [C S, D]`` (r, mb + p).
OUTPUT = types.FunctionType(types.void(_V, _V, _M, _V, _I, _V, _M))
#: ``basis(t, phi)``: the printed basis functions' values into ``phi`` (b,).
BASIS = types.FunctionType(types.void(types.float64, _V))
_MOTION = types.void(STAGE, OUTPUT, BASIS, _M, _V, _V, _I, _I, _V, _V, _M, _V, _V, _V, _V, _M)

#: The basis kinds of ``basis[0]`` (see :data:`endoik.problem.basis.KINDS`).
BASIS_FOURIER = 0
BASIS_LEGENDRE = 1
BASIS_REST = 2
BASIS_REST_SMOOTH = 3
BASIS_PIECEWISE = 4
BASIS_FUNCTIONS = 5

#: Codes of a row's integration.
DOPRI_REACHED = 0
DOPRI_NOT_FINITE = 1
DOPRI_STUCK = 2

#: Accepted plus rejected steps after which a row's integration gives up.
DOPRI_MAX_STEPS = 200_000


@njit(cache=True)
def basis_at(kind, order, T, t, phi):
    """The basis values ``phi_j(t)`` (b,) of the closed-form kinds into ``phi``.

    Parameters
    ----------
    kind : int
        One of the ``BASIS_*`` codes (not :data:`BASIS_PIECEWISE`, whose values are its
        pieces' indicators, nor :data:`BASIS_FUNCTIONS`, whose are the model module's).
    order : int
        The basis's order (harmonics, degree, functions).
    T : float
        The horizon.
    t : float
        The time.
    phi : ndarray, shape (b,)
        Receives the values.
    """
    if kind == BASIS_FOURIER:
        w = 2.0 * math.pi / T
        phi[0] = 1.0
        for k in range(1, order + 1):
            phi[2 * k - 1] = math.sin(k * w * t)
            phi[2 * k] = math.cos(k * w * t)
    elif kind == BASIS_LEGENDRE:
        x = 2.0 * t / T - 1.0
        phi[0] = 1.0
        if order >= 1:
            phi[1] = x
        for k in range(1, order):
            phi[k + 1] = ((2 * k + 1) * x * phi[k] - k * phi[k - 1]) / (k + 1)
    elif kind == BASIS_REST:
        for k in range(1, order + 1):
            phi[k - 1] = math.sin(k * math.pi * (t / T))
    elif kind == BASIS_REST_SMOOTH:
        for k in range(1, order + 1):
            phi[k - 1] = 1.0 - math.cos(2 * k * math.pi * (t / T))


@njit(cache=True)
def _dopri_field(stage, basis_fn, q, n, t, lam, m, b, basis, piece, prm, ws, out, psi, dpsi):
    """``f = G(q) u(t)`` into ``out`` (n,) and ``-psi A`` into ``dpsi`` (n, n), ``A = df/dq``
    (in ``ws[4]``): the derivatives of the posture and of the inverse propagator."""
    phi, u, tabz, eye, dk = ws[0, 0], ws[1, 0], ws[2], ws[3], ws[4]
    kind = int(basis[0])
    if kind == BASIS_PIECEWISE:
        for j in range(b):
            phi[j] = 0.0
        phi[piece] = 1.0
    elif kind == BASIS_FUNCTIONS:
        basis_fn(t, phi)
    else:
        basis_at(kind, int(basis[1]), basis[2], t, phi)
    for i in range(m):
        acc = 0.0
        for j in range(b):
            acc += lam[i * b + j] * phi[j]
        u[i] = acc
    stage(q, u, eye, tabz, b, prm, dk, n, out)
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for a in range(n):
                acc += psi[i, a] * dk[a, j]
            dpsi[i, j] = -acc


@njit(cache=True)
def _dopri_piece(stage, basis_fn, y, t0, t1, lam, m, b, basis, piece, prm, tab_a, tab_b,
                 tab_c, tab_e5, tols, ws, K, psi, dpsi, v, v2):
    """Integrate ``y`` (n,) and the inverse propagator ``psi`` (n, n) in place from ``t0`` to
    ``t1``, adding to ``v`` (n,) the local error estimates carried back to ``t = 0``,
    ``|psi| |l|``, and to ``v2`` the squares of the steps' rounding carried back,
    ``(|psi| eps |q|)^2``; returns ``(steps, code)``."""
    n = y.shape[0]
    S = tab_b.shape[0]  # the solution's stages (12); K holds one more, f at the new posture
    rtol, atol, Ttot = tols[0], tols[1], tols[2]
    ys, yn = ws[5, 0], ws[5, 1]
    psis, psin = ws[6], ws[7]
    eps = np.finfo(np.float64).eps
    t = t0
    h = (t1 - t0) / 16.0
    steps = 0
    tries = 0
    _dopri_field(stage, basis_fn, y, n, t, lam, m, b, basis, piece, prm, ws, K[0], psi,
                 dpsi[0])
    while t < t1:
        tries += 1
        if tries > DOPRI_MAX_STEPS:
            return steps, DOPRI_STUCK
        if t + 1.01 * h >= t1:
            h = t1 - t
        if h <= 4.0 * eps * abs(t) or h < 1e-300:
            return steps, DOPRI_STUCK
        for s in range(1, S + 1):
            w = tab_b if s == S else tab_a[s]
            for i in range(n):
                acc = 0.0
                for j in range(s):
                    acc += w[j] * K[j, i]
                ys[i] = y[i] + h * acc
                for a in range(n):
                    acc = 0.0
                    for j in range(s):
                        acc += w[j] * dpsi[j, i, a]
                    psis[i, a] = psi[i, a] + h * acc
            if s == S:
                for i in range(n):
                    yn[i] = ys[i]
                    for a in range(n):
                        psin[i, a] = psis[i, a]
            _dopri_field(stage, basis_fn, ys, n, t + (h if s == S else tab_c[s] * h), lam, m,
                         b, basis, piece, prm, ws, K[s], psis, dpsi[s])
        e5n = 0.0
        for i in range(n):
            a5 = 0.0
            for j in range(S + 1):
                a5 += tab_e5[j] * K[j, i]
            sc = atol + rtol * max(abs(y[i]), abs(yn[i]))
            e5n += (h * a5 / sc) ** 2
            ws[5, 2, i] = abs(h * a5)
            ws[5, 3, i] = eps * abs(yn[i])  # the rounding of the step's sum
        if not math.isfinite(e5n):
            return steps, DOPRI_NOT_FINITE
        err = math.sqrt(e5n / n)
        allowed = h / Ttot
        if err <= allowed:
            for i in range(n):
                acc, rnd = 0.0, 0.0
                for a in range(n):
                    acc += abs(psin[i, a]) * ws[5, 2, a]
                    rnd += abs(psin[i, a]) * ws[5, 3, a]
                v[i] += acc
                v2[i] += rnd * rnd
            for i in range(n):
                y[i] = yn[i]
                K[0, i] = K[S, i]
                for a in range(n):
                    psi[i, a] = psin[i, a]
                    dpsi[0, i, a] = dpsi[S, i, a]
            t = t1 if h == t1 - t else t + h
            steps += 1
            fac = 10.0 if err == 0.0 else min(10.0, 0.9 * (allowed / err) ** (1.0 / 5.0))
        else:
            fac = max(0.2, 0.9 * (allowed / err) ** (1.0 / 5.0))
        if t < t1:
            h = min(h * fac, t1 - t)
    return steps, DOPRI_REACHED


@njit(signature_or_function=_MOTION, cache=True)
def dopri_motion(stage, output, basis_fn, C, q0, prm, m, b, basis, edges, tab_a, tab_b, tab_c,
                 tab_e5, tols, out):
    """Every row of ``C`` (P, s) integrated from ``q0`` over ``[0, T]``, interval after
    interval of ``edges`` (the pieces of a piecewise-constant basis, the kinks of others).

    Parameters
    ----------
    stage, output, basis_fn : function
        The model's compiled functions of the types :data:`STAGE`, :data:`OUTPUT` and
        :data:`BASIS`.
    C : ndarray, shape (P, s)
        The configurations ``(lambda, x)``.
    q0, prm : ndarray
        The initial posture (n,) and the model's parameters.
    m, b : int
        Controls, and basis functions per control.
    basis : ndarray, shape (3,)
        The basis's kind code, order and horizon T.
    edges : ndarray
        ``0``, the times where the controls are not smooth, ``T``.
    tab_a, tab_b, tab_c, tab_e5 : ndarray
        The pair's coefficients (SciPy's DOP853: A, B, C and the fifth-order difference).
    tols : ndarray, shape (3,)
        ``rtol``, ``atol`` and the horizon the error per unit of time is measured on.
    out : ndarray, shape (P, n + r + r n + n + n n + 2)
        Receives per row ``q(T)``, ``y``, ``dk/dq`` (row-major), ``v``, ``psi(T)``
        (row-major), the accepted steps and the code (see the module's text).
    """
    n = q0.shape[0]
    r = (out.shape[1] - 2 - n - n * n) // (n + 1)
    pieces = edges.shape[0] - 1
    S = tab_b.shape[0]
    K = np.zeros((S + 1, n))
    dpsi = np.zeros((S + 1, n, n))
    psi = np.zeros((n, n))
    v = np.zeros(n)
    v2 = np.zeros(n)
    w = max(b, m, n, 4)
    ws = np.zeros((8, w, w))
    for i in range(n):
        ws[3, i, i] = 1.0
    y = np.empty(n)
    yk = np.empty(r)
    J = np.zeros((r, n + C.shape[1] - m * b))
    x = np.empty(C.shape[1] - m * b)
    for row in range(C.shape[0]):
        lam = C[row, : m * b]
        x[:] = C[row, m * b:]
        y[:] = q0
        psi[:, :] = 0.0
        for i in range(n):
            psi[i, i] = 1.0
        v[:] = 0.0
        v2[:] = 0.0
        steps, code = 0, DOPRI_REACHED
        for piece in range(pieces):
            done, code = _dopri_piece(
                stage, basis_fn, y, edges[piece], edges[piece + 1], lam, m, b, basis, piece, prm,
                tab_a, tab_b, tab_c, tab_e5, tols, ws, K, psi, dpsi, v, v2)
            steps += done
            if code != DOPRI_REACHED:
                break
        output(y, x, ws[3], prm, n, yk, J)
        o = 0
        out[row, o:o + n] = y
        o += n
        out[row, o:o + r] = yk
        o += r
        for i in range(r):
            for a in range(n):
                out[row, o + i * n + a] = J[i, a]
        o += r * n
        for i in range(n):
            out[row, o + i] = v[i] + math.sqrt(v2[i])
        o += n
        for i in range(n):
            for a in range(n):
                out[row, o + i * n + a] = psi[i, a]
        out[row, -2] = steps
        out[row, -1] = code
