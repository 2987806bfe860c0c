"""Keep-out discs and balls: ``||p(t) - center|| >= radius`` along the whole motion for a point
``p`` of the robot, checked on the fine grid with the between-sample margin of
:class:`~endoik.constraints.speed.Speed`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from endoik import _validate as v
from endoik.constraints.base import Constraint, Family, number_text
from endoik.constraints.points import PointFunctions, distance_function, point_expr
from endoik.constraints.registry import ConstraintParser, register
from endoik.constraints.states import MotionFunctions
from endoik.errors import InvalidInputError, InvalidTypeError, ShapeError

if TYPE_CHECKING:
    from endoik.constraints.bound import BoundConstraints

__all__ = ["Obstacle"]


@dataclass(frozen=True)
class Obstacle(Constraint):
    """A keep-out disc (2-D ``center``) or ball (3-D) of ``radius``: ``||p(t) - center|| >=
    radius`` along the whole motion for the point ``p`` named by ``on``: ``"platform"`` (its
    reference point), ``"end_effector"``, or a name of ``Model.points``.

    Without ``Model.points``, the platform's point is the first ``d`` posture components and
    the end effector the first ``d`` task coordinates (``d`` = 2 or 3, the length of ``center``).

    Parameters
    ----------
    center : sequence of float
        The centre, 2 or 3 numbers.
    radius : float
        The radius, positive.
    on : str
        The point kept out.

    Raises
    ------
    InvalidTypeError, InvalidInputError, ShapeError
        A centre of another length, a radius that is not positive, or an empty ``on``.

    Examples
    --------
    >>> import endoik as ek
    >>> ek.Obstacle((1.0, 0.0), 0.3).describe()
    {'kind': 'obstacle', 'center': [1.0, 0.0], 'radius': 0.3, 'on': 'platform'}
    """

    center: Any = (0.0, 0.0)
    radius: float = 1.0
    on: str = "platform"
    kind: str = field(default="obstacle", init=False, repr=False)

    def __post_init__(self) -> None:
        center = v.vector("Obstacle.center", self.center)
        if center.size not in (2, 3):
            raise ShapeError("Obstacle.center", self.center, "2 (a disc) or 3 (a ball) numbers")
        object.__setattr__(self, "center", tuple(float(a) for a in center))
        object.__setattr__(self, "radius", v.real("Obstacle.radius", self.radius, low=0.0,
                                                  low_open=True))
        if not isinstance(self.on, str) or not self.on:
            raise InvalidTypeError("Obstacle.on", self.on,
                                   "'platform', 'end_effector' or a name of Model.points")

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "center": list(self.center), "radius": self.radius,
                "on": self.on}

    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """The distance from the disc or ball along the motion, one row per sample.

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
        ChoiceError, InvalidInputError, ShapeError
            A point the model does not have, or of another dimension than ``center``.
        """
        problem = bound.problem
        center = np.array(self.center)
        pts = PointFunctions(problem.model, point_expr(problem.model, self.on, center.size))
        text = ", ".join(number_text(a) for a in center)
        return [MotionFunctions(owner, problem.s, problem.m * problem.b, [(
            f"Obstacle: ||{self.on}(t) - ({text})|| >= {number_text(self.radius)}",
            distance_function(pts, center, self.radius))], bound.speed())]


class _Parser(ConstraintParser):
    """``center`` and ``radius`` are required."""

    def check(self, fields: dict[str, Any], entry: Any, where: str) -> None:
        if "center" not in fields or "radius" not in fields:
            raise InvalidInputError(where, entry, "a table with center and radius")


register(_Parser("obstacles", Obstacle, ("center", "radius", "on"), word="obstacle"))
