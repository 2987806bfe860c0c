"""The radius of Theorem 4.1, eqs. (19), (24), (25), and the tighter radii of docs/convergence.md.

Every radius here is *conditional*: Theorem 4.1 (and each tighter variant) concludes
convergence from ``||e0|| < r`` only under its assumptions, namely that the smallest eigenvalue
of the dexterity matrix stays at least ``lambda*`` at every iterate, ``lambda_min(D(c_k)) >=
lambda*``, and that the Lipschitz condition (18) with ``omega`` holds along every step. A start
inside a region where the bounds hold does not ensure the iterates stay there; see
:func:`endoik.convergence.certify` for a check on the ball the iteration can reach.

:func:`radius` is eq. (19) as printed, built from :func:`alpha` (24) and :func:`beta` (25).
:func:`radius_exact_norms` repeats the paper's argument with the exact norms in place of (24)
and (25); :func:`radius_spectral` keeps the eigen-decomposition of the error instead of the
triangle inequality; :func:`radius_tight` is the larger of the two. :func:`radius_misprint` is a
diagnostic only: the value the paper's Section 5 evidently computed (eq. (19) with the ``1 -``
under the root dropped). All of them broadcast over arrays of ``h`` and ``kappa``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik.errors import InvalidInputError

__all__ = [
    "CONDITION",
    "alpha",
    "alpha_tight",
    "beta",
    "beta_tight",
    "contraction",
    "radius",
    "radius_exact_norms",
    "radius_misprint",
    "radius_spectral",
    "radius_tight",
]

Array = NDArray[np.float64]
Scalar = float | Array

#: The assumption every radius of this module rests on, in words (printed beside each radius).
CONDITION = ("conditional on lambda_min(D(c_k)) >= lambda* at every iterate c_k and on the "
             "Lipschitz condition (18) with omega along every step (Theorem 4.1's assumptions); "
             "a start inside the region where these bounds were derived does not ensure them")


# --------------------------------------------------------------------------------------------
# Input checks for the radius formulas
# --------------------------------------------------------------------------------------------
def _positive(name: str, value: ArrayLike) -> Array:
    """A finite, strictly positive float array (any shape)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(name, value, "a positive number or an array of them") from exc
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(name, value, "finite numbers (no NaN or infinity)")
    if np.any(arr <= 0):
        bad = float(arr[arr <= 0].flat[0])
        raise InvalidInputError(name, bad, "a number > 0")
    return arr


def _out(x: Array) -> Scalar:
    return float(x) if np.ndim(x) == 0 else x


def _mu_max(mu_max: ArrayLike | None, lambda_star: Array) -> Array:
    """The upper bound of the dexterity eigenvalues (infinity for None), checked against
    ``lambda_star``."""
    if mu_max is None:
        return np.asarray(np.inf)
    arr = np.asarray(mu_max, dtype=np.float64)
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise InvalidInputError("mu_max", mu_max, "a number > 0 (or None for no upper bound)")
    if np.any(arr < lambda_star):
        raise InvalidInputError("mu_max", mu_max, "a number >= lambda_star")
    return arr


def _ratio(mu: Array, kappa: Array) -> Array:
    """``g(mu) = mu / (kappa + mu)``, with ``g(inf) = 1``."""
    with np.errstate(invalid="ignore"):
        g = mu / (kappa + mu)
    return np.where(np.isinf(mu), 1.0, g)


def _check_alpha_domain(h: Array, kappa: Array, lambda_star: Array) -> None:
    """Where the paper's bound (24) on ``||I - h D (kappa I + D)^-1||`` holds (docs/convergence.md).

    ``h <= 1``, or ``1 < h < 2`` with ``lambda*/(kappa + lambda*) <= 2 - h``.
    """
    g = lambda_star / (kappa + lambda_star)
    ok = (h <= 1.0) | ((h < 2.0) & (g <= 2.0 - h))
    if not np.all(ok):
        hb = np.broadcast_to(h, ok.shape)
        raise InvalidInputError(
            "h", float(hb[~ok].flat[0]),
            "0 < h <= 1, or 1 < h < 2 with lambda*/(kappa + lambda*) <= 2 - h: only there does "
            "alpha (24) bound ||I - h D (kappa I + D)^-1|| (Theorem 4.1's assumptions)")


def _check_h_below_2(h: Array) -> None:
    if np.any(h >= 2.0):
        raise InvalidInputError("h", float(h[h >= 2.0].flat[0]),
                                "0 < h < 2: for h >= 2 the iteration need not contract when the "
                                "dexterity eigenvalues are unbounded")


# --------------------------------------------------------------------------------------------
# The radius of Theorem 4.1 and its tighter companions
# --------------------------------------------------------------------------------------------
def alpha(h: ArrayLike, kappa: ArrayLike, lambda_star: ArrayLike) -> Scalar:
    """Linear contraction factor, eq. (24): ``alpha = sqrt(1 - lambda* h / (kappa + lambda*))``.

    Broadcasts over arrays. Refuses ``h`` where (24) is not a bound of
    ``||I - h D (kappa I + D)^-1||`` (see :func:`radius`).

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    lambda_star = _positive("lambda_star", lambda_star)
    _check_alpha_domain(h, kappa, lambda_star)
    return _out(np.sqrt(1.0 - lambda_star * h / (kappa + lambda_star)))


def beta(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike) -> Scalar:
    """Quadratic factor, eq. (25): ``beta = omega h^2 / (8 kappa)``, from ``||J^SRI|| <= 1/(2
    sqrt(kappa))``. Broadcasts over arrays.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    omega = _positive("omega", omega)
    return _out(omega * h**2 / (8.0 * kappa))


def radius(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike, lambda_star: ArrayLike) -> Scalar:
    """Radius of convergence, eq. (19), as printed:
    ``r = 8 kappa (1 - sqrt(1 - lambda* h / (kappa + lambda*))) / (omega h^2) = (1 - alpha)/beta``.

    Conditional: ``||e0|| < r`` implies convergence only if ``lambda_min(D(c_k)) >= lambda*``
    at every iterate and (18) holds with ``omega`` along every step (:data:`CONDITION`).
    Broadcasts over arrays of ``h`` and ``kappa`` (and of ``omega``, ``lambda_star``).
    Theorem 4.1 assumes ``h > 0``, ``kappa > 0``, ``omega > 0`` and ``lambda* > 0``; its bound
    (24) holds for ``h <= 1``, and for ``1 < h < 2`` only when
    ``lambda*/(kappa + lambda*) <= 2 - h``. Other inputs raise
    :class:`~endoik.errors.InvalidInputError`.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    a = np.asarray(alpha(h, kappa, lambda_star))
    b = np.asarray(beta(h, kappa, omega))
    # 1 - sqrt(1 - x) written without cancellation: x / (1 + sqrt(1 - x)) = x / (1 + alpha).
    lam = np.asarray(lambda_star, dtype=np.float64)
    x = np.asarray(h, dtype=np.float64) * lam / (np.asarray(kappa, dtype=np.float64) + lam)
    return _out(x / (1.0 + a) / b)


def radius_misprint(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike,
                    lambda_star: ArrayLike) -> Scalar:
    """Diagnostic only: ``8 kappa (1 - sqrt(lambda* h / (kappa + lambda*))) / (omega h^2)``.

    Eq. (19) with the ``1 -`` under the square root dropped. This reproduces the paper's
    r = 5.065060 (Section 5.2) and the scale of its Figures 1-2; it is not implied by
    Theorem 4.1 and is never used as a radius of convergence.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    omega = _positive("omega", omega)
    lambda_star = _positive("lambda_star", lambda_star)
    return _out(8.0 * kappa * (1.0 - np.sqrt(lambda_star * h / (kappa + lambda_star)))
                / (omega * h**2))


def alpha_tight(h: ArrayLike, kappa: ArrayLike, lambda_star: ArrayLike,
                mu_max: ArrayLike | None = None) -> Scalar:
    """Exact bound of ``||I - h D (kappa I + D)^-1||`` over spectra in ``[lambda*, mu_max]``
    (replaces eq. (24)): ``max(1 - h g(lambda*), h g(mu_max) - 1)``, ``g(mu) = mu/(kappa+mu)``.

    For ``h <= 1`` this is ``1 - h lambda*/(kappa + lambda*) = alpha**2``. ``mu_max`` (an upper
    bound of the dexterity eigenvalues) defaults to none (infinity), giving ``max(., h - 1)``.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.
    mu_max : float or array_like, optional
        An upper bound of the dexterity eigenvalues (default infinity).

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    lambda_star = _positive("lambda_star", lambda_star)
    mu = _mu_max(mu_max, lambda_star)
    return _out(np.maximum(1.0 - h * _ratio(lambda_star, kappa), h * _ratio(mu, kappa) - 1.0))


def beta_tight(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike, lambda_star: ArrayLike,
               mu_max: ArrayLike | None = None) -> Scalar:
    """Exact quadratic factor (replaces eq. (25)): ``(omega h^2 / 2) max mu/(kappa + mu)^2``
    over ``mu`` in ``[lambda*, mu_max]``.

    The maximum is ``1/(4 kappa)`` (the paper's value) when ``lambda* <= kappa <= mu_max``,
    and is attained at the nearer end of the interval otherwise.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.
    mu_max : float or array_like, optional
        An upper bound of the dexterity eigenvalues (default infinity).

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    omega = _positive("omega", omega)
    lambda_star = _positive("lambda_star", lambda_star)
    mu = _mu_max(mu_max, lambda_star)
    muc = np.clip(kappa, lambda_star, mu)  # the maximiser of mu/(kappa+mu)^2 on the interval
    phi = muc / (kappa + muc) ** 2
    return _out(0.5 * omega * h**2 * phi)


def radius_exact_norms(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike,
                       lambda_star: ArrayLike, mu_max: ArrayLike | None = None) -> Scalar:
    """Theorem 4.1's argument with exact norms: ``(1 - alpha_tight) / beta_tight``.

    Requires ``alpha_tight < 1`` (``h < 2`` without ``mu_max``). For ``h <= 1`` and
    ``lambda* <= kappa`` it equals ``8 kappa lambda* / ((kappa + lambda*) omega h)``, between one
    and two times eq. (19).

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.
    mu_max : float or array_like, optional
        An upper bound of the dexterity eigenvalues (default infinity).

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    hh = _positive("h", h)
    kk = _positive("kappa", kappa)
    lam = _positive("lambda_star", lambda_star)
    mu = _mu_max(mu_max, lam)
    # 1 - alpha_tight without cancellation: min(h g(lambda*), 2 - h g(mu_max))
    upper = 2.0 - hh * _ratio(mu, kk)
    if np.any(upper <= 0.0):
        hb = np.broadcast_to(hh, np.shape(upper))
        raise InvalidInputError("h", float(hb[upper <= 0.0].flat[0]),
                                "h with h mu_max/(kappa + mu_max) < 2 (h < 2 without mu_max)")
    one_minus_a = np.minimum(hh * _ratio(lam, kk), upper)
    b = np.asarray(beta_tight(h, kappa, omega, lambda_star, mu_max))
    return _out(one_minus_a / b)


def radius_spectral(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike,
                    lambda_star: ArrayLike) -> Scalar:
    """Radius from the eigen-decomposition of the error: ``(2 kappa + (2 - h) lambda*)/(omega h)``.

    Valid for ``0 < h < 2`` (docs/convergence.md, Theorem 2). The directions in which ``D`` is
    nearly singular contract slowly, but the step in them is small, so the quadratic term does
    not compete with the linear one there; the radius stays of order ``2 kappa / (omega h)``
    even as ``lambda* -> 0`` (only the rate depends on lambda*).

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    omega = _positive("omega", omega)
    lambda_star = _positive("lambda_star", lambda_star)
    _check_h_below_2(h)
    return _out((2.0 * kappa + (2.0 - h) * lambda_star) / (omega * h))


def radius_tight(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike, lambda_star: ArrayLike,
                 mu_max: ArrayLike | None = None) -> Scalar:
    """The tighter radius: ``max(radius_spectral, radius_exact_norms)``, both proved
    sufficient under Theorem 4.1's assumptions (docs/convergence.md), so conditional on them as
    (19) is (:data:`CONDITION`). Valid for ``0 < h < 2``.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.
    mu_max : float or array_like, optional
        An upper bound of the dexterity eigenvalues (default infinity).

    Returns
    -------
    float or ndarray
        The value, broadcast over the arguments.
    """
    hh = _positive("h", h)
    _check_h_below_2(hh)
    return _out(np.maximum(np.asarray(radius_spectral(h, kappa, omega, lambda_star)),
                           np.asarray(radius_exact_norms(h, kappa, omega, lambda_star, mu_max))))



def contraction(h: float, kappa: float, omega: float, lambda_star: float, e0: float) -> float:
    """Factor ``q < 1`` with ``||e_{k+1}|| <= q ||e_k||`` for all k, when ``e0 < radius_tight``.

    The smaller of Theorem 1's ``alpha_tight + beta_tight ||e0||`` and Theorem 2's
    ``1 - m0`` with ``m0 = min over mu >= lambda* of m(mu)``,
    ``m(mu) = h mu (2 kappa + (2 - h) mu - omega h ||e0||) / (2 (kappa + mu)^2)``
    (docs/convergence.md), under the same conditions as the radii. Returns ``1.0`` (no
    contraction is implied) when ``e0`` is not inside either radius.

    Parameters
    ----------
    h : float or array_like
        The step of (17).
    kappa : float or array_like
        The SRI inverse's kappa (13).
    omega : float or array_like
        The Lipschitz constant of (18).
    lambda_star : float or array_like
        The lower bound of the dexterity eigenvalues.
    e0 : float
        ``||e0||``.

    Returns
    -------
    float
        ``q`` (1.0 when none is implied).
    """
    h, kappa, omega, lam = (float(_positive(n, x)) for n, x in
                            (("h", h), ("kappa", kappa), ("omega", omega),
                             ("lambda_star", lambda_star)))
    _check_h_below_2(np.asarray(h))
    e0 = float(np.asarray(e0, dtype=np.float64))
    if not np.isfinite(e0) or e0 < 0:
        raise InvalidInputError("e0", e0, "a finite number >= 0")
    q = 1.0
    a_t = float(alpha_tight(h, kappa, lam))
    b_t = float(beta_tight(h, kappa, omega, lam))
    if b_t * e0 < float(radius_exact_norms(h, kappa, omega, lam)) * b_t:
        q = a_t + b_t * e0
    A = 2.0 * kappa - omega * h * e0
    B = 2.0 - h

    def m(mu: float) -> float:
        return h * mu * (A + B * mu) / (2.0 * (kappa + mu) ** 2)

    cands = [m(lam), h * B / 2.0]
    den = 2.0 * B * kappa - A
    if den != 0.0:
        mu_star = -A * kappa / den
        if mu_star > lam:
            cands.append(m(mu_star))
    m0 = min(cands)
    if m0 > 0.0:
        q = min(q, 1.0 - m0)
    return q
