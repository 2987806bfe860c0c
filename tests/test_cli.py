"""End-to-end tests of the installed ``endoik`` command, run as a subprocess."""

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
from click.testing import CliRunner
from PIL import Image

from endoik.cli import _gather, cli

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
import endoik as ek


def build():
    return ek.models.unicycle_2r(l1=0.8, l2=0.4)


def not_a_model():
    return 3
"""


def run(*args: str, cwd: Path | None = None, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run the installed command; output captured (so stdout and stderr are pipes)."""
    return subprocess.run([str(ENDOIK), *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout, env=os.environ.copy())


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("cli")
    (d / "chained.toml").write_text(CHAINED_TOML)
    (d / "robot.py").write_text(FACTORY)
    (d / "problem.toml").write_text(
        'model = "chained.toml"\ntarget = [2, 3, 4]\nc0 = [0.1, 0.1, 0.1, 0.1]\n'
        'T = "2*pi"\nbasis = "paper"\nkappa = 0.5\nh = 0.1\nmax-iter = 5000\n')
    (d / "bad_key.toml").write_text('model = "chained-form"\ntarget = [1, 1, 1]\nfoo = 1\n')
    (d / "bad_syntax.toml").write_text("target = \n")
    (d / "bad_value.toml").write_text('model = "chained-form"\ntarget = [1, 1, 1]\n'
                                      'kappa = "abc"\n')
    (d / "evil.toml").write_text(
        '[model]\nname = "evil"\nq = ["a"]\nu = ["v"]\n'
        'G = [["__import__(\'os\').system(\'touch PWNED\')"]]\nk = ["a"]\n')
    (d / "undeclared.toml").write_text(
        '[model]\nname = "bad"\nq = ["a"]\nu = ["v"]\nG = [["b"]]\nk = ["a"]\n')
    return d


# --- success paths ------------------------------------------------------------------------------
def test_models_lists_the_catalogue() -> None:
    from endoik.models import CATALOGUE

    res = run("models")
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert lines[0].split()[:5] == ["name", "n", "m", "p", "r"]
    for name in CATALOGUE:
        row = next(line for line in lines if line.startswith(name + " "))
        model = CATALOGUE[name].factory()
        assert row.split()[1:5] == [str(model.n), str(model.m), str(model.p), str(model.r)]


def test_models_toml_round_trip(tmp_path: Path) -> None:
    from endoik.modelfile import load_model

    res = run("models", "unicycle-2r", "--toml")
    assert res.returncode == 0, res.stderr
    (tmp_path / "m.toml").write_text(res.stdout)
    m = load_model(tmp_path / "m.toml")
    assert (m.n, m.m, m.p, m.r) == (3, 2, 2, 2)


def test_solve_paper_problem_json_and_figures(tmp_path: Path) -> None:
    """The paper's problem 3 on the command line: basis {1, sin t}, T = 2 pi by default."""
    res = run("solve", "chained-form", "--target", "2", "3", "4", "--json",
              str(tmp_path / "r.json"), "--plot", str(tmp_path / "figs"))
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("status       converged")
    assert "iterations   155" in res.stdout
    assert res.stderr == ""  # no progress display when output is piped
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["status"] == "converged" and data["iterations"] == 155
    assert data["error_norms"][0] == pytest.approx(4.686812, abs=1e-6)
    assert data["problem"]["basis"]["functions"] == ["1", "sin(t)"]
    assert data["problem"]["T"] == pytest.approx(2 * np.pi)
    assert len(data["trajectory"]["u"]) == 201 and len(data["trajectory"]["u"][0]) == 2
    assert data["rerun"]["basis"] == "paper" and data["rerun"]["target"] == [2, 3, 4]
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == ["controls.png", "error_components.png", "errors.png", "path.png",
                     "path_3d.png"]
    sizes = {"path.png": (1100, 480), "path_3d.png": (650, 550)}
    for name in names:
        with Image.open(tmp_path / "figs" / name) as im:
            assert im.size == sizes.get(name, (600, 400))
            arr = np.asarray(im.convert("L"), dtype=float)
            assert arr.std() > 5  # not blank


def test_solve_rerun_block_is_a_problem_file(tmp_path: Path) -> None:
    res = run("solve", "unicycle-2r", "--target", "1", "1.5", "--basis", "legendre",
              "--basis-size", "2", "-T", "2", "--json", str(tmp_path / "a.json"), "-q")
    assert res.returncode == 0, res.stderr
    assert res.stdout == ""
    rerun = json.loads((tmp_path / "a.json").read_text())["rerun"]
    lines = [f"{k} = {json.dumps(v)}" for k, v in rerun.items()]
    (tmp_path / "again.toml").write_text("\n".join(lines) + "\n")
    res2 = run("solve", "--problem", str(tmp_path / "again.toml"), "--json",
               str(tmp_path / "b.json"), "-q")
    assert res2.returncode == 0, res2.stderr
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert a["c"] == b["c"] and a["problem"]["basis"] == b["problem"]["basis"]


def test_solve_not_converged_exit_1() -> None:
    res = run("solve", "chained-form", "--target", "2", "3", "4", "--max-iter", "10")
    assert res.returncode == 1
    assert "status       max_iter" in res.stdout and "raise `max_iter`" in res.stdout


def test_problem_file_and_override(files: Path) -> None:
    """The problem file names a TOML model relative to itself; the command line wins."""
    res = run("solve", "--problem", str(files / "problem.toml"))
    assert res.returncode == 0, res.stderr
    assert "iterations   155" in res.stdout
    res = run("solve", "--problem", str(files / "problem.toml"), "--max-iter", "20")
    assert res.returncode == 1
    assert "iterations   20" in res.stdout


def test_factory_model_and_animation(files: Path, tmp_path: Path) -> None:
    gif = tmp_path / "motion.gif"
    res = run("solve", f"{files / 'robot.py'}:build", "--target", "0.5", "0.8", "--animate",
              str(gif), "--frames", "12", "--param", "l2=0.45")
    assert res.returncode == 0, res.stderr
    assert "converged" in res.stdout
    with Image.open(gif) as im:
        assert im.n_frames == 12
        assert im.size == (480, 400)


def test_toml_model_and_stationary_arm(files: Path) -> None:
    res = run("solve", str(files / "chained.toml"), "--target", "1", "1", "1")
    assert res.returncode == 0, res.stderr
    assert "chained.toml (n=3, m=2, p=0, r=3, s=6), basis fourier" in res.stdout
    res = run("solve", "planar-arm", "--lengths", "1", "1", "1", "--target", "1.5", "1")
    assert res.returncode == 0, res.stderr
    assert "stationary arm" in res.stdout


def test_radius() -> None:
    res = run("radius", "chained-form", "--h", "0.1", "--kappa", "0.5")
    assert res.returncode == 0, res.stderr
    assert "radius_19" in res.stdout and "omega                  78.9568" in res.stdout


@pytest.mark.slow
def test_reproduce(tmp_path: Path) -> None:
    res = run("reproduce", "--out", str(tmp_path / "out"), "--quick", timeout=600)
    assert res.returncode == 0, res.stderr
    assert "rows compared with the paper agree" in res.stdout
    assert (tmp_path / "out" / "report.md").is_file()


@pytest.mark.slow
def test_sweep(tmp_path: Path) -> None:
    (tmp_path / "sweep.toml").write_text(
        '[problem]\nmodel = "chained-form"\n[solver]\nmax_iter = 2000\n[sweep]\n'
        'kind = "grid"\nchunk = 2\ntarget = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }\n'
        'kappa = { values = [0.1, 0.5] }\n')
    res = run("sweep", str(tmp_path / "sweep.toml"), "--out", str(tmp_path / "res"),
              "--workers", "1")
    assert res.returncode == 0, res.stderr
    assert "6 rows in 3 chunks" in res.stdout
    assert len(list((tmp_path / "res").glob("chunk-*.parquet"))) == 3


def test_progress_only_on_a_terminal() -> None:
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


# --- invalid input: exit 2, a message naming the option, no traceback ---------------------------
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
    "bad lengths": (["solve", "planar-arm", "--target", "1", "1", "--lengths", "1", "-1"],
                    "--lengths: expected at least one positive"),
    "unknown param": (["solve", "unicycle-2r", "--target", "1", "1", "--param", "l9=3"],
                      "--param: expected a parameter of unicycle-2r: l1, l2"),
    "param format": (["solve", "unicycle-2r", "--target", "1", "1", "--param", "l1"],
                     "Invalid value for '--param': expected NAME=VALUE"),
    "horizon": (["solve", "chained-form", "--target", "1", "1", "1", "-T", "-2"],
                "-T/--horizon: expected a number in (0.0, inf]"),
    "gif name": (["solve", "chained-form", "--target", "1", "1", "1", "--animate", "a.png"],
                 "--animate: expected a file name ending in .gif"),
    "problem missing": (["solve", "--problem", "nope.toml"],
                        "--problem: expected an existing TOML file"),
    "problem key": (["solve", "--problem", "{d}/bad_key.toml"], "key 'foo'"),
    "problem syntax": (["solve", "--problem", "{d}/bad_syntax.toml"],
                       "--problem: expected valid TOML"),
    "problem value": (["solve", "--problem", "{d}/bad_value.toml"],
                      "kappa (in {d}/bad_value.toml): expected a real number, got 'abc'"),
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
}


# Each kind runs in-process (fast); these run as separate processes of the installed command.
SUBPROCESS = ("unknown model", "missing target", "target length", "kappa range", "metric choice",
              "basis on an arm", "problem key", "problem value", "toml code", "factory type",
              "unknown param", "radius model")


@pytest.fixture(scope="module")
def invalid_runs(files: Path) -> dict[str, subprocess.CompletedProcess]:
    """The SUBPROCESS runs, four at a time."""
    def one(args: list[str]) -> subprocess.CompletedProcess:
        return run(*[a.format(d=files) for a in args], cwd=files)

    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {k: pool.submit(one, INVALID[k][0]) for k in SUBPROCESS}
        return {k: f.result() for k, f in futures.items()}


@pytest.mark.parametrize("case", SUBPROCESS)
def test_invalid_input_exit_2(case: str, invalid_runs: dict, files: Path) -> None:
    res = invalid_runs[case]
    expected = INVALID[case][1].format(d=files)
    assert res.returncode == 2, (res.stdout, res.stderr)
    assert expected in res.stderr
    assert "Traceback" not in res.stderr
    assert res.stdout == ""


@pytest.mark.parametrize("case", sorted(INVALID))
def test_invalid_input_in_process(case: str, files: Path, monkeypatch: pytest.MonkeyPatch
                                  ) -> None:
    monkeypatch.chdir(files)
    args = _gather([a.format(d=files) for a in INVALID[case][0]])
    res = CliRunner().invoke(cli, args, prog_name="endoik")
    assert res.exit_code == 2, (res.stdout, res.stderr, res.exception)
    assert INVALID[case][1].format(d=files) in res.stderr
    assert res.stdout == ""


def test_no_code_runs_from_a_model_file(invalid_runs: dict, files: Path) -> None:
    assert invalid_runs["toml code"].returncode == 2
    assert "not allowed" in invalid_runs["toml code"].stderr
    assert not (files / "PWNED").exists()


def test_debug_shows_the_traceback() -> None:
    res = run("--debug", "solve", "chained-form", "--target", "1", "2")
    assert res.returncode != 0
    assert "Traceback" in res.stderr and "ShapeError" in res.stderr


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
                 "--problem", "--json", "--plot", "--animate", "--max-iter"):
        assert text in out


def test_gather_joins_numbers() -> None:
    assert _gather(["solve", "m", "--target", "-1", "2.5", "3e-1", "--kappa", "1"]) == \
        ["solve", "m", "--target", "-1,2.5,3e-1", "--kappa", "1"]
    assert _gather(["--lengths", "1", "1", "planar-arm"]) == ["--lengths", "1,1", "planar-arm"]
    assert _gather(["--c0", "2*pi", "pi"]) == ["--c0", "2*pi,pi"]
