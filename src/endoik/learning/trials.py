"""What learning hands out and takes back: a :class:`Trial`, a :class:`Measurement`, and the
:class:`LearnResult` with its :class:`LearnStatus` (iterative learning (11) on a plant)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.problem.problem import Problem
from endoik.solver.strategies import SRI, FixedStep

if TYPE_CHECKING:
    import pandas as pd

    from endoik.solver.result import SolveResult

__all__ = ["DRY_RUN_HALVINGS", "STOPPED", "LearnResult", "LearnStatus", "Measurement", "Trial"]

Array = NDArray[np.float64]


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
    a pose task) and optionally the platform's measured start posture (n,).

    Parameters
    ----------
    value : array_like
        The end effector measured at T, in the target's frame.
    start : array_like, optional
        The platform's measured start posture (n,).
    """

    value: Any
    start: Any = None


@dataclass(frozen=True, repr=False)
class Trial:
    """One trial to play on the plant.

    Parameters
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
        from endoik.solver.result import Settings, SolveResult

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

    Parameters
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

    Examples
    --------
    >>> import numpy as np
    >>> from endoik.learning import LearnResult, LearnStatus
    >>> res = LearnResult(status=LearnStatus.CONVERGED, message="converged", c=np.zeros(2),
    ...                   c_next=None, error_norms=np.array([0.1, 1e-4]),
    ...                   model_errors=np.zeros(2), measurements=(), spread=None, history=())
    >>> res.converged, res.trials
    (True, 2)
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

