"""Joint limits ``lower <= x <= upper`` on the arm joints, and the model's own limits.

On static arm joints ``x`` the limits are rows in ``c`` itself, exact (:class:`StaticJoints`);
on driven joints (postures ``q`` of the model) they are functions of the motion, checked like
:class:`~endoik.constraints.StateBounds` on the fine grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from endoik.constraints.base import (
    KINDS_TEXT,
    Array,
    Constraint,
    Family,
    Motion,
    Rows,
    check_ordered,
    number_text,
    read_bound,
    sized_bound,
)
from endoik.constraints.registry import ConstraintParser, register
from endoik.constraints.states import MotionFunctions, state_function
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError

if TYPE_CHECKING:
    from endoik.constraints.bound import BoundConstraints

__all__ = ["JointLimits", "StaticJoints", "model_limits"]


@dataclass(frozen=True)
class JointLimits(Constraint):
    """Joint limits ``lower <= x <= upper`` on the arm joints.

    ``joints`` names the joints (symbols of ``Model.x``, or of ``Model.q`` for a driven arm whose
    joints are states, bounded along the whole motion); None means every static joint ``x`` in
    order. ``lower`` and ``upper`` are numbers (the same for each joint) or one per joint;
    None or an infinity leaves that side free.

    With neither ``lower`` nor ``upper`` the limits are the model's own (``Model.limits``,
    e.g. a URDF's): ``JointLimits()`` bounds every joint that has limits, ``JointLimits(
    joints=[...])`` the named ones. A JointLimits that bounds nothing (the model has no
    limits, or every bound is infinite) is refused when it is bound to a problem.

    Parameters
    ----------
    lower, upper : float, sequence of float or None
        The bounds, one number for every joint or one per joint.
    joints : sequence of str, optional
        The bounded joints.

    Raises
    ------
    InvalidTypeError, InvalidInputError, ShapeError
        A bound that is not a number, or joint names that are not distinct names.

    Examples
    --------
    >>> JointLimits().uses_model_limits
    True
    >>> JointLimits(-1.0, 1.0, joints=["x1"]).uses_model_limits
    False
    """

    lower: Any = None
    upper: Any = None
    joints: Sequence[str] | None = None
    kind: str = field(default="joint_limits", init=False, repr=False)

    def __post_init__(self) -> None:
        if self.lower is None and self.upper is None:
            object.__setattr__(self, "lower", None)  # the model's own limits, when bound
        else:
            object.__setattr__(self, "lower", read_bound("JointLimits.lower", self.lower,
                                                          default=-math.inf))
            object.__setattr__(self, "upper", read_bound("JointLimits.upper", self.upper,
                                                          default=math.inf))
        if self.joints is not None:
            if isinstance(self.joints, str):
                object.__setattr__(self, "joints", (self.joints,))
            names = tuple(self.joints)  # type: ignore[arg-type]
            if not names or not all(isinstance(n, str) and n for n in names):
                raise InvalidInputError("JointLimits.joints", self.joints,
                                        "a non-empty sequence of joint names")
            if len(set(names)) != len(names):
                raise InvalidInputError("JointLimits.joints", names, "distinct joint names")
            object.__setattr__(self, "joints", names)

    @property
    def names(self) -> tuple[str, ...] | None:
        """The bounded joints' names (None: every static joint x, in order, or with the
        model's own limits every joint that has limits)."""
        return None if self.joints is None else tuple(self.joints)

    @property
    def uses_model_limits(self) -> bool:
        """Whether the bounds are the model's own (neither ``lower`` nor ``upper`` given)."""
        return self.lower is None and self.upper is None

    def of_model(self, model: Any) -> JointLimits:
        """This constraint with the model's own limits filled in (itself when it has bounds).

        Raises
        ------
        InvalidInputError
            The model carries no limits, or a named joint has none.
        """
        if not self.uses_model_limits:
            return self
        limits = dict(getattr(model, "limits", None) or {})
        name = getattr(model, "name", "model")
        if not limits:
            raise InvalidInputError("JointLimits", "no lower or upper bounds",
                                    f"bounds (lower=..., upper=...): model {name!r} carries "
                                    "no joint limits of its own, so JointLimits() would "
                                    "constrain nothing")
        names = list(self.joints) if self.joints is not None else list(limits)
        missing = [nm for nm in names if nm not in limits]
        if missing:
            raise InvalidInputError("JointLimits.joints", missing[0],
                                    f"a joint with limits in model {name!r} (those with "
                                    f"limits: {', '.join(limits)}), or bounds lower=..., "
                                    "upper=...")
        return JointLimits([float(limits[nm][0]) for nm in names],
                           [float(limits[nm][1]) for nm in names], joints=names)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "lower": self.lower, "upper": self.upper,
                "joints": None if self.joints is None else list(self.joints)}



    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """Exact rows on the static joints, rows along the motion on the driven ones.

        Parameters
        ----------
        owner : int
            The index of this constraint in the bound list.
        bound : BoundConstraints
            The list being bound.

        Returns
        -------
        list of Family
            :class:`StaticJoints` and :class:`~endoik.constraints.states.MotionFunctions`
            as the joints need them.

        Raises
        ------
        InvalidInputError, ChoiceError
            No joints to bound, an unknown joint, or bounds that constrain nothing.
        """
        problem = bound.problem
        model = problem.model
        s, mb = problem.s, problem.m * problem.b
        qnames = list(model.names.q)
        xnames = list(model.names.x)
        label = type(self).__name__
        con = self.of_model(model)
        names = list(con.joints) if con.joints is not None else xnames
        if not names:
            raise InvalidInputError("JointLimits.joints", con.joints,
                                    f"joint names: model {model.name!r} has no static "
                                    "arm joints x; name its driven joints in q")
        lo = sized_bound(f"{label}.lower", con.lower, len(names), "joint")
        hi = sized_bound(f"{label}.upper", con.upper, len(names), "joint")
        check_ordered(label, lo, hi)
        if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
            raise InvalidInputError("JointLimits", con.describe(),
                                    "at least one finite bound (every bound given is "
                                    "infinite, so it would constrain nothing)")
        out: list[Family] = []
        cols, stat_names, states = [], [], []
        for name, a, b in zip(names, lo, hi, strict=True):
            if name in xnames:
                cols.append(mb + xnames.index(name))
                stat_names.append(name)
            elif name in qnames:
                states.append((name, a, b))
            else:
                raise ChoiceError("JointLimits.joints", name, xnames + qnames)
        if cols:
            sel = [names.index(nm) for nm in stat_names]
            out.append(StaticJoints(owner, s, cols, stat_names, lo[sel], hi[sel]))
        items = []
        for name, a, b in states:
            i = qnames.index(name)
            if math.isfinite(b):
                items.append((f"JointLimits: {name}(t) <= {number_text(b)}",
                              state_function(i, 1.0, b, model.n, model.p)))
            if math.isfinite(a):
                items.append((f"JointLimits: {name}(t) >= {number_text(a)}",
                              state_function(i, -1.0, a, model.n, model.p)))
        if items:
            out.append(MotionFunctions(owner, s, mb, items, bound.speed()))
        return out


class StaticJoints(Family):
    """Rows ``+-(x_j - bound) <= 0`` on static joints, exact (linear in c).

    Parameters
    ----------
    owner : int
        The index of the constraint in the bound list.
    s : int
        The number of unknowns ``c``.
    cols : list of int
        The columns of the joints in ``c``.
    names : list of str
        Their names.
    lo, hi : ndarray
        Their bounds (infinite: none).
    """

    def __init__(self, owner: int, s: int, cols: list[int], names: list[str], lo: Array,
                 hi: Array) -> None:
        self.owner = owner
        self.s = s
        self.items: list[tuple[int, float, float]] = []  # (column, sign, bound)
        self.labels = []
        for col, name, a, b in zip(cols, names, lo, hi, strict=True):
            if math.isfinite(b):
                self.items.append((col, 1.0, float(b)))
                self.labels.append(f"JointLimits: {name} <= {number_text(b)}")
            if math.isfinite(a):
                self.items.append((col, -1.0, float(a)))
                self.labels.append(f"JointLimits: {name} >= {number_text(a)}")

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        R = len(self.items)
        G = np.zeros((R, self.s))
        g = np.empty(R)
        for i, (col, sign, bound) in enumerate(self.items):
            G[i, col] = sign
            g[i] = sign * (mo.c[col] - bound)
        keep = np.nonzero(g > -radius - 1e-12)[0]
        return Rows(g[keep], G[keep], np.zeros(keep.size), comp0 + keep, np.full(keep.size,
                                                                                   np.nan))

    def values(self, mo: Motion) -> tuple[Array, Array]:
        g = np.array([sign * (mo.c[col] - bound) for col, sign, bound in self.items])
        return g, np.full(len(self.items), np.nan)



@dataclass(frozen=True)
class _ModelLimits(Constraint):
    """Placeholder of a problem file's ``joint_limits = "model"``: replaced by
    :func:`~endoik.constraints.resolve` with the model's own limits.

    Parameters
    ----------
    kind : str
        ``"model_limits"`` (not an argument).
    """

    kind: str = field(default="model_limits", init=False, repr=False)

    def describe(self) -> dict[str, Any]:
        """The placeholder as a dict.

        Returns
        -------
        dict
            ``{"kind": "model_limits"}``.
        """
        return {"kind": self.kind}

    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """Refused: a placeholder is resolved before it is bound.

        Parameters
        ----------
        owner : int
            The index of this constraint in the bound list.
        bound : BoundConstraints
            The list being bound.

        Returns
        -------
        list of Family
            Never.

        Raises
        ------
        InvalidTypeError
            Always.
        """
        raise InvalidTypeError("constraints", self, KINDS_TEXT)

    def resolved(self, model: Any) -> list[Constraint]:
        """The model's own limits (:func:`model_limits`).

        Parameters
        ----------
        model : Model
            The model the constraints will be bound to.

        Returns
        -------
        list of Constraint
            One :class:`JointLimits`.

        Raises
        ------
        InvalidInputError
            The model carries no limits.
        """
        lim = model_limits(model)
        if not lim:
            raise InvalidInputError("constraints.joint_limits", "model",
                                    f"limits carried by the model; {model.name!r} has none")
        return lim


def model_limits(model: Any) -> list[Constraint]:
    """The joint limits a model carries (``Model.limits``, e.g. from a URDF) as constraints.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    list of Constraint
        One :class:`JointLimits` over the named joints, or an empty list.
    """
    limits = dict(getattr(model, "limits", None) or {})
    if not limits:
        return []
    return [JointLimits().of_model(model)]


class _Parser(ConstraintParser):
    """``joint_limits = "model"`` in a problem file; ``joints=NAME`` a list on the command
    line."""

    def entries(self, value: Any, where: str) -> list[Constraint]:
        if value == "model":
            return [_ModelLimits()]
        return super().entries(value, where)

    def text_value(self, key: str, value: Any, pair: str) -> Any:
        if key == "joints" and isinstance(value, str):
            return [value]
        return value


register(_Parser("joint_limits", JointLimits, ("lower", "upper", "joints")))
