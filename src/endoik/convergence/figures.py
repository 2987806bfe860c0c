"""Figures of the convergence analysis: radius surfaces ``r(h, kappa)`` (the paper's Figures 1
and 2) and empirical convergence maps. Built on :class:`matplotlib.figure.Figure`, so no
Matplotlib backend is selected here; each function takes ``ax=`` where it draws one panel and
returns the figure without showing it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from endoik.convergence import radii as _radii
from endoik.errors import InvalidInputError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

__all__ = ["plot_convergence_map", "plot_flow_times", "plot_radius_surface",
           "plot_step_map", "radius_figure"]


def _new(figsize: tuple[float, float]) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def _figure_of(ax: Axes) -> Figure:
    """The top-level figure an axes belongs to."""
    return cast("Figure", ax.get_figure(root=True))


def plot_radius_surface(func: Callable[..., Any], omega: float, lambda_star: float, *,
                        h_range: tuple[float, float], kappa_range: tuple[float, float] = (0, 1),
                        title: str = "", ax: Any = None, n: int = 41) -> Figure:
    """Surface ``r(h, kappa)`` of a radius function such as :func:`endoik.convergence.radius`
    (eq. 19) over the given ranges (kappa from just above 0). Returns the figure.

    Parameters
    ----------
    func : callable
        ``func(h, kappa, omega, lambda_star)``, broadcasting.
    omega, lambda_star : float
        The constants.
    h_range, kappa_range : tuple of float
        The ranges of the axes.
    title : str
        The axes' title.
    ax : Axes3D, optional
        Where to draw (default a new figure).
    n : int
        Grid points per axis.

    Returns
    -------
    Figure
        The figure.
    """
    if ax is None:
        fig = _new((5.5, 4.5))
        ax = fig.add_subplot(projection="3d")
    else:
        fig = _figure_of(ax)
    hs = np.linspace(h_range[0], h_range[1], n)
    ks = np.linspace(max(kappa_range[0], 1e-3), kappa_range[1], n)
    Hm, Km = np.meshgrid(hs, ks, indexing="ij")
    Z = np.asarray(func(Hm, Km, omega, lambda_star))
    ax.plot_surface(Hm, Km, Z, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("h")
    ax.set_ylabel(r"$\kappa$")
    ax.set_zlabel("r")
    ax.set_title(title, fontsize=9)
    return fig


def radius_figure(omega: float, lambda_star: float, h_range: tuple[float, float],
                  name: str) -> Figure:
    """Three surfaces side by side: the paper's figure (the misprint), eq. (19) as printed and
    the tighter radius, all for the constants ``omega``, ``lambda_star``.

    Parameters
    ----------
    omega, lambda_star : float
        The constants.
    h_range : tuple of float
        The range of h.
    name : str
        The model's name, in the title.

    Returns
    -------
    Figure
        The figure.
    """
    fig = _new((15, 4.6))
    panels = [
        (_radii.radius_misprint, "paper's figure: (19) with '1 -' under the root dropped"),
        (_radii.radius, "eq. (19) as printed (conditional, Theorem 4.1)"),
        (_radii.radius_tight, "tighter radius (conditional, docs/convergence.md)"),
    ]
    for i, (func, title) in enumerate(panels):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        plot_radius_surface(func, omega, lambda_star, h_range=h_range, title=title, ax=ax)
    fig.suptitle(f"r(h, kappa) for {name}: omega = {omega:.6g}, lambda* = {lambda_star:.6g}; "
                 "each radius assumes lambda_min(D(c_k)) >= lambda* at every iterate")
    return fig


def _mask(name: str, value: ArrayLike | None, size: int) -> NDArray[np.bool_]:
    arr = np.zeros(size, dtype=bool) if value is None else np.asarray(value, dtype=bool)
    if arr.shape != (size,):
        raise InvalidInputError(name, f"array of shape {arr.shape}", f"shape ({size},)")
    return arr


def plot_convergence_map(e0: ArrayLike, converged: ArrayLike, *,
                         radii: dict[str, float] | None = None, bins: int = 12,
                         slow: ArrayLike | None = None, ax: Axes | None = None) -> Figure:
    """Fraction of runs converged against ``||e0||`` (binned), with the radii marked.

    ``converged`` marks the runs that converged within the iteration cap; ``slow`` (optional)
    those that did not but converged with a larger cap, drawn stacked on top. The legend sits
    below the axes so it never covers a bar.

    Parameters
    ----------
    e0 : array_like
        ``||e0||`` of each run.
    converged : array_like of bool
        Whether each run converged within the cap.
    radii : dict, optional
        Label -> radius, marked on the axis.
    bins : int
        Number of bins.
    slow : array_like of bool, optional
        Runs that converged with a larger cap only.
    ax : Axes, optional
        Where to draw (default a new figure).

    Returns
    -------
    Figure
        The figure.
    """
    e = np.asarray(e0, dtype=np.float64).ravel()
    conv = _mask("converged", converged, e.size)
    late = _mask("slow", slow, e.size) & ~conv
    if ax is None:
        fig = _new((7.5, 4.0))
        ax = fig.add_subplot()
    else:
        fig = _figure_of(ax)
    edges = np.linspace(0.0, float(e.max()) * 1.0001, bins + 1)
    idx = np.clip(np.digitize(e, edges) - 1, 0, bins - 1)

    def frac(mask: NDArray[np.bool_]) -> NDArray[np.float64]:
        return np.array([mask[idx == b].mean() if np.any(idx == b) else np.nan
                         for b in range(bins)])

    mid, width = 0.5 * (edges[1:] + edges[:-1]), np.diff(edges) * 0.9
    f_conv = frac(conv)
    ax.bar(mid, f_conv, width=width, color="C0", alpha=0.75, label="converged within the cap")
    if slow is not None:
        ax.bar(mid, frac(late), width=width, bottom=np.nan_to_num(f_conv), color="C1",
               alpha=0.75, hatch="//", label="slow: converged past the cap")
    for i, (name, val) in enumerate((radii or {}).items()):
        if val <= edges[-1]:
            ax.axvline(val, color=f"C{i + 2}", ls="--", lw=1.2, label=f"{name} = {val:.3g}")
    ax.set_xlabel(r"$\|e_0\|$")
    ax.set_ylabel("fraction of runs")
    ax.set_ylim(0, 1.05)
    _legend_below(ax)
    ax.grid(True, alpha=0.3)
    return fig


def _legend_below(ax: Axes) -> None:
    """The legend under the axes, in two columns: it never covers what is drawn."""
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2,
              borderaxespad=0.0, frameon=False)


def plot_flow_times(iterations: ArrayLike, h: float, *, converged: ArrayLike,
                    cap: int, ax: Axes | None = None) -> Figure:
    """Distribution of the flow time ``theta = k h`` reached by each run (log scale), split
    into runs converged within ``cap`` iterations, slow runs (converged later) and runs that
    never converged (drawn at their last iteration).

    Parameters
    ----------
    iterations : array_like
        Iterations of each run.
    h : float
        The step.
    converged : array_like of bool
        Whether each run converged.
    cap : int
        The iteration cap.
    ax : Axes, optional
        Where to draw (default a new figure).

    Returns
    -------
    Figure
        The figure.
    """
    k = np.asarray(iterations, dtype=np.float64).ravel()
    conv = _mask("converged", converged, k.size)
    if ax is None:
        fig = _new((6.5, 4.0))
        ax = fig.add_subplot()
    else:
        fig = _figure_of(ax)
    theta = np.maximum(k, 1.0) * h
    edges = np.geomspace(max(theta.min(), h) * 0.9, theta.max() * 1.1, 31)
    groups = [(conv & (k <= cap), "C0", "converged within the cap"),
              (conv & (k > cap), "C1", "slow: converged past the cap"),
              (~conv, "C3", "not converged (last iteration)")]
    data = [theta[m] for m, _, _ in groups]
    ax.hist(data, bins=list(edges), stacked=True, color=[c for _, c, _ in groups],
            label=[f"{lab} ({int(m.sum())})" for m, _, lab in groups], alpha=0.8)
    ax.axvline(cap * h, color="k", ls="--", lw=1.0, label=f"cap theta = {cap * h:g}")
    ax.set_xscale("log")
    from matplotlib.ticker import FormatStrFormatter, LogLocator, NullFormatter

    ax.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 3.0)))
    ax.xaxis.set_major_formatter(FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel(r"flow time $\theta = k h$ at the end of the run")
    ax.set_ylabel("runs")
    _legend_below(ax)
    ax.grid(True, alpha=0.3)
    return fig


def plot_step_map(hs: Sequence[float], kappas: Sequence[float], fraction: ArrayLike,
                  radius_tight: ArrayLike, e0_max: float, *, ax: Axes | None = None) -> Figure:
    """Fraction converged on a grid of ``(h, kappa)``, each cell labelled with its tight
    radius (conditional, as every radius here).

    Parameters
    ----------
    hs, kappas : sequence of float
        The grid.
    fraction : array_like
        Fraction converged, (len(hs), len(kappas)).
    radius_tight : array_like
        The tight radius of each cell.
    e0_max : float
        The largest ``||e0||`` of the runs.
    ax : Axes, optional
        Where to draw (default a new figure).

    Returns
    -------
    Figure
        The figure.
    """
    frac = np.asarray(fraction, dtype=np.float64)
    rt = np.asarray(radius_tight, dtype=np.float64)
    if frac.shape != (len(hs), len(kappas)) or rt.shape != frac.shape:
        raise InvalidInputError("fraction", f"arrays of shape {frac.shape}, {rt.shape}",
                                f"shape ({len(hs)}, {len(kappas)})")
    if ax is None:
        fig = _new((7, 4.5))
        ax = fig.add_subplot()
    else:
        fig = _figure_of(ax)
    im = ax.imshow(frac.T, origin="lower", cmap="viridis", vmin=0, vmax=1, aspect="auto")
    for i in range(len(hs)):
        for j in range(len(kappas)):
            ax.text(i, j, f"{frac[i, j]:.2f}\nr={rt[i, j]:.2g}", ha="center", va="center",
                    fontsize=7, color="w" if frac[i, j] < 0.6 else "k")
    ax.set_xticks(range(len(hs)), [f"{h:g}" for h in hs])
    ax.set_yticks(range(len(kappas)), [f"{k:g}" for k in kappas])
    ax.set_xlabel("h")
    ax.set_ylabel(r"$\kappa$")
    ax.set_title(f"fraction converged, ||e0|| up to {e0_max:.3g}; r = tight radius "
                 "(conditional on lambda*)", fontsize=9)
    fig.colorbar(im, ax=ax, label="fraction converged")
    return fig
