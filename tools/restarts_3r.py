"""The 3R arm with |x_i| <= 1.2: how many of 100 targets reachable within the limits are
reached, without and with ``restarts`` (docs/constraints.md).

Targets are ``K(x)`` of joints ``x`` drawn uniformly in [-1.2, 1.2]^3 by
``numpy.random.default_rng(seed)``; each solve starts at the default start. A result counts as
reached when it is ``converged``, its joints are within the limits and its ``K(c)`` (closed
form) is within ``tol`` of the target.

    python tools/restarts_3r.py [--seed 1] [--targets 100] [--restarts 8]
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np

import endoik as ek
from endoik.models import planar_arm


def reach(x: np.ndarray) -> np.ndarray:
    a = np.cumsum(x)
    return np.array([np.cos(a).sum(), np.sin(a).sum()])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--targets", type=int, default=100)
    ap.add_argument("--restarts", type=int, default=8)
    args = ap.parse_args()
    pr = ek.Problem(planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-1.2, 1.2)])
    xs = np.random.default_rng(args.seed).uniform(-1.2, 1.2, size=(args.targets, 3))
    for restarts in (0, args.restarts):
        for name, step in (("kappa 0.5, h 0.1", {"kappa": 0.5, "h": 0.1}),
                           ("adaptive", {"step": "adaptive"})):
            counts: Counter[str] = Counter()
            reached = 0
            for x in xs:
                yd = reach(x)
                res = ek.solve(pr, yd, restarts=restarts, **step)
                counts[str(res.status)] += 1
                reached += bool(res.converged and np.all(np.abs(res.c) <= 1.2 + 1e-12)
                                and np.linalg.norm(reach(res.c) - yd) <= 1e-6)
            print(f"restarts={restarts:2d} {name:17s} reached {reached}/{len(xs)}  "
                  f"{dict(counts)}")


if __name__ == "__main__":
    main()
