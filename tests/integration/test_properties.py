"""Property-based tests: random valid models, bases, targets and settings give only documented
outcomes, every ``converged`` result reaches its target, and the file readers (model, problem,
sweep) and the command line refuse malformed input with an endoik error or exit status 2."""

from __future__ import annotations

import contextlib
import json
import math
import random
import re
import tomllib
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import sympy as sp
from budget import bounded_work
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from motion import motion

import endoik as ek
from endoik import Status
from endoik.errors import EndoikError

STATUSES = tuple(Status)
pytestmark = pytest.mark.usefixtures("generic_kernels")  # the problems draw many basis sizes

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
    if r.converged:  # a converged result really reaches its target, and so does the robot
        assert np.linalg.norm(r.problem.kinematics(r.c) - target) <= r.settings.tol
        mo = motion(r.problem, r.c)
        assert mo.exists and np.linalg.norm(mo.y - target) <= r.settings.tol, mo


OUTCOMES: Counter[str] = Counter()


@FAST
@given(P=problems(), opts=options(), data=st.data())
def _random_solve(P: ek.Problem, opts: dict[str, Any], data: st.DataObject) -> None:
    y = np.array(data.draw(st.lists(st.floats(-2.0, 2.0), min_size=P.r, max_size=P.r)))
    c0 = data.draw(st.one_of(st.none(), st.lists(st.floats(-1.0, 1.0), min_size=P.s,
                                                 max_size=P.s)))
    r = ek.solve(P, y, c0, **opts)  # every drawn setting is valid: no refusal is allowed
    _documented(r, y)
    OUTCOMES[str(r.status)] += 1


@pytest.mark.slow
def test_random_models_give_documented_outcomes() -> None:
    OUTCOMES.clear()
    _random_solve()
    assert sum(OUTCOMES.values()) >= 20, OUTCOMES  # (25 examples drawn)
    assert OUTCOMES["converged"] >= 8, OUTCOMES  # the check of converged results ran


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
           "(lambda: 1)()", "q1.__class__", "2**2**2**99", "x[0]", "'", "", "nan", "1e999",
           "exp(exp(exp(100)))", "q1 + sin(exp(exp(100)))", "asin(2)", "10**400",
           "\uff53\uff49\uff4e(q1)", "\ufb01", "sin(" * 70 + "1" + ")" * 70, "-1", "0", "1e12",
           "exp(700) * exp(700)"]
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
    import endoik.io.config

    return endoik.io.config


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
    try:  # tomllib is the oracle: what parses is returned key for key, or its bad key named
        parsed: dict[str, Any] | None = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError:
        parsed = None
    # a table where a problem file holds values (a model file's [model]) is named first, then
    # an unknown key; params and a pose target ({xyz = ..., rpy = ...}) are tables
    tables = [k for k, val in (parsed or {}).items()
              if isinstance(val, dict) and k not in ("params", "target")]
    bad = tables + [k for k in parsed or {} if k.replace("-", "_") not in modelfile.PROBLEM_KEYS
                    and k not in tables]
    try:
        out = modelfile.load_problem_file(path)
    except EndoikError as exc:
        assert parsed is None or bad, exc
        named = parsed is not None and (repr(bad[0]) in str(exc) or f"[{bad[0]}]" in str(exc))
        assert str(path) in str(exc) and ("TOML" in str(exc) if parsed is None else named), exc
        return
    assert parsed is not None and not bad
    assert repr(out) == repr({k.replace("-", "_"): v for k, v in parsed.items()})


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
    sweep_mod = pytest.importorskip("endoik.io.sweep")
    path = tmp_path / "s.toml"
    path.write_text("[problem]\n" + _toml_table(problem) + "[solver]\n" + _toml_table(solver)
                    + "[sweep]\n" + _toml_table(sweep))
    tables = {"problem": problem, "solver": solver, "sweep": sweep}
    try:
        loaded = sweep_mod.load_sweep(path)
    except EndoikError as exc:  # names the file, or the table.key at fault
        where = getattr(exc, "parameter", "")
        named = re.fullmatch(rf"{re.escape(str(path))}: \[(\w+)\] (\S+)", where)
        head, _, key = where.partition(".") if named is None else (named[1], "", named[2])
        if not key:
            assert where == "sweep" and str(path) in str(exc), exc
        else:
            key = key.split(".")[0].split("[")[0]
            assert head in tables and key in {*tables[head], "model", "target"}, exc
        assert str(exc).startswith(f"{where}: "), exc
        return
    assert isinstance(loaded, sweep_mod.Sweep) and "model" in problem and "target" in sweep


@settings(max_examples=15, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(table=st.dictionaries(st.sampled_from(PROBLEM_KEYS[1:]), values, min_size=1,
                             max_size=4),
       which=st.sampled_from(["solve-problem", "solve-model", "sweep"]))
def test_cli_gives_exit_2_and_no_traceback_on_malformed_files(tmp_path: Path, table: dict,
                                                              which: str) -> None:
    cli = pytest.importorskip("endoik.app.cli")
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


# --- hostile numbers and loose types: refused quickly, never a stray exception ---------------
def _text(draw: st.DrawFn, depth: int = 0) -> str:
    if depth > 3 or draw(st.booleans()):
        return draw(st.sampled_from(["1", "2", "100", "1e300", "pi", "E", "0.5", "700",
                                     "10**300", "-3"]))
    kind = draw(st.sampled_from(["exp", "sin", "log", "sqrt", "asin", "cosh", "**", "*", "+",
                                 "/"]))
    a = _text(draw, depth + 1)
    if kind in ("**", "*", "+", "/"):
        return f"({a}) {kind} ({_text(draw, depth + 1)})"
    return f"{kind}({a})"


@settings(max_examples=60, deadline=None, derandomize=True)
@given(data=st.data())
def test_constant_texts_are_evaluated_or_refused_within_a_second(data: st.DataObject) -> None:
    from endoik.io.config import parse_number

    text = _text(data.draw)
    with bounded_work(10, text):
        try:
            value = parse_number("T", text)
        except EndoikError:
            value = None
    assert value is None or math.isfinite(value)


loose = st.one_of(
    st.lists(st.text(max_size=3), min_size=1, max_size=3),
    st.lists(st.booleans(), min_size=1, max_size=3),
    st.lists(st.complex_numbers(allow_nan=False, allow_infinity=False, max_magnitude=10),
             min_size=1, max_size=3).map(np.array),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3).map(
        lambda v: np.ma.masked_array(v, [0, 1, 0])),
    st.lists(st.sampled_from([None, "1", 1j, True, object()]), min_size=3, max_size=3),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3).map(lambda v: [str(x) for x in v]),
    st.lists(st.floats(-2, 2), min_size=3, max_size=3).map(lambda v: np.array(v).astype(str)),
    st.sampled_from(["1,2,3", b"123", None, 3.0, {"a": 1}]),
)


@FAST
@given(value=loose, where=st.sampled_from(["target", "c0", "many"]))
def test_loose_types_are_refused_at_every_entry_point(chained: ek.Problem, value: Any,
                                                      where: str) -> None:
    with pytest.raises(EndoikError):
        if where == "target":
            ek.solve(chained, value)
        elif where == "c0":
            ek.solve(chained, (1.0, 1.0, 1.0), value)
        else:
            ek.solve_many(chained, [value])
