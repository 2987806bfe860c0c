"""The ``endoik`` command line: most cases in this process (click's runner, sharing the
compiled kernels), a few through the installed command as a subprocess (exit status, output
on pipes and terminals), all sharing one warm kernel cache."""

from __future__ import annotations

import fcntl
import json
import os
import pty
import select
import struct
import subprocess
import sys
import termios
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from budget import bounded_work
from cli_runner import invoke
from click.testing import CliRunner
from conftest import PAPER_ITERATIONS
from PIL import Image

from endoik.app.cli import _gather, cli

ENDOIK = Path(sys.executable).with_name("endoik")

CHAINED_TOML = """\
[model]
name = "chained-form-file"
q = ["q1", "q2", "q3"]
u = ["u1", "u2"]
x = []
G = [["1", "0"], ["0", "1"], ["q2", "0"]]
k = ["q1", "q2", "q3"]
"""

FACTORY = """\
import sympy as sp
import endoik as ek


def build():
    return ek.models.unicycle_2r(l1=0.8, l2=0.4)


def not_a_model():
    return 3


def raises():
    raise RuntimeError("no robot today")


q1, q2, u1, u2, a, b, c = sp.symbols("q1 q2 u1 u2 a b c", real=True)


def faulty():
    G = sp.Matrix([[1, 0], [0, 1 + 1 / (a - q1) + sp.sqrt(b - q1) + sp.exp(c * q1)]])
    return ek.Model(q=[q1, q2], u=[u1, u2], x=[], G=G, k=sp.Matrix([q1, q2]),
                    params={"a": 1e6, "b": 1.5, "c": 0.0}, name="faulty-platform")
"""

SWEEP = """\
[problem]
model = "chained-form"
steps = 40
[solver]
max_iter = 300
{solver}
[sweep]
kind = "{kind}"
chunk = 2
target = {{ values = [[1, 1, 1], [-1, 1, -1]] }}
{extra}
"""


def run(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run the installed command; output captured (so stdout and stderr are pipes)."""
    return subprocess.run([str(ENDOIK), *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=os.environ.copy())



@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_files(tmp_path_factory.mktemp("cli"))


def make_files(d: Path) -> Path:
    """The model, problem and sweep files the cases below use, written into ``d``."""
    (d / "chained.toml").write_text(CHAINED_TOML)
    (d / "robot.py").write_text(FACTORY)
    (d / "problem.toml").write_text(
        'model = "chained.toml"\ntarget = [2, 3, 4]\nc0 = [0.1, 0.1, 0.1, 0.1]\n'
        'T = "2*pi"\nbasis = "paper"\nkappa = 0.5\nh = 0.1\nmax-iter = 5000\n')
    (d / "bad_key.toml").write_text('model = "chained-form"\ntarget = [1, 1, 1]\nfoo = 1\n')
    (d / "bad_syntax.toml").write_text("target = \n")
    (d / "bad_value.toml").write_text('model = "chained-form"\ntarget = [1, 1, 1]\n'
                                      'kappa = "abc"\n')
    (d / "bad_size.toml").write_text('model = "unicycle"\ntarget = [1, 1, 1]\n'
                                     'basis_size = "3"\n')
    (d / "evil.toml").write_text(
        '[model]\nname = "evil"\nq = ["a"]\nu = ["v"]\n'
        'G = [["__import__(\'os\').system(\'touch PWNED\')"]]\nk = ["a"]\n')
    (d / "undeclared.toml").write_text(
        '[model]\nname = "bad"\nq = ["a"]\nu = ["v"]\nG = [["b"]]\nk = ["a"]\n')
    (d / "good_sweep.toml").write_text(SWEEP.format(solver="", kind="grid", extra=""))
    (d / "bad_sweep.toml").write_text(SWEEP.format(solver="tol = -1", kind="grid", extra=""))
    (d / "huge_sweep.toml").write_text(SWEEP.format(solver="", kind="random",
                                                    extra="seed = 1\nsamples = 1000000000000"))
    (d / "deep.toml").write_text("a = " + "[" * 1000 + "]" * 1000 + "\n")
    base = 'model = "unicycle-2r"\ntarget = [1.2, 0.6]\n'
    (d / "state_list.toml").write_text(
        base + '[constraints.state_bounds]\nstate = ["theta"]\nupper = 1\n')
    (d / "obstacle_3d.toml").write_text(
        base + "[[constraints.obstacles]]\ncenter = [1, 2]\nradius = 0.2\n"
        "[[constraints.obstacles]]\ncenter = [1, 2, 3]\nradius = 0.2\n")
    (d / "bounds_crossed.toml").write_text(
        base + "[constraints.control_bounds]\nlower = [0, 0]\nupper = [1, -1]\n")
    (d / "constrained_sweep.toml").write_text(SWEEP.format(
        solver="", kind="grid", extra="").replace(
        "steps = 40\n", "steps = 40\n[problem.constraints]\ncontrol_bounds = { lower = 1, "
        "upper = -1 }\n"))
    (d / "foreign_out").mkdir()
    (d / "foreign_out" / "README.txt").write_text("my notes\n")
    (d / "corrupt_out").mkdir()
    (d / "corrupt_out" / "chunk-00000.parquet").write_bytes(b"PAR1")
    (d / "corrupt_out" / "_sweep.json").write_text("{")
    return d


@pytest.fixture(scope="module")
def warm() -> None:
    """The kernels the subprocess runs need, compiled once into the shared disk cache."""
    res = invoke("solve", "chained-form", "--target", "1", "1", "1", "-q")
    assert res.exit_code == 0, res.output


# --- success paths (in this process) ------------------------------------------------------------
@pytest.mark.slow
def test_models_lists_the_catalogue() -> None:
    from endoik.models import CATALOGUE

    res = invoke("models")
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    assert lines[0].split()[:5] == ["name", "n", "m", "p", "r"]
    for name in CATALOGUE:
        row = next(line for line in lines if line.startswith(name + " "))
        model = CATALOGUE[name].factory()
        assert row.split()[1:5] == [str(model.n), str(model.m), str(model.p), str(model.r)]


def test_models_shows_a_robots_chain_not_its_expanded_k() -> None:
    """``endoik models tiago`` lists the chain its pose is evaluated from, each joint with the
    type and limits that yourdfpy reads from the URDF, and not the expanded symbolic k
    (thousands of characters); ``--json`` has both."""
    yourdfpy = pytest.importorskip("yourdfpy")
    from endoik.models.robots import example_robot_data

    res = invoke("models", "tiago")
    assert res.exit_code == 0, res.output
    k_line = next(line for line in res.stdout.splitlines() if line.startswith("k "))
    assert "arm_tool_link" in k_line and "sin(" not in k_line
    urdf = yourdfpy.URDF.load(example_robot_data("tiago_description/robots/tiago.urdf"),
                              build_scene_graph=False, load_meshes=False)
    listed = {line.split()[0]: line.split()[1:] for line in res.stdout.splitlines()
              if line.startswith(" " * 13)}
    assert list(listed) == ["torso_lift_joint", *(f"arm_{i}_joint" for i in range(1, 8))]
    for name, (kind, low, up, _, velocity) in listed.items():
        joint = urdf.joint_map[name]
        assert kind == joint.type
        assert float(low.strip("[,")) == pytest.approx(joint.limit.lower, rel=1e-5)
        assert float(up.strip("]")) == pytest.approx(joint.limit.upper, rel=1e-5)
        assert float(velocity) == joint.limit.velocity
    info = json.loads(invoke("models", "tiago", "--json").stdout)
    assert [j["name"] for j in info["chain"]["joints"]] == list(listed)
    assert len(info["k"]) == 12 and "arm_1_joint" in info["k"][0]


def test_models_toml_round_trip(tmp_path: Path) -> None:
    from endoik.io.config import load_model

    res = invoke("models", "unicycle-2r", "--toml")
    assert res.exit_code == 0, res.output
    (tmp_path / "m.toml").write_text(res.stdout)
    m = load_model(tmp_path / "m.toml")
    assert (m.n, m.m, m.p, m.r) == (3, 2, 2, 2)


def test_basis_size_means_functions_per_control_everywhere(tmp_path: Path) -> None:
    """--basis-size 3 is 3 functions per control in the summary, the JSON's problem and the
    rerun block; the rerun block read back as a problem file gives the same solution."""
    res = invoke("solve", "unicycle-2r", "--target", "1", "1.5", "--basis", "legendre",
                 "--basis-size", "3", "-T", "2", "--json", str(tmp_path / "a.json"))
    assert res.exit_code == 0, res.output
    assert "basis legendre (3 functions per control) on T = 2" in res.stdout
    data = json.loads((tmp_path / "a.json").read_text())
    assert data["problem"]["basis"]["size"] == 3 == data["rerun"]["basis_size"]
    assert data["problem"]["s"] == 2 * 3 + 2
    lines = [f"{k} = {json.dumps(v)}" for k, v in data["rerun"].items()]
    (tmp_path / "again.toml").write_text("\n".join(lines) + "\n")
    res2 = invoke("solve", "--problem", str(tmp_path / "again.toml"), "--json",
                  str(tmp_path / "b.json"), "-q")
    assert res2.exit_code == 0, res2.output
    b = json.loads((tmp_path / "b.json").read_text())
    assert data["c"] == b["c"] and data["problem"]["basis"] == b["problem"]["basis"]


def test_solve_not_converged_exit_1() -> None:
    res = invoke("solve", "chained-form", "--target", "2", "3", "4", "--max-iter", "10")
    assert res.exit_code == 1
    assert "status       max_iter" in res.stdout and "raise `max_iter`" in res.stdout


@pytest.mark.parametrize("args", [
    ("solve", "planar-arm", "--target", "1", "nan"),
    ("solve", "planar-arm", "--target", "1", "-INF"),
    ("solve", "planar-arm", "--lengths", "1", "1", "Infinity", "--target", "1", "1"),
])
def test_a_non_finite_number_among_several_is_named_by_its_option(args: tuple[str, ...]
                                                                   ) -> None:
    """``--target 1 nan``: the option's own check says the number is not finite (exit 2), not
    that it is an extra argument or an undeclared name."""
    res = invoke(*args)
    assert res.exit_code == 2, res.output
    option = "--lengths" if "--lengths" in args else "--target"
    assert f"Invalid value for '{option}'" in res.output
    assert "expected a finite real number" in res.output and "extra argument" not in res.output


def test_problem_file_and_override(files: Path) -> None:
    """The problem file names a TOML model relative to itself; the command line wins."""
    res = invoke("solve", "--problem", str(files / "problem.toml"))
    assert res.exit_code == 0, res.output
    assert "iterations   155" in res.stdout
    res = invoke("solve", "--problem", str(files / "problem.toml"), "--max-iter", "20")
    assert res.exit_code == 1
    assert "iterations   20" in res.stdout


def test_factory_model_and_animation(files: Path, tmp_path: Path) -> None:
    gif = tmp_path / "motion.gif"
    res = invoke("solve", f"{files / 'robot.py'}:build", "--target", "0.5", "0.8", "--animate",
                 str(gif), "--frames", "12", "--param", "l2=0.45")
    assert res.exit_code == 0, res.output
    assert "converged" in res.stdout
    with Image.open(gif) as im:
        assert im.n_frames == 12
        assert im.size == (480, 400)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["motion.gif"]  # no temporary left


def test_toml_model_and_stationary_arm(files: Path) -> None:
    res = invoke("solve", str(files / "chained.toml"), "--target", "1", "1", "1")
    assert res.exit_code == 0, res.output
    assert "chained.toml (n=3, m=2, p=0, r=3, s=6), basis fourier" in res.stdout
    res = invoke("solve", "planar-arm", "--lengths", "1", "1", "1", "--target", "1.5", "1")
    assert res.exit_code == 0, res.output
    assert "stationary arm" in res.stdout


def test_json_is_strict_when_the_result_is_not_finite(files: Path, tmp_path: Path) -> None:
    """A solve that ends non_finite writes JSON any reader accepts: null for NaN/infinity."""
    out = tmp_path / "r.json"
    res = invoke("solve", f"{files / 'robot.py'}:faulty", "--target", "2", "1", "--basis",
                 "paper", "--h", "0.5", "--json", str(out))
    assert res.exit_code == 1, res.output
    assert "status       non_finite" in res.stdout

    def refuse(token: str) -> None:
        raise ValueError(f"non-standard JSON token {token}")

    data = json.loads(out.read_text(), parse_constant=refuse)
    assert data["status"] == "non_finite"
    history = data.get("error_norms", data.get("errors"))
    assert history[-1] is None and all(isinstance(e, float) for e in history[:-1])


def test_radius() -> None:
    res = invoke("radius", "chained-form", "--h", "0.1", "--kappa", "0.5")
    assert res.exit_code == 0, res.output
    assert "radius_19" in res.stdout and "omega                  78.9568" in res.stdout


# --- outputs: checked before the solve, written atomically, nothing left on an error ---------
def test_output_paths_are_checked_before_any_work(tmp_path: Path,
                                                  monkeypatch: pytest.MonkeyPatch) -> None:
    from endoik.problem.problem import Problem

    def built(*_: object, **__: object) -> None:
        raise AssertionError("a problem was built before the outputs were checked")

    monkeypatch.setattr(Problem, "__init__", built)
    blocker = tmp_path / "f.png"
    blocker.write_text("")
    res = invoke("solve", "chained-form", "--target", "2", "3", "4", "--json",
                 str(tmp_path / "r.json"), "--plot", str(blocker / "sub"))
    assert res.exit_code == 2
    assert "--plot: expected a folder whose parent is a folder" in res.stderr
    assert not (tmp_path / "r.json").exists()


@pytest.mark.slow
def test_a_failed_output_leaves_nothing_behind(tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    import endoik.viz.animation

    def broken(*_a: object, **_k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(endoik.viz.animation, "animate", broken)
    res = invoke("solve", "chained-form", "--target", "2", "3", "4", "--json",
                 str(tmp_path / "r.json"), "--plot", str(tmp_path / "new" / "figs"),
                 "--animate", str(tmp_path / "m.gif"))
    assert res.exit_code == 2, res.output
    assert "--animate: expected a writable path (No space left on device)" in res.stderr
    assert list(tmp_path.iterdir()) == []  # no JSON, no figures, not even the new folders


# --- invalid input: exit 2, a message naming the option or the file, table and key --------------
INVALID = {
    "unknown model": (["solve", "chained-fom", "--target", "1", "1", "1"],
                      "MODEL: expected one of 'chained-form'"),
    "missing model": (["solve", "--target", "1", "1", "1"], "MODEL: missing"),
    "missing target": (["solve", "chained-form"], "--target: missing; give 3 numbers"),
    "target length": (["solve", "chained-form", "--target", "1", "2"],
                      "--target: expected length 3, not 2"),
    "target not numbers": (["solve", "chained-form", "--target=1,a,3"],
                           "Invalid value for '--target'"),
    "c0 length": (["solve", "chained-form", "--target", "1", "1", "1", "--c0", "1"],
                  "--c0: expected length 4, not 1"),
    "kappa range": (["solve", "chained-form", "--target", "1", "1", "1", "--kappa", "-1"],
                    "--kappa: expected a number in (0.0, inf]"),
    "h not a number": (["solve", "chained-form", "--target", "1", "1", "1", "--h", "big"],
                       "Invalid value for '--h'"),
    "metric choice": (["solve", "chained-form", "--target", "1", "1", "1", "--metric", "foo"],
                      "'foo' is not one of 'coefficients', 'L2'"),
    "kappa with pinv": (["solve", "chained-form", "--target", "1", "1", "1", "--inverse",
                         "pinv", "--kappa", "0.3"], "--kappa: expected 0 or None"),
    "lengths elsewhere": (["solve", "unicycle", "--target", "1", "1", "1", "--lengths", "1"],
                          "--lengths: expected no --lengths except with planar-arm"),
    "basis on an arm": (["solve", "planar-arm", "--target", "1", "1", "--basis", "fourier"],
                        "--basis: expected nothing: planar-arm-3r is a stationary arm"),
    "steps on an arm": (["solve", "planar-arm", "--target", "1", "1", "--steps", "50"],
                        "--steps: expected nothing: planar-arm-3r is a stationary arm"),
    "metric on an arm": (["solve", "planar-arm", "--target", "1", "1", "--metric", "L2"],
                         "--metric: expected nothing: planar-arm-3r is a stationary arm"),
    "bad lengths": (["solve", "planar-arm", "--target", "1", "1", "--lengths", "1", "-1"],
                    "--lengths: expected at least one positive"),
    "unknown param": (["solve", "unicycle-2r", "--target", "1", "1", "--param", "l9=3"],
                      "--param: expected a parameter of unicycle-2r: l1, l2"),
    "param the factory refuses": (["solve", "unicycle-2r", "--target", "1", "1", "--param",
                                   "l1=-1"], "--param l1: expected a number in (0.0, inf]"),
    "param format": (["solve", "unicycle-2r", "--target", "1", "1", "--param", "l1"],
                     "Invalid value for '--param': expected NAME=VALUE"),
    "horizon": (["solve", "chained-form", "--target", "1", "1", "1", "-T", "-2"],
                "-T/--horizon: expected a number in (0.0, inf]"),
    "horizon tower": (["solve", "chained-form", "--target", "2", "3", "4", "-T",
                       "exp(exp(exp(100)))"], "a number too large"),
    "basis kind unknown": (["solve", "unicycle", "--target", "1", "1", "1", "--basis",
                            "piecewise_constant"], "Invalid value for '--basis'"),
    "fourier even size": (["solve", "unicycle", "--target", "1", "1", "1", "--basis-size",
                           "4"], "--basis-size: expected an odd number of functions"),
    "gif name": (["solve", "chained-form", "--target", "1", "1", "1", "--animate", "a.png"],
                 "--animate: expected a file name ending in .gif"),
    "json a folder": (["solve", "chained-form", "--target", "1", "1", "1", "--json", "{d}"],
                      "Invalid value for '--json': File '{d}' is a directory"),
    "plot a file": (["solve", "chained-form", "--target", "1", "1", "1", "--plot",
                     "{d}/robot.py"], "Invalid value for '--plot': Directory '{d}/robot.py' is a "
                     "file"),
    "problem missing": (["solve", "--problem", "nope.toml"],
                        "--problem: expected an existing TOML file"),
    "problem key": (["solve", "--problem", "{d}/bad_key.toml"],
                    "bad_key.toml: key: expected one of"),
    "problem syntax": (["solve", "--problem", "{d}/bad_syntax.toml"],
                       "--problem: expected valid TOML"),
    "problem value": (["solve", "--problem", "{d}/bad_value.toml"],
                      "kappa (in {d}/bad_value.toml): expected a real number"),
    "problem basis_size text": (["solve", "--problem", "{d}/bad_size.toml"],
                                "basis_size (in {d}/bad_size.toml): expected an integer"),
    "model file as problem": (["solve", "--problem", "{d}/chained.toml"],
                              "looks like a model file"),
    "toml code": (["solve", "{d}/evil.toml", "--target", "1"],
                  "evil.toml: G[0][0]: expression"),
    "toml undeclared": (["solve", "{d}/undeclared.toml", "--target", "1"],
                        "undeclared"),
    "factory missing": (["solve", "{d}/robot.py:nothing", "--target", "1", "1"],
                        "MODEL: expected a function 'nothing' defined in"),
    "factory type": (["solve", "{d}/robot.py:not_a_model", "--target", "1", "1"],
                     "MODEL: expected not_a_model() to return an endoik.Model"),
    "radius model": (["radius", "frobnicate"], "MODEL: expected one of 'chained-form'"),
    "unknown command": (["frobnicate"], "No such command 'frobnicate'"),
    "two sweep files": (["sweep", "{d}/good_sweep.toml", "{d}/bad_sweep.toml", "--out",
                         "{d}/o2"], "SWEEP.toml: expected one sweep file, got 2"),
    "model file as sweep": (["sweep", "{d}/chained.toml", "--out", "{d}/o3"],
                            "this is a model file (one [model] table); name it in a sweep "
                            "file's [problem] table"),
    "sweep solver value": (["sweep", "{d}/bad_sweep.toml", "--out", "{d}/o4"],
                           "bad_sweep.toml: [solver] tol: expected a number in (0.0, inf]"),
    "sweep out a file": (["sweep", "{d}/good_sweep.toml", "--out", "{d}/robot.py"],
                         "Invalid value for '--out': Directory '{d}/robot.py' is a file"),
    "sweep out under a file": (["sweep", "{d}/good_sweep.toml", "--out", "{d}/robot.py/o"],
                               "--out: expected a folder whose parent is a folder"),
    "sweep samples huge": (["sweep", "{d}/huge_sweep.toml", "--out", "{d}/o5"],
                           "huge_sweep.toml: [sweep] samples/values: expected at most"),
    "sweep corrupt manifest": (["sweep", "{d}/good_sweep.toml", "--out", "{d}/corrupt_out"],
                               "--out: expected a folder whose _sweep.json can be read"),
    "reproduce out a file": (["reproduce", "--out", "{d}/robot.py", "--quick"],
                             "Invalid value for '--out': Directory '{d}/robot.py' is a file"),
    "json onto the problem file": (["solve", "--problem", "{d}/problem.toml", "--json",
                                    "{d}/problem.toml"], "--json: expected a path other than "
                                   "the input --problem"),
    "two outputs at one path": (["solve", "chained-form", "--target", "1", "1", "1", "--json",
                                 "{d}/v.html", "--html", "{d}/v.html"],
                                "--html: expected a path other than --json"),
    "target huge integer": (["solve", "chained-form", "--target", "1" + "0" * 400, "1", "1"],
                            "Invalid value for '--target'"),
    "steps in other digits": (["solve", "chained-form", "--target", "1", "1", "1", "--steps",
                               "２００"], "expected an integer written in ASCII digits"),
    "h hexadecimal": (["solve", "chained-form", "--target", "1", "1", "1", "--h", "0x10"],
                      "a number written otherwise than in decimal digits"),
    "factory raises": (["solve", "{d}/robot.py:raises", "--target", "1", "1"],
                       "MODEL: expected raises() to return an endoik.Model; it raised "
                       "RuntimeError: no robot today"),
    "problem nested too deeply": (["solve", "--problem", "{d}/deep.toml"],
                                  "--problem: expected valid TOML that can be read"),
    "sweep constraint field": (["sweep", "{d}/constrained_sweep.toml", "--out", "{d}/o2"],
                               "constrained_sweep.toml: [problem] "
                               "constraints.control_bounds.lower: expected lower <= upper"),
    "sweep out holds other files": (["sweep", "{d}/good_sweep.toml", "--out",
                                     "{d}/foreign_out"], "--out: expected a folder holding "
                                    "only this sweep's files (it holds 'README.txt'"),
    "constraint field of a file": (["solve", "--problem", "{d}/state_list.toml"],
                                   "constraints.state_bounds.state (in {d}/state_list.toml): "
                                   "expected a posture index or a posture symbol's name, got "
                                   "['theta']"),
    "constraint length the model fixes": (
        ["solve", "--problem", "{d}/obstacle_3d.toml"],
        "constraints.obstacles[1].center (in {d}/obstacle_3d.toml): expected 2 coordinates, "
        "those of the point 'platform', got 3"),
    "constraint fields crossed": (["solve", "--problem", "{d}/bounds_crossed.toml"],
                                  "constraints.control_bounds.lower (in "
                                  "{d}/bounds_crossed.toml): expected lower <= upper"),
    "constraint text's length": (["solve", "unicycle-2r", "--target", "1", "1", "--constraint",
                                  "obstacle center=1,2 radius=0.1", "--constraint",
                                  "obstacle center=1,2,3 radius=0.1"],
                                 "center of the constraint 'obstacle center=1,2,3 "
                                 "radius=0.1': expected 2 coordinates"),
    "radius samples too many": (["radius", "chained-form", "--estimate", "--samples",
                                 "1000000000"], "--samples: expected an integer in [1, 1000000]"),
}

# Each kind runs in-process (fast); these also run as processes of the installed command.
SUBPROCESS = ("unknown model", "toml code", "sweep solver value")


@pytest.mark.parametrize("case", sorted(INVALID))
def test_invalid_input_in_process(case: str, files: Path, monkeypatch: pytest.MonkeyPatch
                                  ) -> None:
    monkeypatch.chdir(files)
    with bounded_work(30, case):
        res = invoke(*[a.format(d=files) for a in INVALID[case][0]])
    assert res.exit_code == 2, (res.stdout, res.stderr, res.exception)
    assert INVALID[case][1].format(d=files) in res.stderr
    assert res.stdout == ""
    assert "--kappa" not in res.stderr or "kappa" in case  # no option that was not given
    assert not any((files / f"o{i}").exists() for i in range(2, 6))  # nothing left behind


@pytest.fixture(scope="module")
def invalid_runs(files: Path, warm: None) -> dict[str, subprocess.CompletedProcess]:
    """The SUBPROCESS runs, three at a time."""
    def one(args: list[str]) -> subprocess.CompletedProcess:
        return run(*[a.format(d=files) for a in args], cwd=files)

    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {k: pool.submit(one, INVALID[k][0]) for k in SUBPROCESS}
        return {k: f.result() for k, f in futures.items()}


@pytest.mark.parametrize("case", SUBPROCESS)
@pytest.mark.slow
def test_invalid_input_exit_2(case: str, invalid_runs: dict, files: Path) -> None:
    res = invalid_runs[case]
    expected = INVALID[case][1].format(d=files)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert expected in res.stderr
    assert "Traceback" not in res.stderr
    assert res.stdout == ""


@pytest.mark.slow
def test_no_code_runs_from_a_model_file(invalid_runs: dict, files: Path) -> None:
    assert invalid_runs["toml code"].returncode == 2
    assert "not allowed" in invalid_runs["toml code"].stderr
    assert not (files / "PWNED").exists()


@pytest.mark.slow
def test_an_unreachable_scheduler_is_exit_2(files: Path, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    import endoik.io.sweep

    monkeypatch.setattr(endoik.io.sweep, "SCHEDULER_TIMEOUT", "1s")
    res = invoke("sweep", str(files / "good_sweep.toml"), "--out", str(tmp_path / "o"),
                 "--scheduler", "tcp://127.0.0.1:9")
    assert res.exit_code == 2, res.output
    assert "--scheduler: expected a reachable Dask scheduler" in res.stderr
    assert not (tmp_path / "o").exists()


def test_debug_shows_the_traceback() -> None:
    """--debug adds the traceback and keeps the exit status of the error (2 for invalid
    input), never the 1 of "not converged"."""
    res = invoke("--debug", "solve", "chained-form", "--target", "1", "2")
    assert res.exit_code == 2, res.output
    assert "Traceback (most recent call last)" in res.stderr
    assert "endoik.errors.ShapeError: target: expected length 3" in res.stderr
    assert res.stderr.strip().splitlines()[-1] == \
        "Error: --target: expected length 3, not 2, got [1.0, 2.0]"


# --- through the installed command ------------------------------------------------------------
@pytest.mark.slow
def test_solve_paper_problem_json_and_figures(tmp_path: Path, warm: None) -> None:
    """The paper's problem 3 on the command line: basis {1, sin t}, T = 2 pi by default."""
    res = run("solve", "chained-form", "--target", "2", "3", "4", "--step", "fixed", "--json",
              str(tmp_path / "r.json"), "--plot", str(tmp_path / "figs"))
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("status       converged")
    assert f"iterations   {PAPER_ITERATIONS[2]}" in res.stdout
    assert res.stderr == ""  # no progress display when output is piped
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["status"] == "converged" and data["iterations"] == PAPER_ITERATIONS[2]
    assert data["error_norms"][0] == pytest.approx(4.686812, abs=1e-6)
    assert data["problem"]["basis"]["functions"] == ["1", "sin(t)"]
    assert data["problem"]["T"] == pytest.approx(2 * np.pi)
    assert len(data["trajectory"]["u"]) == 201 and len(data["trajectory"]["u"][0]) == 2
    assert data["rerun"]["basis"] == "paper" and data["rerun"]["target"] == [2, 3, 4]
    assert data["rerun"]["basis_size"] == 2
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == ["controls.png", "error_components.png", "errors.png", "path.png",
                     "path_3d.png"]
    sizes = {"path.png": (1100, 480), "path_3d.png": (650, 550)}
    for name in names:
        with Image.open(tmp_path / "figs" / name) as im:
            assert im.size == sizes.get(name, (600, 400))
            arr = np.asarray(im.convert("L"), dtype=float)
            assert arr.std() > 5  # not blank
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figs", "r.json"]


@pytest.mark.slow
def test_progress_only_on_a_terminal(warm: None) -> None:
    """With stderr a terminal the stages are shown; piped, stderr stays empty (see above)."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    proc = subprocess.Popen([str(ENDOIK), "solve", "chained-form", "--target", "1", "1", "1"],
                            stdout=subprocess.PIPE, stderr=slave, env=os.environ.copy())
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            break
        try:
            data = os.read(master, 4096)
        except OSError:
            break
        if not data:
            break
        chunks.append(data)
    proc.wait(timeout=60)
    os.close(master)
    assert proc.returncode == 0
    text = b"".join(chunks).decode(errors="replace")
    assert "solving" in text


@pytest.mark.slow
def test_reproduce(tmp_path: Path) -> None:
    res = run("reproduce", "--out", str(tmp_path / "out"), "--quick", timeout=600)
    assert res.returncode == 0, res.stderr
    assert "rows compared with the paper agree" in res.stdout
    assert (tmp_path / "out" / "report.md").is_file()


@pytest.mark.slow
def test_sweep(tmp_path: Path, warm: None) -> None:
    """A sweep on a local cluster of worker processes; its summary counts convergence."""
    (tmp_path / "sweep.toml").write_text(
        '[problem]\nmodel = "chained-form"\n[solver]\nmax_iter = 2000\n[sweep]\n'
        'kind = "grid"\nchunk = 2\ntarget = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }\n'
        'kappa = { values = [0.1, 0.5] }\n')
    res = run("sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "res"),
              "--workers", "1", timeout=300)
    assert res.returncode == 0, res.stderr
    assert "6 rows in 3 chunks" in res.stdout
    assert "converged 6 of 6 rows (100.0 %); iterations: median" in res.stdout
    assert len(list((tmp_path / "res").glob("chunk-*.parquet"))) == 3
    import pandas as pd

    assert len(pd.read_parquet(tmp_path / "res")) == 6


# --- help and argument handling (in-process) ------------------------------------------------------
@pytest.mark.parametrize("command", [[], ["models"], ["solve"], ["radius"], ["reproduce"],
                                     ["sweep"]])
def test_help_has_an_example(command: list[str]) -> None:
    res = CliRunner().invoke(cli, [*command, "--help"])
    assert res.exit_code == 0
    assert "Examples:" in res.output
    assert "endoik " + (command[0] if command else "solve") in res.output


def test_solve_help_documents_defaults() -> None:
    out = CliRunner().invoke(cli, ["solve", "--help"]).output
    for text in ("{1, sin t} on T = 2*pi", "on T = 1", "0.1 (the paper's lambda0)",
                 "--problem", "--json", "--plot", "--animate", "--max-iter",
                 "basis functions per control", "runs, that file", "written as null"):
        assert text in " ".join(out.split()), text
    sweep = " ".join(CliRunner().invoke(cli, ["sweep", "--help"]).output.split())
    assert "runs, that file" in sweep and "pandas.read_parquet(OUT)" in sweep


def test_gather_joins_numbers() -> None:
    assert _gather(["solve", "m", "--target", "-1", "2.5", "3e-1", "--kappa", "1"]) == \
        ["solve", "m", "--target", "-1,2.5,3e-1", "--kappa", "1"]
    assert _gather(["--lengths", "1", "1", "planar-arm"]) == ["--lengths", "1,1", "planar-arm"]
    assert _gather(["--c0", "2*pi", "pi"]) == ["--c0", "2*pi,pi"]


def test_constraints_and_objective_on_the_command_line(tmp_path: Path) -> None:
    """--constraint and --objective, and the same as a problem file's [constraints] table."""
    res = invoke("solve", "planar-arm", "--target", "1.5", "1.2", "--constraint",
                 "joint-limits lower=-1,-1,-1 upper=1,1,1", "--json", str(tmp_path / "a.json"))
    assert res.exit_code == 1 and "local_minimum" in res.output and "JointLimits" in res.output
    (tmp_path / "p.toml").write_text(
        'model = "chained-form"\ntarget = [1, 1, 1]\nobjective = "min-norm"\n'
        "[constraints]\ncontrol_bounds = {lower = [-0.6, -0.6], upper = [0.6, 0.6]}\n")
    res = invoke("solve", "--problem", str(tmp_path / "p.toml"), "--json",
                 str(tmp_path / "b.json"))
    assert res.exit_code == 0, res.output
    data = json.loads((tmp_path / "b.json").read_text())
    assert data["status"] == "converged" and data["problem"]["constraints"]
    res = invoke("solve", "planar-arm", "--target", "1", "1", "--constraint", "wall x=1")
    assert res.exit_code == 2 and "--constraint" in res.output


def test_restarts_on_the_command_line(tmp_path: Path) -> None:
    """--restarts reaches a target within the limits that the default start stops short of
    (a local minimum on the bounds), and the rerun block keeps it."""
    base = ("solve", "planar-arm", "--target", "0.752", "-2.1642", "--constraint",
            "joint-limits lower=-1.2 upper=1.2")
    first = invoke(*base)
    assert first.exit_code == 1 and "local minimum" in first.stdout
    out = tmp_path / "r.json"
    res = invoke(*base, "--restarts", "8", "--json", str(out))
    assert res.exit_code == 0, res.stdout + res.stderr
    data = json.loads(out.read_text())
    assert data["rerun"]["restarts"] == 8
    x = np.array(data["x"])
    assert np.all(np.abs(x) <= 1.2 + 1e-12)
    phi = np.cumsum(x)  # the 3R arm of unit links, in closed form
    np.testing.assert_allclose([np.cos(phi).sum(), np.sin(phi).sum()], [0.752, -2.1642],
                               atol=1e-6)
    assert invoke(*base, "--restarts", "-1").exit_code == 2
