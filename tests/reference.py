"""A plain NumPy reference of the kinematics (2) and the Jacobian (5), for cross-checks.

The same RK4 map with forward sensitivities as the compiled kernels (eq. 6: ``S' = A S + B P(t)``,
``S(0) = 0``, ``J = [C(T) S(T), D(T)]``), written independently: the model's matrices are
evaluated with :func:`sympy.lambdify`, dense, with NumPy arrays, and the basis values are
computed at each stage time rather than tabulated. It is slow, and lives beside the tests
that use it.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp
from numpy.typing import NDArray

from endoik.problem.problem import Problem

__all__ = ["ReferenceKernels"]


def _lambdify(args: list[sp.Symbol], mat: sp.Matrix) -> Callable[..., NDArray[np.float64]]:
    rows, cols = mat.shape
    if rows * cols == 0:
        return lambda *_: np.zeros((rows, cols))
    fn = sp.lambdify(args, mat, modules="numpy")
    return lambda *vals: np.asarray(fn(*vals), dtype=np.float64).reshape(rows, cols)


class ReferenceKernels:
    """Dense NumPy evaluation of ``K(c)``, ``J(c)`` and the trajectory of a :class:`Problem`."""

    def __init__(self, problem: Problem) -> None:
        model = problem.model
        self.problem = problem
        prm = list(model.param_symbols)
        qu = list(model.q) + list(model.u) + prm
        qx = list(model.q) + list(model.x) + prm
        self._f = _lambdify(qu, model.f)
        self._A = _lambdify(qu, model.A)
        self._G = _lambdify(qu, model.G)
        self._k = _lambdify(qx, model.k)
        self._C = _lambdify(qx, model.C)
        self._D = _lambdify(qx, model.D)
        # the symbolic parameters only (a chain model's numbers follow them in param_values)
        self._prm = list(model.param_values[:len(prm)])

    def _phi(self, t: float, side: str) -> NDArray[np.float64]:
        basis = self.problem.basis
        assert basis is not None
        return basis.values(np.array([t]), side=side)[0]

    def _rhs(self, q: NDArray[np.float64], S: NDArray[np.float64], lam: NDArray[np.float64],
             t: float, side: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(G(q) u(t), A S + G P(t))`` with ``P(t) = I_m kron phi(t)'`` of shape (m, m b)."""
        pr = self.problem
        phi = self._phi(t, side)
        P = np.kron(np.eye(pr.m), phi[None, :])
        u = P @ lam
        args = [*q, *u, *self._prm]
        f = self._f(*args)[:, 0]
        dS = self._A(*args) @ S + self._G(*args) @ P
        return f, dS

    def _integrate(self, lam: NDArray[np.float64], keep: bool) -> tuple[Any, ...]:
        pr = self.problem
        n, mb = pr.n, pr.m * pr.b
        q = pr.q0.astype(np.float64).copy()
        S = np.zeros((n, mb))
        qs, Ss = [q.copy()], [S.copy()]
        if n == 0:
            return q, S, qs, Ss
        h = pr.ht
        for k in range(pr.steps):
            t = k * h
            k1, K1 = self._rhs(q, S, lam, t, "right")
            k2, K2 = self._rhs(q + 0.5 * h * k1, S + 0.5 * h * K1, lam, t + 0.5 * h, "right")
            k3, K3 = self._rhs(q + 0.5 * h * k2, S + 0.5 * h * K2, lam, t + 0.5 * h, "right")
            k4, K4 = self._rhs(q + h * k3, S + h * K3, lam, t + h, "left")
            q = q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            S = S + h / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
            if keep:
                qs.append(q.copy())
                Ss.append(S.copy())
        return q, S, qs, Ss

    def kinematics_and_jacobian(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``K(c)`` (r,), eq. (2), and ``J(c) = [C(T) S(T), D(T)]`` (r, s), eq. (5)."""
        pr = self.problem
        c = pr.config(c)
        lam, x = pr.split(c)
        q, S, _, _ = self._integrate(lam, keep=False)
        args = [*q, *x, *self._prm]
        y = self._k(*args)[:, 0]
        J = np.hstack([self._C(*args) @ S, self._D(*args)])
        return y, J

    def kinematics(self, c: Any) -> NDArray[np.float64]:
        """``K(c)``, eq. (2), shape (r,)."""
        return self.kinematics_and_jacobian(c)[0]

    def trajectory(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Platform postures (steps+1, n) and end-effector positions (steps+1, r) on the grid."""
        pr = self.problem
        lam, x = pr.split(c)
        _, _, qs, _ = self._integrate(lam, keep=True)
        Q = np.array(qs).reshape(len(qs), pr.n)
        Y = np.array([self._k(*qq, *x, *self._prm)[:, 0] for qq in Q])
        return Q, Y

    def trajectory_sensitivities(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Postures (steps+1, n) and sensitivities ``S_k = dq_k/dlambda`` (steps+1, n, m b)."""
        lam, _x = self.problem.split(self.problem.config(c))
        _, _, qs, Ss = self._integrate(lam, keep=True)
        return np.array(qs), np.array(Ss)
