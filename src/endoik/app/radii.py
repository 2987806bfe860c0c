"""Radii of convergence of any problem: the sampled constants lambda* and omega over a ball.

The paper's Theorem 4.1 gives the radius (19) from omega (18) and lambda*; for a model other
than the paper's two examples both are sampled over the ball ``||c - c0|| <= ball``
(:mod:`endoik.convergence`), and every radius they give is conditional.
"""

from __future__ import annotations

from typing import Any

__all__ = ["REFINED_UP_TO", "radius_estimates", "radius_problem"]

#: The most coefficients ``s`` for which the best samples are refined by SLSQP (the
#: estimators' defaults). Beyond it the estimates are the sampled extrema alone
#: (``refined`` 0 in the report): each refinement's gradient takes ``s + 1`` evaluations of
#: the constant, and at TIAGo's 40 coefficients the refinements of omega ran for more than
#: ten minutes.
REFINED_UP_TO = 16


def radius_estimates(problem: Any, spec: str, c0: Any, ball: float, *, h: float, kappa: float,
                     samples: int, seed: int) -> dict[str, Any]:
    """Sampled lambda* and omega (curvature) over a ball, and the radii (19) they give (the
    best samples refined, as the estimators do by default, for a problem of at most
    :data:`REFINED_UP_TO` coefficients).

    Parameters
    ----------
    problem : endoik.Problem
        The problem.
    spec : str
        The model spec (written into the report).
    c0 : sequence of float or None
        Centre of the ball [the problem's default start].
    ball : float
        Radius of the ball.
    h, kappa : float
        Step size of (17) and regularisation of (13).
    samples, seed : int
        Samples of the estimates and their seed.

    Returns
    -------
    dict
        The report: the constants (as estimates), ``radius_19`` and ``radius_tight`` (None
        at a singular configuration, with a note) and the condition they hold under.

    Raises
    ------
    endoik.errors.InvalidInputError
        ``h`` outside (0, 2), ``kappa`` or ``ball`` not positive, or a bad ``c0``.
    """
    from endoik import _validate as v
    from endoik import convergence as cv
    from endoik.errors import InvalidInputError

    h = v.real("h", h, low=0.0, high=2.0, low_open=True, high_open=True)
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    ball = v.real("ball", ball, low=0.0, high=v.MAX_MAGNITUDE, low_open=True)
    start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    region = cv.Region.ball(start, ball)
    few: dict[str, int] = {} if problem.s <= REFINED_UP_TO else {"refine": 0}
    om = cv.estimate_omega(problem, region, method="curvature", samples=samples, seed=seed,
                           **few)
    lam = cv.estimate_lambda_star(problem, region, samples=samples, seed=seed, **few)
    out: dict[str, Any] = {"model": spec, "s": problem.s, "r": problem.r, "h": h,
                           "kappa": kappa, "metric": problem.metric, "region": region.description,
                           "omega": om.to_dict(), "lambda_star": lam.to_dict()}
    if lam.value > 0 and om.value > 0:
        try:
            out["radius_19"] = cv.radius(h, kappa, om.value, lam.value)
        except InvalidInputError as exc:
            out["radius_19"] = None
            out["radius_19_note"] = str(exc)
        out["radius_tight"] = cv.radius_tight(h, kappa, om.value, lam.value)
    else:
        out["radius_19"] = out["radius_tight"] = None
        out["radius_note"] = (f"lambda_min(D) reaches {lam.value:.3g} in the ball: a singular "
                              "configuration, so no radius")
    out["condition"] = cv.CONDITION
    return out


def radius_problem(spec: str, build: dict[str, Any], steps: int, metric: str) -> Any:
    """The problem ``endoik radius`` estimates on: the model spec resolved as for ``solve``.

    See :func:`endoik.io.config.build_problem`. ``steps`` and ``metric`` apply to a mobile
    problem only (a stationary arm takes neither).

    Parameters
    ----------
    spec : str
        The model spec.
    build : dict
        ``lengths``, ``params``, ``basis``, ``basis_size`` and ``T`` (None: the default).
    steps : int
        RK4 time steps.
    metric : str
        The inner product of the configurations.

    Returns
    -------
    endoik.Problem
        The problem.
    """
    from endoik.io.config import build_problem

    options = {"model": spec, **build}
    problem = build_problem({k: val for k, val in options.items() if val is not None})
    if problem.n and (steps != problem.steps or metric != problem.metric):
        options |= {"steps": steps, "metric": metric}
        problem = build_problem({k: val for k, val in options.items() if val is not None})
    return problem
