"""The radii of Section 5 as one table: eq. (19) and the tighter radii, for ``endoik radius``.

:func:`radius_report` gathers the paper's analytic constants (omega, lambda*) and every radius
of :mod:`~endoik.convergence.radii` for one of the paper's two models into a dictionary, with
the condition every radius depends on; the command line prints it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from endoik import _validate as v
from endoik.convergence.estimators import estimate_delta, estimate_lambda_star, estimate_omega
from endoik.convergence.paper import (
    PAPER_MODELS,
    lambda_star_chained_form,
    lambda_star_planar_arm_3r,
    omega_chained_form,
    omega_planar_arm,
    paper_problem,
)
from endoik.convergence.radii import (
    CONDITION,
    alpha,
    beta,
    radius,
    radius_exact_norms,
    radius_misprint,
    radius_spectral,
    radius_tight,
)
from endoik.errors import ChoiceError, InvalidInputError

__all__ = ["radius_report"]


def radius_report(model: str, *, h: float = 0.1, kappa: float = 0.5, eps: float = 1e-3,
                  eta: float = 1.0, lengths: Sequence[float] = (1.0, 1.0, 1.0),
                  estimate: bool = False, samples: int = 200, seed: int = 0) -> dict[str, Any]:
    """Radii of convergence (19) and the tighter ones for a model of Section 5, as a dictionary.

    Every radius is conditional on ``lambda_min(D(c_k)) >= lambda*`` at every iterate (key
    ``condition``). ``model`` is ``"planar-arm"`` (3R, ``lengths``, region ``|s3| >= eps``) or
    ``"chained-form"`` (basis {1, sin t}, T = 2 pi, q0 = 0, region ``l1^2 + l3^2 >= eps^2``,
    ``l2^2 + l4^2 <= eta^2``). Uses the paper's analytic omega and lambda*, metric M = I.
    Keys: ``model``, ``h``, ``kappa``, ``eps``, ``eta`` (chained form), ``omega``,
    ``lambda_star``, ``alpha`` (24), ``beta`` (25), ``radius_19``, ``radius_tight``,
    ``radius_spectral``, ``radius_exact_norms``, ``radius_misprint`` (diagnostic), ``metric``,
    ``condition``; with ``estimate=True`` also ``estimates`` (sampled omega, delta and lambda*
    over the region with ``samples`` samples and ``seed``) and the tight radius from them.

    Parameters
    ----------
    model : {"planar-arm", "chained-form"}
        Which model of Section 5.
    h, kappa : float
        The step of (17) and the SRI inverse's kappa (13).
    eps, eta : float
        The region's bounds (``eta`` for the chained form only).
    lengths : sequence of float
        The arm's link lengths.
    estimate : bool
        Also estimate the constants over the region by sampling.
    samples, seed : int
        The sampling.

    Returns
    -------
    dict
        The keys above.
    """
    if model not in PAPER_MODELS:
        raise ChoiceError("model", model, PAPER_MODELS)
    h = v.real("h", h, low=0.0, high=2.0, low_open=True, high_open=True)
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    out: dict[str, Any] = {"model": model, "h": h, "kappa": kappa, "eps": eps}
    if model == "planar-arm":
        ls = [float(x) for x in v.vector("lengths", lengths)]
        omega = omega_planar_arm(ls)
        lam = lambda_star_planar_arm_3r(eps, ls)
        out["lengths"] = ls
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
        problem, region = paper_problem(model, eps=eps, eta=eta, lengths=lengths)
        om = estimate_omega(problem, region, method="curvature", samples=samples, seed=seed)
        dl = estimate_delta(problem, region, samples=samples, seed=seed)
        ls_est = estimate_lambda_star(problem, region, samples=samples, seed=seed)
        out["estimates"] = {"omega_curvature": om.to_dict(), "delta": dl.to_dict(),
                            "lambda_star": ls_est.to_dict()}
        out["radius_tight_estimated"] = radius_tight(h, kappa, om.value, ls_est.value)
    out["condition"] = CONDITION
    return out
