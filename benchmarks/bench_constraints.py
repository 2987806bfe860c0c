"""Constrained solves beside CasADi + IPOPT: time per solve, iterations, violation on a fine grid.

Three problems: the paper's chained form with control bounds, the 3R arm with joint limits,
unicycle-2R with a keep-out disc for the platform. endoik runs the constrained SRI iteration
(the paper's kappa = 0.5, h = 0.1, and an adaptive step) and the minimum-norm objective
``MinNorm(ref=c0)``; IPOPT solves that same NLP, ``min ||c - c0||^2`` s.t. ``K(c) = y_d`` (the
RK4 map rebuilt in CasADi) and the constraints on the same check grid (10x the RK4 grid).
Every result is checked on the true motion (SciPy ``solve_ivp``, a grid 20x the RK4 grid):
``viol`` is the largest constraint value there (<= 0 holds), ``err`` the distance to the target.

Run ``python benchmarks/bench_constraints.py [--repeats 5] [--out DIR]``; it prints one table
and writes ``DIR/bench_constraints.json``. Times are medians over the repeats, after one warm-up
solve (kernels compiled and cached, IPOPT's problem built: the build time is reported apart).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

import endoik as ek
from endoik.models import chained_form, planar_arm, unicycle_2r

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from nlp_peer import CasadiNLP, TrueMotion, max_violation


def problems() -> list[dict[str, Any]]:
    """The three constrained problems (problem, target, constraints, start)."""
    t = sp.Symbol("t")
    paper = ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
    return [
        {"name": "chained form, -0.6 <= u <= 0.6", "problem": ek.Problem(chained_form(), paper),
         "target": (2.0, 3.0, 4.0), "constraints": [ek.ControlBounds(-0.6, 0.6)]},
        {"name": "3R arm, -0.3 <= x <= 1.2", "problem": ek.Problem(planar_arm([1, 1, 1])),
         "target": (1.0, 1.5), "constraints": [ek.JointLimits(-0.3, 1.2)]},
        {"name": "unicycle-2R, disc r = 0.3", "problem": ek.Problem(
            unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=100),
         "target": (2.0, 0.0), "constraints": [ek.Obstacle((0.6, 0.0), 0.3)]},
    ]


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def run(repeats: int) -> dict[str, Any]:
    rows = []
    for case in problems():
        pr, yd, cons = case["problem"], case["target"], case["constraints"]
        c0 = np.full(pr.s, 0.1)
        cp = ek.Problem(pr.model, pr.basis, steps=pr.steps, constraints=cons) if pr.n else \
            ek.Problem(pr.model, constraints=cons)
        solvers: dict[str, Callable[[], Any]] = {
            "endoik SRI (kappa 0.5, h 0.1)": lambda cp=cp, yd=yd, c0=c0: ek.solve(
                cp, yd, c0, kappa=0.5, h=0.1),
            "endoik SRI adaptive (kappa 0.05)": lambda cp=cp, yd=yd, c0=c0: ek.solve(
                cp, yd, c0, kappa=0.05, step=ek.AdaptiveStep(h0=1.0)),
            "endoik MinNorm(ref=c0), adaptive": lambda cp=cp, yd=yd, c0=c0: ek.solve(
                cp, yd, c0, objective=ek.MinNorm(ref=c0), step=ek.AdaptiveStep(h0=1.0)),
        }
        t0 = time.perf_counter()
        nlp = CasadiNLP(pr, cons, ref=c0)
        build = time.perf_counter() - t0
        c_ip = None
        for name, fn in solvers.items():
            fn()  # warm-up: kernels compiled and cached
            dt, res = median_time(fn, repeats)
            mo = TrueMotion(pr, res.c)
            rows.append({"problem": case["name"], "solver": name, "status": str(res.status),
                         "time_s": dt, "iterations": res.iterations,
                         "viol": max_violation(pr, cons, mo),
                         "err": float(np.linalg.norm(mo.y_T - np.array(yd))),
                         "objective": float((res.c - c0) @ (res.c - c0)),
                         "binding": list(getattr(res, "binding", ()))})
            if name.startswith("endoik MinNorm"):
                c_mn = res.c
        nlp.solve(yd, c0)  # warm-up
        dt, (c_ip, info) = median_time(lambda nlp=nlp, yd=yd, c0=c0: nlp.solve(yd, c0), repeats)
        mo = TrueMotion(pr, c_ip)
        rows.append({"problem": case["name"], "solver": f"CasADi + IPOPT (build {build:.2f} s)",
                     "status": info["status"], "time_s": dt, "iterations": info["iterations"],
                     "viol": max_violation(pr, cons, mo),
                     "err": float(np.linalg.norm(mo.y_T - np.array(yd))),
                     "objective": float((c_ip - c0) @ (c_ip - c0)),
                     "binding": [], "distance_to_minnorm": float(np.max(np.abs(c_ip - c_mn)))})
    return {"rows": rows, "repeats": repeats, "machine": platform.platform(),
            "python": sys.version.split()[0]}


def table(rows: list[dict[str, Any]]) -> str:
    header = ["problem", "solver", "status", "time [ms]", "iter", "viol (fine grid)",
              "error of y(T)", "objective", "max dist. to MinNorm"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        dist = r.get("distance_to_minnorm")
        lines.append("| " + " | ".join([
            r["problem"], r["solver"], r["status"], f"{1e3 * r['time_s']:.1f}",
            str(r["iterations"]), f"{r['viol']:.2e}", f"{r['err']:.1e}",
            f"{r['objective']:.4f}", "" if dist is None else f"{dist:.1e}"]) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = run(args.repeats)
    print(table(out["rows"]))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_constraints.json").write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
