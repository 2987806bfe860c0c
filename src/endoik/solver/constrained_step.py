"""The constrained step: eq. (12) minimised under the constraints linearised at the check grid.

Each iteration minimises the performance index (12), ``kappa ||dc||_M^2 + ||J dc + h e||^2``,
subject to ``g(c) + dg/dc dc <= -margin``: a small quadratic programme in ``s`` unknowns,
solved by DAQP through ``qpsolvers``. Only rows that the unconstrained step would violate, or
that lie near their bound, enter the QP; rows the QP solution then violates are added and it
is solved again, so the answer is the QP over every row. With a
:class:`~endoik.solver.objectives.MinNorm` objective the task becomes an equality of the step
once its Jacobian is regular enough (see :mod:`endoik.solver.constrained`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.constraints import Rows
from endoik.solver.objectives import BoundMinNorm
from endoik.solver.result import Settings

__all__ = ["ACTIVE_TOL", "FETCH", "KKT_TOL", "Step", "StepOptions", "Stepper", "kkt_direction",
           "normalised", "step_options"]

Array = NDArray[np.float64]
#: A constraint component counts as active (binding) within this distance of its bound.
ACTIVE_TOL = 1e-4
#: The rows fetched for a step are those a step of this multiple of its length could violate
#: (a QP step longer than that fetches again): enough that a QP step a little longer than the
#: free one needs no second fetch, no farther, since a long step's reach brings every pair
#: whose distance it could close into the distance queries.
FETCH = 1.2


@dataclass(frozen=True)
class StepOptions:
    """The numbers the constrained iteration runs on (from :class:`~endoik.Settings`).

    Parameters
    ----------
    inverse : str
        The inverse's name.
    kappa, rcond : float
        The inverse's parameters.
    adaptive : bool
        Whether the step is adaptive.
    h, h_max, grow, shrink, h_min : float
        The step rule's numbers.
    tol, ctol : float
        The tolerances of the task and of the constraints.
    max_iter, factor, window : int
        The iteration limit, the check grid's refinement and the stall window.
    stall_rtol : float
        The stall test's relative decrease.
    time_limit, div_bound : float or None
        The wall-time limit and the divergence bound.
    kappa_min : float or None
        Where set, the SRI's kappa adapts between ``kappa_min`` and ``kappa`` by the rule of
        Levenberg and Marquardt (:meth:`endoik.solver.constrained_iteration.Iteration.
        _advance`); None keeps ``kappa`` throughout.
    """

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
    kappa_min: float | None = None


def step_options(st: Settings, *, ctol: float, factor: int, window: int,
                 stall_rtol: float) -> StepOptions:
    """The numbers of the constrained iteration from the settings of iteration (17).

    Parameters
    ----------
    st : Settings
        The settings.
    ctol, factor, window, stall_rtol
        The constraints' tolerance, the check grid's refinement and the stall test (see
        :func:`endoik.solver.constrained.solve_constrained`).

    Returns
    -------
    StepOptions
        The numbers.

    Raises
    ------
    InvalidInputError
        A value out of range (the exception names it).
    """
    h_max, grow, shrink, h_min = st.step.engine()
    return StepOptions(
        inverse=st.inverse.name, kappa=float(st.inverse.kappa), rcond=float(st.inverse.rcond),
        adaptive=bool(st.step.adaptive), h=float(st.step.h0), h_max=h_max, grow=grow,
        shrink=shrink, h_min=h_min, tol=st.tol, ctol=v.real("ctol", ctol, low=0.0),
        max_iter=st.max_iter, factor=v.integer("factor", factor, low=1, high=1000),
        window=v.integer("window", window, low=2, high=1_000_000),
        stall_rtol=v.real("stall_rtol", stall_rtol, low=0.0), time_limit=st.time_limit,
        div_bound=st.div_bound)


@dataclass
class Step:
    """One step of the constrained iteration.

    Parameters
    ----------
    dc : ndarray
        The step.
    mode : str
        How it was found: ``"free"``, ``"qp"``, ``"task-equality"`` or ``"elastic"``.
    active : ndarray of int
        The rows with a positive multiplier.
    slack : float
        The uniform relaxation the linearised constraints needed (0: none).
    pred, pred_free : float
        The predicted decrease of ``||e||``, and that of the unconstrained step.
    """

    dc: Array
    mode: str  # "free", "qp", "task-equality", "elastic"
    active: NDArray[np.int64]  # row indices with a positive multiplier
    slack: float  # the uniform relaxation needed by the linearised constraints (0: none)
    pred: float  # ||e|| - ||e + J dc / h||: the predicted decrease of the task error
    pred_free: float  # the same for the unconstrained step


def qp(H: Array, f: Array, G: Array | None, hb: Array | None, A: Array | None = None,
        b: Array | None = None) -> tuple[Array | None, Array]:
    """``min x'Hx/2 + f'x`` s.t. ``G x <= hb``, ``A x = b`` by DAQP (qpsolvers); returns the
    minimiser (None when infeasible) and the inequality multipliers.

    Parameters
    ----------
    H, f : ndarray
        The quadratic and linear terms.
    G, hb : ndarray or None
        The inequality rows.
    A, b : ndarray or None
        The equality rows.

    Returns
    -------
    tuple of (ndarray or None, ndarray)
        The minimiser (None when infeasible) and the inequality multipliers.
    """
    from qpsolvers import Problem as QProblem
    from qpsolvers import solve_problem

    H = 0.5 * (H + H.T)
    sol = solve_problem(QProblem(H, f, G, hb, A, b), solver="daqp", primal_tol=1e-10,
                        iter_limit=2000)
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        return None, np.zeros(0 if G is None else G.shape[0])
    z = sol.z if sol.z is not None else np.zeros(0 if G is None else G.shape[0])
    return np.asarray(sol.x, dtype=np.float64), np.asarray(z, dtype=np.float64)


@dataclass(frozen=True)
class _Quadratic:
    """A step's QP ``min dc'H dc/2 + f'dc`` (s.t. ``A dc = b`` where given) and its free
    minimiser ``dc``."""

    dc: Array
    H: Array
    f: Array
    A: Array | None
    b: Array | None


@dataclass(frozen=True)
class _Local:
    """The linearisation a step is taken in: ``J``, ``e``, the step length ``h``, ``||e||``."""

    J: Array
    e: Array
    h: float
    err: float


class Stepper:
    """Builds and solves the step's QP for one problem, inverse and objective.

    Parameters
    ----------
    problem : Problem
        The problem (its metric ``M``).
    st : StepOptions
        The iteration's numbers.
    obj : BoundMinNorm or None
        The objective, bound to the problem.
    """

    def __init__(self, problem: Any, st: StepOptions, obj: BoundMinNorm | None) -> None:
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

    def step(self, c: Array, J: Array, e: Array, h: float, rows_for: Any) -> Step:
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
                pred_free = pred(J, e, dc, h, err)
            out, rows = self._constrained(_Quadratic(dc, H, f, A, b), rows_for,
                                          _Local(J, e, h, err), mode)
            if out is not None:
                out.pred_free = pred_free
                return out
        assert rows is not None
        if rows_for.bc.directional:
            # the relaxed step is not known before it is solved: the rows a step of the free
            # one's length could violate, as without the fetch along a step
            rows = rows_for(FETCH * float(np.linalg.norm(dc)) + 1e-9)
        return self._elastic(c, J, e, h, rows, err, pred_free)

    def _constrained(self, quad: _Quadratic, rows_for: Any, local: _Local,
                     mode: str) -> tuple[Step | None, Rows | None]:
        """The free step if it keeps every linearised row, else the QP over the rows (None
        when the QP is infeasible), and the rows used."""
        dc, H, f, A, b = quad.dc, quad.H, quad.f, quad.A, quad.b
        J, e, h, err = local.J, local.e, local.h, local.err
        none = np.zeros(0, np.int64)
        name = "free" if mode == "soft" else mode
        if rows_for is None:
            return Step(dc, name, none, 0.0, pred(J, e, dc, h, err), 0.0), None
        radius = FETCH * float(np.linalg.norm(dc)) + 1e-9
        along = getattr(rows_for, "along", None)
        rows = along(dc) if along is not None else None
        if rows is not None:
            return self._along(quad, along, rows, local, mode)
        rows = rows_for(radius)
        if rows.g.size == 0:
            return Step(dc, name, none, 0.0, pred(J, e, dc, h, err), 0.0), rows
        Gn, rhs = normalised(rows)
        viol = Gn @ dc - rhs
        if not np.any(viol > 1e-12):
            return Step(dc, name, none, 0.0, pred(J, e, dc, h, err), 0.0), rows
        work = np.nonzero((viol > 1e-12) | (rhs < 1e-9 + 1e-3 * radius))[0]
        for _ in range(20):
            x, z = qp(H, f, Gn[work], rhs[work], A, b)
            if x is None:
                return None, rows
            step_len = float(np.linalg.norm(x))
            if step_len > radius:
                # the rows kept so far cover steps up to ``radius``: fetch those of a longer one
                keep = {(int(k), float(t)) for k, t in zip(rows.comp[work], rows.t[work],
                                                           strict=True)}
                radius = FETCH * step_len
                rows = rows_for(radius)
                Gn, rhs = normalised(rows)
                work = np.array([i for i, kt in enumerate(zip(rows.comp.tolist(),
                                                              rows.t.tolist(), strict=True))
                                 if (kt[0], kt[1]) in keep], dtype=np.int64)
            viol = Gn @ x - rhs
            extra = np.setdiff1d(np.nonzero(viol > 1e-9)[0], work)
            if extra.size == 0 and step_len <= radius:
                return _qp_step(x, z, work, mode, local), rows
            work = np.union1d(work, extra)
        return None, rows

    def _along(self, quad: _Quadratic, along: Any, rows: Rows, local: _Local,
               mode: str) -> tuple[Step | None, Rows | None]:
        """:meth:`_constrained` with the rows fetched along each step (``along(dc)``, the
        rows ``rows`` fetched along the free step): the free step if it keeps them, else the
        QP over a working set grown by the rows each solution violates among those fetched
        along it, until none is; every row not fetched is kept by the step (the bound that
        left it out), so the answer is the QP over every row."""
        dc, H, f, A, b = quad.dc, quad.H, quad.f, quad.A, quad.b
        J, e, h, err = local.J, local.e, local.h, local.err
        none = np.zeros(0, np.int64)
        name = "free" if mode == "soft" else mode
        Gn, rhs = normalised(rows)
        viol = Gn @ dc - rhs
        if not np.any(viol > 1e-12):
            return Step(dc, name, none, 0.0, pred(J, e, dc, h, err), 0.0), rows
        radius = FETCH * float(np.linalg.norm(dc)) + 1e-9
        work = np.nonzero((viol > 1e-12) | (rhs < 1e-9 + 1e-3 * radius))[0]
        for _ in range(20):
            x, z = qp(H, f, Gn[work], rhs[work], A, b)
            if x is None:
                return None, rows
            rows = along(x)
            Gn, rhs = normalised(rows)
            extra = np.setdiff1d(np.nonzero(Gn @ x - rhs > 1e-9)[0], work)
            if extra.size == 0:
                return _qp_step(x, z, work, mode, local), rows
            work = np.union1d(work, extra)
        return None, rows

    def _elastic(self, c: Array, J: Array, e: Array, h: float, rows: Rows, err: float,
                 pred_free: float) -> Step:
        """No step keeps every linearised row: first the least uniform relaxation ``t`` of the
        rows that any step allows, then the soft step under the rows relaxed by ``t``."""
        Gn, rhs = normalised(rows)
        s = J.shape[1]
        work = np.arange(rhs.size) if rhs.size <= 4000 else np.argsort(rhs)[:4000]
        # phase one: min t^2 + eps ||dc||_M^2 s.t. Gn dc - t <= rhs, -t <= 0
        H1 = np.zeros((s + 1, s + 1))
        H1[:s, :s] = 2e-8 * self.M
        H1[s, s] = 2.0
        G1 = np.hstack([Gn[work], -np.ones((work.size, 1))])
        G1 = np.vstack([G1, np.concatenate([np.zeros(s), [-1.0]])])
        h1 = np.concatenate([rhs[work], [0.0]])
        x1, _ = qp(H1, np.zeros(s + 1), G1, h1)
        t = float(x1[s]) if x1 is not None else float(np.max(-rhs))
        t = max(t, 0.0)
        norms = np.linalg.norm(rows.G, axis=1)
        relaxed = Rows(rows.g - (t * (1.0 + 1e-6) + 1e-12) * np.where(norms > 0, norms, 1.0),
                       rows.G, rows.margin, rows.comp, rows.t)
        dc, H, f = self._soft(J, e, h, None)
        out, _ = self._constrained(_Quadratic(dc, H, f, None, None), lambda radius: relaxed,
                                   _Local(J, e, h, err), "soft")
        if out is None:
            dx = x1[:s] if x1 is not None else np.zeros(s)
            out = Step(dx, "elastic", np.zeros(0, np.int64), t, pred(J, e, dx, h, err), 0.0)
        out.mode = "elastic"
        out.slack = t
        out.pred_free = pred_free
        if out.active.size == 0:
            out.active = np.nonzero(Gn @ out.dc - rhs > -1e-9 - t)[0]
        return out


def _qp_step(x: Array, z: Array, work: NDArray[np.int64], mode: str, local: _Local) -> Step:
    """The step ``x`` of the QP over the rows ``work`` with multipliers ``z``: the rows whose
    multiplier is positive are its active ones."""
    zmax = float(np.max(np.abs(z), initial=0.0))
    active = work[z > 1e-9 * max(1.0, zmax)] if z.size == work.size else np.zeros(0, np.int64)
    return Step(x, "qp" if mode == "soft" else mode, active, 0.0,
                pred(local.J, local.e, x, local.h, local.err), 0.0)


#: A KKT residual ``||J' e + G_a' mu||`` at most this times ``||J|| ||e||`` is stationary.
KKT_TOL = 1e-3
#: How often a stall that is no KKT point is followed by a smaller step or an escape.

def kkt_direction(J: Array, e: Array, rows: Rows | None, tol: float = KKT_TOL
                  ) -> tuple[str, Array | None]:
    """Whether ``c`` is a KKT point of ``min ||e||^2 / 2`` under the rows near their bound
    (``g + margin > -ACTIVE_TOL``, the bound a row imposes with its between-sample margin):
    ``J' e + G_a' mu = 0`` with ``mu >= 0`` (SciPy's NNLS), to ``tol`` (:data:`KKT_TOL`)
    relative to ``||J|| ||e||``. ``"boundary"`` where a multiplier is
    positive (a local minimum on the constraints' boundary), ``"interior"`` where none is
    needed (a stationary point of ``||e||`` itself), ``"none"`` where it is not stationary;
    with, for ``"none"``, the residual ``-(J' e + G_a' mu)``, a direction that lowers
    ``||e||`` and keeps the active rows (NNLS's optimality: ``G_a r <= 0``).

    Parameters
    ----------
    J : ndarray
        The task Jacobian.
    e : ndarray
        The task error.
    rows : Rows or None
        The constraint rows at ``c``.
    tol : float
        The tolerance, relative to ``||J|| ||e||``.

    Returns
    -------
    tuple of (str, ndarray or None)
        The kind of point and, for ``"none"``, the direction.
    """
    from scipy.optimize import nnls

    grad = J.T @ e
    scale = float(np.linalg.norm(J)) * float(np.linalg.norm(e))
    if not (scale > 0.0 and np.all(np.isfinite(grad))):
        return "none", None
    if float(np.linalg.norm(grad)) <= tol * scale:
        return "interior", None
    act = np.zeros(0, np.int64) if rows is None or rows.g.size == 0 else \
        np.nonzero(rows.g + rows.margin > -ACTIVE_TOL)[0]
    G = rows.G[act] if rows is not None and act.size else np.zeros((0, grad.size))
    norms = np.linalg.norm(G, axis=1)
    keep = norms > 0
    if not np.any(keep):
        return "none", -grad
    A = (G[keep] / norms[keep, None]).T
    mu, resid = nnls(A, -grad, maxiter=50 * A.shape[1])
    if resid <= tol * scale and np.any(mu > 0):
        return "boundary", None
    return "none", -(grad + A @ mu)


def normalised(rows: Rows) -> tuple[Array, Array]:
    """Rows ``G dc <= -(g + margin)`` scaled to unit gradient (rows without a gradient keep
    ``0 dc <= -(g + margin)``).

    Parameters
    ----------
    rows : Rows
        The linearised rows.

    Returns
    -------
    tuple of (ndarray, ndarray)
        The scaled gradients and right-hand sides.
    """
    norms = np.linalg.norm(rows.G, axis=1)
    scale = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
    return rows.G * scale[:, None], -(rows.g + rows.margin) * scale


def pred(J: Array, e: Array, dc: Array, h: float, err: float) -> float:
    """Predicted decrease of ``||e||`` by a step scaled back to ``h = 1``.

    Parameters
    ----------
    J, e, dc : ndarray
        The Jacobian, the error and the step.
    h, err : float
        The step length and ``||e||``.

    Returns
    -------
    float
        ``||e|| - ||e + J dc / h||``.
    """
    return err - float(np.linalg.norm(e + J @ dc / h))


