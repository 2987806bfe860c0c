"""Whether Theorem 4.1's conditions hold where the iteration (17) can go from one start.

The radii of :mod:`endoik.convergence.radii` assume ``lambda_min(D(c_k)) >= lambda*`` at every
iterate and the Lipschitz condition (18) along every step. :func:`certify` estimates both
constants over a ball about ``c0`` and checks that the iteration cannot leave that ball:

* each step of (17) is ``||dc||_M <= h ||J^SRI|| ||e|| <= h sqrt(phi_max) ||e||``, with
  ``phi_max = max mu/(kappa + mu)^2 <= 1/(4 kappa)`` over the eigenvalues (Lemma 2 of
  docs/convergence.md), so ``h/(2 sqrt(kappa)) ||e||`` at most;
* inside the radius, ``||e_k|| <= q^k ||e0||`` with the contraction factor ``q`` of
  :func:`~endoik.convergence.contraction`, so the whole path stays within
  ``reach = h sqrt(phi_max) ||e0|| / (1 - q)`` of ``c0``.

Starting from the ball of one step, the ball is enlarged to the reach of its own constants
until the two agree (``reach <= ball``) or the reach runs away. Everything is in the task's
coordinates: ``e`` is the task error (10) and ``D = J_e M^-1 J_e'`` with ``J_e = Ey J`` (for a
pose task, not the raw outputs, whose ``D`` has the rotation matrix's redundant directions).

The constants are *sampled* estimates (seeded): a sampled minimum of ``lambda_min`` can lie
above the true minimum. The verdict says which: ``"holds"`` only where the sampled constants
are backed by a bound, ``"likely"`` where the conditions hold with the sampled estimates only,
``"not shown"`` otherwise. The bound: where the second derivatives of ``K`` are the same at the
centre and at the sampled extremes (``K`` quadratic or affine, as the chained form is),
``omega`` is exact, ``||J(c) - J(c0)|| <= omega ||c - c0||_M`` (the norm of a symmetric
bilinear map is that of its quadratic form), and by Weyl's inequality
``lambda_min(D(c)) >= lambda_min(D(c0)) - 2 ||J0|| omega b - omega^2 b^2`` on the ball of radius
``b``: the conditions checked with that lower bound hold for every point of the ball.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, TypedDict, Unpack

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik import _validate as v
from endoik.convergence.estimators import (
    Estimate,
    TaskJacobian,
    checked_problem,
    curvature_of,
    extremum,
    inverse_sqrt,
    second_of,
)
from endoik.convergence.radii import CONDITION, contraction, radius, radius_tight
from endoik.convergence.region import Region
from endoik.errors import InvalidInputError
from endoik.problem.problem import Problem
from endoik.solver.strategies import SRI, FixedStep, resolve

__all__ = ["Certificate", "certify"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Certificate:
    """The outcome of :func:`certify`: the theorem's conditions checked on a ball about ``c0``.

    ``ball`` is the radius (in the metric's norm ``||.||_M``) of the last ball examined,
    ``lambda_star`` and ``omega`` the sampled estimates over it (:class:`Estimate`), ``radius``
    the tight radius with them (0 when ``lambda_star <= 0``), ``contraction`` the factor ``q``
    (1 when none is implied), ``reach`` the bound on how far the iterates can get from ``c0``.
    ``verdict`` is ``"holds"`` when ``lambda_star > 0``, ``e0 < radius`` and ``reach <= ball``
    hold with constants backed by a bound (see the module's text), ``"likely"`` when they hold
    with the sampled estimates only (``samples`` points), ``"not shown"`` otherwise; ``holds``
    is ``verdict == "holds"``. ``conditions`` gives each of the three, ``reason`` says in words
    what decided. ``rounds`` records every ball tried.

    Parameters
    ----------
    target, c0 : ndarray
        The checked target and the start.
    h, kappa : float
        The fixed step (17) and the SRI inverse's kappa (13).
    e0 : float
        ``||e(c0)||``.
    ball, reach : float
        The radius of the last ball examined, and the bound on the iterates' distance from c0.
    lambda_star, omega : Estimate or None
        The sampled constants over that ball.
    radius : float
        The tight radius with them.
    radius_19 : float or None
        Eq. (19) with them.
    contraction : float
        The factor ``q``.
    holds : bool
        ``verdict == "holds"``.
    conditions : dict
        Each condition and whether it holds.
    reason : str
        What decided, in words.
    samples, seed : int
        The sampling.
    rounds : list of dict
        Every ball tried.
    verdict : {"holds", "likely", "not shown"}
        The outcome.
    """

    target: Array
    c0: Array
    h: float
    kappa: float
    e0: float
    ball: float
    reach: float
    lambda_star: Estimate | None
    omega: Estimate | None
    radius: float
    radius_19: float | None
    contraction: float
    holds: bool
    conditions: dict[str, bool]
    reason: str
    samples: int
    seed: int
    rounds: list[dict[str, float]] = field(default_factory=list, repr=False)
    verdict: str = "not shown"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dictionary; ``kind`` says the constants are sampled estimates."""
        return {"target": self.target.tolist(), "c0": self.c0.tolist(), "h": self.h,
                "kappa": self.kappa, "e0": self.e0, "ball": self.ball, "reach": self.reach,
                "lambda_star": None if self.lambda_star is None else self.lambda_star.to_dict(),
                "omega": None if self.omega is None else self.omega.to_dict(),
                "radius": self.radius, "radius_19": self.radius_19,
                "contraction": self.contraction, "holds": self.holds,
                "verdict": self.verdict,
                "conditions": dict(self.conditions), "reason": self.reason,
                "samples": self.samples, "seed": self.seed, "rounds": list(self.rounds),
                "kind": "estimate", "condition": CONDITION}

    def __str__(self) -> str:
        verdict = {"holds": "hold", "likely": "likely hold"}.get(self.verdict,
                                                                 "are not shown to hold")
        lines = [f"Theorem 4.1's conditions {verdict} on the ball ||c - c0||_M <= "
                 f"{self.ball:.4g} (sampled estimates, seed {self.seed}): {self.reason}"]
        lam = "-" if self.lambda_star is None else f"{self.lambda_star.value:.4g}"
        om = "-" if self.omega is None else f"{self.omega.value:.4g}"
        lines.append(f"  ||e0|| = {self.e0:.4g}, lambda* ~ {lam}, omega ~ {om}, tight radius "
                     f"{self.radius:.4g}, contraction {self.contraction:.6g}, reach "
                     f"{self.reach:.4g}")
        return "\n".join(lines)


def _phi_max(kappa: float, lam: float) -> float:
    """``max mu/(kappa + mu)^2`` over ``mu >= lam``: ``1/(4 kappa)`` unless ``lam > kappa``."""
    return lam / (kappa + lam) ** 2 if lam > kappa else 1.0 / (4.0 * kappa)


def _ball_constants(problem: Problem, c0: Array, ball: float, *, samples: int, refine: int,
                    seed: int, target: Array) -> tuple[Estimate, Estimate, bool, float]:
    """Sampled min of ``lambda_min(D)`` and max of the curvature of ``K`` over the ball
    ``||c - c0||_M <= ball`` (sampled in coordinates ``w = M^(1/2) (c - c0)``), the centre
    included, in the task's coordinates; whether the second derivatives are the same at the
    centre and the extremes (K quadratic there), and the bound on ``lambda_min(D)`` over the
    ball that the curvature then gives (see the module's text)."""
    jac = TaskJacobian(problem, target)
    Mih = None if problem.euclid else inverse_sqrt(problem.M)

    def at(w: Array) -> Array:
        return c0 + (w if Mih is None else Mih @ w)

    def lam(w: Array) -> float:
        J = jac(at(w))
        D = J @ problem.Minv @ J.T
        return float(np.linalg.eigvalsh(0.5 * (D + D.T))[0])

    def log_pos(val: float) -> float:
        return math.log(val) if val > 0 else -1e3 + val

    def curv(w: Array) -> float:
        return curvature_of(second_of(jac, at(w), None), Mih, False)

    region = Region.ball(np.zeros(problem.s), ball,
                         f"||c - c0||_M <= {ball:.4g} about c0 = [{_fmt(c0)}]")
    zero = np.zeros(problem.s)
    with np.errstate(all="ignore"):
        le = extremum(lam, region, maximise=False, samples=samples, refine=refine, seed=seed,
                       quantity="lambda_star", transform=log_pos)
        if lam(zero) < le.value:
            le = Estimate("lambda_star", lam(zero), zero, le.region, le.samples, le.refined,
                          seed, "minimum")
        # the curvature varies slowly: refining its best sample is enough
        oe = extremum(curv, region, maximise=True, samples=samples, refine=min(refine, 1),
                       seed=seed, quantity="omega")
        arg = oe.argument if curv(oe.argument) >= curv(zero) else zero
        value = curvature_of(second_of(jac, at(arg), None), Mih, True)
    lam_e = Estimate("lambda_star", le.value, at(le.argument), le.region, le.samples,
                     le.refined, seed, "minimum", {"method": "sampled lambda_min(D)"})
    om_e = Estimate("omega", max(value, oe.value), at(arg), oe.region, oe.samples, oe.refined,
                    seed, "maximum", {"method": "curvature"})
    with np.errstate(all="ignore"):
        H0 = second_of(jac, c0, None)
        scale = max(float(np.max(np.abs(H0), initial=0.0)), 1e-300)
        same = all(np.allclose(second_of(jac, at(w), None), H0, rtol=1e-6, atol=1e-9 * scale)
                   for w in (le.argument, arg))
        J0 = jac(c0)
        Jt = J0 if Mih is None else J0 @ Mih
        D0 = Jt @ Jt.T
        nJ = float(np.linalg.norm(Jt, 2)) if Jt.size else 0.0
        lam0 = float(np.linalg.eigvalsh(0.5 * (D0 + D0.T))[0]) if D0.size else 0.0
    om = om_e.value
    bound = lam0 - 2.0 * nJ * om * ball - om * om * ball * ball
    return lam_e, om_e, bool(same and np.all(np.isfinite(H0))), bound


def _fmt(x: Array) -> str:
    return ", ".join(f"{val:.4g}" for val in x)


class SamplingOptions(TypedDict, total=False):
    """The sampling settings of :func:`certify` (see its Parameters).

    Parameters
    ----------
    samples, refine, seed, rounds, growth, max_ball
        As for :func:`certify`.
    """

    samples: int
    refine: int
    seed: int
    rounds: int
    growth: float
    max_ball: float | None


@dataclass(frozen=True)
class _Sampling:
    """The sampling settings of :func:`certify` with their defaults."""

    samples: int = 100
    refine: int = 2
    seed: int = 0
    rounds: int = 8
    growth: float = 1.25
    max_ball: float | None = None


_SAMPLING = frozenset(f.name for f in fields(_Sampling))


@dataclass(frozen=True)
class _Run:
    """What one certification holds fixed: the problem, target, start, the pair (13), (17)
    and the sampling."""

    problem: Problem
    target: Array
    start: Array
    h: float
    kappa: float
    e0: float
    samples: int
    refine: int
    seed: int


def certify(problem: Problem, target: ArrayLike, c0: ArrayLike | None = None, *,
            inverse: SRI | None = None, step: FixedStep | None = None,
            kappa: float | None = None, h: float | None = None,
            **sampling: Unpack[SamplingOptions]) -> Certificate:
    """Check Theorem 4.1's conditions on the ball about ``c0`` that iteration (17) can reach.

    Estimates ``lambda*`` (the minimum of ``lambda_min(D)``, eq. (9)) and ``omega`` (the
    curvature of ``K``, a constant of (18)) over ``||c - c0||_M <= ball`` by seeded sampling
    (``samples`` points, the best ``refine`` refined), starting with the ball one step can
    reach, ``h/(2 sqrt(kappa)) ||e0||``. With those constants it computes the tight radius, the
    contraction factor ``q`` and the reach ``h sqrt(phi_max) ||e0|| / (1 - q)``; when the reach
    exceeds the ball, the ball becomes ``growth`` times the reach (at most ``max_ball``,
    default 1000 times the first ball), for at most ``rounds`` rounds.

    Parameters
    ----------
    problem, target, c0
        The problem, its task-space target ``y_d`` (r,) and the start (s,) (default
        :meth:`~endoik.Problem.default_start`).
    inverse, step, kappa, h
        The SRI inverse (13) and the fixed step of (17), as for :func:`endoik.solve`:
        ``kappa=0.5, h=0.1`` (the defaults) is ``SRI(0.5), FixedStep(0.1)``. Theorem 4.1 is
        about this pair only, with ``0 < h < 2``.
    **sampling
        ``samples`` (default 100) and ``refine`` (2), the sampled points and how many of the
        best are refined; ``seed`` (0); ``rounds`` (8), ``growth`` (1.25) and ``max_ball``
        (None), the enlargement of the ball.

    Returns
    -------
    Certificate
        ``holds`` says whether the conditions hold with the sampled estimates; the estimates
        are labelled as such (``kind = "estimate"`` in :meth:`Certificate.to_dict`).

    Raises
    ------
    InvalidTypeError
        ``problem`` is not an :class:`~endoik.Problem`.
    InvalidInputError
        A setting is out of range, or ``target``/``c0`` has the wrong length.
    """
    for key in sampling:
        if key not in _SAMPLING:
            raise TypeError(f"certify() got an unexpected keyword argument {key!r}")
    opts = _Sampling(**sampling)
    problem = checked_problem(problem)
    tgt = problem.target(target)
    start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    # the theorem is about the paper's fixed step: h = 0.1 unless a step is given
    inv, rule = resolve(inverse, step, kappa=kappa,
                        h=0.1 if h is None and step is None else h)
    if not isinstance(inv, SRI):
        raise InvalidInputError("inverse", inverse, "endoik.SRI(kappa): Theorem 4.1 is about "
                                "the singularity-robust inverse")
    if not isinstance(rule, FixedStep):
        raise InvalidInputError("step", step, "endoik.FixedStep(h): Theorem 4.1 is about the "
                                "fixed step of (17)")
    h = v.real("h", rule.h, low=0.0, high=2.0, low_open=True, high_open=True)
    samples = v.integer("samples", opts.samples, low=1)
    refine = v.integer("refine", opts.refine, low=0)
    rounds = v.integer("rounds", opts.rounds, low=1)
    growth = v.real("growth", opts.growth, low=1.0, low_open=True)
    e0 = float(np.linalg.norm(problem.task_error(problem.kinematics(start), tgt)))
    run = _Run(problem, tgt, start, h, float(inv.kappa), e0, samples, refine, opts.seed)
    if not math.isfinite(e0):
        return _certificate(run, 0.0, math.inf, None, None, False, {},
                            "the kinematics at c0 is not finite", [])
    first = h / (2.0 * math.sqrt(run.kappa)) * e0
    if e0 == 0.0:
        return _certificate(run, 0.0, 0.0, None, None, True,
                            {"e0 is zero": True}, "c0 already reaches the target", [])
    cap = 1e3 * first if opts.max_ball is None else v.real("max_ball", opts.max_ball, low=0.0,
                                                           low_open=True)
    return _enlarge(run, first, cap, rounds, growth)


def _enlarge(run: _Run, ball: float, cap: float, rounds: int, growth: float) -> Certificate:
    """The rounds of :func:`certify`: the ball enlarged to ``growth`` times the reach of its own
    constants until a round decides, the ball reaches ``cap`` or the rounds run out."""
    history: list[dict[str, float]] = []
    lam_e = om_e = None
    reach = math.inf
    for _ in range(rounds):
        decided, reach, lam_e, om_e = _round(run, ball, history)
        if decided is not None:
            return decided
        if ball >= cap:
            break
        ball = min(growth * reach, cap)
    conds = {"lambda_min(D) >= lambda* > 0 on the ball (sampled)": bool(lam_e and
                                                                         lam_e.value > 0),
             "||e0|| < tight radius with the ball's constants": True,
             "the iterates stay in the ball (reach <= ball)": False}
    last = history[-1]
    why = (f"the iterates may leave every ball tried: on the ball of radius {ball:.4g}, "
           f"lambda* ~ {last['lambda_star']:.4g} gives the contraction "
           f"{last['contraction']:.6g}, which lets them go {reach:.4g} from c0")
    return _certificate(run, ball, reach, lam_e, om_e, False, conds, why, history)


def _round(run: _Run, ball: float, history: list[dict[str, float]]
           ) -> tuple[Certificate | None, float, Estimate, Estimate]:
    """One round on the ball of radius ``ball``: its sampled constants (appended to
    ``history``), the reach they imply and the certificate when they decide (None when the
    iterates may leave the ball)."""
    h, kappa, e0 = run.h, run.kappa, run.e0
    lam_e, om_e, exact, bound = _ball_constants(run.problem, run.start, ball,
                                                samples=run.samples, refine=run.refine,
                                                seed=run.seed, target=run.target)
    lam, om = lam_e.value, max(om_e.value, 1e-300)
    r = _radius(h, kappa, om, lam)
    q = contraction(h, kappa, om, lam, e0) if lam > 0 else 1.0
    reach = (h * math.sqrt(_phi_max(kappa, lam)) * e0 / (1.0 - q)) if q < 1.0 else math.inf
    history.append({"ball": ball, "lambda_star": lam, "omega": om, "radius": r,
                    "contraction": q, "reach": reach})
    conds = {"lambda_min(D) >= lambda* > 0 on the ball (sampled)": lam > 0,
             "||e0|| < tight radius with the ball's constants": e0 < r,
             "the iterates stay in the ball (reach <= ball)": reach <= ball}
    verdict: str | bool = False
    if lam <= 0:
        why = (f"lambda_min(D) reaches {lam:.3g} within the ball: a singular configuration "
               "is within reach, so no lambda* > 0 holds there")
    elif e0 >= r:
        why = (f"||e0|| = {e0:.4g} is not below the tight radius {r:.4g} of the constants "
               f"lambda* ~ {lam:.4g}, omega ~ {om:.4g} estimated on the ball")
    elif reach <= ball:
        verdict, why = _stays(run, ball, lam, om, reach, r, bound if exact else 0.0)
    else:
        return None, reach, lam_e, om_e
    return (_certificate(run, ball, reach, lam_e, om_e, verdict, conds, why, history),
            reach, lam_e, om_e)


def _stays(run: _Run, ball: float, lam: float, om: float, reach: float, r: float,
           bound: float) -> tuple[str, str]:
    """The verdict and reason where the iterates stay in the ball: ``"holds"`` when the lower
    bound ``bound`` on ``lambda_min(D)`` (0 where K is not quadratic there) also meets the
    conditions, ``"likely"`` otherwise."""
    h, kappa, e0 = run.h, run.kappa, run.e0
    why = (f"with lambda* ~ {lam:.4g} and omega ~ {om:.4g} on the ball, ||e0|| = "
           f"{e0:.4g} < {r:.4g} and the iterates cannot get farther than {reach:.4g} "
           "from c0")
    verdict = "likely"
    if bound > 0:
        rb = _radius(h, kappa, om, bound)
        qb = contraction(h, kappa, om, bound, e0)
        reach_b = (h * math.sqrt(_phi_max(kappa, bound)) * e0 / (1.0 - qb)) \
            if qb < 1.0 else math.inf
        if e0 < rb and reach_b <= ball:
            verdict = "holds"
            why += (f"; backed by a bound: K's second derivatives are the same at "
                    f"the centre and the sampled extremes (omega exact), so "
                    f"lambda_min(D) >= {bound:.4g} on the whole ball, with which "
                    f"||e0|| < {rb:.4g} and the reach is {reach_b:.4g}")
    if verdict == "likely":
        why = (f"likely, from {run.samples} sampled points (seed {run.seed}), not a bound: "
               + why)
    return verdict, why


def _radius(h: float, kappa: float, omega: float, lam: float) -> float:
    """The tight radius; infinite for an affine K (omega = 0), 0 without ``lambda* > 0``."""
    if not lam > 0:
        return 0.0
    if omega <= 1e-300:
        return math.inf
    with np.errstate(all="ignore"):
        r = float(radius_tight(h, kappa, omega, lam))
    return r if not math.isnan(r) else 0.0


def _certificate(run: _Run, ball: float, reach: float, lam_e: Estimate | None,
                 om_e: Estimate | None, verdict: str | bool, conds: dict[str, bool], why: str,
                 history: list[dict[str, float]]) -> Certificate:
    """The certificate of ``run`` on the last ball, with the radii of its constants."""
    h, kappa, e0 = run.h, run.kappa, run.e0
    if isinstance(verdict, bool):
        verdict = "holds" if verdict else "not shown"
    r = r19 = None
    q = 1.0
    if lam_e is not None and om_e is not None and lam_e.value > 0:
        om = max(om_e.value, 1e-300)  # 0 for an affine K: the linear rate, an infinite radius
        r = _radius(h, kappa, om, lam_e.value)
        q = contraction(h, kappa, om, lam_e.value, e0) if math.isfinite(e0) else 1.0
        try:
            r19 = float(radius(h, kappa, om, lam_e.value)) if om > 1e-300 else math.inf
        except (ValueError, OverflowError, ZeroDivisionError):
            r19 = None
    return Certificate(target=run.target, c0=run.start, h=h, kappa=kappa, e0=e0, ball=ball,
                       reach=reach,
                       lambda_star=lam_e, omega=om_e, radius=0.0 if r is None else r,
                       radius_19=r19, contraction=q, holds=verdict == "holds",
                       conditions=conds, reason=why, samples=run.samples, seed=run.seed,
                       rounds=history, verdict=verdict)
