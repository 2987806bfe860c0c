"""The report of the reproduction of Section 5: ``report.json`` and ``report.md``.

:func:`endoik.io.reproduce.run` computes the report (a dictionary of rows, estimates, figures
and maps); :func:`write_report` writes it, as JSON and as the Markdown a person reads.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["markdown", "write_report"]


def write_report(out: Path, report: dict[str, Any]) -> None:
    """Write ``report`` into the folder ``out`` as ``report.json`` and ``report.md``.

    Parameters
    ----------
    out : Path
        The folder of the reproduction (it exists).
    report : dict
        The report of :func:`endoik.io.reproduce.run`.
    """
    (out / "report.json").write_text(json.dumps(report, indent=1, default=_json_default))
    (out / "report.md").write_text(markdown(report))


def _agreement(agrees: bool | None) -> str:
    return "n/a" if agrees is None else "yes" if agrees else "no"


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _cell(val: Any) -> str:
    if val is None:
        return "-"
    if isinstance(val, float):
        return f"{val:.6g}" if 1e-3 <= abs(val) < 1e6 or val == 0 else f"{val:.6e}"
    return str(val).replace("|", "\\|")


def _computed(rep: dict[str, Any], prefix: str) -> Any:
    return next(r["computed"] for r in rep["rows"] if r["quantity"].startswith(prefix))


def _md_rows(rep: dict[str, Any]) -> list[str]:
    L = [f"# {rep['title']}", "",
         "Regenerate with `make reproduce` (that is, `endoik reproduce --out out`) or "
         "`python -m endoik.io.reproduce --out out`.", "",
         f"**Metric:** {rep['metric']}.", "",
         "**Settings:** " + ", ".join(f"{k} = {v}" for k, v in rep["settings"].items()), "",
         "**Every radius below is conditional.** Theorem 4.1 and its tighter variants conclude "
         "convergence from ||e0|| < r only if lambda_min(D(c_k)) >= lambda* at every iterate "
         "c_k and (18) holds along every step; a start inside the region where lambda* and "
         "omega were derived does not ensure that the iterates stay there "
         "(`endoik.convergence.certify` checks it on the ball the iteration can reach).", "",
         "## Every number of Section 5", "",
         "| quantity | paper | computed | agrees | note |", "|---|---|---|---|---|"]
    for r in rep["rows"]:
        L.append(f"| {_cell(r['quantity'])} | {_cell(r['paper'])} | {_cell(r['computed'])} | "
                 f"{_agreement(r['agrees'])} | {_cell(r['note'])} |")
    return L


def _md_finding(rep: dict[str, Any]) -> list[str]:
    f1, f2 = rep["figures"]["fig1"], rep["figures"]["fig2"]
    return [
        "", "## Finding: the radius 5.065060 is not eq. (19)", "",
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
        "radius (19), nor inside the tighter radius over the paper's region; the local "
        "estimate below explains their convergence from some iteration on. Neither radius is "
        "a guarantee by itself: both hold only while lambda_min(D(c_k)) >= lambda* along the "
        "iterates, which the start alone does not ensure.",
        "", "## Figures", "",
        "Figure 1 (3R arm) and Figure 2 (chained form): left, the surface the paper plotted "
        "(the misprint); middle, eq. (19) as printed; right, the tighter radius.", "",
        "![Figure 1](fig1.png)", "", "![Figure 2](fig2.png)", "",
        "Figures 3-5: task-space error components against iteration, and the controls u1(t), "
        "u2(t) of the solution.", "",
        "![Figure 3](fig3.png)", "", "![Figure 4](fig4.png)", "", "![Figure 5](fig5.png)"]


def _md_local(rep: dict[str, Any]) -> list[str]:
    L = ["", "## Local estimates (beyond the paper)", "",
         "lambda* and omega (curvature) over balls of radius "
         f"{rep['settings']['local_margin']} about every iterate and step midpoint of each "
         "solve (sampled estimates); radius = tighter radius with them; 'conditions from N' is "
         "the first iteration whose error lies inside the radius computed from the rest of the "
         "path (Remark 1).",
         "", "| problem | ||e0|| | iterations | lambda*_loc | omega_loc | omega_loc (lemma) | "
         "r_loc | r_loc (19) | covers e0 | conditions from |", "|---" * 10 + "|"]
    for i, le in enumerate(rep["local"]):
        L.append(f"| {i + 1} | {le['e0']:.6f} | {le['iterations']} | {le['lambda_star']:.4g} | "
                 f"{le['omega']:.4g} | {le['omega_lemma']:.4g} | {le['radius']:.4g} | "
                 f"{le['radius_19']:.4g} | {'yes' if le['covers_e0'] else 'no'} | "
                 f"{le['guarantee_from']} |")
    return L


def _md_map(rep: dict[str, Any]) -> list[str]:
    mp = rep["map"]
    q, qc = mp["iterations_converged"], mp["iterations_within_cap"]
    L = ["", "## Empirical convergence map (beyond the paper)", "",
         f"{mp['runs']} random targets y_d = K(lambda0) + e0 with uniformly random directions "
         f"and ||e0|| uniform in [0, 12] (seed {rep['settings']['seed']}), kappa = "
         f"{mp['kappa']}, h = {mp['h']}, tol = {rep['settings']['tol']}. Each run stops at the "
         f"flow time theta = k h = {mp['theta_cap']:g} (max_iter = {mp['max_iter']}); "
         f"{mp['fraction_converged']:.3f} of the runs converge by then. The runs that do not "
         f"are continued to theta = {mp['theta_long']:g} (max_iter = {mp['long_max_iter']}): "
         f"{mp['slow']} of them are slow (they converge later), {mp['failed']} failed, so "
         f"{mp['fraction_converged_long']:.3f} converge in all.", ""]
    if q.get("runs"):
        L.append(f"Iterations of the converged runs: median {q['median']:g}, 90th percentile "
                 f"{q['p90']:g}, 99th percentile {q['p99']:g}, max {q['max']} (flow time "
                 f"theta: {q['theta']['median']:g}, {q['theta']['p90']:g}, "
                 f"{q['theta']['p99']:g}, {q['theta']['max']:g}); within the cap alone: "
                 f"median {qc.get('median', 0):g}, max {qc.get('max', 0)}.")
        L.append("")
    L += ["![Figure 6](fig6.png)", "",
          "| ||e0|| from | to | runs | fraction converged within the cap | slow | failed |",
          "|---|---|---|---|---|---|"]
    for b in mp["e0"]:
        L.append(f"| {b['e0_from']:g} | {b['e0_to']:g} | {b['runs']} | {_cell(b['converged'])} "
                 f"| {b['slow']} | {b['failed']} |")
    if mp["late_runs"]:
        L += ["", "The runs not converged within the cap:", "",
              "| ||e0|| | iterations | theta = k h | status | slow or failed |",
              "|---|---|---|---|---|"]
        for r in sorted(mp["late_runs"], key=lambda r: r["iterations"]):
            L.append(f"| {r['e0']:.4g} | {r['iterations']} | {r['theta']:g} | {r['status']} | "
                     f"{'slow' if r['slow'] else 'failed'} |")
    L += ["", "Fraction converged within the cap among the runs with ||e0|| below each radius: "
          + ", ".join(f"{k}: {_cell(v)}" for k, v in mp["fraction_converged_inside"].items())
          + ".", "",
          f"Against (h, kappa): {mp['h_kappa'][0]['runs']} random targets with ||e0|| up to "
          f"{mp['h_kappa_e0_max']:g}, max_iter = ceil({mp['theta_cap']:g}/h) (the same flow "
          "time theta = k h).", "", "![Figure 7](fig7.png)", "",
          "| h | kappa | fraction converged | r (19) | tight r (curvature omega, exact lambda*) |",
          "|---|---|---|---|---|"]
    for c in mp["h_kappa"]:
        L.append(f"| {c['h']:g} | {c['kappa']:g} | {c['converged']:.3f} | "
                 f"{_cell(c['radius_19'])} | {c['radius_tight']:.4g} |")
    return L


def markdown(rep: dict[str, Any]) -> str:
    """The report as Markdown (``report.md``): every number of Section 5, the finding on the
    radius, the figures, the local estimates and the convergence maps.

    Parameters
    ----------
    rep : dict
        The report of :func:`endoik.io.reproduce.run`.

    Returns
    -------
    str
        The Markdown text.
    """
    L = _md_rows(rep) + _md_finding(rep) + _md_local(rep) + _md_map(rep)
    L += ["", f"Generated in {rep.get('time_s', 0.0):.1f} s.", ""]
    return "\n".join(L)
