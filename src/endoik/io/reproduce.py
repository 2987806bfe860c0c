"""Section 5 of the paper, number by number and figure by figure, plus what goes beyond it.

``run(out_dir)`` writes ``fig1.png`` ... ``fig5.png`` (the paper's Figures 1-5), ``fig6.png`` and
``fig7.png`` (the empirical convergence map against ``||e0||`` with the distribution of flow
times, and against ``(h, kappa)``), ``report.md`` and ``report.json``. Every number of Section 5
appears as a row ``{quantity, paper, computed, agrees, note}``; the metric is the paper's,
coefficients with ``M = I``. Run it as ``endoik reproduce --out DIR`` or
``python -m endoik.io.reproduce --out DIR``.

Each figure and table has its own function below; :func:`run` calls them in order. The paper's
settings and problems are :data:`endoik.convergence.PAPER` and
:func:`endoik.convergence.paper_problems`; the figures are drawn by
:mod:`endoik.convergence.figures` on Matplotlib's ``Figure`` (no backend is selected here).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import convergence as cv
from endoik.convergence import PAPER, figures, paper_problems
from endoik.io.reproduce_maps import THETA_CAP, THETA_LONG, TOL, figure_6, figure_7
from endoik.io.reproduce_report import write_report
from endoik.problem.problem import Problem
from endoik.solver.result import SolveResult
from endoik.solver.solver import replay, solve

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FILES", "PAPER", "SEED", "THETA_CAP", "THETA_LONG", "TOL", "Constants", "figure_6",
           "figure_7", "paper_problems", "run"]

#: Files written by :func:`run`.
FILES = ("fig1.png", "fig2.png", "fig3.png", "fig4.png", "fig5.png", "fig6.png", "fig7.png",
         "report.md", "report.json")
SEED = 20100810

Array = NDArray[np.float64]
Row = dict[str, Any]


# --------------------------------------------------------------------------------------------
# Rows of the report
# --------------------------------------------------------------------------------------------
def _row(quantity: str, paper: Any, computed: Any, agrees: bool | None,
         note: str = "") -> Row:
    """One report row; ``agrees`` is None (shown as n/a) where the paper prints no value."""
    return {"quantity": quantity, "paper": paper, "computed": computed,
            "agrees": None if paper is None or agrees is None else bool(agrees), "note": note}


def _same_printed(paper: float, computed: float, decimals: int = 6) -> bool:
    """Agreement at the paper's printed precision: ``computed`` rounds to ``paper``."""
    return abs(round(computed, decimals) - paper) < 0.5 * 10.0**-decimals + 1e-15


def _rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def _sizes(quick: bool) -> dict[str, Any]:
    """Sample counts of the estimates and the maps (smaller with ``quick``)."""
    return {"estimate_samples": 60 if quick else 300, "refine": 2 if quick else 4,
            "lambda_samples": 120 if quick else 600, "lambda_refine": 2 if quick else 12,
            "local_margin": 0.05, "local_samples": 0 if quick else 2,
            "map_e0_runs": 48 if quick else 240, "map_hk_runs": 8 if quick else 40}


@dataclass(frozen=True)
class Constants:
    """What Section 5 derives for one example: Lemma 5.1's delta and omega, the curvature
    omega, the paper's lambda* bound and its estimate.

    Parameters
    ----------
    omega : float
        The Lipschitz constant of Lemma 5.1 (closed form).
    lambda_star : float
        The paper's bound on ``lambda_min(D)``.
    delta, omega_curvature, lambda_estimate : Estimate
        The sampled estimates of delta (27), of omega from the curvature of K, and of the
        true minimum of ``lambda_min(D)``.
    """

    omega: float
    lambda_star: float
    delta: cv.Estimate
    omega_curvature: cv.Estimate
    lambda_estimate: cv.Estimate


# --------------------------------------------------------------------------------------------
# Section 5.1 and 5.2: the constants
# --------------------------------------------------------------------------------------------
def constants_3r(arm: Problem, sizes: dict[str, Any], seed: int) -> tuple[list[Row],
                                                                          Constants]:
    """Section 5.1's table: delta (27), omega = 3 delta, the curvature omega and lambda*.

    Parameters
    ----------
    arm : Problem
        The 3R arm of Section 5.1.
    sizes : dict
        Sample counts (``estimate_samples``, ``refine``, ``lambda_samples``,
        ``lambda_refine``).
    seed : int
        Seed of the sampled estimates.

    Returns
    -------
    tuple
        The report rows and the arm's constants.
    """
    eps, ls = PAPER["eps"], PAPER["lengths"]
    ns, nr = sizes["estimate_samples"], sizes["refine"]
    reg = cv.planar_arm_region(eps)
    d = cv.estimate_delta(arm, reg, samples=ns, refine=nr, seed=seed)
    w = cv.estimate_omega(arm, reg, method="curvature", samples=ns, refine=nr, seed=seed)
    lam_est = cv.estimate_lambda_star(arm, reg, samples=sizes["lambda_samples"],
                                      refine=sizes["lambda_refine"], seed=seed)
    k = Constants(cv.omega_planar_arm(ls), cv.lambda_star_planar_arm_3r(eps, ls), d, w,
                   lam_est)
    delta = float(sum(ls))
    rows = [
        _row("3R: delta of Lemma 5.1 (27)", f"l1+l2+l3 = {delta:g}", d.value,
             _rel(d.value, delta) < 1e-6,
             f"estimate over {d.region}, {d.samples} samples; closed form attained "
             "when the arm is stretched"),
        _row("3R: Lipschitz constant omega = 3 delta", 3 * delta, 3 * d.value,
             _rel(3 * d.value, k.omega) < 1e-6, "Lemma 5.1 with the estimated delta"),
        _row("3R: omega from the curvature of K (beyond the paper)", None, w.value, True,
             "max ||d2K[v,v]|| over unit v: a valid, smaller omega for (18)"),
        _row("3R: lambda* bound, |s3| >= eps = 1e-3",
             "l2^2 l3^2 eps^2 / ((l1+l2+l3)^2 + (l2+l3)^2 + l3^2)", k.lambda_star, None,
             "the paper prints the formula, not its value; its validity is the next row"),
        _row("3R: true min of lambda_min(D) over |s3| >= eps (estimate)",
             f">= {k.lambda_star:.6e} (bound)", lam_est.value, lam_est.value >= k.lambda_star,
             f"bound valid: estimate / bound = {lam_est.value / k.lambda_star:.3f}; "
             f"{lam_est.samples} samples, {lam_est.refined} refined"),
    ]
    return rows, k


def constants_chained(chained: Problem, sizes: dict[str, Any], seed: int
                      ) -> tuple[list[Row], Constants, float]:
    """Section 5.2's table: delta, omega = 4 delta, the curvature omega, the lambda* bound,
    its exact minimum (closed form) and estimate. Returns the rows, the constants and the
    exact minimum.

    Parameters
    ----------
    chained : Problem
        The chained form of Section 5.2.
    sizes : dict
        Sample counts (``estimate_samples``, ``refine``, ``lambda_samples``,
        ``lambda_refine``).
    seed : int
        Seed of the sampled estimates.

    Returns
    -------
    tuple
        The report rows, the constants and the exact minimum of ``lambda_min(D)``.
    """
    eps, eta = PAPER["eps"], PAPER["eta"]
    ns, nr = sizes["estimate_samples"], sizes["refine"]
    reg = cv.chained_form_region(eps, eta)
    d = cv.estimate_delta(chained, reg, samples=ns, refine=nr, seed=seed)
    w = cv.estimate_omega(chained, reg, method="curvature", samples=ns, refine=nr, seed=seed)
    lam_est = cv.estimate_lambda_star(chained, reg, samples=sizes["lambda_samples"],
                                      refine=sizes["lambda_refine"], seed=seed)
    k = Constants(cv.omega_chained_form(), cv.lambda_star_chained_form(eps, eta), d, w,
                   lam_est)
    exact = cv.lambda_min_chained_form(eps, eta)
    rows = [
        _row("chained form: delta of Lemma 5.1 (27)", "2 pi^2 = 19.739209", d.value,
             _rel(d.value, 2 * math.pi**2) < 1e-6,
             f"estimate over {d.region}, {d.samples} samples"),
        _row("chained form: Lipschitz constant omega = 4 delta", k.omega, 4 * d.value,
             _rel(4 * d.value, k.omega) < 1e-6, "8 pi^2 = 78.956835"),
        _row("chained form: omega from the curvature of K (beyond the paper)", None,
             w.value, True, "constant Hessian of K; a valid, smaller omega for (18)"),
        _row("chained form: lambda* bound, eps = 1e-3, eta = 1",
             "eps^2 / (eps^2 (pi^2+pi+1) + eta^2 (pi+1) + 1)", k.lambda_star, None,
             "the paper prints the formula, not its value; its validity is checked below"),
        _row("chained form: exact min of lambda_min(D) (closed form, beyond the paper)",
             f">= {k.lambda_star:.6e} (bound)", exact, exact >= k.lambda_star,
             f"bound valid but {exact / k.lambda_star:.1f} times below the true minimum"),
        _row("chained form: true min of lambda_min(D) (estimate)",
             f">= {k.lambda_star:.6e} (bound)", lam_est.value, lam_est.value >= k.lambda_star,
             f"estimate / exact minimum - 1 = {lam_est.value / exact - 1:.2e}; "
             f"{lam_est.samples} samples, {lam_est.refined} refined"),
    ]
    return rows, k, exact


def radius_rows(ch: Constants, lam_exact: float) -> tuple[list[Row], dict[str, float]]:
    """The radius at kappa = 0.5, h = 0.1: (19) as printed, the misprint, the tighter radii.
    Returns the rows and the radii by name (``r19``, ``misprint``, ``tight``, ``curvature``).

    Parameters
    ----------
    ch : Constants
        The chained form's constants (:func:`constants_chained`).
    lam_exact : float
        The exact minimum of ``lambda_min(D)``.

    Returns
    -------
    tuple
        The report rows and the radii by name.
    """
    kappa, h = PAPER["kappa"], PAPER["h"]
    r = {"r19": float(cv.radius(h, kappa, ch.omega, ch.lambda_star)),
         "misprint": float(cv.radius_misprint(h, kappa, ch.omega, ch.lambda_star)),
         "tight": float(cv.radius_tight(h, kappa, ch.omega, ch.lambda_star)),
         "curvature": float(cv.radius_tight(h, kappa, ch.omega_curvature.value, lam_exact))}
    rows = [
        _row("radius r (19), chained form, kappa = 0.5, h = 0.1", PAPER["radius"], r["r19"],
             _same_printed(PAPER["radius"], r["r19"]),
             "eq. (19) as printed, with the paper's omega and lambda*; conditional on "
             "lambda_min(D(c_k)) >= lambda* at every iterate"),
        _row("radius: the paper's evident computation (diagnostic)", PAPER["radius"],
             r["misprint"], _same_printed(PAPER["radius"], r["misprint"]),
             "8 kappa (1 - sqrt(lambda* h/(kappa+lambda*))) / (omega h^2): the '1 -' under the "
             "root dropped; not a valid radius"),
        _row("radius: tighter bound, paper's constants (beyond the paper)", None, r["tight"],
             True, "max(spectral, exact-norm) radius, docs/convergence.md; conditional on "
             "lambda_min(D(c_k)) >= lambda* at every iterate"),
        _row("radius: tighter bound, curvature omega and exact lambda* (beyond the paper)",
             None, r["curvature"], True,
             "the largest radius this library can justify over the paper's region; "
             "conditional on every iterate staying in that region"),
    ]
    return rows, r


# --------------------------------------------------------------------------------------------
# Figures 1 and 2: the radius surfaces
# --------------------------------------------------------------------------------------------
def figures_1_2(out: Path, arm: Constants, ch: Constants) -> tuple[list[Row], dict[str, Any]]:
    """Figures 1 (3R arm) and 2 (chained form): the misprint, (19) and the tight radius over
    the paper's ranges; rows comparing their peaks with the paper's z axes.

    Parameters
    ----------
    out : Path
        The folder the figures are written to.
    arm, ch : Constants
        The constants of the 3R arm and of the chained form.

    Returns
    -------
    tuple
        The report rows and each figure's peaks by figure name.
    """
    figs: dict[str, Any] = {}
    rows = []
    for num, (name, k, hr) in enumerate([
            ("the 3R arm (unit links, eps = 1e-3)", arm, PAPER["fig1_h"]),
            ("the chained form (eps = 1e-3, eta = 1)", ch, PAPER["fig2_h"])], start=1):
        om, lam = k.omega, k.lambda_star
        figures.radius_figure(om, lam, hr, name).savefig(out / f"fig{num}.png", dpi=90)
        Hm, Km = np.meshgrid(np.linspace(hr[0], hr[1], 41), np.linspace(1e-3, 1.0, 41),
                             indexing="ij")
        zmax = PAPER[f"fig{num}_zmax"]
        f: dict[str, Any] = {"h_range": list(hr), "kappa_range": [1e-3, 1.0],
             "max_misprint": float(np.max(cv.radius_misprint(Hm, Km, om, lam))),
             "max_19": float(np.max(cv.radius(Hm, Km, om, lam))),
             "max_tight": float(np.max(cv.radius_tight(Hm, Km, om, lam))),
             "h_implied_by_zmax": math.sqrt(8.0 / (om * zmax))}
        figs[f"fig{num}"] = f
        rows.append(_row(f"Figure {num}: largest r on the plotted range", f"about {zmax:g} "
                         "(top of the z axis)", f["max_19"],
                         0.2 * zmax <= f["max_19"] <= 5 * zmax,
                         f"(19) as printed peaks at {f['max_19']:.3g}; the misprinted formula "
                         f"peaks at {f['max_misprint']:.4g} on h in [{f['h_range'][0]:g}, "
                         f"{f['h_range'][1]:g}]; its peak 8/(omega h^2) equals {zmax:g} at "
                         f"h = {f['h_implied_by_zmax']:.3f}"))
    return rows, figs


# --------------------------------------------------------------------------------------------
# Figures 3-5: the three problems
# --------------------------------------------------------------------------------------------
def _problem_figure(result: SolveResult, number: int, history: Array) -> Figure:
    from matplotlib.figure import Figure

    from endoik.viz.plotting import plot_controls, plot_error_components

    fig = Figure(figsize=(11, 4.2), layout="constrained")
    ax1 = fig.add_subplot(1, 2, 1)
    ax2 = fig.add_subplot(1, 2, 2)
    plot_error_components(result, ax=ax1, history=history)
    plot_controls(result, ax=ax2)
    yd = ", ".join(f"{val:g}" for val in result.target)
    fig.suptitle(f"Problem {number}: y_d = ({yd}); {result.status} in {result.iterations} "
                 f"iterations (tol {TOL:g})")
    return fig


def figures_3_5(out: Path, chained: Problem, radii: dict[str, float]
                ) -> tuple[list[Row], list[dict[str, Any]]]:
    """The three problems of Section 5.2 from lambda0: ||e0||, convergence, and whether
    ||e0|| lies inside the radii; Figures 3-5 show the error components and the controls.

    Parameters
    ----------
    out : Path
        The folder the figures are written to.
    chained : Problem
        The chained form of Section 5.2.
    radii : dict
        The radii of :func:`radius_rows`.

    Returns
    -------
    tuple
        The report rows and each problem's solve (target, ``||e0||``, status, iterations,
        final error, coefficients).
    """
    kappa, h = PAPER["kappa"], PAPER["h"]
    rows: list[Row] = []
    problems = []
    r19, r_curv = radii["r19"], radii["curvature"]
    for i, yd in enumerate(PAPER["targets"]):
        res = solve(chained, yd, PAPER["lambda0"], kappa=kappa, h=h, tol=TOL)
        hist = replay(res.problem, yd, PAPER["lambda0"], iterations=res.iterations,
                      kappa=kappa, h=h).e
        _problem_figure(res, i + 1, hist).savefig(out / f"fig{i + 3}.png", dpi=90)
        e0 = float(np.linalg.norm(hist[0]))
        problems.append({"target": list(yd), "e0": e0, "status": str(res.status),
                         "iterations": res.iterations, "final_error": res.final_error,
                         "lambda": res.c.tolist()})
        rows += [
            _row(f"problem {i + 1}: ||e0||, y_d = {tuple(yd)}", PAPER["e0"][i], e0,
                 _same_printed(PAPER["e0"][i], e0)),
            _row(f"problem {i + 1}: converges", "yes (Figure " + str(i + 3) + ")",
                 f"{res.status} in {res.iterations} iterations", res.converged,
                 f"tol = {TOL:g} (the paper states no tolerance or iteration count)"),
            _row(f"problem {i + 1}: ||e0|| inside the radius (19)", f"yes (< {PAPER['radius']})",
                 "yes" if e0 < r19 else f"no (r = {r19:.3e})", e0 < r19,
                 f"with the tighter radius over the paper's region {r_curv:.4g}: "
                 f"{'yes' if e0 < r_curv else 'no'}"),
        ]
    return rows, problems


# --------------------------------------------------------------------------------------------
# Table: local estimates along the three solves
# --------------------------------------------------------------------------------------------
def local_table(chained: Problem, sizes: dict[str, Any], seed: int
                ) -> tuple[list[Row], list[dict[str, Any]]]:
    """lambda* and omega over balls about each solve's path, the local radius and the first
    iteration from which the path lies inside it (Remark 1).

    Parameters
    ----------
    chained : Problem
        The chained form of Section 5.2.
    sizes : dict
        ``local_margin`` (the balls' radius) and ``local_samples``.
    seed : int
        Seed of the first problem's estimate (``seed + i`` for problem ``i``).

    Returns
    -------
    tuple
        The report rows and each problem's local estimate as a dictionary.
    """
    rows, local = [], []
    for i, yd in enumerate(PAPER["targets"]):
        le = cv.local_estimate(chained, yd, PAPER["lambda0"], h=PAPER["h"],
                               kappa=PAPER["kappa"], margin=sizes["local_margin"],
                               samples=sizes["local_samples"], seed=seed + i, tol=TOL)
        local.append(le.to_dict())
        rows.append(_row(f"problem {i + 1}: local radius (beyond the paper)", None, le.radius,
                         True, f"lambda*_loc = {le.lambda_star:.4g}, omega_loc = "
                         f"{le.omega:.4g}; ||e0|| = {le.e0:.4g} "
                         f"{'inside' if le.covers_e0 else 'outside'}; conditions hold from "
                         f"iteration {le.guarantee_from} on (Remark 1)"))
    return rows, local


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
    the sample counts of the estimates and the convergence maps (for tests); the report says
    which sizes were used. Random sampling uses ``seed``.

    Parameters
    ----------
    out_dir : str or Path
        The folder written (made where missing).
    progress : bool, optional
        Show a progress bar.
    quick : bool
        Smaller sample counts.
    seed : int
        Seed of every random draw.

    Returns
    -------
    dict
        The report (also in ``report.json``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if progress is None:
        progress = sys.stderr.isatty()
    bar = _Progress(11, bool(progress))
    t_start = time.perf_counter()
    try:
        report = _report(out, bar, quick, seed)
    finally:
        bar.close()
    report["time_s"] = time.perf_counter() - t_start
    write_report(out, report)
    return report


def _report(out: Path, bar: _Progress, quick: bool, seed: int) -> dict[str, Any]:
    sizes = _sizes(quick)
    arm, chained = paper_problems(PAPER["lengths"])
    chained.kernels  # noqa: B018  (compile or load the kernels before timing anything)
    arm.kernels  # noqa: B018
    bar.step("kernels")
    rows_arm, k_arm = constants_3r(arm, sizes, seed)
    bar.step("3R constants")
    rows_ch, k_ch, lam_exact = constants_chained(chained, sizes, seed)
    bar.step("chained-form constants")
    rows_r, radii = radius_rows(k_ch, lam_exact)
    bar.step("radii")
    rows_f, figs = figures_1_2(out, k_arm, k_ch)
    bar.step("figures 1-2")
    rows_p, problems = figures_3_5(out, chained, radii)
    bar.step("figures 3-5")
    rows_l, local = local_table(chained, sizes, seed)
    bar.step("local estimates")
    rng = np.random.default_rng(seed)  # figure 6 draws first, then figure 7
    cmap = figure_6(out, chained, radii, sizes, rng, seed)
    bar.step("map vs ||e0||")
    cmap["h_kappa"] = figure_7(out, chained, k_ch, lam_exact, sizes, rng)
    cmap["h_kappa_e0_max"] = 6.0
    bar.step("map vs (h, kappa)")
    report: dict[str, Any] = {
        "title": "Reproduction of Section 5 (Tchon, ILC and the SRI Jacobian inverse)",
        "metric": "coefficients (M = I): the Euclidean norm of the coefficients lambda, as in "
                  "the paper's Section 5",
        "condition": cv.CONDITION,
        "settings": {"eps": PAPER["eps"], "eta": PAPER["eta"], "kappa": PAPER["kappa"],
                     "h": PAPER["h"], "tol": TOL, "lambda0": list(PAPER["lambda0"]),
                     "basis": "{1, sin t}", "T": "2 pi", "rk4_steps": chained.steps,
                     "seed": seed, "quick": quick, **sizes},
        "rows": rows_arm + rows_ch + rows_r + rows_f + rows_p + rows_l,
        "estimates": {"3R": {"delta": k_arm.delta.to_dict(),
                             "omega_curvature": k_arm.omega_curvature.to_dict(),
                             "lambda_star": k_arm.lambda_estimate.to_dict()},
                      "chained form": {"delta": k_ch.delta.to_dict(),
                                       "omega_curvature": k_ch.omega_curvature.to_dict(),
                                       "lambda_star": k_ch.lambda_estimate.to_dict(),
                                       "lambda_min_exact": lam_exact}},
        "figures": figs,
        "problems": problems,
        "local": local,
        "map": cmap,
        "files": list(FILES),
    }
    bar.step("report")
    return report


def main(argv: Sequence[str] | None = None) -> None:
    """``python -m endoik.io.reproduce --out DIR [--quiet] [--quick]``.

    Parameters
    ----------
    argv : sequence of str, optional
        The command line's arguments (default: ``sys.argv[1:]``).
    """
    ap = argparse.ArgumentParser(prog="python -m endoik.io.reproduce", description=__doc__)
    ap.add_argument("--out", default="out", help="output folder (default: out)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    ap.add_argument("--quick", action="store_true", help="small sample sizes")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    run(args.out, progress=(not args.quiet) and sys.stderr.isatty(), quick=args.quick)
    print(f"wrote {args.out} in {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
