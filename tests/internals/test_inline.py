"""The textual inlining of the kernel module's helpers: the same results, the same order of
evaluation, and the calls it cannot write out left alone."""

from __future__ import annotations

import ast
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import endoik as ek
from endoik.kernels import codegen
from endoik.kernels import inline as _inline
from endoik.kernels import source as ksource
from endoik.kernels.inline import expand, inline_candidates

#: A stand-in for Numba's decorator, so that the texts run as plain Python.
_PRELUDE = "def njit(*a, **k):\n    return lambda f: f\n\n"

_SOURCE = textwrap.dedent('''
    import math

    LOG = []

    def tick(v):
        LOG.append(v)
        return v

    @njit(inline='always')
    def _axpy(x, a, y):
        """x + a y for pairs."""
        return (x[0] + a * y[0], x[1] + a * y[1])

    @njit(inline='always')
    def _view(buf, o, n):
        return buf[o:o + n], o + n

    @njit(inline='always')
    def _scaled(v, w):
        w = 2.0 * w  # a parameter rebound in the body
        total = 0.0
        for i in range(len(v)):
            if v[i] < 0.0:
                break
            total += w * v[i]
        return total

    @njit(inline='always')
    def _store(t, v):
        v[0] = t[0]
        v[1] = t[1]

    @njit(inline='always')
    def _early(x):
        if x > 0.0:
            return 1.0
        return -1.0

    @njit(inline='always')
    def _positive(x):
        return x > 0.0

    @njit(inline='always')
    def _uses_global(x):
        return math.sqrt(x)

    @njit()
    def caller(q, buf, w):
        a, o = _view(buf, 0, 2)
        b, o = _view(buf, o, 3)
        q = _axpy(q, w, _axpy(q, tick(1.5), (tick(2.0), tick(3.0))))
        s = _scaled(b, w)
        s2 = _scaled(buf[tick(2):], tick(0.5))
        out = [0.0, 0.0]
        _store(q, out)
        if not _positive(s - 100.0):
            s += 1.0
        e = _early(s) + _early(-s)
        return q, a, b, o, s, s2, out, e, _uses_global(s)

    @njit()
    def shadowing(x):
        math = 3.0
        return _uses_global(x) + math
''')


def _run(source: str) -> tuple[Any, list[float], float]:
    space: dict[str, Any] = {}
    exec(compile(_PRELUDE + source, "<kernels>", "exec"), space)
    result = space["caller"]((1.0, 2.0), np.arange(6.0), 0.25)
    return result, list(space["LOG"]), space["shadowing"](4.0)


def test_the_written_out_module_computes_what_the_original_does() -> None:
    expanded = expand(_SOURCE)
    before, log_before, sh_before = _run(_SOURCE)
    after, log_after, sh_after = _run(expanded)
    for x, y in zip(before, after, strict=True):
        np.testing.assert_array_equal(np.asarray(x, dtype=object), np.asarray(y, dtype=object))
    # every argument evaluated once, left to right, as the calls did
    assert log_after == log_before == [1.5, 2.0, 3.0, 2, 0.5]
    assert sh_after == sh_before == 5.0


def _calls(source: str, function: str) -> list[str]:
    tree = ast.parse(source)
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == function)
    return [c.func.id for c in ast.walk(fn) if isinstance(c, ast.Call)
            and isinstance(c.func, ast.Name)]


def test_which_calls_are_written_out() -> None:
    expanded = expand(_SOURCE)
    calls = _calls(expanded, "caller")
    # written out: the views, the tuple arithmetic (also as an argument), the loop with a
    # rebound parameter, a call standing as a statement, a test; left: several returns
    for gone in ("_view", "_axpy", "_scaled", "_store", "_positive", "_uses_global"):
        assert gone not in calls, gone
    assert calls.count("_early") == 2
    assert "tick" in calls and "range" in calls
    # a caller's local named like a helper's global: that call is left to Numba
    assert "_uses_global" in _calls(expanded, "shadowing")
    assert set(inline_candidates(ast.parse(_SOURCE))) == {
        "_axpy", "_view", "_scaled", "_store", "_positive", "_uses_global"}


def test_a_module_without_helpers_is_returned_as_it_was() -> None:
    text = "def f(x):\n    # a comment\n    return x\n"
    assert expand(text) == text


def test_the_kernel_entry_points_call_no_helper_that_could_be_written_out() -> None:
    source = codegen.kernel_source(ek.models.get("chained-form"), 2)
    tree = ast.parse(source)
    marked = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)
              and _inline._is_inline(n)}
    assert {"_sens_step", "_direction", "_chol_solve", "model_stage", "_vector_at"} <= marked
    for name in ("solve_loop", "solve_loop_task", "recheck", "_propagate_sens", "forward",
                 "solve_batch"):
        left = set(_calls(source, name)) & marked
        assert left <= {"_task_wrap"}, (name, left)


@pytest.mark.slow
def test_written_out_kernels_give_the_numbers_of_numba_inlined_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The same solve of a mobile manipulator (its iterates, errors and Jacobian),
    bit for bit, when the helpers are left to Numba's own inlining."""
    model = ek.models.get("unicycle-2r")
    runs = []
    for written in (True, False):
        for name, value in (("_LOADED", {}), ("_BY_MODEL", {})):
            monkeypatch.setattr(codegen, name, value)
        if not written:  # another text for the same model: a cache folder of its own
            monkeypatch.setenv("ENDOIK_CACHE_DIR", str(tmp_path))
            monkeypatch.setattr(ksource, "expand", lambda text: text)
        problem = ek.Problem(model, ek.Basis.fourier(1, T=1.0), steps=60)
        result = ek.solve(problem, [1.0, 0.5], step="adaptive", tol=1e-9)
        y, J = problem.kinematics_and_jacobian(result.c)
        text = Path(problem._engine.module.__file__).read_text()
        runs.append((result, y, J, text))
    (a, ya, Ja, text_a), (b, yb, Jb, text_b) = runs
    # two different texts were compiled: one step of RK4 written out, or called
    steps = {"_sens_step", "model_sens_step"}  # the staged step, or the column step
    assert not steps & set(_calls(text_a, "_propagate_sens"))
    assert len(steps & set(_calls(text_b, "_propagate_sens"))) == 1
    assert a.status == b.status == "converged"
    assert a.iterations == b.iterations
    np.testing.assert_array_equal(a.c, b.c)
    np.testing.assert_array_equal(a.error_norms, b.error_norms)
    np.testing.assert_array_equal(a.error, b.error)
    np.testing.assert_array_equal(ya, yb)
    np.testing.assert_array_equal(Ja, Jb)


def test_the_collector_is_left_as_it_was_found() -> None:
    import gc

    enabled = gc.isenabled()
    try:
        for state in (True, False):
            (gc.enable if state else gc.disable)()
            expand(_SOURCE + f"\nSTATE = {state}\n")  # a new text: not a kept result
            assert gc.isenabled() is state
    finally:
        (gc.enable if enabled else gc.disable)()
