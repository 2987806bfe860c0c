"""An independent reference for the motion of eq. (1): ``q' = G(q) u(t)``, ``y = k(q(T), x)``.

The model's ``G`` and ``k`` are turned into NumPy functions by SymPy's ``lambdify`` (none of
endoik's generated or compiled kernels is used), the controls are ``u(t) = P(t) lambda`` from
``problem.basis.values``, and the motion is integrated by SciPy's DOP853 at rtol = atol = 1e-12.
A piecewise-constant basis is integrated piece by piece, each piece with its own constant
control, so that no step straddles a jump.

A motion *ceases to exist* inside the horizon when the vector field or the posture is not
finite, grows past :data:`FIELD_BOUND` / :data:`STATE_BOUND` (a terminal event: a pole such as
the kinematic car's ``tan(phi)`` at ``phi = +-pi/2``, or a finite-time blow-up), or when the
integrator fails (its step falls below the spacing of floating-point numbers, which is how
``q1' = u1 / q1`` from ``q1(0) = 1`` with ``u1 = -3`` ends at ``t = 1/6``). Then
:attr:`Motion.exists` is False and :attr:`Motion.reason` says why.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import sympy as sp
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

import endoik as ek

__all__ = ["FIELD_BOUND", "MAX_EVALUATIONS", "PIECEWISE", "RTOL", "STATE_BOUND",
           "ModelFunctions", "Motion", "functions", "integrate", "jumps", "motion"]

#: Tolerances of the reference integration (relative and absolute).
RTOL = 1e-12
#: A vector field of norm above this means the motion runs into a pole or blows up. (A bound
#: of 1e10 costs 10^5 evaluations at the car's pole, where the steps reach the spacing of t;
#: no motion in the catalogue that an RK4 grid could follow comes near 1e8.)
FIELD_BOUND = 1e8
#: A posture of norm above this means the motion blows up.
STATE_BOUND = 1e10
#: Names of the piecewise-constant basis kind (renamed from the first to the second).
PIECEWISE = ("piecewise_constant", "piecewise")
#: Vector-field evaluations after which the reference gives up (``Motion.decided`` False).
MAX_EVALUATIONS = 2_000_000


@dataclass(frozen=True)
class Motion:
    """The reference motion of one configuration.

    ``exists`` is False when the motion ceases to exist before ``T`` (then ``t_end`` is where
    the integration stopped, ``q`` the last posture reached and ``y`` NaN). ``y`` is the
    end-effector output ``k(q(T), x)``; ``nfev`` counts vector-field evaluations. ``decided``
    is False (and ``exists`` False) when the integration ran out of its evaluation budget
    :data:`MAX_EVALUATIONS` before ``T``: the reference then says nothing about the motion.
    """

    exists: bool
    q: NDArray[np.float64]
    y: NDArray[np.float64]
    t_end: float
    reason: str
    nfev: int
    decided: bool = True


@dataclass(frozen=True)
class ModelFunctions:
    """NumPy functions of a model built by SymPy: ``field(q, u)`` is ``G(q) u`` (n,) and
    ``output(q, x)`` is ``k(q, x)`` (r,), both with the model's parameter values bound."""

    field: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]
    output: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


@lru_cache(maxsize=64)
def _lambdified(model: ek.Model) -> tuple[Callable[..., Any], Callable[..., Any]]:
    q, u, x = list(model.q), list(model.u), list(model.x)
    prm = list(model.param_symbols)
    f = model.G * sp.Matrix(u) if model.n else sp.zeros(0, 1)
    field = sp.lambdify((q, u, prm), list(f), modules="numpy", cse=True)
    output = sp.lambdify((q, x, prm), list(model.k), modules="numpy", cse=True)
    return field, output


def functions(model: ek.Model) -> ModelFunctions:
    """``G(q) u`` and ``k(q, x)`` of ``model`` as NumPy functions (lambdified, cached)."""
    field, output = _lambdified(model)
    prm = [float(model.params[s]) for s in model.param_symbols]

    def f(q: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(field(q, u, prm), dtype=np.float64).reshape(-1)

    def k(q: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array(output(q, x, prm), dtype=np.float64).reshape(-1)

    return ModelFunctions(f, k)


class _CeasedError(Exception):
    """The vector field is not finite: the motion does not go on."""


class _BudgetError(Exception):
    """The integration used up its evaluations."""


Controls = Callable[[float], NDArray[np.float64]]


def integrate(model: ek.Model, q0: Sequence[float], x: Sequence[float],
              pieces: Sequence[tuple[float, float, Controls]], *, rtol: float = RTOL,
              atol: float = RTOL) -> Motion:
    """Integrate ``q' = G(q) u(t)`` from ``q0`` piece after piece with DOP853.

    ``pieces`` holds ``(a, b, u)``: on ``[a, b]`` the controls are ``u(t)`` (called only
    there, its ends included), so a jump of the controls at a piece's end is never straddled.
    Returns the :class:`Motion` with ``y = k(q(T), x)``, T the last piece's end.
    """
    fns = functions(model)
    q = np.array(q0, dtype=np.float64)
    xv = np.array(x, dtype=np.float64)
    nan = np.full(model.r, np.nan)
    if model.n == 0:
        with np.errstate(all="ignore"):
            y = fns.output(q, xv)
        ok = bool(np.all(np.isfinite(y)))
        return Motion(ok, q, y if ok else nan, 0.0, "" if ok else "output not finite", 0)

    def too_far(_t: float, z: NDArray[np.float64]) -> float:
        return STATE_BOUND - float(np.linalg.norm(z))

    too_far.terminal = True  # type: ignore[attr-defined]
    t_end = 0.0
    count = [0]
    for a, b, controls in pieces:
        t_end = float(b)
        if b <= a:
            continue

        def rhs(t: float, z: NDArray[np.float64], u: Controls = controls) -> NDArray[np.float64]:
            count[0] += 1
            if count[0] > MAX_EVALUATIONS:
                raise _BudgetError(f"undecided: more than {MAX_EVALUATIONS} evaluations by t = "
                              f"{t:.17g}")
            with np.errstate(all="ignore"):
                d = fns.field(z, u(t))
            if not (np.all(np.isfinite(d)) and np.all(np.isfinite(z))):
                raise _CeasedError(f"vector field not finite at t = {t:.17g}")
            return d

        def too_fast(t: float, z: NDArray[np.float64], u: Controls = controls) -> float:
            with np.errstate(all="ignore"):
                d = fns.field(z, u(t))
            if not np.all(np.isfinite(d)):
                return -1.0
            return FIELD_BOUND - float(np.linalg.norm(d))

        too_fast.terminal = True  # type: ignore[attr-defined]
        if too_fast(a, q) < 0:  # already past the bound where the piece starts
            return Motion(False, q, nan, float(a), f"vector field beyond {FIELD_BOUND:g} or not "
                          f"finite at t = {float(a):.17g}", count[0])
        try:
            sol = solve_ivp(rhs, (a, b), q, method="DOP853", rtol=rtol, atol=atol,
                            events=(too_fast, too_far))
        except _CeasedError as exc:
            return Motion(False, q, nan, float(a), str(exc), count[0])
        except _BudgetError as exc:
            return Motion(False, q, nan, float(a), str(exc), count[0], decided=False)
        nfev = count[0]
        if sol.status == -1:
            return Motion(False, sol.y[:, -1].copy(), nan, float(sol.t[-1]),
                          f"integrator failed: {sol.message}", nfev)
        if sol.status == 1:
            fast = bool(sol.t_events[0].size)
            which, bound = ("vector field", FIELD_BOUND) if fast else ("posture", STATE_BOUND)
            return Motion(False, sol.y[:, -1].copy(), nan, float(sol.t[-1]),
                          f"{which} beyond {bound:g} at t = {float(sol.t[-1]):.17g}", nfev)
        q = sol.y[:, -1].copy()
        if not np.all(np.isfinite(q)):
            return Motion(False, q, nan, float(b), "posture not finite", nfev)
    with np.errstate(all="ignore"):
        y = fns.output(q, xv)
    ok = bool(np.all(np.isfinite(y)))
    return Motion(ok, q, y if ok else nan, t_end, "" if ok else "output not finite", nfev)


def jumps(basis: ek.Basis) -> NDArray[np.float64]:
    """Break points of the controls on ``[0, T]``: the pieces' ends for a piecewise-constant
    basis (``i T / pieces``, each computed exactly once), else just ``(0, T)``."""
    if basis.kind in PIECEWISE:
        return np.array([i * basis.T / basis.size for i in range(basis.size)] + [basis.T])
    return np.array([0.0, basis.T])


def motion(problem: ek.Problem, c: Any, *, rtol: float = RTOL, atol: float = RTOL) -> Motion:
    """The reference motion of ``problem`` driven by configuration ``c = (lambda, x)``.

    The controls are ``u(t) = P(t) lambda`` with ``P`` from ``problem.basis.values``; on a
    piecewise-constant basis each piece is integrated with the value of ``P`` at its middle.
    """
    lam, x = problem.split(np.asarray(c, dtype=np.float64))
    model = problem.model
    if model.n == 0:
        return integrate(model, [], x, [])
    basis = problem.basis
    m, b = model.m, basis.size
    Lam = lam.reshape(m, b)
    br = jumps(basis)
    if basis.kind in PIECEWISE:
        mids = 0.5 * (br[:-1] + br[1:])
        U = basis.values(mids) @ Lam.T  # (pieces, m), one constant control per piece
        pieces = [(br[i], br[i + 1], lambda _t, ui=U[i]: ui) for i in range(b)]
    else:

        def controls(t: float) -> NDArray[np.float64]:
            return basis.values(np.array([t]))[0] @ Lam.T

        pieces = [(0.0, basis.T, controls)]
    return integrate(model, problem.q0, x, pieces, rtol=rtol, atol=atol)
