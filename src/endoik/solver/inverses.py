"""Jacobian inverses in coefficient space with metric ``M``: eqs. (8), (9), (13).

Each function takes the Jacobian ``J`` (r, s) and ``Minv = M^-1`` (s, s; None for M = I) and
returns the (s, r) matrix ``J^#`` of the step ``c <- c - h J^# e``; the strategies of
:mod:`endoik.solver.strategies` wrap them behind one signature. The compiled solve loop computes the
same directions in :func:`endoik.kernels.engine.direction`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError

__all__ = ["SingularConfigurationError", "pseudo_inverse", "sri", "transpose"]

Array = NDArray[np.float64]


class SingularConfigurationError(InvalidInputError):
    """The pseudo-inverse was asked for at a singular configuration (rank J < r).

    Examples
    --------
    >>> import numpy as np
    >>> try:
    ...     pseudo_inverse(np.array([[1.0, 2.0], [2.0, 4.0]]))
    ... except SingularConfigurationError:
    ...     print("singular")
    singular
    """


def _jacobian(J: Array) -> Array:
    """``J`` checked: a finite 2-D (r, s) array."""
    try:
        arr = np.asarray(J, dtype=np.float64) if not isinstance(J, (str, bytes)) else None
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.ndim != 2:
        raise InvalidInputError("J", J, "a 2-D (r, s) array of real numbers")
    return v.matrix("J", arr, arr.shape)


def _adjoint(J: Array, Minv: Array | None) -> Array:
    """Adjoint Jacobian ``J* = M^-1 J'``, eq. (8), (s, r); checks ``Minv``."""
    if Minv is None:
        return J.T
    Minv = v.matrix("Minv", Minv, (J.shape[1], J.shape[1]))
    return Minv @ J.T


def sri(J: Array, kappa: float, Minv: Array | None = None) -> Array:
    """Singularity-robust inverse ``J* (kappa I + D)^-1``, ``D = J J*``, eq. (13).

    Parameters
    ----------
    J : ndarray, shape (r, s)
        The Jacobian (5) in coefficients.
    kappa : float
        The regularisation kappa > 0.
    Minv : ndarray, shape (s, s), optional
        ``M^-1`` of the inner product (3); None for M = I.

    Returns
    -------
    ndarray, shape (s, r)
    """
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    J = _jacobian(J)
    Js = _adjoint(J, Minv)
    D = J @ Js
    return np.asarray(np.linalg.solve(kappa * np.eye(J.shape[0]) + D, Js.T).T, dtype=np.float64)


def pseudo_inverse(J: Array, Minv: Array | None = None, rcond: float = 1e-12) -> Array:
    """Jacobian pseudo-inverse ``J* D^-1`` (eq. 13 with kappa = 0); refuses singular J.

    Parameters
    ----------
    J : ndarray, shape (r, s)
        The Jacobian (5) in coefficients.
    Minv : ndarray, shape (s, s), optional
        ``M^-1`` of the inner product (3); None for M = I.
    rcond : float
        ``J`` is singular when the smallest eigenvalue of ``D = J J*`` is at most ``rcond``
        times the largest.

    Returns
    -------
    ndarray, shape (s, r)

    Raises
    ------
    SingularConfigurationError
        At a singular configuration.
    """
    rcond = v.real("rcond", rcond, low=0.0, high=1.0)
    J = _jacobian(J)
    Js = _adjoint(J, Minv)
    D = J @ Js
    w = np.linalg.eigvalsh(0.5 * (D + D.T))
    if w.size and (w[-1] <= 0 or w[0] <= rcond * w[-1]):
        raise SingularConfigurationError(
            "J", f"dexterity eigenvalues {w}", f"a regular configuration (rank {J.shape[0]})")
    return np.asarray(np.linalg.solve(D, Js.T).T, dtype=np.float64)


def transpose(J: Array, Minv: Array | None = None) -> Array:
    """Jacobian transpose (adjoint) ``J* = M^-1 J'``, eq. (8).

    Parameters
    ----------
    J : ndarray, shape (r, s)
        The Jacobian (5) in coefficients.
    Minv : ndarray, shape (s, s), optional
        ``M^-1`` of the inner product (3); None for M = I.

    Returns
    -------
    ndarray, shape (s, r)
    """
    return _adjoint(_jacobian(J), Minv)
