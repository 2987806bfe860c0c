"""Collision-constrained whole-body motions: success over targets per example scene, and the
time per solve of the TIAGo shelf reach.

For each scene (``examples/scenes``), targets are drawn in the region the scene is about (the
shelf's compartment, the table behind the doorway, the top of the box); a target counts when its
goal configuration is collision-free (the free solve's final posture clears every scene body by
the margin, checked with coal at t = T). Each counted target is solved with the default settings
(``ek.Collision(scene)`` with margin 0.02 m, the model's joint limits, SRI(1e-3) and the adaptive
step of the examples) and the converged motions are re-checked on 2,000 samples of the motion
integrated by SciPy (DOP853): robot poses from endoik's chain evaluation of the integrated
postures, distances by coal (the self pairs once: with static arm joints the robot moves
rigidly with its platform). Time per solve (CPU time): the shelf reach solved again with the
problem and kernels warm.

The active cases (:data:`ACTIVE`) keep only targets whose free motion collides (its true
clearance on 400 samples below the margin) while its goal clears: the constraint must bend the
motion. They use the robot defaults (the arm driven), so the self pairs are checked at every
sample too.

Run: python benchmarks/bench_collision.py [--targets 20] [--cases ...] [--out DIR] [--kappa K ...]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

import endoik as ek
from endoik.constraints import bind, model_limits

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "examples" / "scenes"
SETTINGS = {"inverse": ek.SRI(1e-3), "step": ek.AdaptiveStep(h0=1.0, h_max=1.0), "tol": 1e-6,
            "max_iter": 300}


def pose(xyz: tuple[float, float, float], down: bool = False) -> np.ndarray:
    """A 4x4 target at ``xyz``: the tool pointing forward (TIAGo) or its x axis down (UR5)."""
    T = np.eye(4)
    if down:
        T[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
    T[:3, 3] = xyz
    return T


def within(x: tuple[float, float], y: tuple[float, float], z: tuple[float, float],
           down: bool = False) -> object:
    """Targets drawn uniformly in the box ``x`` x ``y`` x ``z`` (:func:`pose` at the point)."""
    return lambda r: pose((r.uniform(*x), r.uniform(*y), r.uniform(*z)), down=down)


CASES: dict[str, tuple[str, str, object]] = {
    "tiago-shelf": ("tiago", "shelf.toml", within((1.45, 1.55), (-0.2, 0.2), (0.8, 0.9))),
    "tiago-doorway": ("tiago", "doorway.toml", within((2.35, 2.5), (-0.3, 0.3), (0.82, 0.9))),
    "ur5-box": ("ur5-car", "box.toml", within((1.95, 2.15), (-0.2, 0.2), (0.5, 0.6), down=True)),
}

#: Cases where the free motion collides and the constraint is active: TIAGo with its arm
#: driven from the start state (the robot defaults), reaching low in the shelf's compartment,
#: its free motion swinging the hand through the middle board, or reaching the table behind
#: the doorway, its free motion sweeping the hand through the table (or a wall); the UR5 on
#: its car (the robot defaults too) reaching down just above and beyond the box, where few
#: targets have a free motion that collides and a goal posture clear of the box.
ACTIVE: dict[str, tuple[str, str, object]] = {
    "tiago-shelf-active": ("tiago", "shelf.toml",
                           within((1.45, 1.55), (-0.2, 0.2), (0.75, 0.85))),
    "tiago-doorway-active": ("tiago", "doorway.toml",
                             within((2.35, 2.5), (-0.3, 0.3), (0.76, 0.9))),
    "ur5-box-active": ("ur5-car", "box.toml",
                       within((2.0, 2.2), (-0.2, 0.2), (0.4, 0.5), down=True)),
}


#: Further starts (``restarts=``) for a target the first start does not reach.
RESTARTS = 4


def problems(model_name: str, scene: ek.Scene) -> tuple[ek.Problem, ek.Problem]:
    # the static-arm formulation the numbers of docs/benchmarks.md were measured on
    model = ek.models.get(model_name, arm="static")
    limits = model_limits(model)
    basis = ek.Basis.fourier(1, T=2.0)
    return (ek.Problem(model, basis, steps=100, constraints=limits, velocity=False),
            ek.Problem(model, basis, steps=100, constraints=[ek.Collision(scene), *limits],
                       velocity=False))


def driven(model_name: str, scene: ek.Scene) -> tuple[ek.Problem, ek.Problem]:
    """The robot defaults (arm driven from its start state, its joint limits, timed to its
    speed limits), without and with the collision constraint."""
    model = ek.models.get(model_name)
    return ek.Problem(model), ek.Problem(model, constraints=[ek.Collision(scene)])


def true_clearance(problem: ek.Problem, c: np.ndarray, con: ek.Collision,
                   samples: int = 2000) -> float:
    """The least (distance - margin) over every pair on ``samples`` times of the motion
    integrated by SciPy (DOP853, from SymPy's G; postures fed to the chain's evaluation)."""
    import sympy as sp

    model = problem.model
    Gf = sp.lambdify(list(model.q), model.G.subs(model.params), "numpy")
    sol = solve_ivp(lambda t, q: np.asarray(Gf(*q), float) @ problem.controls(c, t)[0],
                    (0.0, problem.T), problem.q0, rtol=1e-11, atol=1e-12, method="DOP853",
                    t_eval=np.linspace(0.0, problem.T, samples))
    bc = bind(problem, [con], factor=1)
    fam = bc.families[0]
    mo = bc.motion(c, sensitivities=False)
    mo.q = sol.y.T
    fam.idx = np.arange(samples)
    fam.t = sol.t
    fam.speed = None
    st = fam._state(mo)
    world = np.nonzero(~fam.pself)[0]
    js, ks = np.meshgrid(np.arange(samples), world, indexing="ij")
    fam._fill(st, js.ravel(), ks.ravel())
    own = np.nonzero(fam.pself)[0]
    if not fam.static:  # driven joints: the self pairs change along the motion too
        _, D = fam.pair_distances(sol.y.T, problem.split(c)[1])
        return float(np.min(D) - con.margin)
    # self pairs: with static joints the robot moves rigidly, their distances are constant
    fam._fill(st, np.zeros(own.size, dtype=np.int64), own)
    D = np.concatenate([st["D"][:, world].ravel(), st["D"][0, own]])
    return float(np.min(D) - con.margin)


def goal_clear(problem: ek.Problem, c: np.ndarray, con: ek.Collision) -> bool:
    """Whether the posture at t = T clears every pair by the margin (coal)."""
    bc = bind(problem, [con], factor=1)
    fam = bc.families[0]
    mo = bc.motion(c, sensitivities=False)
    fam.idx = np.array([mo.q.shape[0] - 1])
    fam.t = np.array([problem.T])
    fam.speed = None
    st = fam._state(mo)
    P = len(fam.pairs)
    fam._fill(st, np.zeros(P, dtype=np.int64), np.arange(P))
    return bool(np.min(st["D"]) >= con.margin)


def run_case(name: str, targets: int, seed: int = 0) -> dict[str, object]:
    active = name in ACTIVE
    model_name, scene_file, draw = (ACTIVE if active else CASES)[name]
    scene = ek.Scene.load(SCENES / scene_file)
    free_pr, pr = (driven if active else problems)(model_name, scene)
    con = pr.constraints[0]
    settings = {} if active else SETTINGS
    c0 = None if active else ek.models.start_configuration(pr)
    rng = np.random.default_rng(seed)
    rows = []
    tries = 0
    while len(rows) < targets and tries < 20 * targets:
        tries += 1
        target = draw(rng)  # type: ignore[operator]
        free = ek.solve(free_pr, target, c0, **settings)
        if free.status != ek.Status.CONVERGED or not goal_clear(free.problem, free.c, con):
            continue
        free_clear = true_clearance(free.problem, free.c, con, 400)
        if active and free_clear >= 0:
            continue  # the active cases keep the targets whose free motion collides
        t0 = time.process_time()
        res = ek.solve(pr, target, c0, **settings)
        wall = time.process_time() - t0
        restarted = res.status != ek.Status.CONVERGED
        if restarted and not active:  # where needed: more starts within the joint limits
            res = ek.solve(pr, target, c0, restarts=RESTARTS, **settings)
        clear = true_clearance(res.problem, res.c, con) if res.status == ek.Status.CONVERGED \
            else None
        rows.append({"target": target[:3, 3].round(4).tolist(), "status": res.status.value,
                     "iterations": res.iterations, "free_iterations": free.iterations,
                     "time_s": wall, "restarted": restarted,
                     "free_collides": free_clear < 0, "true_clearance": clear,
                     "binding": list(res.binding)})
        print(f"  {name}: {res.status.value:12s} {res.iterations:4d} it (free "
              f"{free.iterations:4d}) {wall:6.2f} s "
              f"free {'collides' if free_clear < 0 else 'clear   '} "
              f"clearance {clear if clear is None else round(clear, 5)}", flush=True)
    conv = [r for r in rows if r["status"] == "converged"]
    return {"case": name, "targets": len(rows), "drawn": tries, "converged": len(conv),
            "converged_first_start": sum(r["status"] == "converged" and not r["restarted"]
                                         for r in rows),
            "free_collides": sum(bool(r["free_collides"]) for r in rows),
            "converged_in_collision": sum(r["true_clearance"] < -1e-6 for r in conv),
            "min_true_clearance": min((r["true_clearance"] for r in conv), default=None),
            "median_time_s": float(np.median([r["time_s"] for r in rows])) if rows else None,
            "rows": rows}


def warm_time(repeats: int = 5, active: bool = False,
              kappa: float | None = None) -> dict[str, object]:
    """CPU time per solve of the shelf reach, the problem and kernels warm (best and median):
    the static-arm reach between the boards, or (``active``) the driven-arm reach low in the
    compartment whose free motion hits the middle board (with ``SRI(kappa)`` where given,
    else the default inverse)."""
    scene = ek.Scene.load(SCENES / "shelf.toml")
    if active:
        _, pr = driven("tiago", scene)
        c0, target = None, pose((1.533, -0.036, 0.832))
        settings = {} if kappa is None else {"inverse": ek.SRI(kappa)}
    else:
        _, pr = problems("tiago", scene)
        c0, settings, target = ek.models.start_configuration(pr), SETTINGS, \
            pose((1.5, 0.0, 0.85))
    res = ek.solve(pr, target, c0, **settings)
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        res = ek.solve(pr, target, c0, **settings)
        times.append(time.process_time() - t0)
    return {"status": res.status.value, "iterations": res.iterations,
            "binding": list(res.binding), "best_s": min(times),
            "median_s": float(np.median(times))}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--cases", nargs="*", default=[*CASES, *ACTIVE])
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--kappa", type=float, nargs="*", default=[],
                    help="also time the warm active reach with SRI(kappa) for each")
    args = ap.parse_args(argv)
    out: dict[str, object] = {"load": os.getloadavg(), "warm": warm_time(),
                              "warm_active": warm_time(3, active=True)}
    print("warm shelf reach:", out["warm"], flush=True)
    print("warm active shelf reach:", out["warm_active"], flush=True)
    for k in args.kappa:
        out[f"warm_active_sri_{k:g}"] = warm_time(3, active=True, kappa=k)
        print(f"warm active shelf reach, SRI({k:g}):", out[f"warm_active_sri_{k:g}"],
              flush=True)
    for name in args.cases:
        summary = run_case(name, args.targets)
        out[name] = summary
        print(f"{name}: {summary['converged']}/{summary['targets']} converged "
              f"({summary['free_collides']} free solves collide), "
              f"{summary['converged_in_collision']} converged in collision, median "
              f"{summary['median_time_s']} s", flush=True)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_collision.json").write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
