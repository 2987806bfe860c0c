"""The axes a figure draws into and the result it is drawn from, shared by the figures."""

from __future__ import annotations

from typing import Any

from endoik.errors import InvalidInputError
from endoik.solver.result import SolveResult

__all__ = ["checked_result", "new_axes"]


def new_axes(ax: Any, *, projection: str | None = None, figsize: tuple[float, float] = (6.0, 4.0)
          ) -> tuple[Any, Any]:
    """``(figure, axes)``: the given axes and its figure, or a new figure with one axes.

    Parameters
    ----------
    ax : matplotlib.axes.Axes or None
        The axes to draw into; None makes a new figure.
    projection : str, optional
        The projection of a new axes (``"3d"``).
    figsize : (float, float)
        The size (inches) of a new figure.

    Returns
    -------
    tuple
        The figure and the axes.
    """
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def checked_result(result: Any) -> SolveResult:
    """``result`` when it is a solve's result, the one thing every figure is drawn from.

    Parameters
    ----------
    result : object
        What a figure was given.

    Returns
    -------
    SolveResult
        ``result`` itself.

    Raises
    ------
    InvalidInputError
        ``result`` is not a :class:`~endoik.SolveResult`.
    """
    if not isinstance(result, SolveResult):
        raise InvalidInputError("result", result, "an endoik.SolveResult")
    return result

