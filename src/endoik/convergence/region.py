"""Regions of configurations ``c`` over which the constants of Theorem 4.1 are estimated."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError

__all__ = ["Region"]

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Region:
    """A set of configurations ``c`` in R^s: a box ``[lower, upper]`` intersected with the
    constraints ``g(c) >= 0`` (each a callable), optionally a ball ``||c - center|| <= radius``.

    ``description`` says in words what the region is; reports print it beside each estimate.

    Parameters
    ----------
    lower, upper : ndarray
        The box (s,).
    constraints : tuple of callable
        Each ``g(c) >= 0`` inside.
    description : str
        The region in words.
    center : ndarray, optional
        The ball's centre.
    radius : float, optional
        The ball's radius.
    """

    lower: Array
    upper: Array
    constraints: tuple[Callable[[Array], float], ...] = ()
    description: str = ""
    center: Array | None = None
    radius: float | None = None

    def __post_init__(self) -> None:
        lo = v.vector("lower", self.lower)
        hi = v.vector("upper", self.upper, lo.size)
        if np.any(hi < lo):
            raise InvalidInputError("upper", self.upper, "upper >= lower componentwise")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @property
    def dim(self) -> int:
        return int(self.lower.size)

    @classmethod
    def box(cls, lower: ArrayLike, upper: ArrayLike, description: str = "") -> Region:
        """The box ``[lower, upper]``."""
        lo = v.vector("lower", lower)
        hi = v.vector("upper", upper, lo.size)
        return cls(lo, hi, (), description or f"box [{_fmt(lo)}, {_fmt(hi)}]")

    @classmethod
    def ball(cls, center: ArrayLike, radius: float, description: str = "") -> Region:
        """The Euclidean ball ``||c - center|| <= radius``."""
        c = v.vector("center", center)
        rad = v.real("radius", radius, low=0.0, high=v.MAX_MAGNITUDE)
        return cls(c - rad, c + rad, (), description or f"ball of radius {rad:g} about "
                   f"[{_fmt(c)}]", center=c, radius=rad)

    def all_constraints(self) -> list[Callable[[Array], float]]:
        cons = list(self.constraints)
        if self.center is not None and self.radius is not None:
            center, rad = self.center, self.radius
            cons.append(lambda c: rad**2 - float(np.sum((c - center) ** 2)))
        return cons

    def contains(self, c: ArrayLike, tol: float = 1e-9) -> bool:
        """Whether ``c`` lies in the region (constraints met to within ``tol``)."""
        x = np.asarray(c, dtype=np.float64)
        if np.any(x < self.lower - tol) or np.any(x > self.upper + tol):
            return False
        return all(g(x) >= -tol for g in self.all_constraints())

    def sample(self, n: int, rng: np.random.Generator) -> Array:
        """``n`` points uniformly distributed in the region (rejection from the box)."""
        n = v.integer("samples", n, low=1)
        out: list[Array] = []
        got = 0
        for _ in range(1000):
            if self.center is not None and self.radius is not None:
                d = rng.normal(size=(2 * n, self.dim))
                d /= np.linalg.norm(d, axis=1, keepdims=True)
                rad = self.radius * rng.uniform(size=(2 * n, 1)) ** (1.0 / self.dim)
                X = self.center + rad * d
            else:
                X = rng.uniform(self.lower, self.upper, size=(2 * n, self.dim))
            keep = [x for x in X if self.contains(x, 0.0)]
            out.extend(keep)
            got += len(keep)
            if got >= n:
                break
        if got < n:
            raise InvalidInputError("region", self.description,
                                    "a region of positive volume (rejection sampling failed)")
        return np.array(out[:n])


def _fmt(x: Array) -> str:
    return ", ".join(f"{val:.4g}" for val in x)

