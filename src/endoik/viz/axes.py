"""The axes a figure draws into and the result it is drawn from, shared by the figures."""

from __future__ import annotations

from typing import Any

from endoik.errors import InvalidInputError
from endoik.solve.result import SolveResult

__all__ = ["checked_result", "new_axes"]


def new_axes(ax: Any, *, projection: str | None = None, figsize: tuple[float, float] = (6.0, 4.0)
          ) -> tuple[Any, Any]:
    """``(figure, axes)``: the given axes and its figure, or a new figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def checked_result(result: Any) -> SolveResult:
    if not isinstance(result, SolveResult):
        raise InvalidInputError("result", result, "an endoik.SolveResult")
    return result

