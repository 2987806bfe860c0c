"""Figures of a solve's iteration and controls: the error norms (10), its components, u(t).

Every function takes an optional ``ax=`` (a Matplotlib axes to draw into; a new figure is
made when it is None) and returns the :class:`matplotlib.figure.Figure`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError
from endoik.solver.result import FlowSettings, SolveResult
from endoik.viz.axes import checked_result, new_axes

__all__ = ["error_history", "error_norms", "plot_controls", "plot_error_components",
           "plot_errors"]


def error_norms(result: SolveResult) -> NDArray[np.float64]:
    """The history ``||e_k||`` of eq. (10) along the solve, shape (k+1,).

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    ndarray, shape (k+1,)
        The error norms.
    """
    return np.asarray(result.error_norms, dtype=np.float64)


def error_history(result: SolveResult) -> NDArray[np.float64]:
    """Error vectors ``e_k = K(c_k) - y_d``, eq. (10), along the iteration (17), shape (k+1, r).

    A :class:`~endoik.SolveResult` stores only the norms ``||e_k||``; this replays the
    iteration with :func:`endoik.replay` from ``result.c0`` with the result's inverse and step
    rule, for ``result.iterations`` steps, on the grid the result was verified on. It costs
    one Jacobian per iteration in Python, so it is meant for figures, not for long solves.
    Results of the flow (16) are refused: their steps are the integrator's.

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    ndarray, shape (k+1, r)
        The error vectors.

    Raises
    ------
    InvalidInputError
        A result of the flow (16).
    """
    from endoik.solver.solver import replay

    result = checked_result(result)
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
    """Error norm ``||e_k||`` (eq. 10) per iteration k of (17), log scale.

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
    errs = error_norms(result)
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

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    ax : matplotlib.axes.Axes, optional
        The axes to draw into (None: a new figure).
    history : array_like, optional
        The error vectors (k+1, r).

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn into.

    Raises
    ------
    InvalidInputError
        A history of the wrong shape.
    """
    result = checked_result(result)
    E = error_history(result) if history is None else np.asarray(history, dtype=np.float64)
    if E.ndim != 2 or E.shape[1] != result.problem.r:
        raise InvalidInputError("history", f"array of shape {E.shape}",
                                f"shape (iterations+1, {result.problem.r})")
    fig, ax = new_axes(ax)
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
    """Controls ``u(t) = P(t) lambda`` of the solution on the time grid ``[0, T]``.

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
    fig, ax = new_axes(ax)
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

