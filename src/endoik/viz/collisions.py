"""The robot's collision bodies along the motion and its closest approach to the world, for the
HTML view of a solve with a :class:`~endoik.Collision` constraint.

:func:`collision_view` poses the bodies of the constraint's robot geometry at the motion's
samples and takes coal's signed distance of every pair there (the constraint's pairs: robot -
world and the self pairs it checks); the closest approach at a time is the least of them, drawn
against the margin. :func:`body_traces` and :func:`clearance_traces` are the page's traces.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["body_traces", "clearance_traces", "collision_view", "hull"]

Array = NDArray[np.float64]


def hull(points: Array) -> tuple[Array, NDArray[np.int64]]:
    """The convex hull of ``points`` (V, 3) as its vertices and triangles (what coal takes of a
    mesh, and the primitives' sampled outlines).

    Parameters
    ----------
    points : ndarray, shape (V, 3)
        The points.

    Returns
    -------
    (ndarray, ndarray)
        The hull's vertices (H, 3) and triangles (F, 3), indices into the vertices.
    """
    from scipy.spatial import ConvexHull, QhullError

    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    try:
        h = ConvexHull(P)
    except (QhullError, ValueError):  # flat or too few points: no triangles
        return P, np.zeros((0, 3), dtype=np.int64)
    keep = np.unique(h.simplices)
    remap = np.full(P.shape[0], -1, dtype=np.int64)
    remap[keep] = np.arange(keep.size)
    return P[keep], remap[h.simplices]


def collision_view(result: Any, mo: Any) -> dict[str, Any] | None:
    """The bodies and the closest approach of the first :class:`~endoik.Collision` among the
    result's constraints, JSON-ready; None without one.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    mo : Motion
        The samples drawn (:func:`endoik.io.export.motion`).

    Returns
    -------
    dict or None
        ``bodies`` (each ``name``, ``points`` in the body's frame and ``faces``), ``R``
        (N, B, 3, 3) and ``p`` (N, B, 3) the bodies' poses at the samples, and ``clearance``:
        ``t``, ``d`` (the least signed distance over the pairs per sample), ``pair`` (the
        closest pair's label per sample) and ``margin``.
    """
    from endoik.constraints import bind
    from endoik.geometry.collision import Collision

    pr = result.problem
    con = next((c for c in pr.constraints or () if isinstance(c, Collision)), None)
    if con is None:
        return None
    fam: Any = bind(pr, [con], factor=1).families[0]  # the constraint's pairs
    q = np.asarray(mo.q, dtype=np.float64)
    x = np.asarray(mo.x, dtype=np.float64)
    poses, D = fam.pair_distances(q, x[0] if x.size else np.zeros(pr.p))
    bodies = []
    for body in fam.geo.bodies:
        P = body.shape.pose
        local = (body.shape.outline() - P[:3, 3]) @ P[:3, :3]  # in the shape's own frame
        V, F = hull(local)
        bodies.append({"name": body.name, "points": V.tolist(), "faces": F.tolist()})
    clearance: dict[str, Any] = {"t": np.asarray(mo.t, dtype=np.float64).tolist(),
                                 "margin": float(con.margin), "d": None, "pair": None}
    if D.shape[1]:
        k = np.argmin(D, axis=1)
        clearance["d"] = D[np.arange(D.shape[0]), k].tolist()
        clearance["pair"] = [fam.labels[i].split(" >= ")[0].removeprefix("Collision: ")
                             for i in k.tolist()]
    return {"bodies": bodies, "R": np.asarray(poses.R).tolist(),
            "p": np.asarray(poses.p).tolist(), "clearance": clearance}


def body_traces(view: dict[str, Any], k: int) -> list[Any]:
    """The robot's bodies at sample ``k`` as Plotly mesh traces (one a body).

    Parameters
    ----------
    view : dict
        A :func:`collision_view`.
    k : int
        The sample.

    Returns
    -------
    list of plotly.graph_objects.Mesh3d
        The bodies' hulls, posed.
    """
    import plotly.graph_objects as go

    R = np.asarray(view["R"], dtype=np.float64)
    p = np.asarray(view["p"], dtype=np.float64)
    k = min(k, R.shape[0] - 1)
    out = []
    for b, body in enumerate(view["bodies"]):
        V = np.asarray(body["points"], dtype=np.float64).reshape(-1, 3) @ R[k, b].T + p[k, b]
        V = V.astype(np.float32)  # the page carries every body at every frame
        F = np.asarray(body["faces"], dtype=np.int64).reshape(-1, 3)
        tri: dict[str, Any] = {"i": F[:, 0], "j": F[:, 1], "k": F[:, 2]} if F.size else {
            "alphahull": 0}
        out.append(go.Mesh3d(x=V[:, 0], y=V[:, 1], z=V[:, 2], **tri, color="#17becf",
                             opacity=0.45, flatshading=True, name=f"robot: {body['name']}",
                             legendgroup="robot", showlegend=b == 0, hoverinfo="name"))
    return out


def clearance_traces(view: dict[str, Any]) -> list[Any]:
    """The closest approach over time and the margin, as Plotly line traces.

    Parameters
    ----------
    view : dict
        A :func:`collision_view`.

    Returns
    -------
    list of plotly.graph_objects.Scatter
        The least distance per time (named "closest approach") and the margin (dashed).
    """
    import plotly.graph_objects as go

    cl = view["clearance"]
    t = np.asarray(cl["t"], dtype=np.float64)
    if cl.get("d") is None:
        return []
    d = np.asarray(cl["d"], dtype=np.float64)
    m = float(cl["margin"])
    return [go.Scatter(x=t, y=d, mode="lines", name="closest approach",
                       text=cl.get("pair"), hovertemplate="t = %{x:.3f} s<br>d = %{y:.4g} m"
                       "<br>%{text}<extra></extra>", line={"color": "#17becf"}),
            go.Scatter(x=[t[0], t[-1]], y=[m, m], mode="lines", name=f"margin = {m:g} m",
                       line={"color": "#d62728", "dash": "dash"})]
