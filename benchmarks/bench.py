"""endoik benchmarks: the paper's problems, a 3R arm, a mobile manipulator, scaling, cold start.

Run ``python benchmarks/bench.py --out bench-out`` (``make bench``). It prints five tables and
writes ``bench-out/bench.json``. Peers (SciPy, CasADi, Robotics Toolbox) solve the same
problems to the same tolerance; a missing optional peer is skipped with a line saying so.
Times are medians over repeats; ``ratio`` is a peer's median time over endoik's (fixed h).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

import endoik as ek
from endoik.models import chained_form, planar_arm, unicycle_2r

TOL = 1e-6
KAPPA = 0.5
H = 0.1
PAPER_TARGETS = [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)]
LAMBDA0 = np.full(4, 0.1)


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall time of ``fn()`` over ``repeats`` calls, and the last result."""
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def table(title: str, header: list[str], rows: list[list[Any]]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.3e}"
        return str(v)

    cells = [[fmt(v) for v in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    lines = [f"\n{title}", "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths,
                                                                    strict=True)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"
              for r in cells]
    text = "\n".join(lines)
    print(text, flush=True)
    return text


def paper_problem(steps: int = 200) -> ek.Problem:
    t = sp.Symbol("t")
    return ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi),
                      steps=steps)


def sri_step(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Direction of eq. (13) with M = I: ``J' (kappa I + J J')^-1 e``."""
    return J.T @ np.linalg.solve(KAPPA * np.eye(J.shape[0]) + J @ J.T, e)


# --- peers for the chained form ------------------------------------------------------------
def scipy_ivp_solver(pr: ek.Problem) -> Callable[[np.ndarray], tuple[int, float]]:
    """Iteration (17), the Jacobian from SciPy ``solve_ivp`` on the variational equations (6)."""
    model = pr.model
    args = [*model.q, *model.u]
    f = sp.lambdify(args, model.f, "numpy")
    A = sp.lambdify(args, model.A, "numpy")
    G = sp.lambdify(args, model.G, "numpy")
    n, m, b = pr.n, pr.m, pr.b
    basis = pr.basis
    assert basis is not None

    def integrate(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        def rhs(t: float, z: np.ndarray) -> np.ndarray:
            q, S = z[:n], z[n:].reshape(n, m * b)
            P = np.kron(np.eye(m), basis.values(np.array([t]))[0][None, :])
            u = P @ lam
            vals = (*q, *u)
            dq = np.asarray(f(*vals), float).ravel()
            dS = np.asarray(A(*vals), float) @ S + np.asarray(G(*vals), float) @ P
            return np.concatenate([dq, dS.ravel()])

        z0 = np.concatenate([pr.q0, np.zeros(n * m * b)])
        sol = solve_ivp(rhs, (0.0, pr.T), z0, method="RK45", rtol=1e-10, atol=1e-12)
        z = sol.y[:, -1]
        return z[:n], z[n:].reshape(n, m * b)

    def run(target: np.ndarray) -> tuple[int, float]:
        c = LAMBDA0.copy()
        for it in range(10_000):
            y, J = integrate(c)  # the chained form's output is y = q, so C = I
            e = y - target
            err = float(np.linalg.norm(e))
            if err <= TOL:
                return it, err
            c = c - H * sri_step(J, e)
        return 10_000, err

    return run


def casadi_map(pr: ek.Problem) -> tuple[Any, Any, float]:
    """The chained form's RK4 map (same grid and stages as endoik's) as a CasADi SX graph:
    the symbol lambda, the end point q(T), and the build time in seconds."""
    import casadi as ca

    t0 = time.perf_counter()
    lam = ca.SX.sym("lam", 4)
    q = ca.SX(np.zeros(3))
    ht = pr.ht

    def f(qq: Any, tab: np.ndarray, k: int) -> Any:
        u1 = lam[0] * tab[k, 0] + lam[1] * tab[k, 1]
        u2 = lam[2] * tab[k, 0] + lam[3] * tab[k, 1]
        return ca.vertcat(u1, u2, u1 * qq[1])

    for k in range(pr.steps):
        k1 = f(q, pr.tab1, k)
        k2 = f(q + 0.5 * ht * k1, pr.tab2, k)
        k3 = f(q + 0.5 * ht * k2, pr.tab2, k)
        k4 = f(q + ht * k3, pr.tab4, k)
        q = q + ht / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return lam, q, time.perf_counter() - t0


def casadi_solver(pr: ek.Problem) -> tuple[Callable[[np.ndarray], tuple[int, float]], float]:
    """Iteration (17) in a Python loop over a CasADi SX function of the RK4 map and its
    Jacobian."""
    import casadi as ca

    t0 = time.perf_counter()
    lam, q, _ = casadi_map(pr)
    F = ca.Function("KJ", [lam], [q, ca.jacobian(q, lam)])
    build = time.perf_counter() - t0

    def run(target: np.ndarray) -> tuple[int, float]:
        c = LAMBDA0.copy()
        for it in range(10_000):
            y, J = F(c)
            e = np.asarray(y).ravel() - target
            err = float(np.linalg.norm(e))
            if err <= TOL:
                return it, err
            c = c - H * sri_step(np.asarray(J), e)
        return 10_000, err

    return run, build


def ipopt_solver(pr: ek.Problem) -> tuple[Callable[[np.ndarray], tuple[int, float]], float]:
    """CasADi + IPOPT on the inverse kinematics NLP ``min ||lambda - lambda0||^2`` subject to
    ``K(lambda) = y_d``, with the same SX graph of the RK4 map (exact derivatives by CasADi);
    the target enters as a parameter, so one solver object serves every problem."""
    import casadi as ca

    t0 = time.perf_counter()
    lam, q, _ = casadi_map(pr)
    yd = ca.SX.sym("yd", 3)
    nlp = {"x": lam, "p": yd, "f": ca.sumsqr(lam - LAMBDA0), "g": q - yd}
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-10,
                                           "constr_viol_tol": 1e-8}}
    S = ca.nlpsol("ik", "ipopt", nlp, opts)
    build = time.perf_counter() - t0

    def run(target: np.ndarray) -> tuple[int, float]:
        sol = S(x0=LAMBDA0, p=target, lbg=0, ubg=0)
        c = np.asarray(sol["x"]).ravel()
        return int(S.stats()["iter_count"]), float(np.linalg.norm(pr.kinematics(c) - target))

    return run, build


def lm_solver(pr: ek.Problem, c0: np.ndarray) -> Callable[[np.ndarray], tuple[int, float]]:
    """SciPy ``least_squares(method="lm")`` on endoik's compiled K and J. MINPACK's LM needs
    at least as many residuals as unknowns, so ``K - y_d`` is padded with zero rows."""
    pad = max(0, pr.s - pr.r)

    def run(target: np.ndarray) -> tuple[int, float]:
        sol = least_squares(lambda c: np.concatenate([pr.kinematics(c) - target, np.zeros(pad)]),
                            c0, jac=lambda c: np.vstack([pr.jacobian(c), np.zeros((pad, pr.s))]),
                            method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
        lm_solver.last_x = sol.x  # type: ignore[attr-defined]
        return int(sol.njev), float(np.linalg.norm(pr.kinematics(sol.x) - target))

    return run


def bench_paper(rep: int, slow_rep: int) -> dict[str, Any]:
    pr = paper_problem()
    ek.solve(pr, PAPER_TARGETS[0], LAMBDA0)
    ek.solve(pr, PAPER_TARGETS[0], LAMBDA0, step="adaptive")
    peers: dict[str, Callable[[np.ndarray], tuple[int, float]]] = {}
    skipped: list[str] = []
    peers["scipy solve_ivp (same algorithm)"] = scipy_ivp_solver(pr)
    try:
        run, build = casadi_solver(pr)
        peers[f"casadi SX RK4 map + Python loop (build {build:.2f} s)"] = run
        run, build = ipopt_solver(pr)
        peers[f"casadi + IPOPT, min ||c - c0|| s.t. K = y_d (build {build:.2f} s)"] = run
    except ImportError:
        skipped.append("casadi not installed: CasADi peers skipped")
    peers["scipy least_squares LM (endoik map)"] = lm_solver(pr, LAMBDA0)
    rows, records = [], []
    for i, yd in enumerate(PAPER_TARGETS):
        target = np.array(yd)
        tf, rf = median_time(lambda t=target: ek.solve(pr, t, LAMBDA0, kappa=KAPPA, h=H,
                                                       tol=TOL), rep)
        ta, ra = median_time(lambda t=target: ek.solve(pr, t, LAMBDA0, kappa=KAPPA, h=H,
                                                       tol=TOL, step="adaptive"), rep)
        entries = [("endoik fixed h=0.1", tf, rf.iterations, rf.final_error),
                   ("endoik adaptive", ta, ra.iterations, ra.final_error)]
        for name, fn in peers.items():
            # the plain solve_ivp loop takes seconds: repeated on problem 3 (the issue-2 pair)
            reps = (slow_rep if i == 2 else 1) if "solve_ivp" in name else rep
            tp, (itp, errp) = median_time(lambda f=fn, t=target: f(t), reps)
            entries.append((name, tp, itp, errp))
        for name, t, it, err in entries:
            rows.append([f"problem {i + 1}", name, t * 1e3, it, err, t / tf])
            records.append({"problem": i + 1, "target": list(yd), "solver": name,
                            "time_s": t, "iterations": it, "final_error": err,
                            "ratio_to_endoik": t / tf})
    for line in skipped:
        print(line)
    text = table("Table 1. Paper's chained-form problems (200 RK4 steps, kappa 0.5, tol 1e-6)",
                 ["problem", "solver", "ms/solve", "iterations", "final error",
                  "ratio to endoik"], rows)
    return {"rows": records, "skipped": skipped, "text": text}


# --- 3R arm --------------------------------------------------------------------------------
def pink_solver(c0: np.ndarray, max_iter: int = 500) -> Callable[[np.ndarray], np.ndarray]:
    """pink's differential IK on a Pinocchio model of the planar 3R arm (unit links): a
    position-only ``FrameTask``, integrated with ``dt = 1`` (a damped Gauss-Newton step) until
    ``||e|| <= TOL``. Raises ImportError when pink, Pinocchio or daqp is missing."""
    import pink
    import pinocchio as pin
    import qpsolvers
    from pink.tasks import FrameTask

    if "daqp" not in qpsolvers.available_solvers:
        raise ImportError("daqp")
    model = pin.Model()
    parent = 0
    for i in range(3):
        placement = pin.SE3(np.eye(3), np.array([1.0 if i else 0.0, 0.0, 0.0]))
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"x{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3.Identity())
    model.addFrame(pin.Frame("ee", parent, pin.SE3(np.eye(3), np.array([1.0, 0.0, 0.0])),
                             pin.FrameType.OP_FRAME))
    data = model.createData()
    task = FrameTask("ee", position_cost=1.0, orientation_cost=0.0)

    def one(y: np.ndarray) -> np.ndarray:
        conf = pink.Configuration(model, data, c0.copy())
        task.set_target(pin.SE3(np.eye(3), np.array([y[0], y[1], 0.0])))
        for _ in range(max_iter):
            if np.linalg.norm(conf.get_transform_frame_to_world("ee").translation[:2] - y) <= TOL:
                break
            conf.integrate_inplace(pink.solve_ik(conf, [task], 1.0, solver="daqp",
                                                 damping=1e-12), 1.0)
        return np.asarray(conf.q, dtype=float)

    return one


def bench_arm(P: int, seed: int) -> dict[str, Any]:
    pr = ek.Problem(planar_arm([1, 1, 1]))
    rng = np.random.default_rng(seed)
    X = rng.uniform(-math.pi, math.pi, (P, 3))
    Y = np.array([pr.kinematics(x) for x in X])
    c0 = np.full(3, 0.1)
    rows, records, skipped = [], [], []

    def run_all(name: str, one: Callable[[np.ndarray], np.ndarray]) -> None:
        times, ok = [], 0
        for y in Y:
            t0 = time.perf_counter()
            x = one(y)
            times.append(time.perf_counter() - t0)
            ok += bool(np.linalg.norm(pr.kinematics(x) - y) <= TOL)
        t = statistics.median(times)
        rows.append([name, ok / P, t * 1e6])
        records.append({"solver": name, "success_rate": ok / P, "median_time_s": t})

    ek.solve(pr, Y[0], c0, step="adaptive")
    run_all("endoik fixed h=0.1", lambda y: ek.solve(pr, y, c0, max_iter=2000).c)
    run_all("endoik adaptive", lambda y: ek.solve(pr, y, c0, step="adaptive").c)
    ek.solve_many(pr, Y[:2], c0, step="adaptive")
    batch = ek.solve_many(pr, Y, c0, step="adaptive")
    rows.append(["endoik solve_many adaptive (per solve)", float(np.mean(batch.converged)),
                 batch.time_s / P * 1e6])
    records.append({"solver": "endoik solve_many adaptive", "success_rate":
                    float(np.mean(batch.converged)), "median_time_s": batch.time_s / P})
    lm = lm_solver(pr, c0)

    def lm_one(y: np.ndarray) -> np.ndarray:
        lm(y)
        return lm_solver.last_x  # type: ignore[attr-defined]

    run_all("scipy least_squares LM", lm_one)
    try:
        import roboticstoolbox as rtb

        E = rtb.ET
        robot = rtb.Robot(E.Rz() * E.tx(1.0) * E.Rz() * E.tx(1.0) * E.Rz() * E.tx(1.0))
        import spatialmath as sm

        def rtb_one(y: np.ndarray) -> np.ndarray:
            sol = robot.ikine_LM(sm.SE3(y[0], y[1], 0.0), q0=c0, mask=[1, 1, 0, 0, 0, 0],
                                 tol=1e-13, ilimit=100, slimit=1)
            return np.asarray(sol.q, dtype=float)

        run_all("roboticstoolbox ikine_LM (position mask)", rtb_one)
    except ImportError:
        skipped.append("roboticstoolbox-python not installed: ikine_LM peer skipped")
        print(skipped[-1])
    try:
        pink_one = pink_solver(c0)
        run_all("pink FrameTask (position only, daqp), dt = 1", pink_one)
    except ImportError:
        skipped.append("pin-pink (with a QP solver such as daqp) not installed: pink peer "
                       "skipped")
        print(skipped[-1])
    text = table(f"Table 2. Planar 3R arm, {P} random reachable targets (seed {seed}), "
                 "success = ||e|| <= 1e-6 from c0 = 0.1", ["solver", "success rate",
                                                          "median us/solve"], rows)
    return {"rows": records, "skipped": skipped, "text": text}


# --- mobile manipulator --------------------------------------------------------------------
def bench_mobile(P: int, seed: int, timed: int) -> dict[str, Any]:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=100)
    rng = np.random.default_rng(seed)
    C = rng.uniform(-1.0, 1.0, (P, pr.s))
    Y = np.array([pr.kinematics(c) for c in C])
    rows, records = [], []
    for step in ("fixed", "adaptive"):
        ek.solve(pr, Y[0], step=step)
        times = []
        for y in Y[:timed]:
            t0 = time.perf_counter()
            ek.solve(pr, y, step=step)
            times.append(time.perf_counter() - t0)
        t = statistics.median(times)
        ek.solve_many(pr, Y[:4], step=step)
        full = ek.solve_many(pr, Y, step=step)
        before = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            one = ek.solve_many(pr, Y, step=step)
        finally:
            numba.set_num_threads(before)
        its = float(np.sum(full.iterations))
        assert np.array_equal(one.c, full.c)
        thr_all, thr_one = its / full.time_s, its / one.time_s
        rows.append([step, float(np.mean(full.converged)), t * 1e3,
                     float(np.median(full.iterations)), thr_all, thr_one, thr_all / thr_one])
        records.append({"step": step, "success_rate": float(np.mean(full.converged)),
                        "median_time_s": t, "median_iterations": float(
                            np.median(full.iterations)),
                        "throughput_all_cores": thr_all, "throughput_one_core": thr_one,
                        "threads": before})
    text = table(f"Table 3. Unicycle + 2R arm (Fourier order 1, 100 RK4 steps), {P} random "
                 f"reachable targets (seed {seed}); solve timed on {timed}; throughput in "
                 f"problem-iterations/s, solve_many on {numba.get_num_threads()} threads vs 1",
                 ["step", "success rate", "ms/solve", "median iterations", "it/s all cores",
                  "it/s one core", "speed-up"], rows)
    return {"rows": records, "text": text}


# --- scaling -------------------------------------------------------------------------------
def _linear(xs: list[float], ts: list[float]) -> dict[str, Any]:
    X, T = np.array(xs, float), np.array(ts, float)
    a, b0 = np.polyfit(X, T, 1)
    resid = float(np.max(np.abs(a * X + b0 - T) / T))
    tail = float(np.log(T[-1] / T[-2]) / np.log(X[-1] / X[-2]))
    return {"slope": float(a), "intercept": float(b0), "max_rel_residual": resid,
            "loglog_slope_last": tail, "linear": bool(resid < 0.25 and 0.6 < tail < 1.3)}


def _run_n(pr: ek.Problem, target: tuple[float, ...], its: int) -> Callable[[], Any]:
    """A solve of exactly ``its`` fixed-h iterations (tolerance out of reach), compiled."""
    def fn() -> Any:
        return ek.solve(pr, target, max_iter=its, tol=1e-300, div_bound=1e300)

    fn()
    return fn


def _interleaved(fns: list[Callable[[], Any]], rep: int) -> list[float]:
    """Median time of each function, timed round-robin so that load spikes from other
    processes hit every point alike."""
    times: list[list[float]] = [[] for _ in fns]
    for _ in range(rep):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            times[i].append(time.perf_counter() - t0)
    return [statistics.median(t) for t in times]


def bench_scaling(rep: int) -> dict[str, Any]:
    rows, out = [], {}
    its = 20
    steps_list = [50, 100, 200, 400, 800, 1600, 3200]
    fns = [_run_n(paper_problem(steps), (2.0, 3.0, 4.0), its) for steps in steps_list]
    ts = [t / its for t in _interleaved(fns, max(rep, 5))]
    rows += [["RK4 steps", x, t * 1e6] for x, t in zip(steps_list, ts, strict=True)]
    out["steps"] = {"x": steps_list, "time_per_iteration_s": ts} | _linear(steps_list, ts)
    sizes = [2, 4, 8, 16, 32, 64]
    model = unicycle_2r()
    fns = [_run_n(ek.Problem(model, ek.Basis.piecewise_constant(b, T=1.0), steps=200),
                  (1.0, 0.5), its) for b in sizes]
    ts = [t / its for t in _interleaved(fns, max(rep, 5))]
    rows += [["coefficients per control", x, t * 1e6] for x, t in zip(sizes, ts, strict=True)]
    out["basis"] = {"x": sizes, "time_per_iteration_s": ts} | _linear(sizes, ts)
    text = table("Table 4. Time per iteration (fixed h; chained form for steps, unicycle + 2R "
                 "with 200 steps and a piecewise-constant basis for size)",
                 ["varied", "value", "us/iteration"], rows)
    verdict = []
    for key, label in (("steps", "RK4 steps"), ("basis", "basis size")):
        d = out[key]
        verdict.append(f"cost vs {label}: {'grows linearly' if d['linear'] else 'NOT linear'} "
                       f"(max relative residual of a line {d['max_rel_residual']:.2f}, "
                       f"log-log slope over the last doubling {d['loglog_slope_last']:.2f})")
    print("\n".join(verdict))
    return out | {"text": text + "\n" + "\n".join(verdict), "verdict": verdict}


# --- cold start ----------------------------------------------------------------------------
def bench_cold(rep: int) -> dict[str, Any]:
    exe = Path(sys.executable).with_name("endoik")
    if exe.exists():
        cmd = [str(exe), "solve", "chained-form", "--target", "2", "3", "4", "--quiet"]
        how = "endoik solve chained-form --target 2 3 4 --quiet"
    else:
        code = ("import endoik as ek, sympy as sp; from endoik.models import chained_form; "
                "t = sp.Symbol('t'); pr = ek.Problem(chained_form(), ek.Basis.from_functions("
                "[1, sp.sin(t)], t=t, T=2*sp.pi)); ek.solve(pr, (2, 3, 4))")
        cmd = [sys.executable, "-c", code]
        how = "python -c (endoik CLI not installed): the same solve"
    folder = Path(tempfile.mkdtemp(prefix="endoik-bench-cache-"))
    env = os.environ | {"ENDOIK_CACHE_DIR": str(folder)}
    cold, warm = [], []
    try:
        for _ in range(max(1, rep)):
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            cold.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True, capture_output=True)
            warm.append(time.perf_counter() - t0)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    rows = [["empty kernel cache", statistics.median(cold)],
            ["cache filled", statistics.median(warm)]]
    text = table(f"Table 5. Cold start: wall time of `{how}` in a fresh process",
                 ["cache", "seconds"], rows)
    return {"command": how, "cold_s": cold, "warm_s": warm, "text": text}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-out", help="folder for bench.json [bench-out]")
    ap.add_argument("--repeats", type=int, default=7, help="repeats per timing [7]")
    ap.add_argument("--targets", type=int, default=1000, help="random targets [1000]")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and targets")
    ap.add_argument("--only", nargs="*", default=None,
                    help="tables to run: paper arm mobile scaling cold")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else args.repeats
    P = 100 if args.quick else args.targets
    only = set(args.only or ["paper", "arm", "mobile", "scaling", "cold"])
    t_all = time.perf_counter()
    result: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                    "python": sys.version.split()[0], "numpy": np.__version__,
                    "numba": numba.__version__, "endoik": ek.__version__},
        "settings": {"tol": TOL, "kappa": KAPPA, "h": H, "repeats": rep, "targets": P},
    }
    print(f"endoik benchmarks on {os.cpu_count()} CPUs ({platform.processor() or 'cpu'}), "
          f"medians over {rep} repeats", flush=True)
    if "paper" in only:
        result["paper"] = bench_paper(rep, 1 if args.quick else 3)
    if "arm" in only:
        result["arm"] = bench_arm(P, seed=1)
    if "mobile" in only:
        result["mobile"] = bench_mobile(P, seed=2, timed=min(P, 200))
    if "scaling" in only:
        result["scaling"] = bench_scaling(rep)
    if "cold" in only:
        result["cold_start"] = bench_cold(1 if args.quick else 3)
    result["total_s"] = time.perf_counter() - t_all
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=1, default=float))
    print(f"\nwrote {out / 'bench.json'} ({result['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
