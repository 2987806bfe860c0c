"""The constrained singularity-robust step: eq. (12) minimised under the linearised constraints.

The paper's step (17) is the minimiser of the performance index (12), in coefficients

    dc = argmin  kappa ||dc||_M^2 + ||J dc + h e||^2,

whose closed form is ``-h J^SRI e`` (eq. 13). With constraints ``g(c) <= 0`` along the motion
(:mod:`endoik.constraints`), each iteration minimises the same index subject to the constraints
linearised at the check grid, ``g(c) + dg/dc dc <= -margin``: a small quadratic programme in
``s`` unknowns, solved by DAQP through ``qpsolvers``. Only rows that the unconstrained step
would violate, or that lie near their bound, enter the QP; rows the QP solution then violates
are added and it is solved again, so the answer is the QP over every row.

With a :class:`~endoik.objectives.MinNorm` objective the step is, once the task Jacobian is
regular enough, ``dc = argmin ||dc + a (c - c_ref)||_W^2`` subject to ``J dc = -h e`` and the
constraints: without constraints ``-a P_N (c - c_ref) - h J^+ e`` (``P_N`` the W-orthogonal
projector onto the null space of J, ``J^+`` the W-weighted pseudo-inverse), whose fixed points
are exactly the KKT points of ``min ||c - c_ref||_W^2`` s.t. ``K(c) = y_d``, ``g(c) <= 0``.

A solve that cannot meet the constraints ends with status ``infeasible`` and names the
binding constraints; ``converged`` is returned only when ``||K(c) - y_d|| <= tol`` and every
constraint holds on the check grid (a certified bound between samples for controls).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _validate as v
from .constraints import BoundConstraints, Constraint, Rows, bind, resolve
from .errors import ChoiceError, InvalidInputError, InvalidTypeError
from .objectives import BoundMinNorm, MinNorm
from .solve import SolveResult

__all__ = ["ConstrainedResult", "solve_constrained"]

Array = NDArray[np.float64]
INVERSE_NAMES = ("sri", "pinv", "transpose")
#: A constraint component counts as active (binding) within this distance of its bound.
ACTIVE_TOL = 1e-4


def _status(name: str) -> Any:
    """The status ``name`` as ``endoik.Status`` where it exists, else the string."""
    try:
        from .status import Status  # type: ignore[import-not-found]
    except ImportError:
        return name
    return Status(name)


@dataclass(frozen=True)
class ConstrainedResult(SolveResult):
    """A :class:`~endoik.SolveResult` with the constraints' account: ``binding`` (labels of
    the constraints active at the returned ``c``, or those that stopped the solve) and
    ``report``, one entry per constraint component: its label, the largest value of ``g``
    along the motion (``<= 0`` holds; for controls a bound valid between samples), where it
    occurs, and whether the component is active."""

    binding: tuple[str, ...] = ()
    report: tuple[dict[str, Any], ...] = ()
    objective_value: float | None = None


# --------------------------------------------------------------------------------------------
# strategies (strings, or the strategy objects of endoik.strategies)
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Settings:
    inverse: str
    kappa: float
    rcond: float
    adaptive: bool
    h: float
    h_max: float
    grow: float
    shrink: float
    h_min: float
    tol: float
    ctol: float
    max_iter: int
    factor: int
    window: int
    stall_rtol: float
    time_limit: float | None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _inverse(inverse: Any, kappa: float | None) -> tuple[str, float, float]:
    """``(name, kappa, rcond)`` from a name or a strategy object (SRI, PseudoInverse,
    Transpose)."""
    rcond = 1e-12
    if isinstance(inverse, str):
        if inverse not in INVERSE_NAMES:
            raise ChoiceError("inverse", inverse, INVERSE_NAMES)
        name = inverse
    else:
        cls = type(inverse).__name__
        table = {"SRI": "sri", "PseudoInverse": "pinv", "Transpose": "transpose"}
        if cls not in table:
            raise InvalidTypeError("inverse", inverse, "'sri', 'pinv', 'transpose' or an "
                                   "endoik inverse (SRI, PseudoInverse, Transpose)")
        name = table[cls]
        if name == "sri":
            if kappa is not None:
                raise InvalidInputError("kappa", kappa, "None when inverse=SRI(kappa) is given")
            kappa = float(inverse.kappa)
        if name == "pinv":
            rcond = float(getattr(inverse, "rcond", rcond))
    if name == "sri":
        kappa = 0.5 if kappa is None else v.real("kappa", kappa, low=0.0, low_open=True)
    elif kappa not in (None, 0, 0.0):
        raise InvalidInputError("kappa", kappa, f"None with inverse={name!r}")
    else:
        kappa = 0.0
    return name, float(kappa), rcond


def _step(step: Any, h: float | None) -> tuple[bool, float, float, float, float, float]:
    """``(adaptive, h, h_max, grow, shrink, h_min)`` from a name or a step object."""
    if isinstance(step, str):
        if step not in ("fixed", "adaptive"):
            raise ChoiceError("step", step, ("fixed", "adaptive"))
        adaptive = step == "adaptive"
        h_val = 0.1 if h is None else h
        out = (adaptive, h_val, 1.0, 2.0, 0.5, 1e-8)
    else:
        cls = type(step).__name__
        if cls == "FixedStep":
            out = (False, float(step.h), 1.0, 2.0, 0.5, 1e-8)
        elif cls == "AdaptiveStep":
            out = (True, float(step.h0), float(step.h_max), float(step.grow),
                   float(step.shrink), float(step.h_min))
        else:
            raise InvalidTypeError("step", step, "'fixed', 'adaptive' or an endoik step "
                                   "(FixedStep, AdaptiveStep)")
        if h is not None:
            raise InvalidInputError("h", h, "None when a step object is given")
    adaptive, hv, h_max, grow, shrink, h_min = out
    hv = v.real("h", hv, low=0.0, low_open=True)
    return adaptive, hv, v.real("h_max", h_max, low=0.0, low_open=True), \
        v.real("grow", grow, low=1.0), \
        v.real("shrink", shrink, low=0.0, high=1.0, low_open=True, high_open=True), \
        v.real("h_min", h_min, low=0.0, low_open=True)


# --------------------------------------------------------------------------------------------
# the step
# --------------------------------------------------------------------------------------------
@dataclass
class _Step:
    dc: Array
    mode: str  # "free", "qp", "task-equality", "elastic"
    active: NDArray[np.int64]  # row indices with a positive multiplier
    slack: float  # the uniform relaxation needed by the linearised constraints (0: none)
    pred: float  # ||e|| - ||e + J dc / h||: the predicted decrease of the task error
    pred_free: float  # the same for the unconstrained step


def _qp(H: Array, f: Array, G: Array | None, hb: Array | None, A: Array | None = None,
        b: Array | None = None) -> tuple[Array | None, Array]:
    """``min x'Hx/2 + f'x`` s.t. ``G x <= hb``, ``A x = b`` by DAQP (qpsolvers); returns the
    minimiser (None when infeasible) and the inequality multipliers."""
    from qpsolvers import Problem as QProblem
    from qpsolvers import solve_problem

    H = 0.5 * (H + H.T)
    sol = solve_problem(QProblem(H, f, G, hb, A, b), solver="daqp", primal_tol=1e-10,
                        iter_limit=2000)
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        return None, np.zeros(0 if G is None else G.shape[0])
    z = sol.z if sol.z is not None else np.zeros(0 if G is None else G.shape[0])
    return np.asarray(sol.x, dtype=np.float64), np.asarray(z, dtype=np.float64)


class _Stepper:
    """Builds and solves the step's QP for one problem, inverse and objective."""

    def __init__(self, problem: Any, st: _Settings, obj: BoundMinNorm | None) -> None:
        self.M = np.asarray(problem.M, dtype=np.float64)
        self.Minv = np.asarray(problem.Minv, dtype=np.float64)
        self.st = st
        self.obj = obj
        if obj is not None:
            self.W = obj.W
            self.Winv = np.linalg.inv(obj.W)

    # the unconstrained steps, in closed form
    def _sri(self, J: Array, rhs: Array, kappa: float) -> Array:
        """``M^-1 J' (kappa I + J M^-1 J')^-1 rhs`` (kappa = 0: the pseudo-inverse)."""
        JMi = J @ self.Minv
        D = JMi @ J.T + kappa * np.eye(J.shape[0])
        return JMi.T @ np.linalg.lstsq(D, rhs, rcond=None)[0] if kappa == 0.0 else \
            JMi.T @ np.linalg.solve(D, rhs)

    def _soft(self, J: Array, e: Array, h: float, pull: Array | None) -> tuple[Array, Array,
                                                                               Array]:
        """Free step and QP data ``(dc, H, f)`` of ``kappa ||dc - pull||_M^2 + ||J dc + h e||^2``
        (the transpose: ``||dc - pull + h M^-1 J' e||_M^2``)."""
        st = self.st
        d0 = np.zeros(J.shape[1]) if pull is None else pull
        if st.inverse == "transpose":
            dc = d0 - h * (self.Minv @ (J.T @ e))
            H = 2.0 * self.M
            f = -2.0 * (self.M @ dc)
            return dc, H, f
        kappa = st.kappa
        if st.inverse == "pinv":
            kappa = 0.0
        dc = d0 - self._sri(J, J @ d0 + h * e, kappa)
        kq = kappa if kappa > 0 else 1e-10 * max(1.0, float(np.trace(J.T @ J)))
        H = 2.0 * (kq * self.M + J.T @ J)
        f = 2.0 * (h * (J.T @ e) - kq * (self.M @ d0))
        return dc, H, f

    def _equality(self, J: Array, e: Array, h: float, c: Array) -> tuple[Array, Array, Array]:
        """Free step and QP data of ``||dc + a (c - c_ref)||_W^2`` s.t. ``J dc = -h e``
        (``a`` the objective's rate, scaled down with an adaptive step's h)."""
        assert self.obj is not None
        z = c - self.obj.ref
        d0 = -self.rate(h) * z
        JWi = J @ self.Winv
        D = JWi @ J.T
        dc = d0 - JWi.T @ np.linalg.solve(D, J @ d0 + h * e)
        H = 2.0 * self.W
        f = -2.0 * (self.W @ d0)
        return dc, H, f

    def rate(self, h: float) -> float:
        """The objective's fraction per step: ``MinNorm.rate`` (or ``min(h0, 1)``) scaled
        down with an adaptive step's h."""
        assert self.obj is not None
        a = self.obj.spec.rate if self.obj.spec.rate is not None else min(self.st.h, 1.0)
        return a * min(1.0, h / self.st.h)

    def _regular(self, J: Array, err: float) -> bool:
        """Whether the task may be an equality of the step: the smallest eigenvalue of
        ``J W^-1 J'`` at least ``kappa ||e|| / (1 + ||e||)`` (robust far away, exact near)."""
        w = np.linalg.eigvalsh(J @ self.Winv @ J.T)
        floor = max(self.st.kappa, 1e-3) * err / (1.0 + err)
        return bool(w[0] > max(floor, 1e-12 * max(1.0, w[-1])))

    def step(self, c: Array, J: Array, e: Array, h: float, rows_for: Any) -> _Step:
        """The step at ``c``; ``rows_for(radius)`` gives the constraint rows that a step of
        that length could violate (None without constraints)."""
        err = float(np.linalg.norm(e))
        modes: list[str] = []
        if self.obj is not None and self._regular(J, err):
            modes.append("task-equality")
        modes.append("soft")
        pred_free = 0.0
        rows: Rows | None = None
        for mode in modes:
            if mode == "task-equality":
                dc, H, f = self._equality(J, e, h, c)
                A, b = J, -h * e
            else:
                # the task cannot be an equality of the step here: the plain SRI step (a pull
                # toward c_ref would compete with the task and stop it short of the target)
                dc, H, f = self._soft(J, e, h, None)
                A = b = None
            if not pred_free:
                pred_free = _pred(J, e, dc, h, err)
            out, rows = self._constrained(dc, H, f, A, b, rows_for, J, e, h, err, mode)
            if out is not None:
                out.pred_free = pred_free
                return out
        assert rows is not None
        return self._elastic(c, J, e, h, rows, err, pred_free)

    def _constrained(self, dc: Array, H: Array, f: Array, A: Array | None, b: Array | None,
                     rows_for: Any, J: Array, e: Array, h: float, err: float,
                     mode: str) -> tuple[_Step | None, Rows | None]:
        """The free step if it keeps every linearised row, else the QP over the rows (None
        when the QP is infeasible), and the rows used."""
        none = np.zeros(0, np.int64)
        name = "free" if mode == "soft" else mode
        if rows_for is None:
            return _Step(dc, name, none, 0.0, _pred(J, e, dc, h, err), 0.0), None
        radius = 2.0 * float(np.linalg.norm(dc)) + 1e-9
        rows = rows_for(radius)
        if rows.g.size == 0:
            return _Step(dc, name, none, 0.0, _pred(J, e, dc, h, err), 0.0), rows
        Gn, rhs = _normalised(rows)
        viol = Gn @ dc - rhs
        if not np.any(viol > 1e-12):
            return _Step(dc, name, none, 0.0, _pred(J, e, dc, h, err), 0.0), rows
        work = np.nonzero((viol > 1e-12) | (rhs < 1e-9 + 1e-3 * radius))[0]
        for _ in range(20):
            x, z = _qp(H, f, Gn[work], rhs[work], A, b)
            if x is None:
                return None, rows
            step_len = float(np.linalg.norm(x))
            if step_len > radius:
                # the rows kept so far cover steps up to ``radius``: fetch those of a longer one
                keep = {(int(k), float(t)) for k, t in zip(rows.comp[work], rows.t[work],
                                                           strict=True)}
                radius = 2.0 * step_len
                rows = rows_for(radius)
                Gn, rhs = _normalised(rows)
                work = np.array([i for i, kt in enumerate(zip(rows.comp.tolist(),
                                                              rows.t.tolist(), strict=True))
                                 if (kt[0], kt[1]) in keep], dtype=np.int64)
            viol = Gn @ x - rhs
            extra = np.setdiff1d(np.nonzero(viol > 1e-9)[0], work)
            if extra.size == 0 and step_len <= radius:
                zmax = float(np.max(np.abs(z), initial=0.0))
                active = work[z > 1e-9 * max(1.0, zmax)] if z.size == work.size else none
                return _Step(x, "qp" if mode == "soft" else mode, active, 0.0,
                             _pred(J, e, x, h, err), 0.0), rows
            work = np.union1d(work, extra)
        return None, rows

    def _elastic(self, c: Array, J: Array, e: Array, h: float, rows: Rows, err: float,
                 pred_free: float) -> _Step:
        """No step keeps every linearised row: first the least uniform relaxation ``t`` of the
        rows that any step allows, then the soft step under the rows relaxed by ``t``."""
        Gn, rhs = _normalised(rows)
        s = J.shape[1]
        work = np.arange(rhs.size) if rhs.size <= 4000 else np.argsort(rhs)[:4000]
        # phase one: min t^2 + eps ||dc||_M^2 s.t. Gn dc - t <= rhs, -t <= 0
        H1 = np.zeros((s + 1, s + 1))
        H1[:s, :s] = 2e-8 * self.M
        H1[s, s] = 2.0
        G1 = np.hstack([Gn[work], -np.ones((work.size, 1))])
        G1 = np.vstack([G1, np.concatenate([np.zeros(s), [-1.0]])])
        h1 = np.concatenate([rhs[work], [0.0]])
        x1, _ = _qp(H1, np.zeros(s + 1), G1, h1)
        t = float(x1[s]) if x1 is not None else float(np.max(-rhs))
        t = max(t, 0.0)
        norms = np.linalg.norm(rows.G, axis=1)
        relaxed = Rows(rows.g - (t * (1.0 + 1e-6) + 1e-12) * np.where(norms > 0, norms, 1.0),
                       rows.G, rows.margin, rows.comp, rows.t)
        dc, H, f = self._soft(J, e, h, None)
        out, _ = self._constrained(dc, H, f, None, None, lambda radius: relaxed, J, e, h, err,
                                   "soft")
        if out is None:
            dx = x1[:s] if x1 is not None else np.zeros(s)
            out = _Step(dx, "elastic", np.zeros(0, np.int64), t, _pred(J, e, dx, h, err), 0.0)
        out.mode = "elastic"
        out.slack = t
        out.pred_free = pred_free
        if out.active.size == 0:
            out.active = np.nonzero(Gn @ out.dc - rhs > -1e-9 - t)[0]
        return out


def _normalised(rows: Rows) -> tuple[Array, Array]:
    """Rows ``G dc <= -(g + margin)`` scaled to unit gradient (rows without a gradient keep
    ``0 dc <= -(g + margin)``)."""
    norms = np.linalg.norm(rows.G, axis=1)
    scale = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
    return rows.G * scale[:, None], -(rows.g + rows.margin) * scale


def _pred(J: Array, e: Array, dc: Array, h: float, err: float) -> float:
    """Predicted decrease of ``||e||`` by a step scaled back to ``h = 1``."""
    return err - float(np.linalg.norm(e + J @ dc / h))


# --------------------------------------------------------------------------------------------
# the solve
# --------------------------------------------------------------------------------------------
_MESSAGES = {
    "converged": "converged: ||e|| = {err:.3g} <= tol = {tol:g} after {it} iterations; every "
                 "constraint holds along the motion (checked on a grid {factor}x finer than "
                 "the RK4 grid){extra}",
    "infeasible": "infeasible: the constraints cannot all hold{why}; binding: {names}; relax "
                  "them, move the target or start elsewhere",
    "max_iter": "iteration limit reached ({it} iterations, ||e|| = {err:.3g}){extra}; raise "
                "`max_iter` or `h`",
    "stalled": "stalled: ||e|| = {err:.3g} stopped decreasing at iteration {it} although the "
               "constraints do not block the step (steps too long for the model's curvature, a "
               "local minimum of the error or a singular configuration){extra}; lower `h`, use "
               "step='adaptive' or start elsewhere",
    "non_finite": "non-finite: the model produced NaN or infinity at iteration {it}; check the "
                  "model's domain",
    "step_underflow": "no step size reduced ||e|| = {err:.3g} at iteration {it} (step fell "
                      "below h_min)",
    "time_limit": "wall-time limit reached after {it} iterations (||e|| = {err:.3g}); raise "
                  "`time_limit`",
    "discretisation": "the RK4 grid is too coarse: on a grid {factor}x finer the motion ends "
                      "{fine:.3g} from the target (tol = {tol:g}); raise `steps`",
}


def _summary(bc: BoundConstraints, comps: Sequence[int], rows: Rows | None,
             active_rows: Array | None = None) -> list[str]:
    """Labels of ``comps`` with the time span of their active rows."""
    out = []
    for comp in sorted(set(int(k) for k in comps)):
        label = bc.labels[comp]
        if rows is not None and active_rows is not None and active_rows.size:
            ts = rows.t[active_rows][rows.comp[active_rows] == comp]
            ts = ts[np.isfinite(ts)]
            if ts.size:
                lo, hi = float(ts.min()), float(ts.max())
                label += f" (at t = {lo:.4g})" if hi - lo < 1e-12 else \
                    f" (at t in [{lo:.4g}, {hi:.4g}])"
        out.append(label)
    return out


def solve_constrained(problem: Any, target: Any, c0: Any = None, *,
                      constraints: Sequence[Constraint] | None = None,
                      objective: MinNorm | None = None, inverse: Any = "sri",
                      step: Any = "fixed", tol: float = 1e-6, max_iter: int = 10_000,
                      kappa: float | None = None, h: float | None = None, ctol: float = 1e-9,
                      factor: int = 10, window: int = 30, stall_rtol: float = 1e-5,
                      time_limit: float | None = None) -> ConstrainedResult:
    """Iteration (17) with each step the minimiser of (12) under the linearised constraints.

    Parameters
    ----------
    problem, target, c0
        As for :func:`endoik.solve` (``c0`` None: ``problem.default_start()``).
    constraints
        A list of :class:`~endoik.constraints.JointLimits`, ``ControlBounds``,
        ``StateBounds``, ``Obstacle``; None takes ``problem.constraints`` where the problem
        carries them.
    objective
        None (any solution: the constrained SRI iteration) or
        :class:`~endoik.objectives.MinNorm` (the solution nearest to ``c_ref``).
    inverse, step, kappa, h
        ``"sri"`` (``kappa``, default 0.5), ``"pinv"`` or ``"transpose"``, or the strategy
        objects ``SRI``, ``PseudoInverse``, ``Transpose``; ``"fixed"`` (``h``, default 0.1) or
        ``"adaptive"``, or ``FixedStep``, ``AdaptiveStep``.
    tol, max_iter, time_limit
        ``||K(c) - y_d|| <= tol`` ends the solve (with the objective's optimality too).
    ctol
        Largest accepted value of any constraint ``g <= 0`` along the motion.
    factor
        The motion is checked on a grid ``factor`` (>= 10 recommended) times finer than
        the RK4 grid.
    window, stall_rtol
        ``infeasible`` (or ``stalled`` with no constraint binding) when ``||e||`` fell by less
        than ``stall_rtol ||e||`` over the last ``window`` iterations.

    Returns
    -------
    ConstrainedResult
        ``status`` ``converged`` only when the target is reached within ``tol`` and every
        constraint holds along the motion; ``infeasible`` names the binding constraints in
        ``binding`` and ``message``.
    """
    from .problem import Problem

    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    inv, kap, rcond = _inverse(inverse, kappa)
    adaptive, h0, h_max, grow, shrink, h_min = _step(step, h)
    st = _Settings(
        inverse=inv, kappa=kap, rcond=rcond, adaptive=adaptive, h=h0, h_max=h_max, grow=grow,
        shrink=shrink, h_min=h_min, tol=v.real("tol", tol, low=0.0, low_open=True),
        ctol=v.real("ctol", ctol, low=0.0), max_iter=v.integer("max_iter", max_iter, low=0,
                                                              high=10_000_000),
        factor=v.integer("factor", factor, low=1, high=1000),
        window=v.integer("window", window, low=2, high=1_000_000),
        stall_rtol=v.real("stall_rtol", stall_rtol, low=0.0),
        time_limit=None if time_limit is None else v.real("time_limit", time_limit, low=0.0,
                                                          low_open=True))
    if objective is not None and not isinstance(objective, MinNorm):
        raise InvalidTypeError("objective", objective, "None or endoik.MinNorm(...)")
    if constraints is None:
        constraints = tuple(getattr(problem, "constraints", ()) or ())
    bc = bind(problem, resolve(list(constraints) if not isinstance(constraints, Constraint)
                               else [constraints], problem.model), factor=st.factor)
    obj = objective.bind(problem) if objective is not None else None
    opt_tol = st.tol if obj is None or obj.spec.tol is None else obj.spec.tol
    target_fn = getattr(problem, "target", None)
    yd = target_fn(target) if callable(target_fn) else problem.task(target)
    c_start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    stepper = _Stepper(problem, st, obj)

    t0 = time.perf_counter()
    c = c_start.copy()
    hk = st.h
    hist: list[float] = []
    evals = 0
    status = ""
    binding: list[str] = []
    why = ""
    rows: Rows | None = None
    last: _Step | None = None
    slack_run = 0
    blocked: list[bool] = []
    it = 0
    y, J = problem.kinematics_and_jacobian(c)
    evals += 1
    while True:
        e = y - yd
        err = _norm(e)
        hist.append(err)
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(J)) and math.isfinite(err)):
            status = "non_finite"
            break
        rows = bc.rows(c, 0.0) if len(bc) else None
        if rows is not None and not np.all(np.isfinite(rows.g)):
            status = "non_finite"
            break
        fixed = _fixed_violations(rows, st.ctol)
        if fixed.size:
            status = "infeasible"
            why = " (no choice of c changes them: the start posture q0 violates them)"
            binding = _summary(bc, rows.comp[fixed], rows, fixed)  # type: ignore[union-attr]
            break
        rows_for = _RowsAt(bc, c) if len(bc) else None
        last = stepper.step(c, J, e, hk, rows_for)
        if rows_for is not None:
            rows = rows_for.last
        opt = float(np.sqrt(max(last.dc @ (obj.W @ last.dc), 0.0))) / stepper.rate(hk) \
            if obj is not None else 0.0
        if obj is not None and last.mode != "task-equality":
            opt = math.inf
        near = rows is None or float(np.max(rows.g, initial=-math.inf)) <= st.ctol
        if err <= st.tol and opt <= opt_tol and near and last.slack <= st.ctol:
            vals, _ = bc.check(c)
            if np.all(vals <= st.ctol):
                status = "converged"
                break
        if it >= st.max_iter:
            status = "max_iter"
            break
        if st.time_limit is not None and time.perf_counter() - t0 > st.time_limit:
            status = "time_limit"
            break
        slack_run = slack_run + 1 if last.slack > st.ctol else 0
        if slack_run >= st.window:
            status = "infeasible"
            why = (f" (the linearised constraints needed a relaxation of {last.slack:.3g} for "
                   f"{slack_run} iterations)")
            break
        blocked.append(last.slack > st.ctol or last.pred <= 0.01 * max(last.pred_free, 0.0))
        stuck = len(hist) > st.window and err > st.tol and \
            hist[-st.window - 1] - err <= st.stall_rtol * max(err, 1e-300)
        if stuck:
            if all(blocked[-5:]) and (last.active.size or last.slack > st.ctol):
                status = "infeasible"
                why = (f" with the target reached: ||e|| = {err:.3g} stopped decreasing above "
                       f"tol = {st.tol:g} while the constraints block every step that would "
                       "lower it (a minimum of ||e|| within the constraints, from this start)")
            else:
                status = "stalled"
            break
        # take the step (the adaptive step halves h until ||e|| falls)
        while True:
            ct = c + last.dc
            yt, Jt = problem.kinematics_and_jacobian(ct)
            evals += 1
            errt = _norm(yt - yd)
            step_blocked = last.slack > st.ctol or last.pred <= 0.01 * max(last.pred_free, 0.0)
            if not st.adaptive or (math.isfinite(errt) and (
                    errt < err or step_blocked or (obj is not None and errt <= 2.0 * st.tol))):
                break
            hk *= st.shrink
            if hk < st.h_min:
                status = "step_underflow"
                break
            last = stepper.step(c, J, e, hk, rows_for)
            if rows_for is not None:
                rows = rows_for.last
        if status:
            break
        c, y, J = ct, yt, Jt
        it += 1
        if st.adaptive:
            hk = min(hk * st.grow, st.h_max)

    elapsed = time.perf_counter() - t0
    e = y - yd
    err = _norm(e)
    vals, ats = bc.check(c) if len(bc) and np.all(np.isfinite(c)) else (np.zeros(0),
                                                                         np.zeros(0))
    active_comps = [] if last is None or rows is None else list(rows.comp[last.active])
    near = [k for k in range(len(vals)) if vals[k] > -ACTIVE_TOL]
    if status == "converged":
        binding = _summary(bc, sorted(set(active_comps) | set(near)), rows,
                           last.active if last else None)
        fine_err = _fine_error(bc, problem, c, yd)
        if fine_err is not None and fine_err > st.tol:
            status = "discretisation"
    elif status == "infeasible" and not binding:
        comps = active_comps or near
        binding = _summary(bc, comps, rows, last.active if last else None)
    report = tuple({"label": bc.labels[k], "constraint": bc.owner[k], "max": float(vals[k]),
                    "at": None if not math.isfinite(ats[k]) else float(ats[k]),
                    "active": bool(vals[k] > -ACTIVE_TOL)} for k in range(len(vals)))
    violated = [bc.labels[k] for k in range(len(vals)) if vals[k] > st.ctol]
    extra = ""
    if status == "converged" and binding:
        extra = "; active: " + "; ".join(binding)
    elif violated:
        extra = "; violated: " + "; ".join(violated)
    msg = _MESSAGES[status].format(err=err, tol=st.tol, it=it, factor=st.factor, extra=extra,
                                   names="; ".join(binding) or "(none identified)", why=why,
                                   fine=_fine_error(bc, problem, c, yd) or 0.0)
    settings = st.as_dict() | {"h_final": hk, "constraints": bc.describe(),
                               "objective": None if objective is None else objective.describe(),
                               "kappa": st.kappa, "step": "adaptive" if st.adaptive else "fixed"}
    return _result(problem, status=status, c=c, iterations=it, history=np.array(hist), e=e,
                   yd=yd, c0=c_start, settings=settings, elapsed=elapsed, evals=evals,
                   message=msg, binding=tuple(binding), report=report,
                   objective_value=None if obj is None else obj.value(c))


class _RowsAt:
    """``rows_for(radius)`` at one ``c``: the rows of ``bc`` a step of that length could
    violate, remembering the widest set fetched (``last``)."""

    def __init__(self, bc: BoundConstraints, c: Array) -> None:
        self.bc, self.c = bc, c
        self.radius = -1.0
        self.last: Rows | None = None

    def __call__(self, radius: float) -> Rows:
        if self.last is None or radius > self.radius:
            self.radius = radius
            self.last = self.bc.rows(self.c, radius)
        return self.last


def _norm(e: Array) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(e))


def _fixed_violations(rows: Rows | None, ctol: float) -> Array:
    """Rows violated that no step can change (zero gradient, e.g. at t = 0)."""
    if rows is None or rows.g.size == 0:
        return np.zeros(0, np.int64)
    still = np.all(rows.G == 0.0, axis=1)
    return np.nonzero(still & (rows.g > ctol))[0]


def _fine_error(bc: BoundConstraints, problem: Any, c: Array, yd: Array) -> float | None:
    """``||K(c) - y_d||`` of the motion on the check grid (None without a platform)."""
    if problem.n == 0 or bc.factor == 1 or not np.all(np.isfinite(c)):
        return None
    return _norm(bc.fine.kinematics(c) - yd)


def _result(problem: Any, *, status: str, c: Array, iterations: int, history: Array, e: Array,
            yd: Array, c0: Array, settings: dict[str, Any], elapsed: float, evals: int,
            message: str, binding: tuple[str, ...], report: tuple[dict[str, Any], ...],
            objective_value: float | None) -> ConstrainedResult:
    """A :class:`ConstrainedResult` filled by field name (so that it follows SolveResult)."""
    values: dict[str, Any] = {
        "status": _status(status), "c": c, "iterations": iterations, "errors": history,
        "error_norms": history, "error": e, "target": yd, "c0": c0, "settings": settings,
        "time_s": elapsed, "evaluations": evals, "message": message, "problem": problem,
        "binding": binding, "report": report, "objective_value": objective_value,
        "discretisation_error": None,
    }
    names = {f.name for f in fields(ConstrainedResult) if f.init}
    return ConstrainedResult(**{k: values.get(k) for k in names})
