"""The settings of iterative learning on a plant, eq. (11): gain, inverse, safety and stopping.

:class:`LearnOptions` holds them as given; :class:`~endoik.learning.learner.Learner` checks
them (the same checks, in the same order, whether they come as keywords or as options).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, TypeVar

__all__ = ["LearnOptions", "with_keywords"]

T = TypeVar("T")


@dataclass(frozen=True)
class LearnOptions:
    """The settings of a :class:`~endoik.learning.learner.Learner`, as given (checked when the
    learner is made).

    Parameters
    ----------
    operator : Operator or str, optional
        ``"model"`` (default, eq. 13 with the model Jacobian), ``"broyden"`` or ``"replan"``.
    inverse : Inverse, optional
        The Jacobian inverse of the step, default ``SRI(0.1)``.
    step : FixedStep or float, optional
        The learning gain h, default ``FixedStep(1.0)``.
    kappa, h : float, optional
        The paper's shorthand for ``inverse=SRI(kappa)`` and ``step=FixedStep(h)``.
    tol : float
        ``converged`` when every play of a trial is measured within ``tol`` (task units).
    max_move : float, optional
        Largest ``||c_{k+1} - c_k||_M`` of one update.
    max_trials : int, optional
        After this many measured trials learning ends.
    repeats : int
        Plays of each trial.
    probe : int, optional
        Plays of trial 0 (default ``repeats``).
    spread : float, optional
        A known measurement spread, used in place of the estimate.
    max_jump : float, optional
        Largest accepted distance of a measured error from the model's own error.
    jump_factor : float
        Factor of the largest distance seen so far when ``max_jump`` is None.
    rate : float, optional
        Sampling of each trial's motion table in Hz (None: the RK4 grid).
    window : int
        ``noise_floor`` after this many trials in a row at most ``floor`` spreads.
    floor : float
        A trial is at the noise floor when its measured error is at most ``floor`` spreads.
    div_factor : float
        ``diverged`` when the measured error exceeds this times the open-loop plan's.
    ctol : float
        Largest accepted constraint value in the dry run.
    plan_tol : float
        Tolerance of the open-loop plan's solve.

    Examples
    --------
    >>> with_keywords(LearnOptions(tol=1e-6), {"repeats": 3}, "Learner()").repeats
    3
    """

    operator: Any = None
    inverse: Any = None
    step: Any = None
    kappa: float | None = None
    h: float | None = None
    tol: float = 1e-3
    max_move: float | None = None
    max_trials: int | None = None
    repeats: int = 1
    probe: int | None = None
    spread: float | None = None
    max_jump: float | None = None
    jump_factor: float = 10.0
    rate: float | None = None
    window: int = 3
    floor: float = 3.0
    div_factor: float = 10.0
    ctol: float = 1e-9
    plan_tol: float = 1e-9


def with_keywords(options: T, keywords: dict[str, Any], owner: str) -> T:
    """``options`` (a dataclass of settings) with ``keywords`` in place of its fields.

    Parameters
    ----------
    options : dataclass
        The settings as given.
    keywords : dict
        Field names and values.
    owner : str
        The callable named when a keyword is not a field, e.g. ``"Learner.__init__()"``.

    Returns
    -------
    dataclass
        A copy with the given fields replaced (``options`` itself when there are none).

    Raises
    ------
    TypeError
        A keyword that is not a field (as Python says of an unexpected keyword).
    """
    names = {f.name for f in fields(options)}  # type: ignore[arg-type]
    for key in keywords:
        if key not in names:
            raise TypeError(f"{owner} got an unexpected keyword argument {key!r}")
    return replace(options, **keywords) if keywords else options  # type: ignore[type-var]
