"""Iterative learning on the plant, eq. (11): trials played on a robot, the error measured there.

The paper derives the SRI algorithm as iterative learning control: ``c_{k+1} = c_k - L e_k``
with the optimal operator ``L = h J^SRI(c_k)`` of Theorem 3.1 (eq. 13). A solve runs every
"trial" on the model; a :class:`Learner` runs them on the plant. Each trial's motion is played
on the robot (or a simulation), the end effector is measured at ``T``, and the update uses
that *measured* error with the model's Jacobian (or another operator, see
:mod:`endoik.learning.operators`). A real trial takes minutes and is run by a ROS node or a
person, so the learner is driven by ask/tell::

    learner = ek.Learner(problem, target)
    while learner.status == "running":
        trial = learner.ask()              # trial.c, trial.index, trial.motion (a table)
        measured = play_and_measure(trial)  # the end effector at T, in the world frame
        learner.tell(measured)

and :func:`learn` runs that loop against a callable plant. The history saves to JSON
(:meth:`Learner.save`, written atomically) and a learner resumes from it bit for bit
(:meth:`Learner.load`).

Safety, because these are motions of a real machine: every new trial moves ``c`` by at most
``max_move`` in the problem's norm ``||.||_M``; with constraints on the problem the step is the
constrained minimiser of (12) with the measured error (:mod:`endoik.solve.constrained`), and every
new
trial is run on the model first (a dry run) and refused if that motion violates a constraint;
a measurement that is not finite, has the wrong shape or jumps implausibly far from the model's
prediction is refused with an :class:`~endoik.errors.InvalidInputError` and the history is left
as it was.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError, NonFiniteError
from endoik.learning.operators import Broyden, Operator, Replan, broyden_update, resolve_operator
from endoik.problem.problem import Problem
from endoik.solve.strategies import INVERSES, SRI, FixedStep, Inverse, resolve

if TYPE_CHECKING:
    import pandas as pd

    from endoik.solve.result import SolveResult

__all__ = ["FORMAT", "LearnResult", "LearnStatus", "Learner", "Measurement", "Trial", "learn"]

Array = NDArray[np.float64]
#: The ``format`` entry of a saved history.
FORMAT = "endoik-learning/1"


class LearnStatus(StrEnum):
    """Where learning stands after the last measured trial (a member is its own string).

    ``CONVERGED`` is a promise about the robot: every play of the last trial was *measured*
    within ``tol`` of the target. ``NOISE_FLOOR``: the measured error has stayed at the level
    of the measurement spread for ``window`` trials; it is not converged, and not a failure
    (more trials cannot be told apart from noise). ``MAX_TRIALS``: the trial budget is spent.
    ``REFUSED``: the next trial's dry run on the model violated a constraint or was not finite
    even at a much shortened step, so no motion is handed out. ``DIVERGED``: the measured
    error grew past ``div_factor`` times the open-loop plan's; learning stops for safety.
    """

    RUNNING = "running"
    CONVERGED = "converged"
    NOISE_FLOOR = "noise_floor"
    MAX_TRIALS = "max_trials"
    REFUSED = "refused"
    DIVERGED = "diverged"

    @property
    def fix(self) -> str:
        """What to change when learning ends with this status."""
        return _FIXES[self]


_FIXES = {
    LearnStatus.RUNNING: "",
    LearnStatus.CONVERGED: "",
    LearnStatus.NOISE_FLOOR: "the error is at the level of the measurement noise: measure "
                             "more precisely (or average repeats) to go lower",
    LearnStatus.MAX_TRIALS: "raise `trials` (or `max_trials`), or lower `kappa`",
    LearnStatus.REFUSED: "relax the binding constraints, lower `max_move`, or move the target",
    LearnStatus.DIVERGED: "lower `h` or raise `kappa`; check that the measurement is of the "
                          "end effector at T in the frame of the target",
}
#: Statuses after which :meth:`Learner.ask` hands out no further trial.
STOPPED = (LearnStatus.REFUSED, LearnStatus.DIVERGED, LearnStatus.MAX_TRIALS)
#: How many times a step whose dry run fails is halved before the trial is refused.
DRY_RUN_HALVINGS = 6


@dataclass(frozen=True)
class Measurement:
    """What a plant returns: the end effector measured at T (a task vector, or a 4x4 pose for
    a pose task) and optionally the platform's measured start posture (n,)."""

    value: Any
    start: Any = None


@dataclass(frozen=True, repr=False)
class Trial:
    """One trial to play on the plant.

    Attributes
    ----------
    index : int
        The trial number (0 is the open-loop plan).
    play : int
        Which play of this trial it is (``repeats`` plays are asked of each trial).
    c : ndarray, shape (s,)
        The endogenous configuration ``(lambda, x)`` of the motion.
    problem : Problem
        The model the motion was planned on.
    target : ndarray
        The flat target vector.
    rate : float or None
        Sampling of :attr:`motion` (None: the RK4 grid).
    """

    index: int
    play: int
    c: Array
    problem: Problem = field(compare=False)
    target: Array = field(compare=False)
    rate: float | None = None

    @cached_property
    def result(self) -> SolveResult:
        """The trial as a :class:`~endoik.SolveResult` of the model, for every export of
        :mod:`endoik.io.export`; its status reads ``"learning trial k"`` (the model's status
        would say nothing about the plant)."""
        from endoik.solve.result import Settings, SolveResult

        e = self.problem.error(self.c, self.target)
        err = float(np.linalg.norm(e))
        return SolveResult(
            status=f"learning trial {self.index}",  # type: ignore[arg-type]
            c=self.c.copy(),
            iterations=0, error_norms=np.array([err]), error=e, target=self.target,
            c0=self.c.copy(), settings=Settings(SRI(0.1), FixedStep(1.0), 1e-6, 0),
            time_s=0.0, evaluations=1,
            message=f"learning trial {self.index}: the model's own error is {err:.3g} (what "
                    "counts is the error measured on the plant)",
            problem=self.problem)

    @cached_property
    def motion(self) -> pd.DataFrame:
        """The motion to play, as the table :func:`endoik.io.export.to_dataframe` gives (``t``,
        posture, controls, arm joints, the model's task coordinates)."""
        from endoik.io.export import to_dataframe

        df = to_dataframe(self.result, self.rate)
        df.attrs["trial"] = self.index
        return df

    def export(self, path: str | Path) -> Path:
        """Write the motion by the file name's ending (see :data:`endoik.io.export.FORMATS`)."""
        from endoik.io.export import export

        return export(self.result, path, self.rate)

    def __repr__(self) -> str:
        return f"Trial(index={self.index}, play={self.play}, s={self.c.size})"


@dataclass(frozen=True, repr=False)
class LearnResult:
    """Outcome of learning on a plant. Print it for a summary.

    Attributes
    ----------
    status : LearnStatus
        How learning ended (``converged`` only when the plant was measured within ``tol``).
    message : str
        The status in words, with what to change.
    c : ndarray, shape (s,)
        The configuration of the last measured trial (the one the status is about).
    c_next : ndarray or None
        The next trial's configuration, not yet played (None when none is handed out).
    error_norms : ndarray, shape (trials,)
        The measured error norm per trial (mean over its plays), the open-loop plan's first.
    model_errors : ndarray, shape (trials,)
        The model's own error norm ``||K(c_k) - y_d||`` per trial.
    measurements : tuple of ndarray
        Each trial's measurements, one row per play (flat target vectors).
    spread : float or None
        The measurement spread (rms of a play's error about its trial's mean), if known.
    history : tuple of dict
        Every trial's record (see :meth:`Learner.save`).
    """

    status: LearnStatus
    message: str
    c: Array
    c_next: Array | None
    error_norms: Array
    model_errors: Array
    measurements: tuple[Array, ...]
    spread: float | None
    history: tuple[dict[str, Any], ...] = field(compare=False)

    @property
    def converged(self) -> bool:
        """Whether the last trial was measured within ``tol`` on the plant."""
        return self.status == LearnStatus.CONVERGED

    @property
    def trials(self) -> int:
        """How many trials were measured."""
        return int(self.error_norms.size)

    def __str__(self) -> str:
        errs = ", ".join(f"{e:.3g}" for e in self.error_norms)
        return f"LearnResult({self.status}): {self.message}\n  measured ||e||: [{errs}]"

    __repr__ = __str__


def _inverse_from(spec: Mapping[str, Any]) -> Inverse:
    spec = dict(spec)
    return INVERSES[spec.pop("name")](**spec)


def _at_start(problem: Problem, q0: Array) -> Problem:
    """The same problem started from ``q0`` (sharing the compiled kernels)."""
    from endoik.kernels.adapter import Engine

    new = copy.copy(problem)
    new.__dict__["q0"] = v.own(np.array(q0, dtype=np.float64))
    new.__dict__["_refined"] = {}
    engine = Engine(new)
    engine._module = problem.engine.module
    new.__dict__["_engine"] = engine
    return new


def _json_roundtrip(data: Any) -> Any:
    from endoik._io import to_json

    return json.loads(to_json(data, indent=None))


def _read_history(path: str | Path) -> dict[str, Any]:
    """The JSON object of a learning history, or a clear error naming ``path``."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError("path", str(path), f"a readable learning history "
                                f"({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InvalidInputError("path", str(path), f"a learning history (format "
                                f"{FORMAT!r})")
    return data


class Learner:
    """Iterative learning control on a plant with ask/tell, eq. (11) with ``L = h J^SRI``.

    Parameters
    ----------
    problem : Problem
        The model the trials are planned on (the plant is never seen).
    target : array_like
        The target ``y_d`` (a 4x4 pose for a pose task).
    c0 : array_like, optional
        Trial 0, the open-loop plan. None: the model is solved for the target from
        ``problem.default_start()`` (``plan_tol``) and its solution is trial 0.
    operator : Operator or str, optional
        ``"model"`` (default, eq. 13 with the model Jacobian), ``"broyden"`` (secant
        correction with a safeguard) or ``"replan"`` (the model solved for the shifted
        target), see :mod:`endoik.learning.operators`.
    inverse : Inverse, optional
        The Jacobian inverse of the step, default ``SRI(0.1)``.
    step : FixedStep or float, optional
        The learning gain h, default ``FixedStep(1.0)``.
    kappa, h : float, optional
        The paper's shorthand for ``inverse=SRI(kappa)`` and ``step=FixedStep(h)``.
    tol : float
        ``converged`` when every play of a trial is measured within ``tol`` (task units).
    max_move : float, optional
        Largest ``||c_{k+1} - c_k||_M`` of one update (a longer step is shortened).
    max_trials : int, optional
        After this many measured trials learning ends (``max_trials`` unless converged or
        at the noise floor).
    repeats : int
        Plays of each trial (their errors are averaged; their spread estimates the noise).
    probe : int, optional
        Plays of trial 0, the open-loop plan (default ``repeats``): the spread of repeated
        identical trials.
    spread : float, optional
        A known measurement spread (rms norm of one play's error about the mean), used in
        place of the estimate.
    max_jump : float, optional
        A measurement whose error differs from the model's own error at the trial by more than
        this is refused. None: ``jump_factor`` times the largest such difference seen so far
        (at least ``10 tol``); no bound on the first trial.
    rate : float, optional
        Sampling of each trial's motion table in Hz (None: the RK4 grid).
    window : int
        ``noise_floor`` after this many trials in a row at most ``floor`` spreads.
    floor : float
        A trial is at the noise floor when its measured error is at most ``floor`` times the
        spread; the step is then ``h / (1 + j)`` on the j-th such trial in a row.
    div_factor : float
        ``diverged`` when the measured error exceeds this times the open-loop plan's.
    ctol : float
        Largest accepted constraint value in the dry run.
    plan_tol : float
        Tolerance of the open-loop plan's solve (``c0`` None).
    options : mapping, optional
        The problem's build options (:func:`endoik.io.config.build_problem`), saved with the
        history so that :meth:`load` can rebuild the problem.

    Raises
    ------
    InvalidInputError
        A parameter out of range, or ``c0`` None and the model's plan did not converge.

    Examples
    --------
    >>> import endoik as ek
    >>> from endoik.learning.plants import ModelPlant
    >>> pr = ek.Problem(ek.models.unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    >>> plant = ModelPlant(pr, gains=[1.05, 0.97])     # a robot whose wheels are off by 5 %
    >>> learner = ek.Learner(pr, [1.2, 0.6], tol=1e-6)  # doctest: +SKIP
    >>> while learner.status == "running":             # doctest: +SKIP
    ...     learner.tell(plant(learner.ask()))
    """

    def __init__(self, problem: Problem, target: Any, c0: Any = None, *, operator: Any = None,
                 inverse: Any = None, step: Any = None, kappa: float | None = None,
                 h: float | None = None, tol: float = 1e-3, max_move: float | None = None,
                 max_trials: int | None = None, repeats: int = 1, probe: int | None = None,
                 spread: float | None = None, max_jump: float | None = None,
                 jump_factor: float = 10.0, rate: float | None = None, window: int = 3,
                 floor: float = 3.0, div_factor: float = 10.0, ctol: float = 1e-9,
                 plan_tol: float = 1e-9, options: Mapping[str, Any] | None = None,
                 _state: Mapping[str, Any] | None = None) -> None:
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        self.problem = problem
        self.yd = problem.target(target)
        self.operator: Operator = resolve_operator(operator)
        if isinstance(self.operator, Replan) and problem.task is not None \
                and problem.task.has_rotation:
            raise InvalidInputError("operator", "replan", "'model' or 'broyden' for a task "
                                    "with a rotation (a shifted target must be a pose)")
        if isinstance(step, (int, float)) and not isinstance(step, bool):
            step = FixedStep(step)
        inv0 = inverse if inverse is not None or kappa is not None else SRI(0.1)
        step0 = step if step is not None or h is not None else FixedStep(1.0)
        self.inverse, rule = resolve(inv0, step0, kappa=kappa, h=h)
        if not isinstance(rule, FixedStep):
            raise InvalidInputError("step", step, "FixedStep(h) or a number: the gain of a "
                                    "trial cannot be searched for on a plant")
        self.h = rule.h
        self.tol = v.real("tol", tol, low=0.0, low_open=True)
        self.max_move = None if max_move is None else v.real("max_move", max_move, low=0.0,
                                                              low_open=True)
        self.max_trials = None if max_trials is None else v.integer("max_trials", max_trials,
                                                                    low=1, high=1_000_000)
        self.repeats = v.integer("repeats", repeats, low=1, high=1000)
        self.probe = self.repeats if probe is None else v.integer("probe", probe, low=1,
                                                                  high=1000)
        self.spread_given = None if spread is None else v.real("spread", spread, low=0.0,
                                                               low_open=True)
        self.max_jump = None if max_jump is None else v.real("max_jump", max_jump, low=0.0,
                                                              low_open=True)
        self.jump_factor = v.real("jump_factor", jump_factor, low=1.0)
        self.rate = None if rate is None else v.real("rate", rate, low=0.0, low_open=True)
        self.window = v.integer("window", window, low=1, high=1000)
        self.floor = v.real("floor", floor, low=0.0, low_open=True)
        self.div_factor = v.real("div_factor", div_factor, low=1.0)
        self.ctol = v.real("ctol", ctol, low=0.0)
        self.plan_tol = v.real("plan_tol", plan_tol, low=0.0, low_open=True)
        self.options = None if options is None else dict(options)
        self._bound: Any = None
        self._stepper: Any = None
        if problem.constraints:
            from endoik.constraints import bind
            from endoik.solve.constrained import _opts, _Stepper
            from endoik.solve.result import Settings

            self._bound = bind(problem, list(problem.constraints))
            st = _opts(Settings(self.inverse, FixedStep(self.h), self.tol, 0), ctol=self.ctol,
                       factor=10, window=30, stall_rtol=1e-5)
            self._stepper = _Stepper(problem, st, None)
        if _state is not None:
            self._restore(_state)
            return
        self.plan_message = "trial 0 is the given c0"
        if c0 is None:
            from endoik.solve.solver import solve

            res = solve(problem, target, tol=self.plan_tol)
            if not res.converged:
                raise InvalidInputError("c0", None, f"a start: the model's open-loop plan did "
                                        f"not converge ({res.message}); give c0")
            c_first = res.c
            self.plan_message = f"trial 0 is the model's plan ({res.message})"
        else:
            c_first = problem.config(c0, "c0")
        self._dry_run_or_raise(c_first)
        self.c = v.own(np.array(c_first, dtype=np.float64))
        self.k = 0
        self.plays: list[dict[str, Any]] = []
        self.history: list[dict[str, Any]] = []
        self.E: Array | None = None
        self.ss = 0.0
        self.dof = 0
        self.floor_run = 0
        self.status = LearnStatus.RUNNING
        self.message = "running: trial 0 (the open-loop plan) to play; " + self.plan_message

    # --- ask / tell ---------------------------------------------------------------------------
    @property
    def plays_needed(self) -> int:
        """Plays of the pending trial before the update."""
        return self.probe if self.k == 0 else self.repeats

    @property
    def spread(self) -> float | None:
        """The measurement spread: given, or estimated from repeated plays (None: unknown)."""
        if self.spread_given is not None:
            return self.spread_given
        return math.sqrt(self.ss / self.dof) if self.dof else None

    def ask(self) -> Trial:
        """The next trial to play (the same one until all its plays are told).

        Raises
        ------
        InvalidInputError
            Learning has stopped (status ``refused``, ``diverged`` or ``max_trials``).
        """
        if self.status in STOPPED:
            raise InvalidInputError("learner", str(self.status), f"a learner still handing out "
                                    f"trials; it stopped: {self.message}")
        return Trial(index=self.k, play=len(self.plays), c=self.c.copy(), problem=self.problem,
                     target=self.yd, rate=self.rate)

    def _raw(self, measured: Any) -> tuple[Array, Array]:
        """``(flat, raw)``: the measurement as a flat target vector and as raw outputs (r,)
        (the model's outputs at the trial with the measured components written in)."""
        pr = self.problem
        task = pr.task
        if task is None:
            flat = v.vector("measured", measured, pr.r)
            return flat, flat.copy()
        flat = task.target(measured, "measured")
        raw = pr.kinematics(self.c).copy()
        for code, ri, ti, _ei in task.spec:
            if code == 2:
                raw[ri], raw[ri + 1] = math.cos(flat[ti]), math.sin(flat[ti])
            elif code == 3:
                raw[ri:ri + 9] = flat[ti:ti + 9]
            else:
                raw[ri] = flat[ti]
        return flat, raw

    def measured_error(self, measured: Any, start: Any = None) -> Array:
        """The error ``e_k`` (dim,) of a measurement of the pending trial, relative to where
        the platform really started when ``start`` (n,) is given: the model's prediction of
        the start's effect, ``K_start(c_k) - K_q0(c_k)``, is taken off the measurement.

        Raises
        ------
        ShapeError, NonFiniteError
            The measurement or start has the wrong shape or is not finite.
        """
        pr = self.problem
        _flat, raw = self._raw(measured)
        if start is not None:
            qs = v.vector("start", start, pr.n)
            if pr.n:
                raw = raw - (_at_start(pr, qs).kinematics(self.c) - pr.kinematics(self.c))
        return pr.task_error(raw, self.yd)

    def tell(self, measured: Any, start: Any = None) -> LearnStatus:
        """Record the measurement of the pending trial; after its last play, compute the next.

        Parameters
        ----------
        measured : array_like or Measurement
            The end effector at T in the target's frame: a task vector (dim,), or a 4x4 pose
            for a pose task (raw outputs (r,) without a task); or a :class:`Measurement`
            holding it and the start.
        start : array_like, optional
            The platform's measured start posture (n,); the error is then taken relative to
            where the robot really started.

        Returns
        -------
        LearnStatus
            The status after this measurement.

        Raises
        ------
        InvalidInputError
            Not finite, wrong shape, or farther from the model's prediction than the jump
            bound; learning has stopped. The history is unchanged.
        """
        if isinstance(measured, Measurement):
            if start is not None:
                raise InvalidInputError("start", start, "None when measured is a Measurement "
                                        "(it carries its own start)")
            measured, start = measured.value, measured.start
        if self.status in STOPPED:
            raise InvalidInputError("learner", str(self.status), f"a learner still taking "
                                    f"measurements; it stopped: {self.message}")
        flat, _raw = self._raw(measured)
        e = self.measured_error(measured, start)
        if not np.all(np.isfinite(e)):
            raise NonFiniteError("measured", measured, "a finite measurement")
        e_model = self.problem.error(self.c, self.yd)
        jump = float(np.linalg.norm(e - e_model))
        bound = self._jump_bound()
        if bound is not None and jump > bound:
            raise InvalidInputError("measured", flat.tolist(), f"a measurement within "
                                    f"{bound:.3g} of the model's prediction at trial {self.k} "
                                    f"(it is {jump:.3g} away: a wrong frame, a lost marker or "
                                    "a failed trial?); raise max_jump if it is real")
        self.plays.append({"measured": flat, "start": None if start is None else
                           v.vector("start", start, self.problem.n), "e": e, "jump": jump})
        if len(self.plays) < self.plays_needed:
            return self.status
        self._complete(e_model)
        return self.status

    def _jump_bound(self) -> float | None:
        if self.max_jump is not None:
            return self.max_jump
        seen = [p["jump"] for rec in self.history for p in rec["plays"]]
        seen += [p["jump"] for p in self.plays]
        if not seen:
            return None
        return self.jump_factor * max(max(seen), 10.0 * self.tol)

    # --- the update ---------------------------------------------------------------------------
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
            from endoik.solve.constrained import _RowsAt

            out = self._stepper.step(c, J, e, h, _RowsAt(self._bound, c))
            return np.asarray(out.dc, dtype=np.float64), used + (" (constrained)"
                                                                 if out.mode != "free" else "")
        Minv = None if pr.euclid else pr.Minv
        return -h * (self.inverse.matrix(J, Minv) @ e), used

    def _replan(self, rec: dict[str, Any], h: float) -> Array:
        """The model solved for the shifted target ``y_d - h (y_k - K(c_k))`` from ``c_k``."""
        from endoik.solve.solver import solve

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

    # --- results and history ------------------------------------------------------------------
    @property
    def error_norms(self) -> Array:
        """The measured error norm per completed trial."""
        return np.array([r["error"] for r in self.history])

    def result(self) -> LearnResult:
        """The learning so far as a :class:`LearnResult`."""
        last = self.history[-1] if self.history else None
        return LearnResult(
            status=self.status, message=self.message,
            c=(last["c"] if last is not None else self.c).copy(),
            c_next=None if self.status in STOPPED else self.c.copy(),
            error_norms=self.error_norms,
            model_errors=np.array([r["model_error"] for r in self.history]),
            measurements=tuple(np.array([p["measured"] for p in r["plays"]])
                               for r in self.history),
            spread=self.spread, history=tuple(self._records()))

    def _records(self) -> list[dict[str, Any]]:
        def play(p: dict[str, Any]) -> dict[str, Any]:
            return {"measured": p["measured"].tolist(),
                    "start": None if p["start"] is None else p["start"].tolist(),
                    "e": p["e"].tolist(), "jump": p["jump"]}

        return [{**r, "c": r["c"].tolist(), "e": r["e"].tolist(),
                 "plays": [play(p) for p in r["plays"]]} for r in self.history]

    def settings(self) -> dict[str, Any]:
        """The learner's settings, JSON-ready."""
        return {"operator": self.operator.describe(), "inverse": self.inverse.describe(),
                "h": self.h, "tol": self.tol, "max_move": self.max_move,
                "max_trials": self.max_trials, "repeats": self.repeats, "probe": self.probe,
                "spread": self.spread_given, "max_jump": self.max_jump,
                "jump_factor": self.jump_factor, "rate": self.rate, "window": self.window,
                "floor": self.floor, "div_factor": self.div_factor, "ctol": self.ctol,
                "plan_tol": self.plan_tol}

    def to_dict(self) -> dict[str, Any]:
        """Everything a learner is: problem, target, settings, state and history."""
        return {
            "format": FORMAT, "problem": self.problem.describe(), "options": self.options,
            "target": self.yd.tolist(), "settings": self.settings(), "plan": self.plan_message,
            "state": {"c": self.c.tolist(), "k": self.k,
                      "plays": [{"measured": p["measured"].tolist(),
                                 "start": None if p["start"] is None else p["start"].tolist(),
                                 "e": p["e"].tolist(), "jump": p["jump"]} for p in self.plays],
                      "E": None if self.E is None else self.E.tolist(), "ss": self.ss,
                      "dof": self.dof, "floor_run": self.floor_run,
                      "status": str(self.status), "message": self.message},
            "history": self._records(),
        }

    def save(self, path: str | Path) -> Path:
        """Write the history and state as JSON, atomically (a reader sees the old file or the
        new one); :meth:`load` resumes from it bit for bit (floats are written exactly)."""
        from endoik._io import write_json

        write_json(path, self.to_dict())
        return Path(path)

    @staticmethod
    def saved_options(path: str | Path) -> dict[str, Any]:
        """The build options of the problem a history at ``path`` was recorded with.

        Parameters
        ----------
        path : str or Path
            A file written by :meth:`save`.

        Returns
        -------
        dict
            The options of :func:`endoik.io.config.build_problem`, as the command line saved them.

        Raises
        ------
        InvalidInputError
            Not a learning history, or one that holds no build options.
        """
        data = _read_history(path)
        if not data.get("options"):
            raise InvalidInputError("path", str(path), "a learning history with the problem's "
                                    "build options (this one was made in Python: pass its "
                                    "Problem to Learner.load)")
        return dict(data["options"])

    @classmethod
    def load(cls, path: str | Path, problem: Problem | None = None) -> Learner:
        """The learner saved at ``path``, resumed exactly where it was.

        Parameters
        ----------
        path : str or Path
            A file written by :meth:`save`.
        problem : Problem
            The problem it was recorded with (for a history the command line wrote,
            ``endoik.io.config.build_problem(Learner.saved_options(path))``).

        Raises
        ------
        InvalidInputError
            Not a learning history, or ``problem`` differs from the recorded one.
        """
        data = _read_history(path)
        if problem is None:
            raise InvalidInputError("problem", None, "the Problem the history was recorded "
                                    "with (endoik.io.config.build_problem("
                                    "Learner.saved_options(path)) rebuilds it from the saved build "
                                    "options)")
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        if _json_roundtrip(problem.describe()) != data["problem"]:
            raise InvalidInputError("problem", problem, f"the problem the history in {path} "
                                    "was recorded with")
        st = dict(data["settings"])
        return cls(problem, data["target"], operator=resolve_operator(st.pop("operator")),
                   inverse=_inverse_from(st.pop("inverse")), step=FixedStep(st.pop("h")),
                   options=data.get("options"), _state=data, **st)

    def _restore(self, data: Mapping[str, Any]) -> None:
        def play(p: Mapping[str, Any]) -> dict[str, Any]:
            return {"measured": np.array(p["measured"], dtype=np.float64),
                    "start": None if p["start"] is None else np.array(p["start"],
                                                                       dtype=np.float64),
                    "e": np.array(p["e"], dtype=np.float64), "jump": float(p["jump"])}

        s = data["state"]
        self.plan_message = data.get("plan", "")
        self.c = v.own(np.array(s["c"], dtype=np.float64))
        self.k = int(s["k"])
        self.plays = [play(p) for p in s["plays"]]
        self.E = None if s["E"] is None else np.array(s["E"], dtype=np.float64)
        self.ss = float(s["ss"])
        self.dof = int(s["dof"])
        self.floor_run = int(s["floor_run"])
        self.status = LearnStatus(s["status"])
        self.message = s["message"]
        self.history = [{**r, "c": np.array(r["c"], dtype=np.float64),
                         "e": np.array(r["e"], dtype=np.float64),
                         "plays": [play(p) for p in r["plays"]]} for r in data["history"]]

    def __repr__(self) -> str:
        return (f"Learner({self.problem.model.name!r}, trial={self.k}, status={self.status!s}, "
                f"operator={self.operator.name!r})")


def learn(problem: Problem, plant: Callable[[Trial], Any], target: Any, c0: Any = None, *,
          trials: int = 10, tol: float = 1e-3, **options: Any) -> LearnResult:
    """Iterative learning (11) with ``L = h J^SRI`` against a plant, blocking.

    Parameters
    ----------
    problem : Problem
        The model.
    plant : callable
        ``plant(trial) -> measured``: plays ``trial.motion`` and returns the end effector at
        T (a task vector, a 4x4 pose for a pose task, or a :class:`Measurement` with the
        measured start posture).
    target : array_like
        The target ``y_d``.
    c0 : array_like, optional
        Trial 0 (None: the model's own converged plan).
    trials : int
        Most trials measured (a trial played ``repeats`` times counts once).
    tol : float
        ``converged`` when a trial is measured within ``tol``.
    **options
        Any keyword of :class:`Learner` (``operator``, ``kappa``, ``h``, ``max_move``,
        ``repeats``, ``probe``, ``spread``, ...).

    Returns
    -------
    LearnResult
        Ends at ``converged``, ``noise_floor``, ``max_trials``, ``refused`` or ``diverged``.

    Examples
    --------
    >>> res = ek.learn(problem, plant, [1.0, 0.5], trials=5)  # doctest: +SKIP
    >>> res.error_norms                                        # doctest: +SKIP
    """
    if not callable(plant):
        raise InvalidTypeError("plant", plant, "a callable plant(trial) -> measured")
    learner = Learner(problem, target, c0, tol=tol, max_trials=trials, **options)
    return run(learner, plant)


def run(learner: Learner, plant: Callable[[Trial], Any]) -> LearnResult:
    """Drive ``learner`` with ``plant`` until its status is no longer ``running``."""
    while True:
        trial = learner.ask()
        learner.tell(plant(trial))
        if learner.status != LearnStatus.RUNNING and not learner.plays:
            return learner.result()

