"""Numerical faults: NaN, infinity, divergence and endless solves all end with a status."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd
import pytest
import sympy as sp
from motion import motion

import endoik as ek

q1, q2, u1, u2, a, b, c = sp.symbols("q1 q2 u1 u2 a b c", real=True)
# One structure holds three faults, each switched on by a parameter (same compiled kernels):
# a pole at q1 = a, a square root that is NaN past q1 = b, and exp(c q1) that overflows.
G = sp.Matrix([[1, 0], [0, 1 + 1 / (a - q1) + sp.sqrt(b - q1) + sp.exp(c * q1)]])
FAULTY = ek.Model(q=[q1, q2], u=[u1, u2], x=[], G=G, k=sp.Matrix([q1, q2]),
                  params={"a": 1e6, "b": 1e6, "c": 0.0}, name="faulty-platform")
TARGET = (2.0, 1.0)
_t = sp.Symbol("t")
BASIS = ek.Basis.from_functions([1, sp.sin(_t)], t=_t, T=2 * sp.pi)

# name -> (parameters, solve options, statuses allowed, error at the start is finite)
SCENARIOS: dict[str, tuple[dict[str, float], dict[str, Any], tuple[str, ...], bool]] = {
    "sqrt of a negative part-way": ({"b": 1.5}, {"h": 0.5}, ("non_finite",), True),
    "division by zero at the start": ({"a": 0.0}, {}, ("non_finite",), False),
    "overflow past the divergence bound": ({"c": 400.0}, {"h": 0.5}, ("diverged",), True),
    "overflow to infinity": ({"c": 400.0}, {"h": 0.5, "div_bound": 1e300}, ("non_finite",),
                             True),
    "near a pole": ({"a": 1.2}, {"h": 0.5},
                    ("converged", "non_finite", "diverged", "discretisation"), True),
    "adaptive step at the sqrt domain edge": (
        {"b": 1.5}, {"step": "adaptive", "max_iter": 300},
        ("step_underflow", "max_iter", "non_finite"), True),
}


def _problem(params: dict[str, float]) -> ek.Problem:
    return ek.Problem(FAULTY.with_params(**params), BASIS)


def _check_result(r: ek.SolveResult, allowed: tuple[str, ...]) -> None:
    assert r.status in allowed, r.message
    assert r.status in tuple(ek.Status)
    assert isinstance(r.message, str) and r.message
    assert np.all(np.isfinite(r.c))  # the returned configuration is the last finite one
    if r.status == "converged":
        assert np.linalg.norm(r.problem.kinematics(r.c) - r.target) <= r.settings.tol
    else:
        assert not r.converged


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_solve_ends_with_a_status(name: str) -> None:
    params, options, allowed, finite_start = SCENARIOS[name]
    r = ek.solve(_problem(params), TARGET, **options)
    _check_result(r, allowed)
    if r.status == "non_finite":
        assert f"at iteration {r.iterations}" in r.message
        assert (r.iterations > 0) == finite_start
        assert not np.isfinite(r.error_norms[-1]) or not np.isfinite(r.final_error) or finite_start
    if r.status == "diverged":
        assert "grew past div_bound" in r.message and r.iterations > 0


def test_non_finite_names_the_iteration() -> None:
    r = ek.solve(_problem({"b": 1.5}), TARGET, h=0.5)
    assert r.status == "non_finite"
    assert r.iterations == 2
    assert r.message.startswith("non-finite: the model produced NaN or infinity at iteration 2")
    assert np.all(np.isfinite(r.error_norms[:-1])) and not np.isfinite(r.error_norms[-1])


@pytest.mark.parametrize("name", [n for n in SCENARIOS if "adaptive" not in n])
def test_solve_many_ends_with_a_status_per_row(name: str) -> None:
    params, options, allowed, _ = SCENARIOS[name]
    P = _problem(params)
    batch = ek.solve_many(P, [TARGET, (0.5, 0.5)], **options)
    assert batch.status[0] in allowed
    assert set(batch.status) <= set(tuple(ek.Status))
    for i in np.flatnonzero(batch.converged):
        assert np.linalg.norm(P.kinematics(batch.c[i]) - np.array([TARGET, (0.5, 0.5)][i])) \
            <= 1e-6
    # row by row the same ending as solve
    single = ek.solve(P, TARGET, **options)
    assert batch.status[0] == single.status and batch.iterations[0] == single.iterations


@pytest.mark.parametrize("params", [{"b": 1.5}, {"a": 0.0}, {"c": 400.0}])
def test_solve_flow_ends_non_finite(params: dict[str, float]) -> None:
    r = ek.solve_flow(_problem(params), TARGET, theta_max=50.0)
    assert r.status == "non_finite"
    assert "non-finite" in r.message and f"at iteration {r.iterations}" in r.message
    assert np.all(np.isfinite(r.c))
    assert not r.converged


def test_flow_without_faults_still_converges() -> None:
    r = ek.solve_flow(_problem({}), TARGET, theta_max=50.0)
    assert r.status == "converged"
    _check_result(r, ("converged",))


def test_kinematics_reports_nan_instead_of_raising() -> None:
    P = _problem({"a": 0.0})
    y = P.kinematics(np.zeros(P.s))
    assert not np.all(np.isfinite(y))


def test_iteration_limit_ends_an_unreachable_solve() -> None:
    r = ek.solve(_problem({"b": 1.5}), TARGET, h=1e-3, max_iter=5)
    assert r.status == "max_iter" and r.iterations == 5
    assert "raise `max_iter`" in r.message


def test_time_limit_ends_a_long_solve() -> None:
    P = _problem({})
    r = ek.solve(P, TARGET, h=1e-6, max_iter=10_000_000, time_limit=0.05)  # never stalls
    assert r.status == "time_limit"
    assert 0 < r.iterations < 10_000_000
    assert r.time_s < 5.0
    assert "raise `time_limit`" in r.message


def test_time_limit_is_honoured_when_iterations_are_expensive() -> None:
    """With a fine RK4 grid each iteration takes milliseconds; the limit is still checked
    within a small multiple of itself (it used to be checked every 2000 iterations)."""
    P = ek.Problem(FAULTY, BASIS, steps=100_000)
    P.kinematics(np.full(P.s, 0.1))  # the kernels are loaded before the clock starts
    limit = 0.25
    r = ek.solve(P, TARGET, h=1e-6, max_iter=100_000, time_limit=limit)
    assert r.status == "time_limit" and 0 < r.iterations < 2000
    assert r.time_s < 4 * limit + 0.5, (r.time_s, r.iterations)


def test_zero_iterations_allowed() -> None:
    r = ek.solve(_problem({}), TARGET, max_iter=0)
    assert r.status == "max_iter" and r.iterations == 0 and r.error_norms.shape == (1,)


def test_singular_start_with_pseudo_inverse(chained: ek.Problem) -> None:
    r = ek.solve(chained, (1.0, 1.0, 1.0), np.zeros(4), inverse="pinv")
    assert r.status == "singular" and "pseudo-inverse does not exist" in r.message


class _LyingKernels(SimpleNamespace):
    """Kernels whose solve loop claims convergence, with a zero error, without moving."""

    def solve_loop(self, *args: Any) -> int:
        # (c, target, ..., errors, stats, e_out, y_out, ws): see engine.solve_loop
        target, stats, e_out, y_out = args[1], args[-4], args[-3], args[-2]
        stats[1] = 0
        e_out[:] = 0.0
        y_out[:] = target
        return ek.Status.CONVERGED.code


def test_converged_is_rechecked_at_the_returned_c() -> None:
    """A loop that lies is caught by the re-evaluation of the motion from the returned c."""
    P = _problem({})
    real = P.kernels
    P.engine._module = _LyingKernels(forward=real.forward, trajectory=real.trajectory,
                                     recheck=real.recheck, _loop_space=real._loop_space,
                                     _recheck_space=real._recheck_space)
    try:
        r = ek.solve(P, TARGET, max_refinements=1)
    finally:
        P.engine._module = real
    assert not r.converged and r.status == "discretisation"
    # the error reported is the re-evaluated one, not the loop's claimed zero
    assert r.final_error > 1e-3 and np.abs(r.error).max() > 1e-3


@pytest.mark.parametrize("target", [(1.0, 1.0, 1.0), (-1.0, 1.0, -1.0), (2.0, 3.0, 4.0)])
def test_every_converged_result_reaches_its_target(chained: ek.Problem,
                                                   target: tuple[float, ...]) -> None:
    statuses = []
    for options in ({}, {"step": "adaptive"}, {"inverse": "transpose", "step": "adaptive",
                                               "h": 0.05}):
        r = ek.solve(chained, target, max_iter=3000, **options)
        statuses.append(r.status)
        if r.converged:  # on the RK4 grid, and for the robot (the reference motion)
            assert np.linalg.norm(chained.kinematics(r.c) - np.array(target)) <= 1e-6
            assert r.final_error <= 1e-6
            assert np.linalg.norm(motion(chained, r.c).y - np.array(target)) <= 1e-6
    assert statuses == ["converged"] * 3


# --- sweeps under faults: finished chunks are kept, no row claims false success -------------
FACTORY = '''
import sympy as sp
import endoik as ek
q1, q2, u1, u2, a, b, c = sp.symbols("q1 q2 u1 u2 a b c", real=True)

def faulty():
    G = sp.Matrix([[1, 0], [0, 1 + 1 / (a - q1) + sp.sqrt(b - q1) + sp.exp(c * q1)]])
    return ek.Model(q=[q1, q2], u=[u1, u2], x=[], G=G, k=sp.Matrix([q1, q2]),
                    params={"a": 1e6, "b": 1.5, "c": 0.0}, name="faulty-platform")
'''
SWEEP = '''
[problem]
model = "{model}"
basis = "paper"
[solver]
max_iter = 200
[sweep]
kind = "grid"
chunk = 2
target = {{ values = [[2.0, 1.0], [0.5, 0.5], [1.0, 0.2], [3.0, 0.0], [0.2, 0.1], [1.4, 1.0]] }}
h = 0.5
'''


def test_sweep_keeps_finished_chunks_through_faults(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    sweep_mod = pytest.importorskip("endoik.io.sweep")
    (tmp_path / "faulty.py").write_text(FACTORY)
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP.format(model=str(tmp_path / "faulty.py") + ":faulty"))
    sw = sweep_mod.load_sweep(path)
    out = tmp_path / "out"
    out.mkdir()
    assert sw.chunks == 3
    sweep_mod._run_chunk(sw, 0, str(out), None)
    done = sorted(out.glob("chunk-*.parquet"))
    assert len(done) == 1
    before = done[0].read_bytes()

    # a crash while chunk 1 is being written leaves neither a partial file nor a lost chunk 0
    import pyarrow.parquet as pq

    real_write = pq.write_table

    def crash(table: Any, where: Any, *args: Any, **kwargs: Any) -> None:
        Path(where).write_bytes(b"PAR1 partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", crash)
    with pytest.raises(KeyboardInterrupt):
        sweep_mod._run_chunk(sw, 1, str(out), None)
    monkeypatch.setattr(pq, "write_table", real_write)
    assert sorted(p.name for p in out.iterdir()) == ["_chunk-00000.json", "chunk-00000.parquet"]
    assert done[0].read_bytes() == before
    assert sweep_mod.chunk_ok(sw, out, 0) and not sweep_mod.chunk_ok(sw, out, 1)

    for i in (1, 2):
        sweep_mod._run_chunk(sw, i, str(out), None)
    frame = pd.concat([pd.read_parquet(p) for p in sorted(out.glob("chunk-*.parquet"))])
    assert len(frame) == sw.rows == 6
    assert "non_finite" in set(frame["status"])  # targets past q1 = 1.5 hit the sqrt domain
    P = sw.problem()
    for _, row in frame.iterrows():
        assert row["status"] in tuple(ek.Status)
        if row["status"] == "converged":
            c_row = np.array([row[f"c_{j}"] for j in range(P.s)])
            y = np.array([row["target_0"], row["target_1"]])
            assert np.linalg.norm(P.kinematics(c_row) - y) <= 1e-6
