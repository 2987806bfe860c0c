"""A campaign of solves judged against independent methods: is every status true?

Cases are drawn by ``numpy.random.default_rng(seed)`` on two models with closed forms:

* the planar 3R arm (unit links), with or without joint limits ``|x_i| <= 1.2``, targets
  reachable (``K(x)`` of joints within the limits) or not (beyond the reach 3), starts random
  or stretched (``(a, 1e-9, 0)``, a saddle of ``||e||^2`` toward targets inside the reach);
* the paper's chained form with the basis ``{1, sin t}``, ``T = 2 pi`` (Section 5.2), whose
  motion is ``K(lambda) = 2 pi (l1, l3, pi l1 l3 - l2 l3 + l1 l4)`` exactly.

Every strategy (SRI, pseudo-inverse, transpose; fixed and adaptive step) is drawn. A
``converged`` result is checked with the closed form (error within ``tol``, joints within their
limits); a ``stalled``, ``local_minimum`` or ``infeasible`` result is checked by SciPy's
bounded least squares (``least_squares(method="trf")`` on the closed form, within the limits):
from the returned ``c`` (the status is false when that reaches the target: the point is no
local minimum), from the same start and from 8 more (``infeasible`` is false when any of them
reaches it; for ``stalled`` and ``local_minimum``, which speak of the point this start led to,
those are counted: another path from the same start, or another start, reaches the target).

    python tools/status_campaign.py --solves 2000 --seed 0
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from typing import Any

import numpy as np
import sympy as sp
from scipy.optimize import least_squares

import endoik as ek
from endoik.models import chained_form, planar_arm

STRATEGIES = [("sri", "fixed"), ("sri", "adaptive"), ("pinv", "fixed"), ("pinv", "adaptive"),
              ("transpose", "fixed"), ("transpose", "adaptive")]
TOL = 1e-6


def arm_k(x: np.ndarray) -> np.ndarray:
    a = np.cumsum(x)
    return np.array([np.cos(a).sum(), np.sin(a).sum()])


def chained_k(c: np.ndarray) -> np.ndarray:
    l1, l2, l3, l4 = c
    return 2 * math.pi * np.array([l1, l3, math.pi * l1 * l3 - l2 * l3 + l1 * l4])


def reachable(k: Any, target: np.ndarray, starts: list[np.ndarray],
              bounds: tuple[float, float] | None) -> list[bool]:
    """Whether bounded least squares on the closed form reaches ``target`` from each start."""
    out = []
    for c0 in starts:
        lo, hi = bounds if bounds is not None else (-np.inf, np.inf)
        x0 = np.clip(c0, lo + 1e-12, hi - 1e-12) if bounds is not None else c0
        sol = least_squares(lambda c: k(c) - target, x0, bounds=(lo, hi), method="trf",
                            xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
        out.append(bool(np.linalg.norm(k(sol.x) - target) <= TOL))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--solves", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    arm = ek.Problem(planar_arm([1, 1, 1]))
    limited = ek.Problem(planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-1.2, 1.2)])
    t = sp.Symbol("t")
    chained = ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t,
                                                                 T=2 * sp.pi))
    counts: Counter[str] = Counter()
    false_rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    for i in range(args.solves):
        inverse, step = STRATEGIES[int(rng.integers(len(STRATEGIES)))]
        kind = ["arm", "arm-limits", "chained"][int(rng.integers(3))]
        bounds = None
        if kind == "chained":
            pr, k = chained, chained_k
            c0 = rng.normal(0.0, 0.5, size=4)
            target = chained_k(rng.normal(0.0, 0.5, size=4))
            reach = "reachable"
        else:
            pr, k = (arm, arm_k) if kind == "arm" else (limited, arm_k)
            if kind == "arm-limits":
                bounds = (-1.2, 1.2)
            u = rng.random()
            if u < 0.2:  # beyond the reach 3
                ang = rng.uniform(-math.pi, math.pi)
                target = rng.uniform(3.2, 5.0) * np.array([math.cos(ang), math.sin(ang)])
                reach = "unreachable"
            else:
                lim = 1.2 if kind == "arm-limits" else math.pi
                target = arm_k(rng.uniform(-lim, lim, size=3))
                reach = "reachable"
            if rng.random() < 0.25:
                c0 = np.array([rng.uniform(-1.0, 1.0), 1e-9, 0.0])
            else:
                lim = 1.2 if kind == "arm-limits" else math.pi
                c0 = rng.uniform(-lim, lim, size=3)
        res = ek.solve(pr, target, c0, inverse=inverse, step=step, tol=TOL, max_iter=20_000)
        status = str(res.status)
        counts[f"{kind} {reach} {status}"] += 1
        counts[status] += 1
        wrong = ""
        if res.converged:
            err = float(np.linalg.norm(k(res.c) - target))
            inside = bounds is None or bool(np.all(np.abs(res.c) <= 1.2 + 1e-12))
            if not (err <= TOL and inside):
                wrong = f"converged_wrong (error {err:.3g}, inside {inside})"
        elif status in ("stalled", "local_minimum", "infeasible"):
            others = [rng.uniform(-1.2, 1.2, size=c0.size) if bounds else
                      rng.normal(0.0, 1.0, size=c0.size) for _ in range(8)]
            at_point, same, *elsewhere = reachable(k, target, [res.c, c0, *others], bounds)
            if at_point:  # a descent from the point itself reaches: it is no local minimum
                wrong = f"{status}_not_a_local_minimum"
            elif status == "infeasible" and (same or any(elsewhere)):
                wrong = "infeasible_false"
            if same:
                counts[f"{status} reached_from_same_start_by_least_squares"] += 1
            elif any(elsewhere):
                counts[f"{status} reached_from_another_start"] += 1
        if wrong:
            counts[wrong] += 1
            false_rows.append({"case": i, "kind": kind, "target": target.tolist(),
                               "c0": c0.tolist(), "inverse": inverse, "step": step,
                               "status": status, "why": wrong, "message": res.message})
    summary = {"solves": args.solves, "seed": args.seed,
               "seconds": round(time.perf_counter() - t0, 1), "counts": dict(sorted(
                   counts.items())), "false": false_rows}
    print(json.dumps({k: v for k, v in summary.items() if k != "false"}, indent=1))
    for row in false_rows[:20]:
        print(row)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(summary, fh, indent=1)


if __name__ == "__main__":
    main()
