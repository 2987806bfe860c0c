"""Randomized campaign: is every ``converged`` result true of the robot's motion?

Each case draws a catalogue model, a control basis (piecewise constant with pieces that do
and do not divide the RK4 steps, Fourier, Legendre, the paper's ``{1, sin t}``), a coarse
(5-20 steps) or fine (50-400 steps) grid, a tolerance from 1e-4 down to 1e-12, a target
(reachable: the true output of a random configuration; unreachable: beyond the arm's reach,
or off the image of a basis too small for the task; or random), a start (the default, a
random one, or the singular c0 = 0) and solver settings (SRI with several kappa, the
pseudo-inverse, the transpose; fixed and adaptive steps). Each ``converged`` result is then
re-checked with the independent reference motion of ``tests/motion.py``: it *misses* when no
motion exists, or when the motion's end effector is farther than ``tol`` from the target
(beyond the reference's own accuracy, measured where it matters by a second integration at
rtol 1e-13).

Usage::

    python tests/campaign.py --solves 10000 --seed 0 --out campaign.json
    python tests/campaign.py --seed 0 --case 1234      # one case, with its reproduction

Case i of seed s depends on (s, i) only, so any case can be rerun alone. The summary goes to
stdout (Markdown tables); ``--out`` writes it with every miss and one row per case as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
import traceback
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("ENDOIK_CACHE_DIR", os.path.join(tempfile.gettempdir(), "endoik-test-cache"))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import sympy as sp
from motion import motion

import endoik as ek
from endoik.models import get, planar_arm

__all__ = ["Case", "draw_case", "main", "run_case", "run_cases", "summarize"]

#: Catalogue models and how often each is drawn.
MODELS = {"planar-arm": 0.08, "chained-form": 0.20, "unicycle": 0.15, "kinematic-car": 0.20,
          "unicycle-2r": 0.20, "unicycle-3r": 0.17}
TOLS = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
KAPPAS = (0.01, 0.1, 0.5, 1.0, 2.0)
HS = (0.05, 0.1, 0.3, 0.5, 1.0)
#: Above this true error and tolerance gap the 1e-12 reference alone decides a miss.
SURE_GAP = 1e-8


@dataclass(frozen=True)
class Case:
    """One randomized solve, all of it plain data (JSON-ready)."""

    index: int
    model: str
    params: dict[str, float]
    basis: str | None  # piecewise / fourier / legendre / paper; None for the stationary arm
    size: int  # pieces, Fourier order or Legendre degree
    T: float
    steps: int
    grid: str  # coarse / fine / none
    divides: bool | None  # piecewise: do the pieces divide the steps
    q0: list[float]
    metric: str
    target: list[float]
    target_kind: str  # reachable / unreachable / random
    c0: list[float] | None
    c0_kind: str  # default / random / zero
    inverse: str
    kappa: float | None
    step: str
    h: float
    tol: float
    max_iter: int


# --- problems ---------------------------------------------------------------------------------
def _model(name: str, params: dict[str, float]) -> ek.Model:
    if name == "planar-arm":
        return planar_arm([params["l1"], params["l2"], params["l3"]])
    if name == "kinematic-car":
        return get(name, wheelbase=params["L"])
    return get(name)


def _basis(kind: str, size: int, T: float) -> ek.Basis:
    if kind == "piecewise":
        return ek.Basis.piecewise_constant(size, T=T)
    if kind == "fourier":
        return ek.Basis.fourier(size, T=T)
    if kind == "legendre":
        return ek.Basis.legendre(size, T=T)
    t = sp.Symbol("t")
    return ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)


def build_problem(case: Case) -> ek.Problem:
    """The case's :class:`endoik.Problem`."""
    model = _model(case.model, case.params)
    if case.basis is None:
        return ek.Problem(model)
    return ek.Problem(model, _basis(case.basis, case.size, case.T), q0=case.q0,
                      steps=case.steps, metric=case.metric)


def _reference_problem(model: ek.Model, kind: str, size: int, T: float,
                       q0: list[float]) -> ek.Problem:
    """The problem on a grid of one step: only its basis and q0 matter to the reference."""
    return ek.Problem(model, _basis(kind, size, T), q0=q0, steps=1)


# --- drawing ----------------------------------------------------------------------------------
def draw_case(seed: int, index: int, *, quick: bool = False) -> Case:
    """Case ``index`` of campaign ``seed``: deterministic in (seed, index).

    ``quick`` keeps grids at most 100 steps and ``max_iter`` at 500 (for the test suite).
    """
    rng = np.random.default_rng([seed, index])
    names = list(MODELS)
    name = str(rng.choice(names, p=np.array(list(MODELS.values())) / sum(MODELS.values())))
    params: dict[str, float] = {}
    if name == "planar-arm":
        params = {f"l{i}": float(np.round(rng.uniform(0.5, 1.5), 3)) for i in (1, 2, 3)}
    elif name == "kinematic-car":
        params = {"L": float(np.round(rng.uniform(0.5, 2.0), 3))}
    model = _model(name, params)
    tol = float(rng.choice(TOLS))
    inverse = str(rng.choice(["sri", "pinv", "transpose"], p=[0.6, 0.2, 0.2]))
    kappa = float(rng.choice(KAPPAS)) if inverse == "sri" else None
    step = str(rng.choice(["fixed", "adaptive"], p=[0.6, 0.4]))
    h = float(rng.choice(HS))
    max_iter = 500 if quick else 2000
    target_kind = str(rng.choice(["reachable", "unreachable", "random"], p=[0.6, 0.25, 0.15]))
    c0_kind = str(rng.choice(["default", "random", "zero"], p=[0.3, 0.5, 0.2]))

    if model.n == 0:
        reach = sum(params.values())
        if target_kind == "reachable":
            y = _arm_output(params, rng.uniform(-np.pi, np.pi, 3))
        elif target_kind == "unreachable":
            a = rng.uniform(-np.pi, np.pi)
            y = reach * rng.uniform(1.05, 2.0) * np.array([math.cos(a), math.sin(a)])
        else:
            y = rng.uniform(-reach, reach, 2)
        c0 = _start(c0_kind, 3, rng)
        return Case(index, name, params, None, 0, 0.0, 0, "none", None, [], "coefficients",
                    [float(v) for v in y], target_kind, c0, c0_kind, inverse, kappa, step, h,
                    tol, max_iter)

    kind = str(rng.choice(["piecewise", "fourier", "legendre", "paper"],
                          p=[0.35, 0.3, 0.25, 0.1]))
    if kind == "piecewise":
        size = int(rng.integers(1, 9))
    elif kind == "fourier":
        size = int(rng.integers(0, 3))
    elif kind == "legendre":
        size = int(rng.integers(0, 4))
    else:
        size = 1
    if target_kind == "unreachable" and name in ("unicycle", "kinematic-car", "chained-form"):
        # a basis too small for the task: its image is a surface in R^3
        kind, size = str(rng.choice(["piecewise", "fourier", "legendre"])), 1
        size = 0 if kind != "piecewise" else 1
    T = 2 * math.pi if kind == "paper" else float(rng.choice([1.0, 2.0, 2 * math.pi,
                                                              np.round(rng.uniform(0.5, 3), 3)]))
    coarse = rng.random() < 0.4
    pieces = size if kind == "piecewise" else 1
    if coarse:
        steps = int(rng.integers(5, 21))
    else:
        steps = int(rng.integers(50, 101 if quick else 401))
    divides: bool | None = None
    if kind == "piecewise":
        divides = bool(pieces == 1 or rng.random() < 0.5)
        if divides:
            steps = max(pieces, steps - steps % pieces)
        elif steps % pieces == 0:
            steps += 1
        divides = steps % pieces == 0
    q0 = [0.0] * model.n
    if rng.random() < 0.5:
        q0 = [float(np.round(v, 4)) for v in rng.uniform(-0.5, 0.5, model.n)]
    metric = "L2" if rng.random() < 0.15 else "coefficients"
    ref = _reference_problem(model, kind, size, T, q0)
    s = ref.s
    scale = min(1.0, 2.0 / T)
    y: np.ndarray | None = None
    if target_kind == "reachable":
        for _ in range(20):
            c_true = rng.uniform(-1, 1, s) * scale
            mo = motion(ref, c_true)
            if mo.exists:
                y = mo.y
                break
        if y is None:
            target_kind = "random"
    if target_kind == "unreachable":
        if name == "unicycle-3r":
            # the arm's height lies in [h - l2 - l3, h + l2 + l3] = [-0.5, 1.3]
            z = 1.3 + rng.uniform(0.05, 1.0) if rng.random() < 0.5 else -0.5 - rng.uniform(
                0.05, 1.0)
            y = np.array([*rng.uniform(-2, 2, 2), z])
        elif name == "chained-form" and kind == "paper":
            y = np.array([0.0, 0.0, rng.uniform(-2, 2)])
        elif name in ("unicycle", "kinematic-car", "chained-form"):
            y = rng.uniform(-2, 2, 3)
        else:  # unicycle-2r reaches every point of the plane
            target_kind = "random"
    if target_kind == "random" or y is None:
        target_kind = "random"
        y = rng.uniform(-2, 2, model.r)
        if name == "unicycle-3r":
            y[2] = rng.uniform(-0.3, 1.2)
    c0 = _start(c0_kind, s, rng)
    return Case(index, name, params, kind, size, T, steps, "coarse" if coarse else "fine",
                divides, q0, metric, [float(v) for v in y], target_kind, c0, c0_kind, inverse,
                kappa, step, h, tol, max_iter)


def _arm_output(params: dict[str, float], x: np.ndarray) -> np.ndarray:
    ls = np.array([params["l1"], params["l2"], params["l3"]])
    a = np.cumsum(x)
    return np.array([np.sum(ls * np.cos(a)), np.sum(ls * np.sin(a))])


def _start(kind: str, s: int, rng: np.random.Generator) -> list[float] | None:
    if kind == "default":
        return None
    if kind == "zero":
        return [0.0] * s
    return [float(np.round(v, 4)) for v in rng.uniform(-0.5, 0.5, s)]


# --- solving ----------------------------------------------------------------------------------
def solver_options(case: Case) -> dict[str, Any]:
    """Keyword arguments of :func:`endoik.solve` for the case (strategy objects where the
    installed endoik has them, else the string and keyword form)."""
    if hasattr(ek, "SRI"):
        inverse = {"sri": lambda: ek.SRI(kappa=case.kappa), "pinv": ek.PseudoInverse,
                   "transpose": ek.Transpose}[case.inverse]()
        step = (ek.FixedStep(h=case.h) if case.step == "fixed"
                else ek.AdaptiveStep(h0=case.h))
        return {"inverse": inverse, "step": step, "tol": case.tol, "max_iter": case.max_iter}
    opts: dict[str, Any] = {"inverse": case.inverse, "step": case.step, "h": case.h,
                            "tol": case.tol, "max_iter": case.max_iter}
    if case.inverse == "sri":
        opts["kappa"] = case.kappa
    return opts


def reproduction(case: Case) -> str:
    """Python code that reruns the case's solve."""
    if case.model == "planar-arm":
        lengths = [case.params[k] for k in ("l1", "l2", "l3")]
        prob = f"ek.Problem(planar_arm({lengths}))"
        imp = "from endoik.models import planar_arm"
    else:
        model = (f"get('kinematic-car', wheelbase={case.params['L']})"
                 if case.model == "kinematic-car" else f"get({case.model!r})")
        basis = {"piecewise": f"ek.Basis.piecewise_constant({case.size}, T={case.T!r})",
                 "fourier": f"ek.Basis.fourier({case.size}, T={case.T!r})",
                 "legendre": f"ek.Basis.legendre({case.size}, T={case.T!r})",
                 "paper": "ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)"}[
                     str(case.basis)]
        metric = ", metric='L2'" if case.metric == "L2" else ""
        prob = f"ek.Problem({model}, {basis}, q0={case.q0}, steps={case.steps}{metric})"
        imp = "from endoik.models import get"
        if case.basis == "paper":
            imp += "\nimport sympy as sp; t = sp.Symbol('t')"
    if hasattr(ek, "SRI"):
        inv = {"sri": f"ek.SRI(kappa={case.kappa})", "pinv": "ek.PseudoInverse()",
               "transpose": "ek.Transpose()"}[case.inverse]
        st = (f"ek.FixedStep(h={case.h})" if case.step == "fixed"
              else f"ek.AdaptiveStep(h0={case.h})")
        opts = f"inverse={inv}, step={st}"
    else:
        opts = f"inverse={case.inverse!r}, step={case.step!r}, h={case.h}"
        if case.inverse == "sri":
            opts += f", kappa={case.kappa}"
    return (f"import endoik as ek\n{imp}\nr = ek.solve({prob}, {case.target}, {case.c0}, "
            f"{opts}, tol={case.tol:g}, max_iter={case.max_iter})")


def run_case(case: Case) -> dict[str, Any]:
    """Solve the case and, when it says converged, check the motion. A JSON-ready row."""
    row: dict[str, Any] = {"index": case.index, "model": case.model, "basis": case.basis,
                           "grid": case.grid, "divides": case.divides, "tol": case.tol,
                           "target_kind": case.target_kind, "c0_kind": case.c0_kind,
                           "inverse": case.inverse, "step": case.step, "metric": case.metric}
    t0 = time.perf_counter()
    try:
        problem = build_problem(case)
        r = ek.solve(problem, case.target, case.c0, **solver_options(case))
    except ek.EndoikError as exc:  # counted and reported as a refusal, never dropped
        row.update(status="refused", refusal=f"{type(exc).__name__}: {exc}",
                   time_s=time.perf_counter() - t0)
        return row
    except Exception as exc:  # a crash is a finding: counted, with its traceback
        row.update(status="crash", crash=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(), time_s=time.perf_counter() - t0)
        return row
    row.update(status=str(r.status), iterations=int(r.iterations),
               reported_error=float(r.final_error),
               discretisation_error=_float(getattr(r, "discretisation_error", None)))
    if row["status"] == "converged":
        row.update(_verify(problem, r.c, np.asarray(case.target), case.tol))
        if case.model == "kinematic-car" and row["motion_decided"]:
            row["pole_disagrees"] = _car_crosses_pole(case, r.c) == row["motion_exists"]
    row["time_s"] = time.perf_counter() - t0
    return row


def _float(x: Any) -> float | None:
    return None if x is None else float(x)


def _verify(problem: ek.Problem, c: np.ndarray, target: np.ndarray, tol: float) -> dict:
    """The reference motion of ``c``: does it exist, how far does it end from the target."""
    mo = motion(problem, c)
    out: dict[str, Any] = {"motion_exists": mo.exists, "motion_decided": mo.decided,
                           "motion_reason": mo.reason}
    if not mo.exists:
        out.update(true_error=None, miss=mo.decided, reference_gap=None)
        return out
    err = float(np.linalg.norm(mo.y - target))
    gap = None
    if tol < err < tol + SURE_GAP:  # close: measure the reference's own error, then decide
        fine = motion(problem, c, rtol=1e-13, atol=1e-13)
        if fine.exists:
            gap = float(np.linalg.norm(fine.y - mo.y))
            err = float(np.linalg.norm(fine.y - target))
    miss = err > tol + (gap or 0.0)
    out.update(true_error=err, miss=bool(miss), raw_miss=bool(err > tol), reference_gap=gap)
    return out


def _car_crosses_pole(case: Case, c: np.ndarray) -> bool:
    """Independent of the reference: does phi(t) = phi0 + int w dt reach +-pi/2 (mod pi)?"""
    ref = _reference_problem(_model(case.model, case.params), str(case.basis), case.size,
                             case.T, case.q0)
    if case.basis == "piecewise":  # phi is linear on each piece: its values at the jumps
        w = ref.split(c)[0][case.size:]
        phi = case.q0[3] + np.concatenate([[0.0], np.cumsum(w * (ref.T / case.size))])
    else:  # the trapezoid rule on 20000 panels, accurate to ~1e-9 for these smooth controls
        ts = np.linspace(0.0, ref.T, 20001)
        w = ref.controls(c, ts)[:, 1]
        phi = case.q0[3] + np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1])
                                                            * np.diff(ts))])
    k = np.floor((phi - np.pi / 2) / np.pi)
    return bool(np.any(k != k[0]))


# --- the campaign -----------------------------------------------------------------------------
def _work(args: tuple[int, list[int], bool]) -> list[dict[str, Any]]:
    seed, indices, quick = args
    rows = []
    for i in indices:
        case = draw_case(seed, i, quick=quick)
        row = run_case(case)
        if row.get("miss"):
            row["case"] = asdict(case)
            row["reproduction"] = reproduction(case)
        rows.append(row)
    return rows


def run_cases(seed: int, solves: int, *, jobs: int = 1, quick: bool = False,
              progress: bool = False) -> list[dict[str, Any]]:
    """Rows of cases ``0 .. solves-1`` of campaign ``seed``."""
    block = 50
    work = [(seed, list(range(a, min(solves, a + block))), quick)
            for a in range(0, solves, block)]
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            for part in pool.map(_work, work):
                rows += part
                _progress(progress, len(rows), solves, t0)
    else:
        for item in work:
            rows += _work(item)
            _progress(progress, len(rows), solves, t0)
    return rows


def _progress(on: bool, done: int, total: int, t0: float) -> None:
    if on:
        print(f"  {done}/{total} cases, {time.perf_counter() - t0:.0f} s", file=sys.stderr,
              flush=True)


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts: statuses per model, misses among converged results and where they fall."""
    statuses = Counter(r["status"] for r in rows)
    by_model: dict[str, Counter] = defaultdict(Counter)
    for r in rows:
        by_model[r["model"]][r["status"]] += 1
    conv = [r for r in rows if r["status"] == "converged"]
    misses = [r for r in conv if r.get("miss")]
    where: dict[str, dict[str, list[int]]] = {}
    for key in ("model", "basis", "grid", "divides", "tol", "target_kind", "c0_kind", "inverse",
                "step"):
        tab: dict[str, list[int]] = {}
        for r in conv:
            cell = tab.setdefault(str(r[key]), [0, 0])
            cell[0] += 1
            cell[1] += bool(r.get("miss"))
        where[key] = dict(sorted(tab.items()))
    return {
        "solves": len(rows),
        "statuses": dict(statuses.most_common()),
        "by_model": {m: dict(c.most_common()) for m, c in sorted(by_model.items())},
        "converged": len(conv),
        "converged_wrong": len(misses),
        "converged_wrong_no_motion": sum(1 for r in misses if not r["motion_exists"]),
        "converged_wrong_beyond_tol": sum(1 for r in misses if r["motion_exists"]),
        "converged_raw_beyond_tol": sum(1 for r in conv if r.get("raw_miss")),
        "reference_undecided": sum(1 for r in conv if not r.get("motion_decided", True)),
        "car_pole_disagreements": sum(1 for r in conv if r.get("pole_disagrees")),
        "crashes": statuses.get("crash", 0),
        "refused": statuses.get("refused", 0),
        "converged_and_wrong_by": where,
    }


def _markdown(summary: dict[str, Any]) -> str:
    lines = [f"solves: {summary['solves']}; converged: {summary['converged']}; converged but "
             f"the motion misses the target: **{summary['converged_wrong']}** "
             f"({summary['converged_wrong_no_motion']} with no motion at all, "
             f"{summary['converged_wrong_beyond_tol']} beyond tol); crashes: "
             f"{summary['crashes']}; refused: {summary['refused']}", ""]
    stats = list(summary["statuses"])
    lines += ["| model | " + " | ".join(stats) + " |",
              "|---|" + "---|" * len(stats)]
    for m, c in summary["by_model"].items():
        lines.append(f"| {m} | " + " | ".join(str(c.get(s, 0)) for s in stats) + " |")
    lines.append("")
    for key, tab in summary["converged_and_wrong_by"].items():
        cells = ", ".join(f"{k}: {v[1]}/{v[0]}" for k, v in tab.items())
        lines.append(f"- misses / converged by {key}: {cells}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--solves", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="JSON file for summary and rows")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--case", type=int, default=None, help="run only this case and show it")
    ap.add_argument("--quick", action="store_true", help="grids <= 100 steps, max_iter 500")
    args = ap.parse_args(argv)
    # one kernel module per model (the cases draw many basis sizes), in the workers too
    os.environ.setdefault("ENDOIK_SPECIALISE", "0")
    if args.case is not None:
        case = draw_case(args.seed, args.case, quick=args.quick)
        print(json.dumps(asdict(case)))
        print(reproduction(case))
        print(json.dumps(run_case(case), indent=1, default=str))
        return 0
    t0 = time.perf_counter()
    rows = run_cases(args.seed, args.solves, jobs=args.jobs, quick=args.quick, progress=True)
    summary = summarize(rows)
    summary["command"] = " ".join(["python", "tests/campaign.py", *sys.argv[1:]]) \
        if argv is None else " ".join(argv)
    summary["wall_s"] = round(time.perf_counter() - t0, 1)
    print(_markdown(summary))
    if args.out is not None:
        misses = [r for r in rows if r.get("miss")]
        crashes = [r for r in rows if r["status"] == "crash"]
        args.out.write_text(json.dumps({"summary": summary, "misses": misses,
                                        "crashes": crashes, "rows": rows}, default=str))
    return 1 if summary["converged_wrong"] or summary["crashes"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
