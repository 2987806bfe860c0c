"""Animation of a solution's motion over ``[0, T]``, saved as a GIF with Pillow.

The frames are samples of :func:`endoik.io.export.motion`, the samples of the figures and the
exports: the platform follows ``q(t)`` (eq. 1 under ``u(t) = P(t) lambda``) and the arm holds
the solution's joints ``x`` (the paper's static arm; a driven arm's joints move with q), so
the last frame shows ``k(q(T), x) = K(c)``. The chain is drawn from the model's points (see
:func:`endoik.viz.plotting.chain_path`). Planar motions are seen from above; motions drawn in 3-D
(:func:`endoik.viz.plotting.drawing`) get a 3-D view. A stationary arm (n = 0) has no motion in
the model: its animation moves the joints linearly from those of ``c0`` to the solution's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError
from endoik.io.export import Motion, motion, task_path
from endoik.problem.platform import planar_pose
from endoik.solver.result import SolveResult
from endoik.viz.axes import checked_result
from endoik.viz.chain import chain_path
from endoik.viz.drawing import Drawing, drawing, make_drawing, pose_size, triangle
from endoik.viz.obstacles import draw_obstacles, obstacles

__all__ = ["animate", "motion_frames"]


def motion_frames(result: SolveResult, frames: int = 40) -> Motion:
    """The ``frames`` samples of the animation, equally spaced over ``[0, T]``.

    They are samples of :func:`endoik.io.export.motion`: every ``k``-th point of the RK4 grid
    when ``frames`` is at most ``steps + 1`` (indices rounded to the grid), else the motion
    integrated at ``(frames - 1) / T`` Hz. For a stationary arm, ``t`` runs from 0 to 1 while
    the joints move from those of ``c0`` to the solution's.

    Parameters
    ----------
    result : SolveResult
        The solution whose motion is sampled.
    frames : int
        Number of samples, 2 to 10000.

    Returns
    -------
    Motion
        The samples ``t``, ``q``, ``u``, ``x``, ``y`` with their names.
    """
    result = checked_result(result)
    frames = v.integer("frames", frames, low=2, high=10_000)
    pr = result.problem
    model = pr.model
    if model.n == 0:
        s = np.linspace(0.0, 1.0, frames)
        x0 = pr.split(result.c0)[1]
        x = x0[None, :] + s[:, None] * (result.x - x0)[None, :]
        base = motion(result)
        return Motion(t=s, q=np.zeros((frames, 0)), u=np.zeros((frames, 0)), x=x,
                      y=task_path(model, np.zeros((frames, 0)), x), q_names=base.q_names,
                      u_names=base.u_names, x_names=base.x_names, y_names=base.y_names)
    mo = motion(result)
    if frames <= len(mo):
        return mo.take(np.linspace(0, len(mo) - 1, frames).round().astype(int))
    return motion(result, rate=(frames - 1) / pr.T)


def _nice(length: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) not above ``length``."""
    if not np.isfinite(length) or length <= 0:
        return 1.0
    e = 10.0 ** np.floor(np.log10(length))
    return float(max(m for m in (1.0, 2.0, 5.0) if m * e <= length) * e)


def _set(line: Any, pts: NDArray[np.float64], dim: int) -> None:
    if dim == 3:
        line.set_data_3d(pts[:, 0], pts[:, 1], pts[:, 2])
    else:
        line.set_data(pts[:, 0], pts[:, 1])


def animate(result: SolveResult, path: str | Path, *, frames: int = 40, fps: int = 20,
            size: tuple[int, int] = (480, 400), dpi: int = 80) -> Path:
    """Write a GIF of the motion over ``[0, T]`` to ``path``; returns the path.

    ``frames`` images (:func:`motion_frames`) of ``size`` pixels (width, height) at ``fps``
    frames per second, with labelled axes, a legend, a scale bar (planar views) and the time:
    the platform path so far and its posture, the chain, the end-effector trace, the target
    ``y_d`` and any obstacles of the problem's constraints.

    Parameters
    ----------
    result : SolveResult
        The solution whose motion is animated.
    path : str or Path
        The GIF file to write (its name ends in ``.gif``).
    frames : int
        Number of images, 2 to 10000.
    fps : int
        Frames per second, 1 to 100.
    size : (int, int)
        Width and height of the images in pixels, at least 16 x 16.
    dpi : int
        Dots per inch of the figure the frames are drawn on, 10 to 1000.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    InvalidInputError
        A parameter out of range, or a file name that does not end in ``.gif``.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    result = checked_result(result)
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
    whole = drawing(result)
    dr = drawing(result, mo) if result.problem.model.n else _stationary(result, mo)
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    scene = _Scene(whole, dr, np.vstack([whole.points(), dr.points()]))
    ax = _view(fig, scene)
    art = _artists(fig, ax, scene, result.problem)
    canvas.draw()  # everything that does not move, once; each frame draws only what moves
    background = canvas.copy_from_bbox(fig.bbox)
    images = [_frame(canvas, background, ax, art, scene, result, mo, i, (width, height))
              for i in range(len(mo))]
    images = _palette(images)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                   loop=0, optimize=False, disposal=1)
    return path


@dataclass(frozen=True)
class _Scene:
    """The whole motion (``whole``, on the RK4 grid), its frames (``dr``) and every point."""

    whole: Drawing
    dr: Drawing
    allp: NDArray[np.float64]

    @property
    def dim(self) -> int:
        return self.whole.dim

    @property
    def lo(self) -> NDArray[np.float64]:
        return np.asarray(self.allp.min(axis=0))

    @property
    def hi(self) -> NDArray[np.float64]:
        return np.asarray(self.allp.max(axis=0))

    @property
    def pad(self) -> float:
        return 0.08 * max(float((self.hi - self.lo).max()), 1e-6)


@dataclass(frozen=True)
class _Artists:
    """What moves from frame to frame (None where the drawing has no such part)."""

    trail: Any
    pose: Any
    eff: Any
    arm: Any
    title: Any
    marker: float

    @property
    def moving(self) -> list[Any]:
        return [a for a in (self.trail, self.pose, self.eff, self.arm, self.title)
                if a is not None]


def _view(fig: Any, sc: _Scene) -> Any:
    """The axes of the animation, with the limits that hold the whole motion."""
    whole, dim, lo, hi, pad = sc.whole, sc.dim, sc.lo, sc.hi, sc.pad
    if dim == 3:
        ax = fig.add_subplot(projection="3d")
        fig.subplots_adjust(left=0.0, right=1.0, bottom=0.16, top=0.92)
        ax.set_box_aspect(np.maximum(hi - lo, 0.05 * max(float((hi - lo).max()), 1e-9))
                          if whole.space == "world" else None)
    else:
        ax = fig.add_subplot()
        fig.subplots_adjust(left=0.13, right=0.97, bottom=0.2, top=0.91)
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    if dim == 3:
        ax.set_zlim(lo[2] - pad, hi[2] + pad)
        ax.set_zlabel(whole.labels[2], fontsize="small")
    else:
        ax.set_aspect("equal", adjustable="box")
        ax.grid(True, alpha=0.3)
    ax.set_xlabel(whole.labels[0], fontsize="small")
    ax.set_ylabel(whole.labels[1], fontsize="small")
    ax.tick_params(labelsize="x-small")
    return ax


def _artists(fig: Any, ax: Any, sc: _Scene, pr: Any) -> _Artists:
    """Draw what stays (the whole path faintly, the target, the obstacles, the scale bar and
    the legend) and make the lines that move, animated."""
    whole, dr, dim = sc.whole, sc.dr, sc.dim

    def line(*args: Any, **kw: Any) -> Any:
        return ax.plot(*([[], [], []] if dim == 3 else [[], []]), *args, **kw)[0]

    # the whole platform path faintly, the target and the obstacles: the same in every frame
    if whole.platform is not None:
        _set(line("-", color="0.85", lw=1), whole.platform, dim)
    draw_obstacles(ax, obstacles(pr), dim)
    if whole.target is not None:
        _set(line("*", color="C3", ms=13, mec="k", label="target $y_d$"),
             whole.target[None, :], dim)
    trail = line("-", color="C0", lw=1.8, label="platform path") \
        if dr.platform is not None else None
    marker = pose_size(sc.allp)
    pose = line("-", color="C2", lw=2, label="platform") if dr.platform is not None else None
    eff = line("--" if dr.space == "world" else "-", color="C1", lw=1.2,
               label="end-effector path" if dr.space == "world" else "path $y(t)$") \
        if dr.effector is not None else None
    arm = line("-o", color="k", lw=2.5, ms=4, label="arm") if dr.chain is not None else None
    if dim == 2:
        from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

        length = _nice(0.25 * float((sc.hi - sc.lo)[0] + 2 * sc.pad))
        ax.add_artist(AnchoredSizeBar(ax.transData, length, f"{length:g}", "lower right",
                                      frameon=False, size_vertical=0, pad=0.4,
                                      fontproperties={"size": "x-small"}))
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize="x-small",
               frameon=False)
    title = ax.set_title("", fontsize="small")
    art = _Artists(trail, pose, eff, arm, title, marker)
    for a in art.moving:
        a.set_animated(True)
    return art


def _frame(canvas: Any, background: Any, ax: Any, art: _Artists, sc: _Scene,
           result: SolveResult, mo: Motion, i: int, size: tuple[int, int]) -> Any:
    """The image of frame ``i``: what moves drawn over the background."""
    from PIL import Image

    whole, dr, dim = sc.whole, sc.dr, sc.dim
    pr = result.problem
    model = pr.model
    # trail and pose are drawn exactly when dr.platform is, eff with dr.effector and arm
    # with dr.chain (see _artists)
    if art.trail is not None and art.pose is not None and dr.platform is not None:
        _set(art.trail, whole.platform[: int(np.searchsorted(whole.t, mo.t[i], "right"))]
             if model.n and whole.platform is not None else dr.platform[: i + 1], dim)
        tri = dr.platform[i][None, :] if dr.heading is None else \
            triangle(dr.platform[i], dr.heading[i], art.marker)
        if dr.heading is not None and dim == 3:
            tri = np.column_stack([tri, np.full(len(tri), dr.platform[i][2])])
        _set(art.pose, tri, dim)
        art.pose.set_marker("o" if dr.heading is None else "None")
    if art.eff is not None and dr.effector is not None:
        _set(art.eff, dr.effector[: i + 1], dim)
    if art.arm is not None and dr.chain is not None:
        _set(art.arm, dr.chain[i], dim)
    art.title.set_text(f"{model.name}: t = {mo.t[i]:.2f} s of T = {pr.T:.2f} s" if model.n
                       else f"{model.name}: joints {100 * mo.t[i]:.0f}% of the way from c0")
    canvas.restore_region(background)
    for a in art.moving:
        ax.draw_artist(a)
    rgba = np.asarray(canvas.buffer_rgba())
    img = Image.fromarray(rgba[..., :3].copy())
    if img.size != size:
        img = img.resize(size)
    return img


def _palette(frames: list[Any]) -> list[Any]:
    """The frames quantized to one palette for the whole GIF, from the first frame (its
    legend has every colour)."""
    from PIL import Image

    images: list[Image.Image] = []
    for img in frames:
        palette = images[0] if images else img.quantize(colors=255,
                                                        method=Image.Quantize.MEDIANCUT)
        images.append(img.quantize(palette=palette, dither=Image.Dither.NONE))
    return images


def _stationary(result: SolveResult, mo: Motion) -> Drawing:
    """The drawing of a stationary arm's frames (its joints moving from c0 to the solution)."""
    model = result.problem.model
    chain = chain_path(model, mo.q, mo.x)
    return make_drawing(mo.t, mo.q_names, mo.q, mo.y, result.target, mo.y_names,
                        None if chain is None else chain[1], () if chain is None else chain[0],
                        [str(e) for e in model.k], pose=planar_pose(model))
