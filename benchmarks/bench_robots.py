"""TIAGo's 6-D pose problem beside pink (holonomic base) and CasADi + IPOPT (the same problem).

endoik solves the problem of ``examples/tiago.py``: TIAGo (differential-drive base, torso
lift, 7-DOF arm) reaches a 4x4 pose at T = 2 s, the platform's speed and turn rate expanded
in a first-order Fourier basis, 100 RK4 steps, SRI(1e-3), adaptive step, tol 1e-6, from the
documented start (:func:`endoik.models.start_configuration`). The targets are random
reachable poses: ``problem.pose(c)`` of random configurations ``c`` (controls of moderate
size, joints uniform within ``model.limits``), seeded.

The peers:

- **CasADi + IPOPT** on the same nonholonomic problem: the unicycle's RK4 chain (same grid,
  stages and Fourier basis) and the arm's forward kinematics, both printed from the model's
  SymPy ``G`` and ``k`` into a CasADi SX graph (checked against endoik's ``K(c)`` to 1e-10
  before timing); ``min ||c - c0||^2`` s.t. ``p - p_d = 0`` and ``vee(M - M') / (1 + trace M) =
  0`` with ``M = R_d' R`` (the Gibbs vector ``tan(angle / 2) * axis`` of the rotation
  error, zero only at the target orientation, unlike ``vee(M - M')`` which vanishes at
  angle = pi too), with CasADi's exact derivatives. Success is re-checked by endoik:
  the 6-D error ``(p - p_d, log(R_d' R))`` at IPOPT's ``c`` within tol.
- **pink** (differential IK on Pinocchio) with the same URDF on a *planar* root joint (x, y,
  yaw: a holonomic base, the only base pink can treat), reduced to the same chain (torso lift
  and arm; every other joint locked), a ``FrameTask`` on the same gripper frame, the same
  targets and start, ``dt = 1`` steps (damped Gauss-Newton, damping 1e-3 as SRI's kappa) until
  the same 6-D error is within tol. pink's base displacement is then read in the start frame:
  its sideways component is what a differential drive cannot do in one straight motion.

Times are CPU medians of this thread (``time.thread_time``) over the poses, one solve per pose
(endoik's and IPOPT's first calls made before timing), each solver's poses back to back;
build times are given apart. Table R1b times the three again per call in every order
(:func:`orders.compare`: back to back either way, interleaved pose by pose and in blocks of
10), the ratios' headline the order least favourable to endoik.

Run ``python benchmarks/bench_robots.py --out bench-out`` (``--poses 100``; ``--quick``: 10
poses). It prints the tables and writes ``bench-out/bench_robots.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

import endoik as ek
from endoik.problem.tasks import rotation_vector

sys.path.insert(0, str(Path(__file__).parent))
from bench import load, table, timed
from orders import compare

TOL = 1e-6
MAX_ITER = 200
KAPPA = 1e-3
#: Standard deviation of the random control coefficients (m/s and rad/s).
CONTROL_SCALE = 0.4
#: Joint limits a random joint value keeps away from (fraction of the range at each end).
LIMIT_MARGIN = 0.05
CHAIN = ("torso_lift_joint", *(f"arm_{i}_joint" for i in range(1, 8)))
TIP = "arm_tool_link"


def tiago_problem() -> tuple[ek.Problem, np.ndarray]:
    """The problem of ``examples/tiago.py`` and its documented start ``c0``."""
    problem = ek.Problem(ek.models.get("tiago", arm="static"), ek.Basis.fourier(1, T=2.0),
                         steps=100, limits=False, velocity=False)  # as the peers: no limits
    return problem, ek.models.start_configuration(problem)


def random_configurations(pr: ek.Problem, P: int, seed: int,
                          scale: float = CONTROL_SCALE) -> np.ndarray:
    """``P`` random configurations (P, s): control coefficients normal with standard deviation
    ``scale``, each joint uniform within its limits less :data:`LIMIT_MARGIN`."""
    rng = np.random.default_rng(seed)
    mb = pr.m * pr.b
    C = np.zeros((P, pr.s))
    C[:, :mb] = scale * rng.standard_normal((P, mb))
    for j, sym in enumerate(pr.model.x):
        lo, hi = pr.model.limits[str(sym)]
        d = LIMIT_MARGIN * (hi - lo)
        C[:, mb + j] = rng.uniform(lo + d, hi - d, P)
    return C


def pose_error(T: np.ndarray, target: np.ndarray) -> float:
    """The 6-D error norm ``||(p - p_d, log(R_d' R))||`` of a pose T against a target pose."""
    om, _ = rotation_vector(T[:3, :3], target[:3, :3])
    return float(np.linalg.norm(np.concatenate([T[:3, 3] - target[:3, 3], om])))


class TruePose:
    """The pose at T of the *true* motion of ``c``: ``q' = G(q) P(t) lambda`` integrated by
    SciPy's ``solve_ivp`` (DOP853, rtol 1e-11), then the arm's forward kinematics, both
    lambdified from the model's SymPy ``G`` and ``k`` (no endoik kernel): what "converged"
    promises, independent of the RK4 grid."""

    def __init__(self, pr: ek.Problem) -> None:
        from scipy.integrate import solve_ivp

        model = pr.model
        prm = dict(model.params)
        self.pr = pr
        self.solve_ivp = solve_ivp
        self.G = sp.lambdify(list(model.q), model.G.subs(prm), "numpy")
        self.k = sp.lambdify([*model.q, *model.x], list(model.k.subs(prm)), "numpy")

    def __call__(self, c: np.ndarray) -> np.ndarray:
        pr = self.pr
        lam, x = pr.split(c)
        L = lam.reshape(pr.m, pr.b)
        basis = pr.basis
        assert basis is not None

        def rhs(t: float, q: np.ndarray) -> np.ndarray:
            return np.asarray(self.G(*q), float) @ (L @ basis.values(np.array([t]))[0])

        sol = self.solve_ivp(rhs, (0.0, pr.T), pr.q0, method="DOP853", rtol=1e-11,
                             atol=1e-12)
        assert sol.success, sol.message
        assert pr.task is not None
        return pr.task.pose_of(np.array(self.k(*sol.y[:, -1], *x), dtype=float))


def within_limits(pr: ek.Problem, x: np.ndarray) -> bool:
    """Whether the joints ``x`` keep the model's limits (1e-9 slack)."""
    return all(pr.model.limits[str(s)][0] - 1e-9 <= v <= pr.model.limits[str(s)][1] + 1e-9
               for s, v in zip(pr.model.x, x, strict=True))


# --- endoik ----------------------------------------------------------------------------------
def endoik_solver(pr: ek.Problem, c0: np.ndarray) -> Any:
    """One endoik solve per target, the settings of ``examples/tiago.py``."""
    def run(target: np.ndarray) -> Any:
        return ek.solve(pr, target, c0, inverse=ek.SRI(KAPPA),
                        step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=TOL, max_iter=MAX_ITER)

    return run


# --- CasADi + IPOPT --------------------------------------------------------------------------
def _casadi_function(ca: Any, args: list[sp.Symbol], exprs: list[sp.Expr]) -> Any:
    """SymPy expressions as a Python function that builds CasADi expressions (common
    subexpressions shared)."""
    names = {"sin": ca.sin, "cos": ca.cos, "tan": ca.tan, "sqrt": ca.sqrt, "exp": ca.exp,
             "log": ca.log, "atan2": ca.atan2, "Abs": ca.fabs}
    return sp.lambdify(args, exprs, modules=[names, "math"], cse=True)


def casadi_map(pr: ek.Problem) -> tuple[Any, Any, float]:
    """The map ``c -> K(c)`` of any platform-mounted model as a CasADi SX graph: the RK4
    chain of ``q' = G(q) u`` with ``u = P(t) lambda`` on endoik's grid and stages (the tabulated
    basis ``tab1``, ``tab2``, ``tab4``), then ``k(q(T), x)``; printed from the model's SymPy
    ``G`` and ``k``. Returns the symbol c (s), the raw output (r) and the build time in s."""
    import casadi as ca

    t0 = time.perf_counter()
    model = pr.model
    prm = dict(model.params)
    n, m, b, p = pr.n, pr.m, pr.b, pr.p
    qs, xs = list(model.q), list(model.x)
    f_G = _casadi_function(ca, qs, list(model.G.subs(prm)))
    f_k = _casadi_function(ca, qs + xs, list(model.k.subs(prm)))
    c = ca.SX.sym("c", pr.s)
    lam = [c[i * b:(i + 1) * b] for i in range(m)]
    x = [c[m * b + j] for j in range(p)]

    def f(q: Any, tab: np.ndarray) -> Any:
        u = [ca.dot(lam[i], ca.DM(tab)) for i in range(m)]
        G = f_G(*[q[a] for a in range(n)])
        return ca.vertcat(*[sum(G[a * m + i] * u[i] for i in range(m)) for a in range(n)])

    q = ca.SX(ca.DM(pr.q0))
    ht = pr.ht
    for k in range(pr.steps):
        k1 = f(q, pr.tab1[k])
        k2 = f(q + 0.5 * ht * k1, pr.tab2[k])
        k3 = f(q + 0.5 * ht * k2, pr.tab2[k])
        k4 = f(q + ht * k3, pr.tab4[k])
        q = q + ht / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    y = ca.vertcat(*f_k(*([q[a] for a in range(n)] + x)))
    return c, y, time.perf_counter() - t0


def check_casadi_map(pr: ek.Problem, C: np.ndarray) -> float:
    """Largest ``|K_casadi(c) - K_endoik(c)|`` over the rows of ``C``."""
    import casadi as ca

    c, y, _ = casadi_map(pr)
    K = ca.Function("K", [c], [y])
    return max(float(np.max(np.abs(np.asarray(K(ci)).ravel() - pr.kinematics(ci))))
               for ci in C)


def ipopt_solver(pr: ek.Problem, c0: np.ndarray) -> tuple[Any, float, float]:
    """CasADi + IPOPT on ``min ||c - c0||^2`` s.t. the pose residual (position and Gibbs
    vector, see the module text) is zero; the target (p_d, R_d row-major) is a parameter, so
    one solver serves every pose.
    Returns the solve function, the map's build time and IPOPT's set-up time (s)."""
    import casadi as ca

    c, y, t_map = casadi_map(pr)
    t0 = time.perf_counter()
    pd = ca.SX.sym("pd", 12)
    R = ca.reshape(y[3:12], 3, 3).T  # y holds R row-major; CasADi reshapes column-major
    Rd = ca.reshape(pd[3:12], 3, 3).T
    M = Rd.T @ R
    S = M - M.T
    g = ca.vertcat(y[0:3] - pd[0:3],
                   ca.vertcat(S[2, 1], S[0, 2], S[1, 0]) / (1.0 + ca.trace(M)))
    nlp = {"x": c, "p": pd, "f": ca.sumsqr(c - ca.DM(c0)), "g": g}
    opts = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": 1e-12,
                                           "constr_viol_tol": 1e-10, "max_iter": 500}}
    solver = ca.nlpsol("tiago_ik", "ipopt", nlp, opts)
    t_set = time.perf_counter() - t0

    def run(target: np.ndarray) -> dict[str, Any]:
        param = np.concatenate([target[:3, 3], target[:3, :3].ravel()])
        sol = solver(x0=c0, p=param, lbg=0.0, ubg=0.0)
        st = solver.stats()
        return {"c": np.asarray(sol["x"]).ravel(), "success": bool(st["success"]),
                "iterations": int(st["iter_count"]), "status": st["return_status"]}

    return run, t_map, t_set


# --- pink ------------------------------------------------------------------------------------
def pink_solver(pr: ek.Problem, c0: np.ndarray) -> tuple[Any, float]:
    """pink on TIAGo's URDF with a planar (holonomic x, y, yaw) root joint, reduced to the
    chain; returns the solve function and the largest difference between its gripper pose and
    endoik's at random joints with the base at rest (a check that both are the same arm).
    Raises ImportError when pink, Pinocchio or daqp is missing."""
    import pink
    import pinocchio as pin
    import qpsolvers
    from pink.tasks import FrameTask

    from endoik.models.robots import example_robot_data

    if "daqp" not in qpsolvers.available_solvers:
        raise ImportError("daqp")
    path = example_robot_data("tiago_description/robots/tiago.urdf")
    full = pin.buildModelFromUrdf(str(path), pin.JointModelPlanar())
    lock = [full.getJointId(nm) for nm in full.names[1:] if nm != "root_joint"
            and nm not in CHAIN]
    model = pin.buildReducedModel(full, lock, pin.neutral(full))
    assert list(model.names[1:]) == ["root_joint", *CHAIN], list(model.names)
    data = model.createData()
    fid = model.getFrameId(TIP)
    mb = pr.m * pr.b

    def q_of(x: np.ndarray, base: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
        return np.concatenate([[base[0], base[1], np.cos(base[2]), np.sin(base[2])], x])

    def fk(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q)
        return np.asarray(data.oMf[fid].homogeneous)

    rng = np.random.default_rng(7)
    dev = 0.0
    for _ in range(5):
        c = c0.copy()
        c[mb:] = random_configurations(pr, 1, int(rng.integers(1 << 30)))[0, mb:]
        dev = max(dev, float(np.max(np.abs(fk(q_of(c[mb:])) - pr.pose(c)))))
    task = FrameTask(TIP, position_cost=1.0, orientation_cost=1.0)
    start = q_of(c0[mb:])

    def run(target: np.ndarray) -> dict[str, Any]:
        conf = pink.Configuration(model, data, start.copy())
        task.set_target(pin.SE3(target[:3, :3].copy(), target[:3, 3].copy()))
        it, err = 0, pose_error(fk(conf.q), target)
        logging.disable(logging.WARNING)  # pink warns of each joint past its limits
        try:
            while err > TOL and it < MAX_ITER:
                v = pink.solve_ik(conf, [task], 1.0, solver="daqp", damping=KAPPA, limits=[],
                                  safety_break=False)
                conf.integrate_inplace(v, 1.0)
                it += 1
                err = pose_error(fk(conf.q), target)
        finally:
            logging.disable(logging.NOTSET)
        q = np.asarray(conf.q, dtype=float)
        return {"q": q, "success": err <= TOL, "iterations": it, "error": err,
                "base": (float(q[0]), float(q[1]), float(np.arctan2(q[3], q[2])))}

    return run, dev


# --- the benchmark ---------------------------------------------------------------------------
def _med(values: list[float]) -> float:
    return statistics.median(values) if values else float("nan")


def bench_robots(P: int, seed: int, scale: float = CONTROL_SCALE) -> dict[str, Any]:
    pr, c0 = tiago_problem()
    C = random_configurations(pr, P, seed, scale)
    targets = [pr.pose(c) for c in C]
    out: dict[str, Any] = {"poses": P, "seed": seed, "control_scale": scale, "solvers": {},
                           "skipped": []}
    rows = []

    peers_: dict[str, Any] = {}  # the peers timed beside endoik in every order
    solve = endoik_solver(pr, c0)
    solve(targets[0])  # the kernels compiled or loaded from the cache
    res, times = [], []
    for T in targets:
        t = timed(lambda T=T: solve(T), 1)
        res.append(t["out"])
        times.append(t)
    true_pose = TruePose(pr)
    on_map = [float(np.linalg.norm(pr.error(r.c, T))) <= TOL
              for r, T in zip(res, targets, strict=True)]
    ok = [pose_error(true_pose(r.c), T) <= TOL for r, T in zip(res, targets, strict=True)]
    lim = sum(within_limits(pr, r.x) for r, o in zip(res, ok, strict=True) if o)
    rec = {"success": int(sum(ok)), "success_on_map": int(sum(on_map)),
           "converged": int(sum(r.converged for r in res)),
           "refined": int(sum(r.problem.steps != pr.steps for r in res)),
           "cpu_ms": _med([t["cpu"] * 1e3 for t in times]),
           "wall_ms": _med([t["wall"] * 1e3 for t in times]),
           "iterations": _med([r.iterations for r in res]),
           "within_limits": int(lim), "status": [str(r.status) for r in res]}
    out["solvers"]["endoik"] = rec
    rows.append(["endoik, SRI(1e-3), adaptive step", "unicycle (nonholonomic)",
                 f"{sum(ok)}/{P}", f"{sum(on_map)}/{P}" + (f" ({rec['refined']} solved on "
                                                          "a refined grid)" if rec["refined"]
                                                          else ""),
                 rec["cpu_ms"], rec["wall_ms"], rec["iterations"],
                 f"{lim}/{sum(ok)}", "drivable: the unicycle's own path"])

    try:
        dev = check_casadi_map(pr, C[:5])
        assert dev <= 1e-10, f"CasADi's K(c) differs from endoik's by {dev:.3g}"
        run, t_map, t_set = ipopt_solver(pr, c0)
        run(targets[0])
        res_i, times_i = [], []
        for T in targets:
            t = timed(lambda T=T: run(T), 1)
            res_i.append(t["out"])
            times_i.append(t)
        errs = [float(np.linalg.norm(pr.error(r["c"], T)))
                for r, T in zip(res_i, targets, strict=True)]
        true_errs = [pose_error(true_pose(r["c"]), T) for r, T in zip(res_i, targets,
                                                                       strict=True)]
        ok_i = [e <= TOL for e in true_errs]
        lim_i = sum(within_limits(pr, r["c"][pr.m * pr.b:])
                    for r, o in zip(res_i, ok_i, strict=True) if o)
        rec = {"success": int(sum(ok_i)), "success_on_map": int(sum(e <= TOL for e in errs)),
               "ipopt_success": int(sum(r["success"] for r in res_i)),
               "cpu_ms": _med([t["cpu"] * 1e3 for t in times_i]),
               "wall_ms": _med([t["wall"] * 1e3 for t in times_i]),
               "iterations": _med([r["iterations"] for r in res_i]),
               "within_limits": int(lim_i), "map_build_s": t_map, "ipopt_setup_s": t_set,
               "max_map_deviation": dev, "errors": errs, "true_errors": true_errs}
        out["solvers"]["ipopt"] = rec
        peers_["IPOPT"] = run
        rows.append([f"CasADi + IPOPT, min-norm s.t. pose (SX map {t_map:.1f} s, "
                     f"IPOPT set-up {t_set:.1f} s)", "unicycle (nonholonomic)",
                     f"{sum(ok_i)}/{P}", f"{rec['success_on_map']}/{P}", rec["cpu_ms"],
                     rec["wall_ms"], rec["iterations"],
                     f"{lim_i}/{sum(ok_i)}", "drivable: the unicycle's own path"])
    except ImportError as exc:
        out["skipped"].append(f"casadi not installed ({exc}): IPOPT skipped")

    try:
        run_p, dev_p = pink_solver(pr, c0)
        assert dev_p <= 1e-10, f"pink's arm differs from endoik's by {dev_p:.3g}"
        res_p, times_p = [], []
        for T in targets:
            t = timed(lambda T=T: run_p(T), 1)
            res_p.append(t["out"])
            times_p.append(t)
        ok_p = [r["success"] for r in res_p]
        lim_p = sum(within_limits(pr, r["q"][4:]) for r, o in zip(res_p, ok_p, strict=True)
                    if o)
        side = [abs(r["base"][1]) for r, o in zip(res_p, ok_p, strict=True) if o]
        yaw = [abs(r["base"][2]) for r, o in zip(res_p, ok_p, strict=True) if o]
        sideways = sum(s > 0.01 for s in side)
        rec = {"success": int(sum(ok_p)), "cpu_ms": _med([t["cpu"] * 1e3 for t in times_p]),
               "wall_ms": _med([t["wall"] * 1e3 for t in times_p]),
               "iterations": _med([r["iterations"] for r in res_p]),
               "within_limits": int(lim_p), "max_arm_deviation": dev_p,
               "lateral_m": side, "yaw_rad": yaw, "lateral_over_1cm": int(sideways),
               "bases": [r["base"] for r in res_p]}
        out["solvers"]["pink"] = rec
        peers_["pink"] = run_p
        rows.append([f"pink {_version('pin-pink')} FrameTask, daqp, damping 1e-3",
                     "planar joint (holonomic)", f"{sum(ok_p)}/{P}", "(no motion)",
                     rec["cpu_ms"],
                     rec["wall_ms"], rec["iterations"], f"{lim_p}/{sum(ok_p)}",
                     f"base moves sideways by {_med(side):.2f} m median ({max(side, default=0):.2f}"
                     f" max; {sideways}/{sum(ok_p)} over 1 cm), turns {_med(yaw):.2f} rad "
                     "median: no straight diff-drive motion"])
    except ImportError as exc:
        out["skipped"].append(f"pink, Pinocchio or daqp not installed ({exc}): pink skipped")

    for line in out["skipped"]:
        print(line)
    text = table(
        f"Table R1. TIAGo, 6-D pose task, {P} random reachable poses (seed {seed}, controls "
        f"of scale {scale:g}): "
        f"Fourier order 1 on T = 2, 100 RK4 steps, tol {TOL:g} on ||(p - p_d, log(R_d' R))||, "
        f"from start_configuration; success: the true motion (solve_ivp) reaches the pose "
        "(pink: Pinocchio's FK at its configuration); CPU and wall ms are medians per solve",
        ["solver", "base", "success", "on the 100-step RK4 map", "CPU ms", "wall ms",
         "iterations",
         "joints within limits", "base motion"], rows)
    if peers_:
        cmp = compare({"endoik": solve, **peers_}, {n: targets for n in ("endoik", *peers_)})
        out["orders"] = cmp.as_dict()
        text += "\n\n" + cmp.text(f"Table R1b. The same {P} poses, CPU us per solve in each "
                                   "order (back to back either way, interleaved pose by pose "
                                   "and in blocks of 10)")
        print(text.split("\n\n")[-1], flush=True)
    out["text"] = text
    return out


def _version(dist: str) -> str:
    import importlib.metadata

    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="bench-out", help="folder for bench_robots.json "
                    "[bench-out]")
    ap.add_argument("--poses", type=int, default=100, help="random reachable poses [100]")
    ap.add_argument("--seed", type=int, default=11, help="seed of the poses [11]")
    ap.add_argument("--control-scale", type=float, default=CONTROL_SCALE,
                    help=f"standard deviation of the random control coefficients "
                    f"[{CONTROL_SCALE}]")
    ap.add_argument("--quick", action="store_true", help="10 poses")
    args = ap.parse_args(argv)
    P = 10 if args.quick else args.poses
    t_all = time.perf_counter()
    print(f"TIAGo pose benchmark on {os.cpu_count()} CPUs, {P} poses, load {load():.2f}",
          flush=True)
    result: dict[str, Any] = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(),
                    "python": sys.version.split()[0], "endoik": ek.__version__,
                    "load_at_start": os.getloadavg()},
        "settings": {"tol": TOL, "max_iter": MAX_ITER, "kappa": KAPPA,
                     "control_scale": args.control_scale, "limit_margin": LIMIT_MARGIN},
        "command": " ".join(["python benchmarks/bench_robots.py", *(argv if argv is not None
                                                                    else sys.argv[1:])]),
    }
    result["robots"] = bench_robots(P, args.seed, args.control_scale)
    result["load_at_end"] = os.getloadavg()
    result["total_s"] = time.perf_counter() - t_all
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_robots.json").write_text(json.dumps(result, indent=1, default=float))
    print(f"\nwrote {out / 'bench_robots.json'} ({result['total_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
