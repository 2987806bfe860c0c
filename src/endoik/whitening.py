"""The inner product (3) in an orthonormal basis: the L2 metric's loop with a diagonal ``M``.

With a constant ``R`` the Gram matrix of the controls is ``Q = R (x) G``, where
``G = int_0^T phi(t) phi(t)' dt`` (b, b) is the Gram matrix of the basis functions. A basis
that is not orthogonal (say ``{1, t, t^2}``) makes ``G``, and so ``M = blockdiag(Q, W)``, a
full matrix, and every iteration of (17) would form ``J M^-1`` in O(r s^2).

With the Cholesky factor ``G = L L'`` the functions ``phi~ = L^-1 phi`` are orthonormal, and
the coefficients ``lambda~_i = L' lambda_i`` of each control ``i`` describe the same control
(``lambda_i' phi = lambda~_i' phi~``). In ``c~ = T c``, ``T = blockdiag(I_m (x) L', I_p)``,
the metric is ``M~ = T^-T M T^-1 = blockdiag(R (x) I_b, W)``, diagonal when R and W are, and
the Jacobian is ``J~ = J T^-1``. The iteration is the same (17) in other coordinates: the
dexterity ``J~ M~^-1 J~' = J M^-1 J' = D`` (9) and the step
``T^-1 M~^-1 J~' v = M^-1 J' v`` (8) are invariant, and so are the M-norms the stall test
reads. The compiled loop runs in ``c~`` on the tables of ``phi~``; the solver converts ``c`` on
the way in and out (:meth:`Whitening.whiten`, :meth:`Whitening.colour`), and every other
evaluation (``K(c)``, ``J(c)``, the re-check, the trajectory) stays in ``c``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .basis import Basis

__all__ = ["Whitening", "whitening"]

Array = NDArray[np.float64]

#: Off-diagonal entries of a Gram matrix at most this times its largest diagonal entry are
#: quadrature rounding (an orthogonal basis): the metric is then diagonal as it stands.
ROUNDING = 1e-13


def is_diagonal(A: Array) -> bool:
    """Whether the square matrix ``A`` is diagonal up to :data:`ROUNDING`."""
    if A.size == 0:
        return True
    off = A - np.diag(np.diag(A))
    return bool(np.abs(off).max() <= ROUNDING * np.abs(np.diag(A)).max())


@dataclass(frozen=True, eq=False)
class Whitening:
    """The change of coordinates ``c~ = T c`` of eq. (3)'s orthonormalised basis.

    Attributes
    ----------
    L : ndarray
        (b, b) lower Cholesky factor of the basis's Gram matrix, ``G = L L'``.
    Linv : ndarray
        (b, b) its inverse.
    Minv : ndarray
        (s, s) ``M~^-1 = blockdiag(R^-1 (x) I_b, W^-1)``, diagonal.
    m : int
        Number of controls.
    """

    L: Array
    Linv: Array
    Minv: Array
    m: int

    @property
    def b(self) -> int:
        """Functions per control."""
        return int(self.L.shape[0])

    def table(self, tab: Array) -> Array:
        """Values of ``phi~ = L^-1 phi`` from those of ``phi`` (rows: times; columns: b)."""
        return np.ascontiguousarray(tab @ self.Linv.T)

    def whiten(self, c: Array) -> None:
        """``c <- T c`` in place: ``lambda~_i = L' lambda_i`` for each control (c is (s,))."""
        lam = c[: self.m * self.b].reshape(self.m, self.b)
        lam[...] = lam @ self.L

    def colour(self, c: Array) -> None:
        """``c <- T^-1 c`` in place, the inverse of :meth:`whiten`."""
        lam = c[: self.m * self.b].reshape(self.m, self.b)
        lam[...] = lam @ self.Linv


def whitening(basis: Basis | None, m: int, R: Any, W: Array, M: Array) -> Whitening | None:
    """The whitening of the L2 metric ``M`` (3), or None where it would not make M diagonal.

    It applies when ``M`` is not diagonal but becomes so in the orthonormalised basis: a basis
    of at least two functions that are not orthogonal, a constant diagonal ``R`` (or None, the
    identity) and a diagonal ``W``. A time-varying ``R(t)``, or a full R or W, couples
    coefficients that no change of basis functions separates; such a metric is used as it is.

    Parameters
    ----------
    basis : Basis or None
        The control basis.
    m : int
        Number of controls.
    R : None, (m, m) array_like or callable
        The control metric as given to :class:`endoik.Problem` (already checked there).
    W : ndarray
        (p, p) joint metric.
    M : ndarray
        (s, s) the metric of (3) as built from them.
    """
    if basis is None or basis.size < 2 or callable(R) or is_diagonal(M):
        return None
    Rm = np.eye(m) if R is None else np.asarray(R, dtype=np.float64)
    if not (is_diagonal(Rm) and is_diagonal(W)):
        return None
    G = basis.gram(1)
    if is_diagonal(G):
        return None
    L = np.asarray(np.linalg.cholesky(G), dtype=np.float64)
    Linv = np.asarray(np.linalg.inv(L), dtype=np.float64)
    diag = np.concatenate([np.repeat(1.0 / np.diag(Rm), basis.size), 1.0 / np.diag(W)])
    return Whitening(L, Linv, np.diag(diag), m)
