"""Configuration: the TOML model format, problem files, model specs, bases by name and the one
problem builder shared by the command line and sweeps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from budget import bounded_work

import endoik as ek
from endoik.io import config as mf
from endoik.models import CATALOGUE

ISSUE_EXAMPLE = """\
[model]
name = "unicycle-2r"
q = ["px", "py", "theta"]        # platform posture
u = ["v", "w"]                   # controls
x = ["a1", "a2"]                 # arm joints (may be empty)
params = { l1 = 1.0, l2 = 0.5 }  # numeric values of other symbols
G = [["cos(theta)", "0"], ["sin(theta)", "0"], ["0", "1"]]
k = ["px + l1*cos(theta + a1) + l2*cos(theta + a1 + a2)", \
"py + l1*sin(theta + a1) + l2*sin(theta + a1 + a2)"]
"""


def numeric(model: ek.Model):
    """(G, k) as functions of (q, x) by symbol name, parameters substituted."""
    G = sp.lambdify([model.q, model.x], model.G.subs(model.params), "numpy")
    k = sp.lambdify([model.q, model.x], model.k.subs(model.params), "numpy")
    return G, k


def write(tmp_path: Path, text: str, name: str = "m.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_issue_example_equals_the_catalogue_model(tmp_path: Path) -> None:
    m = mf.load_model(write(tmp_path, ISSUE_EXAMPLE))
    ref = ek.models.unicycle_2r()
    assert (m.n, m.m, m.p, m.r, m.name) == (3, 2, 2, 2, "unicycle-2r")
    (G1, k1), (G2, k2) = numeric(m), numeric(ref)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q, x = rng.normal(size=3), rng.normal(size=2)
        np.testing.assert_allclose(np.asarray(G1(q, x), float), np.asarray(G2(q, x), float))
        np.testing.assert_allclose(np.asarray(k1(q, x), float), np.asarray(k2(q, x), float))


@pytest.mark.parametrize("name", sorted(CATALOGUE))
def test_catalogue_round_trip(tmp_path: Path, name: str) -> None:
    ref = CATALOGUE[name].factory()
    back = mf.load_model(write(tmp_path, mf.model_to_toml(ref)))
    assert [str(s) for s in back.q] == [str(s) for s in ref.q]
    assert [str(s) for s in back.x] == [str(s) for s in ref.x]
    assert {str(s): v for s, v in back.params.items()} == \
        {str(s): v for s, v in ref.params.items()}
    (G1, k1), (G2, k2) = numeric(back), numeric(ref)
    rng = np.random.default_rng(2)
    q, x = 0.5 * rng.normal(size=ref.n), rng.normal(size=ref.p)
    np.testing.assert_allclose(np.asarray(k1(q, x), float), np.asarray(k2(q, x), float))
    if ref.n:
        np.testing.assert_allclose(np.asarray(G1(q, x), float), np.asarray(G2(q, x), float))


def test_stationary_arm_file(tmp_path: Path) -> None:
    m = mf.load_model(write(tmp_path, '[model]\nname = "2r"\nx = ["a", "b"]\n'
                            'params = { l = 2 }\nk = ["l*cos(a) + cos(a + b)", '
                            '"l*sin(a) + sin(a + b)"]\n'))
    assert (m.n, m.p, m.r) == (0, 2, 2)
    assert np.allclose(ek.Problem(m).kinematics([0.0, 0.0]), [3.0, 0.0])


BAD = {
    "unknown key": ('[model]\nname = "a"\nx = ["a"]\nk = ["a"]\nH = 1\n', "unknown key"),
    "no k": ('[model]\nname = "a"\nx = ["a"]\n', "needs the key 'k'"),
    "two tables": ('[model]\nname = "a"\nx = ["a"]\nk = ["a"]\n[other]\n', "exactly one"),
    "G rows": ('[model]\nname = "a"\nq = ["a", "b"]\nu = ["v"]\nG = [["1"]]\nk = ["a"]\n',
               "expected 2 rows"),
    "G cols": ('[model]\nname = "a"\nq = ["a"]\nu = ["v"]\nG = [["1", "0"]]\nk = ["a"]\n',
               r"G\[0\]: expected 1 entries"),
    "duplicate": ('[model]\nname = "a"\nq = ["a"]\nu = ["a"]\nG = [["1"]]\nk = ["a"]\n',
                  "appears in both q and u"),
    "reserved": ('[model]\nname = "a"\nx = ["sin"]\nk = ["sin"]\n', "function or constant"),
    "bad symbol": ('[model]\nname = "a"\nx = ["a b"]\nk = ["a"]\n', "not a valid symbol"),
    "param value": ('[model]\nname = "a"\nx = ["a"]\nparams = { l = "big" }\nk = ["l*a"]\n',
                    r"params\.l: expected a finite number"),
    "undeclared": ('[model]\nname = "a"\nx = ["a"]\nk = ["a*b"]\n', r"k\[0\]: .*'b'"),
    "G uses x": ('[model]\nname = "a"\nq = ["p"]\nu = ["v"]\nx = ["a"]\nG = [["a"]]\n'
                 'k = ["p + a"]\n', r"G\[0\]\[0\]"),
    "G on arm": ('[model]\nname = "a"\nx = ["a"]\nG = [["1"]]\nk = ["a"]\n', "has no G"),
    "code": ('[model]\nname = "a"\nx = ["a"]\nk = ["__import__(\'os\').getcwd()"]\n',
             r"k\[0\]: .*not allowed"),
    "lambda": ('[model]\nname = "a"\nx = ["a"]\nk = ["(lambda: 1)()"]\n', r"k\[0\]"),
    "k not list": ('[model]\nname = "a"\nx = ["a"]\nk = "a"\n', "non-empty list"),
    "toml syntax": ('[model\n', "valid TOML"),
    "exponent tower": ('[model]\nname = "a"\nq = ["px"]\nu = ["v"]\nG = [["1"]]\n'
                       'k = ["px + sin(exp(exp(100)))"]\n', r"k\[0\]: .*number too large"),
    "n = 150": ('[model]\nname = "a"\nq = [' + ", ".join(f'"q{i}"' for i in range(150))
                + ']\nu = ["v"]\nk = ["q0"]\n', "150 symbols; at most 64"),
    "r = 400": ('[model]\nname = "a"\nx = ["a"]\nk = [' + ", ".join(['"a"'] * 400) + ']\n',
                "400 task coordinates; at most 64"),
    "folded symbol": ('[model]\nname = "a"\nx = ["\ufb01"]\nk = ["\ufb01"]\n',
                      "reads as 'fi'"),
    "folded function": ('[model]\nname = "a"\nx = ["a"]\nk = ["\uff53\uff49\uff4e(a)"]\n',
                        r"k\[0\]: .*U\+FF53"),
    "sweep file": ('[problem]\nmodel = "x"\n[sweep]\ntarget = [1]\n', "looks like a sweep file"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_model_files_name_the_key(tmp_path: Path, case: str) -> None:
    text, match = BAD[case]
    with bounded_work(20, "refused at once, not after minutes in SymPy"), \
            pytest.raises(ek.EndoikError, match=match) as info:
        mf.load_model(write(tmp_path, text))
    if case != "toml syntax":
        assert str(tmp_path / "m.toml") in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(ek.InvalidInputError, match="an existing TOML file"):
        mf.load_model("/nonexistent/m.toml")


def test_parse_number() -> None:
    assert mf.parse_number("T", "2*pi") == pytest.approx(2 * math.pi)
    assert mf.parse_number("T", 3) == 3.0
    for bad in ("x", True, "1/0", [1], "inf", 10**400):
        with pytest.raises(ek.InvalidInputError, match="T"):
            mf.parse_number("T", bad)
    for text in ("nan", "-inf", " Infinity ", "+NaN"):  # said as such, not an undeclared name
        with pytest.raises(ek.InvalidInputError, match="finite real number") as info:
            mf.parse_number("T", text)
        assert "undeclared" not in str(info.value)


@pytest.mark.parametrize("text", ["exp(exp(exp(100)))", "sin(exp(exp(100)))",
                                  "exp(exp(100))", "10**400", "asin(2)", "ｓｉｎ(1)",
                                  "2**2**2**99", "cos(" * 70 + "1" + ")" * 70])
def test_parse_number_refuses_unbounded_numbers_at_once(text: str) -> None:
    with bounded_work(10, text), pytest.raises(ek.InvalidInputError,
                                               match="T: expected a real number"):
        mf.parse_number("T", text)


def test_bases_by_name_and_size_is_functions_per_control() -> None:
    b = mf.make_basis("paper", None, 2 * math.pi)
    np.testing.assert_allclose(b.values([math.pi / 2])[0], [1.0, 1.0])
    assert mf.make_basis("paper", 2, 1.0).size == 2
    for kind, size in (("fourier", 1), ("fourier", 5), ("legendre", 1), ("legendre", 4),
                       ("piecewise", 6)):
        basis = mf.make_basis(kind, size, 1.0)
        assert basis.size == size and basis.kind == kind  # one set of kind names
    assert mf.make_basis("fourier", 5, 1.0).order == 2
    with pytest.raises(ek.ChoiceError, match="basis"):
        mf.make_basis("wavelet", 1, 1.0)
    with pytest.raises(ek.ChoiceError, match="'piecewise'"):
        mf.make_basis("piecewise_constant", 4, 1.0)  # one set of names: Basis.kind's
    with pytest.raises(ek.InvalidInputError, match="basis_size: expected an odd number"):
        mf.make_basis("fourier", 2, 1.0)
    with pytest.raises(ek.InvalidInputError, match="basis_size"):
        mf.make_basis("paper", 3, 1.0)
    with pytest.raises(ek.InvalidTypeError, match="basis_size"):
        mf.make_basis("legendre", "3", 1.0)
    assert mf.basis_name(mf.make_basis("paper", None, 1.0)) == "paper"
    assert mf.basis_name(mf.make_basis("legendre", 2, 1.0)) == "legendre"


def test_default_basis_is_a_property_of_the_catalogue_entry(tmp_path: Path) -> None:
    entry = CATALOGUE["chained-form"]
    assert entry.basis == ("paper", 2, 2 * math.pi)
    assert mf.default_basis(entry) == mf.default_basis("chained-form") == entry.basis
    assert mf.default_basis("unicycle") == mf.DEFAULT_BASIS == ("fourier", 3, 1.0)
    # a model that is not the catalogue's gets the general default, whatever its name
    text = mf.model_to_toml(ek.models.chained_form())
    write(tmp_path, text, "cf.toml")
    pr = mf.build_problem({"model": "cf.toml"}, base=tmp_path)
    assert pr.model.name == "chained-form" and pr.basis.kind == "fourier" and pr.b == 3
    assert mf.build_problem({"model": "chained-form"}).basis.kind == "functions"


def test_build_problem_is_the_papers_problem(chained: ek.Problem) -> None:
    pr = mf.build_problem({"model": "chained-form"})
    assert (pr.s, pr.steps, pr.T, pr.metric) == (4, 200, 2 * math.pi, "coefficients")
    c = [0.3, -0.2, 0.5, 0.1]
    np.testing.assert_array_equal(pr.kinematics(c), chained.kinematics(c))
    other = mf.build_problem({"model": "unicycle-2r", "basis": "legendre", "basis_size": 3,
                              "T": "2", "steps": 50, "q0": [0, 0, 0.5],
                              "params": {"l1": "0.8"}})
    assert (other.b, other.T, other.steps, other.q0[2], other.s) == (3, 2.0, 50, 0.5, 8)
    assert {str(k): val for k, val in other.model.params.items()}["l1"] == 0.8


@pytest.mark.parametrize(("options", "exc", "match"), [
    ({"model": "planar-arm", "steps": 10}, ek.InvalidInputError, "steps: expected nothing"),
    ({"model": "planar-arm", "metric": "L2"}, ek.InvalidInputError, "metric: expected nothing"),
    ({"model": "planar-arm", "T": 2}, ek.InvalidInputError, "T: expected nothing"),
    ({"model": "planar-arm", "q0": [0]}, ek.InvalidInputError, "q0: expected nothing"),
    ({"model": "unicycle", "basis_size": "3"}, ek.InvalidTypeError, "basis_size: expected an "
     "integer"),
    ({"model": "unicycle", "basis_size": 4}, ek.InvalidInputError, "basis_size: expected an odd"),
    ({"model": "unicycle", "basis": "piecewise_constant"}, ek.ChoiceError,
     "basis: expected one of"),
    ({"model": "unicycle", "T": "exp(exp(exp(100)))"}, ek.InvalidInputError, "T: expected"),
    ({"model": "unicycle", "T": -1}, ek.InvalidInputError, r"T: expected a number in \(0.0"),
    ({"model": "unicycle-2r", "params": {"l1": -1}}, ek.InvalidInputError,
     r"params.l1: expected a number in \(0.0, inf\]"),
    ({"model": "kinematic-car", "params": {"L": 0}}, ek.InvalidInputError,
     "params: expected.*declared positive"),
    ({"model": "planar-arm", "params": {"l2": -3}}, ek.InvalidInputError,
     "params: expected.*declared positive"),
    ({"model": "unicycle", "steps": 10**8}, ek.InvalidInputError, "steps: expected an integer"),
    ({"model": "unicycle", "steps": 10**7, "basis": "piecewise", "basis_size": 2001},
     ek.InvalidInputError, "steps and basis_size: expected a size that fits in memory"),
    ({"model": {"name": "x"}}, ek.InvalidTypeError, r"model: expected a model spec.*\[model\] "
     "table belongs in a model file"),
    ({"model": 3}, ek.InvalidTypeError, "model: expected a model name"),
    ({"model": ["chained-form"]}, ek.InvalidTypeError, "model: expected a model name"),
    ({"model": "unicycle", "bogus": 1}, ek.ChoiceError, "problem key: expected one of"),
])
def test_build_problem_refuses_naming_the_key(options: dict, exc: type, match: str) -> None:
    with bounded_work(50, "refused before building"), pytest.raises(exc, match=match):
        mf.build_problem(options)


def test_params_are_checked_by_the_factory_and_the_symbols() -> None:
    with pytest.raises(ek.InvalidInputError, match="params.l1"):
        mf.resolve_model("unicycle-2r", params={"l1": -1})
    with pytest.raises(ek.ModelError, match="declared positive"):
        ek.models.unicycle_2r().with_params(l1=-1)
    with pytest.raises(ek.ModelError, match="declared positive"):
        ek.models.kinematic_car().with_params(L=0.0)
    assert ek.models.unicycle_3r(h=0.0).r == 3  # h >= 0 is the factory's rule, and the symbol's
    assert mf.resolve_model("unicycle-3r", params={"h": 0}).params


def test_check_solver_refuses_what_solve_refuses(chained: ek.Problem) -> None:
    """The settings a sweep checks before starting are refused by solve too, with the same
    parameter named (so the two checks cannot drift apart)."""
    bad = [{"kappa": -1}, {"kappa": 0}, {"kappa": "abc"}, {"h": 0}, {"h": -1}, {"tol": -1},
           {"tol": 0}, {"max_iter": "abc"}, {"max_iter": -1}, {"max_iter": 1.5},
           {"max_iter": 10**9}, {"inverse": "svd"}, {"step": "adapt"},
           {"kappa": 0.5, "inverse": "transpose"}, {"kappa": False, "inverse": "pinv"},
           {"h": 2.0, "step": "adaptive"}, {"grow": 0.5}, {"shrink": 1.0}, {"h_min": 0.0},
           {"h_min": 2.0, "h_max": 1.0}, {"kappa": True}, {"tol": float("nan")}]
    for options in bad:
        with pytest.raises(ek.InvalidInputError) as ours:
            mf.check_solver(options)
        with pytest.raises(ek.InvalidInputError) as theirs:
            ek.solve(chained, (1.0, 1.0, 1.0), max_iter=options.pop("max_iter", 0), **options)
        assert ours.value.parameter == theirs.value.parameter, (options, ours.value)
    assert mf.check_solver({"kappa": "1/2", "h": 0.1}) == {"kappa": 0.5, "h": 0.1,
                                                           "inverse": "sri", "step": "fixed"}


def test_resolve_model(tmp_path: Path) -> None:
    assert mf.resolve_model("planar-arm", lengths=[1, 2]).p == 2
    m = mf.resolve_model("unicycle-2r", params={"l1": "0.25"})
    assert {str(s): v for s, v in m.params.items()}["l1"] == 0.25
    write(tmp_path, ISSUE_EXAMPLE, "robot.toml")
    assert mf.resolve_model("robot.toml", base=tmp_path).name == "unicycle-2r"
    (tmp_path / "f.py").write_text("import endoik\n\ndef make():\n"
                                   "    return endoik.models.unicycle()\n")
    assert mf.resolve_model(f"{tmp_path / 'f.py'}:make").name == "unicycle"
    with pytest.raises(ek.ChoiceError, match="model"):
        mf.resolve_model("no-such-model")
    with pytest.raises(ek.InvalidInputError, match="lengths"):
        mf.resolve_model("unicycle", lengths=[1.0])
    with pytest.raises(ek.InvalidInputError, match="params"):
        mf.resolve_model("unicycle", params={"l1": 1})
    with pytest.raises(ek.InvalidInputError, match="not found"):
        mf.resolve_model("missing.py:make")


def test_problem_file(tmp_path: Path) -> None:
    p = write(tmp_path, 'model = "chained-form"\ntarget = [1, 2, 3]\nmax-iter = 10\n'
              'T = "2*pi"\n', "p.toml")
    assert mf.load_problem_file(p) == {"model": "chained-form", "target": [1, 2, 3],
                                       "max_iter": 10, "T": "2*pi"}
    q = write(tmp_path, "kapa = 1\n", "q.toml")
    with pytest.raises(ek.ChoiceError, match=f"{q}: key: expected one of .*got 'kapa'"):
        mf.load_problem_file(q)
    m = write(tmp_path, ISSUE_EXAMPLE, "model.toml")
    with pytest.raises(ek.InvalidInputError, match="looks like a model file"):
        mf.load_problem_file(m)


def test_model_sources_name_the_files_a_spec_reads(tmp_path: Path) -> None:
    assert mf.model_sources("chained-form") == []
    assert mf.model_sources("robot.toml", tmp_path) == [tmp_path / "robot.toml"]
    assert mf.model_sources("f.py:make", tmp_path) == [tmp_path / "f.py"]

