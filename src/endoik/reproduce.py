"""Section 5 of the paper, number by number and figure by figure, plus what goes beyond it.

``run(out_dir)`` writes ``fig1.png`` ... ``fig5.png`` (the paper's Figures 1-5), ``fig6.png`` and
``fig7.png`` (the empirical convergence map against ``||e0||`` and against ``(h, kappa)``),
``report.md`` and ``report.json``. Every number of Section 5 appears as a row
``{quantity, paper, computed, agrees, note}``; the metric is the paper's, coefficients with
``M = I``. Run it as ``endoik reproduce --out DIR`` or ``python -m endoik.reproduce --out DIR``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import numpy as np
import sympy as sp
from matplotlib.figure import Figure
from numpy.typing import NDArray

from . import convergence as cv
from .basis import Basis
from .models import chained_form, planar_arm
from .problem import Problem
from .result import SolveResult
from .solver import replay, solve, solve_many

__all__ = ["FILES", "PAPER", "paper_problems", "plot_convergence_map", "plot_radius_surface",
           "run"]

#: Files written by :func:`run`.
FILES = ("fig1.png", "fig2.png", "fig3.png", "fig4.png", "fig5.png", "fig6.png", "fig7.png",
         "report.md", "report.json")

#: Settings and printed numbers of Section 5.
PAPER: dict[str, Any] = {
    "eps": 1e-3, "eta": 1.0, "kappa": 0.5, "h": 0.1, "lengths": (1.0, 1.0, 1.0),
    "targets": [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)],
    "lambda0": (0.1, 0.1, 0.1, 0.1),
    "e0": [0.959413, 2.055071, 4.686812],
    "radius": 5.065060,
    "fig1_h": (0.05, 0.4), "fig2_h": (0.1, 0.5), "kappa_range": (0.0, 1.0),
    "fig1_zmax": 300.0, "fig2_zmax": 12.0,
}
TOL = 1e-6
SEED = 20100810


# --------------------------------------------------------------------------------------------
# The problems
# --------------------------------------------------------------------------------------------
def paper_problems() -> tuple[Problem, Problem]:
    """``(arm, chained)``: the 3R arm with unit links (Section 5.1), and the chained form with
    ``u_i = l(2i-1) + l(2i) sin t`` on T = 2 pi, q0 = 0, 200 RK4 steps (Section 5.2); M = I."""
    t = sp.Symbol("t")
    basis = Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
    return Problem(planar_arm(list(PAPER["lengths"]))), Problem(chained_form(), basis)


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------
def _axes3d(ax: Any) -> tuple[Figure, Any]:
    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=(5.5, 4.5), layout="constrained")
    return fig, fig.add_subplot(projection="3d")


def plot_radius_surface(func: Callable[..., Any], omega: float, lambda_star: float, *,
                        h_range: tuple[float, float], kappa_range: tuple[float, float] = (0, 1),
                        title: str = "", ax: Any = None, n: int = 41) -> Figure:
    """Surface ``r(h, kappa)`` of a radius function such as :func:`endoik.convergence.radius`
    (eq. 19) over the given ranges (kappa from just above 0). Returns the figure."""
    fig, ax = _axes3d(ax)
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


def plot_convergence_map(e0: NDArray[np.float64], converged: NDArray[np.bool_], *,
                         radii: dict[str, float] | None = None, bins: int = 12,
                         ax: Any = None) -> Figure:
    """Fraction of runs converged against ``||e0||`` (binned), with theoretical radii marked."""
    if ax is None:
        fig = Figure(figsize=(6.5, 4.0), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = ax.figure
    edges = np.linspace(0.0, float(e0.max()) * 1.0001, bins + 1)
    idx = np.clip(np.digitize(e0, edges) - 1, 0, bins - 1)
    frac = np.array([converged[idx == b].mean() if np.any(idx == b) else np.nan
                     for b in range(bins)])
    ax.bar(0.5 * (edges[1:] + edges[:-1]), frac, width=np.diff(edges) * 0.9, color="C0",
           alpha=0.7, label="fraction converged")
    for i, (name, val) in enumerate((radii or {}).items()):
        if val <= edges[-1]:
            ax.axvline(val, color=f"C{i + 1}", ls="--", lw=1.2, label=f"{name} = {val:.3g}")
    ax.set_xlabel(r"$\|e_0\|$")
    ax.set_ylabel("fraction converged")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8, loc="lower left")
    ax.grid(True, alpha=0.3)
    return fig


def _fig_radius(omega: float, lam: float, h_range: tuple[float, float], name: str) -> Figure:
    fig = Figure(figsize=(15, 4.6), layout="constrained")
    panels = [
        (cv.radius_misprint, "paper's figure: (19) with '1 -' under the root dropped"),
        (cv.radius, "eq. (19) as printed (Theorem 4.1)"),
        (cv.radius_tight, "tighter radius (docs/convergence.md)"),
    ]
    for i, (func, title) in enumerate(panels):
        ax = fig.add_subplot(1, 3, i + 1, projection="3d")
        plot_radius_surface(func, omega, lam, h_range=h_range, title=title, ax=ax)
    fig.suptitle(f"r(h, kappa) for {name}: omega = {omega:.6g}, lambda* = {lam:.6g}")
    return fig


def _fig_problem(result: SolveResult, number: int, history: NDArray[np.float64]) -> Figure:
    from .plotting import plot_controls, plot_error_components

    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax1 = fig.add_subplot(1, 2, 1)
    ax2 = fig.add_subplot(1, 2, 2)
    plot_error_components(result, ax=ax1, history=history)
    plot_controls(result, ax=ax2)
    yd = ", ".join(f"{val:g}" for val in result.target)
    fig.suptitle(f"Problem {number}: y_d = ({yd}); {result.status} in {result.iterations} "
                 f"iterations (tol {TOL:g})")
    return fig


def _fig_hk(hs: Sequence[float], ks: Sequence[float], frac: NDArray[np.float64],
            r_tight: NDArray[np.float64], e0max: float) -> Figure:
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.add_subplot()
    im = ax.imshow(frac.T, origin="lower", cmap="viridis", vmin=0, vmax=1, aspect="auto")
    for i in range(len(hs)):
        for j in range(len(ks)):
            ax.text(i, j, f"{frac[i, j]:.2f}\nr={r_tight[i, j]:.2g}", ha="center",
                    va="center", fontsize=7, color="w" if frac[i, j] < 0.6 else "k")
    ax.set_xticks(range(len(hs)), [f"{h:g}" for h in hs])
    ax.set_yticks(range(len(ks)), [f"{k:g}" for k in ks])
    ax.set_xlabel("h")
    ax.set_ylabel(r"$\kappa$")
    ax.set_title(f"fraction converged, ||e0|| up to {e0max:.3g}; r = tight radius (global)",
                 fontsize=9)
    fig.colorbar(im, ax=ax, label="fraction converged")
    return fig


def _error_history(problem: Problem, result: SolveResult) -> NDArray[np.float64]:
    """Error vectors along the iteration, replayed with the engine's own step direction."""
    st = result.settings
    return replay(problem, result.target, result.c0, iterations=result.iterations,
                  inverse=st.inverse, step=st.step).e


# --------------------------------------------------------------------------------------------
# Rows of the report
# --------------------------------------------------------------------------------------------
def _row(quantity: str, paper: Any, computed: Any, agrees: bool | None,
         note: str = "") -> dict[str, Any]:
    """One report row; ``agrees`` is None (shown as n/a) where the paper prints no value."""
    return {"quantity": quantity, "paper": paper, "computed": computed,
            "agrees": None if paper is None or agrees is None else bool(agrees), "note": note}


def _agreement(agrees: bool | None) -> str:
    return "n/a" if agrees is None else "yes" if agrees else "no"


def _same_printed(paper: float, computed: float, decimals: int = 6) -> bool:
    """Agreement at the paper's printed precision: ``computed`` rounds to ``paper``."""
    return abs(round(computed, decimals) - paper) < 0.5 * 10.0**-decimals + 1e-15


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


# --------------------------------------------------------------------------------------------
# The run
# --------------------------------------------------------------------------------------------
class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc="reproduce", unit="step", file=sys.stderr)

    def step(self, what: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(what)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run(out_dir: str | Path, *, progress: bool | None = None, quick: bool = False,
        seed: int = SEED) -> dict[str, Any]:
    """Reproduce Section 5 into ``out_dir``; returns the report as a dictionary.

    ``progress`` shows a progress bar (default: when stderr is a terminal). ``quick`` shrinks
    the sample counts of the estimates and the convergence map (for tests); the report says
    which sizes were used. Random sampling uses ``seed``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if progress is None:
        progress = sys.stderr.isatty()
    bar = _Progress(11, bool(progress))
    t_start = time.perf_counter()
    try:
        report = _run(out, bar, quick, seed)
    finally:
        bar.close()
    report["time_s"] = time.perf_counter() - t_start
    (out / "report.json").write_text(json.dumps(report, indent=1, default=_json_default))
    (out / "report.md").write_text(_markdown(report))
    return report


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _run(out: Path, bar: _Progress, quick: bool, seed: int) -> dict[str, Any]:
    P = PAPER
    eps, eta, kappa, h = P["eps"], P["eta"], P["kappa"], P["h"]
    sizes = {"estimate_samples": 60 if quick else 300, "refine": 2 if quick else 4,
             "local_margin": 0.05, "local_samples": 1 if quick else 2,
             "map_e0_runs": 48 if quick else 240, "map_hk_runs": 8 if quick else 40}
    rows: list[dict[str, Any]] = []
    arm, chained = paper_problems()
    chained.kernels  # noqa: B018  (compile or load the kernels before timing anything)
    arm.kernels  # noqa: B018
    bar.step("kernels")

    # --- Section 5.1: the 3R arm --------------------------------------------------------
    ls = P["lengths"]
    om_arm = cv.omega_planar_arm(ls)
    lam_arm = cv.lambda_star_planar_arm_3r(eps, ls)
    reg_arm = cv.planar_arm_region(eps)
    ns, nr = sizes["estimate_samples"], sizes["refine"]
    d_arm = cv.estimate_delta(arm, reg_arm, samples=ns, refine=nr, seed=seed)
    w_arm = cv.estimate_omega(arm, reg_arm, method="curvature", samples=ns, refine=nr,
                              seed=seed)
    l_arm = cv.estimate_lambda_star(arm, reg_arm, samples=2 * ns, refine=3 * nr, seed=seed)
    bar.step("3R constants")
    delta_arm = float(sum(ls))
    rows += [
        _row("3R: delta of Lemma 5.1 (27)", f"l1+l2+l3 = {delta_arm:g}", d_arm.value,
             _rel(d_arm.value, delta_arm) < 1e-6,
             f"estimate over {d_arm.region}, {d_arm.samples} samples; closed form attained "
             "when the arm is stretched"),
        _row("3R: Lipschitz constant omega = 3 delta", 3 * delta_arm, 3 * d_arm.value,
             _rel(3 * d_arm.value, om_arm) < 1e-6, "Lemma 5.1 with the estimated delta"),
        _row("3R: omega from the curvature of K (beyond the paper)", None, w_arm.value, True,
             "max ||d2K[v,v]|| over unit v: a valid, smaller omega for (18)"),
        _row("3R: lambda* bound, |s3| >= eps = 1e-3",
             "l2^2 l3^2 eps^2 / ((l1+l2+l3)^2 + (l2+l3)^2 + l3^2)", lam_arm, None,
             "the paper prints the formula, not its value; its validity is the next row"),
        _row("3R: true min of lambda_min(D) over |s3| >= eps (estimate)",
             f">= {lam_arm:.6e} (bound)", l_arm.value, l_arm.value >= lam_arm,
             f"bound valid: estimate / bound = {l_arm.value / lam_arm:.3f}; "
             f"{l_arm.samples} samples, {l_arm.refined} refined"),
    ]

    # --- Section 5.2: the chained form ---------------------------------------------------
    om_ch = cv.omega_chained_form()
    lam_ch = cv.lambda_star_chained_form(eps, eta)
    lam_exact = cv.lambda_min_chained_form(eps, eta)
    reg_ch = cv.chained_form_region(eps, eta)
    d_ch = cv.estimate_delta(chained, reg_ch, samples=ns, refine=nr, seed=seed)
    w_ch = cv.estimate_omega(chained, reg_ch, method="curvature", samples=ns, refine=nr,
                             seed=seed)
    l_ch = cv.estimate_lambda_star(chained, reg_ch, samples=2 * ns, refine=3 * nr, seed=seed)
    bar.step("chained-form constants")
    rows += [
        _row("chained form: delta of Lemma 5.1 (27)", "2 pi^2 = 19.739209", d_ch.value,
             _rel(d_ch.value, 2 * math.pi**2) < 1e-6,
             f"estimate over {d_ch.region}, {d_ch.samples} samples"),
        _row("chained form: Lipschitz constant omega = 4 delta", om_ch, 4 * d_ch.value,
             _rel(4 * d_ch.value, om_ch) < 1e-6, "8 pi^2 = 78.956835"),
        _row("chained form: omega from the curvature of K (beyond the paper)", None,
             w_ch.value, True, "constant Hessian of K; a valid, smaller omega for (18)"),
        _row("chained form: lambda* bound, eps = 1e-3, eta = 1",
             "eps^2 / (eps^2 (pi^2+pi+1) + eta^2 (pi+1) + 1)", lam_ch, None,
             "the paper prints the formula, not its value; its validity is checked below"),
        _row("chained form: exact min of lambda_min(D) (closed form, beyond the paper)",
             f">= {lam_ch:.6e} (bound)", lam_exact, lam_exact >= lam_ch,
             f"bound valid but {lam_exact / lam_ch:.1f} times below the true minimum"),
        _row("chained form: true min of lambda_min(D) (estimate)", f">= {lam_ch:.6e} (bound)",
             l_ch.value, l_ch.value >= lam_ch,
             f"estimate / exact minimum - 1 = {l_ch.value / lam_exact - 1:.2e}; "
             f"{l_ch.samples} samples, {l_ch.refined} refined"),
    ]

    # --- The radius at kappa = 0.5, h = 0.1 ----------------------------------------------
    r19 = float(cv.radius(h, kappa, om_ch, lam_ch))
    r_mis = float(cv.radius_misprint(h, kappa, om_ch, lam_ch))
    r_tight = float(cv.radius_tight(h, kappa, om_ch, lam_ch))
    r_curv = float(cv.radius_tight(h, kappa, w_ch.value, lam_exact))
    rows += [
        _row("radius r (19), chained form, kappa = 0.5, h = 0.1", P["radius"], r19,
             _same_printed(P["radius"], r19),
             "eq. (19) as printed, with the paper's omega and lambda*"),
        _row("radius: the paper's evident computation (diagnostic)", P["radius"], r_mis,
             _same_printed(P["radius"], r_mis),
             "8 kappa (1 - sqrt(lambda* h/(kappa+lambda*))) / (omega h^2): the '1 -' under the "
             "root dropped; not a valid radius"),
        _row("radius: tighter bound, paper's constants (beyond the paper)", None, r_tight, True,
             "max(spectral, exact-norm) radius, docs/convergence.md"),
        _row("radius: tighter bound, curvature omega and exact lambda* (beyond the paper)",
             None, r_curv, True, "the best global radius this library can justify"),
    ]
    bar.step("radii")

    # --- Figures 1 and 2 -----------------------------------------------------------------
    figs = {}
    for num, (name, om, lam, hr) in enumerate([
            ("the 3R arm (unit links, eps = 1e-3)", om_arm, lam_arm, P["fig1_h"]),
            ("the chained form (eps = 1e-3, eta = 1)", om_ch, lam_ch, P["fig2_h"])], start=1):
        fig = _fig_radius(om, lam, hr, name)
        fig.savefig(out / f"fig{num}.png", dpi=90)
        Hs = np.linspace(hr[0], hr[1], 41)
        Ks = np.linspace(1e-3, 1.0, 41)
        Hm, Km = np.meshgrid(Hs, Ks, indexing="ij")
        figs[f"fig{num}"] = {
            "h_range": list(hr), "kappa_range": [1e-3, 1.0],
            "max_misprint": float(np.max(cv.radius_misprint(Hm, Km, om, lam))),
            "max_19": float(np.max(cv.radius(Hm, Km, om, lam))),
            "max_tight": float(np.max(cv.radius_tight(Hm, Km, om, lam))),
            "h_implied_by_zmax": math.sqrt(8.0 / (om * P[f"fig{num}_zmax"])),
        }
    for num in (1, 2):
        f = figs[f"fig{num}"]
        zmax = P[f"fig{num}_zmax"]
        rows.append(_row(f"Figure {num}: largest r on the plotted range", f"about {zmax:g} "
                         "(top of the z axis)", f["max_19"],
                         0.2 * zmax <= f["max_19"] <= 5 * zmax,
                         f"(19) as printed peaks at {f['max_19']:.3g}; the misprinted formula "
                         f"peaks at {f['max_misprint']:.4g} on h in [{f['h_range'][0]:g}, "
                         f"{f['h_range'][1]:g}]; its peak 8/(omega h^2) equals {zmax:g} at "
                         f"h = {f['h_implied_by_zmax']:.3f}"))
    bar.step("figures 1-2")

    # --- The three problems (Figures 3-5) ------------------------------------------------
    problems = []
    for i, yd in enumerate(P["targets"]):
        res = solve(chained, yd, P["lambda0"], kappa=kappa, h=h, tol=TOL)
        hist = _error_history(chained, res)
        fig = _fig_problem(res, i + 1, hist)
        fig.savefig(out / f"fig{i + 3}.png", dpi=90)
        e0 = float(res.error_norms[0])
        problems.append({"target": list(yd), "e0": e0, "status": res.status,
                         "iterations": res.iterations, "final_error": res.final_error,
                         "lambda": res.c.tolist()})
        rows += [
            _row(f"problem {i + 1}: ||e0||, y_d = {tuple(yd)}", P["e0"][i], e0,
                 _same_printed(P["e0"][i], e0)),
            _row(f"problem {i + 1}: converges", "yes (Figure " + str(i + 3) + ")",
                 f"{res.status} in {res.iterations} iterations", res.converged,
                 f"tol = {TOL:g} (the paper states no tolerance or iteration count)"),
            _row(f"problem {i + 1}: ||e0|| inside the radius (19)", f"yes (< {P['radius']})",
                 "yes" if e0 < r19 else f"no (r = {r19:.3e})", e0 < r19,
                 f"with the tighter global radius {r_curv:.4g}: "
                 f"{'yes' if e0 < r_curv else 'no'}"),
        ]
    bar.step("figures 3-5")

    # --- Local estimates ------------------------------------------------------------------
    local = []
    for i, yd in enumerate(P["targets"]):
        le = cv.local_estimate(chained, yd, P["lambda0"], h=h, kappa=kappa,
                               margin=sizes["local_margin"], samples=sizes["local_samples"],
                               seed=seed + i, tol=TOL)
        local.append(le.to_dict())
        rows.append(_row(f"problem {i + 1}: local radius (beyond the paper)", None, le.radius,
                         True, f"lambda*_loc = {le.lambda_star:.4g}, omega_loc = "
                         f"{le.omega:.4g}; ||e0|| = {le.e0:.4g} "
                         f"{'inside' if le.covers_e0 else 'outside'}; guarantee from "
                         f"iteration {le.guarantee_from} (Remark 1)"))
    bar.step("local estimates")

    # --- Empirical convergence map ------------------------------------------------------
    rng = np.random.default_rng(seed)
    c0 = np.asarray(P["lambda0"], dtype=np.float64)
    y0 = chained.kinematics(c0)
    n_e0 = sizes["map_e0_runs"]
    dirs = rng.normal(size=(n_e0, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    mags = rng.uniform(0.0, 12.0, size=n_e0)
    targets = y0 + mags[:, None] * dirs
    max_iter = 1000
    batch = solve_many(chained, targets, c0, kappa=kappa, h=h, tol=TOL, max_iter=max_iter)
    e0s = np.linalg.norm(targets - y0, axis=1)
    conv = batch.converged
    radii_mark = {"r (19)": r19, "tight, paper constants": r_tight,
                  "tight, curvature omega": r_curv, "paper's r": P["radius"]}
    fig = plot_convergence_map(e0s, conv, radii=radii_mark)
    fig.axes[0].set_title(f"chained form, kappa = {kappa}, h = {h}: {n_e0} random targets "
                          f"(seed {seed}), start lambda0 = 0.1, max_iter {max_iter}", fontsize=8)
    fig.savefig(out / "fig6.png", dpi=90)
    bar.step("map vs ||e0||")
    edges = np.arange(0.0, 13.0, 2.0)
    e0_table = []
    for lo, hi in itertools.pairwise(edges):
        sel = (e0s >= lo) & (e0s < hi)
        e0_table.append({"e0_from": float(lo), "e0_to": float(hi), "runs": int(sel.sum()),
                         "converged": float(conv[sel].mean()) if sel.any() else None})
    hs = [0.25, 0.5, 1.0, 1.5]
    ks = [0.1, 0.5, 2.0]
    n_hk = sizes["map_hk_runs"]
    dirs = rng.normal(size=(n_hk, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    targets_hk = y0 + rng.uniform(0.0, 6.0, size=n_hk)[:, None] * dirs
    frac = np.zeros((len(hs), len(ks)))
    rt = np.zeros_like(frac)
    hk_table = []
    for a, hh in enumerate(hs):
        for b, kk in enumerate(ks):
            bt = solve_many(chained, targets_hk, c0, kappa=kk, h=hh, tol=TOL,
                            max_iter=math.ceil(100.0 / hh))
            frac[a, b] = float(bt.converged.mean())
            rt[a, b] = float(cv.radius_tight(hh, kk, w_ch.value, lam_exact))
            r19_hk = float(cv.radius(hh, kk, om_ch, lam_ch)) if hh <= 1 else None
            hk_table.append({"h": hh, "kappa": kk, "runs": n_hk, "converged": frac[a, b],
                             "max_iter": math.ceil(100.0 / hh), "radius_19": r19_hk,
                             "radius_tight": rt[a, b]})
    fig = _fig_hk(hs, ks, frac, rt, 6.0)
    fig.savefig(out / "fig7.png", dpi=90)
    bar.step("map vs (h, kappa)")

    conv_frac_inside = {name: (float(conv[e0s < val].mean()) if np.any(e0s < val) else None)
                        for name, val in radii_mark.items()}
    report: dict[str, Any] = {
        "title": "Reproduction of Section 5 (Tchon, ILC and the SRI Jacobian inverse)",
        "metric": "coefficients (M = I): the Euclidean norm of the coefficients lambda, as in "
                  "the paper's Section 5",
        "settings": {"eps": eps, "eta": eta, "kappa": kappa, "h": h, "tol": TOL,
                     "lambda0": list(P["lambda0"]), "basis": "{1, sin t}", "T": "2 pi",
                     "rk4_steps": chained.steps, "seed": seed, "quick": quick, **sizes},
        "rows": rows,
        "estimates": {"3R": {"delta": d_arm.to_dict(), "omega_curvature": w_arm.to_dict(),
                             "lambda_star": l_arm.to_dict()},
                      "chained form": {"delta": d_ch.to_dict(),
                                       "omega_curvature": w_ch.to_dict(),
                                       "lambda_star": l_ch.to_dict(),
                                       "lambda_min_exact": lam_exact}},
        "figures": figs,
        "problems": problems,
        "local": local,
        "map": {"e0": e0_table, "runs": n_e0, "kappa": kappa, "h": h, "max_iter": max_iter,
                "fraction_converged": float(conv.mean()),
                "fraction_converged_inside": conv_frac_inside, "h_kappa": hk_table,
                "h_kappa_e0_max": 6.0},
        "files": list(FILES),
    }
    bar.step("report")
    return report


# --------------------------------------------------------------------------------------------
# Markdown
# --------------------------------------------------------------------------------------------
def _cell(val: Any) -> str:
    if val is None:
        return "-"
    if isinstance(val, float):
        return f"{val:.6g}" if 1e-3 <= abs(val) < 1e6 or val == 0 else f"{val:.6e}"
    return str(val).replace("|", "\\|")


def _computed(rep: dict[str, Any], prefix: str) -> Any:
    return next(r["computed"] for r in rep["rows"] if r["quantity"].startswith(prefix))


def _markdown(rep: dict[str, Any]) -> str:
    L = [f"# {rep['title']}", "",
         "Regenerate with `make reproduce` (that is, `endoik reproduce --out out`) or "
         "`python -m endoik.reproduce --out out`.", "",
         f"**Metric:** {rep['metric']}.", "",
         "**Settings:** " + ", ".join(f"{k} = {v}" for k, v in rep["settings"].items()), "",
         "## Every number of Section 5", "",
         "| quantity | paper | computed | agrees | note |", "|---|---|---|---|---|"]
    for r in rep["rows"]:
        L.append(f"| {_cell(r['quantity'])} | {_cell(r['paper'])} | {_cell(r['computed'])} | "
                 f"{_agreement(r['agrees'])} | {_cell(r['note'])} |")
    f1, f2 = rep["figures"]["fig1"], rep["figures"]["fig2"]
    L += ["", "## Finding: the radius 5.065060 is not eq. (19)", "",
          "Eq. (19) as printed, `r = 8 kappa (1 - sqrt(1 - lambda* h/(kappa + lambda*))) / "
          "(omega h^2)`, with the paper's omega = 8 pi^2 and lambda* = eps^2/(eps^2(pi^2+pi+1) "
          "+ eta^2(pi+1) + 1) at eps = 1e-3, eta = 1, kappa = 0.5, h = 0.1, gives r = "
          f"{_cell(_computed(rep, 'radius r'))}."
          " The paper's 5.065060 is reproduced to all printed digits by "
          "`8 kappa (1 - sqrt(lambda* h/(kappa + lambda*))) / (omega h^2)`: the `1 -` under the "
          "square root was dropped when the number was computed. The figures confirm it: on the "
          f"plotted ranges the misprinted formula peaks at {f1['max_misprint']:.4g} (Figure 1, "
          f"paper's z axis to about 300) and {f2['max_misprint']:.4g} (Figure 2, z axis to "
          f"about 12), while (19) as printed stays below {max(f1['max_19'], f2['max_19']):.2g}. "
          "The dropped term makes the radius almost independent of lambda*: "
          "`8 kappa/(omega h^2)` is the value of the misprint as lambda* -> 0. "
          "Theorem 4.1 does not imply it, so the library computes (19) as printed "
          "(`endoik.convergence.radius`) and shows the misprint only as a diagnostic "
          "(`radius_misprint`). Consequently the three initial errors are *not* inside the "
          "guaranteed region of (19); they are not inside the tighter global radius either, "
          "and the local estimate below explains their convergence from some iteration on.",
          "", "## Figures", "",
          "Figure 1 (3R arm) and Figure 2 (chained form): left, the surface the paper plotted "
          "(the misprint); middle, eq. (19) as printed; right, the tighter radius.", "",
          "![Figure 1](fig1.png)", "", "![Figure 2](fig2.png)", "",
          "Figures 3-5: task-space error components against iteration, and the controls u1(t), "
          "u2(t) of the solution.", "",
          "![Figure 3](fig3.png)", "", "![Figure 4](fig4.png)", "", "![Figure 5](fig5.png)", "",
          "## Local estimates (beyond the paper)", "",
          "lambda* and omega (curvature) over balls of radius "
          f"{rep['settings']['local_margin']} about every iterate and step midpoint of each "
          "solve; radius = tighter radius with them; 'guarantee from N' is the first iteration "
          "whose error lies inside the radius computed from the rest of the path (Remark 1).",
          "", "| problem | ||e0|| | iterations | lambda*_loc | omega_loc | omega_loc (lemma) | "
          "r_loc | r_loc (19) | covers e0 | guarantee from |", "|---" * 10 + "|"]
    for i, le in enumerate(rep["local"]):
        L.append(f"| {i + 1} | {le['e0']:.6f} | {le['iterations']} | {le['lambda_star']:.4g} | "
                 f"{le['omega']:.4g} | {le['omega_lemma']:.4g} | {le['radius']:.4g} | "
                 f"{le['radius_19']:.4g} | {'yes' if le['covers_e0'] else 'no'} | "
                 f"{le['guarantee_from']} |")
    mp = rep["map"]
    L += ["", "## Empirical convergence map (beyond the paper)", "",
          f"{mp['runs']} random targets y_d = K(lambda0) + e0 with uniformly random directions "
          f"and ||e0|| uniform in [0, 12] (seed {rep['settings']['seed']}), kappa = "
          f"{mp['kappa']}, h = {mp['h']}, max_iter = {mp['max_iter']}, tol = "
          f"{rep['settings']['tol']}. Overall {mp['fraction_converged']:.3f} converged.", "",
          "![Figure 6](fig6.png)", "", "| ||e0|| from | to | runs | fraction converged |",
          "|---|---|---|---|"]
    for b in mp["e0"]:
        L.append(f"| {b['e0_from']:g} | {b['e0_to']:g} | {b['runs']} | {_cell(b['converged'])} |")
    L += ["", "Fraction converged among the runs with ||e0|| below each radius: " + ", ".join(
        f"{k}: {_cell(v)}" for k, v in mp["fraction_converged_inside"].items()) + ".", "",
        f"Against (h, kappa): {mp['h_kappa'][0]['runs']} random targets with ||e0|| up to "
        f"{mp['h_kappa_e0_max']:g}, max_iter = ceil(100/h) (the same flow time theta = k h).",
        "", "![Figure 7](fig7.png)", "",
        "| h | kappa | fraction converged | r (19) | tight r (curvature omega, exact lambda*) |",
        "|---|---|---|---|---|"]
    for c in mp["h_kappa"]:
        L.append(f"| {c['h']:g} | {c['kappa']:g} | {c['converged']:.3f} | "
                 f"{_cell(c['radius_19'])} | {c['radius_tight']:.4g} |")
    L += ["", f"Generated in {rep.get('time_s', 0.0):.1f} s.", ""]
    return "\n".join(L)


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m endoik.reproduce --out DIR [--quiet] [--quick]``."""
    ap = argparse.ArgumentParser(prog="python -m endoik.reproduce", description=__doc__)
    ap.add_argument("--out", default="out", help="output folder (default: out)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--quick", action="store_true", help="small sample sizes")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    run(args.out, progress=(not args.quiet) and sys.stderr.isatty(), quick=args.quick)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
