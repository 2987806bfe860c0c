"""An interactive view of a solution: one self-contained HTML page (Plotly, its script embedded).

The page shows, in 3D, the platform's path, its posture and the chain's links over ``[0, T]``
with a time slider and a play button, the end-effector path, the target, the obstacles of the
problem's constraints, and the error history ``||e_k||`` of the solve. It needs no network:
Plotly's JavaScript is inside the page. Planar motions are drawn in the plane z = 0.

The page is built from a *scene*, a JSON-ready dictionary (:func:`scene`), so that it can be
built again from a saved result (:func:`scene_from_dict`, ``endoik view result.json``).
"""

from __future__ import annotations

import html
import json
import math
import textwrap
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError, InvalidTypeError
from endoik.io.atomic import replace_file
from endoik.viz.checks import check_saved, check_scene
from endoik.viz.collisions import body_traces, clearance_traces, collision_view
from endoik.viz.drawing import Drawing, drawing, make_drawing
from endoik.viz.histories import error_norms
from endoik.viz.obstacles import active_bounds, obstacles

__all__ = ["MAX_FRAMES", "figure", "read_result", "scene", "scene_from_dict", "write_html"]

#: Most time steps on the slider (the motion's samples are thinned to this).
MAX_FRAMES = 100


def _list(a: NDArray[np.float64] | None) -> Any:
    return None if a is None else np.asarray(a, dtype=np.float64).tolist()


@dataclass(frozen=True)
class _Solve:
    """What the page says of the solve besides its motion."""

    model: str
    status: str
    message: str
    T: float
    tol: float | None
    norms: Any
    bounds: list[dict[str, Any]]
    iterations: int | None
    final_error: float | None


def _scene(dr: Drawing, solve: _Solve, obs: list[dict[str, Any]], bodies: Any = (),
           robot: dict[str, Any] | None = None) -> dict[str, Any]:
    out = {
        "format": "endoik-scene", "version": 1, "model": solve.model, "status": solve.status,
        "message": solve.message, "T": float(solve.T), "tol": solve.tol,
        "iterations": solve.iterations, "final_error": solve.final_error, "space": dr.space,
        "labels": list(dr.labels),
        "t": _list(dr.t), "platform": _list(dr.platform), "heading": _list(dr.heading),
        "chain": _list(dr.chain), "chain_names": list(dr.chain_names),
        "effector": _list(dr.effector), "target": _list(dr.target),
        "obstacles": [{"center": _list(o["center"]), "radius": float(o["radius"]),
                       "on": o.get("on", "")} for o in obs],
        "active_bounds": solve.bounds,
        "error_norms": [None if not math.isfinite(float(e)) else float(e)
                        for e in solve.norms],
        "bodies": list(bodies),
    }
    if robot is not None:  # a Collision constraint: the robot's bodies and closest approach
        out["robot"] = robot
    return out


def _bodies(constraints: Any) -> list[dict[str, Any]]:
    """The scene bodies of the :class:`~endoik.Collision` constraints among ``constraints``
    (objects, or their saved descriptions), as named point sets whose convex hulls the page
    draws."""
    from endoik.geometry.scene import described_body

    out: list[dict[str, Any]] = []
    for con in constraints or ():
        scene = getattr(con, "scene", None)
        if scene is not None and hasattr(scene, "bodies"):
            shapes = list(scene.bodies)
        elif isinstance(con, dict) and con.get("kind") == "collision":
            shapes = []
            for i, d in enumerate(con.get("scene") or ()):
                try:
                    shapes.append(described_body(d, f"collision.scene[{i}]"))
                except InvalidInputError as exc:  # a mesh file moved since, say: the rest
                    warnings.warn(f"the view leaves out a scene body: {exc}", stacklevel=3)
        else:
            continue
        out += [{"name": b.name, "points": _list(b.outline())} for b in shapes]
    return out


def _tol(settings: Any) -> float | None:
    val = settings.get("tol") if isinstance(settings, dict) else getattr(settings, "tol", None)
    return None if val is None else float(val)


def scene(result: Any) -> dict[str, Any]:
    """Everything the page draws, JSON-ready: the :func:`endoik.viz.plotting.drawing` of the
    motion (on the RK4 grid), the target, obstacles, active bounds and the error history; with
    a :class:`~endoik.Collision` constraint also ``robot``, the robot's collision bodies posed
    along the motion and the closest approach per time (:func:`collision_view`).

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    dict
        The scene.

    Raises
    ------
    InvalidTypeError
        ``result`` is not a :class:`~endoik.SolveResult`.
    """
    from endoik.io.export import motion
    from endoik.solver.result import SolveResult

    if not isinstance(result, SolveResult):
        raise InvalidTypeError("result", result, "an endoik.SolveResult")
    pr = result.problem
    mo = motion(result)
    dr = drawing(result, mo)
    tol, norms, obs = _tol(result.settings), error_norms(result), obstacles(pr)
    solve = _Solve(model=pr.model.name, status=str(result.status),
                   message=str(result.message), T=pr.T, tol=tol, norms=norms,
                   bounds=active_bounds(result), iterations=int(result.iterations),
                   final_error=float(result.final_error))
    return _scene(dr, solve, obs, _bodies(pr.constraints), collision_view(result, mo))


def _rows(data: dict[str, Any], key: str, N: int) -> NDArray[np.float64]:
    val = data.get(key)
    arr = np.asarray(val if val is not None else np.zeros((N, 0)), dtype=np.float64)
    return arr.reshape(N, -1)


def scene_from_dict(data: Any, source: str = "result") -> dict[str, Any]:
    """The scene of a saved result (the JSON of ``endoik solve --json`` or ``result.save``).

    A saved ``view`` (a scene) is used as it is; otherwise the scene is rebuilt from the
    result's ``trajectory`` (``t``, ``q`` with ``q_names``, ``y``, and the chain's ``points``
    where saved), ``target``, error history (``error_norms`` or ``errors``) and the
    obstacles saved among ``obstacles`` or the problem's ``constraints`` (entries with a
    ``center`` and a ``radius``). ``source`` names the file in error messages.

    Parameters
    ----------
    data : dict
        The saved result.
    source : str
        The file named in error messages.

    Returns
    -------
    dict
        The scene.

    Raises
    ------
    InvalidInputError
        Not a saved result, or one whose trajectory does not fit together.
    """
    if not isinstance(data, dict):
        raise InvalidInputError(source, type(data).__name__, "a JSON object of a saved result")
    if isinstance(data.get("view"), dict) and data["view"].get("format") == "endoik-scene":
        return check_scene(data["view"], source)
    if data.get("format") == "endoik-scene":
        return check_scene(data, source)
    tr = data.get("trajectory")
    if not isinstance(tr, dict) or "t" not in tr or "target" not in data:
        raise InvalidInputError(source, "a JSON object without 'trajectory' and 'target'",
                                "a saved result with its trajectory (endoik solve --json)")
    check_saved(data, tr, source)
    try:
        t = np.asarray(tr["t"], dtype=np.float64).ravel()
        N = t.size
        q, y = _rows(tr, "q", N), _rows(tr, "y", N)
        target = np.asarray(data["target"], dtype=np.float64).ravel()
        pts = tr.get("points") or {}
        chain = np.stack([np.asarray(p, dtype=np.float64) for p in pts.values()], axis=1) \
            if pts else None
        saved_norms: Any = data.get("error_norms", data.get("errors", []))
        norms = [math.nan if e is None or isinstance(e, str) else float(e)
                 for e in saved_norms]
        problem = data.get("problem") or {}
        q_names = tr.get("q_names") or [f"q{i + 1}" for i in range(q.shape[1])]
        if len(q_names) != q.shape[1]:
            raise InvalidInputError(f"{source}: trajectory.q_names", q_names,
                                    f"{q.shape[1]} names, one for each column of q")
        dr = make_drawing(t, q_names, q, y, target, tr.get("y_names") or (), chain,
                          list(pts), tr.get("y_exprs") or (), pose=tr.get("pose"))
        saved = list(data.get("obstacles") or ()) + [
            c for c in problem.get("constraints") or () if isinstance(c, dict)
            and "center" in c and "radius" in c]
        obs = [{"center": np.asarray(o["center"], dtype=np.float64).ravel(),
                "radius": float(o["radius"]), "on": str(o.get("on", ""))} for o in saved]
        settings = data.get("settings") or {}
        solve = _Solve(model=str(problem.get("model", "model")),
                       status=str(data.get("status", "")), message=str(data.get("message", "")),
                       T=float(problem.get("T", t[-1] if N else 0.0)), tol=_tol(settings),
                       norms=norms, bounds=list(data.get("active_bounds") or ()),
                       iterations=data.get("iterations"), final_error=data.get("final_error"))
        return _scene(dr, solve, obs, _bodies((data.get("details") or {}).get("constraints")))
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise InvalidInputError(source, "a result whose trajectory does not fit together",
                                f"a saved result of endoik solve --json ({exc})") from None


def _xyz(a: Any) -> NDArray[np.float64]:
    """Rows as (k, 3), planar rows in the plane z = 0."""
    arr = np.asarray(a, dtype=np.float64)
    arr = arr.reshape(-1, arr.shape[-1]) if arr.ndim > 1 else arr.reshape(1, -1)
    return np.pad(arr, [(0, 0), (0, 3 - arr.shape[1])]) if arr.shape[1] < 3 else arr[:, :3]


def _pose_outline(p: NDArray[np.float64], heading: float | None, size: float
                  ) -> NDArray[np.float64]:
    if heading is None:
        return p[None, :]
    c, s = math.cos(heading), math.sin(heading)
    body = np.array([[2.0, 0.0], [-1.0, 0.8], [-1.0, -0.8], [2.0, 0.0]]) * size
    xy = p[:2] + body @ np.array([[c, s], [-s, c]])
    return np.column_stack([xy, np.full(4, p[2])])


def _ball(center: NDArray[np.float64], radius: float, planar: bool) -> dict[str, Any]:
    if planar:  # a disc in the plane z = 0, as a fan of triangles
        a = np.linspace(0.0, 2 * np.pi, 33)[:-1]
        x = np.r_[center[0], center[0] + radius * np.cos(a)]
        y = np.r_[center[1], center[1] + radius * np.sin(a)]
        z = np.zeros(x.size)
        k = np.arange(1, 33)
        return {"x": x, "y": y, "z": z, "i": np.zeros(32, int), "j": k, "k": k % 32 + 1}
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 20), np.linspace(0, np.pi, 11))
    x = (center[0] + radius * np.cos(u) * np.sin(v)).ravel()
    y = (center[1] + radius * np.sin(u) * np.sin(v)).ravel()
    z = (center[2] + radius * np.cos(v)).ravel()
    return {"x": x, "y": y, "z": z, "alphahull": 0}


def figure(source: Any, *, frames: int = MAX_FRAMES) -> Any:
    """The Plotly figure of the page, from a :class:`~endoik.SolveResult` or a scene.

    Parameters
    ----------
    source : SolveResult or dict
        A solve's result, or a scene (:func:`scene`, :func:`scene_from_dict`).
    frames : int
        Most time steps on the slider (the motion's samples are thinned to this).

    Returns
    -------
    plotly.graph_objects.Figure
        The motion in 3D with its time slider, beside the error history.
    """
    from plotly.subplots import make_subplots

    sc = source if isinstance(source, dict) else scene(source)
    pa = _Paths.of(sc)
    N = pa.t.size
    robot = sc.get("robot")
    titles = ("motion over [0, T]" if N > 1 else "the arm", "error norm ||e_k|| per iteration")
    fig = make_subplots(rows=2, cols=2, column_widths=[0.66, 0.34], row_heights=[0.6, 0.4],
                        horizontal_spacing=0.07, vertical_spacing=0.12 if robot else 0.08,
                        specs=[[{"type": "scene", "rowspan": 2}, {"type": "xy"}],
                               [None, {"type": "xy"} if robot else None]],
                        subplot_titles=(*titles, "closest approach (signed distance)")
                        if robot else titles)
    _still(fig, sc, pa)
    # what moves: the posture, the chain and the end effector at the slider's time
    idx = np.unique(np.linspace(0, N - 1, min(max(frames, 2), N)).round().astype(int))
    first = len(fig.data)
    for tr in _moving(sc, pa, int(idx[-1])):
        fig.add_trace(tr, 1, 1)
    moving_ids = list(range(first, len(fig.data)))
    _errors(fig, sc)
    if robot:
        for tr in clearance_traces(robot):
            fig.add_trace(tr, 2, 2)
        fig.update_xaxes(title_text="t (s)", row=2, col=2)
        fig.update_yaxes(title_text="d (m)", row=2, col=2)
    slider, play = _animation(fig, sc, pa, idx, moving_ids)
    _notes(fig, sc)
    fig.update_layout(
        title={"text": _title(sc), "x": 0.01}, height=720, margin={"l": 10, "r": 10, "t": 70,
                                                                   "b": 110},
        sliders=[slider] if len(idx) > 1 else [], updatemenus=[play] if len(idx) > 1 else [],
        scene=_axes(sc, pa),
        legend={"x": 0.68, "y": 0.36, "xanchor": "left", "yanchor": "top"} if not robot else
        {"x": 0.01, "y": 0.95, "xanchor": "left", "yanchor": "top"},
    )
    return fig


@dataclass(frozen=True)
class _Paths:
    """The scene's paths as arrays, in 3D (planar rows in the plane z = 0), and every point."""

    t: NDArray[np.float64]
    platform: NDArray[np.float64] | None
    heading: NDArray[np.float64] | None
    chain: NDArray[np.float64] | None
    effector: NDArray[np.float64] | None
    P: NDArray[np.float64]

    @classmethod
    def of(cls, sc: dict[str, Any]) -> _Paths:
        t = np.asarray(sc["t"], dtype=np.float64)
        platform = None if sc["platform"] is None else _xyz(sc["platform"])
        heading = None if sc["heading"] is None else np.asarray(sc["heading"],
                                                                dtype=np.float64)
        chain = None if sc["chain"] is None else np.asarray(sc["chain"], dtype=np.float64)
        effector = None if sc["effector"] is None else _xyz(sc["effector"])
        allp = [a for a in (platform, effector) if a is not None]
        if chain is not None:
            allp.append(_xyz(chain.reshape(-1, chain.shape[-1])))
        if sc["target"] is not None:
            allp.append(_xyz(sc["target"]))
        P = np.vstack(allp) if allp else np.zeros((1, 3))
        return cls(t, platform, heading, chain, effector, P)

    @property
    def size(self) -> float:
        """The posture marker's size: about 3% of the drawing's extent."""
        extent = float(np.ptp(self.P[:, :2], axis=0).max()) if self.P.size else 1.0
        return max(0.03 * extent, 1e-3)


def _still(fig: Any, sc: dict[str, Any], pa: _Paths) -> None:
    """The traces that do not move: the paths, the target, obstacles and scene bodies."""
    import plotly.graph_objects as go

    platform, effector = pa.platform, pa.effector
    if platform is not None:
        fig.add_trace(go.Scatter3d(x=platform[:, 0], y=platform[:, 1], z=platform[:, 2],
                                   mode="lines", name="platform path",
                                   line={"color": "#1f77b4", "width": 4}), 1, 1)
    if effector is not None and pa.t.size > 1:
        world = sc["space"] == "world"
        fig.add_trace(go.Scatter3d(x=effector[:, 0], y=effector[:, 1], z=effector[:, 2],
                                   mode="lines", name="end-effector path" if world
                                   else "path y(t)",
                                   line={"color": "#ff7f0e", "width": 5}), 1, 1)
    if sc["target"] is not None:
        g = _xyz(sc["target"])[0]
        fig.add_trace(go.Scatter3d(x=[g[0]], y=[g[1]], z=[g[2]], mode="markers",
                                   name="target y_d", marker={"symbol": "diamond", "size": 7,
                                                              "color": "#d62728"}), 1, 1)
    for i, ob in enumerate(sc["obstacles"]):
        c = _xyz(ob["center"])[0]
        mesh = _ball(c, float(ob["radius"]), len(ob["center"]) == 2)
        fig.add_trace(go.Mesh3d(**mesh, color="#d62728", opacity=0.3, name="obstacle",
                                showlegend=i == 0, hoverinfo="name"), 1, 1)
    for i, body in enumerate(sc.get("bodies") or ()):
        V = np.asarray(body["points"], dtype=np.float64).reshape(-1, 3)
        fig.add_trace(go.Mesh3d(x=V[:, 0], y=V[:, 1], z=V[:, 2], alphahull=0, color="#7f7f7f",
                                opacity=0.35, name=f"scene: {body['name']}",
                                showlegend=i == 0, hoverinfo="name"), 1, 1)


def _moving(sc: dict[str, Any], pa: _Paths, k: int) -> list[Any]:
    """The posture, the chain and the end effector at sample ``k``."""
    import plotly.graph_objects as go

    out = []
    if pa.platform is not None:
        outline = _pose_outline(pa.platform[k], None if pa.heading is None else pa.heading[k],
                                pa.size)
        out.append(go.Scatter3d(x=outline[:, 0], y=outline[:, 1], z=outline[:, 2],
                                mode="lines" if pa.heading is not None else "markers",
                                name="platform posture",
                                line={"color": "#2ca02c", "width": 6},
                                marker={"color": "#2ca02c", "size": 6}))
    if pa.chain is not None:
        C = _xyz(pa.chain[k])
        out.append(go.Scatter3d(x=C[:, 0], y=C[:, 1], z=C[:, 2], mode="lines+markers",
                                name="arm", line={"color": "black", "width": 7},
                                marker={"color": "black", "size": 3},
                                text=sc.get("chain_names") or None))
    if pa.effector is not None:
        e = pa.effector[k]
        out.append(go.Scatter3d(x=[e[0]], y=[e[1]], z=[e[2]], mode="markers",
                                name="end effector" if sc["space"] == "world" else "y(t)",
                                marker={"color": "#ff7f0e", "size": 5}))
    if sc.get("robot"):
        out += body_traces(sc["robot"], k)
    return out


def _errors(fig: Any, sc: dict[str, Any]) -> None:
    """The error history ``||e_k||`` (log scale) with the tolerance."""
    import plotly.graph_objects as go

    norms = np.array([np.nan if e is None else float(e) for e in sc["error_norms"]])
    fig.add_trace(go.Scatter(x=np.arange(norms.size), y=np.where(norms > 0, norms, np.nan),
                             mode="lines", name="||e_k||", line={"color": "#9467bd"}), 1, 2)
    if sc.get("tol"):
        fig.add_trace(go.Scatter(x=[0, max(norms.size - 1, 1)], y=[sc["tol"], sc["tol"]],
                                 mode="lines", name=f"tol = {sc['tol']:g}",
                                 line={"color": "gray", "dash": "dash"}), 1, 2)
    fig.update_yaxes(type="log", title_text="||e_k||", row=1, col=2)
    fig.update_xaxes(title_text="iteration k", row=1, col=2)


def _animation(fig: Any, sc: dict[str, Any], pa: _Paths, idx: NDArray[np.int_],
               moving_ids: list[int]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The frames at the samples ``idx``, the time slider and the play button."""
    import plotly.graph_objects as go

    t = pa.t
    fig.frames = [go.Frame(name=str(int(k)), data=_moving(sc, pa, int(k)), traces=moving_ids)
                  for k in idx]
    step_args = {"mode": "immediate", "frame": {"duration": 0, "redraw": True},
                 "transition": {"duration": 0}}
    slider = {"active": len(idx) - 1, "pad": {"t": 40, "l": 10}, "len": 0.62, "x": 0.02,
              "currentvalue": {"prefix": "t = ", "suffix": " s"},
              "steps": [{"label": f"{t[k]:.2f}", "method": "animate",
                         "args": [[str(int(k))], step_args]} for k in idx]}
    play = {"type": "buttons", "direction": "left", "x": 0.02, "y": -0.02, "xanchor": "right",
            "yanchor": "top", "pad": {"t": 45, "r": 10}, "showactive": False,
            "buttons": [{"label": "Play", "method": "animate",
                         "args": [None, {"mode": "immediate", "fromcurrent": False,
                                         "frame": {"duration": 60, "redraw": True},
                                         "transition": {"duration": 0}}]},
                        {"label": "Pause", "method": "animate",
                         "args": [[None], {"mode": "immediate",
                                           "frame": {"duration": 0, "redraw": False}}]}]}
    return slider, play


def _title(sc: dict[str, Any]) -> str:
    status = sc.get("status") or ""
    err = sc.get("final_error")
    title = f"endoik: {sc.get('model', '')}, {status}"
    if sc.get("iterations") is not None:
        title += f", {sc['iterations']} iterations"
    if err is not None:
        title += f", ||e|| = {float(err):.3g}"
    return title


def _notes(fig: Any, sc: dict[str, Any]) -> None:
    """The solve's message and the active bounds, in the lower right corner."""
    notes = textwrap.wrap(html.escape(str(sc.get("message", ""))), 60)
    for b in sc.get("active_bounds") or ():
        notes.append(f"active bound: {html.escape(str(b['name']))} at its {b['side']} "
                     f"{float(b['bound']):.4g} (from t = {float(b['t']):.3g} s)")
    fig.add_annotation(text="<br>".join(n for n in notes if n), xref="paper", yref="paper",
                       x=1.0, y=0.0, showarrow=False, align="left", xanchor="right",
                       yanchor="bottom", font={"size": 11, "color": "#444"})


def _axes(sc: dict[str, Any], pa: _Paths) -> dict[str, Any]:
    """The 3D scene's axes: labelled, to scale in the world, seen from above when planar."""
    labels = list(sc["labels"]) + [""] * 3
    axes: dict[str, Any] = {"xaxis": {"title": {"text": labels[0]}},
                            "yaxis": {"title": {"text": labels[1]}},
                            "zaxis": {"title": {"text": labels[2]}}}
    if len(sc["labels"]) == 2:  # the plane z = 0 seen from above and a little from the side
        ex, ey = np.maximum(np.ptp(pa.P[:, :2], axis=0), 1e-9)
        m = max(ex, ey)
        axes["zaxis"] = {"range": [-0.1 * m, 0.1 * m], "showticklabels": False,
                         "title": {"text": ""}, "showgrid": False, "zeroline": False}
        axes["xaxis"]["showbackground"] = axes["yaxis"]["showbackground"] = False
        axes |= {"aspectmode": "manual", "aspectratio": {"x": ex / m, "y": ey / m, "z": 0.2},
                 "camera": {"eye": {"x": -0.5, "y": -1.1, "z": 1.6}}}
    else:
        axes |= {"aspectmode": "data" if sc["space"] == "world" else "cube",
                 "camera": {"eye": {"x": -1.4, "y": -1.8, "z": 1.0}}}
    return axes


def write_html(source: Any, path: str | Path, *, frames: int = MAX_FRAMES) -> Path:
    """Write the page of a :class:`~endoik.SolveResult` (or of a scene) to ``path``; returns it.

    One self-contained file: Plotly's JavaScript is embedded, so it opens with no network.

    Parameters
    ----------
    source : SolveResult or dict
        A solve's result, or a scene.
    path : str or Path
        The page to write (its name ends in ``.html``).
    frames : int
        Most time steps on the slider.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    InvalidInputError
        A file name that does not end in ``.html``, or a file that cannot be written.
    """
    if not isinstance(path, str | Path):
        raise InvalidTypeError("path", path, "a file name")
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise InvalidInputError("path", str(path), "a file name ending in .html")
    fig = figure(source, frames=frames)
    sc = source if isinstance(source, dict) else None
    name = (sc or {}).get("model") or getattr(getattr(getattr(source, "problem", None), "model",
                                                      None), "name", "result")
    text = fig.to_html(include_plotlyjs=True, full_html=True, auto_play=False,
                       config={"responsive": True, "displaylogo": False})
    text = text.replace("<head>", f"<head><title>endoik: {html.escape(str(name))}</title>", 1)
    return replace_file(path, lambda p: p.write_text(text, encoding="utf-8"))


def read_result(path: str | Path) -> dict[str, Any]:
    """The scene of a saved result file (JSON), see :func:`scene_from_dict`.

    Parameters
    ----------
    path : str or Path
        The saved result (JSON).

    Returns
    -------
    dict
        The scene.

    Raises
    ------
    InvalidInputError
        A file that cannot be read, or is not a saved result.
    """
    from endoik._io import read_regular

    p = Path(path)
    try:
        data = json.loads(read_regular(p, 1 << 30).decode("utf-8"))
    except OSError as exc:
        raise InvalidInputError("result", str(p), f"a readable JSON file, a regular file of at "
                                f"most 1 GiB ({exc.strerror or exc})") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InvalidInputError("result", str(p), f"a JSON file ({exc})") from None
    except RecursionError:
        raise InvalidInputError("result", str(p), "a JSON file (nested too deeply)") from None
    return scene_from_dict(data, source=str(p))
