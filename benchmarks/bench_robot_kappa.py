"""The SRI's kappa (13) for robots: success, iterations and CPU per solve over random targets.

Each robot is solved with its defaults (``ek.Problem(model)``: the arm driven from its start
state, its joint limits, rest to rest, timed to its speed limits) and only the inverse
changed: ``SRI(kappa)`` for each kappa given. The targets are the poses at T of random
configurations (control coefficients normal with standard deviation ``--scale`` about the
documented start, static joints uniform within their limits), seeded, the same for every
kappa; the unreachable targets are five of them lifted to 2.5 m, above any reach. CPU is
``time.process_time`` per solve, kernels warm (one solve made before timing).

Run: python benchmarks/bench_robot_kappa.py [--robots tiago ur5-car tiago-static]
[--kappa 0.5 1e-3] [--targets 20] [--scale 0.3] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from typing import Any

import numpy as np

import endoik as ek


def robot(name: str) -> ek.Model:
    """The robot ``name`` (``tiago-static``: TIAGo with the paper's constant joints)."""
    if name == "tiago-static":
        return ek.models.get("tiago", arm="static")
    return ek.models.get(name)


def targets(pr: ek.Problem, count: int, scale: float, seed: int = 0) -> list[np.ndarray]:
    """``count`` poses at T of random configurations about the documented start."""
    rng = np.random.default_rng(seed)
    c0 = ek.models.start_configuration(pr)
    mb = pr.m * pr.b
    out = []
    for _ in range(count):
        c = c0.copy()
        c[:mb] += scale * rng.standard_normal(mb)
        for j, sym in enumerate(pr.model.x):
            lo, hi = pr.model.limits[str(sym)]
            d = 0.05 * (hi - lo)
            c[mb + j] = rng.uniform(lo + d, hi - d)
        out.append(pr.pose(c))
    return out


def campaign(name: str, kappas: list[float], count: int, scale: float) -> dict[str, Any]:
    """Every kappa over the same targets of robot ``name``."""
    pr = ek.Problem(robot(name))
    tgs = targets(pr, count, scale)
    unreachable = []
    for tg in tgs[:5]:
        up = tg.copy()
        up[2, 3] = 2.5
        unreachable.append(up)
    ek.solve(pr, tgs[0], inverse=ek.SRI(kappas[0]))  # kernels compiled before timing
    rows: dict[str, Any] = {}
    for kappa in kappas:
        for label, group in (("reachable", tgs), ("unreachable", unreachable)):
            statuses, iters, cpu = [], [], []
            for tg in group:
                t0 = time.process_time()
                res = ek.solve(pr, tg, inverse=ek.SRI(kappa))
                cpu.append(time.process_time() - t0)
                statuses.append(res.status.value)
                iters.append(res.iterations)
            rows[f"{kappa:g} {label}"] = {
                "statuses": statuses, "converged": statuses.count("converged"),
                "iterations_median": float(np.median(iters)), "iterations_max": max(iters),
                "cpu_median_s": float(np.median(cpu)), "cpu_mean_s": float(np.mean(cpu)),
                "load": os.getloadavg()[0]}
            r = rows[f"{kappa:g} {label}"]
            print(f"{name:12s} kappa {kappa:<7g} {label:11s} converged {r['converged']:2d}/"
                  f"{len(group)}  iterations median {r['iterations_median']:6.0f} max "
                  f"{r['iterations_max']:5d}  CPU median {r['cpu_median_s'] * 1e3:7.1f} ms "
                  f"mean {r['cpu_mean_s'] * 1e3:8.1f} ms  load {r['load']:.1f}", flush=True)
    return {"robot": name, "s": pr.s, "scale": scale, "rows": rows}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="*", default=["tiago", "ur5-car", "tiago-static"])
    ap.add_argument("--kappa", type=float, nargs="*", default=[0.5, 1e-2, 1e-3, 1e-4])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--scale", type=float, default=0.3)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    results = [campaign(n, args.kappa, args.targets, args.scale) for n in args.robots]
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
