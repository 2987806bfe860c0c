"""The 3R arm, one ``ek.solve`` per target: the small-solve layer's cost per call.

Run with a tree's sources first on the path, e.g. ``PYTHONPATH=src python
benchmarks/bench_small_solve.py new``; prints the smallest and the median of five passes over
200 targets (``time.process_time``) and the mean iterations. Run two trees by turns to
compare them (see docs/benchmarks.md).
"""

from __future__ import annotations

import sys
import time

import numpy as np

import endoik as ek
from endoik.models import planar_arm


def main(label: str) -> None:
    pr = ek.Problem(planar_arm([1, 1, 1]))
    rng = np.random.default_rng(0)
    targets = [pr.kinematics(rng.uniform(-1, 1, 3)) for _ in range(200)]
    for t in targets[:20]:  # compile and warm
        ek.solve(pr, t, kappa=0.5, h=0.5)
    passes = []
    for _ in range(5):
        t0 = time.process_time()
        for t in targets:
            ek.solve(pr, t, kappa=0.5, h=0.5)
        passes.append((time.process_time() - t0) / len(targets) * 1e6)
    its = np.mean([ek.solve(pr, t, kappa=0.5, h=0.5).iterations for t in targets])
    print(f"{label}: {min(passes):.1f} us per solve (smallest of 5), median "
          f"{sorted(passes)[2]:.1f}; mean iterations {its:.1f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "endoik")
