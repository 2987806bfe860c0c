"""Estimates of the constants of Theorem 4.1 over a region: delta of Lemma 5.1 (27), the
Lipschitz constant omega of (18), and the smallest dexterity eigenvalue lambda* of (9).

Pointwise quantities (:func:`second_derivatives`, :func:`delta_at`, :func:`curvature_at`,
:func:`lambda_min`) are exact up to the differencing of the exact Jacobian. Extrema over a
:class:`~endoik.convergence.Region` sample it with an explicit seed and refine the best samples
with :func:`scipy.optimize.minimize`; the result is an :class:`Estimate`, never a bound: a
sampled maximum is at most the supremum, a sampled minimum at least the infimum.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from endoik import _validate as v
from endoik.convergence.region import Region
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.problem.problem import Problem

__all__ = [
    "Estimate",
    "curvature_at",
    "delta_at",
    "estimate_delta",
    "estimate_lambda_star",
    "estimate_omega",
    "lambda_min",
    "second_derivatives",
]

Array = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# Pointwise quantities: second derivatives, delta (27), curvature, smallest eigenvalue
# --------------------------------------------------------------------------------------------
def checked_problem(problem: Any) -> Problem:
    """``problem`` itself, checked to be a :class:`~endoik.Problem`.

    Parameters
    ----------
    problem : object
        What an estimator was given.

    Returns
    -------
    Problem
        ``problem``.

    Raises
    ------
    InvalidTypeError
        If it is not a Problem.
    """
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    return problem


class ExactJacobian:
    """The exact Jacobian (5) of a problem as a function of ``c`` (NaN where ``c`` is not
    finite), for the inner loops of the estimators.

    Parameters
    ----------
    problem : Problem
        The problem whose compiled engine evaluates J.
    """

    def __init__(self, problem: Problem) -> None:
        self.pr = checked_problem(problem)
        self.engine = problem.engine
        self.nan = np.full((problem.r, problem.s), np.nan)

    def __call__(self, c: Array) -> Array:
        if not np.all(np.isfinite(c)):
            return self.nan.copy()
        return self.engine.forward(np.ascontiguousarray(c, dtype=np.float64), True)[2]


class TaskJacobian(ExactJacobian):
    """The Jacobian ``Ey J`` of the task error (10) toward ``target`` (the raw Jacobian
    without a task): the coordinates in which the iteration, ``D`` and Theorem 4.1 live.

    Parameters
    ----------
    problem : Problem
        The problem.
    target : ndarray
        The flat target of the task error.
    """

    def __init__(self, problem: Problem, target: Array) -> None:
        super().__init__(problem)
        self.target = target
        self.rows = problem.dim
        self.nan = np.full((problem.dim, problem.s), np.nan)

    def __call__(self, c: Array) -> Array:
        if not np.all(np.isfinite(c)):
            return self.nan.copy()
        _ok, y, J = self.engine.forward(np.ascontiguousarray(c, dtype=np.float64), True)
        if self.pr.task is None:
            return J
        _e, Ey = self.pr.task.error_and_jacobian(y, self.target)
        return Ey @ J


def second_of(jac: ExactJacobian, c: Array, step: float | None) -> Array:
    """Second derivatives of K at ``c`` by central differences of ``jac``, symmetrised (see
    :func:`second_derivatives`, which checks its arguments).

    Parameters
    ----------
    jac : ExactJacobian
        The Jacobian as a function of ``c`` (raw or of the task error).
    c : ndarray
        The configuration (s,).
    step : float or None
        The difference step; None for ``1e-4 max(1, |c_j|)``.

    Returns
    -------
    ndarray
        ``H`` (rows, s, s).
    """
    s = c.size
    r = getattr(jac, "rows", jac.pr.r)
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

    Parameters
    ----------
    problem : Problem
        The problem.
    c : array_like
        The configuration (s,).
    step : float, optional
        The difference step (default relative to ``c``).

    Returns
    -------
    ndarray
        ``H`` (r, s, s).
    """
    cc = checked_problem(problem).config(c)
    if step is not None:
        step = v.real("step", step, low=0.0, low_open=True)
    return second_of(ExactJacobian(problem), cc, step)


def delta_of(H: Array) -> float:
    """The bound delta (27) of second derivatives ``H``: the largest ``||H[:, i, j]||``.

    Parameters
    ----------
    H : ndarray
        Second derivatives (r, s, s).

    Returns
    -------
    float
        delta.
    """
    return float(np.sqrt((H**2).sum(axis=0)).max())


def inverse_sqrt(M: Array) -> Array:
    """``M^(-1/2)`` of a symmetric positive definite metric, by its eigenvectors.

    Parameters
    ----------
    M : ndarray
        The metric (s, s).

    Returns
    -------
    ndarray
        ``M^(-1/2)`` (s, s).
    """
    w, V = np.linalg.eigh(M)
    return (V / np.sqrt(w)) @ V.T


def _directions(r: int) -> Array:
    """A fixed set of unit vectors of R^r (one of each pair +-w): quasi-uniform for r = 2 and
    3; for more, the axes and 4 r seeded random directions, the starts of :func:`_climbed`."""
    if r == 2:
        a = np.linspace(0.0, math.pi, 181)[:-1]
        return np.stack([np.cos(a), np.sin(a)], axis=1)
    if r == 3:
        k = np.arange(800) + 0.5
        z = k / 800.0
        phi = math.pi * (1 + 5**0.5) * k
        rr = np.sqrt(1 - z**2)
        return np.stack([rr * np.cos(phi), rr * np.sin(phi), z], axis=1)
    W = np.random.default_rng(12345).normal(size=(4 * r, r))  # starts of _climbed
    return np.vstack([np.eye(r), W / np.linalg.norm(W, axis=1, keepdims=True)])


def curvature_of(H: Array, Mih: Array | None, fine: bool = True) -> float:
    """``max ||H[v, v]||`` over ``||v||_M = 1`` = ``max_{|w|=1} rho(sum_k w_k H_k)``.

    For up to three rows the maximum over ``w`` is taken on a fixed set of directions, then
    (``fine``) refined by Nelder-Mead from the best one. For more rows (a pose task's twelve)
    a fixed set of directions cannot cover the sphere at a cost a sampled estimate can pay
    (it took 0.3-0.5 s at TIAGo's twelve rows and 40 coefficients), so the best few of a
    small fixed set are climbed by alternating maximisation instead (:func:`_climbed`), which
    raises the value at every step and ends at a stationary point: a local maximum.

    Parameters
    ----------
    H : ndarray
        Second derivatives (r, s, s).
    Mih : ndarray or None
        ``M^(-1/2)`` of the metric, or None for the Euclidean one.
    fine : bool
        Refine the best direction (Nelder-Mead; for more than three rows, climb from more
        starts).

    Returns
    -------
    float
        The curvature: a value the maximum attains at some ``w``, so never above it.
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
    if r > 3:
        starts = np.argsort(vals)[::-1][: 8 if fine else 3]
        return max(best, *(_climbed(H, W[i]) for i in starts))
    if not fine:
        return best

    def rho(w: Array) -> float:
        w = w / np.linalg.norm(w)
        return float(np.abs(np.linalg.eigvalsh(np.tensordot(w, H, axes=1))).max())

    res = minimize(lambda w: -rho(w), W[int(np.argmax(vals))], method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 600})
    return max(best, -float(res.fun))


def _climbed(H: Array, w: Array, iterations: int = 100) -> float:
    """``max |w' H[v, v]|`` climbed from the unit ``w`` by alternating maximisation: ``v`` the
    unit eigenvector of ``sum_k w_k H_k`` of the largest ``|eigenvalue|`` (the best ``v`` for
    this ``w``: the value ``rho``), then ``w = H[v, v] / ||H[v, v]||`` (the best ``w`` for this
    ``v``: the value ``||H[v, v]||``, which the next ``rho`` is at least). The values rise at
    every step; the climb ends when they stop rising."""
    best = 0.0
    for _ in range(iterations):
        ev, V = np.linalg.eigh(np.tensordot(w, H, axes=1))
        i = int(np.argmax(np.abs(ev)))
        q = np.einsum("i,kij,j->k", V[:, i], H, V[:, i])
        nq = float(np.linalg.norm(q))
        value = max(float(abs(ev[i])), nq)
        if nq == 0.0 or value <= best * (1.0 + 1e-14):
            return max(best, value)
        best, w = value, q / nq
    return best


def delta_at(problem: Problem, c: ArrayLike) -> float:
    """``max_{i,j} ||d J_i(c) / d c_j||`` at one configuration, the quantity bounded in eq. (27).

    Parameters
    ----------
    problem : Problem
        The problem.
    c : array_like
        The configuration (s,).

    Returns
    -------
    float
        The largest norm of a second derivative.
    """
    return delta_of(second_derivatives(problem, c))


def curvature_at(problem: Problem, c: ArrayLike) -> float:
    """``max ||d^2 K(c)[v, v]||`` over ``||v||_M = 1``: a Lipschitz constant (18) at ``c``.

    Never larger than ``s * delta_at(c) / lambda_min(M)`` (Lemma 5.1), often much smaller.

    Parameters
    ----------
    problem : Problem
        The problem.
    c : array_like
        The configuration (s,).

    Returns
    -------
    float
        The curvature of ``K`` at ``c``.
    """
    H = second_derivatives(problem, c)
    return curvature_of(H, None if problem.euclid else inverse_sqrt(problem.M), True)


def lambda_min(problem: Problem, c: ArrayLike) -> float:
    """Smallest eigenvalue of the dexterity matrix ``D(c) = J M^-1 J'``, eq. (9) (with the L2
    metric, the dexterity restricted to the span of the basis).

    Parameters
    ----------
    problem : Problem
        The problem.
    c : array_like
        The configuration (s,).

    Returns
    -------
    float
        ``lambda_min(D(c))``.
    """
    return float(np.linalg.eigvalsh(checked_problem(problem).dexterity(c))[0])


# --------------------------------------------------------------------------------------------
# Estimators over a region
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Estimate:
    """A sampled-and-refined extremum of a quantity over a region; an *estimate*, not a bound.

    A sampled maximum is at most the true supremum (a sampled minimum at least the true
    infimum). ``argument`` is where the extremum was found.

    Parameters
    ----------
    quantity : str
        What was estimated (``"omega"``, ``"delta"``, ``"lambda_star"``).
    value : float
        The extremum found.
    argument : ndarray
        Where it was found.
    region : str
        The region's description.
    samples, refined : int
        Points sampled, and how many of the best were refined.
    seed : int
        The sampling's seed.
    sense : {"maximum", "minimum"}
        Which extremum.
    extra : dict
        Other details (the method).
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


def _check_region(problem: Any, region: Any) -> Problem:
    problem = checked_problem(problem)
    if not isinstance(region, Region):
        raise InvalidTypeError("region", region, "an endoik.convergence.Region")
    if region.dim != problem.s:
        raise InvalidInputError("region", region.description,
                                f"a region in R^{problem.s} (the problem's s)")
    return problem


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


def extremum(f: Callable[[Array], float], region: Region, *, maximise: bool, samples: int,
              refine: int, seed: int, quantity: str, transform: Callable[[float], float]
              | None = None, passes: int = 3) -> Estimate:
    """Seeded sampling, then local refinement of the best ``refine`` samples: up to ``passes``
    SLSQP runs within the region, each restarted from the last feasible improvement.

    Parameters
    ----------
    f : callable
        The quantity at a configuration.
    region : Region
        Where to look.
    maximise : bool
        Look for the largest value (else the smallest).
    samples, refine, seed : int
        Random samples, how many of the best are refined, and the generator's seed.
    quantity : str
        The quantity's name, as the estimate reports it.
    transform : callable, optional
        Applied to each value before comparing (for example ``abs``).
    passes : int
        SLSQP runs per refined sample.

    Returns
    -------
    Estimate
        The sampled extremum, its location and how it was found.
    """
    samples = v.integer("samples", samples, low=1, high=v.MAX_SAMPLES)
    refine = v.integer("refine", refine, low=0, high=v.MAX_SAMPLES)
    seed = v.integer("seed", seed, low=0, high=2**63 - 1)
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
    """Estimate delta of Lemma 5.1, eq. (27): ``max ||d J_i / d c_j||`` over ``region``.

    Parameters
    ----------
    problem : Problem
        The problem.
    region : Region
        Where to look.
    samples, refine, seed : int
        Points sampled, the best refined, and the seed.

    Returns
    -------
    Estimate
        The sampled maximum.
    """
    problem = _check_region(problem, region)
    jac = ExactJacobian(problem)
    with np.errstate(all="ignore"):
        return extremum(lambda c: delta_of(second_of(jac, c, None)), region, maximise=True,
                         samples=samples, refine=refine, seed=seed, quantity="delta")


def estimate_omega(problem: Problem, region: Region, *, method: str = "lemma",
                   samples: int = 200, refine: int = 4, seed: int = 0) -> Estimate:
    """Estimate the Lipschitz constant omega of (18) over ``region``.

    ``method="lemma"``: Lemma 5.1, ``omega = s delta / lambda_min(M)`` (``s delta`` for M = I).
    ``method="curvature"``: ``max ||d^2 K(c)[v, v]||`` over ``||v||_M = 1`` and ``c`` in the
    region, a valid omega for (18) when the region is convex (docs/convergence.md); never larger
    than the lemma's value.

    Parameters
    ----------
    problem : Problem
        The problem.
    region : Region
        Where to look.
    method : {"lemma", "curvature"}
        How omega is bounded.
    samples, refine, seed : int
        Points sampled, the best refined, and the seed.

    Returns
    -------
    Estimate
        The sampled maximum.
    """
    problem = _check_region(problem, region)
    methods = ("lemma", "curvature")
    if method not in methods:
        raise ChoiceError("method", method, methods)
    if method == "lemma":
        est = estimate_delta(problem, region, samples=samples, refine=refine, seed=seed)
        mmin = 1.0 if problem.euclid else float(np.linalg.eigvalsh(problem.M)[0])
        return Estimate("omega", problem.s * est.value / mmin, est.argument, est.region,
                        est.samples, est.refined, seed, "maximum",
                        {"method": "lemma 5.1", "delta": est.value, "s": problem.s})
    jac = ExactJacobian(problem)
    Mih = None if problem.euclid else inverse_sqrt(problem.M)
    with np.errstate(all="ignore"):
        est = extremum(lambda c: curvature_of(second_of(jac, c, None), Mih, False), region,
                        maximise=True, samples=samples, refine=refine, seed=seed,
                        quantity="omega")
        value = curvature_of(second_of(jac, est.argument, None), Mih, True)
    return Estimate("omega", value, est.argument, est.region, est.samples, est.refined,
                    seed, "maximum", {"method": "curvature"})


def estimate_lambda_star(problem: Problem, region: Region, *, samples: int = 400,
                         refine: int = 12, seed: int = 0) -> Estimate:
    """Estimate the true minimum over ``region`` of the smallest dexterity eigenvalue (9).

    The minimisation runs on ``log lambda_min`` (the values span many decades near
    singularities). A sampled minimum is at least the true infimum, so a valid lower bound such
    as the paper's must never exceed it.

    Parameters
    ----------
    problem : Problem
        The problem.
    region : Region
        Where to look.
    samples, refine, seed : int
        Points sampled, the best refined, and the seed.

    Returns
    -------
    Estimate
        The sampled minimum.
    """
    problem = _check_region(problem, region)
    jac = ExactJacobian(problem)
    Minv = problem.Minv

    def lam(c: Array) -> float:
        J = jac(c)
        D = J @ Minv @ J.T
        return float(np.linalg.eigvalsh(0.5 * (D + D.T))[0])

    def log_pos(val: float) -> float:
        return math.log(val) if val > 0 else -1e3 + val

    with np.errstate(all="ignore"):
        return extremum(lam, region, maximise=False, samples=samples, refine=refine, seed=seed,
                         quantity="lambda_star", transform=log_pos)


