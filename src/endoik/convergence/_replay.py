"""A private replay of iteration (17), with the signature of ``endoik.replay``.

It stands in for the library's one replay until that lands; the stand-in strategies
:class:`SRI` and :class:`FixedStep` carry the same fields as the library's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _validate as v
from ..errors import InvalidTypeError
from ..problem import Problem

Array = NDArray[np.float64]


@dataclass(frozen=True)
class SRI:
    """Singularity-robust inverse (13) with regularisation ``kappa``."""

    kappa: float = 0.5


@dataclass(frozen=True)
class FixedStep:
    """The fixed step ``h`` of iteration (17)."""

    h: float = 0.1


@dataclass(frozen=True)
class Replay:
    """Iterates ``c`` (k+1, s), errors ``e`` (k+1, r) and their norms ``norms`` (k+1,)."""

    c: Array
    e: Array
    norms: Array


def replay(problem: Problem, target: ArrayLike, c0: ArrayLike, *, inverse: SRI,
           step: FixedStep, iterations: int) -> Replay:
    """Iteration (17), ``c_{k+1} = c_k - h J^SRI(c_k) e_k``, for ``iterations`` steps in Python,
    with the compiled engine's own step direction; stops early where the error is not finite
    or the inverse does not exist."""
    if not isinstance(problem, Problem):
        raise InvalidTypeError("problem", problem, "an endoik.Problem")
    tgt = problem.task(target)
    c = problem.config(c0, "c0").copy()
    n = v.integer("iterations", iterations, low=0)
    kappa = v.real("kappa", inverse.kappa, low=0.0, low_open=True)
    h = v.real("h", step.h, low=0.0, low_open=True)
    d = np.empty(problem.s)
    cs, es = [], []
    for k in range(n + 1):
        y, J = problem.kinematics_and_jacobian(c)
        e = y - tgt
        cs.append(c.copy())
        es.append(e)
        if k == n or not np.all(np.isfinite(e)):
            break
        if not problem.kernels.direction(J, e, problem.Minv, problem.euclid, 0, kappa, 0.0, d):
            break
        c = c - h * d
        if not np.all(np.isfinite(c)):
            break
    E = np.array(es)
    return Replay(c=np.array(cs), e=E, norms=np.linalg.norm(E, axis=1))
