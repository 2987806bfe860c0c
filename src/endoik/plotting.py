"""Figures (Matplotlib), one function per figure kind.

Every function takes an optional ``ax=`` (a Matplotlib axes to draw into; a new figure is
made when it is None), returns the :class:`matplotlib.figure.Figure`, and never calls
``show()``. Nothing here selects a GUI backend, so the functions are safe under ``Agg``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError
from .inverses import INVERSES
from .solve import SolveResult

__all__ = [
    "error_history",
    "plot_controls",
    "plot_error_components",
    "plot_errors",
]


def _axes(ax: Any, *, projection: str | None = None, figsize: tuple[float, float] = (6.0, 4.0)
          ) -> tuple[Any, Any]:
    """``(figure, axes)``: the given axes and its figure, or a new figure with one axes."""
    if ax is not None:
        return ax.figure, ax
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    ax = fig.add_subplot(projection=projection) if projection else fig.add_subplot()
    return fig, ax


def _result(result: Any) -> SolveResult:
    if not isinstance(result, SolveResult):
        raise InvalidInputError("result", result, "an endoik.SolveResult")
    return result


def error_history(result: SolveResult) -> NDArray[np.float64]:
    """Error vectors ``e_k = K(c_k) - y_d``, eq. (10), along the iteration (17), shape (k+1, r).

    A :class:`~endoik.SolveResult` stores only the norms ``||e_k||``; this replays the
    fixed-step iteration in Python from ``result.c0`` with
    :meth:`~endoik.Problem.kinematics_and_jacobian` and the inverse named in the result's
    settings (:func:`endoik.inverses.sri`, ``pseudo_inverse`` or ``transpose``), for
    ``result.iterations`` steps. It costs one Jacobian per iteration in Python, so it is meant
    for figures, not for long solves. Results of ``step="adaptive"`` or of the flow (16) are
    refused: their step sequence is not replayed here.
    """
    result = _result(result)
    st = result.settings
    if st.get("flow") or st.get("step", "fixed") != "fixed":
        raise InvalidInputError("result", "an adaptive-step or flow result",
                                "a result of solve(..., step='fixed')")
    pr = result.problem
    inverse = INVERSES[st.get("inverse", "sri")]
    Minv = None if pr.euclid else pr.Minv
    c = np.array(result.c0, dtype=np.float64)
    h = float(st["h"])
    es = []
    for k in range(result.iterations + 1):
        y, J = pr.kinematics_and_jacobian(c)
        e = y - result.target
        es.append(e)
        if k == result.iterations or not np.all(np.isfinite(e)):
            break
        if st.get("inverse", "sri") == "sri":
            Jinv = inverse(J, st["kappa"], Minv)
        elif st.get("inverse") == "pinv":
            Jinv = inverse(J, Minv, st.get("rcond", 1e-12))
        else:
            Jinv = inverse(J, Minv)
        c = c - h * (Jinv @ e)
    return np.array(es)


def _task_labels(result: SolveResult) -> list[str]:
    r = result.problem.r
    return [f"$e_{{{i + 1}}}$" for i in range(r)]


def plot_errors(result: SolveResult, ax: Any = None) -> Any:
    """Error norm ``||e_k||`` (eq. 10) per iteration k of (17), log scale."""
    result = _result(result)
    fig, ax = _axes(ax)
    errs = np.asarray(result.errors, dtype=np.float64)
    k = np.arange(errs.size)
    pos = np.where(errs > 0, errs, np.nan)
    ax.semilogy(k, pos, lw=1.5, label=r"$\|e_k\|$")
    tol = result.settings.get("tol")
    if tol:
        ax.axhline(float(tol), color="0.5", ls="--", lw=1, label=f"tol = {float(tol):g}")
    ax.set_xlabel("iteration $k$" if not result.settings.get("flow") else "solver step")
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
    """
    result = _result(result)
    E = error_history(result) if history is None else np.asarray(history, dtype=np.float64)
    if E.ndim != 2 or E.shape[1] != result.problem.r:
        raise InvalidInputError("history", f"array of shape {E.shape}",
                                f"shape (iterations+1, {result.problem.r})")
    fig, ax = _axes(ax)
    k = np.arange(E.shape[0])
    for i, label in enumerate(_task_labels(result)):
        ax.plot(k, E[:, i], lw=1.5, label=label)
    ax.axhline(0.0, color="0.5", lw=0.8)
    big = np.nanmax(np.abs(E)) if E.size else 1.0
    if np.isfinite(big) and big > 0:
        ax.set_yscale("symlog", linthresh=max(float(result.settings.get("tol", 1e-6)),
                                              1e-12 * big))
    ax.set_xlabel("iteration $k$")
    ax.set_ylabel(r"error component $e_{k,i}$")
    ax.set_title("error components")
    ax.grid(True, alpha=0.3)
    ax.legend()
    return fig


def plot_controls(result: SolveResult, ax: Any = None) -> Any:
    """Controls ``u(t) = P(t) lambda`` of the solution on the time grid ``[0, T]``."""
    result = _result(result)
    pr = result.problem
    fig, ax = _axes(ax)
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
