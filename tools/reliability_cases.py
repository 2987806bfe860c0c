"""The families of tools/reliability_campaign.py: each draws a case from ``(seed, index)``,
solves it and judges its status with tools/reliability_judge.py.

Families: ``catalogue`` (tests/campaign.py's cases: the paper's 3R arm with random links, the
chained form, the unicycle, the car, unicycle-2r and -3r; piecewise, Fourier, Legendre and
``{1, sin t}`` bases; coarse and fine grids; SRI, the pseudo-inverse, the transpose, fixed and
adaptive steps, and the flow (16)), ``functions`` (``Basis.from_functions`` with high
frequencies, steep ``tanh``, ``t**(1/3)``, ``sqrt(t)``, ``|t - T/3|``), ``closed`` (the 3R arm
with and without tight joint limits and the paper's chained form, judged by closed forms),
``constrained`` (thin obstacles near the path, tight state, control and joint bounds) and
``robots`` (TIAGo and the UR5 on a car, position task, solved by ``solve_many``).
"""

from __future__ import annotations

import math
import signal
import sys
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import campaign as cat
from reliability_judge import (
    dense_motion,
    judge_motion,
    least_squares_reach,
)

import endoik as ek
from endoik.models import get, planar_arm

T_SYM = sp.Symbol("t")
INVERSES = ("sri", "pinv", "transpose")
JUDGED = ("converged", "stalled", "local_minimum", "infeasible", "step_underflow")


def strategy(rng: np.random.Generator, flow: bool = False) -> dict[str, Any]:
    """Solver settings: an inverse, a step rule (or the flow)."""
    if flow and rng.random() < 0.08:
        return {"name": "flow", "kwargs": {}}
    inv = str(rng.choice(INVERSES, p=[0.5, 0.25, 0.25]))
    adaptive = rng.random() < 0.45
    h = float(rng.choice([0.1, 0.3, 0.5, 1.0]))
    kwargs: dict[str, Any] = {
        "inverse": {"sri": lambda: ek.SRI(kappa=float(rng.choice([0.01, 0.1, 0.5, 1.0]))),
                    "pinv": ek.PseudoInverse, "transpose": ek.Transpose}[inv](),
        "step": ek.AdaptiveStep(h0=h) if adaptive else ek.FixedStep(h=h)}
    return {"name": f"{inv}/{'adaptive' if adaptive else 'fixed'}", "kwargs": kwargs}


def solve(problem: ek.Problem, target: Any, c0: Any, strat: dict[str, Any], tol: float,
          max_iter: int, **extra: Any) -> Any:
    if strat["name"] == "flow":
        return ek.solve_flow(problem, target, c0, tol=tol)
    return ek.solve(problem, target, c0, tol=tol, max_iter=max_iter, **strat["kwargs"], **extra)


def judge_status(problem: ek.Problem, res: Any, target: Any, c0: Any, tol: float,
                 rng: np.random.Generator, specs: list[dict[str, Any]],
                 bounds: tuple[Any, Any] | None = None, box_only: bool = True) -> dict[str, Any]:
    """The verdict of one result (see tools/reliability_campaign.py for the categories)."""
    status = str(res.status)
    out: dict[str, Any] = {"status": status}
    c = np.asarray(res.c, dtype=np.float64)
    start = problem.default_start() if c0 is None else np.asarray(c0, dtype=np.float64)
    if status == "converged":
        j = judge_motion(problem, c, np.asarray(target), tol, specs)
        out.update(true_error=j["true_error"], violation=j["violation"],
                   verdict="true" if j["reached"] else "false_converged")
        return out
    if status not in JUDGED or not np.all(np.isfinite(c)):
        out["verdict"] = "not_judged"
        return out
    if box_only:
        others = [start + rng.normal(0.0, 0.7, start.size) for _ in range(4)]
        found = least_squares_reach(problem, np.asarray(target), [c, start, *others], tol,
                                    bounds)
        found = [f if f is None or judge_motion(problem, f, np.asarray(target), 10 * tol,
                                                 specs)["reached"] or not specs else None
                 for f in found]
        at_point, same, elsewhere = found[0] is not None, found[1] is not None, any(
            f is not None for f in found[2:])
    else:
        at_point = False
        same, elsewhere = _endoik_reach(problem, target, start, tol, specs)
    out["verdict"] = _verdict(status, at_point, same, elsewhere)
    return out


def _verdict(status: str, at_point: bool, same: bool, elsewhere: bool) -> str:
    if status == "step_underflow":
        return "underflow_reachable" if (same or elsewhere or at_point) else \
            "underflow_unreached"
    if at_point and status != "infeasible":
        return "false_no_local_minimum"
    if same and status in ("stalled", "infeasible"):
        return f"false_{status}_reached_from_same_start"
    if elsewhere and status == "infeasible":
        return "false_infeasible_reached_elsewhere"
    if same:
        return "reached_from_same_start"
    if elsewhere:
        return "reached_from_another_start"
    return "confirmed"


def _endoik_reach(problem: ek.Problem, target: Any, start: Any, tol: float,
                  specs: list[dict[str, Any]]) -> tuple[bool, bool]:
    """Another strategy from the same start, then ``restarts``: a converged result whose motion
    the judge confirms."""
    same = False
    for kw in ({"inverse": ek.SRI(kappa=0.1), "step": ek.AdaptiveStep(h0=0.3)},
               {"inverse": ek.PseudoInverse(), "step": ek.FixedStep(h=0.3)}):
        r = ek.solve(problem, target, start, tol=tol, max_iter=300, **kw)
        if r.converged and judge_motion(problem, r.c, np.asarray(target), tol,
                                        specs)["reached"]:
            same = True
            break
    r = ek.solve(problem, target, start, tol=tol, max_iter=300, restarts=3, seed=7)
    other = bool(r.converged and judge_motion(problem, r.c, np.asarray(target), tol,
                                              specs)["reached"])
    return same, other


#: CPU seconds a case (its solve and its judge) may take before it is stopped and counted.
CASE_CPU_S = 30.0


class CaseTimeout(BaseException):
    """A case ran past :data:`CASE_CPU_S` of CPU time."""


def _alarm(_signum: int, _frame: Any) -> None:
    raise CaseTimeout(f"more than {CASE_CPU_S:g} s of CPU")


def guarded(fn: Any, row: dict[str, Any], *args: Any) -> dict[str, Any]:
    """Run a family's case; a crash is a finding, counted with its traceback, and so is a
    case past :data:`CASE_CPU_S` (status ``timeout``, with where it was)."""
    t0 = time.process_time()
    signal.signal(signal.SIGPROF, _alarm)
    signal.setitimer(signal.ITIMER_PROF, CASE_CPU_S)
    try:
        row.update(fn(*args))
    except CaseTimeout as exc:
        row.update(status="timeout", verdict="timeout", note=str(exc),
                   traceback=traceback.format_exc()[-3000:])
    except ek.EndoikError as exc:
        row.update(status="refused", verdict="refused", note=f"{type(exc).__name__}: {exc}")
    except Exception as exc:
        row.update(status="crash", verdict="crash", note=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc())
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0.0)
    row["cpu_s"] = round(time.process_time() - t0, 4)
    return row


# --- catalogue --------------------------------------------------------------------------------
def catalogue(seed: int, index: int, quick: bool) -> dict[str, Any]:
    case = cat.draw_case(seed, index, quick=True)
    rng = np.random.default_rng([seed, index, 1])
    row = {"model": case.model, "basis": case.basis or "none", "grid": case.grid,
           "target_kind": case.target_kind, "constraints": "none", "tol": case.tol}

    def run() -> dict[str, Any]:
        problem = cat.build_problem(case)
        strat = strategy(rng, flow=problem.basis is not None)
        if strat["name"] != "flow":
            strat = {"name": f"{case.inverse}/{case.step}", "kwargs": {
                k: v for k, v in cat.solver_options(case).items() if k in ("inverse", "step")}}
        res = solve(problem, case.target, case.c0, strat, case.tol, case.max_iter)
        out = {"strategy": strat["name"]}
        out.update(judge_status(problem, res, case.target, case.c0, case.tol, rng, []))
        return out

    return guarded(run, row)


# --- functions --------------------------------------------------------------------------------
FUNCTION_SETS = ("high-frequency", "tanh", "cbrt", "sqrt", "abs", "mixed")


def function_basis(kind: str, T: float, rng: np.random.Generator) -> tuple[ek.Basis, int]:
    t = T_SYM
    w = float(rng.choice([10.0, 25.0, 60.0])) * 2 * math.pi / T
    k = float(rng.choice([20.0, 100.0, 400.0])) / T
    fs: list[Any] = {
        "high-frequency": [1, sp.sin(w * t), sp.cos(w * t)],
        "tanh": [1, sp.tanh(k * (t - T / 2))],
        "cbrt": [1, t ** sp.Rational(1, 3)],
        "sqrt": [1, sp.sqrt(t)],
        "abs": [1, sp.Abs(t - T / 3)],
        "mixed": [1, sp.sin(w * t), sp.tanh(k * (t - T / 3)), sp.sqrt(t)],
    }[kind]
    return ek.Basis.from_functions(fs, t=t, T=T), len(fs)


def functions_case(seed: int, index: int, quick: bool) -> dict[str, Any]:
    rng = np.random.default_rng([seed, index, 2])
    name = str(rng.choice(["chained-form", "unicycle", "unicycle-2r", "unicycle-3r"]))
    kind = str(rng.choice(FUNCTION_SETS))
    T = float(rng.choice([1.0, 2.0]))
    coarse = rng.random() < 0.5
    steps = int(rng.integers(5, 21)) if coarse else int(rng.integers(50, 151))
    tol = float(rng.choice([1e-4, 1e-6, 1e-8]))
    target_kind = str(rng.choice(["reachable", "unreachable"], p=[0.75, 0.25]))
    row = {"model": name, "basis": kind, "grid": "coarse" if coarse else "fine",
           "target_kind": target_kind, "constraints": "none", "tol": tol}

    def run() -> dict[str, Any]:
        basis, _b = function_basis(kind, T, rng)
        problem = ek.Problem(get(name), basis, steps=steps)
        if target_kind == "reachable":
            c_true = rng.uniform(-1, 1, problem.s) / T
            mo = dense_motion(problem, c_true, 64)
            target = np.asarray(mo["y"]) if mo["exists"] else rng.uniform(-1, 1, problem.r)
        elif name == "unicycle-3r":
            target = np.array([*rng.uniform(-1, 1, 2), 1.3 + rng.uniform(0.05, 1.0)])
        elif name == "unicycle-2r":  # every point of the plane is reached: a far one
            row["target_kind"] = "far"
            target = rng.uniform(-2, 2, 2) * 50.0
        else:  # one control function: the image of the m coefficients is a surface in R^3
            problem = ek.Problem(get(name), ek.Basis.from_functions(
                [sp.tanh(20 * (T_SYM - T / 2))], t=T_SYM, T=T), steps=steps)
            target = rng.uniform(-2, 2, 3)
        c0 = rng.uniform(-0.5, 0.5, problem.s) if rng.random() < 0.5 else None
        strat = strategy(rng, flow=True)
        res = solve(problem, target, c0, strat, tol, 500)
        out = {"strategy": strat["name"]}
        out.update(judge_status(problem, res, target, c0, tol, rng, []))
        return out

    return guarded(run, row)


# --- closed forms -------------------------------------------------------------------------------
def arm_k(x: np.ndarray) -> np.ndarray:
    a = np.cumsum(x)
    return np.array([np.cos(a).sum(), np.sin(a).sum()])


_PROBLEMS: dict[Any, ek.Problem] = {}


def _cached(key: Any, make: Any) -> ek.Problem:
    if key not in _PROBLEMS:
        _PROBLEMS[key] = make()
    return _PROBLEMS[key]


def closed_case(seed: int, index: int, quick: bool) -> dict[str, Any]:
    rng = np.random.default_rng([seed, index, 3])
    kind = str(rng.choice(["arm", "arm-limits", "chained"], p=[0.3, 0.45, 0.25]))
    lim = float(rng.choice([0.6, 1.2])) if kind == "arm-limits" else math.pi
    strat = strategy(rng)
    row = {"model": "planar-arm" if kind != "chained" else "chained-form",
           "basis": "none" if kind != "chained" else "paper",
           "grid": "none" if kind != "chained" else "fine", "strategy": strat["name"], "tol": 1e-6,
           "constraints": f"joints |x| <= {lim:g}" if kind == "arm-limits" else "none"}

    def run() -> dict[str, Any]:
        bounds = None
        specs: list[dict[str, Any]] = []
        if kind == "chained":
            problem = _cached("chained", lambda: ek.Problem(get("chained-form"),
                                                            ek.Basis.from_functions(
                [1, sp.sin(T_SYM)], t=T_SYM, T=2 * sp.pi)))
            c0 = rng.normal(0.0, 0.5, 4)
            c_true = rng.normal(0.0, 0.5, 4)
            l1, l2, l3, l4 = c_true
            target = 2 * math.pi * np.array([l1, l3, math.pi * l1 * l3 - l2 * l3 + l1 * l4])
            reach = "reachable"
        else:
            if kind == "arm":
                problem = _cached("arm", lambda: ek.Problem(planar_arm([1, 1, 1])))
            else:
                problem = _cached(("arm", lim), lambda: ek.Problem(
                    planar_arm([1, 1, 1]), constraints=[ek.JointLimits(-lim, lim)]))
                bounds = (np.full(3, -lim), np.full(3, lim))
                specs = [{"kind": "joints", "lower": -lim, "upper": lim}]
            if rng.random() < 0.25:
                ang = rng.uniform(-math.pi, math.pi)
                far = rng.uniform(3.2, 5.0) if rng.random() < 0.6 else rng.uniform(3.0001, 3.1)
                target = far * np.array([math.cos(ang), math.sin(ang)])
                reach = "unreachable"
            else:
                target = arm_k(rng.uniform(-lim, lim, 3))
                reach = "reachable"
            c0 = (np.array([rng.uniform(-1.0, 1.0), 1e-9, 0.0]) if rng.random() < 0.25
                  else rng.uniform(-lim, lim, 3))
            if kind == "arm-limits":
                c0 = np.clip(c0, -lim, lim)
        res = solve(problem, target, c0, strat, 1e-6, 5000)
        out = {"target_kind": reach}
        out.update(judge_status(problem, res, target, c0, 1e-6, rng, specs, bounds))
        if kind != "chained" and out["status"] == "converged":  # the closed form too
            err = float(np.linalg.norm(arm_k(res.c) - target))
            inside = kind == "arm" or bool(np.all(np.abs(res.c) <= lim + 1e-12))
            if not (err <= 1e-6 and inside):
                out["verdict"] = "false_converged"
        return out

    return guarded(run, row)
