"""Motions a robot can execute, with the default settings: TIAGo and a Panda on a unicycle.

Each robot is built as a user would build it, with nothing but the defaults: the catalogue's
``tiago()`` and ``from_urdf(<example-robot-data's panda.urdf>, tip="panda_hand_tcp",
base_link="panda_link0")`` on the unicycle, both with a driven arm, and ``Problem(model)``:
joint limits on, rest-to-rest basis, the start state at the robot's home, timed to its speed
limits (``T="auto"``), solved by ``solve(problem, pose)`` (adaptive step). The targets are
random poses reachable within the limits: the end-effector pose of a random platform pose
(``|x|, |y| <= 1`` m, ``|theta| <= pi/2``) and random joints inside their limits (5 % away
from each end), seeded.

Every converged motion is then checked independently of the solver: the motion is integrated
again by SciPy (:func:`endoik.io.export.integrate_motion`, DOP853 at rtol 1e-10) at 1,000 times
on ``[0, T]``, and on those samples

- every joint is within its URDF position limits,
- every joint's velocity (``q' = G(q) u`` evaluated by SymPy's ``lambdify`` of the model) is
  within its URDF velocity limit (and the platform's ``v``, ``w`` within the declared ones),
- the motion starts at the start state,
- the controls and the joint velocities are zero at 0 and T (to 1e-9),
- the end pose reaches the target (position and rotation error below 1e-5),
- the largest velocity ratio (speed over its limit) is within 1 % of 1 (the timing).

Run ``python benchmarks/bench_motions.py --poses 50 --out bench-out``; it prints one table per
robot and writes ``bench-out/bench_motions.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp
from scipy.spatial.transform import Rotation

import endoik as ek
from endoik.io.export import integrate_motion
from endoik.models import from_urdf, tiago
from endoik.models.robots import example_robot_data
from endoik.problem import robot

#: Sample times of the independent check.
SAMPLES = 1000
#: A control or joint velocity at 0 or T counts as zero below this.
REST_TOL = 1e-9
#: Slack on a position or velocity limit (rounding of the integrator's samples).
LIMIT_TOL = 1e-9
#: The end pose's position (m) and rotation (rad) error allowed on the integrated motion.
POSE_TOL = 1e-5
PANDA_URDF = "panda_description/urdf/panda.urdf"


def panda() -> ek.Model:
    """example-robot-data's Panda mounted on the unicycle, tip ``panda_hand_tcp``."""
    return from_urdf(example_robot_data(PANDA_URDF), tip="panda_hand_tcp",
                     base_link="panda_link0")


ROBOTS = {"tiago": tiago, "panda-unicycle": panda}


def random_poses(model: ek.Model, count: int, seed: int) -> list[np.ndarray]:
    """Reachable 4x4 poses: the pose of a random platform pose and random in-limit joints."""
    rng = np.random.default_rng(seed)
    names = robot.driven_joints(model)
    lo = np.array([model.limits[nm][0] for nm in names])
    hi = np.array([model.limits[nm][1] for nm in names])
    # the pose at q0 does not depend on the basis: the defaults' size shares the solves' kernels
    basis = ek.Basis.at_rest(robot.DEFAULT_REST_ORDER, T=1.0)
    out = []
    for _ in range(count):
        joints = lo + (hi - lo) * rng.uniform(0.05, 0.95, len(names))
        base = rng.uniform([-1.0, -1.0, -np.pi / 2], [1.0, 1.0, np.pi / 2])
        at = ek.Problem(model, basis, q0=np.concatenate([base, joints]), limits=False,
                        velocity=False)
        out.append(at.pose(np.zeros(at.s)))  # no motion: the pose at q0
    return out


def check_motion(result: ek.SolveResult, target: np.ndarray) -> dict[str, Any]:
    """The independent checks of the module docstring on one converged result."""
    pr = result.problem
    model = pr.model
    ts = np.linspace(0.0, pr.T, SAMPLES)
    q = integrate_motion(pr, result.c, ts)
    u = pr.controls(result.c, ts)
    field = sp.lambdify([list(model.q), list(model.u)], list(model.f.subs(model.params)),
                        modules="numpy")
    qdot = np.column_stack([np.broadcast_to(np.asarray(col, dtype=np.float64), ts.shape)
                            for col in field(list(q.T), list(u.T))])
    names = [str(s) for s in model.q]
    driven = robot.driven_joints(model)
    idx = [names.index(nm) for nm in driven]
    lo = np.array([model.limits[nm][0] for nm in driven])
    hi = np.array([model.limits[nm][1] for nm in driven])
    joints = q[:, idx]
    pos_excess = float(max((joints - hi).max(), (lo - joints).max()))
    vmax_j = model.robot.bounds([f"{nm}_rate" for nm in driven])
    vel_ratio_j = float((np.abs(qdot[:, idx]) / vmax_j).max())
    vmax_u = model.robot.bounds(model.u)
    lim = np.isfinite(vmax_u)
    ratio_u = float((np.abs(u[:, lim]) / vmax_u[lim]).max())
    start = pr.start.q0(model)
    y_T = np.asarray(sp.lambdify([list(model.q)], list(model.k.subs(model.params)),
                                 modules="numpy")(list(q[-1])), dtype=np.float64)
    R = y_T[3:12].reshape(3, 3)
    pos_err = float(np.linalg.norm(y_T[:3] - target[:3, 3]))
    rot_err = float(Rotation.from_matrix(target[:3, :3].T @ R).magnitude())
    rest = float(max(np.abs(u[[0, -1]]).max(), np.abs(qdot[[0, -1]][:, idx]).max()))
    checks = {
        "position_excess": pos_excess, "joint_velocity_ratio": vel_ratio_j,
        "control_ratio": ratio_u, "start_error": float(np.abs(q[0] - start).max()),
        "rest": rest, "position_error": pos_err, "rotation_error": rot_err, "T": pr.T,
    }
    checks["ok"] = bool(pos_excess <= LIMIT_TOL and vel_ratio_j <= 1 + LIMIT_TOL
                        and ratio_u <= 1 + LIMIT_TOL and checks["start_error"] <= 1e-12
                        and rest <= REST_TOL and pos_err <= POSE_TOL and rot_err <= POSE_TOL)
    checks["timed"] = bool(abs(ratio_u - 1.0) <= 0.01)
    return checks


def run(name: str, poses: int, seed: int) -> dict[str, Any]:
    """Solve ``poses`` random reachable poses of robot ``name`` with the defaults; check each."""
    t0 = time.perf_counter()
    model = ROBOTS[name]()
    problem = ek.Problem(model)
    problem.kernels  # noqa: B018
    build_s = time.perf_counter() - t0
    rows = []
    for i, target in enumerate(random_poses(model, poses, seed)):
        t1 = time.perf_counter()
        res = ek.solve(problem, target)
        row: dict[str, Any] = {"pose": i, "status": str(res.status),
                               "iterations": res.iterations,
                               "time_s": time.perf_counter() - t1}
        if res.converged:
            row.update(check_motion(res, target))
        rows.append(row)
        print(f"  {name} {i:3d} {row['status']:>12} it {row['iterations']:5d} "
              f"{row['time_s']:6.2f} s" + (f"  T {row['T']:.3f} s ratio "
                                            f"{row['control_ratio']:.6f} ok {row['ok']}"
                                            if res.converged else ""), flush=True)
    conv = [r for r in rows if r["status"] == "converged"]
    return {
        "robot": name, "model": model.name, "poses": poses, "seed": seed, "build_s": build_s,
        "converged": len(conv), "converged_fraction": len(conv) / poses,
        "all_checks_pass": all(r["ok"] for r in conv),
        "broken_limits": sum(1 for r in conv if not r["ok"]),
        "timed_within_1pct": sum(1 for r in conv if r["timed"]),
        "median_iterations": float(np.median([r["iterations"] for r in rows])),
        "median_time_s": float(np.median([r["time_s"] for r in rows])),
        "worst": {k: float(max(r[k] for r in conv)) for k in (
            "position_excess", "joint_velocity_ratio", "control_ratio", "start_error", "rest",
            "position_error", "rotation_error")} if conv else {},
        "rows": rows,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--robots", nargs="*", default=list(ROBOTS), choices=list(ROBOTS))
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    report = [run(name, args.poses, args.seed) for name in args.robots]
    for r in report:
        print(f"{r['robot']}: converged {r['converged']}/{r['poses']} "
              f"({100 * r['converged_fraction']:.0f} %), checks pass on every converged: "
              f"{r['all_checks_pass']} (broken: {r['broken_limits']}), timed within 1 %: "
              f"{r['timed_within_1pct']}, median {r['median_iterations']:.0f} iterations, "
              f"{r['median_time_s']:.2f} s; worst {r['worst']}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_motions.json").write_text(json.dumps(report, indent=1))
    ok = all(r["converged_fraction"] >= 0.9 and r["all_checks_pass"] for r in report)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
