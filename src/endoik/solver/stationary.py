"""Whether iteration (17) stopped at a local minimum of ``||e||``: first and second order.

The compiled loop stops when ``||e||`` stops decreasing (see ``engine.solve_loop``). That is a
first-order observation: a saddle of ``||e||^2`` (a stretched arm pointing past a target
inside its reach) stops it as well as a minimum does, and so does a step that cycles.
:func:`examine` tells them apart at the point where the loop stopped:

- first order, the stationarity ``sigma = ||J* e||_M / (sqrt(tr D) ||e||)`` of eqs. (8)-(9)
  (0 exactly where the gradient ``J' e`` of ``||e||^2 / 2`` vanishes);
- second order, the smallest eigenvalue of the Hessian ``H = J'J + sum_i e_i d^2 e_i`` of
  ``||e||^2 / 2`` in the metric ``M`` (``H v = mu M v``), from central differences of the
  compiled gradient ``J(c)' e(c)``, relative to ``tr D``.

A point with small ``sigma`` and no direction of negative curvature is a local minimum
(:attr:`Point.minimum`): ``stalled`` is then a fact. At a saddle, :func:`escape` moves along
the direction of negative curvature to a point of smaller ``||e||``, from which the iteration
goes on; where the point is not stationary, :func:`descend` takes one gradient step with a
line search (a cycle or a direction that does not descend is broken that way, together with
a smaller step).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

__all__ = ["CURVATURE_TOL", "Point", "descend", "escape", "examine", "settle"]

Array = NDArray[np.float64]
_F = TypeVar("_F", bound=Callable[..., Any])


def _quiet(fn: _F) -> _F:
    """Run ``fn`` with NumPy's floating-point warnings off: far from the target a model can
    overflow, and a value that is not finite is a failed trial here, not an error."""
    @functools.wraps(fn)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        with np.errstate(all="ignore"):
            return fn(*args, **kwargs)
    return wrapped  # type: ignore[return-value]
#: A relative curvature ``mu_min / tr D`` below ``-CURVATURE_TOL`` is a direction of descent.
CURVATURE_TOL = 1e-6
#: Up to this many unknowns the Hessian is differenced in full; above, Lanczos (ARPACK).
FULL_HESSIAN = 48


@dataclass(frozen=True)
class Point:
    """The first- and second-order facts at a point where the iteration stopped.

    Parameters
    ----------
    err : float
        ``||e||`` there.
    sigma : float
        The stationarity of eqs. (8)-(9) (0 at a stationary point of ``||e||^2``).
    curvature : float
        ``mu_min / tr D``: the smallest eigenvalue of the Hessian of ``||e||^2 / 2`` in the
        metric M, relative to ``tr D`` (NaN where it was not computed: ``sigma`` not small).
    direction : ndarray or None
        An M-unit eigenvector of ``mu_min``, oriented so that ``||e||`` decreases along it.
    gradient : ndarray
        ``J' e``, the Euclidean gradient of ``||e||^2 / 2``.
    """

    err: float
    sigma: float
    curvature: float
    direction: Array | None
    gradient: Array

    @property
    def stationary(self) -> bool:
        """Whether the second-order test was run (``sigma`` below the bound it was given)."""
        return not math.isnan(self.curvature)

    @property
    def minimum(self) -> bool:
        """A local minimum of ``||e||``: stationary, with no direction of negative curvature."""
        return self.stationary and self.curvature >= -CURVATURE_TOL


def _error_jacobian(problem: Any, c: Array, target: Array) -> tuple[bool, Array, Array]:
    """``(finite, e, Ey J)`` at ``c`` from the compiled forward pass."""
    ok, y, J = problem.engine.forward(np.ascontiguousarray(c, dtype=np.float64), True)
    if not ok:
        return False, np.full(problem.dim, np.nan), J
    if problem.task is None:
        return True, y - target, J
    e, Ey = problem.task.error_and_jacobian(y, target)
    G = Ey @ J
    return bool(np.all(np.isfinite(e)) and np.all(np.isfinite(G))), e, G


def error_norm(problem: Any, c: Array, target: Array) -> float:
    """``||e(c)||`` on the problem's grid (infinity where a value is not finite).

    Parameters
    ----------
    problem : Problem
        The problem on its grid.
    c, target : ndarray
        The configuration and the target.

    Returns
    -------
    float
        ``||e(c)||``.
    """
    ok, y, _J = problem.engine.forward(np.ascontiguousarray(c, dtype=np.float64), False)
    if not ok:
        return math.inf
    err = float(np.linalg.norm(problem.task_error(y, target)))
    return err if math.isfinite(err) else math.inf


def _gradient(problem: Any, c: Array, target: Array) -> Array:
    ok, e, G = _error_jacobian(problem, c, target)
    return G.T @ e if ok else np.full(c.shape[0], np.nan)


def _smallest(problem: Any, c: Array, target: Array, M: Array) -> tuple[float, Array]:
    """The smallest eigenvalue of ``H v = mu M v`` (H of ``||e||^2 / 2``, by central
    differences of the gradient) and its M-unit eigenvector."""
    from scipy.linalg import eigh

    s = c.shape[0]
    scale = 1e-5 * np.maximum(1.0, np.abs(c))

    def hv(v: Array, eps: float) -> Array:
        return (_gradient(problem, c + eps * v, target)
                - _gradient(problem, c - eps * v, target)) / (2.0 * eps)

    if s <= FULL_HESSIAN:
        H = np.empty((s, s))
        for j in range(s):
            u = np.zeros(s)
            u[j] = 1.0
            H[:, j] = hv(u, float(scale[j]))
        H = 0.5 * (H + H.T)
        if not np.all(np.isfinite(H)):
            return math.nan, np.zeros(s)
        w, V = eigh(H, M)
        return float(w[0]), V[:, 0]
    from scipy.sparse.linalg import LinearOperator, eigsh

    eps = float(1e-5 * max(1.0, float(np.linalg.norm(c)) / math.sqrt(s)))
    Minv = np.linalg.inv(M)

    def matvec(v: Array) -> Array:
        v = np.ravel(v)
        size = float(np.linalg.norm(v))
        return hv(v / size, eps) * size if size > 0.0 else np.zeros(s)

    op = LinearOperator((s, s), matvec=matvec, dtype=np.float64)
    minv = LinearOperator((s, s), matvec=lambda v: Minv @ np.ravel(v), dtype=np.float64)
    v0 = np.random.default_rng(0).standard_normal(s)
    w, V = eigsh(op, k=1, M=M, Minv=minv, which="SA", v0=v0, tol=1e-4, maxiter=20 * s)
    v = V[:, 0]
    return float(w[0]), v / math.sqrt(float(v @ M @ v))


@_quiet
def examine(problem: Any, c: Array, target: Array, *, sigma_tol: float) -> Point:
    """The first-order (and, where ``sigma < sigma_tol``, second-order) facts at ``c``.

    Parameters
    ----------
    problem : Problem
    c : ndarray, shape (s,)
    target : ndarray
        The problem's flat target (see :meth:`Problem.target`).
    sigma_tol : float
        The stationarity below which the Hessian is examined.

    Returns
    -------
    Point
    """
    c = np.asarray(c, dtype=np.float64)
    ok, e, G = _error_jacobian(problem, c, target)
    err = float(np.linalg.norm(e)) if ok else math.inf
    s = c.shape[0]
    if not ok or s == 0:
        return Point(err, math.nan if not ok else 0.0, math.nan if not ok else 0.0, None,
                     np.zeros(s))
    g = G.T @ e
    Minv = np.asarray(problem.Minv, dtype=np.float64)
    tr = float(np.einsum("ij,jk,ik->", G, Minv, G))
    gm = float(g @ Minv @ g)
    sigma = math.sqrt(max(gm, 0.0) / (tr * err * err)) if tr > 0.0 and err > 0.0 else 0.0
    if not math.isfinite(sigma) or not math.isfinite(tr):
        return Point(err, math.nan, math.nan, None, g)
    if sigma >= sigma_tol or err == 0.0 or tr == 0.0:
        return Point(err, sigma, math.nan, None, g)
    mu, v = _smallest(problem, c, target, np.asarray(problem.M, dtype=np.float64))
    if not math.isfinite(mu):
        return Point(err, sigma, math.nan, None, g)
    if float(g @ v) > 0.0:
        v = -v
    return Point(err, sigma, mu / tr, v if mu / tr < -CURVATURE_TOL else None, g)


def _search(problem: Any, c: Array, target: Array, d: Array, t0: float, err0: float
            ) -> tuple[Array, float] | None:
    """The first of ``c + t d``, ``t = t0, t0 / 2, ...`` (40 halvings), with ``||e||`` below
    ``err0`` by a relative 1e-9, and its ``||e||``; None if there is none."""
    t = t0
    for _ in range(40):
        ct = c + t * d
        err = error_norm(problem, ct, target)
        if err < err0 * (1.0 - 1e-9):
            return ct, err
        t *= 0.5
    return None


@_quiet
def escape(problem: Any, c: Array, target: Array, point: Point) -> tuple[Array, float] | None:
    """A point of smaller ``||e||`` along the direction of negative curvature of ``point``
    (both orientations tried), and its ``||e||``; None where none was found.

    The first trial length is where the quadratic model ``||e||^2 / 2 + mu t^2 / 2`` would
    reach 0, ``t = ||e|| / sqrt(-mu)``, at most ``max(1, ||c||_M)``.

    Parameters
    ----------
    problem : Problem
        The problem on its grid.
    c, target : ndarray
        The configuration and the target.
    point : Point
        The facts at ``c`` (see :func:`examine`).

    Returns
    -------
    tuple of (ndarray, float) or None
        The point and its ``||e||``, or None where none is found.
    """
    if point.direction is None:
        return None
    M = np.asarray(problem.M, dtype=np.float64)
    ok, _e, G = _error_jacobian(problem, c, target)
    trD = float(np.einsum("ij,jk,ik->", G, np.asarray(problem.Minv, dtype=np.float64), G))
    mu = -point.curvature * trD
    cap = max(1.0, math.sqrt(max(float(c @ M @ c), 0.0)))
    t0 = min(point.err / math.sqrt(mu), cap) if mu > 0.0 and ok else 1.0
    for sign in (1.0, -1.0):
        found = _search(problem, c, target, sign * point.direction, t0, point.err)
        if found is not None:
            return found
    return None


@_quiet
def descend(problem: Any, c: Array, target: Array, point: Point) -> tuple[Array, float] | None:
    """One step of steepest descent of ``||e||^2 / 2`` in the metric M from ``c``, with a
    line search from the length that minimises the linearised ``||e + t J d||`` (see
    :func:`escape` for the result).

    Parameters
    ----------
    problem : Problem
        The problem on its grid.
    c, target : ndarray
        The configuration and the target.
    point : Point
        The facts at ``c`` (see :func:`examine`).

    Returns
    -------
    tuple of (ndarray, float) or None
        The point and its ``||e||``, or None where none is found.
    """
    Minv = np.asarray(problem.Minv, dtype=np.float64)
    d = -(Minv @ point.gradient)
    ok, _e, G = _error_jacobian(problem, c, target)
    Gd = G @ d
    den = float(Gd @ Gd)
    if not ok or not den > 0.0:
        return None
    t0 = float(-(point.gradient @ d)) / den  # the minimiser of the linearised ||e + t G d||
    return _search(problem, c, target, d, t0, point.err)


@_quiet
def polish(problem: Any, c: Array, target: Array, err0: float, *, max_nfev: int = 200
           ) -> tuple[Array, float] | None:
    """A local minimiser of ``||e||^2`` from ``c`` by SciPy's trust-region least squares on the
    compiled error and Jacobian (at most ``max_nfev`` evaluations), where its ``||e||`` is
    below ``err0`` (see :func:`escape`): the method beside the iteration that tells a point
    where the iteration cycles from a local minimum of ``||e||``.

    Parameters
    ----------
    problem : Problem
        The problem on its grid.
    c, target : ndarray
        The configuration and the target.
    err0 : float
        ``||e||`` at ``c``.
    max_nfev : int
        The least-squares solver's evaluation limit.

    Returns
    -------
    tuple of (ndarray, float) or None
        The minimiser and its ``||e||``, or None where it is no better than ``c``.
    """
    from scipy.optimize import least_squares

    cache: dict[bytes, tuple[bool, Array, Array]] = {}

    def at(x: Array) -> tuple[bool, Array, Array]:
        key = np.asarray(x, dtype=np.float64).tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = _error_jacobian(problem, np.array(x, dtype=np.float64), target)
        return cache[key]

    def fun(x: Array) -> Array:
        ok, e, _G = at(x)
        return e if ok else np.full(problem.dim, 1e150)

    def jac(x: Array) -> Array:
        ok, _e, G = at(x)
        return G if ok else np.zeros((problem.dim, x.shape[0]))

    if not math.isfinite(err0) or c.shape[0] == 0:
        return None
    sol = least_squares(fun, np.array(c, dtype=np.float64), jac=jac, method="trf",
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=max_nfev)
    err = error_norm(problem, sol.x, target)
    return (np.asarray(sol.x, dtype=np.float64), err) if err < err0 else None


@_quiet
def settle(problem: Any, c: Array, target: Array,
           rows: Callable[[Array], tuple[Array, Array]], *, max_iter: int = 100
           ) -> tuple[Array, float] | None:
    """A local minimiser of ``||e||^2 / 2`` under ``g(c) <= 0`` near ``c`` by SciPy's SLSQP on
    the compiled error and Jacobian, where its ``||e||`` is below ``||e(c)||``: the method
    beside the constrained iteration that finds the KKT point a step that cannot shrink
    further (a near-singular inverse beside a bound) stopped short of.

    Parameters
    ----------
    problem : Problem
        The problem on its grid.
    c, target : ndarray
        The configuration and the target.
    rows : callable
        ``rows(c) -> (g, G)``: the constraints' values and gradients at ``c``.
    max_iter : int
        SLSQP's iteration limit.

    Returns
    -------
    tuple of (ndarray, float) or None
        The minimiser and its ``||e||``, or None where it is no better than ``c`` (whether it
        keeps the constraints is the caller's to check).
    """
    from scipy.optimize import minimize

    err0 = error_norm(problem, c, target)
    if not math.isfinite(err0) or c.shape[0] == 0:
        return None

    def fun(x: Array) -> tuple[float, Array]:
        ok, e, G = _error_jacobian(problem, np.asarray(x, dtype=np.float64), target)
        if not ok:
            return 1e300, np.zeros(x.shape[0])
        return 0.5 * float(e @ e), G.T @ e

    cons = {"type": "ineq", "fun": lambda x: -rows(x)[0], "jac": lambda x: -rows(x)[1]}
    sol = minimize(fun, np.array(c, dtype=np.float64), jac=True, method="SLSQP",
                   constraints=[cons], options={"maxiter": max_iter, "ftol": 1e-15})
    x = np.asarray(sol.x, dtype=np.float64)
    if not np.all(np.isfinite(x)):
        return None
    err = error_norm(problem, x, target)
    return (x, err) if err < err0 else None
