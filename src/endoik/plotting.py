"""Figures (Matplotlib), one function per figure kind.

Every function takes an optional ``ax=`` (a Matplotlib axes to draw into; a new figure is
made when it is None), returns the :class:`matplotlib.figure.Figure`, and never calls
``show()``. Nothing here selects a GUI backend, so the functions are safe under ``Agg``.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .result import FlowSettings, SolveResult

__all__ = [
    "ARM_GEOMETRY",
    "arm_points",
    "end_effector",
    "error_history",
    "plot_controls",
    "plot_error_components",
    "plot_errors",
    "plot_path",
    "plot_path_3d",
    "register_arm",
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


def error_history(result: SolveResult) -> NDArray[np.float64]:
    """Error vectors ``e_k = K(c_k) - y_d``, eq. (10), along the iteration (17), shape (k+1, r).

    A :class:`~endoik.SolveResult` stores only the norms ``||e_k||``; this replays the
    iteration with :func:`endoik.replay` from ``result.c0`` with the result's inverse and step
    rule, for ``result.iterations`` steps, on the grid the result was verified on. It costs
    one Jacobian per iteration in Python, so it is meant for figures, not for long solves.
    Results of the flow (16) are refused: their steps are the integrator's.
    """
    from .solver import replay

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
    errs = np.asarray(result.error_norms, dtype=np.float64)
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


# --- arm geometry -----------------------------------------------------------------------------
# A Model knows only its task map k(q, x), not where its links are. To draw an arm, plotting
# looks the model's name up in ARM_GEOMETRY: a function (model, q, x) -> points (j, 2 or 3),
# the chain from the arm's base to its end effector. Models without an entry are drawn as
# their end effector alone. Register your own with register_arm().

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
    """Register the link geometry of models named ``name``.

    ``geometry(model, q, x)`` returns the points (j, 2) or (j, 3) of the chain from the arm's
    base to its end effector, for platform posture ``q`` (n,) and joints ``x`` (p,).
    """
    if not isinstance(name, str) or not name:
        raise InvalidInputError("name", name, "a non-empty model name")
    if not callable(geometry):
        raise InvalidInputError("geometry", geometry, "a callable (model, q, x) -> points")
    ARM_GEOMETRY[name] = geometry


@lru_cache(maxsize=64)
def _k_numeric(model: Any) -> Callable[..., Any]:
    import sympy as sp

    k = model.k.subs(model.params)
    return sp.lambdify([list(model.q), list(model.x)], list(k), modules="numpy")


def end_effector(model: Any, q: Any, x: Any) -> NDArray[np.float64]:
    """End-effector coordinates ``k(q, x)``, eq. (1), shape (r,)."""
    q = np.asarray(q, dtype=np.float64).reshape(model.n)
    x = np.asarray(x, dtype=np.float64).reshape(model.p)
    return np.asarray(_k_numeric(model)(list(q), list(x)), dtype=np.float64).reshape(model.r)


def arm_points(model: Any, q: Any, x: Any) -> NDArray[np.float64] | None:
    """Link points of the arm at ``(q, x)`` from :data:`ARM_GEOMETRY`, or None if unknown."""
    geom = ARM_GEOMETRY.get(model.name)
    if geom is None and _PLANAR_ARM.fullmatch(model.name):
        geom = _planar_arm
    if geom is None:
        return None
    q = np.asarray(q, dtype=np.float64).reshape(model.n)
    x = np.asarray(x, dtype=np.float64).reshape(model.p)
    return np.asarray(geom(model, q, x), dtype=np.float64)


def _plane(model: Any) -> tuple[int, int, int | None]:
    """Indices of the platform's planar position and heading in q (heading None if absent)."""
    names = [str(s) for s in model.q]
    ix, iy = (names.index("px"), names.index("py")) if {"px", "py"} <= set(names) else (0, 1)
    ith = next((names.index(h) for h in ("theta", "th", "heading") if h in names), None)
    return ix, iy, ith


def _pose(ax: Any, q: NDArray[np.float64], view: tuple[int, int, int | None], *, color: str,
          label: str, size: float = 0.15) -> None:
    """Draw a platform posture: an oriented triangle when a heading is known, else a dot."""
    ix, iy, ith = view
    px, py = q[ix], q[iy]
    if ith is None:
        ax.plot([px], [py], "o", color=color, ms=8, label=label, zorder=4)
        return
    th = q[ith]
    c, s = np.cos(th), np.sin(th)
    body = np.array([[2.0, 0.0], [-1.0, 0.8], [-1.0, -0.8], [2.0, 0.0]]) * size
    rot = body @ np.array([[c, s], [-s, c]])
    ax.fill(px + rot[:, 0], py + rot[:, 1], color=color, alpha=0.7, label=label, zorder=4)


def _pose_size(*points: NDArray[np.float64] | None) -> float:
    """A posture marker size of about 3% of the drawing's extent."""
    pts = np.vstack([p for p in points if p is not None])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    extent = float(np.ptp(pts, axis=0).max()) if pts.size else 1.0
    return max(0.03 * extent, 1e-3)


def _draw_arm(ax: Any, pts: NDArray[np.float64] | None, ee: NDArray[np.float64], *,
              color: str, label: str, alpha: float = 1.0) -> None:
    if pts is None:
        ax.plot([ee[0]], [ee[1]], "s", color=color, alpha=alpha, label=label + " (end effector)")
        return
    ax.plot(pts[:, 0], pts[:, 1], "-o", color=color, lw=2.5, ms=4, alpha=alpha, label=label)


def plot_path(result: SolveResult, ax: Any = None) -> Any:
    """The motion in the plane: platform path q(t) with the posture drawn at t = 0 and t = T,
    the end-effector path, the arm drawn at T (and faintly at the start joints of ``c0``),
    and the target y_d marked.

    The plane is the platform's ``(px, py)`` (or its first two posture coordinates) and the
    first two task coordinates. The arm is drawn from :data:`ARM_GEOMETRY`; a model without an
    entry is drawn as its end effector alone.
    """
    result = _result(result)
    pr = result.problem
    model = pr.model
    fig, ax = _axes(ax, figsize=(6.0, 5.0))
    tr = result.trajectory
    x0 = pr.split(result.c0)[1]
    if model.n:
        view = _plane(model)
        ix, iy, _ = view
        ax.plot(tr.q[:, ix], tr.q[:, iy], "-", color="C0", lw=1.8, label="platform path")
        size = _pose_size(tr.q[:, [ix, iy]], tr.y[:, :2] if model.r >= 2 else None)
        _pose(ax, tr.q[0], view, color="C2", label="posture at $t = 0$", size=size)
        _pose(ax, tr.q[-1], view, color="C3", label="posture at $t = T$", size=size)
    if model.p and model.r >= 2:
        ax.plot(tr.y[:, 0], tr.y[:, 1], "--", color="C1", lw=1.2, label="end-effector path")
        q_start = tr.q[0] if model.n else np.zeros(0)
        _draw_arm(ax, arm_points(model, q_start, x0), end_effector(model, q_start, x0),
                  color="0.55", label="arm at start ($c_0$)", alpha=0.6)
        _draw_arm(ax, arm_points(model, tr.q[-1], result.x), tr.y[-1], color="k",
                  label="arm at $T$")
    if model.r >= 2:
        ax.plot([result.target[0]], [result.target[1]], "*", color="C3", ms=16, mec="k",
                label="target $y_d$")
    if model.n:
        ax.set_xlabel(f"${_latex(model.q[view[0]])}$")
        ax.set_ylabel(f"${_latex(model.q[view[1]])}$")
    else:
        ax.set_xlabel("$y_1$")
        ax.set_ylabel("$y_2$")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{model.name}: motion over [0, T]" if model.n else f"{model.name}: arm")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    return fig


def plot_path_3d(result: SolveResult, ax: Any = None) -> Any:
    """3D view of a spatial arm's motion: the platform path in the plane z = 0, the end-effector
    path, the arm at T, and the target y_d. Needs a task (x, y, z) (r = 3)."""
    result = _result(result)
    pr = result.problem
    model = pr.model
    if model.r != 3:
        raise InvalidInputError("result", f"a model with r = {model.r}",
                                "a spatial task (x, y, z), r = 3")
    fig, ax = _axes(ax, projection="3d", figsize=(6.0, 5.0))
    tr = result.trajectory
    if model.n:
        ix, iy, _ = _plane(model)
        z = np.zeros(tr.q.shape[0])
        ax.plot(tr.q[:, ix], tr.q[:, iy], z, "-", color="C0", lw=1.8, label="platform path")
        ax.plot([tr.q[0, ix]], [tr.q[0, iy]], [0.0], "o", color="C2", label="platform at $t=0$")
        ax.plot([tr.q[-1, ix]], [tr.q[-1, iy]], [0.0], "o", color="C3",
                label="platform at $t=T$")
    ax.plot(tr.y[:, 0], tr.y[:, 1], tr.y[:, 2], "--", color="C1", lw=1.2,
            label="end-effector path")
    pts = arm_points(model, tr.q[-1], result.x) if model.p else None
    if pts is not None and pts.shape[1] == 3:
        ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color="k", lw=2.5, ms=4,
                label="arm at $T$")
    else:
        ax.plot([tr.y[-1, 0]], [tr.y[-1, 1]], [tr.y[-1, 2]], "s", color="k",
                label="end effector at $T$")
    yd = result.target
    ax.plot([yd[0]], [yd[1]], [yd[2]], "*", color="C3", ms=14, mec="k", label="target $y_d$")
    ax.set_xlabel("$x$")
    ax.set_ylabel("$y$")
    ax.set_zlabel("$z$")
    ax.set_title(f"{model.name}: motion over [0, T]")
    ax.legend(fontsize="small", loc="upper left")
    return fig
