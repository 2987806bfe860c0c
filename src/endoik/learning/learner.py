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
constrained minimiser of (12) with the measured error (:mod:`endoik.solver.constrained`), and every
new
trial is run on the model first (a dry run) and refused if that motion violates a constraint;
a measurement that is not finite, has the wrong shape or jumps implausibly far from the model's
prediction is refused with an :class:`~endoik.errors.InvalidInputError` and the history is left
as it was.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError, NonFiniteError
from endoik.learning.history import (
    FORMAT,
    json_roundtrip,
    play_from_record,
    play_record,
    read_history,
)
from endoik.learning.operators import Operator, Replan, resolve_operator
from endoik.learning.options import LearnOptions, with_keywords
from endoik.learning.trials import (
    STOPPED,
    LearnResult,
    LearnStatus,
    Measurement,
    Trial,
)
from endoik.learning.update import LearningUpdate
from endoik.problem.problem import Problem
from endoik.solver.strategies import INVERSES, SRI, FixedStep, Inverse, resolve

__all__ = ["FORMAT", "LearnOptions", "LearnResult", "LearnStatus", "Learner", "Measurement",
           "Trial", "learn", "run"]

Array = NDArray[np.float64]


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


class Learner(LearningUpdate):
    """Iterative learning control on a plant with ask/tell, eq. (11) with ``L = h J^SRI``.

    Parameters
    ----------
    problem : Problem
        The model the trials are planned on (the plant is never seen), on a fixed horizon.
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
    settings : LearnOptions, optional
        The settings above at once (a keyword given beside it takes its place).

    Raises
    ------
    InvalidInputError
        A parameter out of range, a problem timed automatically (``T='auto'``: give it its
        ``T``), or ``c0`` None and the model's plan did not converge.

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

    def __init__(self, problem: Problem, target: Any, c0: Any = None, *,
                 settings: LearnOptions | None = None, options: Mapping[str, Any] | None = None,
                 _state: Mapping[str, Any] | None = None, **keywords: Any) -> None:
        opts = with_keywords(LearnOptions() if settings is None else settings, keywords,
                             "Learner.__init__()")
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        if problem.timing == "auto":
            # a timed solve returns c on a horizon of its own: played on this problem's T = 1
            # it would be another motion, and every trial is learned on one horizon
            raise InvalidInputError("problem", problem, "a problem of a fixed horizon (with "
                                    "T='auto' each solve is timed to a horizon of its own, "
                                    "while the trials are played and learned on one): give "
                                    "it its T, such as the timed plan's, "
                                    "ek.solve(problem, target).problem.T")
        self.problem = problem
        self.yd = problem.target(target)
        self._configure(opts)
        self.options = None if options is None else dict(options)
        self._bound: Any = None
        self._stepper: Any = None
        if problem.constraints:
            from endoik.constraints import bind
            from endoik.solver.constrained_step import Stepper, step_options
            from endoik.solver.result import Settings

            self._bound = bind(problem, list(problem.constraints))
            st = step_options(Settings(self.inverse, FixedStep(self.h), self.tol, 0),
                              ctol=self.ctol, factor=10, window=30, stall_rtol=1e-5)
            self._stepper = Stepper(problem, st, None)
        if _state is not None:
            self._restore(_state)
            return
        self._start(target, c0)

    def _configure(self, o: LearnOptions) -> None:
        """Check the settings, in the order of :class:`LearnOptions`, and keep them."""
        problem = self.problem
        self.operator: Operator = resolve_operator(o.operator)
        if isinstance(self.operator, Replan) and problem.task is not None \
                and problem.task.has_rotation:
            raise InvalidInputError("operator", "replan", "'model' or 'broyden' for a task "
                                    "with a rotation (a shifted target must be a pose)")
        step = o.step
        if isinstance(step, (int, float)) and not isinstance(step, bool):
            step = FixedStep(step)
        inv0 = o.inverse if o.inverse is not None or o.kappa is not None else SRI(0.1)
        step0 = step if step is not None or o.h is not None else FixedStep(1.0)
        self.inverse, rule = resolve(inv0, step0, kappa=o.kappa, h=o.h)
        if not isinstance(rule, FixedStep):
            raise InvalidInputError("step", step, "FixedStep(h) or a number: the gain of a "
                                    "trial cannot be searched for on a plant")
        self.h = rule.h
        self.tol = v.real("tol", o.tol, low=0.0, low_open=True)
        self.max_move = None if o.max_move is None else v.real("max_move", o.max_move, low=0.0,
                                                                low_open=True)
        self.max_trials = None if o.max_trials is None else v.integer(
            "max_trials", o.max_trials, low=1, high=1_000_000)
        self.repeats = v.integer("repeats", o.repeats, low=1, high=1000)
        self.probe = self.repeats if o.probe is None else v.integer("probe", o.probe, low=1,
                                                                    high=1000)
        self.spread_given = None if o.spread is None else v.real("spread", o.spread, low=0.0,
                                                                 low_open=True)
        self.max_jump = None if o.max_jump is None else v.real("max_jump", o.max_jump, low=0.0,
                                                                low_open=True)
        self.jump_factor = v.real("jump_factor", o.jump_factor, low=1.0)
        self.rate = None if o.rate is None else v.real("rate", o.rate, low=0.0, low_open=True)
        self.window = v.integer("window", o.window, low=1, high=1000)
        self.floor = v.real("floor", o.floor, low=0.0, low_open=True)
        self.div_factor = v.real("div_factor", o.div_factor, low=1.0)
        self.ctol = v.real("ctol", o.ctol, low=0.0)
        self.plan_tol = v.real("plan_tol", o.plan_tol, low=0.0, low_open=True)

    def _start(self, target: Any, c0: Any) -> None:
        """Trial 0: the given ``c0``, or the model's plan for ``target``, after its dry run."""
        problem = self.problem
        self.plan_message = "trial 0 is the given c0"
        if c0 is None:
            from endoik.solver.solver import solve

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
        return [{**r, "c": r["c"].tolist(), "e": r["e"].tolist(),
                 "plays": [play_record(p) for p in r["plays"]]} for r in self.history]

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
                      "plays": [play_record(p) for p in self.plays],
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
        data = read_history(path)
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
        data = read_history(path)
        if problem is None:
            raise InvalidInputError("problem", None, "the Problem the history was recorded "
                                    "with (endoik.io.config.build_problem("
                                    "Learner.saved_options(path)) rebuilds it from the saved build "
                                    "options)")
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        if json_roundtrip(problem.describe()) != data["problem"]:
            raise InvalidInputError("problem", problem, f"the problem the history in {path} "
                                    "was recorded with")
        st = dict(data["settings"])
        return cls(problem, data["target"], operator=resolve_operator(st.pop("operator")),
                   inverse=_inverse_from(st.pop("inverse")), step=FixedStep(st.pop("h")),
                   options=data.get("options"), _state=data, **st)

    def _restore(self, data: Mapping[str, Any]) -> None:
        play = play_from_record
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
    """Drive ``learner`` with ``plant`` until its status is no longer ``running``.

    Parameters
    ----------
    learner : Learner
        A learner, fresh or resumed.
    plant : callable
        ``plant(trial) -> measured`` (see :func:`learn`).

    Returns
    -------
    LearnResult
        The learning when its status is no longer ``running``.
    """
    while True:
        trial = learner.ask()
        learner.tell(plant(trial))
        if learner.status != LearnStatus.RUNNING and not learner.plays:
            return learner.result()

