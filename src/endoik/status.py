"""How a solve ended: one :class:`Status` enumeration, shared with the compiled engine."""

from __future__ import annotations

from enum import StrEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Status"]


class Status(StrEnum):
    """How a solve of iteration (17) or the flow (16) ended.

    A member is its own string (``Status.CONVERGED == "converged"``); :attr:`code` is the
    integer the compiled engine returns for it and :attr:`fix` says what to change.
    ``CONVERGED`` is a promise about the motion: the motion the result describes, not only its
    RK4 grid, reaches the target within ``tol`` and every constraint holds along it.
    ``STALLED`` is a local minimum of ``||e||`` above ``tol`` (first and second order, see
    :mod:`endoik.solver.stationary`); ``LOCAL_MINIMUM`` one on the constraints' boundary;
    ``INFEASIBLE`` is returned only with evidence (a start posture that violates a bound,
    linearised constraints that cannot hold, or every start of ``restarts`` failing).

    Examples
    --------
    >>> import endoik as ek
    >>> ek.Status.CONVERGED == "converged"
    True
    """

    CONVERGED = "converged"
    MAX_ITER = "max_iter"
    DIVERGED = "diverged"
    NON_FINITE = "non_finite"
    SINGULAR = "singular"
    STEP_UNDERFLOW = "step_underflow"
    STALLED = "stalled"
    TIME_LIMIT = "time_limit"
    HORIZON = "horizon"
    DISCRETISATION = "discretisation"
    INFEASIBLE = "infeasible"
    LOCAL_MINIMUM = "local_minimum"

    @property
    def code(self) -> int:
        """The engine's integer code (0 means "still running" and is never returned)."""
        return _CODES[self]

    @property
    def fix(self) -> str:
        """What to change when a solve ends with this status."""
        return _FIXES[self]

    @classmethod
    def from_code(cls, code: int) -> Status:
        """The member for an engine code."""
        return _BY_CODE[int(code)]

    @staticmethod
    def names(codes: Any) -> NDArray[np.str_]:
        """The status names of an array of engine codes, as an array of strings."""
        return _NAMES[np.asarray(codes, dtype=np.int64)]


#: Engine code of a loop that has not ended yet (the iteration chunk ran out).
RUNNING = 0

_CODES: dict[Status, int] = {s: i + 1 for i, s in enumerate(Status)}
_BY_CODE: dict[int, Status] = {i: s for s, i in _CODES.items()}
#: Status names by engine code (index 0, "running", is never returned).
_NAMES = np.array(["running", *(str(s) for s in Status)])
_FIXES: dict[Status, str] = {
    Status.CONVERGED: "",
    Status.MAX_ITER: "raise `max_iter` or `h`, or use step=AdaptiveStep()",
    Status.DIVERGED: "lower `h` or raise `kappa`",
    Status.NON_FINITE: "check the model's domain (division by zero, a pole such as tan at "
                       "pi/2, sqrt of a negative, overflow) or start elsewhere",
    Status.SINGULAR: "use inverse=SRI(kappa) with kappa > 0, or start away from the singular "
                     "configuration",
    Status.STEP_UNDERFLOW: "start elsewhere, raise `kappa`, or use a fixed step",
    Status.STALLED: "the target may be out of reach from this start: start elsewhere or "
                    "move the target",
    Status.TIME_LIMIT: "raise `time_limit`",
    Status.HORIZON: "raise `theta_max`",
    Status.DISCRETISATION: "raise `steps` (a finer RK4 grid) or `tol`; if the estimate does "
                           "not shrink with the grid, the motion may not exist (a pole of the "
                           "vector field inside the horizon)",
    Status.INFEASIBLE: "relax the binding constraints or move the target",
    Status.LOCAL_MINIMUM: "start elsewhere (restarts=N tries N starts within the limits), "
                          "relax the binding constraints or move the target",
}
