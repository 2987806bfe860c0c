"""The ``constrained`` and ``robots`` families of tools/reliability_campaign.py.

``constrained``: unicycle-2r and the unicycle on Fourier and piecewise bases, coarse and fine
grids, with one or two of: an obstacle of tiny radius (0.005-0.05) placed just beside the path
of a configuration ``c_true`` (0.002-0.05 from it), a state bound on ``theta`` within
0.001-0.05 of ``c_true``'s range, control bounds 0.1-5 % above ``c_true``'s largest controls,
joint limits 0.001-0.05 around ``c_true``'s joints. A reachable target is ``c_true``'s output
(its motion keeps every constraint, checked densely); an unreachable one lies beyond what the
control bound on the speed lets the platform and the arm reach.

``robots``: TIAGo and the UR5 on a car with the position task, a Fourier basis, no limits,
three targets per chunk (the RK4 grid's end of a configuration near the start, or 4-6 m up)
solved by one ``solve_many`` call; the judge's ``k`` is compared with
Pinocchio's forward kinematics of the URDF at the end of each converged motion.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from reliability_cases import guarded, judge_status, strategy
from reliability_judge import dense_motion

import endoik as ek
from endoik.models import get

_PROBLEMS: dict[Any, Any] = {}


def _obstacle(mo: dict[str, Any], rng: np.random.Generator) -> dict[str, Any] | None:
    """A disc of tiny radius just beside the sampled path (None where none clears it)."""
    n = len(mo["t"])
    r = float(rng.choice([0.005, 0.02, 0.05]))
    d = float(rng.choice([0.002, 0.01, 0.05]))
    p = mo["q"][:, :2]
    for _ in range(6):
        k = int(rng.integers(n // 5, 4 * n // 5))
        v = p[min(k + 1, n - 1)] - p[max(k - 1, 0)]
        if not np.linalg.norm(v) > 1e-9:
            continue
        nrm = np.array([-v[1], v[0]]) / np.linalg.norm(v)
        for sign in (1.0, -1.0):
            c = p[k] + sign * nrm * (r + d)
            if float(np.min(np.linalg.norm(p - c, axis=1))) > r + 1e-4:
                return {"kind": "obstacle", "center": [float(c[0]), float(c[1])], "radius": r}
    return None


def _constraints(name: str, mo: dict[str, Any], rng: np.random.Generator
                 ) -> tuple[list[Any], list[dict[str, Any]]]:
    kinds = ["obstacle", "state", "control"] + (["joints"] if name == "unicycle-2r" else [])
    pick = list(rng.choice(kinds, size=int(rng.integers(1, 3)), replace=False))
    cons: list[Any] = []
    specs: list[dict[str, Any]] = []
    m = float(rng.choice([0.001, 0.01, 0.05]))
    for kind in pick:
        if kind == "obstacle":
            spec = _obstacle(mo, rng)
            if spec is None:
                continue
            cons.append(ek.Obstacle(tuple(spec["center"]), spec["radius"]))
        elif kind == "state":
            th = mo["q"][:, 2]
            spec = {"kind": "state", "state": "theta", "lower": float(th.min()) - m,
                    "upper": float(th.max()) + m}
            cons.append(ek.StateBounds("theta", spec["lower"], spec["upper"]))
        elif kind == "control":
            hi = np.abs(mo["u"]).max(axis=0) * (1 + float(rng.choice([0.001, 0.01, 0.05])))
            hi = np.maximum(hi, 1e-3)
            spec = {"kind": "control", "lower": (-hi).tolist(), "upper": hi.tolist()}
            cons.append(ek.ControlBounds(tuple(-hi), tuple(hi)))
        else:
            x = mo["x"]
            spec = {"kind": "joints", "lower": (x - m).tolist(), "upper": (x + m).tolist()}
            cons.append(ek.JointLimits(tuple(x - m), tuple(x + m)))
        specs.append(spec)
    return cons, specs


def constrained_case(seed: int, index: int, quick: bool) -> dict[str, Any]:
    rng = np.random.default_rng([seed, index, 4])
    name = str(rng.choice(["unicycle-2r", "unicycle"], p=[0.7, 0.3]))
    kind = str(rng.choice(["fourier", "piecewise"]))
    coarse = rng.random() < 0.5
    steps = int(rng.integers(8, 21)) if coarse else int(rng.integers(40, 81))
    if kind == "piecewise":
        steps -= steps % 3
    target_kind = str(rng.choice(["reachable", "unreachable"], p=[0.75, 0.25]))
    tol = float(rng.choice([1e-4, 1e-6]))
    strat = strategy(rng)
    row: dict[str, Any] = {"model": name, "basis": kind, "grid": "coarse" if coarse else "fine",
                           "target_kind": target_kind, "strategy": strat["name"], "tol": tol}

    def run() -> dict[str, Any]:
        basis = ek.Basis.fourier(1, T=1.0) if kind == "fourier" else \
            ek.Basis.piecewise_constant(3, T=1.0)
        free = ek.Problem(get(name), basis, steps=steps)
        c_true = rng.uniform(-1, 1, free.s) * 0.8
        mo = dense_motion(free, c_true, 800)
        cons, specs = _constraints(name, mo, rng)
        if target_kind == "unreachable":
            vmax = float(rng.choice([0.2, 0.5]))
            spec = {"kind": "control", "lower": [-vmax, -2.0], "upper": [vmax, 2.0]}
            cons = [c for c in cons if not isinstance(c, ek.ControlBounds)]
            specs = [s for s in specs if s["kind"] != "control"]
            cons.append(ek.ControlBounds((-vmax, -2.0), (vmax, 2.0)))
            specs.append(spec)
            reach = vmax * 1.0 + (1.5 if name == "unicycle-2r" else 0.0)
            ang = rng.uniform(-math.pi, math.pi)
            far = reach * rng.uniform(1.05, 1.5)
            target = np.array([far * math.cos(ang), far * math.sin(ang)])
            if name == "unicycle":
                target = np.array([*target, 0.0])
        else:
            target = mo["y"]
        row["constraints"] = "+".join(sorted(s["kind"] for s in specs)) or "none"
        problem = ek.Problem(get(name), basis, steps=steps, constraints=cons)
        c0 = None if rng.random() < 0.5 else rng.uniform(-0.3, 0.3, problem.s)
        res = ek.solve(problem, target, c0, tol=tol, max_iter=300, **strat["kwargs"])
        joints_only = all(s["kind"] == "joints" for s in specs)
        bounds = None
        if joints_only and specs:
            lo = np.concatenate([np.full(problem.s - 2, -np.inf), specs[0]["lower"]])
            hi = np.concatenate([np.full(problem.s - 2, np.inf), specs[0]["upper"]])
            bounds = (lo, hi)
        out = judge_status(problem, res, target, c0, tol, rng, specs, bounds,
                           box_only=joints_only)
        out["binding"] = list(getattr(res, "binding", ()))[:3]
        return out

    return guarded(run, row)


# --- robots -----------------------------------------------------------------------------------
def _pinocchio(robot: str) -> tuple[Any, Any, int, int, np.ndarray]:
    """Pinocchio's model of the robot's URDF, its data, the tool and base frame ids, and the
    mount offset of the arm's base in the platform frame."""
    if robot not in _PROBLEMS:
        import pinocchio as pin

        from endoik.models.robots import TIAGO_URDF, UR5_URDF, example_robot_data

        urdf, base, tip, mount = ((TIAGO_URDF, "base_footprint", "arm_tool_link", (0, 0, 0))
                                  if robot == "tiago" else
                                  (UR5_URDF, "base_link", "ee_link", (0.5, 0.0, 0.6)))
        pm = pin.buildModelFromUrdf(str(example_robot_data(urdf)))
        _PROBLEMS[robot] = (pm, pm.createData(), pm.getFrameId(tip), pm.getFrameId(base),
                            np.array(mount, dtype=float))
    return _PROBLEMS[robot]


def pinocchio_position(robot: str, names: list[str], q: np.ndarray) -> np.ndarray:
    """The tool's position in the world at state ``q`` by Pinocchio (platform ``px, py,
    theta`` first, then the arm's joints by name)."""
    import pinocchio as pin

    pm, data, tip, base, mount = _pinocchio(robot)
    qp = pin.neutral(pm)
    for nm, val in zip(names, q, strict=True):
        if pm.existJointName(nm):
            qp[pm.joints[pm.getJointId(nm)].idx_q] = val
    pin.framesForwardKinematics(pm, data, qp)
    rel = np.linalg.solve(data.oMf[base].homogeneous, data.oMf[tip].homogeneous)[:3, 3]
    px, py, th = q[:3]
    R = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0],
                  [0, 0, 1]])
    return R @ (mount + rel) + np.array([px, py, 0.0])


def robots_chunk(seed: int, chunk: int, indices: list[int]) -> list[dict[str, Any]]:
    rng = np.random.default_rng([seed, chunk, 5])
    robot = "tiago" if chunk % 2 == 0 else "ur5-car"
    steps = int(rng.integers(20, 41))
    strat = strategy(rng)
    key = (robot, steps)
    if key not in _PROBLEMS:
        _PROBLEMS[key] = ek.Problem(get(robot, task="position"), ek.Basis.fourier(1, T=2.0),
                                    steps=steps, limits=False, velocity=False)
    problem = _PROBLEMS[key]
    kinds, targets = [], []
    start = problem.default_start()
    for _ in indices:
        if rng.random() < 0.8:  # the grid's end of a configuration (a true motion's is near)
            kinds.append("reachable")
            targets.append(problem.kinematics(start + rng.normal(0.0, 0.15, problem.s)))
        else:  # far above anything the arm reaches
            kinds.append("unreachable")
            targets.append(np.array([*rng.uniform(-1, 1, 2), rng.uniform(4.0, 6.0)]))
    batch = ek.solve_many(problem, np.array(targets), tol=1e-6, max_iter=500,
                          **strat["kwargs"])
    rows = []
    names = [str(s) for s in problem.model.q]
    for j, i in enumerate(indices):
        row = {"index": i, "family": "robots", "model": robot, "basis": "fourier",
               "grid": "fine", "target_kind": kinds[j], "strategy": strat["name"],
               "constraints": "none", "tol": 1e-6}

        def run(j: int = j) -> dict[str, Any]:
            res = _Row(batch.status[j], batch.c[j])
            out = judge_status(problem, res, targets[j], None, 1e-6, rng, [])
            if out["status"] == "converged":
                mo = dense_motion(problem, batch.c[j], 64)
                pin_y = pinocchio_position(robot, names, mo["q"][-1])
                out["pinocchio_gap"] = float(np.linalg.norm(pin_y - mo["y"]))
                if out["pinocchio_gap"] > 1e-9:
                    out["verdict"] = "judge_disagrees_with_pinocchio"
            return out

        rows.append(guarded(run, row))
    return rows


class _Row:
    def __init__(self, status: Any, c: np.ndarray) -> None:
        self.status, self.c = status, c
