"""Whether the RK4 grid resolves the controls: the premise of the discretisation estimate.

The verification (see :func:`endoik.solver.solver.recheck`) estimates the motion's distance from its
RK4 grid by Richardson's rule, ``(16/15) (K_N - K_2N)``, which assumes that both grids are in
RK4's asymptotic regime. RK4 sees a control only at its stage times ``t_k``, ``t_k + h/2``,
``t_k + h``: over one step it integrates ``u`` by Simpson's rule on those samples. A basis
function with content above what the grid resolves (``cos(64 pi t)`` on 8 steps is 1 at every
stage time of both grids), or not smooth enough for the rule (a steep ``tanh``, ``sqrt(t)``),
breaks the premise without a trace in ``K_N - K_2N``.

:func:`resolved` tests the premise on the basis itself: the relative Simpson defect
``rho(N) = max_j sum_k |S_kj - I_kj| / int |f_j|`` of each function's step integrals ``I_kj``
(composite Gauss-Legendre, 16 nodes a step) must be small (``<= 1e-4``) and fall at least
10x from N to 2N steps (RK4's order gives 16x), or be negligible (``<= 1e-8``) on 2N.
:func:`resolving_steps` is the coarsest grid ``2^k N`` (k <= 8) where it holds; verification
re-checks the motion there before it reports ``converged``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["RESOLVED", "defect", "resolved", "resolving_steps"]

#: A relative Simpson defect at most this is resolved whatever its rate.
RESOLVED = 1e-8
#: Above this the defect is not resolved even when it falls at RK4's rate.
UNRESOLVED = 1e-4
#: Doublings of the grid tried by :func:`resolving_steps`.
DOUBLINGS = 8


def defect(basis: Any, steps: int) -> float:
    """``rho(N)``: the largest relative Simpson defect of the basis's step integrals on an
    N-step grid over ``[0, T]`` (0 for a piecewise-constant basis, exact on its grids).

    Parameters
    ----------
    basis : Basis
        The control basis.
    steps : int
        The grid's N.

    Returns
    -------
    float
        ``rho(N)``.
    """
    if basis is None or basis.kind == "piecewise":
        return 0.0
    T = float(basis.T)
    h = T / steps
    grid = np.arange(steps) * h
    simpson = (h / 6.0) * (basis.values(grid, side="right") + 4.0 * basis.values(grid + 0.5 * h)
                           + basis.values(grid + h, side="left"))
    x, w = np.polynomial.legendre.leggauss(8)
    # two panels a step, 8 Gauss-Legendre nodes each
    left = np.concatenate([grid[:, None] + 0.25 * h * (x + 1.0)[None, :],
                           grid[:, None] + 0.5 * h + 0.25 * h * (x + 1.0)[None, :]], axis=1)
    vals = basis.values(left.ravel()).reshape(steps, 16, basis.size)
    weights = 0.25 * h * np.concatenate([w, w])
    exact = np.einsum("kqj,q->kj", vals, weights)
    mass = np.einsum("kqj,q->j", np.abs(vals), weights)
    rel = np.abs(simpson - exact).sum(axis=0) / np.maximum(mass, 1e-300)
    return float(np.max(rel, initial=0.0))


def resolved(basis: Any, steps: int) -> bool:
    """Whether an N-step grid resolves the basis: ``rho(N) <= 1e-4`` and ``rho(2N)`` at most
    ``max(rho(N) / 10, 1e-8)`` (see the module's text; a defect that vanishes on N steps by
    symmetry but not on 2N is not resolved).

    Parameters
    ----------
    basis : Basis
        The control basis.
    steps : int
        The grid's N.

    Returns
    -------
    bool
        Whether the grid resolves the basis.
    """
    r1 = defect(basis, steps)
    return r1 <= UNRESOLVED and defect(basis, 2 * steps) <= max(0.1 * r1, RESOLVED)


def resolving_steps(problem: Any, limit: int) -> int | None:
    """The problem's grid if it resolves the basis, else the coarsest ``2^k N`` (k <= 8, at
    most ``limit`` steps) that does; None where none does. Kept on the problem.

    Parameters
    ----------
    problem : Problem
        The problem.
    limit : int
        The most steps a grid may have.

    Returns
    -------
    int or None
        The resolving grid's steps.
    """
    cache: dict[int, int | None] = problem.__dict__.setdefault("_resolving", {})
    N = int(problem.steps)
    if N not in cache:
        found: int | None = None
        if problem.n == 0 or problem.basis is None:
            found = N
        else:
            for k in range(DOUBLINGS + 1):
                steps = N << k
                if steps > limit:
                    break
                if resolved(problem.basis, steps):
                    found = steps
                    break
        cache[N] = found
    return cache[N]
