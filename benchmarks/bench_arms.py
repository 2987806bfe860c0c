"""Arms as data: what a new robot, a moved mount, new link lengths or a new basis size cost.

Each measurement runs in a fresh process (CPU time of the child by ``getrusage``), with a
kernel cache of its own (``ENDOIK_CACHE_DIR``) that starts empty or is warmed first by another
child, as the case says:

- ``panda-cold``: Panda (example-robot-data, ``panda_link0`` to ``panda_hand``, driven arm) on
  a unicycle, pose task, empty cache: the process's CPU to its first converged pose.
- ``panda-after-dh7``: the same, in a cache that a 7-joint DH arm on a unicycle filled (the
  kernels of every 7-joint driven chain on a unicycle, but never Panda).
- ``panda-defaults-after-dh7``: Panda with the robot's defaults (``ek.Problem(model)``: its
  joint and speed limits on, rest to rest, timed) in a cache that a 7-joint DH arm with
  binding joint limits filled with its defaults.
- ``variants``: in the process of a solved Panda, a moved mount (5 cm), new link lengths
  (a DH arm's), a second basis size: the CPU of each next solve and whether it loaded the same
  compiled module.
- ``snake``: DH snakes of 7 to 28 joints on a unicycle (static joints; ``--driven`` adds the
  driven arm): the model's build CPU and the CPU per iteration warm.
- ``tiago``: TIAGo's pose solve warm (the settings of ``examples/tiago.py``; ``--driven``
  adds the driven arm), the chain's kernels (as users get them, for any basis size, and
  specialised on it) beside kernels printed from SymPy, in one process: passes by turns,
  then one kind's passes after another's (the specialised chain's first), and the CPU per
  iteration of each.

Run ``PYTHONPATH=src python benchmarks/bench_arms.py [--driven] [--out FILE]``; it prints one
line per measurement and the machine's load.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from typing import Any

import numpy as np

PANDA_URDF = "panda_description/urdf/panda.urdf"
SIZES = (7, 14, 21, 28)
TOL = 1e-6


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _solve(ek: Any, pr: Any, target: np.ndarray, c0: np.ndarray, **kw: Any) -> Any:
    opts = {"tol": TOL, "max_iter": 200, **kw}
    return ek.solve(pr, target, c0, inverse=ek.SRI(1e-3),
                    step=ek.AdaptiveStep(h0=1.0, h_max=1.0), **opts)


def _target(pr: Any, c0: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return pr.pose(c0 + 0.3 * rng.standard_normal(pr.s))


def _panda(ek: Any, mount: Any = None, kinematics: str = "chain") -> Any:
    from endoik.models.robots import example_robot_data

    return ek.models.from_urdf(example_robot_data(PANDA_URDF), tip="panda_hand",
                               base_link="panda_link0", platform="unicycle", mount=mount,
                               kinematics=kinematics)


def _dh(ek: Any, p: int, arm: str = "driven", link: float = 0.1) -> Any:
    table = [(link, np.pi / 2 if i % 2 == 0 else -np.pi / 2, 0.02, 0.0) for i in range(p)]
    return ek.models.from_dh(table, platform="unicycle", arm=arm, name=f"dh{p}")


def _dh_limited(ek: Any, p: int = 7) -> Any:
    """A 7-joint DH arm with joint limits of +-0.5 rad and speed limits, driven, on a
    unicycle: with the robot's defaults its limits bind, so its solve uses every kernel a
    limited robot's solve does."""
    rows = [{"a": 0.1, "alpha": np.pi / 2 if i % 2 == 0 else -np.pi / 2, "d": 0.02,
             "theta": 0.0, "limits": (-0.5, 0.5), "velocity": 1.0} for i in range(p)]
    return ek.models.from_dh(rows, platform="unicycle", arm="driven", name=f"dh{p}-limited")


def _default_pose(ek: Any, model: Any, seed: int, spread: float) -> Any:
    """The robot's defaults (``ek.Problem(model)``): a solve to a pose of a configuration
    near its start."""
    pr = ek.Problem(model)
    c0 = pr.default_start()
    rng = np.random.default_rng(seed)
    return ek.solve(pr, pr.pose(c0 + spread * rng.standard_normal(pr.s)))


def _first_pose(ek: Any, model: Any, order: int = 1) -> tuple[Any, Any, Any]:
    pr = ek.Problem(model, ek.Basis.fourier(order, T=2.0), steps=100, limits=False,
                    velocity=False)
    c0 = ek.models.start_configuration(pr)
    return pr, c0, _solve(ek, pr, _target(pr, c0, 1), c0)


def child(case: str, arg: str) -> dict[str, Any]:
    """One measurement in this (fresh) process."""
    import endoik as ek
    from endoik.kernels import codegen

    if case in ("panda", "panda-symbolic", "dh7"):
        model = _dh(ek, 7) if case == "dh7" else \
            _panda(ek, kinematics="chain" if case == "panda" else "symbolic")
        _pr, _c0, res = _first_pose(ek, model)
        return {"status": str(res.status), "iterations": res.iterations}
    if case in ("panda-defaults", "dh7-defaults"):
        res = _default_pose(ek, _panda(ek) if case == "panda-defaults" else _dh_limited(ek),
                            1, 0.2 if case == "panda-defaults" else 0.6)
        return {"status": str(res.status), "iterations": res.iterations,
                "sympy": "sympy" in sys.modules}
    if case == "variants":
        pr, c0, res = _first_pose(ek, _panda(ek))
        module = codegen.load_kernels(pr.model, pr.b)
        out: dict[str, Any] = {"first": str(res.status)}
        for label, model, order in (("moved mount", _panda(ek, ((0.05, 0, 0), (0, 0, 0))), 1),
                                    ("new link lengths (7-joint DH)", _dh(ek, 7), 1),
                                    ("second basis size", pr.model, 2)):
            t = _cpu()
            pr2, _c, r2 = _first_pose(ek, model, order)
            out[label] = {"cpu_s": _cpu() - t, "status": str(r2.status),
                          "same_module": codegen.load_kernels(pr2.model, pr2.b) is module}
        return out
    if case == "snake":
        p, arm = int(arg.split(":")[0]), arg.split(":")[1]
        t = _cpu()
        model = _dh(ek, p, arm, link=0.3 / np.sqrt(p))
        build = _cpu() - t
        pr, c0, res = _first_pose(ek, model)
        targets = [_target(pr, c0, s) for s in range(2, 5)]
        per = _iteration_cost(ek, pr, c0, targets)
        return {"build_s": build, "first": str(res.status), "iteration_us": per * 1e6}
    if case == "tiago":
        return _tiago(ek, arg)
    raise SystemExit(f"unknown case {case!r}")


def _iteration_cost(ek: Any, pr: Any, c0: np.ndarray, targets: list[np.ndarray]) -> float:
    """CPU per iteration of the compiled loop: solves of 100 and of 1100 iterations (a small
    fixed step, a tolerance never reached) by turns, the difference of their smallest times
    over the 1000 iterations between (what a solve costs besides its iterations cancels)."""
    def run(iters: int) -> float:
        t = _cpu()
        for tg in targets:
            r = ek.solve(pr, tg, c0, inverse=ek.SRI(1e-3), step=ek.FixedStep(0.004),
                         tol=1e-15, max_iter=iters)
            assert r.iterations == iters, (r.status, r.iterations)
        return (_cpu() - t) / len(targets)

    run(100)
    short, long = min(run(100) for _ in range(5)), min(run(1100) for _ in range(5))
    return (long - short) / 1000


#: TIAGo's kernels compared: printed from SymPy (specialised on the basis size, the
#: reference), the chain's as users get them (any basis size) and the chain's specialised.
TIAGO_KINDS = ("symbolic", "chain", "chain-specialised")


def _tiago(ek: Any, arm: str) -> dict[str, Any]:
    from endoik.kernels import codegen
    from endoik.models.robots import tiago

    runs = {}
    for kind in TIAGO_KINDS:
        codegen.CHAIN_ANY_BASIS = kind == "chain"
        pr = ek.Problem(tiago(arm=arm, kinematics=kind.split("-")[0]),
                        ek.Basis.fourier(1, T=2.0), steps=100, limits=False, velocity=False)
        c0 = ek.models.start_configuration(pr)
        targets = [_target(pr, c0, s) for s in range(30)]
        for tg in targets:
            _solve(ek, pr, tg, c0)
        _ = pr.kernels  # loaded now, under this kind's setting
        runs[kind] = (pr, c0, targets)
    codegen.CHAIN_ANY_BASIS = True
    times: dict[str, dict[str, list[float]]] = {"by turns": {k: [] for k in runs},
                                                "one after another": {k: [] for k in runs}}

    def one_pass(order: str, kind: str) -> None:
        pr, c0, targets = runs[kind]
        t = time.process_time()
        for tg in targets:
            _solve(ek, pr, tg, c0)
        times[order][kind].append((time.process_time() - t) / len(targets) * 1e3)

    for _ in range(15):
        for kind in runs:
            one_pass("by turns", kind)
    for kind in reversed(TIAGO_KINDS):  # the chain's specialised kernels first
        for _ in range(15):
            one_pass("one after another", kind)
    out: dict[str, Any] = {"arm": arm, "iterations": {
        k: sum(_solve(ek, pr, tg, c0).iterations for tg in targets)
        for k, (pr, c0, targets) in runs.items()}}
    for order, by_kind in times.items():
        out[order] = {k: {"min_ms": min(v), "median_ms": float(np.median(v))}
                      for k, v in by_kind.items()}
    out["iteration_us"] = {k: _iteration_cost(ek, pr, c0, targets[:3]) * 1e6
                           for k, (pr, c0, targets) in runs.items()}
    return out


def _run(case: str, arg: str, cache: str) -> tuple[dict[str, Any], float]:
    """``case`` in a fresh process with the kernel cache ``cache``: its result and CPU."""
    env = dict(os.environ, ENDOIK_CACHE_DIR=cache)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([sys.executable, __file__, "--child", case, arg], env=env,
                          capture_output=True, text=True, check=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    return json.loads(proc.stdout.strip().splitlines()[-1]), cpu


def main(driven: bool, out_path: str | None, cases: str) -> None:
    results: dict[str, Any] = {"load_before": os.getloadavg()}
    if "robots" in cases:
        _robots(results)
    if "snake" in cases:
        _snakes(results, driven)
    if "tiago" in cases:
        for arm in ("static", "driven") if driven else ("static",):
            with tempfile.TemporaryDirectory() as c:
                res, _cpu_t = _run("tiago", arm, c)
            results[f"tiago-{arm}"] = res
            _print_tiago(res)
    results["load_after"] = os.getloadavg()
    print(f"load average before {results['load_before']}, after {results['load_after']}")
    if out_path:
        with open(out_path, "w") as fh:
            json.dump(results, fh, indent=1)


def _print_tiago(res: dict[str, Any]) -> None:
    """The lines of a TIAGo measurement: per solve and per iteration, against the symbolic."""
    print(f"TIAGo ({res['arm']} arm) warm pose solve, 30 targets, medians of 15 passes "
          f"(iterations {res['iterations']}):")
    for order in ("by turns", "one after another"):
        by_kind = res[order]
        ref = by_kind["symbolic"]
        print(f"  {order}: " + ", ".join(
            f"{k} {v['median_ms']:.3f} ms ({v['median_ms'] / ref['median_ms']:.3f}x; of the "
            f"smallest passes {v['min_ms'] / ref['min_ms']:.3f}x)" for k, v in by_kind.items()))
    per = res["iteration_us"]
    print("  per iteration: " + ", ".join(
        f"{k} {v:.2f} us ({v / per['symbolic']:.3f}x)" for k, v in per.items()), flush=True)


def _robots(results: dict[str, Any]) -> None:
    """Panda cold (chain and symbolic), after a 7-joint DH arm, and its variants."""
    with tempfile.TemporaryDirectory() as a, tempfile.TemporaryDirectory() as b, \
            tempfile.TemporaryDirectory() as s:
        res, cpu = _run("panda-symbolic", "", s)
        results["panda-symbolic-cold"] = {"cpu_s": cpu, **res}
        print(f"Panda, symbolic kernels, empty cache: {cpu:.2f} s CPU to {res['status']}",
              flush=True)
        res, cpu = _run("panda", "", a)
        results["panda-cold"] = {"cpu_s": cpu, **res}
        print(f"Panda on a unicycle, empty cache: {cpu:.2f} s CPU to {res['status']}",
              flush=True)
        res, cpu = _run("dh7", "", b)
        results["dh7-cold"] = {"cpu_s": cpu, **res}
        res, cpu = _run("panda", "", b)
        results["panda-after-dh7"] = {"cpu_s": cpu, **res}
        print(f"Panda, cache filled by a 7-joint DH arm: {cpu:.2f} s CPU to {res['status']}",
              flush=True)
        with tempfile.TemporaryDirectory() as d:
            res, cpu = _run("dh7-defaults", "", d)
            print(f"  a 7-joint DH arm with limits, its defaults, empty cache: {cpu:.2f} s CPU "
                  f"to {res['status']}", flush=True)
            res, cpu = _run("panda-defaults", "", d)
            results["panda-defaults-after-dh7"] = {"cpu_s": cpu, **res}
            print(f"Panda with its defaults (limits on, rest to rest, timed), cache filled by "
                  f"that arm: {cpu:.2f} s CPU to {res['status']} (SymPy imported: "
                  f"{res['sympy']})", flush=True)
        res, cpu = _run("variants", "", a)
        results["variants"] = res
        for label, v in res.items():
            if isinstance(v, dict):
                print(f"  then {label}: {v['cpu_s']:.3f} s CPU, same module "
                      f"{v['same_module']}, {v['status']}", flush=True)


def _snakes(results: dict[str, Any], driven: bool) -> None:
    """DH snakes of :data:`SIZES` joints: build, process CPU, cost per iteration."""
    arms = ("static", "driven") if driven else ("static",)
    with tempfile.TemporaryDirectory() as c:
        for arm in arms:
            rows = []
            for p in SIZES:
                res, cpu = _run("snake", f"{p}:{arm}", c)
                rows.append({"p": p, "process_cpu_s": cpu, **res})
                print(f"snake {p} joints ({arm}): build {res['build_s']:.2f} s, process "
                      f"{cpu:.1f} s, {res['iteration_us']:.1f} us/iteration, first "
                      f"{res['first']}", flush=True)
            slope = np.polyfit(np.log([r["p"] for r in rows]),
                               np.log([r["iteration_us"] for r in rows]), 1)[0]
            results[f"snake-{arm}"] = {"rows": rows, "slope": float(slope)}
            print(f"  log-log slope of the cost per iteration, 7 to 28 joints: {slope:.2f}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(json.dumps(child(sys.argv[2], sys.argv[3])))
    else:
        ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        ap.add_argument("--driven", action="store_true",
                        help="the driven snakes and the driven TIAGo too")
        ap.add_argument("--out", help="write the results as JSON here")
        ap.add_argument("--cases", default="robots,snake,tiago",
                        help="which of robots, snake, tiago (comma-separated)")
        ns = ap.parse_args()
        main(ns.driven, ns.out, ns.cases)
