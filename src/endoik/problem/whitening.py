"""The inner product (3) in an orthonormal basis: the L2 metric's loop with a sparse ``M``.

With a constant ``R`` the Gram matrix of the controls is ``Q = R (x) G``, where
``G = int_0^T phi(t) phi(t)' dt`` (b, b) is the Gram matrix of the basis functions. A basis
that is not orthogonal (say ``{1, t, t^2}``) makes ``G`` a full matrix, and so ``M^-1``: every
iteration of (17) would form ``J M^-1`` in O(r s^2 / m).

With the Cholesky factor ``G = L L'`` the functions ``phi~ = L^-1 phi`` are orthonormal, and
the coefficients ``lambda~_i = L' lambda_i`` of each control ``i`` describe the same control
(``lambda_i' phi = lambda~_i' phi~``). In ``c~ = T c``, ``T = blockdiag(I_m (x) L', I_p)``,
the metric is ``M~ = T^-T M T^-1 = blockdiag(R (x) I_b, W)``: diagonal when R and W are, and
with ``m^2 b + p^2`` nonzeros in its inverse whatever they are, which is what the compiled
``J M^-1`` costs (it reads the nonzeros only). The Jacobian is ``J~ = J T^-1``. The iteration
is the same (17) in other coordinates: the dexterity ``J~ M~^-1 J~' = J M^-1 J' = D`` (9) and
the step ``T^-1 M~^-1 J~' v = M^-1 J' v`` (8) are invariant, and so are the M-norms the stall
test reads. The compiled loop runs in ``c~`` on the tables of ``phi~``; the solver converts
``c`` on the way in and out (:meth:`Whitening.whiten`, :meth:`Whitening.colour`), and every
other evaluation (``K(c)``, ``J(c)``, the re-check, the trajectory) stays in ``c``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError
from endoik.problem.basis import Basis

__all__ = ["Whitening", "is_diagonal", "metric_of", "sparsify", "whitening"]

Array = NDArray[np.float64]

#: Entries of a Gram matrix at most this times their scale ``sqrt(A_ii A_jj)`` are quadrature
#: rounding (as off the diagonal of an orthogonal basis's): they count as zeros.
ROUNDING = 1e-13


def sparsify(A: Array) -> Array:
    """The symmetric positive definite ``A`` with the entries that are rounding set to zero:
    those at most :data:`ROUNDING` times ``sqrt(A_ii A_jj)`` (the largest an entry can be), as
    an orthogonal basis's Gram matrix has off its diagonal. The metric's ``M^-1`` keeps the
    zeros, so that the compiled ``J M^-1`` skips them.

    Parameters
    ----------
    A : ndarray
        A symmetric positive definite matrix.

    Returns
    -------
    ndarray
        ``A`` with those entries zero.
    """
    if A.size == 0:
        return A
    d = np.sqrt(np.abs(np.diag(A)))
    out = np.array(A, dtype=np.float64)
    out[np.abs(out) <= ROUNDING * np.outer(d, d)] = 0.0
    return out


def is_diagonal(A: Array) -> bool:
    """Whether the symmetric positive definite ``A`` is diagonal up to :data:`ROUNDING`.

    Parameters
    ----------
    A : ndarray
        A symmetric positive definite matrix.

    Returns
    -------
    bool
        Whether it is diagonal up to rounding.
    """
    return bool(np.count_nonzero(sparsify(A)) == np.count_nonzero(np.diag(A)))


@dataclass(frozen=True, eq=False)
class Whitening:
    """The change of coordinates ``c~ = T c`` of eq. (3)'s orthonormalised basis.

    Parameters
    ----------
    L : ndarray
        (b, b) lower Cholesky factor of the basis's Gram matrix, ``G = L L'``.
    Linv : ndarray
        (b, b) its inverse.
    Minv : ndarray
        (s, s) ``M~^-1 = blockdiag(R^-1 (x) I_b, W^-1)``.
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


def whitening(basis: Basis | None, m: int, R: Any, W: Array) -> Whitening | None:
    """The whitening of the L2 metric (3), or None where it would change nothing.

    It applies to a basis of at least two functions that are not orthogonal, with a constant
    ``R`` (or None, the identity) and any ``W``. An orthogonal basis needs none (its ``M^-1``
    is as sparse as the whitened one), and a time-varying ``R(t)`` couples the coefficients of
    the controls in a way no change of basis functions separates: such a metric is used as it
    is.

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

    Returns
    -------
    Whitening or None
        The change of coordinates, or None where it would change nothing.
    """
    if basis is None or basis.size < 2 or callable(R):
        return None
    G = basis.gram(1)
    if is_diagonal(G):
        return None
    Rm = np.eye(m) if R is None else np.asarray(R, dtype=np.float64)
    L = np.asarray(np.linalg.cholesky(G), dtype=np.float64)
    Linv = np.asarray(np.linalg.inv(L), dtype=np.float64)
    mb, p = m * basis.size, W.shape[0]
    Minv = np.zeros((mb + p, mb + p))
    Minv[:mb, :mb] = np.kron(_symmetric_inverse(Rm), np.eye(basis.size))
    Minv[mb:, mb:] = _symmetric_inverse(W)
    return Whitening(L, Linv, Minv, m)


def _symmetric_inverse(A: Array) -> Array:
    """The inverse of the SPD ``A``, exactly diagonal when ``A`` is and symmetric otherwise."""
    if is_diagonal(A):
        return np.diag(1.0 / np.diag(A))
    inv = np.linalg.inv(A)
    return np.asarray(0.5 * (inv + inv.T), dtype=np.float64)


def metric_of(basis: Basis | None, m: int, p: int, metric: str, R: Any, W: Any,
              max_condition: float) -> tuple[Array, Array, Whitening | None]:
    """The metric ``M`` of the inner product (3), its inverse and the loop's whitening.

    Parameters
    ----------
    basis : Basis or None
        The control basis (None for a stationary arm).
    m, p : int
        Numbers of controls and arm joints.
    metric : {"coefficients", "L2"}
        ``M = I``, or ``M = blockdiag(Q, W)`` with the Gram matrix ``Q = int P' R P dt``.
    R : None, (m, m) array_like or callable
        The control metric (L2 only).
    W : array_like, optional
        The (p, p) joint metric (L2 only), default I.
    max_condition : float
        The largest accepted condition number of ``M``.

    Returns
    -------
    M, Minv : ndarray
        (s, s), with the entries that are rounding zeroed (see :func:`sparsify`).
    white : Whitening or None
        See :func:`whitening`.

    Raises
    ------
    InvalidInputError
        ``R`` or ``W`` with the coefficients metric, a ``W`` that is not symmetric positive
        definite, or an ill-conditioned ``M`` (a degenerate basis).
    """
    b = basis.size if basis is not None else 0
    s = m * b + p
    if metric == "coefficients":
        if R is not None or W is not None:
            raise InvalidInputError("metric", metric,
                                    "'L2' when R or W is given (coefficients uses M = I)")
        return np.eye(s), np.eye(s), None
    Q = basis.gram(m, R) if basis is not None else np.zeros((0, 0))
    Wm = np.eye(p) if W is None else v.spd("W", W, p)
    M = np.zeros((s, s))
    M[: m * b, : m * b] = Q
    M[m * b :, m * b :] = Wm
    cond = float(np.linalg.cond(M)) if s else 1.0
    if not cond <= max_condition:
        raise InvalidInputError(
            "basis", basis, f"linearly independent functions for metric='L2': the "
            f"Gram matrix M has condition number {cond:.3g} (at most "
            f"{max_condition:g}); remove duplicate or near-duplicate functions")
    # an orthogonal basis's Gram matrix is diagonal up to its quadrature's rounding: such
    # entries are zeroed, so that the iteration's J M^-1 reads the nonzeros of a sparse M^-1
    # only (O(r s) for a diagonal one, not O(r s^2)); a basis that is not orthogonal is
    # whitened for the loop
    M = sparsify(M)
    Minv = np.linalg.inv(M)
    return M, sparsify(0.5 * (Minv + Minv.T)), whitening(basis, m, R, Wm)
