"""Obstacles and active bounds of a problem: what the figures mark besides the motion.

Keep-out discs and balls among the problem's constraints (:func:`obstacles`), the bounds the
motion sits at (:func:`active_bounds`), and how a figure draws them.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.io.export import Motion, motion
from endoik.solver.result import SolveResult
from endoik.viz.axes import checked_result

__all__ = ["active_bounds", "bounds_note", "draw_obstacles", "obstacles"]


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

    Parameters
    ----------
    problem : Problem
        The problem whose constraints are read.

    Returns
    -------
    list of dict
        One entry per obstacle.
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

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    mo : Motion, optional
        The samples of its motion (default :func:`endoik.io.export.motion`).
    rtol : float
        Relative distance at which a bound counts as active.

    Returns
    -------
    list of dict
        One entry per active side of a bound.
    """
    result = checked_result(result)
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



def draw_obstacles(ax: Any, obs: list[dict[str, Any]], dim: int, *, label: bool = True
                    ) -> None:
    """Draw the obstacles: discs in the plane, balls on a 3-D axes.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes to draw into.
    obs : list of dict
        The obstacles of :func:`obstacles`.
    dim : int
        2 (discs) or 3 (balls, on a 3-D axes).
    label : bool
        Whether the first disc gets the legend entry ``obstacle``.
    """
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


def bounds_note(ax: Any, bounds: list[dict[str, Any]]) -> None:
    """Name the active bounds in a note in the axes' lower left corner.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes to write into.
    bounds : list of dict
        The bounds of :func:`active_bounds` (the first six are named).
    """
    if not bounds:
        return
    text = "active bounds: " + ", ".join(f"{b['name']} {b['side']} {b['bound']:.3g}"
                                         for b in bounds[:6])
    ax.text(0.01, 0.01, text, transform=ax.transAxes, fontsize="x-small", va="bottom",
            color="C3", bbox={"facecolor": "white", "alpha": 0.7, "lw": 0})

