"""The constrained singularity-robust step: eq. (12) minimised under the linearised constraints.

The paper's step (17) is the minimiser of the performance index (12), in coefficients

    dc = argmin  kappa ||dc||_M^2 + ||J dc + h e||^2,

whose closed form is ``-h J^SRI e`` (eq. 13). With constraints ``g(c) <= 0`` along the motion
(:mod:`endoik.constraints`), each iteration minimises the same index subject to the constraints
linearised at the check grid, ``g(c) + dg/dc dc <= -margin``: a small quadratic programme in
``s`` unknowns, solved by DAQP through ``qpsolvers``. Only rows that the unconstrained step
would violate, or that lie near their bound, enter the QP; rows the QP solution then violates
are added and it is solved again, so the answer is the QP over every row.

With a :class:`~endoik.solve.objectives.MinNorm` objective the step is, once the task Jacobian is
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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.constraints import BoundConstraints, Constraint, Rows, bind, resolve
from endoik.errors import InvalidTypeError
from endoik.solve.objectives import BoundMinNorm, MinNorm
from endoik.solve.result import Settings, SolveResult
from endoik.status import Status

__all__ = ["ACTIVE_TOL", "ConstrainedResult", "solve_constrained"]

Array = NDArray[np.float64]
#: A constraint component counts as active (binding) within this distance of its bound.
ACTIVE_TOL = 1e-4


@dataclass(frozen=True, repr=False)
class ConstrainedResult(SolveResult):
    """A :class:`~endoik.SolveResult` with the constraints' account.

    Attributes
    ----------
    binding : tuple of str
        Labels of the constraint components active at the returned ``c`` (within
        :data:`ACTIVE_TOL`), or of those that stopped the solve (status ``infeasible``), with
        the times where they bind.
    report : tuple of dict
        One entry per constraint component: ``label``, ``constraint`` (index in the list),
        ``max`` (the largest value of ``g`` along the motion; ``<= 0`` holds; for controls a
        bound valid between samples), ``at`` (its time) and ``active``.
    objective_value : float or None
        ``||c - c_ref||_W^2`` at ``c`` for a :class:`~endoik.solve.objectives.MinNorm` objective.
    """

    binding: tuple[str, ...] = ()
    report: tuple[dict[str, Any], ...] = field(default=(), compare=False)
    objective_value: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """:meth:`SolveResult.to_dict` with ``binding``, ``report`` and ``objective_value``."""
        out = super().to_dict()
        out["binding"] = list(self.binding)
        out["report"] = [dict(entry) for entry in self.report]
        out["objective_value"] = self.objective_value
        return out


@dataclass(frozen=True)
class _Opts:
    """The numbers the constrained iteration runs on (from :class:`~endoik.Settings`)."""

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
    div_bound: float | None = None


def _opts(st: Settings, *, ctol: float, factor: int, window: int,
          stall_rtol: float) -> _Opts:
    h_max, grow, shrink, h_min = st.step.engine()
    return _Opts(inverse=st.inverse.name, kappa=float(st.inverse.kappa),
                 rcond=float(st.inverse.rcond), adaptive=bool(st.step.adaptive),
                 h=float(st.step.h0), h_max=h_max, grow=grow, shrink=shrink, h_min=h_min,
                 tol=st.tol, ctol=v.real("ctol", ctol, low=0.0),
                 max_iter=st.max_iter, factor=v.integer("factor", factor, low=1, high=1000),
                 window=v.integer("window", window, low=2, high=1_000_000),
                 stall_rtol=v.real("stall_rtol", stall_rtol, low=0.0),
                 time_limit=st.time_limit, div_bound=st.div_bound)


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

    def __init__(self, problem: Any, st: _Opts, obj: BoundMinNorm | None) -> None:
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
                A, b = None, None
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


#: A KKT residual ``||J' e + G_a' mu||`` at most this times ``||J|| ||e||`` is stationary.
KKT_TOL = 1e-3
#: How often a stall that is no KKT point is followed by a smaller step or an escape.
UNSTICK = 8


def _kkt_direction(J: Array, e: Array, rows: Rows | None) -> tuple[str, Array | None]:
    """Whether ``c`` is a KKT point of ``min ||e||^2 / 2`` under the rows near their bound
    (``g > -ACTIVE_TOL``): ``J' e + G_a' mu = 0`` with ``mu >= 0`` (SciPy's NNLS), to
    :data:`KKT_TOL` relative to ``||J|| ||e||``. ``"boundary"`` where a multiplier is
    positive (a local minimum on the constraints' boundary), ``"interior"`` where none is
    needed (a stationary point of ``||e||`` itself), ``"none"`` where it is not stationary;
    with, for ``"none"``, the residual ``-(J' e + G_a' mu)``, a direction that lowers
    ``||e||`` and keeps the active rows (NNLS's optimality: ``G_a r <= 0``)."""
    from scipy.optimize import nnls

    grad = J.T @ e
    scale = float(np.linalg.norm(J)) * float(np.linalg.norm(e))
    if not (scale > 0.0 and np.all(np.isfinite(grad))):
        return "none", None
    if float(np.linalg.norm(grad)) <= KKT_TOL * scale:
        return "interior", None
    act = np.zeros(0, np.int64) if rows is None or rows.g.size == 0 else \
        np.nonzero(rows.g > -ACTIVE_TOL)[0]
    G = rows.G[act] if rows is not None and act.size else np.zeros((0, grad.size))
    norms = np.linalg.norm(G, axis=1)
    keep = norms > 0
    if not np.any(keep):
        return "none", -grad
    A = (G[keep] / norms[keep, None]).T
    mu, resid = nnls(A, -grad, maxiter=50 * A.shape[1])
    if resid <= KKT_TOL * scale and np.any(mu > 0):
        return "boundary", None
    return "none", -(grad + A @ mu)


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
def _summary(bc: BoundConstraints, comps: Sequence[int] | NDArray[np.int64], rows: Rows | None,
             active_rows: NDArray[np.int64] | None = None) -> list[str]:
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
                      objective: MinNorm | None = None, settings: Settings | None = None,
                      inverse: Any = None, step: Any = None, tol: float = 1e-6,
                      max_iter: int = 10_000, time_limit: float | None = None,
                      verify: bool = True, max_refinements: int = 4,
                      kappa: float | None = None, h: float | None = None,
                      rcond: float | None = None, ctol: float = 1e-9, factor: int = 10,
                      window: int = 30, stall_rtol: float = 1e-5,
                      **adaptive: Any) -> ConstrainedResult:
    """Iteration (17) with each step the minimiser of (12) under the linearised constraints.

    Parameters
    ----------
    problem, target, c0
        As for :func:`endoik.solve` (``c0`` None: ``problem.default_start()``).
    constraints : sequence, optional
        :class:`~endoik.JointLimits`, :class:`~endoik.ControlBounds`,
        :class:`~endoik.StateBounds`, :class:`~endoik.Obstacle`; None takes
        ``problem.constraints``.
    objective : MinNorm, optional
        None (any solution: the constrained SRI iteration) or :class:`~endoik.MinNorm` (the
        solution nearest to ``c_ref``, see :mod:`endoik.solve.objectives`).
    settings : Settings, optional
        The validated settings of :func:`endoik.solve` (which passes them); otherwise they are
        built from ``inverse``, ``step``, ``tol``, ``max_iter``, ``time_limit``, ``verify``,
        ``max_refinements`` and the paper's shorthand ``kappa``, ``h``, ``rcond`` and the
        adaptive step's settings, exactly as :func:`endoik.solve` builds them.
    ctol : float
        Largest accepted value of any constraint ``g <= 0`` along the motion.
    factor : int
        The motion is checked on a grid ``factor`` (10 by default) times finer than the RK4
        grid.
    window, stall_rtol : int, float
        ``infeasible`` when ``||e||`` fell by less than ``stall_rtol ||e||`` over the last
        ``window`` iterations while the constraints block the step (``stalled`` when they do
        not).

    Returns
    -------
    ConstrainedResult
        ``status`` is ``converged`` only when the motion reaches the target within ``tol``
        (``final_error + discretisation_error <= tol``, as for :func:`endoik.solve`) and every
        constraint holds along the motion; ``infeasible`` names the binding constraints in
        ``binding`` and ``message``.
    """
    from endoik.problem.problem import Problem
    from endoik.solve.solver import _settings

    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    if settings is None:
        settings = _settings(inverse, step, kappa=kappa, h=h, rcond=rcond, tol=tol,
                             max_iter=max_iter, div_bound=None, time_limit=time_limit,
                             verify=verify, max_refinements=max_refinements, **adaptive)
    elif not isinstance(settings, Settings):
        raise InvalidTypeError("settings", settings, "an endoik.Settings")
    st = _opts(settings, ctol=ctol, factor=factor, window=window, stall_rtol=stall_rtol)
    if objective is not None and not isinstance(objective, MinNorm):
        raise InvalidTypeError("objective", objective, "None or endoik.MinNorm(...)")
    if constraints is None:
        constraints = tuple(problem.constraints)
    if isinstance(constraints, Constraint):
        constraints = [constraints]
    cons = resolve(list(constraints), problem.model)
    obj = objective.bind(problem) if objective is not None else None
    yd = problem.target(target)
    c_start = problem.default_start() if c0 is None else problem.config(c0, "c0")
    # the kernels loaded or generated outside the solve's time (also when loaded before)
    compile_s = problem._engine.take_load_s()

    t_start = time.perf_counter()
    if obj is None:
        plain = _plain(problem, cons, settings, st, yd, c_start, t_start, compile_s)
        if plain is not None:
            return plain
    run = _Iteration(problem, bind(problem, cons, factor=st.factor), obj, st, yd, c_start)
    run.iterate(st.max_iter)
    # verification: the motion beyond the RK4 grid (the discretisation estimate of solve);
    # a grid too coarse for tol is refined and the iteration goes on from the current c
    from endoik.solve.solver import _finer, discretisation_error, resolved_estimate

    refinements = 0
    delta = 0.0
    while True:
        pr = run.problem
        delta = discretisation_error(pr, run.c, run.yd) if settings.verify else 0.0
        if run.status != Status.CONVERGED or not settings.verify:
            break
        resolving: int | None = pr.steps
        if run.err + delta <= st.tol:
            # the estimate's premise, that the grid resolves the basis (as solve checks it)
            delta, resolving = resolved_estimate(pr, run.c, run.yd, run.err, delta)
            if resolving is None:
                run.status = Status.DISCRETISATION
                break
            if run.err + delta <= st.tol:
                break
        finer = _finer(pr, delta, st.tol, problem.steps) if pr.n else None
        if resolving != pr.steps:
            finer = resolving
        if refinements >= settings.max_refinements or (finer is None and
                                                       delta > 0.25 * st.tol):
            run.status = Status.DISCRETISATION
            break
        refinements += 1
        if finer is None or (delta <= 0.25 * st.tol and resolving == pr.steps):
            # the grid is fine: iterate a little further, as solve does
            run.rebase(pr, run.bc)
            run.iterate(st.max_iter, tol=st.tol - 2.0 * delta)
            continue
        fine = problem.refined(finer)
        run.rebase(fine, bind(fine, cons, factor=st.factor))
        run.iterate(st.max_iter, tol=0.5 * st.tol)
    return run.result(settings, c_start, time.perf_counter() - t_start, compile_s, delta,
                      refinements, objective)


def _plain(problem: Any, cons: list[Constraint], settings: Settings, st: _Opts, yd: Array,
           c_start: Array, t_start: float, compile_s: float) -> ConstrainedResult | None:
    """The solve of :func:`endoik.solve` without the constraints (the compiled loop, its
    verification, refinement and ``div_bound``), when its motion keeps every constraint and
    it converged, or when no constraint comes within :data:`ACTIVE_TOL` of its bound along
    it whatever its status: where no constraint is near, the constrained solve is the plain
    one. None otherwise (the constrained iteration then runs from the start)."""
    from endoik.solve.solver import solve

    res = solve(problem._unconstrained(), yd, c_start, inverse=settings.inverse,
                step=settings.step, tol=settings.tol, max_iter=settings.max_iter,
                div_bound=settings.div_bound, time_limit=settings.time_limit,
                verify=settings.verify, max_refinements=settings.max_refinements)
    if not np.all(np.isfinite(res.c)):
        return None
    pr = problem.refined(res.problem.steps)
    bc = bind(pr, cons, factor=st.factor)
    vals, _ats = bc.check(res.c)
    kept = res.status == Status.CONVERGED and bool(np.all(vals <= st.ctol))
    if not (kept or bool(np.all(vals < -ACTIVE_TOL))):
        return None
    run = _Iteration(pr, bc, None, st, yd, res.c)
    run.status, run.it, run.evals = res.status, res.iterations, res.evaluations + run.evals
    run.hist = [float(x) for x in res.error_norms]
    run.hk = float(res.details.get("h_final", st.h))
    out = run.result(settings, c_start, time.perf_counter() - t_start, compile_s,
                     res.discretisation_error, res.refinements, None)
    if res.status == Status.CONVERGED:
        return out
    return replace(out, message=f"{res.message}; every constraint holds along the motion, "
                                f"none within {ACTIVE_TOL:g} of its bound")


class _Iteration:
    """The state of one constrained solve on one grid (rebased onto a finer one)."""

    def __init__(self, problem: Any, bc: BoundConstraints, obj: BoundMinNorm | None,
                 st: _Opts, yd: Array, c: Array) -> None:
        self.st, self.obj, self.yd = st, obj, yd
        self.c = c.copy()
        self.hk = st.h
        self.hist: list[float] = []
        self.evals = 0
        self.it = 0
        self.status: Status | None = None
        self.binding: list[str] = []
        self.why = ""
        self.rows: Rows | None = None
        self.last: _Step | None = None
        self.t0 = time.perf_counter()
        self.div_bound: float | None = None
        self.rebase(problem, bc)

    def rebase(self, problem: Any, bc: BoundConstraints) -> None:
        """Go on from the current ``c`` on ``problem`` (a finer grid of the same problem)."""
        self.problem, self.bc = problem, bc
        self.stepper = _Stepper(problem, self.st, self.obj)
        self.y, self.J = self._task(*problem.kinematics_and_jacobian(self.c))
        self.evals += 1
        self.status = None
        self.slack_run = 0
        self.blocked: list[bool] = []
        self.start = len(self.hist)
        self.unstick = 0

    def _slide(self, d: Array, err: float) -> tuple[Array, float] | None:
        """The first ``c + t d`` (``t`` from the minimiser of the linearised ``||e + t J d||``,
        halved up to 40 times) of smaller ``||e||`` that keeps every constraint."""
        Jd = self.J @ d
        den = float(Jd @ Jd)
        t = float(-(self.J.T @ (self.y - self.yd_task)) @ d) / den if den > 0 else 0.0
        for _ in range(40):
            if not t > 0:
                return None
            ct = self.c + t * d
            et = _norm(self._task(*self.problem.kinematics_and_jacobian(ct))[0] - self.yd_task)
            vals, _ = self.bc.check(ct) if len(self.bc) else (np.zeros(0), None)
            if et < err * (1.0 - 1e-9) and not np.any(vals > self.st.ctol):
                return ct, et
            t *= 0.5
        return None

    def _unstick(self, kkt: str, err: float, slide: Array | None) -> bool:
        """A stall that is no KKT point of ``||e||`` under the constraints: go on from a point
        of smaller ``||e||`` that keeps every constraint, along the direction that slides
        along the active bounds (``slide``, see :func:`_kkt_direction`), with half the step;
        at a saddle of ``||e||`` with no constraint near, along its direction of negative
        curvature (:mod:`endoik.solve.stationary`). True when the iteration goes on."""
        from endoik.solve.stationary import escape, examine

        self.unstick += 1
        pr = self.problem
        moved: tuple[Array, float] | None = None
        if kkt == "none":
            self.hk *= 0.5
            if slide is not None and np.all(np.isfinite(slide)):
                moved = self._slide(slide, err)
            if moved is None:
                self.hist.pop()  # this iteration's error, appended again when it goes on
                self.start = len(self.hist)
                return True
        else:
            point = examine(pr, self.c, self.yd, sigma_tol=1e-4)
            if point.direction is None:
                return False
            moved = escape(pr, self.c, self.yd, point)
            if moved is None or not moved[1] < err:
                return False
            vals, _ = self.bc.check(moved[0]) if len(self.bc) else (np.zeros(0), None)
            if np.any(vals > self.st.ctol):
                return False
        self.c = moved[0]
        self.y, self.J = self._task(*pr.kinematics_and_jacobian(self.c))
        self.evals += 1
        self.it += 1  # the escape counts as one step; its error is appended when it goes on
        self.start = len(self.hist)
        return True

    def _task(self, y: Array, J: Array) -> tuple[Array, Array]:
        """``(y, J)`` as the iteration uses them: with a task (see :mod:`endoik.problem.tasks`) the
        raw output is kept in ``self.raw`` and ``y - y_d`` is the task error, ``J`` its
        Jacobian ``Ey J``; without one both are returned as they are."""
        task = self.problem.task
        self.raw = y
        if task is None or not np.all(np.isfinite(y)):
            return y, J
        e, Ey = task.error_and_jacobian(y, self.yd)
        return e + self.yd_task, Ey @ J

    @property
    def yd_task(self) -> Array:
        """The target in the iteration's coordinates (zero error at ``y = yd_task``)."""
        return np.zeros(self.problem.dim) if self.problem.task is not None else self.yd

    @property
    def err(self) -> float:
        return _norm(self.y - self.yd_task)

    def iterate(self, max_iter: int, tol: float | None = None) -> None:
        """Iterate to ``tol`` (default the settings' tol) or another status."""
        st, obj, bc, pr = self.st, self.obj, self.bc, self.problem
        tol = st.tol if tol is None else tol
        opt_tol = st.tol if obj is None or obj.spec.tol is None else obj.spec.tol
        while True:
            e = self.y - self.yd_task
            err = _norm(e)
            self.hist.append(err)
            if not (np.all(np.isfinite(self.y)) and np.all(np.isfinite(self.J))
                    and math.isfinite(err)):
                self.status = Status.NON_FINITE
                return
            if self.div_bound is None:  # as the compiled loop: 1e8 max(1, ||e0||)
                self.div_bound = st.div_bound if st.div_bound is not None else \
                    1e8 * max(1.0, err)
            if err > self.div_bound:
                self.status = Status.DIVERGED
                return
            # the rows a step about as long as the last one could violate (a superset of the
            # violated rows, which the checks below need), fetched once per iteration
            guess = 4.0 * float(np.linalg.norm(self.last.dc)) if self.last is not None else 0.0
            rows_for = _RowsAt(bc, self.c, guess) if len(bc) else None
            rows = rows_for(0.0) if rows_for is not None else None
            self.rows = rows
            if rows is not None and not np.all(np.isfinite(rows.g)):
                self.status = Status.NON_FINITE
                return
            fixed = _fixed_violations(rows, st.ctol)
            if fixed.size:
                assert rows is not None
                self.status = Status.INFEASIBLE
                self.why = " (no choice of c changes them: the start posture q0 violates them)"
                self.binding = _summary(bc, rows.comp[fixed], rows, fixed)
                return
            last = self.stepper.step(self.c, self.J, e, self.hk, rows_for)
            if rows_for is not None:
                self.rows = rows_for.last
            self.last = last
            opt = 0.0
            if obj is not None:
                opt = math.inf if last.mode != "task-equality" else math.sqrt(
                    max(float(last.dc @ (obj.W @ last.dc)), 0.0)) / self.stepper.rate(self.hk)
            feasible = rows is None or float(np.max(rows.g, initial=-math.inf)) <= st.ctol
            if err <= tol and opt <= opt_tol and feasible and last.slack <= st.ctol:
                vals, _ = bc.check(self.c)
                if np.all(vals <= st.ctol):
                    self.status = Status.CONVERGED
                    return
            if self.it >= max_iter:
                self.status = Status.MAX_ITER
                return
            if st.time_limit is not None and time.perf_counter() - self.t0 > st.time_limit:
                self.status = Status.TIME_LIMIT
                return
            self.slack_run = self.slack_run + 1 if last.slack > st.ctol else 0
            if self.slack_run >= st.window:
                self.status = Status.INFEASIBLE
                self.why = (f" (the linearised constraints needed a relaxation of "
                            f"{last.slack:.3g} for {self.slack_run} iterations)")
                return
            self.blocked.append(last.slack > st.ctol or
                                last.pred <= 0.01 * max(last.pred_free, 0.0))
            hist = self.hist[self.start:]
            if len(hist) > st.window and err > tol and \
                    hist[-st.window - 1] - err <= st.stall_rtol * max(err, 1e-300):
                kkt, slide = _kkt_direction(self.J, e, self.rows)
                if kkt != "boundary" and self.unstick < UNSTICK and \
                        self._unstick(kkt, err, slide):
                    continue
                if kkt == "interior":
                    self.status = Status.STALLED
                    self.why = (" at a stationary point of ||e|| with no constraint binding "
                                "(no direction of negative curvature found)")
                elif kkt == "none":
                    self.status = Status.STALLED
                    self.why = (" at no KKT point of ||e|| under the constraints (a smaller "
                                "step and a slide along the active bounds did not help: the "
                                "iteration cycles)")
                else:  # a KKT point on the boundary, its multipliers positive
                    self.status = Status.LOCAL_MINIMUM
                    self.why = (f": ||e|| = {err:.3g} stopped decreasing above tol = "
                                f"{st.tol:g} at a KKT point of ||e||^2 on the constraints' "
                                "boundary (positive multipliers: every feasible direction "
                                "that would lower ||e|| is blocked), from this start")
                return
            # take the step (the adaptive step halves h until ||e|| falls)
            while True:
                ct = self.c + last.dc
                raw = self.raw
                yt, Jt = self._task(*pr.kinematics_and_jacobian(ct))
                self.evals += 1
                errt = _norm(yt - self.yd_task)
                blocked = last.slack > st.ctol or last.pred <= 0.01 * max(last.pred_free, 0.0)
                # from a motion that breaks a constraint, the step restores it and may raise
                # ||e||; a step the constraints merely block may not
                restoring = self.rows is not None and bool(np.any(self.rows.g > 0.0))
                if not st.adaptive or (math.isfinite(errt) and (
                        errt < err or (blocked and (restoring or errt <= err)) or
                        (obj is not None and errt <= 2.0 * tol))):
                    break
                self.hk *= st.shrink
                self.raw = raw
                if self.hk < st.h_min:
                    kkt, slide = _kkt_direction(self.J, e, self.rows)
                    if kkt == "none" and slide is not None and self.unstick < UNSTICK:
                        self.unstick += 1
                        moved = self._slide(slide, err)
                        if moved is not None:  # along the active bounds, and on
                            ct = moved[0]
                            yt, Jt = self._task(*pr.kinematics_and_jacobian(ct))
                            self.evals += 1
                            self.hk = st.h
                            break
                    if kkt == "boundary":
                        self.status = Status.LOCAL_MINIMUM
                        self.why = (f": no step lowers ||e|| = {err:.3g} within the "
                                    "constraints, at a KKT point of ||e||^2 on their "
                                    "boundary (positive multipliers), from this start")
                    elif kkt == "interior":
                        self.status = Status.STALLED
                        self.why = " at a stationary point of ||e|| with no constraint binding"
                    else:
                        self.status = Status.STEP_UNDERFLOW
                    return
                last = self.stepper.step(self.c, self.J, e, self.hk, rows_for)
                self.last = last
                if rows_for is not None:
                    self.rows = rows_for.last
            self.c, self.y, self.J = ct, yt, Jt
            self.it += 1
            if st.adaptive:
                self.hk = min(self.hk * st.grow, st.h_max)

    def result(self, settings: Settings, c_start: Array, elapsed: float, compile_s: float,
               delta: float, refinements: int, objective: MinNorm | None) -> ConstrainedResult:
        st, bc, c = self.st, self.bc, self.c
        assert self.status is not None
        status = self.status
        e = self.y - self.yd_task
        err = _norm(e)
        finite = bool(np.all(np.isfinite(c)))
        vals, ats = bc.check(c) if len(bc) and finite else (np.zeros(0), np.zeros(0))
        rows, last = self.rows, self.last
        active_comps = [] if last is None or rows is None else list(rows.comp[last.active])
        near = [k for k in range(len(vals)) if vals[k] > -ACTIVE_TOL]
        binding = self.binding
        active_rows = last.active if last is not None else None
        if status == Status.CONVERGED:
            binding = _summary(bc, sorted(set(active_comps) | set(near)), rows, active_rows)
        elif not binding:  # a solve that stopped short: what was active, or near, at its end
            binding = _summary(bc, active_comps or near, rows, active_rows)
        report = tuple({"label": bc.labels[k], "constraint": bc.owner[k],
                        "max": float(vals[k]),
                        "at": None if not math.isfinite(ats[k]) else float(ats[k]),
                        "active": bool(vals[k] > -ACTIVE_TOL)} for k in range(len(vals)))
        violated = [bc.labels[k] for k in range(len(vals)) if vals[k] > st.ctol]
        msg = _message(status, err=err, tol=st.tol, it=self.it, factor=st.factor,
                       binding=binding, violated=violated, why=self.why, delta=delta,
                       steps=self.problem.steps, closest=self.raw)
        details = {"h_final": self.hk, "ctol": st.ctol, "factor": st.factor,
                   "constraints": bc.describe(), "binding": list(binding),
                   "objective": None if objective is None else objective.describe(),
                   "window": st.window, "stall_rtol": st.stall_rtol}
        return ConstrainedResult(
            status=status, c=c, iterations=self.it, error_norms=np.array(self.hist), error=e,
            target=self.yd, c0=c_start, settings=settings, time_s=elapsed,
            evaluations=self.evals, message=msg, problem=self.problem,
            discretisation_error=float(delta), refinements=refinements, compile_s=compile_s,
            details=details, binding=tuple(binding), report=report,
            objective_value=None if self.obj is None or not finite else self.obj.value(c))


def _message(status: Status, *, err: float, tol: float, it: int, factor: int,
             binding: Sequence[str], violated: Sequence[str], why: str, delta: float,
             steps: int, closest: Array | None = None) -> str:
    """The status in words, with what to change."""
    names = "; ".join(binding) or "(none identified)"
    extra = ""
    if status == Status.CONVERGED and binding:
        extra = "; active: " + "; ".join(binding)
    elif status != Status.CONVERGED and violated:
        extra = "; violated: " + "; ".join(violated)
    elif status != Status.CONVERGED and binding:  # what stands in the way
        extra = "; binding: " + "; ".join(binding)
    if status == Status.CONVERGED:
        return (f"converged: ||e|| = {err:.3g} <= tol = {tol:g} after {it} iterations; every "
                f"constraint holds along the motion (checked on a grid {factor}x finer than "
                f"the RK4 grid){extra}")
    if status == Status.INFEASIBLE:
        return (f"infeasible: the constraints cannot all hold{why}; binding: {names}; "
                f"{status.fix}")
    if status == Status.LOCAL_MINIMUM:
        point = "" if closest is None else \
            f"; the closest point reached is K(c) = {np.round(closest, 6)}"
        return (f"local minimum{why}; binding: {names}{point}; {status.fix}")
    if status == Status.STALLED:
        return (f"stalled: ||e|| = {err:.3g} stopped decreasing at iteration {it}{why}{extra}; "
                "lower `h`, use step='adaptive' or start elsewhere")
    if status == Status.DISCRETISATION:
        return (f"the RK4 grid ({steps} steps) is too coarse: ||e|| = {err:.3g} on the grid, "
                f"about {delta:.3g} more for the motion (tol = {tol:g}); {status.fix}")
    what = {Status.MAX_ITER: f"iteration limit reached ({it} iterations, ||e|| = {err:.3g})",
            Status.NON_FINITE: f"non-finite: the model produced NaN or infinity at "
                               f"iteration {it}",
            Status.STEP_UNDERFLOW: f"no step size reduced ||e|| = {err:.3g} at iteration {it}",
            Status.TIME_LIMIT: f"wall-time limit reached after {it} iterations "
                               f"(||e|| = {err:.3g})"}.get(status, str(status))
    return f"{what}{extra}; {status.fix}"


class _RowsAt:
    """``rows_for(radius)`` at one ``c``: the rows of ``bc`` a step of that length could
    violate, remembering the widest set fetched (``last``)."""

    def __init__(self, bc: BoundConstraints, c: Array, guess: float = 0.0) -> None:
        self.bc, self.c = bc, c
        self.guess = guess
        self.radius = -1.0
        self.last: Rows | None = None

    def __call__(self, radius: float) -> Rows:
        """Rows for steps up to ``radius`` (possibly more: those fetched for a longer one)."""
        if self.last is None or radius > self.radius:
            self.radius = max(radius, self.guess)
            self.last = self.bc.rows(self.c, self.radius)
        return self.last


def _norm(e: Array) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(e))


def _fixed_violations(rows: Rows | None, ctol: float) -> NDArray[np.int64]:
    """Rows violated that no step can change (zero gradient, e.g. at t = 0)."""
    if rows is None or rows.g.size == 0:
        return np.zeros(0, np.int64)
    still = np.all(rows.G == 0.0, axis=1)
    return np.nonzero(still & (rows.g > ctol))[0]
