"""Learning on the MuJoCo plant: trials to 1 mm per mismatch level, beside the open-loop miss.

The plant is :class:`endoik.learning.mujoco.MujocoPlant` for ``unicycle-2r`` (nominal wheel
radius 0.1 m, track 0.4 m), the horizon T = 8 s, the controls on the rest-to-rest basis
``{sin(k pi t / T), k = 1, 2, 3}`` (zero at 0 and T), 400 RK4 steps, three targets. Trial 0 is
endoik's converged plan on the model; then the paper's update (11) with ``L = J^SRI`` (eq. 13;
h = 1, kappa = 0.1), the error measured on the plant, relative to the measured start posture.

Mismatch levels:

- ``exact``: the model's geometry; what is left is dynamics (servo and wheel-loop lag, contact);
- ``calibration``: wheel radii +3 % / +2 %, track +2 %, 0.01 rad offset on every arm joint;
- ``slip``: the same on a slippery floor (friction 0.12);
- ``no-integral``: calibration errors with a wheel-speed loop without integral action (P only);
- ``noisy``: calibration errors with 2 mm sensor noise, a 5 mm / 0.5 degree reset error and the
  friction varying 10 % from trial to trial: 15 trials, the residual (rms over the last 5)
  beside the spread of 5 repeated identical plays of the open-loop plan, for the model
  Jacobian and the Broyden (secant) operator, and for the model Jacobian without the measured
  start posture (the error taken in the world frame).

The first three levels are also run on ``unicycle-3r`` (targets in 3-D, the arm in gravity on
its servos), and on TIAGo (``tiago``, its arm driven: the URDF chain on the plant's
differential drive, the 6-D pose task measured as 4x4 poses; T = 4 s, the same rest-to-rest
basis, 200 RK4 steps, two targets from the home pose; ``joint-offsets`` is the 0.01 rad
offsets alone). For TIAGo the error norm is that of the 6-D task error (m and rad).

Run ``python benchmarks/bench_learning.py [--out DIR] [--figure PNG] [--only-tiago]``; it
prints the tables and writes ``DIR/bench_learning.json`` (and the figure of the measured error
per trial); ``--only-tiago`` runs the TIAGo rows alone (to ``DIR/bench_learning_tiago.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

import endoik as ek
from endoik.learning import Broyden, Learner
from endoik.learning.learner import run
from endoik.learning.mujoco import MujocoPlant
from endoik.models import unicycle_2r, unicycle_3r

T = 8.0
TARGETS = [(3.0, 1.0), (2.5, -1.5), (3.5, 0.5)]
CALIBRATION = {"wheel_scale": (1.03, 1.02), "track_scale": 1.02, "joint_offsets": (0.01, 0.01)}
LEVELS: dict[str, dict[str, Any]] = {
    "exact": {},
    "calibration": CALIBRATION,
    "slip": {**CALIBRATION, "friction": 0.12},
    "no-integral": {**CALIBRATION, "ki": 0.0},
}
NOISY = {**CALIBRATION, "noise": 0.002, "reset_pos": 0.005, "reset_angle": math.radians(0.5),
         "friction_var": 0.1}
#: Done-when budgets of trials to 1 mm per level.
BUDGET = {"exact": 3, "calibration": 3, "slip": 5, "no-integral": 8}


TARGETS_3R = [(2.5, 1.0, 0.6), (3.0, -1.0, 0.3)]
CALIBRATION_3R = {**CALIBRATION, "joint_offsets": (0.01, 0.01, 0.01)}


def problem(model: ek.Model | None = None, horizon: float = T, steps: int = 400
            ) -> ek.Problem:
    t = sp.Symbol("t")
    basis = ek.Basis.from_functions([sp.sin(k * sp.pi * t / horizon) for k in (1, 2, 3)], t=t,
                                    T=horizon)
    return ek.Problem(model or unicycle_2r(), basis, steps=steps)


#: TIAGo's targets: the home pose's position moved by these (m), its rotation kept.
TIAGO_SHIFTS = [(0.1, 0.05, -0.03), (0.4, -0.2, 0.05)]
TIAGO_OFFSETS = (0.0,) + (0.01,) * 7  # the torso lift exact, 0.01 rad on each arm joint
TIAGO_LEVELS: dict[str, dict[str, Any]] = {
    "exact": {},
    "joint-offsets": {"joint_offsets": TIAGO_OFFSETS},
    "calibration": {**CALIBRATION, "joint_offsets": TIAGO_OFFSETS},
    "no-integral": {**CALIBRATION, "joint_offsets": TIAGO_OFFSETS, "ki": 0.0},
}


def tiago(trials: int = 8) -> list[dict[str, Any]]:
    """TIAGo (driven arm) on the plant: trials to 1e-3 of the 6-D error per mismatch level."""
    from endoik.models.mounting import start_configuration

    pr = problem(ek.models.get("tiago"), horizon=4.0, steps=200)
    home = pr.pose(start_configuration(pr))
    rows = []
    for shift in TIAGO_SHIFTS:
        target = home.copy()
        target[:3, 3] += shift
        plan = ek.solve(pr, target, tol=1e-9)
        for name, knobs in TIAGO_LEVELS.items():
            lr = Learner(pr, target, plan.c, tol=1e-4, max_trials=trials)
            res = run(lr, MujocoPlant(pr, **knobs))
            errs = [float(e) for e in res.error_norms]
            rows.append({"level": name, "shift": list(shift), "plan": plan.status.value,
                         "open_loop": errs[0], "errors": errs,
                         "trials_to_1e-3": trials_to(errs, 1e-3)})
    return rows


def print_tiago(rows: list[dict[str, Any]]) -> None:
    print(f"\ntiago (6-D error; shifts {TIAGO_SHIFTS})")
    for name in TIAGO_LEVELS:
        sel = [r for r in rows if r["level"] == name]
        miss = [1e3 * r["open_loop"] for r in sel]
        tt = [r["trials_to_1e-3"] for r in sel]
        print(f"{name:14s} {min(miss):8.1f} - {max(miss):<8.1f} (1e-3) "
              f"{', '.join('-' if k is None else str(k) for k in tt):>10s}   "
              + " | ".join(" ".join(f"{1e3 * e:.3g}" for e in r["errors"]) for r in sel))


def spatial(trials: int = 10) -> list[dict[str, Any]]:
    """unicycle-3r (the arm in gravity on its servos): calibration errors, with and without
    the wheel loop's integral action."""
    pr = problem(unicycle_3r())
    rows = []
    for name, knobs in (("exact", {}), ("calibration", CALIBRATION_3R),
                        ("no-integral", {**CALIBRATION_3R, "ki": 0.0})):
        for target in TARGETS_3R:
            lr = Learner(pr, target, tol=1e-4, max_trials=trials)
            res = run(lr, MujocoPlant(pr, **knobs))
            errs = [float(e) for e in res.error_norms]
            rows.append({"level": name, "target": list(target), "open_loop_mm": 1e3 * errs[0],
                         "errors_mm": [1e3 * e for e in errs],
                         "trials_to_1mm": trials_to(errs, 1e-3)})
    return rows


def trials_to(errors: list[float], level: float) -> int | None:
    """Learning trials (updates) until the measured error is below ``level`` (0: the plan)."""
    return next((k for k, e in enumerate(errors) if e < level), None)


def repeatable(pr: ek.Problem, plans: dict[tuple[float, float], np.ndarray],
               trials: int = 10) -> list[dict[str, Any]]:
    rows = []
    for name, knobs in LEVELS.items():
        for target in TARGETS:
            plant = MujocoPlant(pr, seed=0, **knobs)
            lr = Learner(pr, target, plans[target], tol=1e-4, max_trials=trials)
            res = run(lr, plant)
            errs = [float(e) for e in res.error_norms]
            rows.append({"level": name, "target": list(target), "open_loop_mm": 1e3 * errs[0],
                         "errors_mm": [1e3 * e for e in errs],
                         "trials_to_1mm": trials_to(errs, 1e-3)})
    return rows


def noisy(pr: ek.Problem, plans: dict[tuple[float, float], np.ndarray], trials: int = 15,
          probe: int = 5) -> list[dict[str, Any]]:
    rows = []
    for target in TARGETS:
        for op in ("model", "broyden", "model, start not measured"):
            sim = MujocoPlant(pr, seed=1, **NOISY)
            plant: Any = sim if "start" not in op else (lambda trial, sim=sim: sim(trial).value)
            lr = Learner(pr, target, plans[target], tol=1e-4, max_trials=trials, probe=probe,
                         operator=Broyden() if op == "broyden" else "model", window=100)
            # the open-loop spread: `probe` identical plays of the plan (trial 0)
            res = run(lr, plant)
            errs = [float(e) for e in res.error_norms]
            plays0 = [float(np.linalg.norm(p["e"])) for p in res.history[0]["plays"]]
            es0 = np.array([p["e"] for p in res.history[0]["plays"]])
            spread0 = float(np.sqrt(np.sum((es0 - es0.mean(0)) ** 2) / (len(es0) - 1)))
            last = np.array(errs[-5:])
            rows.append({"target": list(target), "operator": op,
                         "open_loop_mm": 1e3 * float(np.mean(plays0)),
                         "spread_mm": 1e3 * spread0,
                         "residual_rms_mm": 1e3 * float(np.sqrt(np.mean(last ** 2))),
                         "max_mm_after_0": 1e3 * max(errs[1:]),
                         "errors_mm": [1e3 * e for e in errs], "status": str(res.status)})
    return rows


def contraction(pr: ek.Problem, plans: dict[tuple[float, float], np.ndarray],
                eps: float = 1e-4) -> list[dict[str, Any]]:
    """The contraction of trial 1 -> 2 beside the linearised map ``I - J_p J^SRI``: ``J_p`` the
    simulated plant's Jacobian by central differences (2 s plays), at trial 1's ``c``."""
    from endoik.learning import Trial

    target = TARGETS[0]
    rows = []
    for name in ("calibration", "no-integral"):
        plant = MujocoPlant(pr, **LEVELS[name])
        lr = Learner(pr, target, plans[target], tol=1e-9, max_trials=3)
        res = run(lr, plant)
        c1, e1 = res.history[1]["c"], res.history[1]["e"]

        def measure(c: np.ndarray, plant: MujocoPlant = plant) -> np.ndarray:
            trial = Trial(index=0, play=0, c=c, problem=pr, target=pr.target(target))
            return np.asarray(plant(trial).value)

        Jp = np.column_stack([(measure(c1 + eps * d) - measure(c1 - eps * d)) / (2 * eps)
                              for d in np.eye(pr.s)])
        _, J = pr.error_and_jacobian(c1, target)
        L = np.eye(pr.dim) - Jp @ ek.SRI(0.1).matrix(J)
        rows.append({"level": name, "observed": float(res.error_norms[2] / res.error_norms[1]),
                     "predicted": float(np.linalg.norm(L @ e1) / np.linalg.norm(e1)),
                     "rho": float(max(abs(np.linalg.eigvals(L)))),
                     "norm": float(np.linalg.norm(L, 2)),
                     "jacobian_mismatch": float(np.linalg.norm(Jp - J) / np.linalg.norm(J))})
    return rows


def timings(pr: ek.Problem, plan: np.ndarray, target: tuple[float, float]) -> dict[str, float]:
    plant = MujocoPlant(pr, **CALIBRATION)
    lr = Learner(pr, target, plan, tol=1e-9)
    trial = lr.ask()
    t0 = time.perf_counter()
    m = plant(trial)
    trial_s = time.perf_counter() - t0
    # one update: the measured error, the model Jacobian, the SRI step, the dry run
    reps = 20
    clones = [Learner(pr, target, plan, tol=1e-9, _state=lr.to_dict()) for _ in range(reps)]
    t0 = time.perf_counter()
    for clone in clones:
        clone.tell(m.value, m.start)
    update_s = (time.perf_counter() - t0) / reps
    return {"trial_s": trial_s, "simulated_s": T + plant.settle, "update_ms": 1e3 * update_s}


def figure(rows: list[dict[str, Any]], noisy_rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = {"exact": "C0", "calibration": "C1", "slip": "C2", "no-integral": "C3"}
    for row in rows:
        first = row["target"] == list(TARGETS[0])
        axes[0].semilogy(row["errors_mm"], "o-", color=colours[row["level"]], ms=3,
                         label=row["level"] if first else None)
    axes[0].axhline(1.0, color="k", lw=0.8, ls="--")
    axes[0].set(xlabel="trial (0: the open-loop plan)", ylabel="measured miss at T (mm)",
                title="repeatable plants, 3 targets")
    axes[0].legend()
    for row in noisy_rows:
        style, colour = {"model": ("-", "C0"), "broyden": (":", "C3")}.get(
            row["operator"], ("--", "C7"))
        axes[1].semilogy(row["errors_mm"], style, marker="o", ms=3, color=colour,
                         label=row["operator"] if row["target"] == list(TARGETS[0]) else None)
    spread = float(np.mean([r["spread_mm"] for r in noisy_rows if r["operator"] == "model"]))
    axes[1].axhline(spread, color="k", lw=0.8, ls="--", label="open-loop spread (from start)")
    axes[1].set(xlabel="trial", title="noisy plant (2 mm, 5 mm / 0.5 deg reset, friction 10 %)")
    axes[1].legend()
    fig.suptitle("endoik learning on the MuJoCo plant (unicycle-2r, T = 8 s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out", help="folder for bench_learning.json")
    ap.add_argument("--figure", help="write the figure of the measured error per trial here")
    ap.add_argument("--only-tiago", action="store_true", help="run the TIAGo rows alone")
    args = ap.parse_args()
    out = Path(args.out)
    if args.only_tiago:
        rows_tiago = tiago()
        print_tiago(rows_tiago)
        out.mkdir(parents=True, exist_ok=True)
        (out / "bench_learning_tiago.json").write_text(json.dumps(rows_tiago, indent=1))
        return
    pr = problem()
    plans = {tg: ek.solve(pr, tg, tol=1e-9).c for tg in TARGETS}
    rows = repeatable(pr, plans)
    noisy_rows = noisy(pr, plans)
    times = timings(pr, plans[TARGETS[0]], TARGETS[0])
    rows_3r = spatial()
    rows_tiago = tiago()
    contr = contraction(pr, plans)
    print(f"{'level':12s} {'open-loop miss (mm)':>22s} {'trials to 1 mm':>16s} {'budget':>7s}")
    for name in LEVELS:
        sel = [r for r in rows if r["level"] == name]
        miss = [r["open_loop_mm"] for r in sel]
        tt = [r["trials_to_1mm"] for r in sel]
        print(f"{name:12s} {min(miss):10.1f} - {max(miss):<9.1f} "
              f"{', '.join('-' if k is None else str(k) for k in tt):>16s} {BUDGET[name]:>7d}")
    print("\nunicycle-3r")
    for name in ("exact", "calibration", "no-integral"):
        sel = [r for r in rows_3r if r["level"] == name]
        miss = [r["open_loop_mm"] for r in sel]
        tt = [r["trials_to_1mm"] for r in sel]
        print(f"{name:12s} {min(miss):10.1f} - {max(miss):<9.1f} "
              f"{', '.join('-' if k is None else str(k) for k in tt):>16s} {BUDGET[name]:>7d}")
    print_tiago(rows_tiago)
    print(f"\n{'target':12s} {'operator':26s} {'open loop':>9s} {'spread':>7s} "
          f"{'residual':>8s} {'ratio':>6s} {'max':>7s} (mm)")
    for r in noisy_rows:
        print(f"{tuple(r['target'])!s:12s} {r['operator']:26s} {r['open_loop_mm']:9.1f} "
              f"{r['spread_mm']:7.2f} {r['residual_rms_mm']:8.2f} "
              f"{r['residual_rms_mm'] / r['spread_mm']:6.2f} {r['max_mm_after_0']:7.2f}")
    print("\ncontraction trial 1 -> 2 at target", TARGETS[0])
    for r in contr:
        print(f"{r['level']:12s} observed {r['observed']:.4f}  ||L e1||/||e1|| "
              f"{r['predicted']:.4f}  rho(L) {r['rho']:.4f}  ||L|| {r['norm']:.4f}  "
              f"||J_p - J|| / ||J|| {r['jacobian_mismatch']:.3f}")
    print(f"\none trial: {times['trial_s']:.3f} s of computing for {times['simulated_s']:.1f} s "
          f"simulated; one update: {times['update_ms']:.3f} ms")
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_learning.json").write_text(json.dumps(
        {"repeatable": rows, "unicycle-3r": rows_3r, "tiago": rows_tiago, "noisy": noisy_rows,
         "contraction": contr, "timings": times,
         "machine": platform.processor() or platform.machine(),
         "python": platform.python_version()}, indent=1))
    if args.figure:
        figure(rows, noisy_rows, Path(args.figure))


if __name__ == "__main__":
    main()
