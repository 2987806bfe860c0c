"""The singularity-robust Jacobian inverse kinematics algorithm: iteration (17) and flow (16)."""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from . import _validate as v
from .errors import ChoiceError, InvalidInputError, InvalidTypeError, NonFiniteError, ShapeError
from .inverses import check_inverse
from .problem import Problem, Trajectory

__all__ = ["STATUSES", "BatchResult", "SolveResult", "solve", "solve_flow", "solve_many"]

STATUSES = ("running", "converged", "max_iter", "diverged", "non_finite", "singular",
            "step_underflow", "time_limit", "horizon")
STEPS = ("fixed", "adaptive")
_CHUNK = 2000
#: Largest accepted ``max_iter`` (the error history alone then takes 80 MB).
MAX_ITER = 10_000_000
FLOW_METHODS = ("RK23", "RK45", "DOP853", "Radau", "BDF", "LSODA")

_MESSAGES = {
    "converged": "converged: ||e|| = {err:.3g} <= tol = {tol:g} after {it} iterations",
    "max_iter": "iteration limit reached ({it} iterations, ||e|| = {err:.3g}); raise `max_iter` "
                "or `h`, or use step='adaptive'",
    "diverged": "diverged: ||e|| = {err:.3g} grew past div_bound = {div:g}; lower `h` or "
                "raise `kappa`",
    "non_finite": "non-finite: the model produced NaN or infinity at iteration {it}; check the "
                  "model's domain (division by zero, sqrt of a negative, overflow)",
    "singular": "singular configuration at iteration {it}: the pseudo-inverse does not exist; "
                "use inverse='sri' with kappa > 0",
    "step_underflow": "no step size reduced ||e|| = {err:.3g} at iteration {it} (step fell "
                      "below h_min); the start may be near a local minimum of the error",
    "time_limit": "wall-time limit reached after {it} iterations (||e|| = {err:.3g}); raise "
                  "`time_limit`",
    "horizon": "flow horizon reached (theta = {theta:g}, ||e|| = {err:.3g}); raise `theta_max`",
}


@dataclass(frozen=True)
class SolveResult:
    """Outcome of one solve. Print it for a summary; ``status`` says how it ended.

    ``errors[k]`` is ``||e_k||`` (first entry ``||e0||``); ``converged`` is True only when
    ``||K(c) - y_d|| <= tol`` was re-checked at the returned ``c``.
    """

    status: str
    c: NDArray[np.float64]
    iterations: int
    errors: NDArray[np.float64]
    error: NDArray[np.float64]
    target: NDArray[np.float64]
    c0: NDArray[np.float64]
    settings: dict[str, Any]
    time_s: float
    evaluations: int
    message: str
    problem: Problem = field(repr=False, compare=False)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def final_error(self) -> float:
        return float(_enorm(self.error))

    @property
    def lam(self) -> NDArray[np.float64]:
        """Control coefficients lambda of the solution."""
        return self.problem.split(self.c)[0]

    @property
    def x(self) -> NDArray[np.float64]:
        """Arm joints x of the solution."""
        return self.problem.split(self.c)[1]

    @property
    def trajectory(self) -> Trajectory:
        """Platform and end-effector trajectories of the solution on the RK4 grid."""
        return self.problem.trajectory(self.c)

    def controls(self, t: Any) -> NDArray[np.float64]:
        """Controls ``u(t)`` of the solution, shape (len(t), m)."""
        return self.problem.controls(self.c, t)

    def to_dict(self, *, with_trajectory: bool = True) -> dict[str, Any]:
        """Everything needed to rerun and to use the result, JSON-ready."""
        out: dict[str, Any] = {
            "status": self.status, "converged": self.converged, "message": self.message,
            "iterations": self.iterations, "evaluations": self.evaluations,
            "final_error": self.final_error, "time_s": self.time_s,
            "target": self.target.tolist(), "c0": self.c0.tolist(), "c": self.c.tolist(),
            "lambda": self.lam.tolist(), "x": self.x.tolist(), "error": self.error.tolist(),
            "errors": self.errors.tolist(), "settings": self.settings,
            "problem": self.problem.describe(),
        }
        if with_trajectory:
            tr = self.trajectory
            out["trajectory"] = {"t": tr.t.tolist(), "q": tr.q.tolist(), "y": tr.y.tolist(),
                                 "u": tr.u.tolist()}
        return out

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as JSON."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=1))

    def plot(self, **kwargs: Any) -> Any:
        """Error history figure, see :func:`endoik.plotting.plot_errors`."""
        from .plotting import plot_errors

        return plot_errors(self, **kwargs)

    def __str__(self) -> str:
        return (f"SolveResult(status={self.status!r}, iterations={self.iterations}, "
                f"final_error={self.final_error:.3e})\n  {self.message}\n  c = {self.c}")


@dataclass(frozen=True)
class Settings:
    """Validated solver settings (internal)."""

    kappa: float
    h: float
    tol: float
    max_iter: int
    inverse: str
    step: str
    h_max: float
    grow: float
    shrink: float
    h_min: float
    div_bound: float | None
    rcond: float
    time_limit: float | None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _settings(kappa: float | None, h: float, tol: float, max_iter: int, inverse: str, step: str,
              h_max: float, grow: float, shrink: float, h_min: float, div_bound: float | None,
              rcond: float, time_limit: float | None) -> Settings:
    check_inverse(inverse)
    if step not in STEPS:
        raise ChoiceError("step", step, STEPS)
    if inverse == "sri":
        kappa = 0.5 if kappa is None else v.real("kappa", kappa, low=0.0, low_open=True)
    elif inverse == "pinv":
        if isinstance(kappa, bool) or kappa not in (None, 0, 0.0):
            raise InvalidInputError("kappa", kappa, "0 or None with inverse='pinv'")
        kappa = 0.0
    else:
        if kappa is not None:
            raise InvalidInputError("kappa", kappa, "None with inverse='transpose'")
        kappa = 0.0
    h = v.real("h", h, low=0.0, low_open=True)
    h_max = v.real("h_max", h_max, low=0.0, low_open=True)
    v.step_bounds(h=h, h_min=v.real("h_min", h_min, low=0.0, low_open=True), h_max=h_max,
                  adaptive=step == "adaptive")
    return Settings(
        kappa=float(kappa), h=h, tol=v.real("tol", tol, low=0.0, low_open=True),
        max_iter=v.integer("max_iter", max_iter, low=0, high=MAX_ITER), inverse=inverse,
        step=step, h_max=h_max, grow=v.real("grow", grow, low=1.0),
        shrink=v.real("shrink", shrink, low=0.0, high=1.0, low_open=True, high_open=True),
        h_min=v.real("h_min", h_min, low=0.0, low_open=True),
        div_bound=None if div_bound is None else v.real("div_bound", div_bound, low=0.0,
                                                         low_open=True),
        rcond=v.real("rcond", rcond, low=0.0, high=1.0),
        time_limit=None if time_limit is None else v.real("time_limit", time_limit, low=0.0,
                                                           low_open=True),
    )


def _enorm(e: Any) -> float:
    """``||e||`` without floating-point warnings: NaN or infinity is a status, not a fault."""
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(np.asarray(e, dtype=np.float64)))


def _div_bound(st: Settings, err0: float) -> float:
    if st.div_bound is not None:
        return st.div_bound
    return 1e8 * max(1.0, err0) if math.isfinite(err0) else math.inf


def solve(problem: Problem, target: Any, c0: Any = None, *, kappa: float | None = None,
          h: float = 0.1, tol: float = 1e-6, max_iter: int = 10_000, inverse: str = "sri",
          step: str = "fixed", h_max: float = 1.0, grow: float = 2.0, shrink: float = 0.5,
          h_min: float = 1e-8, div_bound: float | None = None, rcond: float = 1e-12,
          time_limit: float | None = None) -> SolveResult:
    """Solve ``K(c) = y_d`` by iteration (17): ``c <- c - h J^#(c) (K(c) - y_d)``.

    ``inverse`` is ``"sri"`` (eq. 13, ``kappa`` default 0.5), ``"pinv"`` (kappa = 0; a singular
    configuration ends the solve with status ``singular``) or ``"transpose"``. ``step="fixed"``
    is the paper's iteration; ``step="adaptive"`` accepts a step only when it lowers ``||e||``,
    halving h (``shrink``) until it does and growing it (``grow``) toward ``h_max`` after each
    success. The solve ends at ``tol``, ``max_iter``, ``div_bound`` (default 1e8 max(1, ||e0||)),
    a non-finite value, or ``time_limit`` seconds of wall time.
    """
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    st = _settings(kappa, h, tol, max_iter, inverse, step, h_max, grow, shrink, h_min,
                   div_bound, rcond, time_limit)
    yd = problem.task(target)
    c_start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    kern = problem.kernels
    t_start = time.perf_counter()
    c = c_start.copy()
    errors = np.zeros(st.max_iter + 1)
    stats = np.array([st.h, 0.0, 0.0, 0.0])
    err0 = float(_enorm(problem.kinematics(c) - yd))
    div = _div_bound(st, err0)
    it = 0
    hk = st.h
    # with a time limit, run in chunks sized from the measured cost of an iteration, so that
    # the limit is checked about every tenth of the time left (one iteration at first)
    chunk = 1 if st.time_limit is not None else st.max_iter
    while True:
        it_end = min(st.max_iter, it + chunk)
        t_chunk, it_before = time.perf_counter(), it
        code = kern.solve_loop(c, yd, problem.q0, problem.prm, problem.tab1, problem.tab2,
                               problem.tab4, problem.ht, problem.m, problem.b, problem.Minv,
                               problem.euclid, check_inverse(st.inverse), st.kappa, hk, st.tol,
                               it, it_end, st.max_iter, div, st.step == "adaptive", st.h_max,
                               st.grow, st.shrink, st.h_min, st.rcond, errors, True, stats)
        hk, it = float(stats[0]), int(stats[1])
        if code != 0:
            status = STATUSES[code]
            break
        if st.time_limit is not None:
            now = time.perf_counter()
            if now - t_start > st.time_limit:
                status = "time_limit"
                break
            per_it = (now - t_chunk) / max(1, it - it_before)
            left = st.time_limit - (now - t_start)
            chunk = int(max(1, min(2 * chunk, _CHUNK, 0.1 * left / max(per_it, 1e-9))))
    y = problem.kinematics(c) if np.all(np.isfinite(c)) else np.full(problem.r, np.nan)
    e = y - yd
    err = float(_enorm(e))
    if status == "converged" and not err <= st.tol:
        status = "max_iter"
    elapsed = time.perf_counter() - t_start
    msg = _MESSAGES[status].format(err=err, tol=st.tol, it=it, div=div, theta=0.0)
    settings = st.as_dict() | {"div_bound": div, "h_final": hk}
    return SolveResult(status=status, c=c, iterations=it, errors=errors[: it + 1].copy(),
                       error=e, target=yd, c0=c_start, settings=settings, time_s=elapsed,
                       evaluations=int(stats[2]), message=msg, problem=problem)


def solve_flow(problem: Problem, target: Any, c0: Any = None, *, kappa: float = 0.5,
               gamma: float = 1.0, tol: float = 1e-6, theta_max: float = 200.0,
               rtol: float = 1e-8, atol: float = 1e-10, method: str = "LSODA") -> SolveResult:
    """Integrate the flow (16) ``dc/dtheta = -gamma J^SRI(c) (K(c) - y_d)`` with SciPy.

    Stops when ``||e|| <= tol`` (status ``converged``) or at ``theta_max`` (``horizon``).
    ``iterations`` counts right-hand-side evaluations; ``errors`` holds ``||e||`` at the
    solver's steps.
    """
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    kappa = v.real("kappa", kappa, low=0.0, low_open=True)
    gamma = v.real("gamma", gamma, low=0.0, low_open=True)
    tol = v.real("tol", tol, low=0.0, low_open=True)
    theta_max = v.real("theta_max", theta_max, low=0.0, low_open=True)
    rtol = v.real("rtol", rtol, low=1e-13, high=1.0)
    atol = v.real("atol", atol, low=0.0, low_open=True)
    if not isinstance(method, str) or method not in FLOW_METHODS:
        raise ChoiceError("method", method, FLOW_METHODS)
    yd = problem.task(target)
    c_start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    kern = problem.kernels
    d = np.empty(problem.s)
    evals = [0]

    last = {"c": c_start.copy(), "theta": 0.0}
    history: list[float] = []

    class _NonFiniteError(Exception):
        """The model produced NaN or infinity: the flow cannot go on."""

    def rhs(_theta: float, c: NDArray[np.float64]) -> NDArray[np.float64]:
        evals[0] += 1
        if not np.all(np.isfinite(c)):
            raise _NonFiniteError
        y, J = problem.kinematics_and_jacobian(c)
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(J))):
            raise _NonFiniteError
        if not kern.direction(J, y - yd, problem.Minv, problem.euclid, 0, kappa, 0.0, d):
            raise _NonFiniteError
        return -gamma * d

    def reached(theta: float, c: NDArray[np.float64]) -> float:
        if not np.all(np.isfinite(c)):
            raise _NonFiniteError
        err_c = float(_enorm(problem.kinematics(c) - yd))
        if not math.isfinite(err_c):
            raise _NonFiniteError
        if theta >= last["theta"]:
            last["c"], last["theta"] = c.copy(), float(theta)
            history.append(err_c)
        # fire at half the tolerance so that the root finder's overshoot stays below tol
        return err_c - 0.5 * tol

    reached.terminal = True  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    try:
        sol = solve_ivp(rhs, (0.0, theta_max), c_start, method=method, rtol=rtol, atol=atol,
                        events=reached)
    except _NonFiniteError:
        sol = None
    if sol is None or not np.all(np.isfinite(sol.y)):
        # stopped where the model produced NaN or infinity; return the last finite point
        status = "non_finite"
        c = last["c"]
        theta_final = last["theta"]
        e = problem.kinematics(c) - yd
        err = float(_enorm(e))
        errs = np.array([*history, math.nan])
    else:
        c = sol.y[:, -1].copy()
        theta_final = float(sol.t[-1])
        e = problem.kinematics(c) - yd
        err = float(_enorm(e))
        if not np.isfinite(err):
            status = "non_finite"
        else:
            status = "converged" if err <= tol else "horizon"
        errs = np.array([_enorm(problem.kinematics(sol.y[:, i]) - yd)
                         for i in range(sol.y.shape[1])])
    msg = _MESSAGES[status].format(err=err, tol=tol, it=evals[0], div=0.0, theta=theta_final)
    settings = {"kappa": kappa, "gamma": gamma, "tol": tol, "theta_max": theta_max,
                "rtol": rtol, "atol": atol, "method": method, "theta_final": theta_final,
                "inverse": "sri", "flow": True}
    return SolveResult(status=status, c=c, iterations=evals[0], errors=errs, error=e, target=yd,
                       c0=c_start, settings=settings, time_s=time.perf_counter() - t0,
                       evaluations=evals[0], message=msg, problem=problem)


@dataclass(frozen=True)
class BatchResult:
    """Outcome of :func:`solve_many`: one row per problem instance."""

    status: NDArray[np.str_]
    iterations: NDArray[np.int64]
    final_error: NDArray[np.float64]
    c: NDArray[np.float64]
    evaluations: NDArray[np.int64]
    errors: NDArray[np.float64] | None
    settings: dict[str, Any]
    time_s: float

    @property
    def converged(self) -> NDArray[np.bool_]:
        return self.status == "converged"

    def __len__(self) -> int:
        return int(self.status.shape[0])


def solve_many(problem: Problem, targets: Any, c0s: Any = None, *, kappa: float | None = None,
               h: float = 0.1, tol: float = 1e-6, max_iter: int = 10_000, inverse: str = "sri",
               step: str = "fixed", h_max: float = 1.0, grow: float = 2.0, shrink: float = 0.5,
               h_min: float = 1e-8, div_bound: float | None = None, rcond: float = 1e-12,
               record: bool = False) -> BatchResult:
    """Many independent solves of one problem on all cores; row i equals ``solve`` of
    ``(targets[i], c0s[i])`` bit for bit. ``c0s`` may be one start for all, or None.

    With ``record=True`` the error histories come back as ``errors`` (P, max_iter+1), padded
    with NaN after each solve's end.
    """
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    st = _settings(kappa, h, tol, max_iter, inverse, step, h_max, grow, shrink, h_min,
                   div_bound, rcond, None)
    Y = v.real_array("targets", targets, f"an array of shape (P, {problem.r}) of real "
                     "numbers")
    if Y.ndim != 2 or Y.shape[1] != problem.r or Y.shape[0] < 1:
        raise ShapeError("targets", f"array of shape {Y.shape}",
                         f"shape (P, {problem.r}) with P >= 1")
    if not np.all(np.isfinite(Y)):
        raise NonFiniteError("targets", "array with NaN or infinity", "finite numbers")
    P = Y.shape[0]
    if record and P * (st.max_iter + 1) > 50_000_000:
        raise InvalidInputError("record", record, f"False for {P} solves of up to {st.max_iter} "
                                "iterations (the histories would exceed 400 MB)")
    if c0s is None:
        C = np.tile(problem.default_start(), (P, 1))
    else:
        C0 = v.real_array("c0s", c0s, f"an array of shape ({P}, {problem.s}) or "
                          f"({problem.s},) of real numbers")
        if C0.ndim == 1:
            C0 = np.tile(problem.config(C0, "c0s"), (P, 1))
        if C0.shape != (P, problem.s):
            raise ShapeError("c0s", f"array of shape {C0.shape}",
                             f"shape ({P}, {problem.s}) or ({problem.s},)")
        if not np.all(np.isfinite(C0)):
            raise NonFiniteError("c0s", "array with NaN or infinity", "finite numbers")
        C = np.ascontiguousarray(C0.copy())
    Y = np.ascontiguousarray(Y)
    err0 = np.array([_enorm(problem.kinematics(C[i]) - Y[i]) for i in range(P)]) \
        if st.div_bound is None else np.zeros(P)
    div = np.array([_div_bound(st, float(e0)) for e0 in err0])
    errors = np.full((P, st.max_iter + 1) if record else (P, 1), np.nan)
    statuses = np.zeros(P, dtype=np.int64)
    stats = np.zeros((P, 4))
    t0 = time.perf_counter()
    problem.kernels.solve_batch(
        C, Y, problem.q0, problem.prm, problem.tab1, problem.tab2, problem.tab4, problem.ht,
        problem.m, problem.b, problem.Minv, problem.euclid, check_inverse(st.inverse), st.kappa,
        st.h, st.tol, st.max_iter, div, st.step == "adaptive", st.h_max, st.grow, st.shrink,
        st.h_min, st.rcond, errors, record, statuses, stats)
    elapsed = time.perf_counter() - t0
    names = np.array(STATUSES, dtype=object)[statuses]
    # the final error exactly as solve computes it (and its re-check of convergence)
    final = np.empty(P)
    for i in range(P):
        ok = bool(np.all(np.isfinite(C[i])))
        y = problem.kinematics(C[i]) if ok else np.full(problem.r, np.nan)
        final[i] = float(_enorm(y - Y[i]))
        if names[i] == "converged" and not final[i] <= st.tol:
            names[i] = "max_iter"
    return BatchResult(status=names.astype(str), iterations=stats[:, 1].astype(np.int64),
                       final_error=final, c=C,
                       evaluations=stats[:, 2].astype(np.int64),
                       errors=errors if record else None,
                       settings=st.as_dict(), time_s=elapsed)

