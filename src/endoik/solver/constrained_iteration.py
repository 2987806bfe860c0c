"""The constrained iteration on one grid: eq. (12) minimised under the linearised constraints
at every step (:mod:`endoik.solver.constrained_step`), its stops and what binds at its end."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints import BoundConstraints, Rows, stacked_rows
from endoik.solver.constrained_step import (
    ACTIVE_TOL,
    FETCH,
    Step,
    StepOptions,
    Stepper,
    kkt_direction,
)
from endoik.solver.objectives import BoundMinNorm
from endoik.solver.options import divergence_bound
from endoik.status import Status

__all__ = ["UNSTICK", "Iteration", "RowsAt", "summary"]

Array = NDArray[np.float64]
#: How often a stall that is no KKT point is followed by a smaller step or an escape.
UNSTICK = 8
#: The KKT test's tolerance (relative to ``||J|| ||e||``) where no step size and no slide along
#: the active bounds lowers ``||e||`` (:func:`kkt_direction` uses ``KKT_TOL`` elsewhere).
UNDERFLOW_KKT_TOL = 1e-2


class Iteration:
    """The state of one constrained solve on one grid (rebased onto a finer one).

    Parameters
    ----------
    problem : Problem
        The problem on its grid.
    bc : BoundConstraints
        The constraints bound to that grid.
    obj : BoundMinNorm or None
        The objective.
    st : StepOptions
        The iteration's numbers.
    yd, c : ndarray
        The target and the start.
    """

    def __init__(self, problem: Any, bc: BoundConstraints, obj: BoundMinNorm | None,
                 st: StepOptions, yd: Array, c: Array) -> None:
        self.st, self.obj, self.yd = st, obj, yd
        self.kappa_max = st.kappa  # the largest kappa of an adaptive one (StepOptions)
        self.c = c.copy()
        self.hk = st.h
        self.hist: list[float] = []
        self.evals = 0
        self.it = 0
        self.status: Status | None = None
        self.binding: list[str] = []
        self.why = ""
        self.rows: Rows | None = None
        self.last: Step | None = None
        self.t0 = time.perf_counter()
        self.div_bound: float | None = None
        self.opt_hist: list[tuple[float, float]] = []
        self.rebase(problem, bc)

    def rebase(self, problem: Any, bc: BoundConstraints) -> None:
        """Go on from the current ``c`` on ``problem`` (a finer grid of the same problem)."""
        self.problem, self.bc = problem, bc
        self.stepper = Stepper(problem, self.st, self.obj)
        self.y, self.J = self._task(*problem.kinematics_and_jacobian(self.c))
        self.evals += 1
        self.status = None
        self.slack_run = 0
        self.blocked: list[bool] = []
        self.start = len(self.hist)
        self.unstick = 0

    def go_on(self, hk: float, hist: list[float], counts: tuple[int, int], t0: float,
              kappa: float) -> None:
        """Go on from where another run of this iteration stopped undecided at the current
        ``c`` (the compiled path of :mod:`endoik.solver.constrained_linear`): its step ``hk``,
        its errors before this point ``hist`` (the stall test reads them), its iterations and
        evaluations ``counts``, its start time ``t0`` (the time limit's) and its ``kappa``
        (an adapted one's); the divergence bound is that of its first error."""
        self._set_kappa(kappa)
        self.hk, self.hist = hk, list(hist)
        self.it, self.evals = counts[0], counts[1] + self.evals
        self.start, self.t0 = 0, t0
        if self.hist:
            self.div_bound = divergence_bound(self.st.div_bound, self.hist[0])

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
        along the active bounds (``slide``, see :func:`kkt_direction`), with half the step;
        at a saddle of ``||e||`` with no constraint near, along its direction of negative
        curvature (:mod:`endoik.solver.stationary`). True when the iteration goes on."""
        from endoik.solver.stationary import escape, examine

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
        tol = self.st.tol if tol is None else tol
        while True:
            e = self.y - self.yd_task
            err = _norm(e)
            self.hist.append(err)
            if self._ended(err):
                return
            rows_for, rows = self._rows_now()
            if self.status is not None:
                return
            last = self.stepper.step(self.c, self.J, e, self.hk, rows_for)
            if rows_for is not None:
                self.rows = rows_for.last
            self.last = last
            verdict = self._stopped(last, rows, e, err, (tol, max_iter))
            if verdict == "stop":
                return
            if verdict == "again":
                continue
            if not self._advance(last, rows_for, e, err, tol):
                return

    def _ended(self, err: float) -> bool:
        """Whether the iteration ends at the current ``c``: a value that is not finite, or
        ``||e||`` past the divergence bound (default, as the compiled loop's,
        ``1e8 max(1, ||e0||)``)."""
        if not (np.all(np.isfinite(self.y)) and np.all(np.isfinite(self.J))
                and math.isfinite(err)):
            self.status = Status.NON_FINITE
            return True
        if self.div_bound is None:  # as the compiled loop: 1e8 max(1, ||e0||)
            self.div_bound = divergence_bound(self.st.div_bound, err)
        if err > self.div_bound:
            self.status = Status.DIVERGED
            return True
        return False

    def _rows_now(self) -> tuple[RowsAt | None, Rows | None]:
        """The rows a step about as long as the last one could violate (a superset of the
        violated rows, which the checks need), fetched once per iteration; the status set
        where they are not finite or violated beyond any step's reach."""
        bc = self.bc
        # a step's rows are fetched along it where a family can (RowsAt.along), else those
        # of a step about as long as the last one, once
        guess = FETCH * float(np.linalg.norm(self.last.dc)) if self.last is not None and \
            not bc.directional else 0.0
        rows_for = RowsAt(bc, self.c, guess) if len(bc) else None
        rows = rows_for(0.0) if rows_for is not None else None
        self.rows = rows
        if rows is not None and not np.all(np.isfinite(rows.g)):
            self.status = Status.NON_FINITE
            return rows_for, rows
        fixed = _fixed_violations(rows, self.st.ctol)
        if fixed.size:
            assert rows is not None
            self.status = Status.INFEASIBLE
            self.why = " (no choice of c changes them: the start posture q0 violates them)"
            self.binding = summary(bc, rows.comp[fixed], rows, fixed)
        return rows_for, rows

    def _stopped(self, last: Step, rows: Rows | None, e: Array, err: float,
                 limits: tuple[float, int]) -> str:
        """``"stop"`` where the iteration ends before the step ``last`` (converged, a limit,
        the constraints infeasible, a stall), ``"again"`` where it goes on from elsewhere,
        ``"step"`` where it takes the step."""
        st, obj = self.st, self.obj
        tol, max_iter = limits
        opt_tol = st.tol if obj is None or obj.spec.tol is None else obj.spec.tol
        opt = 0.0
        if obj is not None:
            opt = math.inf if last.mode != "task-equality" else math.sqrt(
                max(float(last.dc @ (obj.W @ last.dc)), 0.0)) / self.stepper.rate(self.hk)
        feasible = rows is None or float(np.max(rows.g, initial=-math.inf)) <= st.ctol
        if err <= tol and opt <= opt_tol and feasible and last.slack <= st.ctol:
            vals, _ = self.bc.check(self.c)
            if np.all(vals <= st.ctol):
                self.status = Status.CONVERGED
                return "stop"
        if self.it >= max_iter:
            self.status = Status.MAX_ITER
            return "stop"
        if st.time_limit is not None and time.perf_counter() - self.t0 > st.time_limit:
            self.status = Status.TIME_LIMIT
            return "stop"
        self.slack_run = self.slack_run + 1 if last.slack > st.ctol else 0
        if self.slack_run >= st.window:
            self.status = Status.INFEASIBLE
            self.why = (f" (the linearised constraints needed a relaxation of "
                        f"{last.slack:.3g} for {self.slack_run} iterations)")
            return "stop"
        if obj is not None and self._objective_stalled(opt if err <= tol and feasible
                                                       else math.inf, opt_tol):
            return "stop"
        self.blocked.append(last.slack > st.ctol or
                            last.pred <= 0.01 * max(last.pred_free, 0.0))
        hist = self.hist[self.start:]
        if len(hist) > st.window and err > tol and \
                hist[-st.window - 1] - err <= st.stall_rtol * max(err, 1e-300):
            return self._stall(e, err)
        return "step"

    def _objective_stalled(self, opt: float, opt_tol: float) -> bool:
        """Whether the objective's iteration cycles at a solution (``opt`` finite: the target
        reached, the rows kept, a step of the objective's phase): over the last ``2 window``
        such iterations neither its optimality measure ``opt`` halved nor the objective fell,
        as where the active rows change from step to step (a collision's, between samples) and
        the minimum-norm step does not shrink. A converging iteration lowers one of them."""
        if not math.isfinite(opt) or self.obj is None:
            self.opt_hist.clear()
            return False
        self.opt_hist.append((opt, self.obj.value(self.c)))
        W = self.st.window
        if len(self.opt_hist) < 2 * W:
            return False
        recent, before = self.opt_hist[-W:], self.opt_hist[-2 * W:-W]
        least = min(o for o, _ in recent)
        f_before, f_now = min(f for _, f in before), min(f for _, f in recent)
        if least <= 0.5 * min(o for o, _ in before) or f_now < f_before - 1e-12 * abs(f_before):
            return False
        self.status = Status.STALLED
        self.why = (f": over {2 * W} iterations at the target the objective's step "
                    f"||dc||_W / a stayed above {least:.3g} (MinNorm.tol = {opt_tol:g}) and "
                    f"the objective stopped falling (its least {f_now:.10g}), the active "
                    "constraints changing from step to step: the motion reaches the target, "
                    "its least norm is not shown")
        return True

    def _stall(self, e: Array, err: float) -> str:
        """A stall: go on from elsewhere where it is no KKT point (``"again"``), else the
        status that says which stationary point it is (``"stop"``)."""
        kkt, slide = kkt_direction(self.J, e, self.rows)
        if kkt != "boundary" and self.unstick < UNSTICK and self._unstick(kkt, err, slide):
            return "again"
        if kkt == "none" and kkt_direction(self.J, e, self.rows, UNDERFLOW_KKT_TOL)[0] == \
                "boundary":
            kkt = "boundary"  # neither smaller steps nor slides moved it: as at an underflow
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
                        f"{self.st.tol:g} at a KKT point of ||e||^2 on the constraints' "
                        "boundary (positive multipliers: every feasible direction "
                        "that would lower ||e|| is blocked), from this start")
        return "stop"

    def _advance(self, last: Step, rows_for: RowsAt | None, e: Array, err: float,
                 tol: float) -> bool:
        """Take the step (the adaptive step halves h until ``||e||`` falls); False where no
        step is taken (the status set).

        With ``kappa_min`` (:class:`StepOptions`) kappa adapts as in Levenberg and Marquardt's
        rule: a trial rejected doubles kappa (up to the settings' kappa) before h is halved,
        a step taken at its first trial halves it (down to ``kappa_min``); the longer steps
        of a small kappa leave the region where rows linearised from nonlinear constraints
        hold, so a trial is then taken only where the constraints, checked along its motion,
        are violated by no more than the current motion's rows are."""
        st, obj, pr = self.st, self.obj, self.problem
        first = True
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
                    (obj is not None and errt <= 2.0 * tol)) and self._keeps(ct)):
                break
            first = False
            self.raw = raw
            if st.kappa_min is not None and st.kappa < self.kappa_max:
                self._set_kappa(min(2.0 * st.kappa, self.kappa_max))
                st = self.st
            else:
                self.hk *= st.shrink
                if self.hk < st.h_min:
                    moved = self._underflow(e, err)
                    if moved is None:
                        return False
                    ct, yt, Jt = moved
                    break
            last = self.stepper.step(self.c, self.J, e, self.hk, rows_for)
            self.last = last
            if rows_for is not None:
                self.rows = rows_for.last
        self.c, self.y, self.J = ct, yt, Jt
        self.it += 1
        if st.adaptive:
            self.hk = min(self.hk * st.grow, st.h_max)
        if first and st.kappa_min is not None:
            self._set_kappa(max(0.5 * st.kappa, st.kappa_min))
        return True

    def _keeps(self, ct: Array) -> bool:
        """Whether a trial may be taken as far as the constraints go: always with a fixed
        kappa; with an adaptive one, where the constraints along the trial's motion are
        violated by no more than ``ctol`` or the current rows' largest violation."""
        if self.st.kappa_min is None or not len(self.bc):
            return True
        now = float(np.max(self.rows.g, initial=0.0)) if self.rows is not None else 0.0
        vals, _ = self.bc.check(ct)
        return not np.any(vals > max(self.st.ctol, now))

    def _set_kappa(self, kappa: float) -> None:
        self.st = replace(self.st, kappa=kappa)
        self.stepper.st = self.st

    def _underflow(self, e: Array, err: float) -> tuple[Array, Array, Array] | None:
        """The step fell below ``h_min``: a slide along the active bounds where ``c`` is no
        KKT point (``(c, y, J)`` there), else None with the status that says why."""
        st, pr = self.st, self.problem
        kkt, slide = kkt_direction(self.J, e, self.rows)
        if kkt == "none" and slide is not None and self.unstick < UNSTICK:
            self.unstick += 1
            moved = self._slide(slide, err)
            if moved is not None:  # along the active bounds, and on
                ct = moved[0]
                yt, Jt = self._task(*pr.kinematics_and_jacobian(ct))
                self.evals += 1
                self.hk = st.h
                return ct, yt, Jt
        if kkt == "none":
            # no step and no slide along the residual lowers ||e||: a KKT point to the
            # looser tolerance is one the linearised bounds block
            kkt = "boundary" if kkt_direction(self.J, e, self.rows, UNDERFLOW_KKT_TOL)[0] == \
                "boundary" else kkt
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
        return None


def summary(bc: BoundConstraints, comps: Sequence[int] | NDArray[np.int64], rows: Rows | None,
             active_rows: NDArray[np.int64] | None = None) -> list[str]:
    """Labels of ``comps`` with the time span of their active rows.

    Parameters
    ----------
    bc : BoundConstraints
        The constraints.
    comps : sequence of int
        The components to name.
    rows : Rows or None
        The rows of the last step.
    active_rows : ndarray of int, optional
        The rows active at the last step.

    Returns
    -------
    list of str
        The labels.
    """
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


class RowsAt:
    """``rows_for(radius)`` at one ``c``: the rows of ``bc`` a step of that length could
    violate, remembering the widest set fetched; ``rows_for.along(dc)`` (where ``bc`` is
    :attr:`~endoik.constraints.BoundConstraints.directional`) the rows the steps ``dc`` asked
    for could violate, gathered. ``last`` is the set returned last.

    Parameters
    ----------
    bc : BoundConstraints
        The constraints.
    c : ndarray
        The configuration.
    guess : float
        The radius fetched at least.
    """

    def __init__(self, bc: BoundConstraints, c: Array, guess: float = 0.0) -> None:
        self.bc, self.c = bc, c
        self.guess = guess
        self.radius = -1.0
        self._widest: Rows | None = None
        self._along: Rows | None = None
        self._keys: set[tuple[int, float]] = set()
        self.last: Rows | None = None

    def __call__(self, radius: float) -> Rows:
        """Rows for steps up to ``radius`` (possibly more: those fetched for a longer one)."""
        if self._widest is None or radius > self.radius:
            self.radius = max(radius, self.guess)
            self._widest = self.bc.rows(self.c, self.radius)
        self.last = self._widest
        return self._widest

    def along(self, dc: Array) -> Rows | None:
        """The rows fetched along the steps asked for so far and along ``dc``: those each
        step could violate and those within ``ACTIVE_TOL`` of their bound, each row once and
        the earlier ones first (a working set's indices stay valid), or None where no family
        screens along a step."""
        if not self.bc.directional:
            return None
        new = self.bc.rows(self.c, FETCH * float(np.linalg.norm(dc)) + 1e-9, along=dc,
                           floor=ACTIVE_TOL)
        if self._along is None:
            self._along, self._keys = new, set(_keys(new))
        else:
            fresh = [i for i, key in enumerate(_keys(new)) if key not in self._keys]
            if fresh:
                old, sel = self._along, np.array(fresh, dtype=np.int64)
                self._keys.update(_keys(new, sel))
                self._along = stacked_rows([old, Rows(new.g[sel], new.G[sel],
                                                      new.margin[sel], new.comp[sel],
                                                      new.t[sel])])
        self.last = self._along
        return self._along


def _keys(rows: Rows, sel: NDArray[np.int64] | None = None) -> list[tuple[int, float]]:
    """``(component, time)`` of each row (of ``sel``), a static row's time -1."""
    comp, t = (rows.comp, rows.t) if sel is None else (rows.comp[sel], rows.t[sel])
    return list(zip(comp.tolist(), np.where(np.isfinite(t), t, -1.0).tolist(), strict=True))


def _norm(e: Array) -> float:
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(e))


def _fixed_violations(rows: Rows | None, ctol: float) -> NDArray[np.int64]:
    """Rows violated that no step can change (zero gradient, e.g. at t = 0)."""
    if rows is None or rows.g.size == 0:
        return np.zeros(0, np.int64)
    still = np.all(rows.G == 0.0, axis=1)
    return np.nonzero(still & (rows.g > ctol))[0]
