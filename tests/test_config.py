"""The TOML model format, problem files, model specs and bases by name."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import endoik as ek
from endoik import modelfile as mf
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
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_model_files_name_the_key(tmp_path: Path, case: str) -> None:
    text, match = BAD[case]
    with pytest.raises(ek.EndoikError, match=match) as info:
        mf.load_model(write(tmp_path, text))
    if case != "toml syntax":
        assert str(tmp_path / "m.toml") in str(info.value)


def test_missing_file() -> None:
    with pytest.raises(ek.InvalidInputError, match="an existing TOML file"):
        mf.load_model("/nonexistent/m.toml")


def test_parse_number() -> None:
    assert mf.parse_number("T", "2*pi") == pytest.approx(2 * math.pi)
    assert mf.parse_number("T", 3) == 3.0
    for bad in ("x", True, "1/0", [1], "inf"):
        with pytest.raises(ek.InvalidInputError, match="T"):
            mf.parse_number("T", bad)


def test_bases_by_name() -> None:
    b = mf.make_basis("paper", None, 2 * math.pi)
    np.testing.assert_allclose(b.values([math.pi / 2])[0], [1.0, 1.0])
    assert mf.make_basis("fourier", 2, 1.0).size == 5
    assert mf.make_basis("legendre", 3, 1.0).size == 4
    assert mf.make_basis("piecewise", 6, 1.0).size == 6
    with pytest.raises(ek.ChoiceError, match="basis"):
        mf.make_basis("wavelet", 1, 1.0)
    with pytest.raises(ek.InvalidInputError, match="basis_size"):
        mf.make_basis("paper", 2, 1.0)
    assert mf.default_basis(ek.models.chained_form()) == ("paper", None, 2 * math.pi)
    assert mf.default_basis(ek.models.unicycle()) == ("fourier", 1, 1.0)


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
    with pytest.raises(ek.InvalidInputError, match="key 'kapa'"):
        mf.load_problem_file(write(tmp_path, "kapa = 1\n", "q.toml"))
