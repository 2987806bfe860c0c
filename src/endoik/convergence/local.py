"""Local constants of Theorem 4.1 along the path one solve actually takes (a posteriori)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik import _validate as v
from endoik.convergence.estimators import (
    ExactJacobian,
    checked_problem,
    curvature_of,
    delta_of,
    inverse_sqrt,
    second_of,
)
from endoik.convergence.radii import radius, radius_tight
from endoik.errors import InvalidInputError
from endoik.problem.problem import Problem

__all__ = ["LocalEstimate", "local_estimate"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class LocalEstimate:
    """Constants and radii over the configurations one solve visits (a ball around its path).

    ``lambda_star`` and ``omega`` are estimates over the union of balls of radius ``margin``
    about the iterates (and the midpoints of the steps); ``radius`` is :func:`radius_tight` with
    them, ``radius_19`` is eq. (19) with them. ``guarantee_from`` is the first iteration N with
    ``||e_N||`` below the tight radius computed from the constants of the path from N on
    (Remark 1: the theorem's conditions need only hold from some N on); None if never. Since
    the constants are those of the path actually taken, the conditions of the radius hold
    there by construction (up to sampling): an explanation after the fact, not a prediction.

    Parameters
    ----------
    target, c0 : ndarray
        The checked target and the start.
    h, kappa, margin : float
        The solve's settings and the balls' radius.
    iterations : int
        Iterations of the path.
    status : str
        How the path ended.
    e0 : float
        ``||e(c0)||``.
    lambda_star, omega, omega_lemma : float
        The estimates over the path (omega by curvature and by Lemma 5.1).
    radius, radius_19 : float
        The tight radius and eq. (19) with them.
    guarantee_from : int or None
        See above.
    samples, seed : int
        Points evaluated, and the seed.
    path_lambda_min, path_errors : ndarray
        ``lambda_min(D)`` and ``||e||`` at each iterate.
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


def local_estimate(problem: Problem, target: ArrayLike, c0: ArrayLike | None = None, *,
                   h: float = 0.1, kappa: float = 0.5, margin: float = 0.05,
                   samples: int = 4, seed: int = 0, tol: float = 1e-6,
                   max_iter: int = 2000) -> LocalEstimate:
    """Local constants and radius for one problem: lambda* and omega over the region the
    iteration (17) actually visits, a ball of radius ``margin`` around each iterate and step
    midpoint (``samples`` random points per ball, plus the points themselves).

    The estimate is a posteriori: it explains the convergence of this path by Theorem 4.1 with
    local constants (the path did stay in the region), it does not predict other paths; for a
    prediction from ``c0`` alone see :func:`~endoik.convergence.certify`.

    Parameters
    ----------
    problem, target, c0
        The problem, the task-space target ``y_d`` (r,) and the start (s,) (default
        :meth:`~endoik.Problem.default_start`).
    h, kappa, tol, max_iter
        Settings of the solve of (17) whose path is examined.
    margin, samples, seed
        Radius of the ball about each iterate and midpoint, random points per ball, and the
        seed of the sampling.

    Returns
    -------
    LocalEstimate
        Sampled estimates (``kind = "estimate"`` in :meth:`LocalEstimate.to_dict`).

    Raises
    ------
    InvalidTypeError
        ``problem`` is not an :class:`~endoik.Problem`.
    """
    from endoik.solver.solver import replay

    problem = checked_problem(problem)
    tgt = problem.target(target)
    start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    h = v.real("h", h, low=0.0, high=2.0, low_open=True, high_open=True)
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    margin = v.real("margin", margin, low=0.0)
    samples = v.integer("samples", samples, low=0)
    path = replay(problem, tgt, start, iterations=max_iter, kappa=kappa, h=h, tol=tol)
    cs, errs = path.c, path.norms
    status = "max_iter" if path.status is None else str(path.status)
    rng = np.random.default_rng(seed)
    mids = 0.5 * (cs[1:] + cs[:-1])
    anchors = np.vstack([cs, mids]) if len(cs) > 1 else cs
    jac = ExactJacobian(problem)
    Mih = None if problem.euclid else inverse_sqrt(problem.M)
    mmin = 1.0 if problem.euclid else float(np.linalg.eigvalsh(problem.M)[0])
    K = len(cs)
    lam_at, om_at, dl_at = _anchor_extremes(problem, jac, Mih, anchors, margin, samples, rng)
    lam_star = float(lam_at.min())
    # refine the direction search at the anchor with the largest (coarse) curvature
    omega = max(float(om_at.max()),
                curvature_of(second_of(jac, anchors[int(np.argmax(om_at))], None), Mih, True))
    omega_lemma = problem.s * float(dl_at.max()) / mmin
    ok = lam_star > 0 and omega > 0
    r_tight = float(radius_tight(h, kappa, omega, lam_star)) if ok else 0.0
    try:
        r19 = float(radius(h, kappa, omega, lam_star)) if ok else 0.0
    except InvalidInputError:
        r19 = 0.0
    lam_it = lam_at[:K]
    guarantee = _guarantee_from(h, kappa, lam_at, om_at, errs)
    return LocalEstimate(target=tgt, c0=start, h=h, kappa=kappa, margin=margin,
                         iterations=K - 1, status=status, e0=float(errs[0]),
                         lambda_star=lam_star, omega=omega, omega_lemma=omega_lemma,
                         radius=r_tight, radius_19=r19, guarantee_from=guarantee,
                         samples=len(anchors) * (1 + (samples if margin > 0 else 0)), seed=seed,
                         path_lambda_min=lam_it, path_errors=errs)


def _anchor_extremes(problem: Problem, jac: ExactJacobian, Mih: Array | None, anchors: Array,
                     margin: float, samples: int, rng: np.random.Generator
                     ) -> tuple[Array, Array, Array]:
    """Per anchor, the extremes over its ball (the anchor and ``samples`` random points within
    ``margin``): the smallest ``lambda_min(D)``, the largest curvature and the largest second
    derivative. Anchor k < K is iterate k, K + k the midpoint of step k."""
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
                H = second_of(jac, x, None)
                om_at[a] = max(om_at[a], curvature_of(H, Mih, False))
                dl_at[a] = max(dl_at[a], delta_of(H))
    return lam_at, om_at, dl_at


def _guarantee_from(h: float, kappa: float, lam_at: Array, om_at: Array, errs: Array
                    ) -> int | None:
    """Remark 1: the first iteration N whose error is below the tight radius of the constants
    of the path's tail from N on (iterates and step midpoints); None if none is."""
    K = len(errs)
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
    for k in range(K):
        if lam_suffix[k] > 0 and om_suffix[k] > 0:
            rk = float(radius_tight(h, kappa, om_suffix[k], lam_suffix[k]))
            if errs[k] < rk:
                return k
    return None
