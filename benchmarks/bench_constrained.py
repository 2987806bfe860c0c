"""Constrained solves on the compiled path beside their references, CPU time, two orders.

The 3R arm with ``|x_i| <= 1.2`` (endoik's constrained solve, SRI(0.05), adaptive step h0 = 1,
beside a 20-line NumPy clamped damped-least-squares loop and CasADi + IPOPT with the bounds)
and TIAGo (``ek.Problem(tiago, T=2.0)``: the URDF's joint limits on the driven joints along the
motion and its velocity limits on the controls; SRI(1e-3), adaptive step h0 = h_max = 1, tol
1e-6, 200 iterations, as ``examples/tiago.py``) beside the same solve without constraints and
beside CasADi + IPOPT with the same bounds at the check grid's samples (:func:`bounded_ipopt`).
The arm's pairs are timed back to back (all targets of one solver, then the other's) and
interleaved (blocks of ``--block`` targets alternating), ``time.process_time`` per solve, the
median; TIAGo's solvers in every order of :func:`orders.compare`.

Run ``python benchmarks/bench_constrained.py [--targets 20] [--block 5] [--skip-ipopt]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import endoik as ek
from endoik.models import planar_arm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

Solver = Callable[[np.ndarray], bool]


def clamped_dls(target: np.ndarray, lo: float = -1.2, hi: float = 1.2, kappa: float = 0.05,
                tol: float = 1e-6, max_iter: int = 500) -> tuple[np.ndarray, bool]:
    """Damped least squares on the 3R arm, each iterate clamped into the limits."""
    x = np.full(3, 0.1)
    for _ in range(max_iter):
        a = np.cumsum(x)
        y = np.array([np.cos(a).sum(), np.sin(a).sum()])
        e = y - target
        if np.linalg.norm(e) <= tol:
            return x, True
        s, c = np.sin(a), np.cos(a)
        J = np.array([[-s[k:].sum() for k in range(3)], [c[k:].sum() for k in range(3)]])
        dx = J.T @ np.linalg.solve(J @ J.T + kappa * np.eye(2), e)
        x = np.clip(x - dx, lo, hi)
    return x, False


def timed(solver: Solver, targets: list[np.ndarray]) -> tuple[list[float], int]:
    times, ok = [], 0
    for t in targets:
        t0 = time.process_time()
        ok += bool(solver(t))
        times.append(time.process_time() - t0)
    return times, ok


def both_orders(a: Solver, b: Solver, targets: list[np.ndarray], block: int
                ) -> dict[str, Any]:
    """Medians (ms) and successes of ``a`` and ``b``, back to back and interleaved."""
    ta, oa = timed(a, targets)
    tb, ob = timed(b, targets)
    ia: list[float] = []
    ib: list[float] = []
    for k in range(0, len(targets), block):
        ia += timed(a, targets[k:k + block])[0]
        ib += timed(b, targets[k:k + block])[0]
    med = statistics.median
    return {"back_to_back": (1e3 * med(ta), 1e3 * med(tb)),
            "interleaved": (1e3 * med(ia), 1e3 * med(ib)), "success": (oa, ob)}


def arm(n: int, block: int, skip_ipopt: bool = False) -> None:
    pr = ek.Problem(planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-1.2, 1.2)])
    rng = np.random.default_rng(0)
    targets = []
    for _ in range(n):
        a = np.cumsum(rng.uniform(-1.5, 1.5, 3))
        targets.append(np.array([np.cos(a).sum(), np.sin(a).sum()]))
    c0 = np.full(3, 0.1)

    def endo(t: np.ndarray) -> bool:
        return ek.solve(pr, t, c0, kappa=0.05, step=ek.AdaptiveStep(h0=1.0),
                        max_iter=500).status == ek.Status.CONVERGED

    def dls(t: np.ndarray) -> bool:
        return clamped_dls(t)[1]

    endo(targets[0])
    out = both_orders(endo, dls, targets, block)
    report("3R arm |x| <= 1.2: endoik constrained vs NumPy clamped DLS", out)
    if skip_ipopt:
        return
    try:
        from nlp_peer import CasadiNLP
        nlp = CasadiNLP(pr._unconstrained(), [ek.JointLimits(-1.2, 1.2)], ref=c0)

        def ipopt(t: np.ndarray) -> bool:
            return nlp.solve(t, c0)[1]["status"] == "Solve_Succeeded"
        ipopt(targets[0])
        report("3R arm |x| <= 1.2: endoik constrained vs CasADi + IPOPT",
               both_orders(endo, ipopt, targets, block))
    except ImportError as exc:
        print(f"IPOPT skipped: {exc}")


def tiago(n: int, block: int, skip_ipopt: bool = False) -> None:
    pr = ek.Problem(ek.models.get("tiago"), T=2.0)
    free = pr._unconstrained()
    c0 = pr.default_start()
    rng = np.random.default_rng(3)
    targets = [pr.kinematics(c0 + 0.5 * rng.standard_normal(pr.s)) for _ in range(n)]
    kw: dict[str, Any] = dict(inverse=ek.SRI(1e-3), step=ek.AdaptiveStep(h0=1.0, h_max=1.0),
                              tol=1e-6, max_iter=200)

    def con(t: np.ndarray) -> ek.ConstrainedResult:
        return ek.solve(pr, t, c0, **kw)

    def unc(t: np.ndarray) -> ek.Result:
        return ek.solve(free, t, c0, **kw)

    from orders import compare

    solvers: dict[str, Callable[[np.ndarray], Any]] = {"constrained": con,
                                                       "unconstrained": unc}
    try:
        if not skip_ipopt:
            solvers["IPOPT bounded"] = bounded_ipopt(pr, c0)
    except ImportError as exc:
        print(f"IPOPT skipped: {exc}")
    cmp = compare(solvers, {name: targets for name in solvers}, blocks=(1, block))
    print(cmp.text("TIAGo with its limits: endoik constrained vs unconstrained vs "
                   "CasADi + IPOPT with the same bounds (CPU us per solve)"))
    out = cmp.outputs
    print("  converged (endoik):", sum(r.status == ek.Status.CONVERGED
                                       for r in out["constrained"]), "/", n,
          " local minimum:", sum(r.status == ek.Status.LOCAL_MINIMUM
                                 for r in out["constrained"]),
          " unconstrained converged:", sum(r.status == ek.Status.CONVERGED
                                           for r in out["unconstrained"]), "/", n)
    if "IPOPT bounded" in out:
        ok = [r for r in out["IPOPT bounded"] if r["success"]]
        print("  IPOPT Solve_Succeeded:", len(ok), "/", n, " largest |K(c) - y_d| of those:",
              f"{max((r['miss'] for r in ok), default=float('nan')):.2e}",
              " largest bound violation on its grid:",
              f"{max((r['viol'] for r in ok), default=float('nan')):.2e}")


def bounded_ipopt(pr: ek.Problem, c0: np.ndarray) -> Callable[[np.ndarray], dict[str, Any]]:
    """CasADi + IPOPT on TIAGo's pose problem (``bench_robots.ipopt_solver``'s NLP: ``min ||c -
    c0||^2`` s.t. the position and Gibbs-vector residual) with the same bounds as endoik's:
    the velocity bounds on ``u_i(t) = P(t) lambda_i`` and the joint limits on the driven
    joints ``q_a(t) = q_a(0) + G_a int_0^t u`` (RK4 on the grid ten times finer, which for a
    constant row of ``G`` is Simpson's rule), both at the 2,001 samples of endoik's check
    grid; linear rows in ``c``, with CasADi's exact derivatives. The target is the raw
    12-vector (position, rotation row-major). Raises ImportError without CasADi."""
    import casadi as ca
    import sympy as sp
    from bench_robots import casadi_map

    from endoik.constraints import resolve

    c, y, _ = casadi_map(pr)
    model, b, m = pr.model, pr.b, pr.m
    fine = 10 * pr.steps
    ts = np.linspace(0.0, pr.T, fine + 1)
    P = pr.basis.values(ts)
    h = ts[1] - ts[0]
    simpson = h / 6.0 * (P[:-1] + 4.0 * pr.basis.values(ts[:-1] + 0.5 * h) + P[1:])
    Sq = np.vstack([np.zeros((1, b)), np.cumsum(simpson, axis=0)])
    G = sp.Matrix(model.G).subs(model.params)
    cons = resolve(list(pr.constraints), model)
    rows: list[Any] = []
    lo: list[np.ndarray] = []
    hi: list[np.ndarray] = []
    lam = [c[i * b:(i + 1) * b] for i in range(m)]
    for cn in cons:
        if isinstance(cn, ek.ControlBounds):
            for i in range(m):
                rows.append(ca.mtimes(ca.DM(P), lam[i]))
                lo.append(np.full(ts.size, np.broadcast_to(cn.lower, (m,))[i]))
                hi.append(np.full(ts.size, np.broadcast_to(cn.upper, (m,))[i]))
    names = [str(q) for q in model.q]
    for joint, (lower, upper) in model.limits.items():
        a = names.index(joint)
        Ga = np.array([float(G[a, i]) for i in range(m)])
        rows.append(pr.q0[a] + sum(Ga[i] * ca.mtimes(ca.DM(Sq), lam[i])
                                   for i in range(m) if Ga[i] != 0.0))
        lo.append(np.full(ts.size, lower))
        hi.append(np.full(ts.size, upper))
    pd = ca.SX.sym("pd", 12)
    R = ca.reshape(y[3:12], 3, 3).T
    Rd = ca.reshape(pd[3:12], 3, 3).T
    M = Rd.T @ R
    S = M - M.T
    g = ca.vertcat(y[0:3] - pd[0:3],
                   ca.vertcat(S[2, 1], S[0, 2], S[1, 0]) / (1.0 + ca.trace(M)), *rows)
    lbg = np.concatenate([np.zeros(6), *lo])
    ubg = np.concatenate([np.zeros(6), *hi])
    nlp = {"x": c, "p": pd, "f": ca.sumsqr(c - ca.DM(c0)), "g": g}
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12,
                                           "constr_viol_tol": 1e-10, "max_iter": 500}}
    solver = ca.nlpsol("tiago_bounded", "ipopt", nlp, opts)
    K = ca.Function("K", [c], [y])
    Gf = ca.Function("g", [c], [ca.vertcat(*rows)])
    for cc in (c0, c0 + 0.3 * np.random.default_rng(1).standard_normal(pr.s)):
        gap = float(np.max(np.abs(np.asarray(K(cc)).ravel() - pr.kinematics(cc))))
        assert gap < 1e-9, f"CasADi's K(c) differs from endoik's by {gap:.2e}"

    def run(target: np.ndarray) -> dict[str, Any]:
        sol = solver(x0=c0, p=target, lbg=lbg, ubg=ubg)
        cs = np.asarray(sol["x"]).ravel()
        gv = np.asarray(Gf(cs)).ravel()
        return {"c": cs, "success": bool(solver.stats()["success"]),
                "miss": float(np.max(np.abs(np.asarray(K(cs)).ravel() - target))),
                "viol": float(max(np.max(gv - ubg[6:]), np.max(lbg[6:] - gv)))}

    return run


def report(name: str, out: dict[str, Any]) -> None:
    print(f"{name}  (load {os.getloadavg()[0]:.2f})")
    for key in ("back_to_back", "interleaved"):
        a, b = out[key]
        print(f"  {key:13s} {a:8.3f} ms  {b:8.3f} ms  ratio {a / b:6.2f}")
    print(f"  success       {out['success'][0]} / {out['success'][1]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--block", type=int, default=5)
    ap.add_argument("--skip-tiago", action="store_true")
    ap.add_argument("--skip-arm", action="store_true")
    ap.add_argument("--skip-ipopt", action="store_true",
                    help="time endoik's solves and the NumPy loop only")
    args = ap.parse_args(argv)
    if not args.skip_arm:
        arm(args.targets, args.block, args.skip_ipopt)
    if not args.skip_tiago:
        tiago(args.targets, args.block, args.skip_ipopt)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
