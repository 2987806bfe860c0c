"""The 3R arm, one ``ek.solve`` per target: the small-solve layer's cost per call.

Run with a tree's sources first on the path, e.g. ``PYTHONPATH=src python
benchmarks/bench_small_solve.py new``; prints the smallest and the median of five passes over
200 targets (``time.process_time``) and the mean iterations. Run two trees by turns to
compare them (see docs/benchmarks.md).

With ``--peer`` it times the 3R arm of Table 2 (``benchmarks/bench.py``: 1000 random
reachable targets, seed 1, SRI kappa 0.5, h = 1, tol 1e-10 from c0 = 0.1) beside the
Robotics Toolbox's C++ ``ets.ik_LM`` in both orders (:func:`orders.compare`: back to back
either way, interleaved target by target and in blocks of 10) and prints each order's
medians and the ratio in the less favourable order.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import endoik as ek
from endoik.models import planar_arm

sys.path.insert(0, str(Path(__file__).parent))
from orders import Orders, compare

#: The 3R arm's settings of Table 2.
ARM_OPTIONS: dict[str, Any] = {"kappa": 0.5, "h": 1.0, "tol": 1e-10, "max_iter": 1000}
#: Robotics Toolbox's ``tol`` bounds ``0.5 e' W e`` (a squared error): ||e|| < 1e-10.
RTB_TOL = 5e-21


def arm_targets(P: int, seed: int) -> tuple[ek.Problem, np.ndarray, np.ndarray]:
    """The 3R arm (unit links), ``P`` random joint vectors and their points."""
    pr = ek.Problem(planar_arm([1, 1, 1]))
    rng = np.random.default_rng(seed)
    X = rng.uniform(-math.pi, math.pi, (P, 3))
    return pr, X, np.array([pr.kinematics(x) for x in X])


def rtb_arm(c0: np.ndarray, Y: np.ndarray) -> tuple[Callable[[np.ndarray], Any], list]:
    """RTB's C++ ``ets.ik_LM`` on the 3R arm (Wampler damping, k = 1e-3, position only) and
    the 4x4 poses of the points ``Y``; raises ImportError without roboticstoolbox-python."""
    import roboticstoolbox as rtb

    E = rtb.ET
    ets = E.Rz() * E.tx(1.0) * E.Rz() * E.tx(1.0) * E.Rz() * E.tx(1.0)
    mask = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    poses = []
    for y in Y:
        T = np.eye(4)
        T[:2, 3] = y
        poses.append(T)

    def one(T: np.ndarray) -> Any:
        return ets.ik_LM(T, q0=c0, ilimit=1000, slimit=1, tol=RTB_TOL, mask=mask, k=1e-3,
                         method="wampler")

    return one, poses


def arm_orders(P: int = 1000, seed: int = 1) -> Orders:
    """endoik's ``solve`` and RTB's ``ik_LM`` on the 3R arm, per call, in both orders."""
    pr, _X, Y = arm_targets(P, seed)
    c0 = np.full(3, 0.1)
    rtb_one, poses = rtb_arm(c0, Y)
    return compare({"endoik": lambda y: ek.solve(pr, y, c0, **ARM_OPTIONS), "RTB": rtb_one},
                   {"endoik": list(Y), "RTB": poses})


def passes(label: str) -> None:
    """Five passes of 200 solves (h = 0.5), the smallest and the median per solve."""
    pr = ek.Problem(planar_arm([1, 1, 1]))
    rng = np.random.default_rng(0)
    targets = [pr.kinematics(rng.uniform(-1, 1, 3)) for _ in range(200)]
    for t in targets[:20]:  # compile and warm
        ek.solve(pr, t, kappa=0.5, h=0.5)
    times = []
    for _ in range(5):
        t0 = time.process_time()
        for t in targets:
            ek.solve(pr, t, kappa=0.5, h=0.5)
        times.append((time.process_time() - t0) / len(targets) * 1e6)
    its = np.mean([ek.solve(pr, t, kappa=0.5, h=0.5).iterations for t in targets])
    print(f"{label}: {min(times):.1f} us per solve (smallest of 5), median "
          f"{sorted(times)[2]:.1f}; mean iterations {its:.1f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("label", nargs="?", default="endoik", help="a name for the printed line")
    ap.add_argument("--peer", action="store_true", help="beside RTB's ik_LM in both orders")
    ap.add_argument("--targets", type=int, default=1000, help="targets with --peer [1000]")
    args = ap.parse_args(argv)
    if args.peer:
        try:
            orders = arm_orders(args.targets)
        except ImportError:
            print("--peer needs roboticstoolbox-python (pip install roboticstoolbox-python)")
            return 1
        print(orders.text(f"{args.label}: 3R arm, one solve per target, {args.targets} "
                          "targets"))
    else:
        passes(args.label)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
