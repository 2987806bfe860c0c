"""The empirical convergence maps of the reproduction (beyond the paper): Figures 6 and 7.

Random targets about ``K(lambda0)`` of the chained form, solved by :func:`endoik.solve_many`
with the paper's settings; each run stops at the flow time ``theta = k h`` of
:data:`THETA_CAP`, and the runs not converged by then are continued to :data:`THETA_LONG`, to
tell slow runs from failed ones. :func:`endoik.io.reproduce.run` calls them after the tables
and Figures 1-5.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import convergence as cv
from endoik.convergence import PAPER, figures
from endoik.problem.problem import Problem
from endoik.solver.solver import solve_many

if TYPE_CHECKING:
    from endoik.io.reproduce import Constants

__all__ = ["THETA_CAP", "THETA_LONG", "TOL", "figure_6", "figure_7"]

#: Tolerance of every solve of the reproduction.
TOL = 1e-6
#: Flow time ``theta = k h`` at which a run of the convergence maps stops (the iteration cap is
#: ``ceil(THETA_CAP / h)``), and the longer flow time given to the runs that did not converge
#: by then, to tell slow runs from failed ones.
THETA_CAP = 100.0
THETA_LONG = 1e4


def _quantiles(k: NDArray[np.int64], h: float) -> dict[str, Any]:
    if k.size == 0:
        return {"runs": 0}
    qs = {"median": 50, "p90": 90, "p99": 99}
    out: dict[str, Any] = {"runs": int(k.size)}
    for name, p in qs.items():
        out[name] = float(np.percentile(k, p, method="higher"))
    out["max"] = int(k.max())
    out["theta"] = {name: out[name] * h for name in (*qs, "max")}
    return out


def figure_6(out: Path, chained: Problem, radii: dict[str, float], sizes: dict[str, Any],
             rng: np.random.Generator, seed: int) -> dict[str, Any]:
    """Random targets about ``K(lambda0)`` with ``||e0||`` uniform in [0, 12]; each run stops
    at the flow time ``THETA_CAP`` (``max_iter = ceil(THETA_CAP / h)``); runs not converged
    by then get ``THETA_LONG`` to tell slow runs from failed ones. Draws from ``rng`` first
    the directions, then the magnitudes.

    Parameters
    ----------
    out : Path
        The folder the figure is written to.
    chained : Problem
        The chained form of Section 5.2.
    radii : dict
        The radii of :func:`endoik.io.reproduce.radius_rows`, marked on the map.
    sizes : dict
        ``map_e0_runs``, the number of targets.
    rng : numpy.random.Generator
        The draws of the targets.
    seed : int
        The seed, for the figure's title.

    Returns
    -------
    dict
        The map: converged fractions by band of ``||e0||``, the late runs, the quantiles of
        the iterations.
    """
    kappa, h = PAPER["kappa"], PAPER["h"]
    c0 = np.asarray(PAPER["lambda0"], dtype=np.float64)
    y0 = chained.kinematics(c0)
    n = sizes["map_e0_runs"]
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    targets = y0 + rng.uniform(0.0, 12.0, size=n)[:, None] * dirs
    cap = math.ceil(THETA_CAP / h)
    long_cap = math.ceil(THETA_LONG / h)
    batch = solve_many(chained, targets, c0, kappa=kappa, h=h, tol=TOL, max_iter=cap)
    e0s = np.linalg.norm(targets - y0, axis=1)
    conv = np.asarray(batch.converged, dtype=bool)
    iters = np.asarray(batch.iterations, dtype=np.int64).copy()
    status = np.array([str(s) for s in batch.status], dtype=object)
    late = np.flatnonzero(~conv)
    slow = np.zeros(n, dtype=bool)
    if late.size:
        again = solve_many(chained, targets[late], c0, kappa=kappa, h=h, tol=TOL,
                           max_iter=long_cap)
        slow[late] = np.asarray(again.converged, dtype=bool)
        iters[late] = np.asarray(again.iterations, dtype=np.int64)
        status[late] = [str(s) for s in again.status]
    ever = conv | slow
    marks = {"r (19)": radii["r19"], "tight, paper constants": radii["tight"],
             "tight, curvature omega": radii["curvature"], "paper's r": PAPER["radius"]}
    _draw_map(out / "fig6.png", (e0s, conv, slow, iters), marks, seed)
    table = []
    for lo, hi in itertools.pairwise(np.arange(0.0, 13.0, 2.0)):
        sel = (e0s >= lo) & (e0s < hi)
        table.append({"e0_from": float(lo), "e0_to": float(hi), "runs": int(sel.sum()),
                      "converged": float(conv[sel].mean()) if sel.any() else None,
                      "slow": int((slow & sel).sum()), "failed": int((~ever & sel).sum())})
    late_runs = [{"e0": float(e0s[i]), "iterations": int(iters[i]), "theta": float(iters[i] * h),
                  "status": str(status[i]), "slow": bool(slow[i])} for i in late]
    inside = {name: (float(conv[e0s < val].mean()) if np.any(e0s < val) else None)
              for name, val in marks.items()}
    return {"e0": table, "runs": n, "kappa": kappa, "h": h, "max_iter": cap,
            "theta_cap": THETA_CAP, "theta_long": THETA_LONG, "long_max_iter": long_cap,
            "fraction_converged": float(conv.mean()),
            "fraction_converged_long": float(ever.mean()), "slow": int(slow.sum()),
            "failed": int((~ever).sum()), "late_runs": late_runs,
            "iterations_converged": _quantiles(iters[ever], h),
            "iterations_within_cap": _quantiles(iters[conv], h),
            "fraction_converged_inside": inside}


def figure_7(out: Path, chained: Problem, ch: Constants, lam_exact: float,
             sizes: dict[str, Any], rng: np.random.Generator) -> list[dict[str, Any]]:
    """Random targets with ``||e0||`` up to 6 on a grid of ``(h, kappa)``, each run stopped at
    the same flow time ``THETA_CAP``; each cell shows the tight radius (curvature omega, exact
    lambda*).

    Parameters
    ----------
    out : Path
        The folder the figure is written to.
    chained : Problem
        The chained form of Section 5.2.
    ch : Constants
        The chained form's constants.
    lam_exact : float
        The exact minimum of ``lambda_min(D)``.
    sizes : dict
        ``map_hk_runs``, the number of targets.
    rng : numpy.random.Generator
        The draws of the targets (after those of :func:`figure_6`).

    Returns
    -------
    list of dict
        One cell per ``(h, kappa)``: the converged fraction and the radii.
    """
    hs, ks = [0.25, 0.5, 1.0, 1.5], [0.1, 0.5, 2.0]
    c0 = np.asarray(PAPER["lambda0"], dtype=np.float64)
    y0 = chained.kinematics(c0)
    n = sizes["map_hk_runs"]
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    targets = y0 + rng.uniform(0.0, 6.0, size=n)[:, None] * dirs
    frac = np.zeros((len(hs), len(ks)))
    rt = np.zeros_like(frac)
    table = []
    for a, hh in enumerate(hs):
        for b, kk in enumerate(ks):
            cap = math.ceil(THETA_CAP / hh)
            bt = solve_many(chained, targets, c0, kappa=kk, h=hh, tol=TOL, max_iter=cap)
            frac[a, b] = float(np.mean(bt.converged))
            rt[a, b] = float(cv.radius_tight(hh, kk, ch.omega_curvature.value, lam_exact))
            r19 = float(cv.radius(hh, kk, ch.omega, ch.lambda_star)) if hh <= 1 else None
            table.append({"h": hh, "kappa": kk, "runs": n, "converged": frac[a, b],
                          "max_iter": cap, "radius_19": r19, "radius_tight": rt[a, b]})
    figures.plot_step_map(hs, ks, frac, rt, 6.0).savefig(out / "fig7.png", dpi=90)
    return table


def _draw_map(path: Path, runs: tuple[NDArray[Any], ...], marks: dict[str, float], seed: int
              ) -> None:
    """Figure 6 into ``path``: the fraction of runs converged against ``||e0||`` with the
    radii ``marks``, and the flow times at the end of each run; ``runs`` holds each run's
    ``||e0||``, whether it converged within the cap, whether later, and its iterations."""
    from matplotlib.figure import Figure

    e0s, conv, slow, iters = runs
    kappa, h = PAPER["kappa"], PAPER["h"]
    cap, long_cap = math.ceil(THETA_CAP / h), math.ceil(THETA_LONG / h)
    fig = Figure(figsize=(12, 5.4), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    figures.plot_convergence_map(e0s, conv, radii=marks, slow=slow, ax=ax1)
    figures.plot_flow_times(iters, h, converged=conv | slow, cap=cap, ax=ax2)
    ax1.set_title(r"fraction of runs against $\|e_0\|$", fontsize=9)
    ax2.set_title(r"flow time $\theta = k h$ at the end of each run", fontsize=9)
    fig.suptitle(f"Chained form, kappa = {kappa}, h = {h}: {e0s.size} random targets (seed "
                 f"{seed}) from lambda0 = 0.1\ncap theta = {THETA_CAP:g} ({cap} iterations); "
                 f"runs past it continued to theta = {THETA_LONG:g} ({long_cap} iterations)",
                 fontsize=10)
    fig.savefig(path, dpi=90)
