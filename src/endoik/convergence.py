"""Convergence assessment, Section 4 and eqs. (18)-(27): radius, Lipschitz constant, lambda*.

Three groups of functions:

* **Radii.** :func:`radius` is eq. (19) as printed, built from :func:`alpha` (24) and
  :func:`beta` (25). :func:`radius_exact_norms` repeats the paper's argument with the exact
  norms in place of (24) and (25); :func:`radius_spectral` keeps the eigen-decomposition of the
  error instead of the triangle inequality; :func:`radius_tight` is the larger of the two. The
  proofs are in ``docs/convergence.md``. :func:`radius_misprint` is a diagnostic only: the value
  the paper's Section 5 evidently computed (eq. (19) with the ``1 -`` under the root dropped).
  All of them broadcast over arrays of ``h`` and ``kappa``.
* **Constants.** The paper's analytic values (:func:`omega_planar_arm`,
  :func:`lambda_star_planar_arm_3r`, :func:`omega_chained_form`,
  :func:`lambda_star_chained_form`), the exact minimum for the chained form
  (:func:`lambda_min_chained_form`), and estimators over a :class:`Region`: delta of Lemma 5.1
  (27), the Lipschitz constant omega (18) by the lemma or by the curvature of ``K``, and the true
  minimum of the dexterity eigenvalues. Each estimator samples with an explicit seed and refines
  the best samples with :func:`scipy.optimize.minimize`; the result is an :class:`Estimate`.
* **Local and command-line summaries.** :func:`local_estimate` evaluates the constants over a
  ball around the path one solve actually takes; :func:`radius_report` gives the radii for a
  built-in model as a dictionary ready to print.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from . import _validate as v
from .errors import ChoiceError, InvalidInputError, InvalidTypeError
from .problem import Problem

__all__ = [
    "RADIUS_MODELS",
    "Estimate",
    "LocalEstimate",
    "Region",
    "alpha",
    "alpha_tight",
    "beta",
    "beta_tight",
    "chained_form_region",
    "curvature_at",
    "delta_at",
    "estimate_delta",
    "estimate_lambda_star",
    "estimate_omega",
    "lambda_min",
    "lambda_min_chained_form",
    "lambda_star_chained_form",
    "lambda_star_planar_arm_3r",
    "local_estimate",
    "omega_chained_form",
    "omega_planar_arm",
    "planar_arm_region",
    "radius",
    "radius_exact_norms",
    "radius_misprint",
    "radius_report",
    "radius_spectral",
    "radius_tight",
    "second_derivatives",
]

Array = NDArray[np.float64]
Scalar = float | Array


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
    """
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    lambda_star = _positive("lambda_star", lambda_star)
    _check_alpha_domain(h, kappa, lambda_star)
    return _out(np.sqrt(1.0 - lambda_star * h / (kappa + lambda_star)))


def beta(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike) -> Scalar:
    """Quadratic factor, eq. (25): ``beta = omega h^2 / (8 kappa)``, from ``||J^SRI|| <= 1/(2
    sqrt(kappa))``. Broadcasts over arrays."""
    h = _positive("h", h)
    kappa = _positive("kappa", kappa)
    omega = _positive("omega", omega)
    return _out(omega * h**2 / (8.0 * kappa))


def radius(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike, lambda_star: ArrayLike) -> Scalar:
    """Radius of guaranteed convergence, eq. (19), as printed:
    ``r = 8 kappa (1 - sqrt(1 - lambda* h / (kappa + lambda*))) / (omega h^2) = (1 - alpha)/beta``.

    Broadcasts over arrays of ``h`` and ``kappa`` (and of ``omega``, ``lambda_star``).
    Theorem 4.1 assumes ``h > 0``, ``kappa > 0``, ``omega > 0`` and ``lambda* > 0``; its bound
    (24) holds for ``h <= 1``, and for ``1 < h < 2`` only when
    ``lambda*/(kappa + lambda*) <= 2 - h``. Other inputs raise
    :class:`~endoik.errors.InvalidInputError`.
    """
    a = np.asarray(alpha(h, kappa, lambda_star))
    b = np.asarray(beta(h, kappa, omega))
    # 1 - sqrt(1 - x) written without cancellation: x / (1 + sqrt(1 - x)) = x / (1 + alpha).
    x = np.asarray(h, dtype=np.float64) * lambda_star / (np.asarray(kappa, dtype=np.float64)
                                                         + lambda_star)
    return _out(x / (1.0 + a) / b)


def radius_misprint(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike,
                    lambda_star: ArrayLike) -> Scalar:
    """Diagnostic only: ``8 kappa (1 - sqrt(lambda* h / (kappa + lambda*))) / (omega h^2)``.

    Eq. (19) with the ``1 -`` under the square root dropped. This reproduces the paper's
    r = 5.065060 (Section 5.2) and the scale of its Figures 1-2; it is not implied by
    Theorem 4.1 and is never used as a guarantee.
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
    """
    a = np.asarray(alpha_tight(h, kappa, lambda_star, mu_max))
    if np.any(a >= 1.0):
        hb = np.broadcast_to(np.asarray(h, dtype=np.float64), a.shape)
        raise InvalidInputError("h", float(hb[a >= 1.0].flat[0]),
                                "h with h mu_max/(kappa + mu_max) < 2 (h < 2 without mu_max)")
    b = np.asarray(beta_tight(h, kappa, omega, lambda_star, mu_max))
    return _out((1.0 - a) / b)


def radius_spectral(h: ArrayLike, kappa: ArrayLike, omega: ArrayLike,
                    lambda_star: ArrayLike) -> Scalar:
    """Radius from the eigen-decomposition of the error: ``(2 kappa + (2 - h) lambda*)/(omega h)``.

    Valid for ``0 < h < 2`` (docs/convergence.md, Theorem 2). The directions in which ``D`` is
    nearly singular contract slowly, but the step in them is small, so the quadratic term does
    not compete with the linear one there; the radius stays of order ``2 kappa / (omega h)``
    even as ``lambda* -> 0`` (only the rate depends on lambda*).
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
    sufficient under Theorem 4.1's assumptions (docs/convergence.md). Valid for ``0 < h < 2``.
    """
    hh = _positive("h", h)
    _check_h_below_2(hh)
    return _out(np.maximum(np.asarray(radius_spectral(h, kappa, omega, lambda_star)),
                           np.asarray(radius_exact_norms(h, kappa, omega, lambda_star, mu_max))))


# --------------------------------------------------------------------------------------------
# The paper's analytic constants (Section 5)
# --------------------------------------------------------------------------------------------
def _lengths(lengths: Sequence[float]) -> Array:
    arr = v.vector("lengths", lengths)
    if arr.size == 0 or np.any(arr <= 0):
        raise InvalidInputError("lengths", lengths, "positive link lengths")
    return arr


def omega_planar_arm(lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> float:
    """Lipschitz constant of a planar nR arm by Lemma 5.1 (Section 5.1): ``omega = p delta``
    with ``delta = l1 + ... + lp``; for the 3R arm ``3 (l1 + l2 + l3)``."""
    ls = _lengths(lengths)
    return float(ls.size * ls.sum())


def lambda_star_planar_arm_3r(eps: float, lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> float:
    """The paper's lower bound of the dexterity eigenvalues of the 3R arm for ``|s3| >= eps``
    (Section 5.1): ``l2^2 l3^2 eps^2 / ((l1+l2+l3)^2 + (l2+l3)^2 + l3^2)``."""
    ls = _lengths(lengths)
    if ls.size != 3:
        raise InvalidInputError("lengths", lengths, "three link lengths (the 3R arm)")
    eps = v.real("eps", eps, low=0.0, high=1.0, low_open=True)
    l1, l2, l3 = ls
    return float(l2**2 * l3**2 * eps**2 / ((l1 + l2 + l3) ** 2 + (l2 + l3) ** 2 + l3**2))


def omega_chained_form() -> float:
    """Lipschitz constant of the chained form by Lemma 5.1 (Section 5.2): ``omega = 4 * 2 pi^2
    = 8 pi^2`` (s = 4 coefficients, ``delta = 2 pi^2``)."""
    return 8.0 * math.pi**2


def lambda_star_chained_form(eps: float, eta: float) -> float:
    """The paper's lower bound of the chained form's dexterity eigenvalues (Section 5.2) for
    ``l1^2 + l3^2 >= eps^2``, ``l2^2 + l4^2 <= eta^2``:
    ``eps^2 / (eps^2 (pi^2 + pi + 1) + eta^2 (pi + 1) + 1)``."""
    eps = v.real("eps", eps, low=0.0, low_open=True)
    eta = v.real("eta", eta, low=0.0)
    pi = math.pi
    return eps**2 / (eps**2 * (pi**2 + pi + 1) + eta**2 * (pi + 1) + 1)


def lambda_min_chained_form(eps: float, eta: float) -> float:
    """Exact minimum of the smallest eigenvalue of ``D = J J'`` for the closed-form chained-form
    Jacobian of Section 5.2 over ``l1^2 + l3^2 >= eps^2``, ``l2^2 + l4^2 <= eta^2``.

    ``D = 4 pi^2 [[1, 0, a], [0, 1, c], [a, c, d]]`` with ``a = pi l3 + l4``, ``c = pi l1 - l2``,
    ``d = a^2 + c^2 + rho^2``, ``rho^2 = l1^2 + l3^2``; its eigenvalues are ``4 pi^2`` and
    ``4 pi^2 ((1+d) -+ sqrt((1+d)^2 - 4 rho^2)) / 2``. The smallest is least at ``rho = eps``
    and the largest ``d = (pi eps + eta)^2 + eps^2`` (docs/convergence.md).
    """
    eps = v.real("eps", eps, low=0.0, low_open=True)
    eta = v.real("eta", eta, low=0.0)
    d = (math.pi * eps + eta) ** 2 + eps**2
    s = 1.0 + d
    small = 2.0 * eps**2 / (s + math.sqrt(s * s - 4.0 * eps**2))
    return 4.0 * math.pi**2 * min(small, 1.0)


# --------------------------------------------------------------------------------------------
# Regions of configurations
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Region:
    """A set of configurations ``c`` in R^s: a box ``[lower, upper]`` intersected with the
    constraints ``g(c) >= 0`` (each a callable), optionally a ball ``||c - center|| <= radius``.

    ``description`` says in words what the region is; reports print it beside each estimate.
    """

    lower: Array
    upper: Array
    constraints: tuple[Callable[[Array], float], ...] = ()
    description: str = ""
    center: Array | None = None
    radius: float | None = None

    def __post_init__(self) -> None:
        lo = v.vector("lower", self.lower)
        hi = v.vector("upper", self.upper, lo.size)
        if np.any(hi < lo):
            raise InvalidInputError("upper", self.upper, "upper >= lower componentwise")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return int(self.lower.size)

    @classmethod
    def box(cls, lower: ArrayLike, upper: ArrayLike, description: str = "") -> Region:
        """The box ``[lower, upper]``."""
        lo = v.vector("lower", lower)
        hi = v.vector("upper", upper, lo.size)
        return cls(lo, hi, (), description or f"box [{_fmt(lo)}, {_fmt(hi)}]")

    @classmethod
    def ball(cls, center: ArrayLike, radius: float, description: str = "") -> Region:
        """The Euclidean ball ``||c - center|| <= radius``."""
        c = v.vector("center", center)
        rad = v.real("radius", radius, low=0.0)
        return cls(c - rad, c + rad, (), description or f"ball of radius {rad:g} about "
                   f"[{_fmt(c)}]", center=c, radius=rad)

    def all_constraints(self) -> list[Callable[[Array], float]]:
        cons = list(self.constraints)
        if self.center is not None and self.radius is not None:
            center, rad = self.center, self.radius
            cons.append(lambda c: rad**2 - float(np.sum((c - center) ** 2)))
        return cons

    def contains(self, c: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether ``c`` lies in the region (constraints met to within ``tol``)."""
        x = np.asarray(c, dtype=np.float64)
        if np.any(x < self.lower - tol) or np.any(x > self.upper + tol):
            return False
        return all(g(x) >= -tol for g in self.all_constraints())

    def sample(self, n: int, rng: np.random.Generator) -> Array:
        """``n`` points uniformly distributed in the region (rejection from the box)."""
        n = v.integer("samples", n, low=1)
        out: list[Array] = []
        got = 0
        for _ in range(1000):
            if self.center is not None and self.radius is not None:
                d = rng.normal(size=(2 * n, self.dim))
                d /= np.linalg.norm(d, axis=1, keepdims=True)
                rad = self.radius * rng.uniform(size=(2 * n, 1)) ** (1.0 / self.dim)
                X = self.center + rad * d
            else:
                X = rng.uniform(self.lower, self.upper, size=(2 * n, self.dim))
            keep = [x for x in X if self.contains(x, 0.0)]
            out.extend(keep)
            got += len(keep)
            if got >= n:
                break
        if got < n:
            raise InvalidInputError("region", self.description,
                                    "a region of positive volume (rejection sampling failed)")
        return np.array(out[:n])


def _fmt(x: Array) -> str:
    return ", ".join(f"{val:.4g}" for val in x)


def planar_arm_region(eps: float, p: int = 3) -> Region:
    """Section 5.1's region for the nR arm: joints in ``[-pi, pi]`` and ``|sin x3| >= eps``."""
    eps = v.real("eps", eps, low=0.0, high=1.0, low_open=True)
    p = v.integer("p", p, low=3)
    return Region(np.full(p, -math.pi), np.full(p, math.pi),
                  (lambda c: math.sin(c[2]) ** 2 - eps**2,),
                  f"x in [-pi, pi]^{p}, |sin x3| >= {eps:g}")


def chained_form_region(eps: float, eta: float, bound: float = 3.0) -> Region:
    """Section 5.2's region, ``l1^2 + l3^2 >= eps^2`` and ``l2^2 + l4^2 <= eta^2``, within the
    box ``|l1|, |l3| <= bound`` (the paper's region is unbounded in ``l1``, ``l3``; the smallest
    eigenvalue grows with ``l1^2 + l3^2``, see :func:`lambda_min_chained_form`)."""
    eps = v.real("eps", eps, low=0.0, low_open=True)
    eta = v.real("eta", eta, low=0.0, low_open=True)
    bound = v.real("bound", bound, low=0.0, low_open=True)
    return Region(np.array([-bound, -eta, -bound, -eta]), np.array([bound, eta, bound, eta]),
                  (lambda c: c[0] ** 2 + c[2] ** 2 - eps**2,
                   lambda c: eta**2 - c[1] ** 2 - c[3] ** 2),
                  f"l1^2 + l3^2 >= {eps:g}^2, l2^2 + l4^2 <= {eta:g}^2, |l1|, |l3| <= {bound:g}")


# --------------------------------------------------------------------------------------------
# Pointwise quantities: second derivatives, delta (27), curvature, smallest eigenvalue
# --------------------------------------------------------------------------------------------
class _Jac:
    """The exact Jacobian of a problem, called without per-call validation (for inner loops)."""

    def __init__(self, problem: Problem) -> None:
        if not isinstance(problem, Problem):
            raise InvalidInputError("problem", problem, "an endoik.Problem")
        self.pr = problem
        self.engine = problem.engine

    def __call__(self, c: Array) -> Array:
        return self.engine.forward(np.ascontiguousarray(c, dtype=np.float64), True)[2]


def _second(jac: _Jac, c: Array, step: float | None) -> Array:
    s = c.size
    r = jac.pr.r
    H = np.empty((r, s, s))
    for j in range(s):
        hj = step if step is not None else 1e-4 * max(1.0, abs(c[j]))
        cp = c.copy()
        cm = c.copy()
        cp[j] += hj
        cm[j] -= hj
        H[:, :, j] = (jac(cp) - jac(cm)) / (2.0 * hj)
    return 0.5 * (H + H.transpose(0, 2, 1))


def second_derivatives(problem: Problem, c: ArrayLike, *, step: float | None = None) -> Array:
    """Second derivatives ``H[:, i, j] = d J_i / d c_j = d^2 K / dc_i dc_j`` at ``c``, (r, s, s).

    Central differences of the exact Jacobian :meth:`Problem.jacobian` (step ``1e-4 max(1,
    |c_j|)`` unless given), symmetrised in ``(i, j)``. Exact up to round-off when ``K`` is
    quadratic (the chained form).
    """
    cc = _problem(problem).config(c)
    if step is not None:
        step = v.real("step", step, low=0.0, low_open=True)
    return _second(_Jac(problem), cc, step)


def _problem(problem: Any) -> Problem:
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    return problem


def _delta(H: Array) -> float:
    return float(np.sqrt((H**2).sum(axis=0)).max())


def _msqrt_inv(M: Array) -> Array:
    w, V = np.linalg.eigh(M)
    return (V / np.sqrt(w)) @ V.T


def _directions(r: int) -> Array:
    """A fixed, quasi-uniform set of unit vectors of R^r (one of each pair +-w)."""
    if r == 2:
        a = np.linspace(0.0, math.pi, 181)[:-1]
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    if r == 3:
        k = np.arange(800) + 0.5
        z = k / 800.0
        phi = math.pi * (1 + 5**0.5) * k
        rr = np.sqrt(1 - z**2)
        return np.stack([rr * np.cos(phi), rr * np.sin(phi), z], axis=1)
    W = np.random.default_rng(12345).normal(size=(400 * r, r))
    return np.vstack([np.eye(r), W / np.linalg.norm(W, axis=1, keepdims=True)])


def _curvature(H: Array, Mih: Array | None, fine: bool = True) -> float:
    """``max ||H[v, v]||`` over ``||v||_M = 1`` = ``max_{|w|=1} rho(sum_k w_k H_k)``.

    The maximum over ``w`` is taken on a fixed set of directions, then (``fine``) refined by
    Nelder-Mead from the best one.
    """
    if Mih is not None:
        H = np.einsum("ab,kbc,cd->kad", Mih, H, Mih)
    r = H.shape[0]
    if r == 1:
        return float(np.abs(np.linalg.eigvalsh(H[0])).max())
    W = _directions(r)
    ev = np.linalg.eigvalsh(np.tensordot(W, H, axes=1))
    vals = np.abs(ev).max(axis=1)
    best = float(vals.max())
    if not fine:
        return best

    def rho(w: Array) -> float:
        w = w / np.linalg.norm(w)
        return float(np.abs(np.linalg.eigvalsh(np.tensordot(w, H, axes=1))).max())

    res = minimize(lambda w: -rho(w), W[int(np.argmax(vals))], method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 600})
    return max(best, -float(res.fun))


def delta_at(problem: Problem, c: ArrayLike) -> float:
    """``max_{i,j} ||d J_i(c) / d c_j||`` at one configuration, the quantity bounded in eq. (27)."""
    return _delta(second_derivatives(problem, c))


def curvature_at(problem: Problem, c: ArrayLike) -> float:
    """``max ||d^2 K(c)[v, v]||`` over ``||v||_M = 1``: a Lipschitz constant (18) at ``c``.

    Never larger than ``s * delta_at(c) / lambda_min(M)`` (Lemma 5.1), often much smaller.
    """
    H = second_derivatives(problem, c)
    return _curvature(H, None if problem.euclid else _msqrt_inv(problem.M), True)


def lambda_min(problem: Problem, c: ArrayLike) -> float:
    """Smallest eigenvalue of the dexterity matrix ``D(c)``, eq. (9)."""
    return float(np.linalg.eigvalsh(_problem(problem).dexterity(c))[0])


# --------------------------------------------------------------------------------------------
# Estimators over a region
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Estimate:
    """A sampled-and-refined extremum of a quantity over a region; an *estimate*, not a bound.

    A sampled maximum is at most the true supremum (a sampled minimum at least the true
    infimum). ``argument`` is where the extremum was found.
    """

    quantity: str
    value: float
    argument: Array
    region: str
    samples: int
    refined: int
    seed: int
    sense: str
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"quantity": self.quantity, "value": self.value,
                "argument": self.argument.tolist(), "region": self.region,
                "samples": self.samples, "refined": self.refined, "seed": self.seed,
                "sense": self.sense, "kind": "estimate", **self.extra}

    def __str__(self) -> str:
        return (f"{self.quantity} ~ {self.value:.6g} (estimate: {self.sense} of {self.samples} "
                f"samples, {self.refined} refined; region {self.region}; seed {self.seed})")


def _check_region(problem: Problem, region: Region) -> None:
    if not isinstance(region, Region):
        raise InvalidInputError("region", region, "an endoik.convergence.Region")
    if region.dim != problem.s:
        raise InvalidInputError("region", region.description,
                                f"a region in R^{problem.s} (the problem's s)")


def _pull_back(region: Region, x: Array, z: Array) -> Array:
    """``z`` if it lies in the region, else the last point of the segment from the feasible
    ``x`` towards ``z`` that does (bisection): a local optimiser's answer just outside an
    active constraint is pulled back inside."""
    if region.contains(z, 0.0):
        return z
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if region.contains(x + mid * (z - x), 0.0):
            lo = mid
        else:
            hi = mid
    return x + lo * (z - x)


def _extremum(f: Callable[[Array], float], region: Region, *, maximise: bool, samples: int,
              refine: int, seed: int, quantity: str, transform: Callable[[float], float]
              | None = None, passes: int = 3) -> Estimate:
    """Seeded sampling, then local refinement of the best ``refine`` samples: up to ``passes``
    SLSQP runs within the region, each restarted from the last feasible improvement."""
    samples = v.integer("samples", samples, low=1)
    refine = v.integer("refine", refine, low=0)
    rng = np.random.default_rng(seed)
    X = region.sample(samples, rng)
    sign = -1.0 if maximise else 1.0
    obj = transform if transform is not None else (lambda val: val)
    vals = np.array([sign * obj(f(x)) for x in X])
    order = np.argsort(vals)
    best_x = X[order[0]].copy()
    best_v = float(vals[order[0]])
    cons = [{"type": "ineq", "fun": g} for g in region.all_constraints()]
    bounds = list(zip(region.lower, region.upper, strict=True))
    for idx in order[:refine]:
        x = X[idx]
        for _ in range(passes):
            try:
                res = minimize(lambda z: sign * obj(f(z)), x, method="SLSQP", bounds=bounds,
                               constraints=cons, options={"maxiter": 200, "ftol": 1e-14})
            except (ValueError, FloatingPointError, np.linalg.LinAlgError):
                break
            z = _pull_back(region, x, np.clip(res.x, region.lower, region.upper))
            val = sign * obj(f(z))
            if not (np.isfinite(val) and val < sign * obj(f(x))):
                break
            x = z
            if val < best_v:
                best_v, best_x = float(val), z
    value = f(best_x)
    return Estimate(quantity=quantity, value=float(value), argument=best_x,
                    region=region.description, samples=samples, refined=min(refine, samples),
                    seed=seed, sense="maximum" if maximise else "minimum")


def estimate_delta(problem: Problem, region: Region, *, samples: int = 200, refine: int = 4,
                   seed: int = 0) -> Estimate:
    """Estimate delta of Lemma 5.1, eq. (27): ``max ||d J_i / d c_j||`` over ``region``."""
    _check_region(problem, region)
    jac = _Jac(problem)
    with np.errstate(all="ignore"):
        return _extremum(lambda c: _delta(_second(jac, c, None)), region, maximise=True,
                         samples=samples, refine=refine, seed=seed, quantity="delta")


def estimate_omega(problem: Problem, region: Region, *, method: str = "lemma",
                   samples: int = 200, refine: int = 4, seed: int = 0) -> Estimate:
    """Estimate the Lipschitz constant omega of (18) over ``region``.

    ``method="lemma"``: Lemma 5.1, ``omega = s delta / lambda_min(M)`` (``s delta`` for M = I).
    ``method="curvature"``: ``max ||d^2 K(c)[v, v]||`` over ``||v||_M = 1`` and ``c`` in the
    region, a valid omega for (18) when the region is convex (docs/convergence.md); never larger
    than the lemma's value.
    """
    _check_region(problem, region)
    methods = ("lemma", "curvature")
    if method not in methods:
        raise ChoiceError("method", method, methods)
    if method == "lemma":
        est = estimate_delta(problem, region, samples=samples, refine=refine, seed=seed)
        mmin = 1.0 if problem.euclid else float(np.linalg.eigvalsh(problem.M)[0])
        return Estimate("omega", problem.s * est.value / mmin, est.argument, est.region,
                        est.samples, est.refined, seed, "maximum",
                        {"method": "lemma 5.1", "delta": est.value, "s": problem.s})
    jac = _Jac(problem)
    Mih = None if problem.euclid else _msqrt_inv(problem.M)
    with np.errstate(all="ignore"):
        est = _extremum(lambda c: _curvature(_second(jac, c, None), Mih, False), region,
                        maximise=True, samples=samples, refine=refine, seed=seed,
                        quantity="omega")
        value = _curvature(_second(jac, est.argument, None), Mih, True)
    return Estimate("omega", value, est.argument, est.region, est.samples, est.refined,
                    seed, "maximum", {"method": "curvature"})


def estimate_lambda_star(problem: Problem, region: Region, *, samples: int = 400,
                         refine: int = 12, seed: int = 0) -> Estimate:
    """Estimate the true minimum over ``region`` of the smallest dexterity eigenvalue (9).

    The minimisation runs on ``log lambda_min`` (the values span many decades near
    singularities). A sampled minimum is at least the true infimum, so a valid lower bound such
    as the paper's must never exceed it.
    """
    _check_region(problem, region)
    jac = _Jac(problem)
    Minv = problem.Minv

    def lam(c: Array) -> float:
        J = jac(c)
        D = J @ Minv @ J.T
        return float(np.linalg.eigvalsh(0.5 * (D + D.T))[0])

    def log_pos(val: float) -> float:
        return math.log(val) if val > 0 else -1e3 + val

    with np.errstate(all="ignore"):
        return _extremum(lam, region, maximise=False, samples=samples, refine=refine, seed=seed,
                         quantity="lambda_star", transform=log_pos)


# --------------------------------------------------------------------------------------------
# A local estimate along the path of one solve
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LocalEstimate:
    """Constants and radii over the configurations one solve visits (a ball around its path).

    ``lambda_star`` and ``omega`` are estimates over the union of balls of radius ``margin``
    about the iterates (and the midpoints of the steps); ``radius`` is :func:`radius_tight` with
    them, ``radius_19`` is eq. (19) with them. ``guarantee_from`` is the first iteration N with
    ``||e_N||`` below the tight radius computed from the constants of the path from N on
    (Remark 1: the theorem's condition need only hold from some N on); None if never.
    """

    target: Array
    c0: Array
    h: float
    kappa: float
    margin: float
    iterations: int
    status: str
    e0: float
    lambda_star: float
    omega: float
    omega_lemma: float
    radius: float
    radius_19: float
    guarantee_from: int | None
    samples: int
    seed: int
    path_lambda_min: Array = field(repr=False)
    path_errors: Array = field(repr=False)

    @property
    def covers_e0(self) -> bool:
        return self.e0 < self.radius

    def to_dict(self) -> dict[str, Any]:
        return {"target": self.target.tolist(), "c0": self.c0.tolist(), "h": self.h,
                "kappa": self.kappa, "margin": self.margin, "iterations": self.iterations,
                "status": self.status, "e0": self.e0, "lambda_star": self.lambda_star,
                "omega": self.omega, "omega_lemma": self.omega_lemma, "radius": self.radius,
                "radius_19": self.radius_19, "covers_e0": self.covers_e0,
                "guarantee_from": self.guarantee_from, "samples": self.samples,
                "seed": self.seed, "kind": "estimate"}


def _path(problem: Problem, target: Array, c0: Array, h: float, kappa: float, tol: float,
          max_iter: int) -> tuple[Array, Array, str]:
    """Iterates of (17) with the engine's own step direction; (K+1, s) and errors (K+1,)."""
    from .solver import replay

    rep = replay(problem, target, c0, iterations=max_iter, kappa=kappa, h=h, tol=tol)
    status = "max_iter" if rep.status is None else str(rep.status)
    if rep.status is None and rep.norms[-1] <= tol:
        status = "converged"
    return rep.c, rep.norms, status


def local_estimate(problem: Problem, target: ArrayLike, c0: ArrayLike | None = None, *,
                   h: float = 0.1, kappa: float = 0.5, margin: float = 0.05,
                   samples: int = 4, seed: int = 0, tol: float = 1e-6,
                   max_iter: int = 2000) -> LocalEstimate:
    """Local constants and radius for one problem: lambda* and omega over the region the
    iteration (17) actually visits, a ball of radius ``margin`` around each iterate and step
    midpoint (``samples`` random points per ball, plus the points themselves).

    The estimate is a posteriori: it explains the convergence of this path by Theorem 4.1 with
    local constants (the path did stay in the region), it does not predict other paths.
    """
    tgt = problem.target(target)
    start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    h = v.real("h", h, low=0.0, high=2.0, low_open=True, high_open=True)
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    margin = v.real("margin", margin, low=0.0)
    samples = v.integer("samples", samples, low=0)
    cs, errs, status = _path(problem, tgt, start, h, kappa, tol, max_iter)
    rng = np.random.default_rng(seed)
    mids = 0.5 * (cs[1:] + cs[:-1])
    anchors = np.vstack([cs, mids]) if len(cs) > 1 else cs
    jac = _Jac(problem)
    Mih = None if problem.euclid else _msqrt_inv(problem.M)
    mmin = 1.0 if problem.euclid else float(np.linalg.eigvalsh(problem.M)[0])
    K = len(cs)
    # per-anchor extremes over its ball: anchor k < K is iterate k, K + k the midpoint of step k
    lam_at = np.full(len(anchors), np.inf)
    om_at = np.zeros(len(anchors))
    dl_at = np.zeros(len(anchors))
    with np.errstate(all="ignore"):
        for a, p in enumerate(anchors):
            pts = [p]
            if margin > 0 and samples > 0:
                d = rng.normal(size=(samples, problem.s))
                d /= np.linalg.norm(d, axis=1, keepdims=True)
                rad = margin * rng.uniform(size=(samples, 1)) ** (1.0 / problem.s)
                pts.extend(p + rad * d)
            for x in pts:
                J = jac(x)
                D = J @ problem.Minv @ J.T
                lam_at[a] = min(lam_at[a], float(np.linalg.eigvalsh(0.5 * (D + D.T))[0]))
                H = _second(jac, x, None)
                om_at[a] = max(om_at[a], _curvature(H, Mih, False))
                dl_at[a] = max(dl_at[a], _delta(H))
    lam_star = float(lam_at.min())
    # refine the direction search at the anchor with the largest (coarse) curvature
    omega = max(float(om_at.max()),
                _curvature(_second(jac, anchors[int(np.argmax(om_at))], None), Mih, True))
    omega_lemma = problem.s * float(dl_at.max()) / mmin
    ok = lam_star > 0 and omega > 0
    r_tight = float(radius_tight(h, kappa, omega, lam_star)) if ok else 0.0
    try:
        r19 = float(radius(h, kappa, omega, lam_star)) if ok else 0.0
    except InvalidInputError:
        r19 = 0.0
    # Remark 1: from iteration N on, with the constants of the path's tail.
    lam_it = lam_at[:K]
    om_it = om_at[:K].copy()
    lam_tail = lam_it.copy()
    if K > 1:
        lam_mid = lam_at[K:]
        om_mid = om_at[K:]
        for k in range(K - 1):
            lam_tail[k] = min(lam_tail[k], lam_mid[k])
            om_it[k] = max(om_it[k], om_mid[k])
    lam_suffix = np.minimum.accumulate(lam_tail[::-1])[::-1]
    om_suffix = np.maximum.accumulate(om_it[::-1])[::-1]
    guarantee = None
    for k in range(K):
        if lam_suffix[k] > 0 and om_suffix[k] > 0:
            rk = float(radius_tight(h, kappa, om_suffix[k], lam_suffix[k]))
            if errs[k] < rk:
                guarantee = k
                break
    return LocalEstimate(target=tgt, c0=start, h=h, kappa=kappa, margin=margin,
                         iterations=K - 1, status=status, e0=float(errs[0]),
                         lambda_star=lam_star, omega=omega, omega_lemma=omega_lemma,
                         radius=r_tight, radius_19=r19, guarantee_from=guarantee,
                         samples=len(anchors) * (1 + (samples if margin > 0 else 0)), seed=seed,
                         path_lambda_min=lam_it, path_errors=errs)


# --------------------------------------------------------------------------------------------
# Summary for a built-in model (the command line's `endoik radius`)
# --------------------------------------------------------------------------------------------
RADIUS_MODELS = ("planar-arm", "chained-form")


def radius_report(model: str, *, h: float = 0.1, kappa: float = 0.5, eps: float = 1e-3,
                  eta: float = 1.0, lengths: Sequence[float] = (1.0, 1.0, 1.0),
                  estimate: bool = False, samples: int = 200, seed: int = 0) -> dict[str, Any]:
    """Radii of guaranteed convergence for a built-in model of Section 5, as a dictionary.

    ``model`` is ``"planar-arm"`` (3R, ``lengths``, region ``|s3| >= eps``) or
    ``"chained-form"`` (basis {1, sin t}, T = 2 pi, q0 = 0, region ``l1^2 + l3^2 >= eps^2``,
    ``l2^2 + l4^2 <= eta^2``). Uses the paper's analytic omega and lambda*, metric M = I.
    Keys: ``model``, ``h``, ``kappa``, ``eps``, ``eta`` (chained form), ``omega``,
    ``lambda_star``, ``alpha`` (24), ``beta`` (25), ``radius_19``, ``radius_tight``,
    ``radius_spectral``, ``radius_exact_norms``, ``radius_misprint`` (diagnostic), ``metric``;
    with ``estimate=True`` also ``estimates`` (numeric omega, delta and lambda* over the region
    with ``samples`` samples and ``seed``) and the tight radius from them.
    """
    if model not in RADIUS_MODELS:
        raise ChoiceError("model", model, RADIUS_MODELS)
    h = v.real("h", h, low=0.0, high=2.0, low_open=True, high_open=True)
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    out: dict[str, Any] = {"model": model, "h": h, "kappa": kappa, "eps": eps}
    if model == "planar-arm":
        ls = _lengths(lengths)
        omega = omega_planar_arm(ls)
        lam = lambda_star_planar_arm_3r(eps, ls)
        out["lengths"] = ls.tolist()
    else:
        omega = omega_chained_form()
        lam = lambda_star_chained_form(eps, eta)
        out["eta"] = eta
    out.update({"omega": omega, "lambda_star": lam, "metric": "coefficients (M = I)"})
    try:
        out["alpha"] = alpha(h, kappa, lam)
        out["radius_19"] = radius(h, kappa, omega, lam)
    except InvalidInputError as exc:
        out["alpha"] = None
        out["radius_19"] = None
        out["radius_19_note"] = str(exc)
    out["beta"] = beta(h, kappa, omega)
    out["radius_exact_norms"] = radius_exact_norms(h, kappa, omega, lam)
    out["radius_spectral"] = radius_spectral(h, kappa, omega, lam)
    out["radius_tight"] = radius_tight(h, kappa, omega, lam)
    out["radius_misprint"] = radius_misprint(h, kappa, omega, lam)
    if estimate:
        problem, region = _paper_problem_and_region(model, eps, eta, lengths)
        om = estimate_omega(problem, region, method="curvature", samples=samples, seed=seed)
        dl = estimate_delta(problem, region, samples=samples, seed=seed)
        ls_est = estimate_lambda_star(problem, region, samples=samples, seed=seed)
        out["estimates"] = {"omega_curvature": om.to_dict(), "delta": dl.to_dict(),
                            "lambda_star": ls_est.to_dict()}
        out["radius_tight_estimated"] = radius_tight(h, kappa, om.value, ls_est.value)
    return out


def _paper_problem_and_region(model: str, eps: float, eta: float,
                              lengths: Sequence[float]) -> tuple[Problem, Region]:
    import sympy as sp

    from .basis import Basis
    from .models import chained_form, planar_arm

    if model == "planar-arm":
        return Problem(planar_arm(list(lengths))), planar_arm_region(eps, len(lengths))
    t = sp.Symbol("t")
    basis = Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
    return Problem(chained_form(), basis), chained_form_region(eps, eta)
