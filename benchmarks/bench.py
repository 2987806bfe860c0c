"""endoik benchmarks: every timing beside its peer or limit, ratios from the same run.

Run ``python benchmarks/bench.py --out bench-out`` (``make bench``). It prints the tables and a
summary (each goal row: endoik, its peer, the ratio, the goal) and writes
``bench-out/bench.json``. Wall times are given for what a user waits for; CPU-time medians
(``time.thread_time`` for one-thread work, ``time.process_time`` for all threads of a batch,
``getrusage`` of a child process) decide the ratios, so that a verdict does not flip with the
load of this shared machine, whose 1-minute load average (``os.getloadavg``) is printed with
every table. A missing optional peer is skipped with a line saying so. The 3R arm's single
solves beside RTB run in four orders (:func:`orders.compare`: back to back either way,
interleaved target by target and in blocks of 10, Table 2b); the summary's ratio is the
order least favourable to endoik.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import resource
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

sys.path.insert(0, str(Path(__file__).parent))
import peers
from bench_small_solve import rtb_arm
from orders import compare

TOL = 1e-6
KAPPA = 0.5
H = 0.1
PAPER_TARGETS = [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)]
LAMBDA0 = np.full(4, 0.1)


def load() -> float:
    """The machine's 1-minute load average."""
    return os.getloadavg()[0]


def median_time(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """Median wall time of ``fn()`` over ``repeats`` calls, and the last result."""
    t = timed(fn, repeats)
    return t["wall"], t["out"]


def timed(fn: Callable[[], Any], repeats: int, threads: bool = False) -> dict[str, Any]:
    """Medians of the wall time and the CPU time of ``fn()``: of this thread, or with
    ``threads`` of the whole process (BLAS threads that spin after a call would otherwise count
    against a single-threaded solve)."""
    return timed_by_turns({"fn": (fn, threads)}, repeats)["fn"]


def timed_by_turns(fns: dict[str, tuple[Callable[[], Any], bool]], repeats: int
                   ) -> dict[str, dict[str, Any]]:
    """:func:`timed` of several functions ``name: (fn, threads)`` repeated by turns, so that a
    change in the machine's speed reaches all of them alike; the last result of each, and
    each repeat's CPU time (``cpus``)."""
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    outs: dict[str, Any] = {}
    for _ in range(repeats):
        for name, (fn, threads) in fns.items():
            clock = time.process_time if threads else time.thread_time
            c0, t0 = clock(), time.perf_counter()
            outs[name] = fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(clock() - c0)
    return {k: {"wall": statistics.median(wall[k]), "cpu": statistics.median(cpu[k]),
                "out": outs.get(k), "cpus": cpu[k]} for k in fns}


def table(title: str, header: list[str], rows: list[list[Any]]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "yes" if v else "NO"
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1e4 else f"{v:.3e}"
        return str(v)

    title = f"{title} [load {load():.2f} on {os.cpu_count()} CPUs]"
    cells = [[fmt(v) for v in r] for r in rows]
    widths = [max([len(h), *(len(r[i]) for r in cells)]) for i, h in enumerate(header)]
    lines = [f"\n{title}", "| " + " | ".join(h.ljust(w) for h, w in zip(header, widths,
                                                                     strict=True)) + " |",
             "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    lines += ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) + " |"
              for r in cells]
    text = "\n".join(lines)
    print(text, flush=True)
    return text


#: The summary's rows: (work, endoik, peer, ratio endoik/peer, goal, met), filled by the tables.
SUMMARY: list[dict[str, Any]] = []


def summarise(work: str, ours: str, peer: str, ratio: float, goal: float, how: str) -> None:
    """One summary row: ``ratio`` is endoik's cost over the peer's (lower is better), met when
    ``ratio <= goal``."""
    SUMMARY.append({"work": work, "endoik": ours, "peer": peer, "ratio": ratio, "goal": goal,
                    "met": bool(ratio <= goal), "measure": how, "load": load()})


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
    peers_: dict[str, Callable[[np.ndarray], tuple[int, float]]] = {}
    skipped: list[str] = []

    def tuned(target: np.ndarray) -> tuple[int, float]:
        _lam, it, err = peers.chained_tuned(LAMBDA0, target, pr.tab1, pr.tab2, pr.tab4, pr.ht,
                                            KAPPA, H, TOL, 10_000)
        return it, err

    tuned(np.array(PAPER_TARGETS[0]))
    peers_["hand-written Numba kernel (sizes fixed, basis tabulated)"] = tuned
    peers_["scipy solve_ivp (same algorithm)"] = scipy_ivp_solver(pr)
    try:
        run, build = casadi_solver(pr)
        peers_[f"casadi SX RK4 map + Python loop (build {build:.2f} s)"] = run
        run, build = ipopt_solver(pr)
        peers_[f"casadi + IPOPT, min ||c - c0|| s.t. K = y_d (build {build:.2f} s)"] = run
    except ImportError:
        skipped.append("casadi not installed: CasADi peers skipped")
    peers_["scipy least_squares LM (endoik map)"] = lm_solver(pr, LAMBDA0)
    rows, records = [], []
    for i, yd in enumerate(PAPER_TARGETS):
        target = np.array(yd)
        tf = timed(lambda t=target: ek.solve(pr, t, LAMBDA0, kappa=KAPPA, h=H, tol=TOL), rep)
        ta = timed(lambda t=target: ek.solve(pr, t, LAMBDA0, kappa=KAPPA, h=H, tol=TOL,
                                             step="adaptive"), rep)
        rf, ra = tf["out"], ta["out"]
        entries = [("endoik fixed h=0.1", tf, rf.iterations, rf.final_error),
                   ("endoik adaptive", ta, ra.iterations, ra.final_error)]
        for name, fn in peers_.items():
            # the plain solve_ivp loop takes seconds: repeated on problem 3 only
            reps = (slow_rep if i == 2 else 1) if "solve_ivp" in name else rep
            tp = timed(lambda f=fn, t=target: f(t), reps)
            entries.append((name, tp, tp["out"][0], tp["out"][1]))
        for name, t, it, err in entries:
            rows.append([f"problem {i + 1}", name, t["wall"] * 1e3, t["cpu"] * 1e3, it, err,
                         t["cpu"] / tf["cpu"]])
            records.append({"problem": i + 1, "target": list(yd), "solver": name,
                            "time_s": t["wall"], "cpu_s": t["cpu"], "iterations": it,
                            "final_error": err, "ratio_to_endoik": t["cpu"] / tf["cpu"]})
        if i == 2:
            tt = next(e[1] for e in entries if e[0].startswith("hand-written"))
            summarise("paper problem 3, fixed h = 0.1, 155 iterations (CPU ms)",
                      f"{tf['cpu'] * 1e3:.2f}", f"{tt['cpu'] * 1e3:.2f} hand-written kernel",
                      tf["cpu"] / tt["cpu"], 1.1, "CPU median")
    for line in skipped:
        print(line)
    text = table("Table 1. Paper's chained-form problems (200 RK4 steps, kappa 0.5, tol 1e-6); "
                 "ratio = CPU time over endoik fixed h",
                 ["problem", "solver", "wall ms", "CPU ms", "iterations", "final error",
                  "ratio to endoik"], rows)
    return {"rows": records, "skipped": skipped, "text": text}


# --- 3R arm ---------------------------------------------------------------------------------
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


ARM_TOL = 1e-10
#: Robotics Toolbox's ``tol`` bounds ``0.5 e' W e`` (a squared error): ||e|| < 1e-10.
RTB_TOL = 5e-21


def _per_call(fn: Callable[[np.ndarray], Any], Y: np.ndarray) -> dict[str, Any]:
    """Median wall and CPU time (this thread) of ``fn(y)`` over the rows of ``Y``, and the
    outputs (:func:`_per_call_interleaved` of one solver)."""
    return _per_call_interleaved({"fn": fn}, {"fn": Y})["fn"]


def _per_call_interleaved(fns: dict[str, Callable[[Any], Any]], args: dict[str, Any]
                          ) -> dict[str, dict[str, Any]]:
    """:func:`_per_call` of several solvers taking turns target by target (``args[name]``
    holds each one's rows), so that a change in the machine's speed during the run reaches
    all of them alike. The timed calls keep nothing (a thousand results kept make the
    garbage collector's passes longer, and the later calls slower); the outputs come from an
    untimed pass after them."""
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for i in range(len(next(iter(args.values())))):
        for name, fn in fns.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            fn(args[name][i])
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.thread_time() - c0)
    return {k: {"wall": statistics.median(wall[k]), "cpu": statistics.median(cpu[k]),
                "out": [fns[k](a) for a in args[k]]} for k in fns}


def bench_arm(P: int, seed: int, rep: int) -> dict[str, Any]:
    """The planar 3R arm: SRI kappa 0.5, h = 1, ||e|| <= 1e-10, against RTB's C++ ``ik_LM``
    and a closed-form Numba loop of the same iteration."""
    pr = ek.Problem(planar_arm([1, 1, 1]))
    rng = np.random.default_rng(seed)
    X = rng.uniform(-math.pi, math.pi, (P, 3))
    Y = np.array([pr.kinematics(x) for x in X])
    c0 = np.full(3, 0.1)
    opts = {"kappa": KAPPA, "h": 1.0, "tol": ARM_TOL, "max_iter": 1000}
    rows, records, skipped = [], [], []

    def ok_rate(xs: Any) -> float:
        return float(np.mean([np.linalg.norm(pr.kinematics(x) - y) <= ARM_TOL
                              for x, y in zip(xs, Y, strict=True)]))

    def add(name: str, t: dict[str, Any], xs: Any, per: float = 1.0, its: Any = None) -> None:
        rows.append([name, ok_rate(xs), t["wall"] / per * 1e6, t["cpu"] / per * 1e6,
                     "" if its is None else float(np.median(its))])
        records.append({"solver": name, "success_rate": ok_rate(xs),
                        "median_time_s": t["wall"] / per, "median_cpu_s": t["cpu"] / per})

    rtb_one: Callable[[np.ndarray], Any] | None = None
    try:
        rtb_one, poses = rtb_arm(c0, Y)
    except ImportError:
        skipped.append("roboticstoolbox-python not installed: ik_LM peer skipped")
        print(skipped[-1])
    ek.solve(pr, Y[0], c0, **opts)

    def one_solve(y: np.ndarray) -> Any:
        return ek.solve(pr, y, c0, **opts)

    # endoik and RTB per call in both orders (back to back either way, interleaved target by
    # target and in blocks of 10): the headline is the order less favourable to endoik
    orders_ = None
    if rtb_one is not None:
        orders_ = compare({"endoik": one_solve, "RTB": rtb_one},
                          {"endoik": list(Y), "RTB": poses})
        worst = orders_.timings[orders_.worst("RTB")]
        one = {"wall": math.nan, "cpu": worst["endoik"].median * 1e-6,
               "out": orders_.outputs["endoik"]}
        rtb_t: dict[str, Any] | None = {"wall": math.nan, "cpu": worst["RTB"].median * 1e-6,
                                        "out": orders_.outputs["RTB"]}
    else:
        one, rtb_t = _per_call(one_solve, Y), None
    sol_start = _per_call(lambda yx: ek.solve(pr, yx[:2], yx[2:], **opts),
                          np.column_stack([Y, X]))
    add("endoik solve, one call per target (CPU: the order less favourable to endoik, "
        "the clock's cost off)", one, [r.c for r in one["out"]],
        its=[r.iterations for r in one["out"]])
    add("endoik solve, c0 = an exact solution (Python layer only)", sol_start, X, its=[0])
    ek.solve_many(pr, Y[:2], c0, **opts)
    out = np.empty((P, 3))
    its = np.empty(P, dtype=np.int64)
    X0 = np.tile(c0, (P, 1))
    peers.arm3r_many(X0[:2], Y[:2], KAPPA, 1.0, ARM_TOL, 1000, out[:2], its[:2])
    # solve_many (all its threads) and the one-thread closed-form loop take turns too
    both = timed_by_turns({
        "many": (lambda: ek.solve_many(pr, Y, c0, **opts), True),
        "loop": (lambda: peers.arm3r_many(X0, Y, KAPPA, 1.0, ARM_TOL, 1000, out, its), False)},
        rep)
    many, loop = both["many"], both["loop"]
    add(f"endoik solve_many, {P} targets (per target, {numba.get_num_threads()} threads)",
        many, many["out"].c, per=P, its=many["out"].iterations)
    add("closed-form Numba loop, same iteration (per target, 1 thread)", loop, out, per=P,
        its=its)
    if rtb_t is not None:
        add("Robotics Toolbox C++ ets.ik_LM (Wampler, k = 1e-3, tol 5e-21, 4x4 ndarray; the "
            "same order)", rtb_t,
            [np.asarray(s.q, dtype=float) for s in rtb_t["out"]],
            its=[s.iterations for s in rtb_t["out"]])
    lm = lm_solver(pr, c0)

    def lm_one(y: np.ndarray) -> np.ndarray:
        lm(y)
        return lm_solver.last_x  # type: ignore[attr-defined]

    lm_t = _per_call(lm_one, Y[: min(P, 200)])
    rows.append(["scipy least_squares LM (endoik's K and J; 200 targets)", "", lm_t["wall"] * 1e6,
                 lm_t["cpu"] * 1e6, ""])
    try:
        pink_one = pink_solver(c0)
        pt = _per_call(pink_one, Y[: min(P, 200)])
        rows.append(["pink FrameTask (position only, daqp), dt = 1, tol 1e-6; 200 targets", "",
                     pt["wall"] * 1e6, pt["cpu"] * 1e6, ""])
    except ImportError:
        skipped.append("pin-pink (with a QP solver such as daqp) not installed: pink skipped")
        print(skipped[-1])
    if orders_ is not None:
        ours, theirs = one["cpu"], rtb_t["cpu"] if rtb_t is not None else math.nan
        summarise("3R arm, one `solve` per target (CPU us, median, the less favourable of "
                  "four orders)", f"{ours * 1e6:.1f}", f"{theirs * 1e6:.1f} RTB C++ ik_LM",
                  orders_.worst_ratio("RTB"), 0.35,
                  f"CPU median per call, clock off; {orders_.worst('RTB')} (most favourable "
                  f"{orders_.best_ratio('RTB'):.3f})")
    summarise(f"3R arm, `solve_many` of {P} targets (wall us per target)",
              f"{many['wall'] / P * 1e6:.2f}", f"{loop['wall'] / P * 1e6:.2f} closed-form loop",
              many["wall"] / loop["wall"], 1.5, "wall median")
    text = table(f"Table 2. Planar 3R arm, {P} random reachable targets (seed {seed}), SRI "
                 "kappa 0.5, h = 1, success = ||e|| <= 1e-10 from c0 = 0.1",
                 ["solver", "success rate", "wall us", "CPU us", "median iterations"], rows)
    if orders_ is not None:
        both = orders_.text("Table 2b. The 3R arm's single solves beside RTB in each order "
                            "(CPU us per call, medians and quartiles)")
        print(both, flush=True)
        text += "\n\n" + both
    return {"rows": records, "skipped": skipped, "text": text,
            "orders": None if orders_ is None else orders_.as_dict()}


# --- mobile manipulator --------------------------------------------------------------------
def bench_mobile(P: int, seed: int, timed_n: int) -> dict[str, Any]:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=100)
    rng = np.random.default_rng(seed)
    C = rng.uniform(-1.0, 1.0, (P, pr.s))
    Y = np.array([pr.kinematics(c) for c in C])
    rows, records = [], []
    for step in ("fixed", "adaptive"):
        ek.solve(pr, Y[0], step=step)
        t = _per_call(lambda y, s=step: ek.solve(pr, y, step=s), Y[:timed_n])
        ek.solve_many(pr, Y[:4], step=step)
        c0, w0 = time.process_time(), time.perf_counter()  # all threads of solve_many
        full = ek.solve_many(pr, Y, step=step)
        cpu_all, wall_all = time.process_time() - c0, time.perf_counter() - w0
        its = float(np.sum(full.iterations))
        rows.append([step, float(np.mean(full.converged)), t["wall"] * 1e3, t["cpu"] * 1e3,
                     float(np.median(full.iterations)), its / wall_all, its / cpu_all])
        records.append({"step": step, "success_rate": float(np.mean(full.converged)),
                        "median_time_s": t["wall"], "median_cpu_s": t["cpu"],
                        "median_iterations": float(np.median(full.iterations)),
                        "iterations_per_wall_s": its / wall_all,
                        "iterations_per_cpu_s": its / cpu_all})
    text = table(f"Table 3. Unicycle + 2R arm (Fourier order 1, 100 RK4 steps), {P} random "
                 f"reachable targets (seed {seed}); solve timed on {timed_n}; solve_many "
                 f"throughput in problem-iterations per wall second ({numba.get_num_threads()} "
                 "threads) and per CPU second", ["step", "success rate", "wall ms/solve",
                                                 "CPU ms/solve", "median iterations",
                                                 "it/s wall", "it/s per core"], rows)
    return {"rows": records, "text": text}


# --- batch throughput against JAX ----------------------------------------------------------
def _batch_inputs(P: int, seed: int) -> tuple[ek.Problem, np.ndarray, np.ndarray]:
    """The paper's chained form (200 steps), ``P`` reachable targets and the start lambda0."""
    pr = paper_problem()
    rng = np.random.default_rng(seed)
    Y = np.array([pr.kinematics(c) for c in rng.uniform(-1.0, 1.0, (P, pr.s))])
    return pr, Y, np.tile(LAMBDA0, (P, 1))


def batch_child(kind: str, P: int, iters: int, seed: int, rep: int, out: str) -> None:
    """In a child process, after two batches of each solver that compile and warm:

    - ``endoik``: ``rep`` timed batches of endoik on its threads; prints the medians of wall
      and process CPU time as JSON.
    - ``pair`` (run with ``NUMBA_NUM_THREADS=1``): ``rep`` pairs of one endoik batch and one
      JAX batch, back to back, so that both of a pair see the machine at the same speed (it
      moved by up to 2x within seconds here). endoik's CPU time is its thread's (with one
      thread it does all its work there, so no other thread's spin counts), JAX's the
      process's (its work may run on its own threads). Prints the medians and each pair's
      ratio of CPU times as JSON.

    Saves the last batch's ``c`` to ``out`` (JAX's to ``out`` with ``.jax.npy``)."""
    pr, Y, C0 = _batch_inputs(P, seed)
    opts = {"kappa": KAPPA, "h": H, "tol": 1e-300, "max_iter": iters, "div_bound": 1e300}

    def endoik() -> np.ndarray:
        res = ek.solve_many(pr, Y, C0, **opts)
        assert int(np.sum(res.iterations)) == P * iters
        return res.c

    fns: dict[str, tuple[Callable[[], Any], bool]] = {"endoik": (endoik, kind == "endoik")}
    if kind == "pair":
        try:
            jfn = peers.jax_chained_batch(pr.tab1, pr.tab2, pr.tab4, pr.ht, KAPPA, H, iters)
            fns["jax"] = (lambda: np.asarray(jfn(C0, Y).block_until_ready()), True)
        except ImportError:
            pass
    for fn, _threads in fns.values():
        fn()
        fn()
    t = timed_by_turns(fns, rep)
    np.save(out, t["endoik"]["out"])
    if "jax" in t:
        np.save(out + ".jax.npy", t["jax"]["out"])
    result: dict[str, Any] = {k: {"wall": v["wall"], "cpu": v["cpu"]} for k, v in t.items()}
    if "jax" in t:
        result["ratios"] = [a / b for a, b in zip(t["endoik"]["cpus"], t["jax"]["cpus"],
                                                  strict=True)]
    print(json.dumps(result))


def bench_batch(P: int, iters: int, rep: int, seed: int, rounds: int) -> dict[str, Any]:
    """Fixed-h SRI on the chained form (200 steps), ``iters`` iterations for each of ``P``
    problems, endoik ``solve_many`` against ``jax.jit(jax.vmap(...))`` on the CPU.

    The cost per core is taken in a child process on one thread, endoik's batches and JAX's
    in pairs back to back (see :func:`batch_child`), the verdict on the median of the pairs'
    ratios; endoik on all its threads runs in a child of its own. The two children take turns
    for ``rounds`` rounds of ``rep``. (In one process with both, endoik's threads from a batch
    on both cores spun for a while after it and counted against the next batch's CPU time; a
    pause to let them sleep left the next batch on cold caches.)"""
    threads = numba.get_num_threads()
    kinds = {"pair": {"NUMBA_NUM_THREADS": "1"}, "endoik": {}}
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in kinds}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(rounds):
            for kind, extra in kinds.items():
                cmd = [sys.executable, __file__, "--batch-child", kind, str(P), str(iters),
                       str(seed), str(rep), os.path.join(tmp, f"{kind}.npy")]
                done = subprocess.run(cmd, env={**os.environ, **extra}, check=True,
                                      capture_output=True, text=True)
                runs[kind].append(json.loads(done.stdout.strip().splitlines()[-1]))
        C = {kind: np.load(os.path.join(tmp, f"{kind}.npy")) for kind in kinds}
        jax_c = os.path.join(tmp, "pair.npy.jax.npy")
        Cj = np.load(jax_c) if os.path.exists(jax_c) else None
    np.testing.assert_array_equal(C["pair"], C["endoik"])

    def med(rs: list[dict[str, Any]], who: str) -> dict[str, float]:
        return {key: statistics.median(r[who][key] for r in rs) for key in ("wall", "cpu")}

    work = P * iters
    t, t1 = med(runs["endoik"], "endoik"), med(runs["pair"], "endoik")
    rows = [[f"endoik solve_many ({threads} threads)", work / t["wall"], work / t["cpu"]],
            ["endoik solve_many (1 thread)", work / t1["wall"], work / t1["cpu"]]]
    out: dict[str, Any] = {"endoik": t, "endoik_1_thread": t1, "rounds": runs}
    if Cj is not None:
        import jax

        tj = med(runs["pair"], "jax")
        dev = float(np.max(np.abs(Cj - C["endoik"])))
        rows.append([f"JAX {jax.__version__} jit(vmap) on CPU (max |c - endoik's c| = "
                     f"{dev:.1e})", work / tj["wall"], work / tj["cpu"]])
        ratios = [x for r in runs["pair"] for x in r["ratios"]]
        q1, ratio, q3 = np.percentile(ratios, [25, 50, 75])
        out["jax"] = tj | {"max_abs_diff": dev}
        out["cpu_ratios"] = ratios
        summarise("batch, chained form, 200 steps (problem-iterations per CPU second, "
                  "one thread each)", f"{work / t1['cpu']:.3g}",
                  f"{work / tj['cpu']:.3g} JAX vmap", float(ratio), 0.5,
                  f"median of {len(ratios)} pairs' CPU ratios (quartiles {q1:.2f}-{q3:.2f})")
        summarise(f"batch, chained form, 200 steps (problem-iterations per wall second, "
                  f"endoik on {threads} threads)", f"{work / t['wall']:.3g}",
                  f"{work / tj['wall']:.3g} JAX vmap", t["wall"] / tj["wall"], 0.5,
                  "wall median, own processes by turns")
    else:
        print("jax not installed: the vmap peer skipped")
    text = table(f"Table 4. Batch throughput: chained form, 200 RK4 steps, {P} problems x "
                 f"{iters} fixed-h SRI iterations; problem-iterations per second (one thread: "
                 f"endoik and JAX in pairs back to back in one process; {threads} threads: a "
                 f"process of its own; medians of {rounds} rounds of {rep})",
                 ["solver", "per wall second", "per CPU second (per core)"], rows)
    return out | {"text": text}


# --- scaling -------------------------------------------------------------------------------
def _theil_sen(x: np.ndarray, y: np.ndarray) -> float:
    """Median of the pairwise slopes: unmoved by one disturbed point."""
    return float(np.median([(y[j] - y[i]) / (x[j] - x[i]) for i in range(len(x))
                            for j in range(i + 1, len(x))]))


def _linear(xs: list[float], ts: list[float]) -> dict[str, Any]:
    """Verdict on the medians ``ts`` (each a median of interleaved repeats, so one disturbed
    sample moves none of them): linear (affine) when a robust line (Theil-Sen) fits every point
    within 25 % and, over the upper half of the range, where the linear term dominates, the
    marginal cost of each step stays within [0.5, 2] times that line's slope (a cache cliff
    doubles it)."""
    X, T = np.array(xs, float), np.array(ts, float)
    a = _theil_sen(X, T)
    b0 = float(np.median(T - a * X))
    resid = float(np.max(np.abs(a * X + b0 - T) / T))
    marginal = np.diff(T) / np.diff(X) / a if a > 0 else np.full(len(X) - 1, np.inf)
    upper = X[:-1] >= np.median(X)
    ok = bool(resid < 0.25 and np.all((marginal[upper] > 0.5) & (marginal[upper] < 2.0)))
    return {"slope": a, "intercept": b0, "max_rel_residual": resid,
            "marginal_over_slope": marginal.tolist(),
            "upper_marginal_over_slope": marginal[upper].tolist(), "linear": ok}


def _run_n(pr: ek.Problem, target: tuple[float, ...], its: int, times: int = 1
           ) -> Callable[[], Any]:
    """``times`` solves of exactly ``its`` fixed-h iterations each (tolerance out of reach),
    compiled."""
    def fn() -> Any:
        for _ in range(times):
            res = ek.solve(pr, target, max_iter=its, tol=1e-300, div_bound=1e300, h=0.1)
        return res

    res = fn()
    assert res.iterations == its, (res.status, res.iterations)
    return fn


def _interleaved(fns: list[Callable[[], Any]], rep: int) -> list[float]:
    """Median CPU time (this thread) of each function, timed round-robin so that load spikes
    from other processes hit every point alike."""
    t = timed_by_turns({str(i): (fn, False) for i, fn in enumerate(fns)}, rep)
    return [t[str(i)]["cpu"] for i in range(len(fns))]


#: CPU seconds the 30 iterations that a per-iteration cost is the difference of should take at
#: least: below that a difference of two medians is within the clocks' and the load's noise.
_DIFFERENCE_S = 0.01


def _per_iteration(problems: list[ek.Problem], target: tuple[float, ...], rep: int
                   ) -> list[float]:
    """CPU seconds per iteration of each problem: the difference of solves of 40 and of 10
    iterations, over 30 (the cost of one solve's start, re-check and Python layer cancels).
    A small problem repeats both solves ``k`` times per timing, so that the 30 iterations'
    difference comes to at least :data:`_DIFFERENCE_S`, and divides by 30 k."""
    ks = []
    for pr in problems:
        one = _run_n(pr, target, 40)
        t0 = time.thread_time()
        one()
        ks.append(max(1, math.ceil(_DIFFERENCE_S / max(0.75 * (time.thread_time() - t0),
                                                       1e-6))))
    fns = [_run_n(pr, target, its, k) for pr, k in zip(problems, ks, strict=True)
           for its in (10, 40)]
    ts = _interleaved(fns, max(rep, 9))
    return [(ts[2 * i + 1] - ts[2 * i]) / (30 * k) for i, k in enumerate(ks)]


def _mixed_fourier(model: ek.Model, order: int) -> tuple[ek.Problem, ...]:
    """Four problems on a basis that is not orthogonal, ``psi_k = phi_k + phi_(k+1) / 2`` of
    the Fourier functions ``phi`` (T = 1, 200 RK4 steps): the coefficients metric, the L2
    metric (whitened for the loop), the same with full constant R and W (2 x 2 each), and the
    L2 metric with its loop in the ``psi`` coefficients as they stand (``M^-1`` then has
    ``m b^2 + p^2`` nonzeros, and ``J M^-1`` costs O(r s^2 / m))."""
    phi = ek.Basis.fourier(order, T=1.0).functions
    t = next(iter(phi[1].free_symbols))
    psi = [f + sp.Rational(1, 2) * g for f, g in itertools.pairwise(phi)] + [phi[-1]]
    basis = ek.Basis.from_functions(psi, t=t, T=1.0)
    coefficients = ek.Problem(model, basis, steps=200)
    whitened = ek.Problem(model, basis, steps=200, metric="L2")
    full = ek.Problem(model, basis, steps=200, metric="L2", R=[[2.0, 0.3], [0.3, 0.5]],
                      W=[[1.0, 0.2], [0.2, 3.0]])
    plain = ek.Problem(model, basis, steps=200, metric="L2")
    plain.whitening = None
    assert whitened.whitening is not None and full.whitening is not None
    return coefficients, whitened, full, plain


def bench_scaling(rep: int) -> dict[str, Any]:
    rows, out = [], {}
    steps_list = [50, 100, 200, 400, 800, 1600, 3200]
    ts = _per_iteration([paper_problem(steps) for steps in steps_list], (2.0, 3.0, 4.0), rep)
    rows += [["RK4 steps", x, t * 1e6, "", t / (4 * x) * 1e9]
             for x, t in zip(steps_list, ts, strict=True)]
    out["steps"] = {"x": steps_list, "time_per_iteration_s": ts} | _linear(steps_list, ts)
    sizes = [4, 8, 16, 32, 64, 128, 256, 512]
    model = unicycle_2r()
    # a piecewise-constant basis of b pieces needs a grid of at least b steps (one step per
    # piece at least): from b = 256 on the grid grows with b, so the cost per iteration grows
    # as b^2 there; the cost per column and RK4 step is what must stay flat
    probs = [ek.Problem(model, ek.Basis.piecewise_constant(b, T=1.0), steps=200) for b in sizes]
    ts = _per_iteration(probs, (1.0, 0.5), rep)
    work = [2 * x * pr.steps for x, pr in zip(sizes, probs, strict=True)]
    rows += [["coefficients per control b (m b columns; RK4 steps)",
              f"{x} ({2 * x}; {pr.steps})", t * 1e6, t / (2 * x) * 1e9, t / w * 1e9]
             for x, pr, t, w in zip(sizes, probs, ts, work, strict=True)]
    out["basis"] = {"x": sizes, "steps": [pr.steps for pr in probs],
                    "time_per_iteration_s": ts} | _linear(work, ts)
    l2 = []
    for b in (64, 256):
        for metric in ("coefficients", "L2"):
            pr = ek.Problem(model, ek.Basis.piecewise_constant(b, T=1.0), steps=200,
                            metric=metric)
            l2.append((b, metric, _per_iteration([pr], (1.0, 0.5), rep)[0]))
    rows += [[f"metric {metric}, piecewise constant b = {b}", f"{b} ({2 * b})", t * 1e6,
              t / (2 * b) * 1e9, ""] for b, metric, t in l2]
    out["metric"] = [{"b": b, "metric": m, "time_per_iteration_s": t} for b, m, t in l2]
    white = []
    for order in (31, 127):
        problems = _mixed_fourier(model, order)
        ts = _per_iteration(list(problems), (1.0, 0.5), rep)
        white.append((problems[0].b, *ts))
    labels = ("metric coefficients", "metric L2, whitened", "metric L2, whitened, full R and W",
              "metric L2, as it stands")
    rows += [[f"{label}, Fourier mixed b = {b}", f"{b} ({2 * b})", t * 1e6, t / (2 * b) * 1e9,
              ""] for b, *ts in white for label, t in zip(labels, ts, strict=True)]
    out["whitening"] = [{"b": b, "coefficients_s": tc, "whitened_s": tw, "full_R_W_s": tf,
                         "as_it_stands_s": tp} for b, tc, tw, tf, tp in white]
    text = table("Table 5. CPU time per iteration, medians of interleaved repeats of solves of "
                 "40 and 10 fixed-h iterations, their difference over 30 (chained form for "
                 "steps, unicycle + 2R for the basis, on 200 RK4 steps or one per piece "
                 "where b > 200)",
                 ["varied", "value", "CPU us/iteration", "CPU ns per column",
                  "CPU ns per column and step"], rows)
    verdict = []
    for key, label in (("steps", "RK4 steps"), ("basis", "columns x steps")):
        d = out[key]
        worst = max(d["upper_marginal_over_slope"], key=lambda v: abs(math.log(max(v, 1e-9))))
        verdict.append(f"cost vs {label}: {'grows linearly' if d['linear'] else 'NOT linear'} "
                       f"(robust line within {d['max_rel_residual']:.2f} of every median; "
                       f"upper half's marginal cost vs the slope: worst {worst:.2f}, band 0.5-2)")
    for b in (64, 256):
        tc = next(t for bb, m, t in l2 if bb == b and m == "coefficients")
        tl = next(t for bb, m, t in l2 if bb == b and m == "L2")
        verdict.append(f"L2 metric at b = {b}: {tl / tc:.2f} x the coefficients metric")
    for b, tc, tw, tf, tp in white:
        verdict.append(f"L2 metric of a basis that is not orthogonal, b = {b}: whitened "
                       f"{tw / tc:.2f} x the coefficients metric, with full R and W "
                       f"{tf / tc:.2f} x, as it stands {tp / tc:.2f} x")
    print("\n".join(verdict))
    return out | {"text": text + "\n" + "\n".join(verdict), "verdict": verdict}


# --- start-up ------------------------------------------------------------------------------
def _user_env(**extra: str) -> dict[str, str]:
    """The environment of a child timed as a user's process: this one's, with Python's byte
    code cache allowed (a sandbox may set ``PYTHONDONTWRITEBYTECODE``; an installed package has
    its ``.pyc`` files), after one import that writes them."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"} | extra
    subprocess.run([sys.executable, "-c", "import endoik.app.cli"], env=env, check=True)
    return env


def _child(cmd: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """Wall and CPU seconds (user + system, from ``getrusage`` of the child) of ``cmd``."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc.stdout


def bench_start(rep: int, cold_rep: int) -> dict[str, Any]:
    """The command's cold start (an empty kernel cache) and warm start (a filled one), taking
    turns: each cold run is followed by its share of the warm runs, so that both see the
    machine in the same spells (its speed moved by up to 2.5x within seconds here: the same
    cold start took 5.0-11.5 s of CPU in one table)."""
    exe = Path(sys.executable).with_name("endoik")
    cmd = [str(exe), "solve", "chained-form", "--target", "2", "3", "4"]
    how = "endoik solve chained-form --target 2 3 4"
    folder = Path(tempfile.mkdtemp(prefix="endoik-bench-cache-"))
    filled = Path(tempfile.mkdtemp(prefix="endoik-bench-cache-"))
    env = _user_env(ENDOIK_CACHE_DIR=str(folder))
    env_warm = env | {"ENDOIK_CACHE_DIR": str(filled)}
    cold: list[tuple[float, float]] = []
    warm: list[tuple[float, float]] = []
    cold_rep, rep = max(1, cold_rep), max(1, rep)
    try:
        _child(cmd, env_warm)  # fills the warm runs' cache
        for i in range(cold_rep):
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            cold.append(_child(cmd, env)[:2])
            for _ in range(rep * (i + 1) // cold_rep - rep * i // cold_rep):
                warm.append(_child(cmd, env_warm)[:2])
    finally:
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(filled, ignore_errors=True)
    probe = ("import sys, time; c = time.process_time(); w = time.perf_counter(); "
             "import endoik; print(time.process_time() - c, time.perf_counter() - w, "
             "'scipy.integrate' in sys.modules, 'sympy' in sys.modules)")
    imp = []
    for _ in range(rep):
        out = _child([sys.executable, "-c", probe], env)[2].split()
        imp.append((float(out[0]), float(out[1]), out[2] == "True", out[3] == "True"))
    med = statistics.median

    def spread(runs: list[tuple[float, float]]) -> str:
        cpus = [c for _, c in runs]
        return f"{len(runs)} runs, CPU {min(cpus):.3g}-{max(cpus):.3g} s"

    rows = [[f"`{how}`, empty ENDOIK_CACHE_DIR", med(w for w, _ in cold),
             med(c for _, c in cold), spread(cold)],
            [f"`{how}`, cache filled", med(w for w, _ in warm), med(c for _, c in warm),
             spread(warm)],
            ["`import endoik` (in-process clocks)", med(w for _, w, _, _ in imp),
             med(c for c, _, _, _ in imp),
             ("scipy.integrate" if imp[0][2] else "no scipy.integrate") + ", "
             + ("SymPy imported" if imp[0][3] else "no SymPy")]]
    cold_cpu, warm_cpu = med(c for _, c in cold), med(c for _, c in warm)
    summarise("cold start, empty kernel cache (CPU s)", f"{cold_cpu:.2f}", "goal 5 s",
              cold_cpu / 5.0, 1.0, f"getrusage of the child (min {min(c for _, c in cold):.2f})")
    summarise("warm start, `endoik solve` (CPU s)", f"{warm_cpu:.2f}", "goal 0.8 s",
              warm_cpu / 0.8, 1.0, f"getrusage of the child (min {min(c for _, c in warm):.2f})")
    text = table("Table 6. Start-up in a fresh process (medians; byte code cached, as installed; "
                 "cold and warm runs by turns)", ["what", "wall s", "CPU s", "note"], rows)
    return {"command": how, "cold": cold, "warm": warm, "import": imp, "text": text}


#: A child that runs the cold start in process and times its parts: the import, Numba's
#: one-time set-up (its first compile, of a one-line function), each top-level kernel's
#: compile (Numba's compile events, nested: the sensitivity pass within the loop's) and the
#: rest (SymPy's model and code generation, the module's import, the solve itself).
_COLD_PARTS = """
import json, time
c0 = time.process_time()
from endoik.app import cli
c1 = time.process_time()
import numpy as np
from numba import njit
from numba.core import event
njit(lambda x: x[0])(np.zeros(1))
c2 = time.process_time()
spans = []
class Timer(event.Listener):
    def __init__(self):
        self.start, self.depth = {}, 0
    def on_start(self, ev):
        self.start[id(ev.data)] = time.process_time()
        self.depth += 1
    def on_end(self, ev):
        self.depth -= 1
        spans.append((self.depth, ev.data["dispatcher"].py_func.__name__,
                      time.process_time() - self.start.pop(id(ev.data))))
event.register("numba:compile", Timer())
try:
    cli.main(["solve", "chained-form", "--target", "2", "3", "4", "-q"])
except SystemExit as exc:
    assert not exc.code, exc.code
c3 = time.process_time()
print(json.dumps({"import": c1 - c0, "numba_setup": c2 - c1, "solve": c3 - c2,
                  "spans": spans}))
"""


def bench_cold_parts(rep: int) -> dict[str, Any]:
    """Where one cold start's CPU time goes (medians of ``rep`` children, each with an empty
    kernel cache): the parts that do not depend on the kernels' code (the import, Numba's
    one-time set-up, SymPy and the rest of the command) beside each kernel's compile."""
    runs = []
    for _ in range(max(1, rep)):
        folder = Path(tempfile.mkdtemp(prefix="endoik-bench-cache-"))
        try:
            env = _user_env(ENDOIK_CACHE_DIR=str(folder))
            runs.append(json.loads(_child([sys.executable, "-c", _COLD_PARTS], env)[2]
                                   .splitlines()[-1]))
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def parts(run: dict[str, Any]) -> dict[str, float]:
        top = [(name, t) for depth, name, t in run["spans"] if depth == 0]
        sens = sum(t for _, name, t in run["spans"] if name == "_propagate_sens")
        loop = sum(t for name, t in top if name == "solve_loop")
        check = sum(t for name, t in top if name == "recheck")
        return {"import": run["import"], "numba_setup": run["numba_setup"],
                "rest": run["solve"] - sum(t for _, t in top), "sens": sens,
                "loop": loop - sens, "recheck": check,
                "other": sum(t for _, t in top) - loop - check,
                "total": run["import"] + run["numba_setup"] + run["solve"]}

    each = [parts(r) for r in runs]
    med = {k: statistics.median(p[k] for p in each) for k in each[0]}
    labels = [("import", "`import endoik` and the command line"),
              ("numba_setup", "Numba's one-time set-up (its first compile, of a one-line "
               "function; it imports SciPy's linear algebra to find a BLAS)"),
              ("rest", "model, basis and kernel source (SymPy), the module's import, the "
               "solve's own run"),
              ("sens", "compile: the sensitivity pass (`_propagate_sens`)"),
              ("loop", "compile: the rest of the loop (`solve_loop` and its other callees)"),
              ("recheck", "compile: the re-check (`recheck`, `_propagate`)"),
              ("other", "compile: anything else"),
              ("total", "total (in-process clocks)")]
    rows = [[label, med[k], f"{min(p[k] for p in each):.3g}-{max(p[k] for p in each):.3g}"]
            for k, label in labels]
    text = table(f"Table 6b. Where a cold start of `endoik solve chained-form --target 2 3 4` "
                 f"goes (CPU s, medians of {len(each)} fresh processes, each with an empty "
                 f"kernel cache)", ["part", "CPU s", "range"], rows)
    return {"runs": runs, "median": med, "text": text}


# --- a larger model ------------------------------------------------------------------------
_TIAGO = ("import numpy as np, endoik as ek; "
          "pr = ek.Problem(ek.models.get('tiago'), ek.Basis.fourier(1, T=2.0), steps=100); "
          "target = np.array([[1.0, 0, 0, 1.2], [0, 1.0, 0, 0.6], [0, 0, 1.0, 0.8], "
          "[0, 0, 0, 1.0]]); c0 = ek.models.start_configuration(pr); "
          "solve = lambda: ek.solve(pr, target, c0, inverse=ek.SRI(1e-3), "
          "step=ek.AdaptiveStep(h0=1.0, h_max=1.0))")


def bench_large(rep: int) -> dict[str, Any] | None:
    """TIAGo (differential drive, torso lift, 7-DOF arm) with its 6-D pose task: code
    generation, the first solve in a fresh process with an empty kernel cache (compile), the
    same in a fresh process once that cache is filled (median of ``rep``), and a warm solve;
    skipped when the model (the ``robots`` extra) is absent."""
    try:
        model = ek.models.get("tiago")
    except Exception as exc:
        print(f"tiago model not available ({type(exc).__name__}): large-model table skipped")
        return None
    from endoik.kernels.codegen import kernel_source

    t0 = time.process_time()
    kernel_source(model, 3)
    gen = time.process_time() - t0
    code = ("import time; c = time.process_time(); " + _TIAGO.replace("; ", "\n") +
            "\nr = solve(); print(time.process_time() - c, r.status, r.iterations)")
    folder = Path(tempfile.mkdtemp(prefix="endoik-bench-cache-"))
    try:
        env = _user_env(ENDOIK_CACHE_DIR=str(folder))
        _wall, cpu, text_out = _child([sys.executable, "-c", code], env)
        # the same child again, with the cache the first one filled
        warm_cpu = float(np.median([_child([sys.executable, "-c", code], env)[1]
                                    for _ in range(max(1, rep))]))
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    first, status, its = text_out.split()[-3:]
    scope: dict[str, Any] = {}
    exec(_TIAGO, scope)  # the same solve, here (the kernels from this process's cache)
    scope["solve"]()
    ts = timed(scope["solve"], rep)
    pr = scope["pr"]
    rows = [["code generation (SymPy, CSE, printing), CPU s", gen],
            ["fresh process, empty cache: import, model, compile, first solve, CPU s", cpu],
            ["the same by the child's own clock (from its first line), CPU s", float(first)],
            ["fresh process, cache filled: import, model, kernels, first solve, CPU s",
             warm_cpu],
            [f"warm solve: {ts['out'].status}, {ts['out'].iterations} iterations, CPU ms",
             ts["cpu"] * 1e3]]
    summarise("TIAGo pose, fresh process with an empty cache (CPU s)", f"{cpu:.1f}",
              "goal 20 s", cpu / 20.0, 1.0, "getrusage of the child")
    text = table(f"Table 7. TIAGo, 6-D pose task: n={model.n}, m={model.m}, p={model.p}, "
                 f"s={pr.s}, Fourier order 1 on T = 2, 100 RK4 steps, SRI(1e-3), adaptive "
                 f"(first solve in the child: {status}, {its} iterations)", ["what", "value"],
                 rows)
    return {"rows": rows, "text": text}


def summary_table() -> str:
    rows = [[r["work"], r["endoik"], r["peer"], r["ratio"], r["goal"], r["met"], r["measure"]]
            for r in SUMMARY]
    return table("Summary: endoik beside its peer or goal (ratio = endoik's cost / peer's; "
                 "met when ratio <= goal)",
                 ["work", "endoik", "peer or limit", "ratio", "goal", "met", "measured by"],
                 rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-out", help="folder for bench.json [bench-out]")
    ap.add_argument("--repeats", type=int, default=7, help="repeats per timing [7]")
    ap.add_argument("--targets", type=int, default=1000, help="random targets [1000]")
    ap.add_argument("--quick", action="store_true", help="fewer repeats and targets")
    ap.add_argument("--batch-child", nargs=6, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--only", nargs="*", default=None,
                    help="tables to run: paper arm mobile batch scaling start large")
    args = ap.parse_args(argv)
    if args.batch_child:
        kind, P, iters, seed, rep, out = args.batch_child
        batch_child(kind, int(P), int(iters), int(seed), int(rep), out)
        return 0
    rep = 3 if args.quick else args.repeats
    P = 100 if args.quick else args.targets
    only = set(args.only or ["paper", "arm", "mobile", "batch", "scaling", "start", "large"])
    t_all = time.perf_counter()
    result: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
                    "python": sys.version.split()[0], "numpy": np.__version__,
                    "numba": numba.__version__, "endoik": ek.__version__,
                    "load_at_start": os.getloadavg()},
        "settings": {"tol": TOL, "kappa": KAPPA, "h": H, "repeats": rep, "targets": P},
    }
    print(f"endoik benchmarks on {os.cpu_count()} CPUs ({platform.processor() or 'cpu'}), "
          f"medians over {rep} repeats, load {load():.2f}", flush=True)
    if "paper" in only:
        result["paper"] = bench_paper(rep, 1 if args.quick else 3)
    if "arm" in only:
        result["arm"] = bench_arm(P, seed=1, rep=rep)
    if "mobile" in only:
        result["mobile"] = bench_mobile(P, seed=2, timed_n=min(P, 200))
    if "batch" in only:
        result["batch"] = bench_batch(64 if args.quick else 256, 50, rep, seed=3,
                                      rounds=1 if args.quick else 3)
    if "scaling" in only:
        result["scaling"] = bench_scaling(rep)
    if "start" in only:
        result["start"] = bench_start(rep if not args.quick else 2, 1 if args.quick else 5)
        result["cold_parts"] = bench_cold_parts(1 if args.quick else 3)
    if "large" in only:
        result["large"] = bench_large(rep)
    result["summary"] = SUMMARY
    result["summary_text"] = summary_table()
    result["load_at_end"] = os.getloadavg()
    result["total_s"] = time.perf_counter() - t_all
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench.json").write_text(json.dumps(result, indent=1, default=float))
    print(f"\nwrote {out / 'bench.json'} ({result['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
