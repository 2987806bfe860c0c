"""Figures (Matplotlib), one function per figure kind.

Every function takes an optional ``ax=`` (a Matplotlib axes to draw into; a new figure is
made when it is None), returns the :class:`matplotlib.figure.Figure`, and never calls
``show()``. Nothing here selects a GUI backend, so the functions are safe under ``Agg``.
The figures of the iteration are in :mod:`endoik.viz.histories`, the chain's points in
:mod:`endoik.viz.chain`, obstacles and bounds in :mod:`endoik.viz.obstacles` and what is drawn
of a motion in :mod:`endoik.viz.drawing`; their names are available here too.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.io.export import motion
from endoik.solver.result import FlowSettings, SolveResult
from endoik.viz.axes import checked_result, new_axes
from endoik.viz.chain import ARM_GEOMETRY, arm_points, chain_path, end_effector, register_arm
from endoik.viz.drawing import Drawing, drawing, make_drawing, pose_size, task_labels, triangle
from endoik.viz.histories import (
    error_history,
    error_norms,
    plot_controls,
    plot_error_components,
    plot_errors,
)
from endoik.viz.obstacles import active_bounds, bounds_note, draw_obstacles, obstacles

__all__ = [
    "ARM_GEOMETRY",
    "Drawing",
    "active_bounds",
    "arm_points",
    "chain_path",
    "drawing",
    "end_effector",
    "error_history",
    "error_norms",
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
    "task_labels",
    "write_figures",
]


def _pose(ax: Any, xy: NDArray[np.float64], heading: float | None, *, color: str, label: str,
          size: float = 0.15) -> Any:
    """Draw a platform posture: an oriented triangle when a heading is known, else a dot."""
    if heading is None or not np.isfinite(heading):
        return ax.plot([xy[0]], [xy[1]], "o", color=color, ms=8, label=label, zorder=4)[0]
    return ax.fill(*triangle(xy, heading, size).T, color=color, alpha=0.7, label=label,
                   zorder=4)[0]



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

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    ax : matplotlib.axes.Axes, optional
        The axes to draw into (None: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    result = checked_result(result)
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
    size = pose_size(dr.points())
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
    draw_obstacles(ax, obstacles(pr), 2)
    if dr.target is not None:
        ax.plot([dr.target[0]], [dr.target[1]], "*", color="C3", ms=16, mec="k",
                label="target $y_d$")
    bounds_note(ax, active_bounds(result))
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
    """Task coordinates ``y_i(t) = k_i(q(t), x)`` over [0, T], each with its target y_d,i at T.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    ax : matplotlib.axes.Axes, optional
        The axes to draw into (None: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.
    """
    result = checked_result(result)
    fig, ax = new_axes(ax)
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

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    ax : matplotlib.axes.Axes, optional
        The axes to draw into (None: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.

    Raises
    ------
    InvalidInputError
        A motion drawn in the plane.
    """
    result = checked_result(result)
    pr = result.problem
    model = pr.model
    dr = drawing(result)
    if dr.dim != 3:
        raise InvalidInputError("result", f"a model drawn in the plane ({model.name}, "
                                f"r = {model.r})", "a spatial chain or a task of r = 3 or more "
                                "coordinates")
    fig, ax = new_axes(ax, projection="3d", figsize=(6.5, 5.5))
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
    draw_obstacles(ax, obstacles(pr), 3)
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

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    list of (str, callable)
        The file names and the functions that draw them.
    """
    result = checked_result(result)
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
    """Write every figure of :func:`figures` into ``folder``; returns the file names.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    folder : str or Path
        The folder (made when missing).
    dpi : int
        Resolution of the images.

    Returns
    -------
    list of str
        The paths written.
    """
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for name, func in figures(result):
        func(result).savefig(out / name, dpi=dpi)
        names.append(str(out / name))
    return names
