"""Bounds ``lower <= u_i(t) <= upper`` on the controls ``u(t) = P(t) lambda`` for all ``t``.

The controls are linear in ``c``: the bounds are imposed at the check times ``t_j`` with a
margin that bounds how far ``u`` can rise between two samples (:func:`~endoik.constraints.speed.
rise` with ``|u''| <= M2 = sum_j |lambda_ij| max|phi_j''|``, at most ``M2 dt^2 / 8``), so they
hold for every ``t`` in ``[0, T]``, not only at the samples (exact for a piecewise-constant
basis, whose pieces are checked once each).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from endoik.constraints.base import (
    Array,
    Constraint,
    Family,
    Motion,
    Rows,
    check_ordered,
    empty_rows,
    number_text,
    read_bound,
    sized_bound,
)
from endoik.constraints.registry import ConstraintParser, register
from endoik.constraints.speed import derivative_bounds, rise
from endoik.errors import InvalidInputError

if TYPE_CHECKING:
    from endoik.constraints.bound import BoundConstraints

__all__ = ["ControlBounds", "ControlRows"]


@dataclass(frozen=True)
class ControlBounds(Constraint):
    """Bounds ``lower <= u_i(t) <= upper`` on every control for all ``t`` in ``[0, T]``.

    Parameters
    ----------
    lower, upper : float, sequence of float or None
        Numbers (the same for each control) or one per control; None or an infinity leaves
        that side free.

    Raises
    ------
    InvalidTypeError, InvalidInputError, ShapeError
        A bound that is not a number, NaN, or not 1-D.

    Examples
    --------
    >>> import endoik as ek
    >>> ek.ControlBounds(-1.0, 1.0).describe()
    {'kind': 'control_bounds', 'lower': -1.0, 'upper': 1.0}
    """

    lower: Any = None
    upper: Any = None
    kind: str = field(default="control_bounds", init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower", read_bound("ControlBounds.lower", self.lower,
                                                      default=-math.inf))
        object.__setattr__(self, "upper", read_bound("ControlBounds.upper", self.upper,
                                                      default=math.inf))

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "lower": self.lower, "upper": self.upper}



    def families(self, owner: int, bound: BoundConstraints) -> list[Family]:
        """Rows at the check times with the certified between-sample margin.

        Parameters
        ----------
        owner : int
            The index of this constraint in the bound list.
        bound : BoundConstraints
            The list being bound.

        Returns
        -------
        list of Family
            One :class:`ControlRows`.

        Raises
        ------
        InvalidInputError
            A stationary arm (no controls), or bounds that constrain nothing.
        """
        problem = bound.problem
        label = type(self).__name__
        if problem.n == 0:
            raise InvalidInputError("constraints", self, "no ControlBounds on a "
                                    "stationary arm (it has no controls)")
        lo = sized_bound(f"{label}.lower", self.lower, problem.m, "control")
        hi = sized_bound(f"{label}.upper", self.upper, problem.m, "control")
        check_ordered(label, lo, hi)
        if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
            raise InvalidInputError("ControlBounds", self.describe(),
                                    "at least one finite bound (without one it would "
                                    "constrain nothing)")
        return [ControlRows(owner, problem, lo, hi, bound.factor)]


class ControlRows(Family):
    """Rows ``+-(u_i(t_j) - bound) <= 0`` at the check times, with the certified
    between-sample margin :func:`rise` for ``|u''| <= M2 = sum_j |lambda_ij| max|phi_j''|``; a
    piecewise-constant basis is checked once per piece, exactly.

    Parameters
    ----------
    owner : int
        The index of the constraint in the bound list.
    problem : Problem
        The problem (its basis, controls and RK4 steps).
    lo, hi : ndarray, shape (m,)
        The bounds per control (infinite: none).
    factor : int
        How many times finer than the RK4 grid the controls are checked.
    """

    def __init__(self, owner: int, problem: Any, lo: Array, hi: Array, factor: int) -> None:
        self.owner = owner
        basis = problem.basis
        self.m, self.b, self.s = problem.m, basis.size, problem.s
        if basis.kind == "piecewise":
            width = basis.T / basis.size
            self.t = (np.arange(basis.size) + 0.5) * width
            self.dt = 0.0
            self.d2 = np.zeros(basis.size)
        else:
            Nt = factor * problem.steps
            self.t = np.linspace(0.0, basis.T, Nt + 1)
            self.dt = basis.T / Nt
            self.d2 = derivative_bounds(basis, 2)
        self.P = basis.values(self.t)
        self.Pn = np.linalg.norm(self.P, axis=1)
        names = list(problem.model.names.u)
        self.items: list[tuple[int, float, float]] = []  # (control, sign, bound)
        self.labels = []
        for i in range(self.m):
            if math.isfinite(hi[i]):
                self.items.append((i, 1.0, float(hi[i])))
                self.labels.append(f"ControlBounds: {names[i]}(t) <= {number_text(hi[i])}")
            if math.isfinite(lo[i]):
                self.items.append((i, -1.0, float(lo[i])))
                self.labels.append(f"ControlBounds: {names[i]}(t) >= {number_text(lo[i])}")

    def _margin(self, lam: Array, i: int, g: Array) -> Array:
        """The certified rise of ``g`` between samples, per sample (see :func:`rise`)."""
        coef = lam[i * self.b:(i + 1) * self.b]
        return rise(g, float(np.abs(coef) @ self.d2) * self.dt ** 2)

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        parts_g, parts_G, parts_m, parts_c, parts_t = [], [], [], [], []
        for k, (i, sign, bound) in enumerate(self.items):
            block = slice(i * self.b, (i + 1) * self.b)
            g = sign * (self.P @ mo.lam[block] - bound)
            margin = 1.05 * self._margin(mo.lam, i, g) + 1e-13
            keep = np.nonzero(g + margin > -radius * self.Pn - 1e-12)[0]
            G = np.zeros((keep.size, self.s))
            G[:, block] = sign * self.P[keep]
            parts_g.append(g[keep])
            parts_G.append(G)
            parts_m.append(margin[keep])
            parts_c.append(np.full(keep.size, comp0 + k))
            parts_t.append(self.t[keep])
        if not parts_g:
            return empty_rows(self.s)
        return Rows(np.concatenate(parts_g), np.vstack(parts_G), np.concatenate(parts_m),
                    np.concatenate(parts_c).astype(np.int64), np.concatenate(parts_t))

    def values(self, mo: Motion) -> tuple[Array, Array]:
        out = np.empty(len(self.items))
        at = np.empty(len(self.items))
        for k, (i, sign, bound) in enumerate(self.items):
            g = sign * (self.P @ mo.lam[i * self.b:(i + 1) * self.b] - bound)
            bound_g = g + self._margin(mo.lam, i, g)
            j = int(np.argmax(bound_g))
            out[k] = bound_g[j]
            at[k] = self.t[j]
        return out, at



register(ConstraintParser("control_bounds", ControlBounds, ("lower", "upper"),
                          aliases=("controls",)))
