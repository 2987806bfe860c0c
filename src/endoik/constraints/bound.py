"""A list of constraints bound to one problem: the rows ``g(c) <= 0`` at any ``c`` and the
check of every constraint along the motion.

:func:`bind` turns the list into the rows that the constrained step of
:mod:`endoik.solver.constrained` linearises at the points of a check grid, ``g(c + dc) ~ g(c) +
dg/dc dc``, with the gradient of a state ``q(t_j)`` taken from the trajectory sensitivities
``S_j = dq_j/dlambda`` of eq. (6). Each constraint makes its own rows
(:meth:`Constraint.families`); the bound list stacks them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from endoik import _validate as v
from endoik.constraints.base import (
    KINDS_TEXT,
    Array,
    Constraint,
    Family,
    Motion,
    Rows,
    empty_rows,
    stacked_rows,
)
from endoik.constraints.speed import Speed
from endoik.errors import InvalidTypeError

__all__ = ["BoundConstraints", "bind", "resolve"]


class BoundConstraints:
    """A list of constraints bound to one problem: the rows of :class:`Rows` at any ``c``
    and the check of every constraint along the motion.

    Parameters
    ----------
    problem : Problem
        The problem.
    constraints : sequence of Constraint
        The constraints.
    factor : int
        How many times finer than the RK4 grid the motion is checked (>= 1).

    Raises
    ------
    InvalidTypeError
        An entry that is not a constraint.
    InvalidInputError
        A constraint that does not fit the problem's model.
    """

    def __init__(self, problem: Any, constraints: Sequence[Constraint], *,
                 factor: int = 10) -> None:
        self.problem = problem
        self.constraints = tuple(constraints)
        self.factor = v.integer("factor", factor, low=1, high=1000)
        self._speed_obj: Speed | None = None
        self.families: list[Family] = []
        for owner, con in enumerate(self.constraints):
            if not isinstance(con, Constraint):
                raise InvalidTypeError("constraints", con, KINDS_TEXT)
            self.families += con.families(owner, self)
        self.labels: list[str] = []
        self.owner: list[int] = []
        self._offsets: list[int] = []
        for fam in self.families:
            self._offsets.append(len(self.labels))
            self.labels += fam.labels
            self.owner += [fam.owner] * len(fam.labels)
        self.needs_motion = any(f.needs_motion for f in self.families) and problem.n > 0
        self._static_motion = any(f.needs_motion for f in self.families) and problem.n == 0
        self._fine: Any = None
        self._last: tuple[bytes, Motion] | None = None

    def __len__(self) -> int:
        return len(self.labels)

    def speed(self) -> Speed | None:
        """The speed bounds on the check grid, shared by the families that need them.

        Returns
        -------
        Speed or None
            None for a model without postures.
        """
        pr = self.problem
        if pr.n == 0:
            return None
        if self._speed_obj is None:
            N = self.factor * pr.steps
            self._speed_obj = Speed(pr, np.linspace(0.0, pr.T, N + 1))
        return self._speed_obj

    @property
    def fine(self) -> Any:
        """The problem on the check grid (``factor`` times the RK4 steps)."""
        if self._fine is None:
            pr = self.problem
            if self.factor == 1:
                self._fine = pr
            else:
                self._fine = pr.refined(self.factor * pr.steps)
        return self._fine

    def motion(self, c: Array, *, sensitivities: bool = True) -> Motion:
        """The motion at ``c`` on the check grid (with ``S`` when ``sensitivities``)."""
        pr = self.problem
        mb = pr.m * pr.b
        lam, x = c[:mb], c[mb:]
        if not (self.needs_motion or self._static_motion):
            return Motion(c, lam, x, np.zeros(0), np.zeros((0, pr.n)), None)
        if pr.n == 0:
            return Motion(c, lam, x, np.zeros(1), np.zeros((1, 0)), None)
        fine = self.fine
        N = fine.steps
        if sensitivities:
            qs, Ss = fine.engine.trajectory_sensitivities(c)
        else:
            Ss = None
            qs = fine.trajectory(c).q
        return Motion(c, lam, x, np.linspace(0.0, fine.T, N + 1), qs, Ss)

    def rows(self, c: Array, radius: float = math.inf, along: Array | None = None,
             floor: float = 0.0) -> Rows:
        """The rows at ``c`` that a step ``dc`` with ``||dc|| <= radius`` could violate (every
        row for an infinite radius); with ``along``, a family that is
        :attr:`~endoik.constraints.Family.directional` keeps instead the rows that the step
        ``along`` itself could violate and those within ``floor`` of their bound. The motion
        at ``c`` is computed once and kept."""
        key = c.tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.motion(c))
        mo = self._last[1]
        parts = [fam.rows(mo, off, radius, along=along, floor=floor)  # type: ignore[call-arg]
                 if along is not None and fam.directional else fam.rows(mo, off, radius)
                 for fam, off in zip(self.families, self._offsets, strict=True)]
        if not parts:
            return empty_rows(self.problem.s)
        return stacked_rows(parts)

    @property
    def directional(self) -> bool:
        """Whether a family screens its rows along a step (:meth:`rows` with ``along``)."""
        return any(f.directional for f in self.families)

    def check(self, c: Array) -> tuple[Array, Array]:
        """Per component (:attr:`labels`): the largest value of ``g`` along the motion on the
        check grid (> 0 means violated; for controls a bound that holds between samples) and
        the time where it occurs (NaN for static joints)."""
        mo = self.motion(c, sensitivities=False)
        vals, ats = [], []
        for fam in self.families:
            g, t = fam.values(mo)
            vals.append(g)
            ats.append(t)
        if not vals:
            return np.zeros(0), np.zeros(0)
        return np.concatenate(vals), np.concatenate(ats)

    def describe(self) -> list[dict[str, Any]]:
        """The bound constraints as dicts (:meth:`Constraint.describe`).

        Returns
        -------
        list of dict
            One per constraint.
        """
        return [con.describe() for con in self.constraints]


def bind(problem: Any, constraints: Sequence[Constraint] | None, *,
         factor: int = 10) -> BoundConstraints:
    """``constraints`` bound to ``problem``: validated against the model (names, lengths,
    dimensions), ready to give rows and checks.

    Parameters
    ----------
    problem : Problem
        The problem.
    constraints : sequence of Constraint, Constraint or None
        The constraints (None: none).
    factor : int
        How many times finer than the RK4 grid the motion is checked.

    Returns
    -------
    BoundConstraints
        The bound list.

    Raises
    ------
    InvalidTypeError
        Not a list of constraints.
    InvalidInputError
        A constraint that does not fit the problem's model.
    """
    if constraints is None:
        constraints = ()
    if isinstance(constraints, Constraint):
        constraints = [constraints]
    if isinstance(constraints, (str, bytes, Mapping)) or not isinstance(constraints, Sequence):
        raise InvalidTypeError("constraints", constraints, "a list of " + KINDS_TEXT)
    for con in constraints:
        if not isinstance(con, Constraint):
            raise InvalidTypeError("constraints", con, KINDS_TEXT)
    return BoundConstraints(problem, constraints, factor=factor)


def resolve(constraints: Sequence[Constraint], model: Any) -> list[Constraint]:
    """``constraints`` with each placeholder (a problem file's ``joint_limits = "model"``)
    replaced by what it stands for on ``model`` (:meth:`Constraint.resolved`).

    Parameters
    ----------
    constraints : sequence of Constraint
        The constraints.
    model : Model
        The model they will be bound to.

    Returns
    -------
    list of Constraint
        The constraints, resolved.

    Raises
    ------
    InvalidInputError
        ``joint_limits = "model"`` for a model that carries no limits.
    """
    out: list[Constraint] = []
    for con in constraints:
        out += con.resolved(model) if isinstance(con, Constraint) else [con]
    return out
