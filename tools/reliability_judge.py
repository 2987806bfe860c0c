"""The independent judge of tools/reliability_campaign.py: is a status true of the motion?

* The motion: the model's ``G(q) u`` and ``k(q, x)`` lambdified by SymPy (tests/motion.py,
  none of endoik's kernels), the controls ``u(t) = P(t) lambda`` from ``problem.basis.values``,
  integrated by SciPy's DOP853 at rtol = atol = 1e-12 with dense output, piece by piece
  between the jumps of a piecewise basis, and sampled at :data:`SAMPLES` times (plus every
  jump and both ends).
* A constraint: its closed form evaluated on those samples (an obstacle's distance from the
  platform's point, a state's value, a control's value, a joint's value), independent of
  ``endoik.constraints``.
* "Another method reaches": SciPy's bounded least squares (``least_squares(method="trf")``) on
  the error and Jacobian of the problem's own grid, from the returned ``c``, from the same
  start and from more starts; for constraints that are not bounds on ``c``, endoik itself with
  another strategy from the same start (and with ``restarts``), each success then judged by
  the motion above.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from motion import functions, jumps

import endoik as ek

Array = NDArray[np.float64]
#: Samples of the motion per solve for the constraints (the ends and jumps added).
SAMPLES = 4000
RTOL = 1e-12
#: A constraint value above this (the solver's ctol plus the reference's error) is a violation.
VIOLATION = 1e-9 + 1e-10
#: Above this gap between true error and tol the 1e-12 integration alone decides a miss.
SURE_GAP = 1e-8


def dense_motion(problem: ek.Problem, c: Any, samples: int = SAMPLES,
                 rtol: float = RTOL) -> dict[str, Any]:
    """The motion of ``c``: ``exists``, ``y`` (k at T), ``t``, ``q`` (samples, n), ``u``."""
    c = np.asarray(c, dtype=np.float64)
    lam, x = problem.split(c)
    model = problem.model
    fns = functions(model)
    if model.n == 0:
        with np.errstate(all="ignore"):
            y = fns.output(np.zeros(0), x)
        return {"exists": bool(np.all(np.isfinite(y))), "y": y, "t": np.zeros(0),
                "q": np.zeros((0, 0)), "u": np.zeros((0, 0)), "x": x}
    basis = problem.basis
    Lam = lam.reshape(model.m, basis.size)
    br = jumps(basis)
    piecewise = basis.kind in ("piecewise", "piecewise_constant")
    ts_all, qs, us = [], [], []
    q = np.array(problem.q0, dtype=np.float64)
    for i in range(len(br) - 1):
        a, b = float(br[i]), float(br[i + 1])
        if piecewise:
            ui = basis.values(np.array([0.5 * (a + b)])) @ Lam.T

            def ctrl(t: Any, ui: Array = ui[0]) -> Array:
                return np.broadcast_to(ui, (np.size(t), ui.size))
        else:
            def ctrl(t: Any) -> Array:
                return basis.values(np.atleast_1d(np.asarray(t, dtype=np.float64))) @ Lam.T

        def rhs(t: float, z: Array, ctrl: Any = ctrl) -> Array:
            with np.errstate(all="ignore"):
                return fns.field(z, ctrl(t)[0])

        n_i = max(8, int(samples * (b - a) / basis.T))
        tt = np.linspace(a, b, n_i + 1)
        try:
            sol = solve_ivp(rhs, (a, b), q, method="DOP853", rtol=rtol, atol=rtol,
                            dense_output=True)
        except (ValueError, FloatingPointError, OverflowError):
            return {"exists": False, "y": None, "reason": "integration failed"}
        if sol.status != 0 or not np.all(np.isfinite(sol.y)):
            return {"exists": False, "y": None, "reason": sol.message}
        qq = sol.sol(tt).T
        qq[-1] = sol.y[:, -1]
        ts_all.append(tt)
        qs.append(qq)
        us.append(ctrl(tt))
        q = sol.y[:, -1].copy()
    with np.errstate(all="ignore"):
        y = fns.output(q, x)
    return {"exists": bool(np.all(np.isfinite(y))), "y": y, "t": np.concatenate(ts_all),
            "q": np.vstack(qs), "u": np.vstack(us), "x": x}


def constraint_values(spec: dict[str, Any], mo: dict[str, Any],
                      names: list[str]) -> float:
    """The largest value of ``g <= 0`` of constraint ``spec`` along the sampled motion."""
    kind = spec["kind"]
    if kind == "obstacle":
        d = np.linalg.norm(mo["q"][:, :2] - np.asarray(spec["center"]), axis=1)
        return float(np.max(spec["radius"] - d))
    if kind == "state":
        vals = mo["q"][:, names.index(spec["state"])]
    elif kind == "control":
        vals = mo["u"]
    elif kind == "joints":  # the static joints x
        vals = mo["x"]
    else:
        raise ValueError(kind)
    lo, hi = spec.get("lower"), spec.get("upper")
    lo = None if lo is None else np.asarray(lo, dtype=np.float64)
    hi = None if hi is None else np.asarray(hi, dtype=np.float64)
    out = -math.inf
    if hi is not None:
        out = max(out, float(np.max(vals - hi)) if np.size(vals) else -math.inf)
    if lo is not None:
        out = max(out, float(np.max(lo - vals)) if np.size(vals) else -math.inf)
    return out


def judge_motion(problem: ek.Problem, c: Any, target: Array, tol: float,
                 specs: list[dict[str, Any]]) -> dict[str, Any]:
    """Does the motion of ``c`` reach ``target`` within ``tol`` and keep every constraint?"""
    mo = dense_motion(problem, c, SAMPLES if specs else 64)
    if not mo["exists"]:
        return {"reached": False, "true_error": None, "violation": None, "no_motion": True}
    err = float(np.linalg.norm(problem.task_error(mo["y"], problem.target(target))))
    if tol < err < tol + SURE_GAP:
        fine = dense_motion(problem, c, 64, rtol=1e-13)
        if fine["exists"]:
            gap = float(np.linalg.norm(fine["y"] - mo["y"]))
            err = float(np.linalg.norm(problem.task_error(fine["y"], problem.target(target))))
            err = max(0.0, err - gap)
    names = [str(s) for s in problem.model.q]
    worst = max((constraint_values(s, mo, names) for s in specs), default=-math.inf)
    return {"reached": bool(err <= tol and worst <= VIOLATION), "true_error": err,
            "violation": worst if specs else None, "no_motion": False}


def least_squares_reach(problem: ek.Problem, target: Array, starts: list[Array], tol: float,
                        bounds: tuple[Array, Array] | None = None) -> list[Array | None]:
    """For each start, the ``c`` bounded least squares on the grid reaches within tol (None
    where it does not)."""
    yd = problem.target(target)
    out: list[Array | None] = []

    def fun(c: Array) -> Array:
        with np.errstate(all="ignore"):
            e = problem.task_error(problem.kinematics(c), yd)
        return np.where(np.isfinite(e), e, 1e150)

    def jac(c: Array) -> Array:
        with np.errstate(all="ignore"):
            _e, J = problem.error_and_jacobian(c, yd)
        return np.where(np.isfinite(J), J, 0.0)

    lo, hi = bounds if bounds is not None else (-np.inf, np.inf)
    for c0 in starts:
        x0 = np.asarray(c0, dtype=np.float64)
        if bounds is not None:
            x0 = np.clip(x0, lo + 1e-12, hi - 1e-12)
        try:
            sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), method="trf", xtol=1e-15,
                                ftol=1e-15, gtol=1e-15, max_nfev=300)
        except (ValueError, np.linalg.LinAlgError):
            out.append(None)
            continue
        err = float(np.linalg.norm(fun(sol.x)))
        out.append(sol.x if err <= tol else None)
    return out
