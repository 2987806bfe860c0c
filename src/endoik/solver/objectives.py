"""Objectives that choose one solution among the many of ``K(c) = y_d``: minimum-norm motions.

The solutions of ``K(c) = y_d`` form a manifold of dimension ``s - r`` at a regular
configuration; :class:`MinNorm` picks the one nearest to a reference ``c_ref`` in the norm
``||c - c_ref||_W`` (``W`` the problem's ``M`` of eq. (3) unless given), subject to any
constraints. It is reached by the null-space step of :mod:`endoik.solver.constrained`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError, ShapeError

__all__ = ["BoundMinNorm", "MinNorm", "objective_from_dict"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MinNorm:
    """Minimum-norm objective: the solution of ``K(c) = y_d`` (within the constraints) that
    minimises ``||c - c_ref||_W^2 = (c - c_ref)' W (c - c_ref)``.

    ``ref`` is ``c_ref`` (s,), default 0 (the minimum norm of the whole ``c``: the controls'
    coefficients and the arm's joints ``x`` alike); ``weight`` is ``W`` (s, s)
    symmetric positive definite, a positive number (that multiple of I) or None for the
    problem's metric ``M`` (eq. (3) in coefficients). ``rate`` in (0, 1] is the fraction of the
    projected distance to ``c_ref`` removed per iteration (None: the step size ``h``, so that
    the task and the objective advance alike); ``tol`` the optimality tolerance
    (the ``W``-norm of the projected gradient of the objective), default the solve's ``tol``.

    Parameters
    ----------
    ref : array_like, optional
        ``c_ref`` (s,).
    weight : array_like or float, optional
        ``W``.
    rate : float, optional
        The fraction removed per iteration.
    tol : float, optional
        The optimality tolerance.

    Examples
    --------
    >>> import endoik as ek
    >>> ek.MinNorm(rate=0.5).rate
    0.5
    """

    ref: Any = None
    weight: Any = None
    rate: float | None = None
    tol: float | None = None

    def __post_init__(self) -> None:
        if self.ref is not None:
            object.__setattr__(self, "ref", tuple(float(a) for a in v.vector("MinNorm.ref",
                                                                             self.ref)))
        if self.weight is not None and not np.isscalar(self.weight):
            try:
                W = np.asarray(self.weight, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidTypeError("MinNorm.weight", self.weight,
                                       "a symmetric positive definite matrix") from exc
            if W.ndim != 2 or W.shape[0] != W.shape[1]:
                raise ShapeError("MinNorm.weight", self.weight, "a square (s, s) matrix")
            v.spd("MinNorm.weight", W, W.shape[0])
            object.__setattr__(self, "weight", tuple(map(tuple, W.tolist())))
        elif self.weight is not None:
            v.real("MinNorm.weight", self.weight, low=0.0, low_open=True)
        if self.rate is not None:
            object.__setattr__(self, "rate", v.real("MinNorm.rate", self.rate, low=0.0,
                                                    high=1.0, low_open=True))
        if self.tol is not None:
            object.__setattr__(self, "tol", v.real("MinNorm.tol", self.tol, low=0.0,
                                                   low_open=True))

    def bind(self, problem: Any) -> BoundMinNorm:
        """The objective for ``problem``: ``c_ref`` (s,) and ``W`` (s, s) checked against s."""
        s = problem.s
        ref = np.zeros(s) if self.ref is None else v.vector("MinNorm.ref", self.ref, s)
        if self.weight is None:
            W = np.array(problem.M, dtype=np.float64)
        elif np.isscalar(self.weight):
            W = float(self.weight) * np.eye(s)  # type: ignore[arg-type]
        else:
            W = np.array(self.weight, dtype=np.float64)
            if W.shape != (s, s):
                raise ShapeError("MinNorm.weight", f"matrix of shape {W.shape}",
                                 f"shape ({s}, {s}) for this problem")
        return BoundMinNorm(self, ref, W)

    def describe(self) -> dict[str, Any]:
        return {"kind": "min_norm", "ref": None if self.ref is None else list(self.ref),
                "weight": self.weight if self.weight is None or np.isscalar(self.weight)
                else [list(r) for r in self.weight],  # type: ignore[union-attr]
                "rate": self.rate, "tol": self.tol}


@dataclass(frozen=True)
class BoundMinNorm:
    """:class:`MinNorm` bound to one problem: ``ref`` (s,), ``W`` (s, s).

    Parameters
    ----------
    spec : MinNorm
        The objective.
    ref : ndarray, shape (s,)
        ``c_ref``.
    W : ndarray, shape (s, s)
        The weight.
    """

    spec: MinNorm
    ref: Array
    W: Array

    def value(self, c: Array) -> float:
        """``||c - c_ref||_W^2``."""
        z = np.asarray(c, dtype=np.float64) - self.ref
        return float(z @ self.W @ z)

    def gradient(self, c: Array) -> Array:
        """``d/dc ||c - c_ref||_W^2 / 2 = W (c - c_ref)``."""
        return self.W @ (np.asarray(c, dtype=np.float64) - self.ref)


def objective_from_dict(data: Mapping[str, Any] | str | None, *,
                        source: str = "objective") -> MinNorm | None:
    """An objective from a problem file's ``[objective]`` table or a command-line word.

    ``"min-norm"`` (or ``{kind = "min-norm", ref = [...], weight = ..., rate = ..., tol =
    ...}``) gives :class:`MinNorm`; None or ``"none"`` gives None.

    Parameters
    ----------
    data : mapping or str or None
        The table or the word.
    source : str
        Where it comes from, for the errors.

    Returns
    -------
    MinNorm or None
        The objective.
    """
    if data is None:
        return None
    if isinstance(data, str):
        data = {"kind": data}
    if not isinstance(data, Mapping):
        raise InvalidTypeError(source, data, "a table with kind = 'min-norm'")
    norm = {str(k).replace("-", "_"): val for k, val in data.items()}
    kind = str(norm.pop("kind", "min-norm")).replace("_", "-")
    if kind == "none":
        if norm:
            raise InvalidInputError(source, sorted(norm), "no other keys with kind = 'none'")
        return None
    if kind != "min-norm":
        raise InvalidInputError(f"{source}.kind", kind, "'min-norm' or 'none'")
    allowed = {"ref", "weight", "rate", "tol"}
    unknown = sorted(set(norm) - allowed)
    if unknown:
        raise InvalidInputError(source, f"key {unknown[0]!r}",
                                "keys among kind, " + ", ".join(sorted(allowed)))
    return MinNorm(**norm)
