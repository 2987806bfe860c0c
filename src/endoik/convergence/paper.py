"""Section 5 of the paper: its settings and printed numbers, analytic constants, regions and
problems, defined once for the convergence analysis, ``endoik radius`` and the reproduction."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.convergence.region import Region
from endoik.errors import ChoiceError, InvalidInputError
from endoik.problem.problem import Problem

__all__ = [
    "PAPER",
    "PAPER_MODELS",
    "chained_form_region",
    "lambda_min_chained_form",
    "lambda_star_chained_form",
    "lambda_star_planar_arm_3r",
    "omega_chained_form",
    "omega_planar_arm",
    "paper_problem",
    "paper_problems",
    "planar_arm_region",
]

Array = NDArray[np.float64]

#: Settings and printed numbers of Section 5: ``eps``, ``eta``, ``kappa``, ``h``, the 3R arm's
#: ``lengths``, the three ``targets`` of Section 5.2 with their start ``lambda0`` and printed
#: initial errors ``e0``, the printed ``radius`` and the ranges of Figures 1 and 2.
PAPER: dict[str, Any] = {
    "eps": 1e-3, "eta": 1.0, "kappa": 0.5, "h": 0.1, "lengths": (1.0, 1.0, 1.0),
    "targets": [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)],
    "lambda0": (0.1, 0.1, 0.1, 0.1),
    "e0": [0.959413, 2.055071, 4.686812],
    "radius": 5.065060,
    "fig1_h": (0.05, 0.4), "fig2_h": (0.1, 0.5), "kappa_range": (0.0, 1.0),
    "fig1_zmax": 300.0, "fig2_zmax": 12.0,
}

#: The models of Section 5 with analytic constants: the 3R arm and the chained form.
PAPER_MODELS = ("planar-arm", "chained-form")


def _lengths(lengths: Sequence[float]) -> Array:
    arr = v.vector("lengths", lengths)
    if arr.size == 0 or np.any(arr <= 0):
        raise InvalidInputError("lengths", lengths, "positive link lengths")
    return arr


def omega_planar_arm(lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> float:
    """Lipschitz constant of a planar nR arm by Lemma 5.1 (Section 5.1): ``omega = p delta``
    with ``delta = l1 + ... + lp``; for the 3R arm ``3 (l1 + l2 + l3)``.

    Parameters
    ----------
    lengths : sequence of float
        The link lengths.

    Returns
    -------
    float
        omega.
    """
    ls = _lengths(lengths)
    return float(ls.size * ls.sum())


def lambda_star_planar_arm_3r(eps: float, lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> float:
    """The paper's lower bound of the dexterity eigenvalues of the 3R arm for ``|s3| >= eps``
    (Section 5.1): ``l2^2 l3^2 eps^2 / ((l1+l2+l3)^2 + (l2+l3)^2 + l3^2)``.

    Parameters
    ----------
    eps : float
        The bound ``|s3| >= eps`` away from the singularity.
    lengths : sequence of float
        The three link lengths.

    Returns
    -------
    float
        lambda*.
    """
    ls = _lengths(lengths)
    if ls.size != 3:
        raise InvalidInputError("lengths", lengths, "three link lengths (the 3R arm)")
    eps = v.real("eps", eps, low=0.0, high=1.0, low_open=True)
    l1, l2, l3 = ls
    return float(l2**2 * l3**2 * eps**2 / ((l1 + l2 + l3) ** 2 + (l2 + l3) ** 2 + l3**2))


def omega_chained_form() -> float:
    """Lipschitz constant of the chained form by Lemma 5.1 (Section 5.2): ``omega = 4 * 2 pi^2
    = 8 pi^2`` (s = 4 coefficients, ``delta = 2 pi^2``).

    Returns
    -------
    float
        ``8 pi^2``.
    """
    return 8.0 * math.pi**2


def lambda_star_chained_form(eps: float, eta: float) -> float:
    """The paper's lower bound of the chained form's dexterity eigenvalues (Section 5.2) for
    ``l1^2 + l3^2 >= eps^2``, ``l2^2 + l4^2 <= eta^2``:
    ``eps^2 / (eps^2 (pi^2 + pi + 1) + eta^2 (pi + 1) + 1)``.

    Parameters
    ----------
    eps, eta : float
        The region's bounds.

    Returns
    -------
    float
        lambda*.
    """
    eps = v.real("eps", eps, low=0.0, high=v.MAX_MAGNITUDE, low_open=True)
    eta = v.real("eta", eta, low=0.0, high=v.MAX_MAGNITUDE)
    pi = math.pi
    return eps**2 / (eps**2 * (pi**2 + pi + 1) + eta**2 * (pi + 1) + 1)


def lambda_min_chained_form(eps: float, eta: float) -> float:
    """Exact minimum of the smallest eigenvalue of ``D = J J'`` for the closed-form chained-form
    Jacobian of Section 5.2 over ``l1^2 + l3^2 >= eps^2``, ``l2^2 + l4^2 <= eta^2``.

    ``D = 4 pi^2 [[1, 0, a], [0, 1, c], [a, c, d]]`` with ``a = pi l3 + l4``, ``c = pi l1 - l2``,
    ``d = a^2 + c^2 + rho^2``, ``rho^2 = l1^2 + l3^2``; its eigenvalues are ``4 pi^2`` and
    ``4 pi^2 ((1+d) -+ sqrt((1+d)^2 - 4 rho^2)) / 2``. The smallest is least at ``rho = eps``
    and the largest ``d = (pi eps + eta)^2 + eps^2`` (docs/convergence.md).

    Parameters
    ----------
    eps, eta : float
        The region's bounds.

    Returns
    -------
    float
        The minimum of ``lambda_min(D)``.
    """
    eps = v.real("eps", eps, low=0.0, high=v.MAX_MAGNITUDE, low_open=True)
    eta = v.real("eta", eta, low=0.0, high=v.MAX_MAGNITUDE)
    d = (math.pi * eps + eta) ** 2 + eps**2
    s = 1.0 + d
    small = 2.0 * eps**2 / (s + math.sqrt(s * s - 4.0 * eps**2))
    return 4.0 * math.pi**2 * min(small, 1.0)



def planar_arm_region(eps: float, p: int = 3) -> Region:
    """Section 5.1's region for the nR arm: joints in ``[-pi, pi]`` and ``|sin x3| >= eps``.

    Parameters
    ----------
    eps : float
        The bound ``|sin x3| >= eps``.
    p : int
        Number of joints.

    Returns
    -------
    Region
        The region.
    """
    eps = v.real("eps", eps, low=0.0, high=1.0, low_open=True)
    p = v.integer("p", p, low=3)
    return Region(np.full(p, -math.pi), np.full(p, math.pi),
                  (lambda c: math.sin(c[2]) ** 2 - eps**2,),
                  f"x in [-pi, pi]^{p}, |sin x3| >= {eps:g}")


def chained_form_region(eps: float, eta: float, bound: float = 3.0) -> Region:
    """Section 5.2's region, ``l1^2 + l3^2 >= eps^2`` and ``l2^2 + l4^2 <= eta^2``, within the
    box ``|l1|, |l3| <= bound`` (the paper's region is unbounded in ``l1``, ``l3``; the smallest
    eigenvalue grows with ``l1^2 + l3^2``, see :func:`lambda_min_chained_form`).

    Parameters
    ----------
    eps, eta : float
        The region's bounds.
    bound : float
        The box's half-width in ``l1``, ``l3``.

    Returns
    -------
    Region
        The region.
    """
    eps = v.real("eps", eps, low=0.0, low_open=True)
    eta = v.real("eta", eta, low=0.0, low_open=True)
    bound = v.real("bound", bound, low=0.0, low_open=True)
    return Region(np.array([-bound, -eta, -bound, -eta]), np.array([bound, eta, bound, eta]),
                  (lambda c: c[0] ** 2 + c[2] ** 2 - eps**2,
                   lambda c: eta**2 - c[1] ** 2 - c[3] ** 2),
                  f"l1^2 + l3^2 >= {eps:g}^2, l2^2 + l4^2 <= {eta:g}^2, |l1|, |l3| <= {bound:g}")



def _arm(lengths: Sequence[float]) -> Problem:
    from endoik.models import planar_arm

    return Problem(planar_arm([float(x) for x in _lengths(lengths)]))


def _chained() -> Problem:
    import sympy as sp

    from endoik.models import chained_form
    from endoik.problem.basis import Basis

    t = sp.Symbol("t")
    return Problem(chained_form(), Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi))


def paper_problems(lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> tuple[Problem, Problem]:
    """``(arm, chained)``: the 3R arm (Section 5.1, unit links by default), and the chained
    form with ``u_i = l(2i-1) + l(2i) sin t`` on T = 2 pi, q0 = 0, 200 RK4 steps (Section 5.2);
    both with the metric M = I.

    Parameters
    ----------
    lengths : sequence of float
        The arm's link lengths.

    Returns
    -------
    tuple of Problem
        ``(arm, chained)``.
    """
    return _arm(lengths), _chained()


def paper_problem(model: str, *, eps: float = 1e-3, eta: float = 1.0,
                  lengths: Sequence[float] = (1.0, 1.0, 1.0)) -> tuple[Problem, Region]:
    """One of Section 5's problems with the region of its analytic constants.

    ``model`` is ``"planar-arm"`` (the nR arm with ``lengths``, region ``|sin x3| >= eps``) or
    ``"chained-form"`` (region ``l1^2 + l3^2 >= eps^2``, ``l2^2 + l4^2 <= eta^2``).

    Parameters
    ----------
    model : {"planar-arm", "chained-form"}
        Which problem.
    eps, eta : float
        The region's bounds (``eta`` for the chained form only).
    lengths : sequence of float
        The arm's link lengths.

    Returns
    -------
    problem : Problem
        The problem.
    region : Region
        The region of its analytic constants.
    """
    if model not in PAPER_MODELS:
        raise ChoiceError("model", model, PAPER_MODELS)
    if model == "planar-arm":
        ls = _lengths(lengths)
        return _arm([float(x) for x in ls]), planar_arm_region(eps, ls.size)
    return _chained(), chained_form_region(eps, eta)
