"""Constraints along the motion: joint limits, control bounds, state bounds and obstacles.

A constraint is a small frozen object a user puts in a list; :func:`bind` turns the list into
the rows ``g(c) <= 0`` that the constrained step of :mod:`endoik.solver.constrained` linearises at
the points of a check grid, ``g(c + dc) ~ g(c) + dg/dc dc``, with the gradient of a state
``q(t_j)`` taken from the trajectory sensitivities ``S_j = dq_j/dlambda`` of eq. (6).

Every kind implements one protocol (:class:`Constraint`, :mod:`endoik.constraints.base`): its
rows and values on the check grid with their between-sample margins, and its described form; a
kind that problem files and the command line can name registers its parser
(:mod:`endoik.constraints.registry`). Where each kind is checked:

* :class:`JointLimits` on static arm joints ``x`` are rows in ``c`` itself (exact); on driven
  joints (postures ``q`` of the model) they are :class:`StateBounds`.
* :class:`ControlBounds` ``u(t) = P(t) lambda`` are linear in ``c``; they are imposed at the
  check times ``t_j`` with a margin that bounds how far ``u`` can rise between two samples
  (:func:`rise`): the bound then holds for every ``t`` in ``[0, T]``, not only at the samples.
* :class:`StateBounds` and :class:`Obstacle` act on the motion ``q(t)``; they are imposed on a
  grid ``factor`` times finer than the RK4 grid (a separate RK4 pass on that grid), with a
  margin that bounds how far the constrained function can rise between two samples
  (:class:`Speed`).
"""

from __future__ import annotations

from endoik.constraints.base import (
    KINDS_TEXT,
    Array,
    Constraint,
    Family,
    Motion,
    Rows,
    empty_rows,
    kept_along,
    number_text,
    stacked_rows,
)
from endoik.constraints.bound import BoundConstraints, bind, resolve
from endoik.constraints.points import POINTS, PointFunctions
from endoik.constraints.registry import (
    CONSTRAINT_KINDS,
    ConstraintParser,
    constraint_from_text,
    constraints_from_dict,
    register,
    unregister,
)
from endoik.constraints.speed import (
    GAIN_SLACK,
    SUBSAMPLES,
    Rates,
    Speed,
    interval_maxima,
    rise,
)
from endoik.constraints.states import ESTIMATE, MARGIN_CAP

# isort: off
# The kinds register their parsers as they are imported: messages list them in this order.
from endoik.constraints.control_bounds import ControlBounds
from endoik.constraints.joint_limits import JointLimits, model_limits
from endoik.constraints.state_bounds import StateBounds
from endoik.constraints.obstacle import Obstacle
# isort: on

__all__ = [
    "CONSTRAINT_KINDS",
    "ESTIMATE",
    "GAIN_SLACK",
    "KINDS_TEXT",
    "MARGIN_CAP",
    "POINTS",
    "SUBSAMPLES",
    "Array",
    "BoundConstraints",
    "Constraint",
    "ConstraintParser",
    "ControlBounds",
    "Family",
    "JointLimits",
    "Motion",
    "Obstacle",
    "PointFunctions",
    "Rates",
    "Rows",
    "Speed",
    "StateBounds",
    "bind",
    "constraint_from_text",
    "constraints_from_dict",
    "empty_rows",
    "interval_maxima",
    "kept_along",
    "model_limits",
    "number_text",
    "register",
    "resolve",
    "rise",
    "stacked_rows",
    "unregister",
]
