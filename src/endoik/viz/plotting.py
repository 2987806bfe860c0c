"""Figures (Matplotlib), one function per figure kind.

Every function takes an optional ``ax=`` (a Matplotlib axes to draw into; a new figure is
made when it is None), returns the :class:`matplotlib.figure.Figure`, and never calls
``show()``. Nothing here selects a GUI backend, so the functions are safe under ``Agg``.
"""

from __future__ import annotations

import contextlib
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.io.export import Motion, _pose_indices, motion, task_path
from endoik.solve.result import FlowSettings, SolveResult

__all__ = [
    "ARM_GEOMETRY",
    "Drawing",
    "active_bounds",
    "arm_points",
    "chain_path",
    "drawing",
    "end_effector",
    "error_history",
    "figures",
    "make_drawing",
    "obstacles",
    "plot_controls",
    "plot_error_components",
    "plot_errors",
    "plot_path",
    "plot_path_3d",
    "plot_task",
    "register_arm",
    "write_figures",
]


def _axes(ax: Any, *, projection: str | None = None, figsize: tuple[float, float] = (6.0, 4.0)
          ) -> tuple[Any, Any]:
    """``(figure, axes)``: the given axes and its figure, or a new figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def _result(result: Any) -> SolveResult:
    if not isinstance(result, SolveResult):
        raise InvalidInputError("result", result, "an endoik.SolveResult")
    return result


def error_norms(result: SolveResult) -> NDArray[np.float64]:
    """The history ``||e_k||`` of eq. (10) along the solve, shape (k+1,)."""
    return np.asarray(result.error_norms, dtype=np.float64)


def error_history(result: SolveResult) -> NDArray[np.float64]:
    """Error vectors ``e_k = K(c_k) - y_d``, eq. (10), along the iteration (17), shape (k+1, r).

    A :class:`~endoik.SolveResult` stores only the norms ``||e_k||``; this replays the
    iteration with :func:`endoik.replay` from ``result.c0`` with the result's inverse and step
    rule, for ``result.iterations`` steps, on the grid the result was verified on. It costs
    one Jacobian per iteration in Python, so it is meant for figures, not for long solves.
    Results of the flow (16) are refused: their steps are the integrator's.
    """
    from endoik.solve.solver import replay

    result = _result(result)
    st = result.settings
    if isinstance(st, FlowSettings):
        raise InvalidInputError("result", "a flow result", "a result of endoik.solve")
    rep = replay(result.problem, result.target, result.c0, iterations=result.iterations,
                 inverse=st.inverse, step=st.step)
    return rep.e


def _task_labels(result: SolveResult) -> list[str]:
    r = result.problem.r
    return [f"$e_{{{i + 1}}}$" for i in range(r)]


def plot_errors(result: SolveResult, ax: Any = None) -> Any:
    """Error norm ``||e_k||`` (eq. 10) per iteration k of (17), log scale."""
    result = _result(result)
    fig, ax = _axes(ax)
    errs = error_norms(result)
    k = np.arange(errs.size)
    pos = np.where(errs > 0, errs, np.nan)
    ax.semilogy(k, pos, lw=1.5, label=r"$\|e_k\|$")
    tol = result.settings.tol
    if tol:
        ax.axhline(float(tol), color="0.5", ls="--", lw=1, label=f"tol = {float(tol):g}")
    ax.set_xlabel("solver step" if isinstance(result.settings, FlowSettings) else "iteration $k$")
    ax.set_ylabel(r"error norm $\|e_k\|$")
    ax.set_title(f"{result.problem.model.name}: {result.status}, {result.iterations} iterations")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return fig


def plot_error_components(result: SolveResult, ax: Any = None, *,
                          history: Any = None) -> Any:
    """Components of the error ``e_k`` (eq. 10) against iteration k.

    ``history`` is an array (k+1, r) of error vectors; when None it is recomputed by
    :func:`error_history` (a replay of the fixed-step iteration).
    """
    result = _result(result)
    E = error_history(result) if history is None else np.asarray(history, dtype=np.float64)
    if E.ndim != 2 or E.shape[1] != result.problem.r:
        raise InvalidInputError("history", f"array of shape {E.shape}",
                                f"shape (iterations+1, {result.problem.r})")
    fig, ax = _axes(ax)
    k = np.arange(E.shape[0])
    for i, label in enumerate(_task_labels(result)):
        ax.plot(k, E[:, i], lw=1.5, label=label)
    ax.axhline(0.0, color="0.5", lw=0.8)
    big = np.nanmax(np.abs(E)) if E.size else 1.0
    if np.isfinite(big) and big > 0:
        ax.set_yscale("symlog", linthresh=max(float(result.settings.tol),
                                              1e-12 * big))
    ax.set_xlabel("iteration $k$")
    ax.set_ylabel(r"error component $e_{k,i}$")
    ax.set_title("error components")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def plot_controls(result: SolveResult, ax: Any = None) -> Any:
    """Controls ``u(t) = P(t) lambda`` of the solution on the time grid ``[0, T]``."""
    result = _result(result)
    pr = result.problem
    fig, ax = _axes(ax)
    if pr.n == 0:
        ax.text(0.5, 0.5, "stationary arm: no controls", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_axis_off()
        return fig
    t = pr.grid
    U = result.controls(t)
    for i, sym in enumerate(pr.model.u):
        ax.plot(t, U[:, i], lw=1.5, label=f"${_latex(sym)}(t)$")
    ax.set_xlim(0.0, pr.T)
    ax.set_xlabel("time $t$")
    ax.set_ylabel("control $u(t)$")
    ax.set_title("controls")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def _latex(sym: Any) -> str:
    import sympy as sp

    return sp.latex(sym)


# --- the chain's geometry ---------------------------------------------------------------------
# A model may declare its chain's named points (``model.points``: name -> SymPy (d, 1) matrix in
# q, x and the parameters, from the platform's reference point to the end effector); figures,
# the animation and the HTML view draw its links from them. Models without points fall back to
# ARM_GEOMETRY: a function (model, q, x) -> points (j, 2 or 3) registered by model name.

ArmGeometry = Callable[[Any, NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]


def _param(model: Any, name: str) -> float:
    for sym, val in model.params.items():
        if str(sym) == name:
            return float(val)
    raise KeyError(name)


def _planar_arm(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]
                ) -> NDArray[np.float64]:
    ls = np.array([_param(model, f"l{i + 1}") for i in range(x.size)])
    ang = np.cumsum(x)
    pts = np.zeros((x.size + 1, 2))
    pts[1:, 0] = np.cumsum(ls * np.cos(ang))
    pts[1:, 1] = np.cumsum(ls * np.sin(ang))
    return pts


def _unicycle_2r(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    px, py, th = q
    l1, l2 = _param(model, "l1"), _param(model, "l2")
    a = th + x[0]
    elbow = np.array([px + l1 * np.cos(a), py + l1 * np.sin(a)])
    ee = elbow + l2 * np.array([np.cos(a + x[1]), np.sin(a + x[1])])
    return np.array([[px, py], elbow, ee])


def _unicycle_3r(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]
                 ) -> NDArray[np.float64]:
    px, py, th = q
    h, l2, l3 = _param(model, "h"), _param(model, "l2"), _param(model, "l3")
    yaw = th + x[0]
    d = np.array([np.cos(yaw), np.sin(yaw)])
    r1, z1 = l2 * np.cos(x[1]), h + l2 * np.sin(x[1])
    r2, z2 = r1 + l3 * np.cos(x[1] + x[2]), z1 + l3 * np.sin(x[1] + x[2])
    return np.array([[px, py, 0.0], [px, py, h], [px + r1 * d[0], py + r1 * d[1], z1],
                     [px + r2 * d[0], py + r2 * d[1], z2]])


ARM_GEOMETRY: dict[str, ArmGeometry] = {
    "unicycle-2r": _unicycle_2r,
    "unicycle-3r": _unicycle_3r,
}
_PLANAR_ARM = re.compile(r"planar-arm-\d+r")


def register_arm(name: str, geometry: ArmGeometry) -> None:
    """Register the link geometry of models named ``name`` (for models without ``points``).

    ``geometry(model, q, x)`` returns the points (j, 2) or (j, 3) of the chain from the arm's
    base to its end effector, for platform posture ``q`` (n,) and joints ``x`` (p,).
    """
    if not isinstance(name, str) or not name:
        raise InvalidInputError("name", name, "a non-empty model name")
    if not callable(geometry):
        raise InvalidInputError("geometry", geometry, "a callable (model, q, x) -> points")
    ARM_GEOMETRY[name] = geometry


def end_effector(model: Any, q: Any, x: Any) -> NDArray[np.float64]:
    """End-effector coordinates ``k(q, x)``, eq. (1), shape (r,)."""
    q = np.asarray(q, dtype=np.float64).reshape(1, model.n)
    x = np.asarray(x, dtype=np.float64).reshape(1, model.p)
    return task_path(model, q, x)[0]


def _declared_points(model: Any) -> dict[str, Any]:
    pts = getattr(model, "points", None)
    try:
        return dict(pts) if pts else {}
    except (TypeError, ValueError):
        return {}


@lru_cache(maxsize=64)
def _points_numeric(model: Any) -> tuple[tuple[str, ...], int, Callable[..., Any]]:
    import sympy as sp

    pts = _declared_points(model)
    names = tuple(str(k) for k in pts)
    mats = [sp.Matrix(m) for m in pts.values()]
    d = max(m.shape[0] for m in mats)
    flat = []
    for m in mats:
        flat += [e for e in m.subs(model.params)] + [sp.S.Zero] * (d - m.shape[0])
    func = sp.lambdify([list(model.q), list(model.x)], flat, modules="numpy")
    return names, d, func


def chain_path(model: Any, q: Any, x: Any) -> tuple[tuple[str, ...], NDArray[np.float64]] | None:
    """The chain's named points along a motion: names and positions (N, j, d), d = 2 or 3.

    From the model's ``points`` (the chain from the platform's reference point to the end
    effector), else from :data:`ARM_GEOMETRY` (names ``p0 ..``); None when neither knows the
    chain. ``q`` (N, n) and ``x`` (N, p) are the posture and joints at N samples.
    """
    Q, X = np.asarray(q, dtype=np.float64), np.asarray(x, dtype=np.float64)
    N = Q.shape[0] if Q.ndim == 2 else 1
    Q, X = Q.reshape(N, model.n), X.reshape(N, model.p)
    if _declared_points(model):
        names, d, func = _points_numeric(model)
        vals = func(list(Q.T), list(X.T))
        P = np.empty((N, len(names) * d))
        for i, val in enumerate(vals):
            P[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return names, P.reshape(N, len(names), d)
    geom = ARM_GEOMETRY.get(model.name)
    if geom is None and _PLANAR_ARM.fullmatch(model.name):
        geom = _planar_arm
    if geom is None:
        return None
    P = np.array([np.asarray(geom(model, Q[i], X[i]), dtype=np.float64) for i in range(N)])
    return tuple(f"p{j}" for j in range(P.shape[1])), P


def arm_points(model: Any, q: Any, x: Any) -> NDArray[np.float64] | None:
    """The chain's points (j, d) at one posture ``q`` (n,) and joints ``x`` (p,), or None.

    See :func:`chain_path`.
    """
    chain = chain_path(model, np.asarray(q, dtype=np.float64).reshape(1, model.n),
                       np.asarray(x, dtype=np.float64).reshape(1, model.p))
    return None if chain is None else chain[1][0]


# --- obstacles and active bounds --------------------------------------------------------------
def _vector_attr(obj: Any, *names: str) -> NDArray[np.float64] | None:
    for name in names:
        val = getattr(obj, name, None)
        if val is None:
            continue
        try:
            arr = np.asarray(val, dtype=np.float64).ravel()
        except (TypeError, ValueError):
            continue
        if arr.size and np.all(np.isfinite(arr)):
            return arr
    return None


def obstacles(problem: Any) -> list[dict[str, Any]]:
    """The keep-out discs and balls among ``problem.constraints``: ``center`` (2 or 3,),
    ``radius`` and ``on`` (the point it keeps out, e.g. ``"platform"``).

    An obstacle is any constraint (or its ``obstacle``/``obstacles``) with a ``center`` and a
    ``radius``; anything else is skipped.
    """
    out: list[dict[str, Any]] = []
    cons = getattr(problem, "constraints", None) or ()
    try:
        cons = list(cons)
    except TypeError:
        return out
    for con in cons:
        cands = [con, getattr(con, "obstacle", None)]
        with contextlib.suppress(TypeError):
            cands += list(getattr(con, "obstacles", None) or ())
        for ob in cands:
            if ob is None:
                continue
            c = _vector_attr(ob, "center", "centre")
            r = _vector_attr(ob, "radius")
            if c is None or r is None or c.size not in (2, 3) or r.size != 1 or r[0] <= 0:
                continue
            out.append({"center": c, "radius": float(r[0]), "on": str(getattr(ob, "on", ""))})
    return out


def _entry(arr: NDArray[np.float64] | None, i: int) -> float:
    """``arr[i]`` of a bound vector (a single number applies to every entry), NaN if none."""
    if arr is None or (arr.size != 1 and i >= arr.size):
        return math.nan
    return float(arr[0] if arr.size == 1 else arr[i])


def active_bounds(result: SolveResult, mo: Motion | None = None, *, rtol: float = 1e-6
                  ) -> list[dict[str, Any]]:
    """Bounds at which the motion sits: ``name``, ``side`` ("lower"/"upper"), ``bound`` and
    ``t`` (the first time it is active).

    The bounds are the model's joint ``limits`` (name -> (lower, upper)) and the ``lower`` /
    ``upper`` of the problem's constraints (joint limits on x, control bounds on u, or on the
    names a constraint gives); a bound is active where a sample is within
    ``rtol * max(1, |bound|)`` of it.
    """
    result = _result(result)
    pr = result.problem
    model = pr.model
    mo = motion(result) if mo is None else mo
    columns = {name: mo.q[:, i] for i, name in enumerate(mo.q_names)}
    columns |= {name: mo.u[:, i] for i, name in enumerate(mo.u_names)}
    columns |= {name: mo.x[:, i] for i, name in enumerate(mo.x_names)}
    bounds: list[tuple[str, float, float]] = []
    for name, lim in dict(getattr(model, "limits", None) or {}).items():
        try:
            bounds.append((str(name), float(lim[0]), float(lim[1])))
        except (TypeError, ValueError, IndexError):
            continue
    for con in getattr(pr, "constraints", None) or ():
        lo, hi = _vector_attr(con, "lower"), _vector_attr(con, "upper")
        if lo is None and hi is None:
            continue
        kind = type(con).__name__.lower()
        names = getattr(con, "names", None)
        if names is None:
            names = mo.u_names if "control" in kind else mo.x_names if "joint" in kind else ()
        names = [str(s) for s in names]
        for i, name in enumerate(names):
            bounds.append((name, _entry(lo, i), _entry(hi, i)))
    out = []
    for name, lower, upper in bounds:
        col = columns.get(name)
        if col is None:
            continue
        for side, b in (("lower", lower), ("upper", upper)):
            if not math.isfinite(b):
                continue
            hits = np.flatnonzero(np.abs(col - b) <= rtol * max(1.0, abs(b)))
            if hits.size:
                out.append({"name": name, "side": side, "bound": b, "t": float(mo.t[hits[0]])})
    return out


# --- what is drawn ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Drawing:
    """What the figures, the animation and the HTML view draw of a motion, at N samples.

    ``space`` is ``"world"`` (the platform's plane, z up, and the chain's points) or ``"task"``
    (the first three task coordinates, for models whose posture is not a planar pose and that
    declare no points, such as the chained form). Arrays have ``dim`` = 2 or 3 columns:
    ``platform`` (N, dim) the reference point's path, ``heading`` (N,), ``chain``
    (N, j, dim) the links, ``effector`` (N, dim) the end effector's path, ``target`` (dim,)
    where the task's first ``dim`` coordinates are these positions; each None where absent.
    """

    space: str
    labels: tuple[str, ...]
    t: NDArray[np.float64]
    platform: NDArray[np.float64] | None
    heading: NDArray[np.float64] | None
    chain: NDArray[np.float64] | None
    chain_names: tuple[str, ...]
    effector: NDArray[np.float64] | None
    target: NDArray[np.float64] | None

    @property
    def dim(self) -> int:
        return len(self.labels)

    def points(self) -> NDArray[np.float64]:
        """Every drawn point, (k, dim): for limits that hold the whole motion."""
        parts = [a.reshape(-1, self.dim) for a in (self.platform, self.chain, self.effector,
                                                   self.target) if a is not None]
        P = np.vstack(parts) if parts else np.zeros((1, self.dim))
        P = P[np.all(np.isfinite(P), axis=1)]
        return P if P.size else np.zeros((1, self.dim))


def _pad(a: NDArray[np.float64] | None, d: int) -> NDArray[np.float64] | None:
    if a is None or a.shape[-1] == d:
        return a
    pad = [(0, 0)] * (a.ndim - 1) + [(0, d - a.shape[-1])]
    return np.pad(a, pad)


def _matches(a: NDArray[np.float64], b: NDArray[np.float64]) -> bool:
    return bool(np.all(np.abs(a - b) <= 1e-6 * (1.0 + np.abs(b))))


def task_labels(y_names: Sequence[str], y_exprs: Sequence[str] = ()) -> list[str]:
    """Axis labels of the task coordinates: the posture or joint name where ``y_i`` is one
    (the chained form's ``y = q``), else the coordinate's name."""
    exprs = list(y_exprs) + [""] * len(y_names)
    return [e if e.isidentifier() else str(n) for n, e in zip(y_names, exprs, strict=False)]


def make_drawing(t: Any, q_names: Sequence[str], q: Any, y: Any, target: Any,
                 y_names: Sequence[str] = (), chain: Any = None,
                 chain_names: Sequence[str] = (), y_exprs: Sequence[str] = (),
                 pose: Sequence[int] | None = None) -> Drawing:
    """A :class:`Drawing` from plain samples: times t (N,), posture q (N, n) with its names,
    task coordinates y (N, r) with their names and expressions, the target (r,), the
    chain's points (N, j, d) or None, and ``pose``: the indices in q of the platform's x, y
    and heading as the model declares them (None: read from the posture names)."""
    t = np.asarray(t, dtype=np.float64).ravel()
    N = t.size
    q = np.asarray(q, dtype=np.float64).reshape(N, -1)
    y = np.asarray(y, dtype=np.float64).reshape(N, -1)
    target = np.asarray(target, dtype=np.float64).ravel()
    r = y.shape[1]
    if isinstance(pose, list | tuple) and len(pose) == 3 and all(
            isinstance(i, int) and not isinstance(i, bool) and 0 <= i < q.shape[1]
            for i in pose):
        pose = (pose[0], pose[1], pose[2])
    else:
        pose = _pose_indices(type("M", (), {"q": list(q_names)}))
    P = None if chain is None else np.asarray(chain, dtype=np.float64)
    if P is not None and (P.ndim != 3 or P.shape[0] != N or P.shape[1] == 0):
        P = None
    if P is None and pose is None:
        d = max(2, min(r, 3))
        names = task_labels([str(s) for s in y_names] or [f"y{i}" for i in range(r)],
                            y_exprs)
        labels = tuple((names + [""] * 3)[:d])
        return Drawing("task", labels, t, None, None, None, (), _pad(y[:, :d], d),
                       _pad(target[:d], d))
    d = P.shape[2] if P is not None else 2
    platform = heading = None
    if pose is not None:
        ix, iy, ith = pose
        platform = _pad(q[:, [ix, iy]], d)
        heading = q[:, ith].copy()
    elif P is not None and q.shape[1]:
        platform = P[:, 0].copy()
    effector = P[:, -1].copy() if P is not None and (P.shape[1] > 1 or platform is None) \
        else None
    if P is not None:
        tip = P[-1, -1]
    else:
        # no chain: pose is not None (else the task drawing was returned), so the platform is
        assert platform is not None
        tip = platform[-1]
    goal = None
    for k in (d, 2):
        if r >= k and _matches(y[-1, :k], tip[:k]):
            goal = _pad(target[:k], d)
            break
    labels = ("x", "y", "z")[:d]
    if P is None and pose is not None and goal is None and r <= 3:
        # no chain, and the task is not the platform's position: read it as the end
        # effector's position in the platform's world (the case of a saved result)
        d = max(2, r)
        platform = _pad(q[:, [pose[0], pose[1]]], d)
        effector, goal, labels = _pad(y, d), _pad(target, d), ("x", "y", "z")[:d]
    elif pose is not None and P is None:
        labels = (q_names[pose[0]], q_names[pose[1]])
    return Drawing("world", labels, t, platform, heading, P, tuple(chain_names), effector, goal)


def drawing(result: SolveResult, mo: Motion | None = None) -> Drawing:
    """The :class:`Drawing` of a result's motion (default: :func:`endoik.io.export.motion`)."""
    result = _result(result)
    model = result.problem.model
    mo = motion(result) if mo is None else mo
    chain = chain_path(model, mo.q, mo.x)
    return make_drawing(mo.t, mo.q_names, mo.q, mo.y, result.target, mo.y_names,
                        None if chain is None else chain[1], () if chain is None else chain[0],
                        [str(e) for e in model.k], pose=_pose_indices(model))


# --- figures of the motion --------------------------------------------------------------------
def _pose(ax: Any, xy: NDArray[np.float64], heading: float | None, *, color: str, label: str,
          size: float = 0.15) -> Any:
    """Draw a platform posture: an oriented triangle when a heading is known, else a dot."""
    if heading is None or not np.isfinite(heading):
        return ax.plot([xy[0]], [xy[1]], "o", color=color, ms=8, label=label, zorder=4)[0]
    return ax.fill(*_triangle(xy, heading, size).T, color=color, alpha=0.7, label=label,
                   zorder=4)[0]


def _triangle(xy: NDArray[np.float64], heading: float, size: float) -> NDArray[np.float64]:
    c, s = np.cos(heading), np.sin(heading)
    body = np.array([[2.0, 0.0], [-1.0, 0.8], [-1.0, -0.8], [2.0, 0.0]]) * size
    return xy[:2] + body @ np.array([[c, s], [-s, c]])


def _pose_size(points: NDArray[np.float64]) -> float:
    """A posture marker size of about 3% of the drawing's extent."""
    extent = float(np.ptp(points[:, :2], axis=0).max()) if points.size else 1.0
    return max(0.03 * extent, 1e-3)


def _draw_obstacles(ax: Any, obs: list[dict[str, Any]], dim: int, *, label: bool = True
                    ) -> None:
    from matplotlib.patches import Circle

    for i, ob in enumerate(obs):
        c = ob["center"]
        if dim == 3 and getattr(ax, "name", "") == "3d":
            u, w = np.meshgrid(np.linspace(0, 2 * np.pi, 24), np.linspace(0, np.pi, 12))
            z0 = c[2] if c.size == 3 else 0.0
            ax.plot_surface(c[0] + ob["radius"] * np.cos(u) * np.sin(w),
                            c[1] + ob["radius"] * np.sin(u) * np.sin(w),
                            z0 + ob["radius"] * np.cos(w), color="C3", alpha=0.25, lw=0)
            continue
        ax.add_patch(Circle((c[0], c[1]), ob["radius"], color="C3", alpha=0.25, zorder=1,
                            label="obstacle" if label and i == 0 else None))


def _bounds_note(ax: Any, bounds: list[dict[str, Any]]) -> None:
    if not bounds:
        return
    text = "active bounds: " + ", ".join(f"{b['name']} {b['side']} {b['bound']:.3g}"
                                         for b in bounds[:6])
    ax.text(0.01, 0.01, text, transform=ax.transAxes, fontsize="x-small", va="bottom",
            color="C3", bbox={"facecolor": "white", "alpha": 0.7, "lw": 0})


def _axis_label(name: str) -> str:
    return f"${_latex_name(name)}$" if name else ""


def _latex_name(name: str) -> str:
    import sympy as sp

    return sp.latex(sp.Symbol(name))


def plot_path(result: SolveResult, ax: Any = None) -> Any:
    """The motion seen from above, beside its task coordinates over time.

    Left: the platform path q(t) with the posture at t = 0 and t = T, the end-effector path,
    the chain (from the model's ``points``, see :func:`chain_path`) at t = 0 and at T, the
    target y_d, obstacles and active bounds. Right (platforms only): each task coordinate
    y_i(t) with its target y_d,i at T (:func:`plot_task`), so no coordinate is hidden (the
    chained form's q3, a spatial arm's height). With ``ax`` given, only the left panel is
    drawn into it. Models with neither a planar pose nor points (the chained form) are drawn
    in their first two task coordinates.
    """
    result = _result(result)
    pr = result.problem
    model = pr.model
    if ax is None:
        from matplotlib.figure import Figure

        if model.n:
            fig = Figure(figsize=(11.0, 4.8), layout="constrained")
            ax, ax2 = fig.subplots(1, 2, width_ratios=[1.15, 1.0])
            plot_task(result, ax=ax2)
        else:
            fig = Figure(figsize=(6.0, 5.0), layout="constrained")
            ax = fig.add_subplot()
    fig = ax.figure
    dr = drawing(result)
    size = _pose_size(dr.points())
    if dr.platform is not None:
        ax.plot(dr.platform[:, 0], dr.platform[:, 1], "-", color="C0", lw=1.8,
                label="platform path")
        for k, color, when in ((0, "C2", "0"), (-1, "C3", "T")):
            _pose(ax, dr.platform[k], None if dr.heading is None else dr.heading[k],
                  color=color, label=f"posture at $t = {when}$", size=size)
    if dr.effector is not None and dr.effector.shape[0] > 1:
        label = "end-effector path" if dr.space == "world" else "path $y(t)$"
        ax.plot(dr.effector[:, 0], dr.effector[:, 1], "--" if dr.space == "world" else "-",
                color="C1", lw=1.4, label=label)
        if dr.space == "task":
            ax.plot(*dr.effector[0, :2], "o", color="C2", ms=7, label="$y(0)$")
    if dr.chain is not None:
        if dr.chain.shape[0] > 1:
            ax.plot(dr.chain[0, :, 0], dr.chain[0, :, 1], "-o", color="0.6", lw=2.0, ms=3,
                    alpha=0.7, label="arm at $t = 0$")
        ax.plot(dr.chain[-1, :, 0], dr.chain[-1, :, 1], "-o", color="k", lw=2.5, ms=4,
                label="arm at $T$")
    _draw_obstacles(ax, obstacles(pr), 2)
    if dr.target is not None:
        ax.plot([dr.target[0]], [dr.target[1]], "*", color="C3", ms=16, mec="k",
                label="target $y_d$")
    _bounds_note(ax, active_bounds(result))
    ax.set_xlabel(_axis_label(dr.labels[0]))
    ax.set_ylabel(_axis_label(dr.labels[1]))
    ax.set_aspect("equal", adjustable="datalim")
    where = "seen from above" if dr.space == "world" else "in task coordinates"
    ax.set_title(f"{model.name}: motion over [0, T], {where}" if model.n
                 else f"{model.name}: arm")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return fig


def plot_task(result: SolveResult, ax: Any = None) -> Any:
    """Task coordinates ``y_i(t) = k_i(q(t), x)`` over [0, T], each with its target y_d,i at T."""
    result = _result(result)
    fig, ax = _axes(ax)
    mo = motion(result)
    for i, name in enumerate(mo.y_names):
        line = ax.plot(mo.t, mo.y[:, i], lw=1.5, label=f"${_latex_name(name)}(t)$")[0]
        ax.plot([mo.t[-1]], [result.target[i]], "*", color=line.get_color(), ms=13, mec="k")
    ax.plot([], [], "*", color="0.5", ms=11, mec="k", label="target $y_{d,i}$ at $T$")
    ax.set_xlabel("time $t$")
    ax.set_ylabel("task coordinate $y_i(t)$")
    ax.set_title("task coordinates")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return fig


def plot_path_3d(result: SolveResult, ax: Any = None) -> Any:
    """3D view of the motion: the platform path in the plane z = 0 with its postures, the
    end-effector path, the chain at t = 0 and at T, the target y_d and obstacles.

    Needs a motion drawn in 3-D (:func:`drawing`): a chain with spatial points, or a model
    drawn in its task coordinates with r >= 3 (the chained form's (q1, q2, q3)).
    """
    result = _result(result)
    pr = result.problem
    model = pr.model
    dr = drawing(result)
    if dr.dim != 3:
        raise InvalidInputError("result", f"a model drawn in the plane ({model.name}, "
                                f"r = {model.r})", "a spatial chain or a task of r = 3 or more "
                                "coordinates")
    fig, ax = _axes(ax, projection="3d", figsize=(6.5, 5.5))
    if dr.platform is not None:
        P = dr.platform
        ax.plot(P[:, 0], P[:, 1], P[:, 2], "-", color="C0", lw=1.8, label="platform path")
        ax.plot(*P[0][:, None], "o", color="C2", label="platform at $t=0$")
        ax.plot(*P[-1][:, None], "o", color="C3", label="platform at $t=T$")
    if dr.effector is not None and dr.effector.shape[0] > 1:
        E = dr.effector
        ax.plot(E[:, 0], E[:, 1], E[:, 2], "--" if dr.space == "world" else "-", color="C1",
                lw=1.4, label="end-effector path" if dr.space == "world" else "path $y(t)$")
    if dr.chain is not None:
        for k, color, when in ((0, "0.6", "t = 0"), (-1, "k", "T")):
            if k == 0 and dr.chain.shape[0] == 1:
                continue
            C = dr.chain[k]
            ax.plot(C[:, 0], C[:, 1], C[:, 2], "-o", color=color, lw=2.5, ms=4,
                    label=f"arm at ${when}$")
    _draw_obstacles(ax, obstacles(pr), 3)
    if dr.target is not None:
        ax.plot(*dr.target[:, None], "*", color="C3", ms=14, mec="k", label="target $y_d$")
    if dr.space == "world":  # lengths to scale; task coordinates keep Matplotlib's cube
        lo, hi = dr.points().min(axis=0), dr.points().max(axis=0)
        ax.set_box_aspect(np.maximum(hi - lo, 0.05 * max(float((hi - lo).max()), 1e-9)))
    for setter, name in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel), dr.labels,
                            strict=True):
        setter(_axis_label(name))
    ax.set_title(f"{model.name}: motion over [0, T]")
    ax.legend(fontsize="small", loc="upper left")
    return fig


def figures(result: SolveResult) -> list[tuple[str, Callable[[SolveResult], Any]]]:
    """The figures that apply to ``result``: (file name, function) pairs.

    ``errors.png``; ``error_components.png`` (fixed-step solves: a replay of the iteration);
    ``controls.png`` (platforms); ``path.png``; ``path_3d.png`` where the motion is drawn in
    3-D (:func:`drawing`).
    """
    result = _result(result)
    st = result.settings
    out: list[tuple[str, Callable[[SolveResult], Any]]] = [("errors.png", plot_errors)]
    if not isinstance(st, FlowSettings) and not getattr(st.step, "adaptive", False):
        out.append(("error_components.png", plot_error_components))
    if result.problem.n:
        out.append(("controls.png", plot_controls))
    out.append(("path.png", plot_path))
    if drawing(result).dim == 3:
        out.append(("path_3d.png", plot_path_3d))
    return out


def write_figures(result: SolveResult, folder: str | Path, *, dpi: int = 100) -> list[str]:
    """Write every figure of :func:`figures` into ``folder``; returns the file names."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for name, func in figures(result):
        func(result).savefig(out / name, dpi=dpi)
        names.append(str(out / name))
    return names
