"""The motion of a solution, sampled: the posture, controls, joints and task coordinates.

One sampling function, :func:`motion`, gives the samples that the figures, the animation, the
HTML view and every export share: by default the RK4 grid ``t_k = k T / steps`` of the solve,
or, with ``rate=hz``, a uniform grid on which the platform's equation ``q' = G(q) u(t)`` (eq. 1)
is integrated again with SciPy (not interpolated).

The arm's joints: in the paper's formulation the joints ``x`` are static (the part of
``c = (lambda, x)`` that is not a control coefficient), so they appear as constant columns; the
arm holds them over the whole motion. A driven arm's joints are states, so they are among the
posture columns ``q``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError

__all__ = ["MAX_ROWS", "Motion", "as_result", "integrate_motion", "motion", "motion_meta",
           "output_names", "task_path", "velocity"]


#: Most rows of a resampled motion.
MAX_ROWS = 2_000_000


@dataclass(frozen=True)
class Motion:
    """Samples of a solution's motion: ``t`` (N,), posture ``q`` (N, n), controls ``u``
    (N, m), arm joints ``x`` (N, p) and task coordinates ``y = k(q, x)`` (N, r), with the
    column names of each part.

    Parameters
    ----------
    t : ndarray
        Times (N,), seconds.
    q, u, x, y : ndarray
        Posture (N, n), controls (N, m), arm joints (N, p), task coordinates (N, r).
    q_names, u_names, x_names, y_names : tuple of str
        The column names of each part.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    q_names: tuple[str, ...]
    u_names: tuple[str, ...]
    x_names: tuple[str, ...]
    y_names: tuple[str, ...]

    @property
    def columns(self) -> list[str]:
        """Column names in table order: ``t``, q, u, x, y."""
        return ["t", *self.q_names, *self.u_names, *self.x_names, *self.y_names]

    def table(self) -> NDArray[np.float64]:
        """The samples as one array (N, 1 + n + m + p + r) in :attr:`columns` order."""
        return np.column_stack([self.t, self.q, self.u, self.x, self.y])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def take(self, index: Any) -> Motion:
        """The samples at ``index`` (an integer array or a slice)."""
        return Motion(t=self.t[index], q=self.q[index], u=self.u[index], x=self.x[index],
                      y=self.y[index], q_names=self.q_names, u_names=self.u_names,
                      x_names=self.x_names, y_names=self.y_names)


def as_result(result: Any) -> Any:
    """``result``, checked to be a solve's result (every export starts from one).

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    SolveResult
        ``result``.

    Raises
    ------
    InvalidTypeError
        ``result`` is not an :class:`~endoik.SolveResult`.
    """
    from endoik.solver.result import SolveResult

    if not isinstance(result, SolveResult):
        raise InvalidTypeError("result", result, "an endoik.SolveResult")
    return result


def output_names(model: Any) -> tuple[str, ...]:
    """Names of the task coordinates: the model's own (``output_names``) or ``y0 .. y{r-1}``.

    A name that is already a posture, control or joint name gets the prefix ``y_``.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    tuple of str
        ``r`` names.
    """
    names = getattr(model, "output_names", None)
    out = [str(s) for s in names] if names and len(names) == model.r else \
        [f"y{i}" for i in range(model.r)]
    taken = {"t", *map(str, model.q), *map(str, model.u), *map(str, model.x)}
    return tuple(f"y_{s}" if s in taken else s for s in out)


@lru_cache(maxsize=64)
def _numeric(model: Any, what: str) -> Callable[..., Any]:
    """A NumPy function of the model: ``"f"`` -> ``G(q) u`` of (q, u), ``"k"`` -> ``k(q, x)``."""
    import sympy as sp

    if what == "f":
        expr, args = model.f, [list(model.q), list(model.u)]
    else:
        expr, args = model.k, [list(model.q), list(model.x)]
    return sp.lambdify(args, list(expr.subs(model.params)), modules="numpy")


def _columns(values: Sequence[Any], size: int, count: int) -> NDArray[np.float64]:
    """The outputs of a lambdified list, each broadcast to ``count`` samples, as (count, size)."""
    out = np.empty((count, size))
    for i, val in enumerate(values):
        out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (count,))
    return out


def task_path(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Task coordinates ``y = k(q, x)``, eq. (1), at N samples: q (N, n), x (N, p) -> (N, r).

    Parameters
    ----------
    model : Model
        The model whose task map ``k`` is evaluated.
    q : ndarray
        Postures (N, n).
    x : ndarray
        Arm joints (N, p).

    Returns
    -------
    ndarray
        Task coordinates (N, r).
    """
    N = q.shape[0]
    vals = _numeric(model, "k")(list(q.T), list(x.T))
    return _columns(vals, model.r, N)


def velocity(model: Any, q: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Posture velocity ``q' = G(q) u``, eq. (1), at N samples: q (N, n), u (N, m) -> (N, n).

    Parameters
    ----------
    model : Model
        The model whose ``G`` is evaluated.
    q : ndarray
        Postures (N, n).
    u : ndarray
        Controls (N, m).

    Returns
    -------
    ndarray
        Posture velocities (N, n).
    """
    N = q.shape[0]
    if model.n == 0:
        return np.zeros((N, 0))
    vals = _numeric(model, "f")(list(q.T), list(u.T))
    return _columns(vals, model.n, N)


def _grid(T: float, rate: float) -> NDArray[np.float64]:
    count = math.floor(T * rate * (1.0 + 1e-12)) + 1
    if count > MAX_ROWS:
        raise InvalidInputError("rate", rate, f"at most {MAX_ROWS / T:.6g} Hz for T = {T:g} "
                                f"(at most {MAX_ROWS} samples)")
    t = np.arange(count) / rate
    if T - t[-1] > 1e-9 * max(T, 1.0):
        t = np.append(t, T)
    else:
        t[-1] = min(t[-1], T)
    return t


def integrate_motion(problem: Any, c: Any, t: Any, *, rtol: float = 1e-10,
                     atol: float = 1e-12) -> NDArray[np.float64]:
    """Posture ``q(t)`` of eq. (1) under ``u(t) = P(t) lambda``, integrated with SciPy (DOP853)
    at the increasing times ``t`` in ``[0, T]``, shape (len(t), n).

    Independent of the RK4 grid of the solve: a piecewise-constant basis is integrated piece
    by piece, every other basis in one pass.

    Parameters
    ----------
    problem : Problem
        The problem (model, basis, start posture ``q0``, horizon ``T``).
    c : array_like
        The configuration ``c = (lambda, x)``.
    t : array_like
        Increasing times in ``[0, T]``.
    rtol, atol : float
        The integrator's tolerances.

    Returns
    -------
    ndarray
        Postures (len(t), n).

    Raises
    ------
    InvalidInputError
        Times outside ``[0, T]`` or not increasing, or a motion the integrator cannot follow.
    """
    from scipy.integrate import solve_ivp

    ts = v.times("t", t)
    c = problem.config(c)
    n = problem.n
    if n == 0:
        return np.zeros((ts.size, 0))
    if ts.size and (ts[0] < 0 or ts[-1] > problem.T * (1 + 1e-12) or np.any(np.diff(ts) < 0)):
        raise InvalidInputError("t", f"times in [{ts.min():g}, {ts.max():g}]",
                                f"increasing times in [0, T = {problem.T:g}]")
    f = _numeric(problem.model, "f")
    basis = problem.basis
    if basis.kind in ("piecewise", "piecewise_constant"):
        edges = np.linspace(0.0, problem.T, basis.size + 1)
    else:
        edges = np.array([0.0, problem.T])
    out = np.empty((ts.size, n))
    q = np.array(problem.q0, dtype=np.float64)
    rhs: Callable[[float, NDArray[np.float64]], Any]
    for a, b in itertools.pairwise(edges):
        inside = (ts >= a) & ((ts < b) | (b == edges[-1]))
        if basis.kind in ("piecewise", "piecewise_constant"):
            u_piece = problem.controls(c, [0.5 * (a + b)])[0]

            def rhs_piece(_t: float, qq: NDArray[np.float64], u_piece: Any = u_piece) -> Any:
                return np.asarray(f(list(qq), list(u_piece)), dtype=np.float64)

            rhs = rhs_piece
        else:
            def rhs_time(tt: float, qq: NDArray[np.float64]) -> Any:
                return np.asarray(f(list(qq), list(problem.controls(c, [tt])[0])),
                                  dtype=np.float64)

            rhs = rhs_time
        t_seg = np.unique(np.append(ts[inside], b))
        sol = solve_ivp(rhs, (a, b), q, method="DOP853", rtol=rtol, atol=atol, t_eval=t_seg)
        if not sol.success or sol.y.shape[1] != t_seg.size:
            raise InvalidInputError("c", "a motion the integrator could not follow",
                                    f"a motion integrable on [0, T] ({sol.message})")
        out[inside] = sol.y.T[np.searchsorted(t_seg, ts[inside])]
        q = sol.y[:, -1]
    return out


def motion(result: Any, rate: float | None = None) -> Motion:
    """The solution's motion as samples; the one sampling of figures, animation and exports.

    ``rate=None``: the RK4 grid of the solve (``problem.steps + 1`` samples, the trajectory
    of :attr:`~endoik.SolveResult.trajectory`). ``rate=hz``: the uniform times ``k / hz`` in
    ``[0, T]`` (and T itself when it is not a multiple of ``1 / hz``, so the last sample is the
    motion's end), where the posture is integrated again by :func:`integrate_motion`. A
    stationary arm (n = 0) has one sample, at t = 0.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    rate : float, optional
        Samples per second; None: the RK4 grid.

    Returns
    -------
    Motion
        The samples.

    Raises
    ------
    InvalidTypeError
        ``result`` is not a solve's result.
    InvalidInputError
        ``rate`` is not positive, or gives more than :data:`MAX_ROWS` samples.
    """
    result = as_result(result)
    pr = result.problem
    model = pr.model
    lam_x = pr.split(result.c)
    xs = lam_x[1]
    if rate is None or model.n == 0:
        if rate is not None:
            v.real("rate", rate, low=0.0, low_open=True)
        tr = result.trajectory
        t, q, y = np.asarray(tr.t), np.asarray(tr.q), np.asarray(tr.y)
        u = np.asarray(tr.u) if model.n else np.zeros((t.size, 0))
    else:
        rate = v.real("rate", rate, low=0.0, low_open=True)
        t = _grid(pr.T, rate)
        q = integrate_motion(pr, result.c, t)
        u = pr.controls(result.c, t)
        y = task_path(model, q, np.tile(xs, (t.size, 1)))
    x = np.tile(xs, (t.size, 1))
    return Motion(t=t.copy(), q=q.copy(), u=u.copy(), x=x, y=y.copy(),
                  q_names=tuple(map(str, model.q)), u_names=tuple(map(str, model.u)),
                  x_names=tuple(map(str, model.x)), y_names=output_names(model))


def motion_meta(result: Any, mo: Motion, rate: float | None) -> dict[str, Any]:
    """What a table or a message file of the motion says about it: the model, status,
    horizon, sampling, target and solve times.

    Parameters
    ----------
    result : SolveResult
        The solve's result.
    mo : Motion
        Its samples (:func:`motion`).
    rate : float or None
        Their rate, None for the RK4 grid.

    Returns
    -------
    dict
        JSON-ready attributes.
    """
    pr = result.problem
    compile_s = getattr(result, "compile_s", None)
    return {
        "model": pr.model.name, "status": str(result.status), "T": float(pr.T),
        "samples": "rk4-grid" if rate is None else f"integrated at {float(rate):g} Hz",
        "rate_hz": None if rate is None else float(rate), "rows": len(mo),
        "target": [float(a) for a in result.target],
        "time_s": float(result.time_s),
        "compile_s": None if compile_s is None else float(compile_s),
    }
