"""Timing a motion: the shortest horizon meeting speed (and acceleration) limits, from one solve.

For a driftless system ``q' = G(q) u``, eq. (1), a change of time scale keeps the path: with
``s > 0`` the controls ``u_s(t) = u(t / s) / s`` on ``[0, s T]`` drive ``q_s(t) = q(t / s)``,
the same postures in the same order, so the end point ``K(c)`` and every constraint on the
path (joint limits, obstacles) are unchanged, while speeds scale by ``1 / s`` and accelerations
by ``1 / s^2``. The smallest ``s`` meeting ``|u_i| <= v_i`` and ``|u_i'| <= a_i`` is therefore

``s = max(max_i max_t |u_i(t)| / v_i, sqrt(max_i max_t |u_i'(t)| / a_i))``,

and the motion timed by it touches its tightest limit exactly once it is reached. A basis
whose functions depend on ``t / T`` only (Fourier, Legendre, piecewise constant, the
rest-to-rest series) maps onto itself on ``[0, s T]`` with the coefficients ``lambda / s``;
the RK4 grid keeps its number of steps, so the grid's map is the same up to rounding.
"""

from __future__ import annotations

import math
import re
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError, InvalidTypeError

__all__ = ["largest_ratio", "rescaled", "retime", "time_scale"]

Array = NDArray[np.float64]

#: Samples of ``[0, T]`` on which the largest ratio is bracketed before it is refined.
SAMPLES = 4001
#: Points across the bracket in each round of :func:`_peak`'s refinement.
REFINE = 33


def _limits(problem: Any, value: Any, which: str) -> Array:
    """Per control the limit (m,): given as a number, one per control or a mapping of control
    names, else the robot's own (``Model.robot``), ``inf`` where none is known."""
    model = problem.model
    names = list(model.names.u)
    if value is None:
        robot = getattr(model, "robot", None)
        return (robot.bounds(names, which) if robot is not None
                else np.full(len(names), np.inf))
    if isinstance(value, dict):
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise InvalidInputError(which, unknown[0], f"a control of {model.name!r}: "
                                    f"{', '.join(names)}")
        arr = np.array([float(value.get(nm, np.inf)) for nm in names])
    else:
        try:
            arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (len(names),)).copy()
        except (TypeError, ValueError) as exc:
            raise InvalidTypeError(which, value, f"a positive number, {len(names)} of them, "
                                   "or a mapping of control names to numbers") from exc
    if not np.all(arr > 0) or np.isnan(arr).any():
        raise InvalidInputError(which, value, "positive limits (inf: no limit)")
    return arr


def _peak(f: Any, T: float, cols: Array) -> tuple[Array, Array]:
    """Per column of ``f(t)`` (N, m): ``max_t |f(t)|`` on ``[0, T]`` and where, bracketed on
    :data:`SAMPLES` points and refined for every column at once: :data:`REFINE` points across
    the bracket about the best point so far, the bracket narrowed 16-fold a round, until its
    half-width is below ``1e-12 max(T, 1)``."""
    ts = np.linspace(0.0, T, SAMPLES)
    vals = np.abs(f(ts))
    peak = vals.max(axis=0)
    where = ts[vals.argmax(axis=0)]
    idx = np.nonzero(cols)[0]
    rows = np.arange(idx.size)
    offsets = np.linspace(-1.0, 1.0, REFINE)
    half = ts[1] - ts[0]
    while idx.size and half > 1e-12 * max(T, 1.0):
        tt = np.clip(where[idx, None] + half * offsets[None, :], 0.0, T)
        v = np.abs(f(tt.ravel())).reshape(idx.size, REFINE, -1)[rows, :, idx]
        best = v.argmax(axis=1)
        up = v[rows, best] > peak[idx]
        peak[idx[up]], where[idx[up]] = v[rows, best][up], tt[rows, best][up]
        half /= 16.0
    return peak, where


def largest_ratio(problem: Any, c: Any, *, velocity: Any = None, acceleration: Any = None
                  ) -> dict[str, Any]:
    """How close the motion at ``c`` comes to its limits: per control ``max_t |u_i(t)| / v_i``
    and ``max_t |u_i'(t)| / a_i``, and the largest of each with the control and the time.

    Parameters
    ----------
    problem : Problem
        The problem ``c`` belongs to.
    c : array_like, shape (s,)
        The configuration.
    velocity, acceleration : float, sequence or mapping, optional
        The limits per control (default: the robot's, ``Model.robot``).

    Returns
    -------
    dict
        ``velocity`` and ``acceleration`` (m,) ratios, ``velocity_max`` and
        ``acceleration_max``, and ``control`` / ``t`` of the velocity maximum.
    """
    c = problem.config(c)
    lam = problem.split(c)[0]
    m = problem.m
    names = list(problem.model.names.u)
    vmax = _limits(problem, velocity, "velocity")
    amax = _limits(problem, acceleration, "acceleration")
    basis = problem.basis
    if basis is None:
        raise InvalidInputError("problem", problem, "a problem with a motion (a platform; a "
                                "stationary arm has no controls to time)")
    L = lam.reshape(m, basis.size).T
    vel, at = _peak(lambda ts: basis.values(ts) @ L, problem.T, np.isfinite(vmax))
    rv = np.where(np.isfinite(vmax), vel / vmax, 0.0)
    ra = np.zeros(m)
    if np.isfinite(amax).any():
        acc, _ = _peak(lambda ts: basis.derivatives(ts) @ L, problem.T, np.isfinite(amax))
        ra = np.where(np.isfinite(amax), acc / amax, 0.0)
    i = int(np.argmax(rv)) if m else 0
    return {"velocity": rv, "acceleration": ra, "velocity_max": float(rv.max(initial=0.0)),
            "acceleration_max": float(ra.max(initial=0.0)), "control": names[i] if m else None,
            "t": float(at[i]) if m else 0.0}


def time_scale(problem: Any, c: Any, *, velocity: Any = None, acceleration: Any = None
               ) -> float:
    """The factor ``s`` of the shortest horizon ``s T`` meeting the limits (module docstring);
    0 for a motion that does not move.

    Parameters
    ----------
    problem : Problem
        The problem.
    c : array_like
        The motion's configuration.
    velocity, acceleration : optional
        The speed limits (default the model's).

    Returns
    -------
    float
        The factor ``s``.
    """
    r = largest_ratio(problem, c, velocity=velocity, acceleration=acceleration)
    return max(r["velocity_max"], math.sqrt(r["acceleration_max"]))


def retime(result: Any, *, velocity: Any = None, acceleration: Any = None) -> Any:
    """The result's motion on the shortest horizon meeting the speed limits: same path, same end.

    The controls become ``u(t / s) / s`` on ``[0, s T]`` with ``s`` from :func:`time_scale`
    (module docstring): the largest ratio of a speed to its limit is then 1 (or, when an
    acceleration limit binds, that ratio of the accelerations). The result's status stands
    only when the motion, re-checked on the new horizon (:func:`endoik.solver.solver.recheck`), is
    still within ``tol``; otherwise the result is returned as it was, with the reason in
    ``details["timing"]``.

    Parameters
    ----------
    result : SolveResult
        A result whose problem has a basis of functions of ``t / T``.
    velocity, acceleration : float, sequence or mapping, optional
        The limits per control (default: the robot's, ``Model.robot``; a URDF gives no
        accelerations).

    Returns
    -------
    SolveResult
        On the rescaled problem, with ``details["timing"]``: ``scale``, ``T``, the horizon
        before (``T_planned``) and the largest velocity and acceleration ratios after.

    Raises
    ------
    InvalidInputError
        No limit to time to, or a limit that is not positive.

    Examples
    --------
    >>> import endoik as ek  # doctest: +SKIP
    >>> res = ek.retime(ek.solve(problem, target), velocity={"v": 0.5})  # doctest: +SKIP
    >>> res.details["timing"]["T"]  # doctest: +SKIP
    """
    from endoik.solver.result import SolveResult
    from endoik.solver.solver import recheck

    if not isinstance(result, SolveResult):
        raise InvalidTypeError("result", result, "an endoik.SolveResult")
    pr = result.problem
    if pr.n == 0 or pr.basis is None:
        raise InvalidInputError("result", result, "a result with a motion (a stationary arm "
                                "has nothing to time)")
    vmax = _limits(pr, velocity, "velocity")
    amax = _limits(pr, acceleration, "acceleration")
    if not (np.isfinite(vmax).any() or np.isfinite(amax).any()):
        raise InvalidInputError("velocity", velocity, "a speed limit (the model declares "
                                "none: give velocity=... or acceleration=...)")
    s = time_scale(pr, result.c, velocity=vmax, acceleration=amax)
    info: dict[str, Any] = {"T_planned": pr.T}
    if not s > 0:
        info.update(scale=1.0, T=pr.T, note="the motion does not move: nothing to time")
        return replace(result, details={**result.details, "timing": info})
    T_new = s * pr.T
    new, c = rescaled(pr, result.c, s)
    err, delta, e = recheck(new, c, result.target)
    after = largest_ratio(new, c, velocity=vmax, acceleration=amax)
    info.update(scale=s, T=T_new, velocity_ratio=after["velocity_max"],
                acceleration_ratio=after["acceleration_max"], limiting=after["control"])
    tol = result.settings.tol
    if result.converged and not err + delta <= tol:
        info["note"] = (f"not retimed: on T = {T_new:g} the motion's error {err:.3g} + "
                        f"{delta:.3g} exceeds tol {tol:g}")
        return replace(result, details={**result.details, "timing": info})
    timed: dict[str, Any] = {"message": _times_scaled(result.message, s)}
    if hasattr(result, "binding"):  # a constrained result: where each constraint binds
        timed["binding"] = tuple(_times_scaled(b, s) for b in result.binding)
        timed["report"] = tuple({**r, "at": None if r["at"] is None else r["at"] * s}
                                for r in result.report)
    return replace(result, c=c, error=e, problem=new, discretisation_error=delta,
                   details={**result.details, "timing": info}, **timed)


def rescaled(pr: Any, c: Array, s: float, *, velocity: bool = False) -> tuple[Any, Array]:
    """The problem ``pr`` on the horizon ``s T`` and the coefficients of the same path on it
    (the controls ``u(t / s) / s``): its constraints kept, the speed limits as control bounds
    only with ``velocity``; the same kernels (only the basis tables differ).

    Parameters
    ----------
    pr : Problem
        A problem with a basis of functions of ``t / T``.
    c : ndarray
        Its coefficients.
    s : float
        The scale of the horizon (positive).
    velocity : bool
        Bound the controls by the robot's speed limits.

    Returns
    -------
    tuple
        The problem and the coefficients.
    """
    from endoik.problem.problem import Problem

    new = Problem(pr.model, pr.basis.rescaled(s * pr.T),
                  q0=pr.q0 if pr.start is None else None, start=pr.start, steps=pr.steps,
                  metric=pr.metric, R=pr.R, W=pr.W, constraints=pr.constraints, task=pr.task,
                  limits=False, velocity=velocity)
    new._engine._module = pr._engine.module
    out = np.array(c, dtype=np.float64)
    out[:pr.m * pr.b] /= s
    return new, out


_AT = re.compile(r"\(at t = ([^)]+)\)|\(at t in \[([^,\]]+), ([^\]]+)\]\)")


def _times_scaled(text: str, s: float) -> str:
    """``text`` with the times of its ``(at t = a)`` and ``(at t in [a, b])`` (the planned
    horizon's) multiplied by ``s`` (the timed horizon's)."""
    def scaled(m: re.Match[str]) -> str:
        if m.group(1) is not None:
            return f"(at t = {float(m.group(1)) * s:.4g})"
        return f"(at t in [{float(m.group(2)) * s:.4g}, {float(m.group(3)) * s:.4g}])"

    return _AT.sub(scaled, text)
