"""Hand-written limits for the benchmarks: the same iteration (17) with nothing generic left.

- :func:`chained_tuned`: the paper's chained form (n = 3, m = 2, b = 2, the basis tabulated,
  every size a literal) with its RK4 sensitivities, fixed h, SRI; the limit for paper problem 3.
- :func:`arm3r_loop` / :func:`arm3r_many`: the planar 3R arm (unit links) in closed form, SRI
  with a fixed step; the limit for the small-solve rows.
- :func:`jax_chained_batch`: the chained form's RK4 map in JAX, its Jacobian by ``jax.jacfwd``,
  the SRI step, ``jax.vmap`` over problems and ``jax.jit`` (the batch peer; imports JAX lazily).

None of these is part of endoik: they exist only so that the benchmarks can say how far the
generated code is from what a person would write for one fixed problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _chained_stage(y1, dY, p0, p1, lam, dk):
    """One RK4 stage of the chained form and its sensitivity; returns ``(u0, u1, y1 u0)``."""
    u0 = lam[0] * p0 + lam[1] * p1
    u1 = lam[2] * p0 + lam[3] * p1
    for c in range(4):
        dk[0, c] = 0.0
        dk[1, c] = 0.0
        dk[2, c] = u0 * dY[1, c]
    dk[0, 0] += p0
    dk[0, 1] += p1
    dk[1, 2] += p0
    dk[1, 3] += p1
    dk[2, 0] += y1 * p0
    dk[2, 1] += y1 * p1
    return u0, u1, y1 * u0


@njit(cache=True)
def chained_tuned(lam0, target, tab1, tab2, tab4, ht, kappa, h, tol, max_iter):
    """Iteration (17) for the chained form ``q' = (u1, u2, q2 u1)``, ``y = q(T)``; returns
    ``(lambda, iterations, ||e||)``. Same RK4 stages and sensitivity as endoik's kernels."""
    N = tab1.shape[0]
    lam = lam0.copy()
    S = np.empty((3, 4))
    dY = np.empty((3, 4))
    dk = np.empty((3, 4))
    aS = np.empty((3, 4))
    D = np.empty((3, 3))
    h2 = 0.5 * ht
    h6 = ht / 6.0
    it = 0
    while True:
        q0 = q1 = q2 = 0.0
        S[:] = 0.0
        for k in range(N):
            k0, k1, k2 = _chained_stage(q1, S, tab1[k, 0], tab1[k, 1], lam, dk)
            a0, a1, a2 = k0, k1, k2
            y1 = q1 + h2 * k1
            for a in range(3):
                for c in range(4):
                    aS[a, c] = dk[a, c]
                    dY[a, c] = S[a, c] + h2 * dk[a, c]
            k0, k1, k2 = _chained_stage(y1, dY, tab2[k, 0], tab2[k, 1], lam, dk)
            a0 += 2.0 * k0
            a1 += 2.0 * k1
            a2 += 2.0 * k2
            y1 = q1 + h2 * k1
            for a in range(3):
                for c in range(4):
                    aS[a, c] += 2.0 * dk[a, c]
                    dY[a, c] = S[a, c] + h2 * dk[a, c]
            k0, k1, k2 = _chained_stage(y1, dY, tab2[k, 0], tab2[k, 1], lam, dk)
            a0 += 2.0 * k0
            a1 += 2.0 * k1
            a2 += 2.0 * k2
            y1 = q1 + ht * k1
            for a in range(3):
                for c in range(4):
                    aS[a, c] += 2.0 * dk[a, c]
                    dY[a, c] = S[a, c] + ht * dk[a, c]
            k0, k1, k2 = _chained_stage(y1, dY, tab4[k, 0], tab4[k, 1], lam, dk)
            q0 += h6 * (a0 + k0)
            q1 += h6 * (a1 + k1)
            q2 += h6 * (a2 + k2)
            for a in range(3):
                for c in range(4):
                    S[a, c] += h6 * (aS[a, c] + dk[a, c])
        e0, e1, e2 = q0 - target[0], q1 - target[1], q2 - target[2]
        err = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if err <= tol or it >= max_iter:
            return lam, it, err
        # SRI direction J' (kappa I + J J')^-1 e with J = S (the output is y = q)
        for i in range(3):
            for j in range(3):
                acc = 0.0
                for c in range(4):
                    acc += S[i, c] * S[j, c]
                D[i, j] = acc
            D[i, i] += kappa
        z = np.linalg.solve(D, np.array([e0, e1, e2]))
        for c in range(4):
            lam[c] -= h * (S[0, c] * z[0] + S[1, c] * z[1] + S[2, c] * z[2])
        it += 1


@njit(cache=True)
def arm3r_loop(x0, target, kappa, h, tol, max_iter):
    """Iteration (17) for the planar 3R arm with unit links, closed-form kinematics and
    Jacobian, the 2x2 SRI system solved in closed form; returns ``(x, iterations, ||e||)``."""
    x = x0.copy()
    it = 0
    while True:
        s1 = x[0]
        s2 = s1 + x[1]
        s3 = s2 + x[2]
        c1, c2, c3 = math.cos(s1), math.cos(s2), math.cos(s3)
        n1, n2, n3 = math.sin(s1), math.sin(s2), math.sin(s3)
        e0 = c1 + c2 + c3 - target[0]
        e1 = n1 + n2 + n3 - target[1]
        err = math.sqrt(e0 * e0 + e1 * e1)
        if err <= tol or it >= max_iter:
            return x, it, err
        # J = [[-(n1+n2+n3), -(n2+n3), -n3], [c1+c2+c3, c2+c3, c3]]
        j00, j01, j02 = -(n1 + n2 + n3), -(n2 + n3), -n3
        j10, j11, j12 = c1 + c2 + c3, c2 + c3, c3
        d00 = j00 * j00 + j01 * j01 + j02 * j02 + kappa
        d01 = j00 * j10 + j01 * j11 + j02 * j12
        d11 = j10 * j10 + j11 * j11 + j12 * j12 + kappa
        det = d00 * d11 - d01 * d01
        z0 = (d11 * e0 - d01 * e1) / det
        z1 = (d00 * e1 - d01 * e0) / det
        x[0] -= h * (j00 * z0 + j10 * z1)
        x[1] -= h * (j01 * z0 + j11 * z1)
        x[2] -= h * (j02 * z0 + j12 * z1)
        it += 1


@njit(cache=True)
def arm3r_many(X0, Y, kappa, h, tol, max_iter, out, its):
    """:func:`arm3r_loop` for every row of ``Y`` (one thread), solutions into ``out``."""
    for i in range(Y.shape[0]):
        x, it, _ = arm3r_loop(X0[i], Y[i], kappa, h, tol, max_iter)
        out[i] = x
        its[i] = it


def jax_chained_batch(tab1: np.ndarray, tab2: np.ndarray, tab4: np.ndarray, ht: float,
                      kappa: float, h: float, iterations: int) -> Callable[[Any, Any], Any]:
    """A jitted ``(C0 (P, 4), Y (P, 3)) -> C`` running ``iterations`` fixed-h SRI steps of the
    chained form for every row, the RK4 map as a ``lax.scan`` and its Jacobian by
    ``jax.jacfwd``, batched by ``jax.vmap``; float64 throughout."""
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    T1, T2, T4 = (jnp.asarray(t) for t in (tab1, tab2, tab4))

    def f(q: Any, u0: Any, u1: Any) -> Any:
        return jnp.stack([u0, u1, q[1] * u0])

    def kmap(lam: Any) -> Any:
        def step(q: Any, tabs: Any) -> tuple[Any, None]:
            p1, p2, p4 = tabs
            a = f(q, lam[0] * p1[0] + lam[1] * p1[1], lam[2] * p1[0] + lam[3] * p1[1])
            u20, u21 = lam[0] * p2[0] + lam[1] * p2[1], lam[2] * p2[0] + lam[3] * p2[1]
            b = f(q + 0.5 * ht * a, u20, u21)
            c = f(q + 0.5 * ht * b, u20, u21)
            d = f(q + ht * c, lam[0] * p4[0] + lam[1] * p4[1], lam[2] * p4[0] + lam[3] * p4[1])
            return q + ht / 6.0 * (a + 2.0 * b + 2.0 * c + d), None

        q, _ = jax.lax.scan(step, jnp.zeros(3), (T1, T2, T4))
        return q

    jac = jax.jacfwd(kmap)

    def one(lam0: Any, y: Any) -> Any:
        def body(_i: int, lam: Any) -> Any:
            e = kmap(lam) - y
            J = jac(lam)
            z = jnp.linalg.solve(kappa * jnp.eye(3) + J @ J.T, e)
            return lam - h * (J.T @ z)

        return jax.lax.fori_loop(0, iterations, body, lam0)

    return jax.jit(jax.vmap(one))
