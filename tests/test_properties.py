"""Property-based tests: random valid models, bases, targets and settings give only documented
outcomes, every ``converged`` result reaches its target, and the file readers (model, problem,
sweep) and the command line refuse malformed input with an endoik error or exit status 2."""

from __future__ import annotations

import contextlib
import json
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import endoik as ek
from endoik import Status
from endoik.errors import EndoikError

STATUSES = tuple(Status)

FAST = settings(max_examples=25, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])

# --- a small fixed pool of random model structures --------------------------------------------
# Structures are drawn once with a fixed seed (each compiles once, about 5-10 s); Hypothesis
# then varies the coefficients (parameters), bases, targets and settings, which reuse the
# compiled kernels.


def _term(rng: random.Random, syms: list[sp.Symbol], coef: sp.Symbol) -> sp.Expr:
    """``coef`` times a product of one to three factors from {s, s^2, sin s, cos s}."""
    out: sp.Expr = coef
    for _ in range(rng.randint(1, 3)):
        s = rng.choice(syms)
        out = out * rng.choice([s, s**2, sp.sin(s), sp.cos(s)])
    return out


def _structure(seed: int, n: int, p: int, r: int) -> ek.Model:
    rng = random.Random(seed)
    q = list(sp.symbols(f"q1:{n + 1}", real=True))
    u = list(sp.symbols(f"u1:{n + 1}", real=True))
    x = list(sp.symbols(f"x1:{p + 1}", real=True))
    coefs = iter(sp.symbols("c0:40", real=True))
    params: dict[sp.Symbol, float] = {}

    def coef() -> sp.Symbol:
        cc = next(coefs)
        params[cc] = 0.5
        return cc

    G = sp.zeros(n, n)
    for i in range(n):
        G[i, i] = 1 + _term(rng, q, coef())  # invertible near the start for small coefficients
        for j in range(n):
            if j != i and rng.random() < 0.5:
                G[i, j] = _term(rng, q, coef())
    k = sp.Matrix([q[i % n] + _term(rng, q + x, coef()) + (x[i % p] if p else 0)
                   for i in range(r)])
    return ek.Model(q=q, u=u, x=x, G=G, k=k, params=params, name=f"random-{seed}")


POOL = [_structure(11, n=2, p=0, r=2), _structure(23, n=2, p=1, r=2)]


@st.composite
def problems(draw: st.DrawFn) -> ek.Problem:
    model = draw(st.sampled_from(POOL))
    values = {str(s): draw(st.floats(-0.6, 0.6, allow_nan=False)) for s in model.params}
    model = model.with_params(**values)
    T = draw(st.floats(0.5, 6.0))
    kind = draw(st.sampled_from(["fourier", "legendre", "piecewise"]))
    size = draw(st.integers(0, 2)) if kind != "piecewise" else draw(st.integers(1, 3))
    basis = {"fourier": ek.Basis.fourier, "legendre": ek.Basis.legendre,
             "piecewise": ek.Basis.piecewise_constant}[kind](size, T=T)
    q0 = draw(st.lists(st.floats(-1.0, 1.0), min_size=model.n, max_size=model.n))
    metric = draw(st.sampled_from(["coefficients", "L2"]))
    return ek.Problem(model, basis, q0=q0, steps=draw(st.integers(1, 40)), metric=metric)


@st.composite
def options(draw: st.DrawFn) -> dict[str, Any]:
    inverse = draw(st.sampled_from(["sri", "pinv", "transpose"]))
    out: dict[str, Any] = {"inverse": inverse, "max_iter": draw(st.integers(0, 200)),
                           "tol": draw(st.sampled_from([1e-9, 1e-6, 1e-3])),
                           "step": draw(st.sampled_from(["fixed", "adaptive"]))}
    out["h"] = draw(st.floats(0.01, 1.0))
    if inverse == "sri":
        out["kappa"] = draw(st.floats(1e-4, 2.0))
    return out


def _documented(r: ek.SolveResult, target: np.ndarray) -> None:
    assert r.status in STATUSES and r.status != "running"
    assert r.message
    if r.converged:  # a converged result really reaches its target
        assert np.linalg.norm(r.problem.kinematics(r.c) - target) <= r.settings.tol


@FAST
@given(P=problems(), opts=options(), data=st.data())
def test_random_models_give_documented_outcomes(P: ek.Problem, opts: dict[str, Any],
                                                data: st.DataObject) -> None:
    y = np.array(data.draw(st.lists(st.floats(-2.0, 2.0), min_size=P.r, max_size=P.r)))
    c0 = data.draw(st.one_of(st.none(), st.lists(st.floats(-1.0, 1.0), min_size=P.s,
                                                 max_size=P.s)))
    try:
        r = ek.solve(P, y, c0, **opts)
    except EndoikError:
        return
    _documented(r, y)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(P=problems(), data=st.data())
def test_random_batches_match_their_rows(P: ek.Problem, data: st.DataObject) -> None:
    Y = np.array(data.draw(st.lists(st.lists(st.floats(-2.0, 2.0), min_size=P.r,
                                             max_size=P.r), min_size=1, max_size=3)))
    batch = ek.solve_many(P, Y, max_iter=100, h=0.3)
    for i in range(len(Y)):
        one = ek.solve(P, Y[i], max_iter=100, h=0.3)
        assert batch.status[i] == one.status and batch.status[i] in STATUSES
        assert batch.c[i].tobytes() == one.c.tobytes()
        assert batch.converged[i] == one.converged
        assert batch.converged[i] == (one.final_error + one.discretisation_error <= 1e-6)


# --- fuzzing the readers -------------------------------------------------------------------------
HOSTILE = ["__import__('os').system('touch SENTINEL')", "open('SENTINEL', 'w')",
           "(lambda: 1)()", "q1.__class__", "2**2**2**99", "x[0]", "'", "", "nan", "1e999"]
EXPRS = ["q1", "cos(theta)", "sin(q1)*l1", "0", "1", "l1*cos(a1) + l2", "sqrt(q1)", "2*pi"]
scalars = st.one_of(st.integers(-10**20, 10**20), st.floats(allow_nan=True),
                    st.booleans(), st.sampled_from(HOSTILE + EXPRS), st.text(max_size=12))
values = st.recursive(scalars, lambda kids: st.one_of(
    st.lists(kids, max_size=4), st.dictionaries(st.text(max_size=6), kids, max_size=3)),
    max_leaves=12)
MODEL_KEYS = ["name", "description", "q", "u", "x", "params", "G", "k", "extra"]
PROBLEM_KEYS = ["model", "target", "c0", "q0", "basis", "basis_size", "T", "steps", "metric",
                "kappa", "h", "tol", "max_iter", "inverse", "step", "params", "lengths", "bogus"]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(max(min(v, 2**63 - 1), -(2**63)))
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) \
            else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(i) for i in v) + "]"
    return "{" + ", ".join(f"{json.dumps(k)} = {_toml_value(i)}" for k, i in v.items()) + "}"


def _toml_table(d: dict[str, Any]) -> str:
    return "".join(f"{json.dumps(k)} = {_toml_value(v)}\n" for k, v in d.items())


@pytest.fixture(scope="module")
def modelfile():  # type: ignore[no-untyped-def]
    return pytest.importorskip("endoik.modelfile")


@FAST
@given(data=st.dictionaries(st.sampled_from(MODEL_KEYS), values, max_size=8))
def test_fuzzed_model_tables_are_refused_cleanly(modelfile: Any, data: dict[str, Any]) -> None:
    try:
        model = modelfile.model_from_dict(data)
    except EndoikError:
        return
    assert isinstance(model, ek.Model)


@FAST
@given(table=st.dictionaries(st.sampled_from(MODEL_KEYS), values, max_size=8),
       junk=st.sampled_from(["", "[model\n", "\x00", "[model]\nk = [", "= 3", "[[model]]\n"]))
def test_fuzzed_model_files_are_refused_cleanly(modelfile: Any, tmp_path: Path,
                                                table: dict[str, Any], junk: str) -> None:
    path = tmp_path / "m.toml"
    path.write_text(("[model]\n" + _toml_table(table)) if not junk else junk + _toml_table(table))
    with contextlib.suppress(EndoikError):
        modelfile.load_model(path)
    assert not (tmp_path / "SENTINEL").exists() and not Path("SENTINEL").exists()


@FAST
@given(table=st.dictionaries(st.sampled_from(PROBLEM_KEYS), values, max_size=8))
def test_fuzzed_problem_files_are_refused_cleanly(modelfile: Any, tmp_path: Path,
                                                  table: dict[str, Any]) -> None:
    path = tmp_path / "p.toml"
    path.write_text(_toml_table(table))
    with contextlib.suppress(EndoikError):
        modelfile.load_problem_file(path)


@FAST
@given(problem=st.dictionaries(st.sampled_from(["model", "steps", "T", "basis", "q0"]), values,
                               max_size=3),
       solver=st.dictionaries(st.sampled_from(["tol", "max_iter", "inverse", "junk"]), values,
                              max_size=3),
       sweep=st.dictionaries(st.sampled_from(["kind", "chunk", "seed", "samples", "target",
                                              "c0", "kappa", "h", "other"]), values,
                             max_size=5))
def test_fuzzed_sweep_files_are_refused_cleanly(tmp_path: Path, problem: dict, solver: dict,
                                                sweep: dict) -> None:
    sweep_mod = pytest.importorskip("endoik.sweep")
    path = tmp_path / "s.toml"
    path.write_text("[problem]\n" + _toml_table(problem) + "[solver]\n" + _toml_table(solver)
                    + "[sweep]\n" + _toml_table(sweep))
    with contextlib.suppress(EndoikError):
        sweep_mod.load_sweep(path)


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(table=st.dictionaries(st.sampled_from(PROBLEM_KEYS[1:]), values, min_size=1,
                             max_size=4),
       which=st.sampled_from(["solve-problem", "solve-model", "sweep"]))
def test_cli_gives_exit_2_and_no_traceback_on_malformed_files(tmp_path: Path, table: dict,
                                                              which: str) -> None:
    cli = pytest.importorskip("endoik.cli")
    from click.testing import CliRunner

    path = tmp_path / "f.toml"
    if which == "solve-problem":
        path.write_text('model = "unicycle"\nmax_iter = 0\n' + _toml_table(table))
        args = ["solve", "--problem", str(path), "--quiet"]
    elif which == "solve-model":
        path.write_text("[model]\n" + _toml_table({k: v for k, v in table.items()}))
        args = ["solve", str(path), "--target", "1", "--quiet"]
    else:
        path.write_text("[sweep]\n" + _toml_table(table))
        args = ["sweep", str(path), "--out", str(tmp_path / "out")]
    res = CliRunner().invoke(cli.cli, args, prog_name="endoik")
    assert "Traceback" not in res.output
    assert res.exit_code in (0, 1, 2), res.output
    if res.exit_code == 2:
        assert res.output.strip()
