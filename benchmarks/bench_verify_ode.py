"""The cost of the error-controlled integration behind ``converged`` beside a solve.

Run with a tree's sources first on the path, e.g. ``PYTHONPATH=src python
benchmarks/bench_verify_ode.py``: for the paper's three problems, TIAGo's pose task and a
``solve_many`` of 1000 targets it prints the CPU time (``time.process_time``, medians of five
after a warm-up) of the solve as it is, of the same solve with the integration switched off,
and of the integration alone at the solve's ``c`` (as the verification runs it, from the
grid's error), with the load average.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import sympy as sp

import endoik as ek
import endoik.solver.batch as batch
import endoik.solver.verify as verify
from endoik.models import chained_form, get, start_configuration


def _cpu(fn: Callable[[], Any], rep: int = 5) -> tuple[float, Any]:
    out = fn()  # warm: kernels compiled or loaded
    times = []
    for _ in range(rep):
        t0 = time.process_time()
        out = fn()
        times.append(time.process_time() - t0)
    return float(np.median(times)), out


def _off(problem: ek.Problem, C: Any, Y: Any, tol: float,
         grid: Any = None) -> tuple[Any, Any, Any]:
    n = np.atleast_2d(C).shape[0]
    return np.zeros(n), np.zeros(n), np.zeros((n, problem.dim))


def _row(label: str, solve: Callable[[], Any], check: Callable[[Any], Any]) -> None:
    on, res = _cpu(solve)
    real = verify.integrated
    verify.integrated = batch.integrated = _off
    try:
        off, _res = _cpu(solve)
    finally:
        verify.integrated = batch.integrated = real
    alone, _out = _cpu(lambda: check(res))
    print(f"{label:34s} solve {on * 1e3:9.2f} ms | without the integration {off * 1e3:9.2f} ms"
          f" | integration alone {alone * 1e3:8.3f} ms ({alone / max(off, 1e-12):.1%} of the "
          f"solve without it)")


def main() -> None:
    t = sp.Symbol("t")
    chained = ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t,
                                                                  T=2 * sp.pi))
    for k, target in enumerate([(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)]):
        _row(f"paper problem {k + 1}",
             lambda target=target: ek.solve(chained, target, (0.1,) * 4, kappa=0.5, h=0.1),
             lambda r: verify.integrated(chained, r.c[None, :], r.target[None, :], 1e-6,
                                         np.array([r.final_error])))
    tiago = ek.Problem(get("tiago"), ek.Basis.fourier(1, T=2.0), steps=100)
    pose = np.array([[1.0, 0, 0, 1.2], [0, 1.0, 0, 0.6], [0, 0, 1.0, 0.8], [0, 0, 0, 1.0]])
    c0 = start_configuration(tiago)
    _row("TIAGo pose (SRI 1e-3, adaptive)",
         lambda: ek.solve(tiago, pose, c0, inverse=ek.SRI(1e-3),
                          step=ek.AdaptiveStep(h0=1.0, h_max=1.0)),
         lambda r: verify.integrated(tiago, r.c[None, :], r.target[None, :], 1e-6,
                                     np.array([r.final_error])))
    uni = ek.Problem(get("unicycle-2r"), ek.Basis.fourier(1, T=1.0), steps=50)
    rng = np.random.default_rng(0)
    targets = np.array([uni.kinematics(rng.normal(scale=0.5, size=uni.s))
                        for _ in range(1000)])
    _row("solve_many, unicycle-2r, 1000",
         lambda: ek.solve_many(uni, targets),
         lambda r: verify.integrated(uni, r.c, targets, 1e-6, r.final_error))
    many = ek.solve_many(uni, targets)
    print(f"  ({int(np.sum(many.status == 'converged'))} of 1000 converged)")
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
