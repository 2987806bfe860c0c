"""Bounds ``lower <= q_i(t) <= upper`` on one posture component along the whole motion.

They act on the motion ``q(t)``: imposed on a grid ``factor`` times finer than the RK4 grid,
with the between-sample margin of :class:`~endoik.constraints.speed.Speed`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from endoik.constraints.base import Constraint, Family, number_text, read_bound
from endoik.constraints.registry import ConstraintParser, register
from endoik.constraints.states import MotionFunctions, state_function
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError, ShapeError

if TYPE_CHECKING:
    from endoik.constraints.bound import BoundConstraints

__all__ = ["StateBounds"]


@dataclass(frozen=True)
class StateBounds(Constraint):
    """Bounds ``lower <= q_i(t) <= upper`` on one posture component along the whole motion,
    for example the steering angle of the kinematic car, ``|phi| <= phi_max``.

    Parameters
    ----------
    state : int or str
        The component's index in ``Model.q`` or its symbol's name.
    lower, upper : float or None
        The bounds (None or an infinity: that side free).

    Raises
    ------
    InvalidTypeError, InvalidInputError, ShapeError
        A state that is neither an index nor a name, or bounds out of order.

    Examples
    --------
    >>> import endoik as ek
    >>> ek.StateBounds("phi", -0.5, 0.5).describe()
    {'kind': 'state_bounds', 'state': 'phi', 'lower': -0.5, 'upper': 0.5}
    """

    state: int | str = 0
    lower: float | None = None
    upper: float | None = None
    kind: str = field(default="state_bounds", init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.state, bool) or not isinstance(self.state, (int, np.integer, str)):
            raise InvalidTypeError("StateBounds.state", self.state,
                                   "a posture index or a posture symbol's name")
        if not isinstance(self.state, str):
            object.__setattr__(self, "state", int(self.state))
        for side, default in (("lower", -math.inf), ("upper", math.inf)):
            val = read_bound(f"StateBounds.{side}", getattr(self, side), default=default)
            if isinstance(val, tuple):
                raise ShapeError(f"StateBounds.{side}", list(val), "one number")
            object.__setattr__(self, side, val)
        if not self.lower <= self.upper:  # type: ignore[operator]
            raise InvalidInputError("StateBounds.lower", self.lower,
                                    f"at most upper = {self.upper}")

    @property
    def names(self) -> tuple[str, ...] | None:
        """The bounded posture's name (None when given by index)."""
        return (self.state,) if isinstance(self.state, str) else None

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "state": self.state, "lower": self.lower,
                "upper": self.upper}



    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """Rows along the motion on the bounded posture.

        Parameters
        ----------
        owner : int
            The index of this constraint in the bound list.
        bound : BoundConstraints
            The list being bound.

        Returns
        -------
        list of Family
            One :class:`~endoik.constraints.states.MotionFunctions`.

        Raises
        ------
        ChoiceError, InvalidInputError
            An unknown posture, or bounds that constrain nothing.
        """
        problem = bound.problem
        model = problem.model
        qnames = list(model.names.q)
        if isinstance(self.state, str):
            if self.state not in qnames:
                raise ChoiceError("StateBounds.state", self.state, qnames)
            i = qnames.index(self.state)
        else:
            if not 0 <= self.state < model.n:
                raise InvalidInputError("StateBounds.state", self.state,
                                        f"an index in [0, {model.n - 1}] or a name "
                                        f"among {qnames}")
            i = self.state
        items = []
        up, lo_s = float(self.upper), float(self.lower)  # type: ignore[arg-type]
        if not (math.isfinite(up) or math.isfinite(lo_s)):
            raise InvalidInputError("StateBounds", self.describe(),
                                    "a finite lower or upper bound (without one it "
                                    "would constrain nothing)")
        if math.isfinite(up):
            items.append((f"StateBounds: {qnames[i]}(t) <= {number_text(up)}",
                          state_function(i, 1.0, up, model.n, model.p)))
        if math.isfinite(lo_s):
            items.append((f"StateBounds: {qnames[i]}(t) >= {number_text(lo_s)}",
                          state_function(i, -1.0, lo_s, model.n, model.p)))
        return [MotionFunctions(owner, problem.s, problem.m * problem.b, items,
                                bound.speed())]


class _Parser(ConstraintParser):
    """``state`` is required; on the command line ``state=INDEX`` is an integer."""

    def check(self, fields: dict[str, Any], entry: Any, where: str) -> None:
        if "state" not in fields:
            raise InvalidInputError(where, entry, "a table with state (index or name)")

    def text_value(self, key: str, value: Any, pair: str) -> Any:
        if key == "state" and isinstance(value, float):
            if not value.is_integer():
                raise InvalidInputError("constraint", pair, "state=INDEX or state=NAME")
            return int(value)
        return value


register(_Parser("state_bounds", StateBounds, ("state", "lower", "upper"), aliases=("state",)))
