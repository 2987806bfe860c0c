"""The constraint protocol: what every kind of constraint gives the constrained step.

A constraint is a small frozen object (a subclass of :class:`Constraint`) that a user puts in a
list. Bound to a problem (:func:`endoik.constraints.bind`) it makes one or more
:class:`Family` objects, each a group of rows ``g(c) <= 0`` that the constrained step of
:mod:`endoik.solver.constrained` linearises at the points of a check grid, ``g(c + dc) ~ g(c) +
dg/dc dc``. A family gives

* its rows at one configuration (:meth:`Family.rows`): values ``g``, gradients ``dg/dc`` and the
  between-sample margin, the back-off that keeps ``g <= 0`` between two samples of the grid
  once it holds, with the margin, at both;
* its values along the motion (:meth:`Family.values`): per component the largest value of
  ``g``, a bound that holds between samples too, and where it is attained;
* its labels, the text naming each component in messages and reports.

A constraint also gives its :meth:`Constraint.describe` form (a dict, the form results and
problem files record) and, through :meth:`Constraint.resolved`, the constraints it stands for on
one model (a placeholder such as a problem file's ``joint_limits = "model"``). Its problem-file
and command-line forms are read by the parser it registers (:mod:`endoik.constraints.registry`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError, InvalidTypeError, ShapeError

if TYPE_CHECKING:
    from endoik.constraints.bound import BoundConstraints

__all__ = ["KINDS_TEXT", "Constraint", "Family", "Motion", "Rows", "check_ordered",
           "empty_rows", "kept_along", "number_text", "read_bound", "sized_bound",
           "stacked_rows"]

Array = NDArray[np.float64]

#: How messages name the constraint kinds a list may hold.
KINDS_TEXT = "endoik constraints (JointLimits, ControlBounds, StateBounds, Obstacle)"


@dataclass
class Rows:
    """Constraint rows at one configuration.

    Parameters
    ----------
    g : ndarray, shape (R,)
        The values, ``g <= 0`` satisfied.
    G : ndarray, shape (R, s)
        Their gradients ``dg/dc``.
    margin : ndarray, shape (R,)
        The back-off (the step asks ``g + G dc <= -margin``): how far ``g`` can rise between
        two samples of the check grid.
    comp : ndarray of int, shape (R,)
        The component of each row (index into :attr:`BoundConstraints.labels`).
    t : ndarray, shape (R,)
        The time of each row (NaN for a static row).
    """

    g: Array
    G: Array
    margin: Array
    comp: NDArray[np.int64]
    t: Array


def empty_rows(s: int) -> Rows:
    """No rows, for a problem with ``s`` unknowns.

    Parameters
    ----------
    s : int
        The number of unknowns ``c``.

    Returns
    -------
    Rows
        Zero rows with gradients of width ``s``.
    """
    return Rows(np.zeros(0), np.zeros((0, s)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0))


def stacked_rows(parts: Sequence[Rows]) -> Rows:
    """The rows of ``parts`` one after the other, in their order.

    Parameters
    ----------
    parts : sequence of Rows
        One or more sets of rows of the same unknowns.

    Returns
    -------
    Rows
        Every part's rows.

    Examples
    --------
    >>> one = Rows(np.ones(1), np.ones((1, 2)), np.zeros(1), np.zeros(1, np.int64), np.zeros(1))
    >>> stacked_rows([one, one]).G.shape
    (2, 2)
    """
    return Rows(np.concatenate([p.g for p in parts]), np.vstack([p.G for p in parts]),
                np.concatenate([p.margin for p in parts]),
                np.concatenate([p.comp for p in parts]), np.concatenate([p.t for p in parts]))


def kept_along(value: Array, change: Array, floor: float) -> NDArray[np.bool_]:
    """Which rows a step keeps when the rows are fetched along it (:meth:`Family.rows` with
    ``along``): those the step violates to first order and those within ``floor`` of their
    bound.

    Parameters
    ----------
    value : ndarray
        ``g + margin`` of each row at ``c``.
    change : ndarray
        ``dg/dc . along`` of each row (or a bound on it).
    floor : float
        How near its bound a row is kept whatever the step.

    Returns
    -------
    ndarray of bool
        The rows kept.

    Examples
    --------
    >>> kept_along(np.array([-1.0, -1.0, -1e-4]), np.array([2.0, 0.5, 0.0]), 1e-3).tolist()
    [True, False, True]
    """
    return (value + change > -1e-12) | (value > -floor - 1e-12)


@dataclass
class Motion:
    """The motion at ``c`` on the check grid.

    Parameters
    ----------
    c, lam, x : ndarray
        The unknowns, their control coefficients ``lambda`` and static joints ``x``.
    t : ndarray, shape (N+1,)
        The check times.
    q : ndarray, shape (N+1, n)
        The postures there.
    S : ndarray, shape (N+1, n, m b), or None
        The sensitivities ``dq_j/dlambda`` of eq. (6) (None when no constraint needs them).
    cache : dict
        What the families computed at this motion, kept for the next call.
    """

    c: Array
    lam: Array
    x: Array
    t: Array
    q: Array
    S: Array | None
    cache: dict[Any, Any] = field(default_factory=dict)


class Family(ABC):
    """One group of rows ``g <= 0`` of one constraint, bound to one problem.

    A subclass implements :meth:`rows` and :meth:`values` and sets the attributes below.

    Parameters
    ----------
    needs_motion : bool
        Whether its rows need the motion ``q(t)`` and its sensitivities, not only ``c``.
    labels : list of str
        One text per component, naming it in messages and reports.
    owner : int
        The index of its constraint in the bound list.
    """

    needs_motion = False
    #: Whether :meth:`rows` also takes ``along`` and ``floor``: the rows one step ``along``
    #: could violate, screened by a bound on ``dg/dc . along`` rather than by its length.
    directional = False
    labels: list[str]
    owner: int

    @abstractmethod
    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        """The rows that a step of length at most ``radius`` could violate.

        Parameters
        ----------
        mo : Motion
            The motion at the current ``c``.
        comp0 : int
            The index of this family's first component among the bound list's labels.
        radius : float
            The step's length bound: rows with ``g + margin > -radius ||dg/dc||`` are kept
            (every row for an infinite radius).

        Returns
        -------
        Rows
            The values, gradients and between-sample margins of the rows kept.
        """

    @abstractmethod
    def values(self, mo: Motion) -> tuple[Array, Array]:
        """Per component the largest value of ``g`` along the motion and where it occurs.

        Parameters
        ----------
        mo : Motion
            The motion (sensitivities not needed).

        Returns
        -------
        tuple of ndarray
            The largest values (a bound that holds between samples) and their times (NaN for a
            static component), one per label.
        """


class Constraint(ABC):
    """Root of the constraint kinds; a constraint is bound to a problem by
    :func:`~endoik.constraints.bind`.

    A kind implements :meth:`describe` and :meth:`families`; it may override :meth:`resolved`.

    Parameters
    ----------
    kind : str
        The kind's name in :meth:`describe`.
    """

    kind: str = "constraint"

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """The constraint as a dict (its kind and fields), as results record it.

        Returns
        -------
        dict
            ``{"kind": ..., field: value, ...}``.
        """

    @abstractmethod
    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """The rows of this constraint on the problem of ``bound``.

        Parameters
        ----------
        owner : int
            The index of this constraint in the bound list.
        bound : BoundConstraints
            The list being bound: its ``problem``, its grid ``factor`` and the shared speed
            bounds :meth:`BoundConstraints.speed`.

        Returns
        -------
        list of Family
            The groups of rows (possibly none).

        Raises
        ------
        InvalidInputError
            The constraint does not fit the problem's model.
        """

    def resolved(self, model: Any) -> list[Constraint]:
        """The constraints this one stands for on ``model`` (itself for every concrete kind).

        Parameters
        ----------
        model : Model
            The model the constraints will be bound to.

        Returns
        -------
        list of Constraint
            ``[self]``, or what a placeholder stands for.
        """
        return [self]


def number_text(x: float) -> str:
    """A bound as labels write it (six significant digits).

    Parameters
    ----------
    x : float
        The number.

    Returns
    -------
    str
        Its text.
    """
    return f"{x:.6g}"


def read_bound(name: str, value: Any, *, default: float) -> float | tuple[float, ...]:
    """A bound: None (no bound), a real number (for every component) or a sequence of them.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : object
        The bound given; infinities are allowed (no bound on that component), NaN is not.
    default : float
        The bound for None.

    Returns
    -------
    float or tuple of float
        One number or one per component.

    Raises
    ------
    InvalidTypeError, InvalidInputError, ShapeError
        For a value that is not a bound.
    """
    if value is None:
        return default
    if isinstance(value, (str, bytes)):
        raise InvalidTypeError(name, value, "a real number, a sequence of them, or None")
    if np.isscalar(value):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                              np.floating)):
            raise InvalidTypeError(name, value, "a real number, a sequence of them, or None")
        if math.isnan(float(value)):
            raise InvalidInputError(name, value, "a number or +-inf, not NaN")
        return float(value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "a real number, a sequence of them, or None") \
            from exc
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError(name, value, "a number or a non-empty 1-D sequence")
    if np.any(np.isnan(arr)):
        raise InvalidInputError(name, value, "numbers or +-inf, not NaN")
    return tuple(float(a) for a in arr)


def sized_bound(name: str, value: float | tuple[float, ...], size: int, what: str) -> Array:
    """A bound broadcast to ``size`` components, refusing another length.

    Parameters
    ----------
    name : str
        The argument's name, for messages.
    value : float or tuple of float
        The bound from :func:`read_bound`.
    size : int
        The number of components.
    what : str
        What a component is ("joint", "control"), for messages.

    Returns
    -------
    ndarray, shape (size,)
        The bound per component.

    Raises
    ------
    ShapeError
        A sequence of another length.
    """
    if isinstance(value, tuple):
        if len(value) != size:
            raise ShapeError(name, list(value), f"{size} values, one per {what}")
        return np.array(value)
    return np.full(size, float(value))


def check_ordered(label: str, lo: Array, hi: Array) -> None:
    """Refuse lower bounds above their upper bounds.

    Parameters
    ----------
    label : str
        The constraint's name, for messages.
    lo, hi : ndarray
        The lower and upper bounds per component.

    Raises
    ------
    InvalidInputError
        A component with ``lower > upper``.
    """
    bad = np.nonzero(~(lo <= hi))[0]
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(f"{label}.lower", lo.tolist(),
                                f"lower <= upper for every component (component {i}: "
                                f"{lo[i]} > {hi[i]})")
