"""Convergence assessment, Section 4 and eqs. (18)-(27): radius, Lipschitz constant, lambda*.

* :mod:`~endoik.convergence.radii`: eq. (19) as printed with (24) and (25), the tighter radii
  of ``docs/convergence.md`` and the contraction factor. Every radius is conditional on
  ``lambda_min(D(c_k)) >= lambda*`` at every iterate (and on (18) along every step):
  :data:`CONDITION`.
* :mod:`~endoik.convergence.paper`: Section 5's settings (:data:`PAPER`), analytic constants,
  regions and problems.
* :mod:`~endoik.convergence.region`: :class:`Region`, the sets of configurations estimates run
  over.
* :mod:`~endoik.convergence.estimators`: Lemma 5.1 and the seeded estimators of delta, omega
  and lambda* (:class:`Estimate`).
* :mod:`~endoik.convergence.local`: :func:`local_estimate`, the constants along one solve's
  path.
* :mod:`~endoik.convergence.certify`: :func:`certify`, the theorem's conditions checked on the
  ball about ``c0`` that the iteration can reach.
* :mod:`~endoik.convergence.figures`: radius surfaces and convergence maps (Matplotlib, no
  backend selected).

* :mod:`~endoik.convergence.report`: :func:`radius_report`, the table ``endoik radius``
  prints.
"""

from __future__ import annotations

from endoik.convergence.certify import Certificate, certify
from endoik.convergence.estimators import (
    Estimate,
    curvature_at,
    delta_at,
    estimate_delta,
    estimate_lambda_star,
    estimate_omega,
    lambda_min,
    second_derivatives,
)
from endoik.convergence.local import LocalEstimate, local_estimate
from endoik.convergence.paper import (
    PAPER,
    PAPER_MODELS,
    chained_form_region,
    lambda_min_chained_form,
    lambda_star_chained_form,
    lambda_star_planar_arm_3r,
    omega_chained_form,
    omega_planar_arm,
    paper_problem,
    paper_problems,
    planar_arm_region,
)
from endoik.convergence.radii import (
    CONDITION,
    alpha,
    alpha_tight,
    beta,
    beta_tight,
    contraction,
    radius,
    radius_exact_norms,
    radius_misprint,
    radius_spectral,
    radius_tight,
)
from endoik.convergence.region import Region
from endoik.convergence.report import radius_report

#: The built-in models ``radius_report`` has analytic constants for (the paper's two).
RADIUS_MODELS = PAPER_MODELS

__all__ = [
    "CONDITION",
    "PAPER",
    "PAPER_MODELS",
    "RADIUS_MODELS",
    "Certificate",
    "Estimate",
    "LocalEstimate",
    "Region",
    "alpha",
    "alpha_tight",
    "beta",
    "beta_tight",
    "certify",
    "chained_form_region",
    "contraction",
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
    "paper_problem",
    "paper_problems",
    "planar_arm_region",
    "radius",
    "radius_exact_norms",
    "radius_misprint",
    "radius_report",
    "radius_spectral",
    "radius_tight",
    "second_derivatives",
]

