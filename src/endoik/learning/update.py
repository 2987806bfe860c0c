"""The update of iterative learning, eq. (11): ``c_{k+1} = c_k - L e_k`` from the measured error.

:class:`LearningUpdate` is the part of a :class:`~endoik.learning.learner.Learner` that, after
the last play of a trial, judges where learning stands (:class:`LearnStatus`), computes the
step of the learning operator (the model's ``L = h J^SRI`` of eq. 13, its Broyden correction,
or a replan; the constrained minimiser of (12) with constraints), shortens it to ``max_move``
and runs the new trial on the model first (the dry run).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError
from endoik.learning.operators import Broyden, Operator, Replan, broyden_update
from endoik.learning.trials import DRY_RUN_HALVINGS, STOPPED, LearnStatus
from endoik.problem.problem import Problem
from endoik.solver.strategies import SRI, Inverse

__all__ = ["LearningUpdate"]

Array = NDArray[np.float64]


class LearningUpdate:
    """The update (11) of a learner from its measured trial, and the dry run of the next.

    The state it works on is the learner's (see :class:`~endoik.learning.learner.Learner`).
    """

    if TYPE_CHECKING:  # the learner's state, set by the learner
        problem: Problem
        yd: Array
        operator: Operator
        inverse: Inverse
        h: float
        tol: float
        max_move: float | None
        max_trials: int | None
        window: int
        floor: float
        div_factor: float
        ctol: float
        spread_given: float | None
        c: Array
        k: int
        plays: list[dict[str, Any]]
        history: list[dict[str, Any]]
        E: Array | None
        ss: float
        dof: int
        floor_run: int
        status: LearnStatus
        message: str
        _bound: Any
        _stepper: Any

    @property
    def spread(self) -> float | None:
        """The measurement spread: given, or estimated from repeated plays (None: unknown)."""
        if self.spread_given is not None:
            return self.spread_given
        return math.sqrt(self.ss / self.dof) if self.dof else None

    def _complete(self, e_model: Array) -> None:
        plays = self.plays
        es = np.array([p["e"] for p in plays])
        e = es.mean(axis=0) if len(plays) > 1 else es[0].copy()
        if len(plays) > 1:
            self.ss += float(np.sum((es - e) ** 2))
            self.dof += len(plays) - 1
        err = float(np.linalg.norm(e))
        rec: dict[str, Any] = {"index": self.k, "c": self.c.copy(), "plays": plays, "e": e,
                               "error": err, "model_error": float(np.linalg.norm(e_model)),
                               "h": None, "move": None, "operator": None}
        prev = self.history[-1] if self.history else None
        self.history.append(rec)
        self.plays = []
        errs = [r["error"] for r in self.history]
        spread = self.spread
        at_floor = spread is not None and err <= self.floor * spread
        self.floor_run = self.floor_run + 1 if at_floor else 0
        play_errs = [float(np.linalg.norm(p["e"])) for p in plays]
        n = len(self.history)
        if all(pe <= self.tol for pe in play_errs):
            self.status = LearnStatus.CONVERGED
            self.message = (f"converged: trial {self.k} measured ||e|| = {err:.3g} <= tol = "
                            f"{self.tol:g} on the plant"
                            + (f" (every one of {len(plays)} plays)" if len(plays) > 1 else "")
                            + f" after {n} trials; open loop {errs[0]:.3g}")
        elif n > 1 and err > self.div_factor * errs[0]:
            self.status = LearnStatus.DIVERGED
            self.message = (f"diverged: trial {self.k} measured ||e|| = {err:.3g}, more than "
                            f"{self.div_factor:g} times the open-loop {errs[0]:.3g}; "
                            f"{LearnStatus.DIVERGED.fix}")
        elif at_floor and self.floor_run >= self.window:
            self.status = LearnStatus.NOISE_FLOOR
            self.message = (f"noise_floor: the measured ||e|| stayed within {self.floor:g} "
                            f"spreads ({spread:.3g}) for {self.floor_run} trials (last "
                            f"{err:.3g}, tol = {self.tol:g}); {LearnStatus.NOISE_FLOOR.fix}")
        elif self.max_trials is not None and n >= self.max_trials:
            self.status = LearnStatus.MAX_TRIALS
            self.message = (f"max_trials: {n} trials measured, last ||e|| = {err:.3g} > tol = "
                            f"{self.tol:g} (open loop {errs[0]:.3g}); "
                            f"{LearnStatus.MAX_TRIALS.fix}")
        else:
            self.status = LearnStatus.RUNNING
            self.message = (f"running: trial {self.k} measured ||e|| = {err:.3g} (open loop "
                            f"{errs[0]:.3g}, tol = {self.tol:g})")
        if self.status in STOPPED:
            return
        h = self.h / (1 + self.floor_run) if self.floor_run else self.h
        dc, used = self._step(rec, prev, h)
        if self.max_move is not None:
            move = self.problem.norm(dc)
            if move > self.max_move:
                dc = dc * (self.max_move / move)
        c_new, halvings, why = self._dry_run(self.c, dc)
        rec["h"], rec["operator"] = h, used
        if c_new is None:
            self.status = LearnStatus.REFUSED
            self.message = (f"refused: the next trial's motion fails its dry run on the model "
                            f"({why}), even with the step halved {halvings} times; "
                            f"{LearnStatus.REFUSED.fix}")
            return
        rec["move"] = self.problem.norm(c_new - self.c)
        self.c = c_new
        self.k += 1

    def _step(self, rec: dict[str, Any], prev: dict[str, Any] | None, h: float
              ) -> tuple[Array, str]:
        """The step ``dc`` of the operator from the measured error, and the operator used."""
        pr, c, e = self.problem, self.c, rec["e"]
        op = self.operator
        if isinstance(op, Replan):
            return self._replan(rec, h), "replan"
        _e_model, J = pr.error_and_jacobian(c, self.yd)
        used = "model"
        if isinstance(op, Broyden) and prev is not None:
            if rec["error"] > prev["error"]:
                self.E = None
                used = "model (safeguard)"
            else:
                dcp = c - prev["c"]
                if pr.norm(dcp) > op.min_move:
                    E0 = np.zeros_like(J) if self.E is None else self.E
                    self.E = broyden_update(E0, J, pr.M, dcp, e - prev["e"])
                if self.E is not None:
                    J = J + self.E
                    used = "broyden"
        if self._stepper is not None:
            from endoik.solver.constrained_iteration import RowsAt

            out = self._stepper.step(c, J, e, h, RowsAt(self._bound, c))
            return np.asarray(out.dc, dtype=np.float64), used + (" (constrained)"
                                                                 if out.mode != "free" else "")
        Minv = None if pr.euclid else pr.Minv
        return -h * (self.inverse.matrix(J, Minv) @ e), used

    def _replan(self, rec: dict[str, Any], h: float) -> Array:
        """The model solved for the shifted target ``y_d - h (y_k - K(c_k))`` from ``c_k``."""
        from endoik.solver.solver import solve

        pr = self.problem
        op = self.operator
        assert isinstance(op, Replan)
        e_model = pr.error(self.c, self.yd)
        if pr.task is None:
            shifted = self.yd - h * (rec["e"] - e_model)
        else:
            # the task error is linear in the targets of linear and angle components
            shifted = self.yd.copy()
            for (_code, _ri, ti, ei), w in zip(pr.task.spec, pr.task.weights, strict=True):
                shifted[ti] -= h * (rec["e"][ei] - e_model[ei]) / w
        kappa = self.inverse.kappa if isinstance(self.inverse, SRI) else 0.5
        res = solve(pr, shifted, self.c, kappa=kappa, h=0.5, tol=op.tol, max_iter=op.max_iter)
        return np.asarray(res.c - self.c, dtype=np.float64)

    def _check(self, c: Array) -> str | None:
        """Why the model's motion at ``c`` is refused (None: it passes the dry run)."""
        y = self.problem.kinematics(c)
        if not np.all(np.isfinite(y)):
            return "the model's motion is not finite"
        if self._bound is not None:
            vals, ats = self._bound.check(c)
            bad = [k for k in range(len(vals)) if not vals[k] <= self.ctol]
            if bad:
                k = bad[0]
                at = "" if not math.isfinite(ats[k]) else f" at t = {ats[k]:.4g}"
                return f"{self._bound.labels[k]} violated by {vals[k]:.3g}{at}"
        return None

    def _dry_run(self, c: Array, dc: Array) -> tuple[Array | None, int, str]:
        why = ""
        for halvings in range(DRY_RUN_HALVINGS + 1):
            c_new = v.own(c + dc)
            why = self._check(c_new) or ""
            if not why:
                return c_new, halvings, ""
            dc = 0.5 * dc
        return None, DRY_RUN_HALVINGS, why

    def _dry_run_or_raise(self, c: Array) -> None:
        why = self._check(v.own(np.array(c, dtype=np.float64)))
        if why:
            raise InvalidInputError("c0", "the open-loop plan", f"a motion that passes its dry "
                                    f"run on the model ({why})")
