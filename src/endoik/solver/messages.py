"""A solve's status in words, with what to change: one writer for every solve's message.

A message is written from the :class:`Facts` of the solve's end (for a deferred message, when
it is first read): :func:`message` for iteration (17) and the flow (16),
:func:`constrained_message` for the constrained iteration.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from endoik.solver.options import STALL_SIGMA
from endoik.solver.strategies import SRI, Inverse, PseudoInverse
from endoik.status import Status

__all__ = ["Facts", "constrained_message", "message"]


@dataclass(frozen=True)
class Facts:
    """What a solve's message says: the facts of its end.

    Parameters
    ----------
    status : Status
        How the solve ended.
    err, tol : float
        ``||e||`` at the end and the tolerance.
    it : int
        Iterations (for the flow: integrator steps).
    div : float
        The divergence bound used.
    delta : float
        The discretisation estimate.
    steps : int
        The RK4 grid's steps.
    inverse : Inverse or None
        The Jacobian inverse.
    y : ndarray or None
        The closest point reached, ``K(c)``.
    sigma : float
        The stationarity measure ``||J* e|| / (|J| ||e||)``.
    theta : float
        The flow's final parameter.
    flow : bool
        A solve of the flow (16).
    curvature : float
        The smallest relative curvature of the second-order test (NaN: not run).
    factor : int
        How much finer than the RK4 grid the constraints were checked.
    binding, violated : tuple of str
        The constraints that bind, and those violated.
    why : str
        Why a constrained solve stopped.
    """

    status: Status
    err: float
    tol: float
    it: int
    div: float = 0.0
    delta: float = 0.0
    steps: int = 0
    inverse: Inverse | None = None
    y: NDArray[np.float64] | None = None
    sigma: float = 1.0
    theta: float = 0.0
    flow: bool = False
    curvature: float = math.nan
    factor: int = 10
    binding: Sequence[str] = ()
    violated: Sequence[str] = ()
    why: str = ""


def message(f: Facts) -> str:
    """The status of iteration (17) or the flow (16) in words, with what to change.

    Parameters
    ----------
    f : Facts
        The facts of the solve's end.

    Returns
    -------
    str
        The message (facts that do not contradict the settings).
    """
    status, err, it = f.status, f.err, f.it
    what = "integrator steps" if f.flow else "iterations"
    if status == Status.CONVERGED:
        return (f"converged: ||e|| = {err:.3g} on {f.steps} RK4 steps, discretisation estimate "
                f"{f.delta:.2g}, within tol = {f.tol:g} after {it} {what}")
    if status == Status.DIVERGED:
        return f"diverged: ||e|| = {err:.3g} grew past div_bound = {f.div:g}; {status.fix}"
    if status == Status.SINGULAR:
        return _singular(f)
    if status == Status.STALLED:
        return _stalled(f)
    if status == Status.DISCRETISATION:
        return (f"discretisation: ||e|| = {err:.3g} on the RK4 grid of {f.steps} steps, but the "
                f"motion's error estimate {f.delta:.2g} keeps ||e|| + estimate above tol = "
                f"{f.tol:g} after refining; {status.fix}")
    plain = {
        Status.MAX_ITER: f"iteration limit reached ({it} iterations, ||e|| = {err:.3g})",
        Status.NON_FINITE: f"non-finite: the model produced NaN or infinity at iteration {it}",
        Status.STEP_UNDERFLOW: f"no step size reduced ||e|| = {err:.3g} at iteration {it} (the "
                               "step fell below h_min)",
        Status.TIME_LIMIT: f"wall-time limit reached after {it} iterations (||e|| = {err:.3g})",
        Status.HORIZON: f"flow horizon reached (theta = {f.theta:g}, ||e|| = {err:.3g})"}
    if status in plain:
        return f"{plain[status]}; {status.fix}"
    return f"{status}: {status.fix}"


def _singular(f: Facts) -> str:
    """The message of a singular stop: which matrix could not be factorised."""
    if isinstance(f.inverse, PseudoInverse):
        return (f"singular configuration at iteration {f.it}: the dexterity matrix D has "
                f"rank below r, so the pseudo-inverse does not exist; {f.status.fix}")
    kappa = f.inverse.kappa if isinstance(f.inverse, SRI) else 0.0
    return (f"numerically singular at iteration {f.it}: kappa I + D (kappa = {kappa:g}) "
            "could not be factorised, so the Jacobian's entries are too large to be "
            "represented (the configuration is near a pole of the model, such as tan at "
            "pi/2); check the model's domain or start elsewhere")


def _stalled(f: Facts) -> str:
    """The message of a stall: a cycle, a stationary point, or a local minimum of ``||e||``."""
    it, err, sigma = f.it, f.err, f.sigma
    if sigma >= STALL_SIGMA:
        return (f"stalled at iteration {it}: ||e|| = {err:.3g} stopped decreasing though "
                f"the point is not stationary (||J* e|| / (|J| ||e||) = {sigma:.2g}): the "
                "iteration cycles; lower `h` or use step=AdaptiveStep()")
    point = "" if f.y is None else f"; the closest point reached is K(c) = {np.round(f.y, 6)}"
    if math.isnan(f.curvature):
        return (f"stalled at iteration {it}: ||e|| = {err:.3g} stopped decreasing at a "
                f"stationary point of ||e||^2 (||J* e|| / (|J| ||e||) = {sigma:.1e}); the "
                f"target may be out of reach from this start{point}")
    return (f"stalled at iteration {it}: ||e|| = {err:.3g} at a local minimum of ||e|| "
            f"(||J* e|| / (|J| ||e||) = {sigma:.1e}, no direction of negative curvature: "
            f"smallest relative curvature {f.curvature:.2g}); the target is out of reach "
            f"from this start{point}")


def constrained_message(f: Facts) -> str:
    """The status of a constrained solve in words, with what to change.

    Parameters
    ----------
    f : Facts
        The facts of the solve's end (``binding``, ``violated``, ``why``, ``factor``; ``y``
        the closest point reached).

    Returns
    -------
    str
        The message.
    """
    status, err, it, tol, binding = f.status, f.err, f.it, f.tol, f.binding
    names = "; ".join(binding) or "(none identified)"
    extra = ""
    if status == Status.CONVERGED and binding:
        extra = "; active: " + "; ".join(binding)
    elif status != Status.CONVERGED and f.violated:
        extra = "; violated: " + "; ".join(f.violated)
    elif status != Status.CONVERGED and binding:  # what stands in the way
        extra = "; binding: " + "; ".join(binding)
    if status == Status.CONVERGED:
        return (f"converged: ||e|| = {err:.3g} <= tol = {tol:g} after {it} iterations; every "
                f"constraint holds along the motion (checked on a grid {f.factor}x finer than "
                f"the RK4 grid){extra}")
    if status == Status.INFEASIBLE:
        return (f"infeasible: the constraints cannot all hold{f.why}; binding: {names}; "
                f"{status.fix}")
    if status == Status.LOCAL_MINIMUM:
        point = "" if f.y is None else \
            f"; the closest point reached is K(c) = {np.round(f.y, 6)}"
        return (f"local minimum{f.why}; binding: {names}{point}; {status.fix}")
    # where constraints stand in the way, the closest point reached to the target
    closest = "" if f.y is None or not (binding or f.violated) else \
        f"; the closest point reached is K(c) = {np.round(f.y, 6)}"
    if status == Status.STALLED and err <= tol:  # an objective's iteration at the target
        return (f"stalled: ||e|| = {err:.3g} <= tol = {tol:g} at iteration {it}, but the "
                f"objective's optimality test is not met{f.why}{extra}; raise `MinNorm.tol`, "
                "or start elsewhere")
    if status == Status.STALLED:
        return (f"stalled: ||e|| = {err:.3g} stopped decreasing at iteration {it}{f.why}"
                f"{extra}{closest}; lower `h`, use step='adaptive' or start elsewhere")
    if status == Status.DISCRETISATION:
        return (f"the RK4 grid ({f.steps} steps) is too coarse: ||e|| = {err:.3g} on the grid, "
                f"about {f.delta:.3g} more for the motion (tol = {tol:g}); {status.fix}")
    what = {Status.MAX_ITER: f"iteration limit reached ({it} iterations, ||e|| = {err:.3g})",
            Status.NON_FINITE: f"non-finite: the model produced NaN or infinity at "
                               f"iteration {it}",
            Status.STEP_UNDERFLOW: f"no step size reduced ||e|| = {err:.3g} at iteration {it}",
            Status.TIME_LIMIT: f"wall-time limit reached after {it} iterations "
                               f"(||e|| = {err:.3g})"}.get(status, str(status))
    return f"{what}{extra}{closest}; {status.fix}"
