"""Animation of a solution's motion over ``[0, T]``, saved as a GIF with Pillow.

The platform follows the solution's trajectory ``q(t)`` (eq. 1 under the controls
``u(t) = P(t) lambda``); the arm joints move linearly from the start joints (the ``x`` part of
``c0``) to the solution's joints ``x``, so the end effector reaches ``k(q(T), x) = K(c)`` in the
last frame. A stationary arm (n = 0) is animated over the same interpolation of its joints.
The view is the plane of :func:`endoik.plotting.plot_path` (a top view for spatial arms).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from . import _validate as v
from .errors import InvalidInputError
from .plotting import _plane, _pose, _pose_size, _result, arm_points, end_effector
from .result import SolveResult

__all__ = ["animate", "motion_frames"]


def motion_frames(result: SolveResult, frames: int = 40) -> dict[str, NDArray[np.float64]]:
    """Sampled motion for ``frames`` equally spaced times in ``[0, T]``.

    Returns ``t`` (frames,), ``q`` (frames, n) interpolated on the RK4 grid, ``x`` (frames, p)
    moving linearly from the joints of ``c0`` to the solution's joints, and ``y``
    (frames, r) the end effector ``k(q, x)`` at each frame.
    """
    result = _result(result)
    frames = v.integer("frames", frames, low=2, high=10_000)
    pr = result.problem
    model = pr.model
    s = np.linspace(0.0, 1.0, frames)
    t = s * pr.T
    tr = result.trajectory
    if model.n:
        q = np.column_stack([np.interp(t, tr.t, tr.q[:, i]) for i in range(model.n)])
    else:
        q = np.zeros((frames, 0))
    x0 = pr.split(result.c0)[1]
    x = x0[None, :] + s[:, None] * (result.x - x0)[None, :]
    y = np.array([end_effector(model, q[i], x[i]) for i in range(frames)])
    return {"t": t, "q": q, "x": x, "y": y}


def animate(result: SolveResult, path: str | Path, *, frames: int = 40, fps: int = 20,
            size: tuple[int, int] = (480, 400), dpi: int = 80) -> Path:
    """Write a GIF of the motion over ``[0, T]`` to ``path``; returns the path.

    ``frames`` images of ``size`` pixels (width, height) are shown at ``fps`` frames per
    second: the platform path so far, the posture and the arm (from
    :data:`endoik.plotting.ARM_GEOMETRY`, else the end effector alone) at each time, the
    end-effector trace and the target ``y_d``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from PIL import Image

    result = _result(result)
    fps = v.integer("fps", fps, low=1, high=100)
    dpi = v.integer("dpi", dpi, low=10, high=1000)
    try:
        width, height = (int(size[0]), int(size[1]))
    except (TypeError, ValueError, IndexError) as exc:
        raise InvalidInputError("size", size, "(width, height) in pixels") from exc
    if width < 16 or height < 16:
        raise InvalidInputError("size", size, "at least 16 x 16 pixels")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise InvalidInputError("path", str(path), "a file name ending in .gif")
    mo = motion_frames(result, frames)
    pr = result.problem
    model = pr.model
    tr = result.trajectory

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.08, top=0.92)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    # fixed limits over the whole motion, so that the view does not jump
    pts = [mo["y"][:, :2]] if model.r >= 2 else []
    if model.r >= 2:
        pts.append(result.target[None, :2])
    view = _plane(model) if model.n else None
    if view is not None:
        pts.append(tr.q[:, [view[0], view[1]]])
    arms = [arm_points(model, mo["q"][i], mo["x"][i]) for i in range(frames)]
    pts += [a[:, :2] for a in arms if a is not None]
    allp = np.vstack(pts) if pts else np.zeros((1, 2))
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.1 * max(float((hi - lo).max()), 1e-6)
    marker = _pose_size(allp)

    images = []
    for i in range(frames):
        ax.clear()
        if view is not None:
            ix, iy, _ = view
            ax.plot(tr.q[:, ix], tr.q[:, iy], "-", color="0.85", lw=1)
            k = int(np.searchsorted(tr.t, mo["t"][i], side="right"))
            ax.plot(np.r_[tr.q[:k, ix], mo["q"][i, ix]], np.r_[tr.q[:k, iy], mo["q"][i, iy]],
                    "-", color="C0", lw=1.8)
            _pose(ax, mo["q"][i], view, color="C2", label="platform", size=marker)
        if model.r >= 2:
            if model.p:
                ax.plot(mo["y"][: i + 1, 0], mo["y"][: i + 1, 1], "--", color="C1", lw=1.2)
                arm = arms[i]
                if arm is not None:
                    ax.plot(arm[:, 0], arm[:, 1], "-o", color="k", lw=2.5, ms=4)
                else:
                    ax.plot([mo["y"][i, 0]], [mo["y"][i, 1]], "s", color="k")
            ax.plot([result.target[0]], [result.target[1]], "*", color="C3", ms=14, mec="k")
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
        label = f"t = {mo['t'][i]:.2f} / T = {pr.T:.2f}" if model.n else \
            f"joints {100 * i / (frames - 1):.0f}% of the way"
        ax.set_title(f"{model.name}: {label}", fontsize="medium")
        canvas.draw()
        rgba = np.asarray(canvas.buffer_rgba())
        img = Image.fromarray(rgba[..., :3].copy())
        if img.size != (width, height):
            img = img.resize((width, height))
        images.append(img.quantize(colors=255, method=Image.Quantize.MEDIANCUT))
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0, optimize=False, disposal=1)
    return path
