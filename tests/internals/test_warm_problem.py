"""A warm ``endoik solve``: a catalogue problem rebuilt from its signed record without SymPy
(:mod:`endoik.io.warm`), equal bit for bit to the problem built the usual way, and how records
that do not fit are ignored.
"""

from __future__ import annotations

import json
import math
import pickle
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import endoik as ek
from endoik.errors import ModelError
from endoik.expressions import parse_expression
from endoik.io import warm
from endoik.io.config import build_problem, make_basis, parse_number
from endoik.io.warm import RecordedModel
from endoik.kernels import codegen
from endoik.problem.basis_record import Printed

pytestmark = pytest.mark.usefixtures("generic_kernels")  # the cases vary the basis

CASES = [
    {"model": "chained-form"},
    {"model": "chained-form", "basis": "fourier", "basis_size": 5, "T": "2*pi", "steps": 60,
     "q0": [0.1, 0, 0], "metric": "L2"},
    {"model": "chained-form", "basis": "legendre", "basis_size": 3, "T": 3, "steps": 45},
    {"model": "chained-form", "basis": "piecewise", "basis_size": 4, "steps": 30},
    {"model": "unicycle-2r", "steps": 50},
    {"model": "planar-arm", "lengths": [1, 0.5]},
]

#: Refuses to import SymPy: run before the command in a subprocess.
BLOCK_SYMPY = """
import sys
class NoSympy:
    def find_spec(self, name, path=None, target=None):
        if name == "sympy" or name.startswith("sympy."):
            raise ImportError("SymPy imported: " + name)
sys.meta_path.insert(0, NoSympy())
"""


def _recalled(opts: dict[str, Any]) -> tuple[Any, Any, list[int]]:
    """The problem built the usual way (recorded) and rebuilt from its record, and the list
    that counts the builds the rebuilt one asked for."""
    problem = build_problem(opts)
    _ = problem.kernels
    assert warm.remember(opts, problem)
    calls: list[int] = []

    def build() -> Any:
        calls.append(1)
        return build_problem(opts)

    again = warm.recall(opts, build)
    assert again is not None
    return problem, again, calls


@pytest.mark.parametrize("opts", CASES, ids=[json.dumps(c) for c in CASES])
def test_a_recalled_problem_solves_as_the_built_one_bit_for_bit(opts: dict[str, Any]) -> None:
    problem, again, calls = _recalled(opts)
    assert isinstance(again.model, RecordedModel)
    for name in ("q0", "prm", "M", "Minv", "tab1", "tab2", "tab4"):
        np.testing.assert_array_equal(getattr(again, name), getattr(problem, name), name)
    assert (again.steps, again.ht, again.s, again.T) == (problem.steps, problem.ht, problem.s,
                                                        problem.T)
    assert again.describe() == problem.describe()
    c0 = problem.default_start()
    target = problem.kinematics(np.linspace(-0.4, 0.5, problem.s))
    a = ek.solve(problem, target, c0, tol=1e-9, max_iter=400)
    b = ek.solve(again, target, c0, tol=1e-9, max_iter=400)
    assert a.status == b.status and a.iterations == b.iterations and a.message == b.message
    np.testing.assert_array_equal(a.c, b.c)
    np.testing.assert_array_equal(a.error_norms, b.error_norms)
    assert a.discretisation_error == b.discretisation_error or (
        math.isnan(a.discretisation_error) and math.isnan(b.discretisation_error))
    assert calls == []  # solved without the model's expressions
    # the expressions, when read, are the model's own, built once
    assert again.model.k == problem.model.k and again.model.params == problem.model.params
    if problem.basis is not None and problem.basis.kind != "piecewise":
        assert tuple(again.basis.functions) == problem.basis.functions
    assert len(calls) == 1


def test_a_shipped_robot_with_its_defaults_is_not_recorded() -> None:
    """A robot's problem carries its defaults (joint limits, a start state, timing), which a
    record does not hold: it is built the usual way every time, never recalled without them."""
    opts = {"model": "tiago", "basis": "fourier", "basis_size": 3, "steps": 40}
    problem = build_problem(opts)
    assert problem.model.robot is not None and problem.constraints[0] == ek.JointLimits()
    assert not warm.remember(opts, problem)
    assert warm.recall(opts, lambda: build_problem(opts)) is None


def test_a_model_file_is_recalled_keyed_by_its_bytes(tmp_path: Path) -> None:
    from endoik.io.config import model_to_toml

    path = tmp_path / "robot.toml"
    text = model_to_toml(ek.models.get("unicycle-2r")).replace('"unicycle-2r"', '"my-robot"')
    path.write_text(text)
    opts = {"model": "robot.toml", "steps": 30}
    problem = build_problem(opts, base=tmp_path)
    assert warm.remember(opts, problem, tmp_path)
    again = warm.recall(opts, lambda: build_problem(opts, base=tmp_path), tmp_path)
    assert again is not None and again.model.name == "my-robot"
    assert again.model.structure_digest == problem.model.structure_digest
    for name in ("q0", "prm", "tab1", "tab2", "tab4"):
        np.testing.assert_array_equal(getattr(again, name), getattr(problem, name), name)
    assert again.model.G == problem.model.G  # built from the file on first read
    assert warm.recall(opts, lambda: None) is None  # the same name in another folder: none
    path.write_text(text.replace("l1 = 1.0", "l1 = 1.5"))
    assert warm.recall(opts, lambda: None, tmp_path) is None  # the file changed


def test_a_record_serves_only_its_own_key(monkeypatch: pytest.MonkeyPatch) -> None:
    opts = {"model": "chained-form", "steps": 70}
    _recalled(opts)
    assert warm.recall({**opts, "steps": 71}, lambda: None) is None
    assert warm.recall({**opts, "T": 6}, lambda: None) is None
    monkeypatch.setattr(warm, "package_digest", lambda: "0" * 64)  # endoik's files changed
    assert warm.recall(opts, lambda: None) is None


def test_tampered_foreign_or_broken_records_are_ignored() -> None:
    opts = {"model": "chained-form", "steps": 80}
    _recalled(opts)
    key = warm._key(opts)
    assert key is not None
    stem = codegen.record_stem("problem", key)
    path = codegen.cache_dir() / f"{stem}.sig"
    data = path.read_bytes()
    record = codegen.read_record(stem)
    try:
        path.write_bytes(data.replace(b'"steps": 80', b'"steps": 81'))  # not signed so
        assert warm.recall(opts, lambda: None) is None
        assert codegen.write_record(stem, {**record, "key": {**key, "options": {}}})
        assert warm.recall(opts, lambda: None) is None  # signed, for another key
        assert codegen.write_record(stem, {"key": key, "model": {"name": "x"}})
        assert warm.recall(opts, lambda: None) is None  # signed, fields missing
    finally:
        path.write_bytes(data)
    assert warm.recall(opts, lambda: build_problem(opts)) is not None


def test_what_is_not_recorded() -> None:
    opts = {"model": "chained-form", "steps": 90}
    problem = build_problem(opts)
    assert warm._key({"model": "robot.py:make"}) is None  # a Python file: code, not data
    assert warm._key({"model": "absent.toml"}) is None  # no file to read
    assert warm._key({**opts, "constraints": ["|u1| <= 1"]}) is None
    assert warm._key({**opts, "q0": [float("nan"), 0, 0]}) is None  # not strict JSON
    weighted = ek.Problem(problem.model, problem.basis, steps=90, metric="L2", R=2 * np.eye(2))
    assert warm._describe(weighted) is None
    with_task = ek.Problem(problem.model, problem.basis, steps=90,
                           task=ek.tasks.Task.planar(heading_weight=2.0))
    assert warm._describe(with_task) is None
    _, again, _ = _recalled(opts)
    assert warm._describe(again) is None  # a recorded model is not recorded again


def test_a_record_that_does_not_fit_its_model_is_refused_when_read() -> None:
    problem = build_problem({"model": "chained-form"})
    data = warm._describe(problem)
    assert data is not None
    model = RecordedModel({**data["model"], "structure_digest": "0" * 64},
                          lambda: problem.model)
    assert model.n == 3 and model.r == 3  # the record's numbers need no build
    with pytest.raises(ModelError, match="does not match"):
        _ = model.G


def test_a_recalled_problem_pickles_as_the_problem_itself() -> None:
    opts = {"model": "chained-form", "steps": 100}
    problem, again, _calls = _recalled(opts)
    copy = pickle.loads(pickle.dumps(again))
    assert type(copy.model) is ek.Model
    assert copy.model.structure_digest == problem.model.structure_digest
    assert copy.basis.functions == problem.basis.functions
    target = [1.0, 1.0, 1.0]
    a, b = ek.solve(problem, target), ek.solve(copy, target)
    np.testing.assert_array_equal(a.c, b.c)


@pytest.mark.parametrize("kind", ["paper", "fourier", "legendre"])
def test_the_printed_basis_is_the_lambdified_one(kind: str) -> None:
    basis = make_basis(kind, 7 if kind != "paper" else 2, 2.5)
    printed = Printed(basis._numeric.source)
    ts = np.linspace(-0.1, 2.6, 1001)
    np.testing.assert_array_equal(printed(ts), basis._numeric(ts))
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(printed))(ts), basis.values(ts))


def test_plain_numbers_are_read_as_the_grammar_reads_them() -> None:
    rng = random.Random(7)
    texts = ["2", "-0", "-0.0", "+3", "0.1", "1e-3", "-2.5E+10", ".5", "5.", "0e-400",
             "123456789012345678901234567890", "0.30000000000000004", "1" + "0" * 300,
             "2.2250738585072014e-308"]
    for _ in range(500):
        digits = rng.randint(1, 20)
        texts += [repr(rng.uniform(-1e3, 1e3)), f"{rng.lognormvariate(0, 30):.{digits}g}",
                  str(rng.randint(-10**20, 10**20))]
    for text in texts:
        got, want = parse_number("x", text), float(parse_expression(text, {}))
        assert got == want and math.copysign(1, got) == math.copysign(1, want), text
    with pytest.raises(ek.InvalidInputError, match="x: expected a finite real number"):
        parse_number("x", "1e400")
    for text in ("4.9e-324", "-1e-400", "1e-310"):  # subnormal or underflowing: both refuse
        with pytest.raises(ek.InvalidInputError, match="x: expected a number that is 0 or at "
                           "least 2.23e-308 in magnitude"):
            parse_number("x", text)
        with pytest.raises(ek.ExpressionError, match="a number that is 0 or at least"):
            parse_expression(text, {})


def test_importing_endoik_imports_no_sympy() -> None:
    code = BLOCK_SYMPY + "import endoik, endoik.app.cli; print('sympy' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


@pytest.mark.slow  # two processes
def test_a_warm_solve_imports_no_sympy_and_says_the_same(tmp_path: Path) -> None:
    def solve(block: bool) -> subprocess.CompletedProcess:
        code = ((BLOCK_SYMPY if block else "import sys\n")
                + "sys.argv = ['endoik', 'solve', 'chained-form', '--target', '2', '3', '4', "
                "'--steps', '110', '--kappa', '0.5']\nfrom endoik.app.cli import main\nmain()\n")
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=300, cwd=tmp_path)

    first = solve(False)
    assert first.returncode == 0, first.stderr
    second = solve(True)
    assert second.returncode == 0, second.stderr

    def lines(text: str) -> list[str]:
        return [ln for ln in text.splitlines() if not ln.startswith("time")]

    assert lines(second.stdout) == lines(first.stdout)
    assert "status       converged" in first.stdout
