"""The edges of outputs, sweeps and numbers: nothing an output overwrites, one writer per sweep
folder, only regular files read, one number parser, and exit codes that mean what they say
(0 converged, 1 not converged, 2 invalid input, 3 a defect of endoik). Most cases are refused
before any kernel is needed."""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import sympy as sp
from cli_runner import invoke
from click.testing import Result

import endoik as ek
from endoik import _io
from endoik.errors import InvalidInputError, ModelError
from endoik.io import config as mf
from endoik.io import sweep as sweep_mod

BIG = "1" + "0" * 400  # an integer beyond double precision
PROBLEM = 'model = "chained-form"\ntarget = [2, 3, 4]\nmax_iter = 100\n'
SWEEP = """
[problem]
model = "chained-form"
steps = 40

[solver]
max_iter = 50

[sweep]
kind = "grid"
chunk = 1
target = { values = [[1, 1, 1], [-1, 1, -1], [2, 3, 4]] }
"""



def refused(res: Result, text: str) -> None:
    """Exit 2, the message on stderr's last line, nothing on stdout, no traceback."""
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    assert text in res.stderr, res.stderr
    assert "Traceback" not in res.stderr and res.stdout == ""


def finishes(call: Callable[[], Any], seconds: float = 10.0) -> Any:
    """``call()`` on a daemon thread; its result, or a failure when it blocks."""
    box: dict[str, Any] = {}

    def run() -> None:
        try:
            box["value"] = call()
        except BaseException as exc:  # handed back to the test below
            box["error"] = exc

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"blocked for more than {seconds} s"
    if "error" in box:
        raise box["error"]
    return box.get("value")


@pytest.fixture
def files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p.toml").write_text(PROBLEM)
    (tmp_path / "m.toml").write_text(mf.model_to_toml(ek.models.chained_form()))
    (tmp_path / "robot.py").write_text(
        "import endoik as ek\n\ndef build():\n    return ek.models.unicycle()\n")
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path


# --- 1. outputs never overwrite the command's inputs ------------------------------------------
@pytest.mark.parametrize("args, option, given", [
    (["solve", "--problem", "p.toml", "--json", "p.toml"], "--json", "--problem 'p.toml'"),
    (["solve", "m.toml", "--target", "1", "1", "1", "--json", "m.toml"], "--json", "MODEL"),
    (["solve", "robot.py:build", "--target", "1", "1", "1", "--json", "robot.py"], "--json",
     "MODEL"),
    (["solve", "--problem", "p.toml", "--export", "p.toml.csv", "--html", "./link.html"],
     "--html", "--problem 'p.toml'"),
    (["radius", "m.toml", "--json", "m.toml"], "--json", "MODEL"),
])
def test_outputs_never_overwrite_inputs(files: Path, args: list[str], option: str,
                                        given: str) -> None:
    (files / "link.html").symlink_to(files / "p.toml")  # the same file by another name
    before = {p.name: p.read_bytes() for p in files.iterdir() if p.is_file()}
    res = invoke(*args)
    refused(res, f"{option}: expected a path other than the input {given}")
    assert {p.name: p.read_bytes() for p in files.iterdir() if p.is_file()} == before


# --- 2. one writer per sweep folder -------------------------------------------------------------
def test_a_second_sweep_into_one_folder_is_refused(files: Path) -> None:
    out = files / "out"
    out.mkdir()
    with _io.FolderLock("out", out):  # another sweep is writing there
        with pytest.raises(InvalidInputError, match="out: expected a folder no other process "
                           "is writing to .*another endoik sweep holds its lock"):
            sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])
        res = invoke("sweep", "sweep.toml", "--out", "out")
        refused(res, "--out: expected a folder no other process is writing to")
    assert list(out.iterdir()) == []  # refused before anything was written
    summary = sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])  # released
    assert summary.ran == [] and (out / sweep_mod.MANIFEST).is_file()


def test_the_lock_is_released_when_its_holder_is_killed(files: Path) -> None:
    out = files / "out"
    out.mkdir()
    code = ("import sys, time; from endoik._io import FolderLock; "
            "lock = FolderLock('out', sys.argv[1]); print('locked', flush=True); time.sleep(60)")
    env = os.environ | {"PYTHONPATH": os.pathsep.join(sys.path)}
    child = subprocess.Popen([sys.executable, "-c", code, str(out)], stdout=subprocess.PIPE,
                             text=True, env=env)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "locked"
        with pytest.raises(InvalidInputError, match="another endoik sweep holds its lock"):
            sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])
        child.send_signal(signal.SIGKILL)
        child.wait(10)
        assert sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[]).ran == []
    finally:
        child.kill()
        child.wait(10)


# --- 3. output/output clashes, before any work -------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["--json", "v.html", "--html", "v.html"],
     "--html: expected a path other than --json 'v.html' (two outputs at one path)"),
    (["--export", "t.csv", "--export", "t.csv"],
     "--export: expected a path other than --export 't.csv' (two outputs at one path)"),
    (["--plot", "figs", "--json", "figs/r.json"],
     "--json: expected a path outside --plot 'figs' (one output inside another)"),
    (["--json", "sub/../r.json", "--export", "r.json.csv", "--animate", "./r.json"],
     "--animate: expected a path other than --json 'sub/../r.json' (two outputs at one path)"),
    (["--json", "r.json", "--animate", "r.gif", "--html", "./sub/../r.json"],
     "--html: expected a path other than --json 'r.json' (two outputs at one path)"),
    (["--json", "r.html", "--html", "./sub/../r.html"],
     "--html: expected a path other than --json 'r.html'"),
])
def test_output_clashes_are_refused_before_any_work(files: Path, monkeypatch: pytest.MonkeyPatch,
                                                    args: list[str], message: str) -> None:
    import endoik.app.solve

    def no_work(*_a: Any, **_k: Any) -> None:
        raise AssertionError("the solve started")

    monkeypatch.setattr(endoik.app.solve, "_solve", no_work)
    (files / "sub").mkdir()
    res = invoke("solve", "chained-form", "--target", "1", "1", "1", *args)
    refused(res, message)
    assert sorted(p.name for p in files.iterdir()) == ["m.toml", "p.toml", "robot.py", "sub",
                                                      "sweep.toml"]


# --- 4. a sweep folder holds the sweep's files only ---------------------------------------------
@pytest.mark.parametrize("name, message", [
    ("README.txt", "a folder holding only this sweep's files (it holds 'README.txt'"),
    ("chunk-00007.parquet", "a folder holding only this sweep's chunks 0 to 2 (it holds "
     "'chunk-00007.parquet'"),
    ("_chunk-00003.json", "a folder holding only this sweep's chunks 0 to 2"),
    ("other.parquet", "it holds 'other.parquet'"),
])
def test_foreign_files_in_a_sweep_folder_are_refused(files: Path, name: str,
                                                     message: str) -> None:
    out = files / "out"
    sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])  # the manifest of this sweep
    manifest = json.loads((out / sweep_mod.MANIFEST).read_text())
    assert manifest["files"] == []  # the manifest names the chunks the folder holds
    (out / name).write_bytes(b"PAR1 not ours")
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(InvalidInputError, match=f"out: expected .*{_re(message)}"):
        sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])
    refused(invoke("sweep", "sweep.toml", "--out", "out"), "--out: expected a folder holding")
    assert sorted(p.name for p in out.iterdir()) == before


def _re(text: str) -> str:
    import re

    return re.escape(text)


def test_the_manifest_names_the_chunks_and_unrecorded_chunks_go(files: Path) -> None:
    """A chunk file without a verifying record (its writer was killed between the two) is
    removed at the end of a run, so the manifest lists exactly what pandas reads."""
    out = files / "out"
    sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])
    (out / "chunk-00001.parquet").write_bytes(b"PAR1 half written")  # no record
    (out / ".chunk-00002.parquet.99.tmp").write_bytes(b"partial")  # a killed writer's leftover
    summary = sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])
    assert summary.files == []
    assert json.loads((out / sweep_mod.MANIFEST).read_text())["files"] == []
    assert not (out / "chunk-00001.parquet").exists()


# --- 5. only regular files, never blocking, with a size limit -----------------------------------
def test_read_regular_refuses_fifos_devices_and_large_files(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    with pytest.raises(OSError, match="not a regular file"):
        finishes(lambda: _io.read_regular(fifo))
    (tmp_path / "zero").symlink_to("/dev/zero")
    with pytest.raises(OSError, match="not a regular file"):
        finishes(lambda: _io.read_regular(tmp_path / "zero"))
    (tmp_path / "big").write_bytes(b"x" * 100)
    with pytest.raises(OSError, match="larger than 99 bytes"):
        _io.read_regular(tmp_path / "big", 99)
    assert _io.read_regular(tmp_path / "big", 100) == b"x" * 100


def test_fifos_in_the_cache_and_a_sweep_folder_do_not_block(files: Path) -> None:
    from endoik.kernels import cache

    fifo = files / "endoik_index_0123.sig"
    os.mkfifo(fifo)
    assert finishes(lambda: cache.verified(fifo)) is None  # treated as absent
    out = files / "out"
    out.mkdir()
    os.mkfifo(out / sweep_mod.MANIFEST)
    with pytest.raises(InvalidInputError, match="_sweep.json is a regular file"):
        finishes(lambda: sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[]))
    os.mkfifo(files / "fifo.toml")
    with pytest.raises(InvalidInputError, match="a readable sweep file, a regular file"):
        finishes(lambda: sweep_mod.load_sweep(files / "fifo.toml"))
    res = finishes(lambda: invoke("view", str(fifo)))
    refused(res, "expected a readable JSON file, a regular file")
    from endoik.models.urdf import load_chain

    os.mkfifo(files / "robot.urdf")
    with pytest.raises(ModelError, match="robot.urdf' does not exist as a regular file"):
        finishes(lambda: load_chain(files / "robot.urdf", tip="l2"))


# --- 6. one number parser: huge integers are exit 2 ----------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["solve", "chained-form", "--target", BIG, "1", "1"], "Invalid value for '--target'"),
    (["solve", "chained-form", "--target", "1", "1", "1", "-T", BIG], "Invalid value for '-T'"),
    (["solve", "chained-form", "--target", "1", "1", "1", "--c0", BIG, "1", "1", "1"],
     "Invalid value for '--c0'"),
    (["solve", "chained-form", "--target", "1", "1", "1", "--kappa", BIG],
     "Invalid value for '--kappa'"),
    (["solve", "unicycle-2r", "--target", "1", "1", "--param", f"l1={BIG}"],
     "--param l1: expected a finite real number"),
    (["solve", "--problem", "big.toml"], "kappa (in big.toml): expected a finite real number"),
    (["solve", "chained-form", "--target", "1", "1", "1", "--max-iter", "9" * 40],
     "Invalid value for '--max-iter': expected an integer written in ASCII digits"),
])
def test_huge_integers_are_invalid_input(files: Path, args: list[str], message: str) -> None:
    (files / "big.toml").write_text(PROBLEM + f'kappa = "{BIG}"\n')
    refused(invoke(*args), message)


def test_one_number_parser_for_text(tmp_path: Path) -> None:
    from endoik.expressions import parse_number

    with pytest.raises(InvalidInputError, match="x: expected a finite real number"):
        parse_number("x", BIG)
    with pytest.raises(InvalidInputError, match="x: expected a finite real number"):
        parse_number("x", 10**400)
    assert parse_number("x", "1" + "0" * 300) == 1e300
    assert parse_number("x", "-0") == 0.0 and str(parse_number("x", "-0.0")) == "0.0"
    assert mf.parse_number is parse_number  # the same parser everywhere
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP + f'kappa = "{BIG}"\n')
    with pytest.raises(InvalidInputError, match=r"\[sweep\] kappa: expected a finite real"):
        sweep_mod.load_sweep(sweep)


# --- 7. what exited 3 is invalid input (exit 2) -----------------------------------------------
FACTORIES = {
    "raises": ("def build():\n    raise RuntimeError('no robot today')\n",
               "MODEL: expected build() to return an endoik.Model; it raised RuntimeError: no "
               "robot today"),
    "syntax": ("def build(:\n", "MODEL: expected a Python file that runs (SyntaxError"),
    "import": ("import no_such_module_xyz\n", "MODEL: expected a Python file that runs "
               "(ModuleNotFoundError: No module named 'no_such_module_xyz')"),
}


@pytest.mark.parametrize("case", sorted(FACTORIES))
def test_a_broken_factory_is_invalid_input(files: Path, case: str) -> None:
    text, message = FACTORIES[case]
    (files / f"{case}.py").write_text(text)
    refused(invoke("solve", f"{case}.py:build", "--target", "1", "1"), message)


@pytest.mark.parametrize("args, message", [
    (["solve", "--problem", "deep.toml"], "--problem: expected valid TOML that can be read "
     "(tables or arrays nested too deeply)"),
    (["solve", "deep_model.toml", "--target", "1"], "nested too deeply"),
    (["sweep", "deep.toml", "--out", "o"], "SWEEP.toml: expected a TOML sweep file (it nests"),
    (["solve", "unicycle", "--target", "1", "1", "1", "-T", "3e-308"],
     "-T/--horizon: expected a horizon in [1e-100, 1e+100], got 3e-308"),
    (["radius", "chained-form", "--estimate", "--seed", "-1", "--samples", "3"],
     "--seed: expected an integer in [0, 9223372036854775807], got -1"),
    (["radius", "chained-form", "--eps", "1e300"], "--eps: expected a number in (0.0, 1e+150]"),
    (["radius", "chained-form", "--eta", "1e308"], "--eta: expected a number in [0.0, 1e+150]"),
    (["radius", "chained-form", "--ball", "1e308"], "--ball: expected a number in (0.0, 1e+150]"),
    (["radius", "chained-form", "--estimate", "--samples", "1000000000"],
     "--samples: expected an integer in [1, 1000000], got 1000000000"),
    (["solve", "chained-form", "--target", "1", "1", "1", "--json", "a" * 251 + ".json"],
     "--json: expected a file name of at most 215 bytes"),
])
def test_invalid_inputs_that_were_internal_errors(files: Path, args: list[str],
                                                  message: str) -> None:
    deep = "a = " + "[" * 1000 + "]" * 1000 + "\n"
    (files / "deep.toml").write_text(deep)
    (files / "deep_model.toml").write_text("[model]\n" + deep)
    refused(invoke(*args), message)
    assert not (files / "o").exists()


def test_a_memory_limit_beyond_range_is_invalid_input(monkeypatch: pytest.MonkeyPatch) -> None:
    from endoik import _validate

    for bad in ("1e400", "nan", "0", "1_000", "٣"):
        monkeypatch.setenv("ENDOIK_MEMORY_LIMIT", bad)
        _validate.memory_budget.cache_clear()
        res = invoke("solve", "chained-form", "--target", "1", "1", "1", "--steps", "10")
        refused(res, f"ENDOIK_MEMORY_LIMIT: expected a number of bytes in [1, 9.2e18] "
                f"(the memory one request may ask for), got '{bad}'")
    monkeypatch.setenv("ENDOIK_MEMORY_LIMIT", "2e9")
    _validate.memory_budget.cache_clear()
    assert _validate.memory_budget() == 2_000_000_000
    monkeypatch.delenv("ENDOIK_MEMORY_LIMIT")
    _validate.memory_budget.cache_clear()


@pytest.fixture
def not_dask() -> Iterator[str]:
    """A TCP service that answers every connection with bytes that are not Dask's protocol."""
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            with conn:
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")
                time.sleep(0.2)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join(5)
    server.close()


def test_a_scheduler_that_is_not_dask_is_invalid_input(files: Path, not_dask: str,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sweep_mod, "SCHEDULER_TIMEOUT", "2s")
    with pytest.raises(InvalidInputError, match="scheduler: expected a reachable Dask "
                       "scheduler"):
        sweep_mod.run_sweep(files / "sweep.toml", files / "out", scheduler=not_dask)
    assert not (files / "out").exists()


def test_a_refused_scheduler_leaves_no_client_or_event_loop_behind(
        files: Path, not_dask: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """A scheduler that cannot be reached leaves no Dask client and no event loop's thread:
    a client half-built by a failed start, collected later in another event loop's thread
    (an in-process cluster's, as it starts), blocked that loop past Dask's 10 s."""
    import gc

    from distributed import Client

    monkeypatch.setattr(sweep_mod, "SCHEDULER_TIMEOUT", "0.3s")
    loops = {t.ident for t in threading.enumerate() if t.name == "IO loop"}
    for address in (not_dask, "tcp://127.0.0.1:9"):
        with pytest.raises(InvalidInputError, match="reachable Dask scheduler"):
            sweep_mod.run_sweep(files / "sweep.toml", files / "out", scheduler=address)
    gc.collect()
    assert {t.ident for t in threading.enumerate() if t.name == "IO loop"} <= loops
    assert not [o for o in gc.get_objects() if isinstance(o, Client)]


def test_a_chunk_record_nested_deeply_counts_as_missing(files: Path) -> None:
    out = files / "out"
    sweep_mod.run_sweep(files / "sweep.toml", out, chunks=[])
    (out / "chunk-00000.parquet").write_bytes(b"PAR1")
    (out / "_chunk-00000.json").write_text("[" * 100_000 + "]" * 100_000)
    frame = sweep_mod.load_results(out)
    assert frame.attrs["missing_chunks"] == [0]
    assert not sweep_mod.chunk_ok(sweep_mod.load_sweep(files / "sweep.toml"), out, 0)


# --- 8. --debug keeps the exit status -------------------------------------------------------------
@pytest.mark.parametrize("args, code", [
    (["solve", "chained-form", "--target", "1", "1", "1", "--kappa", "-1"], 2),
    (["solve", "nope.py:build", "--target", "1"], 2),
])
def test_debug_keeps_the_exit_status(files: Path, args: list[str], code: int) -> None:
    res = invoke("--debug", *args)
    assert res.exit_code == code, res.output
    assert "Traceback (most recent call last)" in res.stderr
    assert res.stderr.strip().splitlines()[-1].startswith("Error: ")


def test_debug_keeps_exit_3_for_a_defect(files: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import endoik.app.solve

    def defect(*_a: Any, **_k: Any) -> None:
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(endoik.app.solve, "_solve", defect)
    for prefix, traceback in (([], False), (["--debug"], True)):
        res = invoke(*prefix, "solve", "chained-form", "--target", "1", "1", "1")
        assert res.exit_code == 3
        assert ("Traceback" in res.stderr) is traceback
        assert "internal error (ZeroDivisionError: a bug)" in res.stderr


# --- 9. sweep checks up front; worker and disk failures in one line -----------------------------
def test_a_sweep_with_a_bad_constraint_is_refused_before_a_cluster(files: Path) -> None:
    (files / "c.toml").write_text(SWEEP.replace(
        "steps = 40\n", "steps = 40\n[problem.constraints]\ncontrol_bounds = { lower = 1, "
        "upper = -1 }\n"))
    res = invoke("sweep", "c.toml", "--out", "o")
    refused(res, "c.toml: [problem] constraints.control_bounds.lower: expected lower <= upper")
    assert "--problem option" not in res.stderr and not (files / "o").exists()


@pytest.fixture(scope="module")
def threads_cluster() -> Iterator[str]:
    """A Dask cluster in this process (threads), so that a patched chunk writer is used."""
    from dask.distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


@pytest.mark.parametrize("failure", ["worker", "disk"])
def test_worker_and_disk_failures_end_in_one_line(files: Path, threads_cluster: str,
                                                   monkeypatch: pytest.MonkeyPatch,
                                                   failure: str) -> None:
    def write(sweep: Any, index: int, out_dir: str, threads: Any) -> int:
        if failure == "disk":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        raise RuntimeError("the worker met a bug\nover two lines")

    monkeypatch.setattr(sweep_mod, "_write_chunk", write)
    res = invoke("sweep", "sweep.toml", "--out", "out", "--scheduler", threads_cluster, "-q")
    lines = res.stderr.strip().splitlines()
    assert "Traceback" not in res.stderr and len(lines) == 1, res.stderr
    if failure == "disk":
        assert res.exit_code == 2
        assert "--out: expected a writable folder with free space (chunk " in lines[0]
        assert "No space left on device; the chunks written are kept" in lines[0]
    else:
        assert res.exit_code == 1
        assert "failed on a worker (RuntimeError: the worker met a bug over two lines); the " \
            "0 chunks written now are kept: rerun the same command to finish" in lines[0]
    out = files / "out"
    assert json.loads((out / sweep_mod.MANIFEST).read_text())["files"] == []
    sw = sweep_mod.load_sweep(files / "sweep.toml")
    assert sweep_mod.check_out(sw, out) is False  # resumable: the folder is this sweep's


# --- 10. models --toml reads back to the same model --------------------------------------------
@pytest.mark.parametrize("name", sorted(ek.models.CATALOGUE))
def test_models_toml_round_trip_over_the_catalogue(tmp_path: Path, name: str) -> None:
    res = invoke("models", name, "--toml")
    assert res.exit_code == 0, res.output
    (tmp_path / "m.toml").write_text(res.stdout)
    model, back = ek.models.get(name), mf.load_model(tmp_path / "m.toml")
    assert back.params == model.params
    assert [sp.srepr(s) for s in back.param_symbols] == [sp.srepr(s) for s in
                                                         model.param_symbols]
    if len(sp.srepr(model.k)) < 20_000:  # the robots' trees are checked at points instead
        assert back.structure_digest == model.structure_digest


def test_model_files_hold_what_the_grammar_reads(tmp_path: Path) -> None:
    q1, u1 = sp.symbols("q1 u1", real=True)
    theta = sp.Symbol("θ", positive=True)
    model = ek.Model(q=[q1], u=[u1], x=[], G=sp.Matrix([[sp.Abs(q1) + 0.1]]),
                     k=sp.Matrix([q1 * theta]), params={theta: 2.0},
                     name="two\nlines", description='a "quoted" one')
    (tmp_path / "m.toml").write_text(mf.model_to_toml(model))
    back = mf.load_model(tmp_path / "m.toml")
    assert back.structure_digest == model.structure_digest
    assert (back.name, back.description) == (model.name, model.description)
    signed = ek.Model(q=[q1], u=[u1], x=[], G=sp.Matrix([[sp.sign(q1) + 2]]),
                      k=sp.Matrix([q1]), name="signed")
    with pytest.raises(ModelError, match="model 'signed' cannot be written as a model file: .*"
                       "the function 'sign' is not allowed"):
        mf.model_to_toml(signed)


# --- 11. URDF trees -------------------------------------------------------------------------------
TREE = """<?xml version="1.0"?>
<robot name="tree">
  <link name="base"/><link name="l1"/><link name="l2"/>{links}
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="{j2}" type="revolute"><parent link="{parent}"/><child link="l2"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>{joints}
</robot>
"""


@pytest.mark.parametrize("edit, message", [
    ({"joints": '<joint name="j3" type="fixed"><parent link="base"/><child link="l2"/>'
      '</joint>'}, "link 'l2' has two parent joints, 'j2' and 'j3'"),
    ({"parent": "ghost"}, "joint 'j2': its parent link 'ghost' is not a declared <link>"),
    ({"links": '<link name="l1"/>'}, "the link 'l1' is declared twice"),
    ({"j2": ""}, "a <joint> without a name (between 'l1' and 'l2')"),
    ({"j2": "j1"}, "the joint 'j1' is declared twice"),
])
def test_invalid_urdf_trees_are_refused(tmp_path: Path, edit: dict[str, str],
                                        message: str) -> None:
    from endoik.models.urdf import load_chain

    fields = {"links": "", "joints": "", "j2": "j2", "parent": "l1"} | edit
    path = tmp_path / "tree.urdf"
    path.write_text(TREE.format(**fields))
    with pytest.raises(ModelError, match=f"tree.urdf': {_re(message)}"):
        load_chain(path, tip="l2")


# --- 12. lenient numbers -------------------------------------------------------------------------
@pytest.mark.parametrize("option, value, why", [
    ("--h", "٠.١", "invalid character '٠' (U+0660)"),
    ("--steps", "２００", "expected an integer written in ASCII digits"),
    ("--kappa", "0_5", "not valid syntax"),
    ("--tol", "1_0e-6", "expected a number such as 0.5"),
    ("--h", "0x10", "a number written otherwise than in decimal digits"),
    ("--h", "0b1", "a number written otherwise than in decimal digits"),
    ("--h", "1 # comment", "comments and line continuations not allowed"),
    ("-T", "1e-310", "expected a number that is 0 or at least 2.23e-308 in magnitude"),
    ("--tol", "1e-400", "(it underflows)"),
    ("--kappa", "1j", "complex values not allowed"),
])
def test_numbers_take_the_documented_syntax_only(option: str, value: str, why: str) -> None:
    res = invoke("solve", "chained-form", "--target", "1", "1", "1", option, value)
    refused(res, f"Invalid value for '{option}")
    assert why in res.stderr


def test_the_grammar_refuses_hexadecimal_and_comments() -> None:
    from endoik.expressions import parse_expression

    q1 = sp.Symbol("q1", real=True)
    for text, why in (("0x10*q1", "decimal digits"), ("q1 + 1_000", "underscores"),
                      ("q1 # + 1", "comments"), ("0o7 + q1", "hexadecimal, octal")):
        with pytest.raises(ek.ExpressionError, match=why):
            parse_expression(text, {"q1": q1})
    assert parse_expression("1.5e3*q1 + .5", {"q1": q1}) == 1500.0 * q1 + 0.5


# --- 13. duplicated settings ---------------------------------------------------------------------
@pytest.mark.parametrize("args, message", [
    (["solve", "--problem", "dup.toml"], "dup.toml: max-iter: expected one setting of max_iter "
     "(it is also set as 'max_iter')"),
    (["solve", "unicycle", "--target", "1", "1", "1", "--constraint",
      "obstacle center=1,0 radius=0.3 radius=0.5"], "expected each key once ('radius' is given "
     "twice)"),
    (["solve", "unicycle-2r", "--target", "1", "1", "--param", "l1=1", "--param", "l1=2"],
     "expected each parameter once, got 'l1' twice"),
    (["solve", "chained-form", "--target", "1", "1", "1", "--json", "a.json", "--kappa", "0.3",
      "--json", "b.json"], "--json: expected once, given twice (only one value is used)"),
    (["radius", "chained-form", "--eps", "0.1", "--eps", "0.2"], "--eps: expected once"),
    (["sweep", "grid.toml", "--out", "o"], "grid.toml: [sweep] samples: expected no seed or "
     "samples in a grid sweep"),
    (["sweep", "params.toml", "--out", "o"], "params.toml: [sweep] params.l1: expected a "
     "parameter set in one table only"),
    (["sweep", "dashes.toml", "--out", "o"], "dashes.toml: [solver] max-iter: expected one "
     "setting of max_iter"),
])
def test_duplicated_settings_are_refused(files: Path, args: list[str], message: str) -> None:
    (files / "dup.toml").write_text(PROBLEM + "max-iter = 200\n")
    (files / "grid.toml").write_text(SWEEP + "samples = 10\n")
    (files / "params.toml").write_text(SWEEP.replace('"chained-form"', '"unicycle-2r"').replace(
        "steps = 40\n", "steps = 40\nparams = { l1 = 1.0 }\n").replace(
        "[[1, 1, 1], [-1, 1, -1], [2, 3, 4]]", "[[1, 1]]") + "params = { l1 = { values = "
        "[0.5, 1.0] } }\n")
    (files / "dashes.toml").write_text(SWEEP.replace("max_iter = 50", "max_iter = 50\n"
                                                     "max-iter = 60"))
    refused(invoke(*args), message)
    assert not (files / "o").exists()


# --- 14. caps on counts and sizes ----------------------------------------------------------------
def test_constraint_counts_and_sample_counts_are_capped() -> None:
    from endoik.constraints import Obstacle
    from endoik.convergence import Region, estimate_lambda_star

    model = ek.models.unicycle()
    basis = ek.Basis.fourier(1, T=1.0)
    many = [Obstacle(center=(5.0 + i, 5.0), radius=0.1) for i in range(101)]
    with pytest.raises(InvalidInputError, match=r"constraints: expected at most 100 "
                       "constraints .*got '101 constraints'"):
        ek.Problem(model, basis, steps=10, constraints=many)
    problem = ek.Problem(model, basis, steps=10)
    region = Region.ball([0.1] * problem.s, 0.1)
    with pytest.raises(InvalidInputError, match=r"samples: expected an integer in \[1, 1000000\]"):
        estimate_lambda_star(problem, region, samples=10**9)
    with pytest.raises(InvalidInputError, match=r"radius: expected a number in \[0.0, 1e\+150\]"):
        Region.ball([0.1] * problem.s, 1e308)


# --- 15. endoik view checks what it draws -------------------------------------------------------
def _result() -> dict[str, Any]:
    return {"status": "converged", "target": [1.0, 1.0],
            "settings": {"tol": 1e-6},
            "trajectory": {"t": [0.0, 0.5, 1.0], "q_names": ["px", "py", "theta"],
                           "q": [[0, 0, 0], [0.5, 0.5, 0.1], [1, 1, 0.2]],
                           "y": [[0, 0], [0.5, 0.5], [1, 1]]}}


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(settings=3), "r.json: settings: expected a table of settings, got 3"),
    (lambda d: d["settings"].update(tol="abc"), "settings.tol: expected a positive number"),
    (lambda d: d["trajectory"].update(q_names=["px", "py"]),
     "trajectory.q_names: expected 3 names, got ['px', 'py']"),
    (lambda d: d["trajectory"].update(q_names="pxy"), "trajectory.q_names: expected a list"),
    (lambda d: d["trajectory"]["t"].__setitem__(1, None),
     "trajectory.t: expected finite numbers (no NaN, infinity or null)"),
    (lambda d: d["trajectory"].update(t=[1.0, 0.5, 0.0]),
     "trajectory.t: expected a non-empty list of increasing times"),
    (lambda d: d["trajectory"].update(q=[[0, 0, 0]]), "trajectory.q: expected 3 rows"),
    (lambda d: d["trajectory"].update(q=[[0, 0], [1]]), "trajectory.q: expected an array"),
    (lambda d: d.update(target=["a", 1]), "target: expected an array of numbers"),
    (lambda d: d.update(obstacles=[{"center": [0, 0]}]),
     "obstacles[0]: expected a table with a center and a radius"),
    (lambda d: d.update(obstacles=[{"center": [0, 0], "radius": -1}]),
     "obstacles[0].radius: expected a positive number"),
    (lambda d: d["trajectory"].update(points={"tip": [[0, 0]]}),
     "trajectory.points.tip: expected 3 rows"),
    (lambda d: d.update(view={"format": "endoik-scene", "t": [0, 1]}),
     "expected a scene written by endoik"),
    (lambda d: d.update(view={"format": "endoik-scene", "t": [0, 1], "space": "world",
                              "labels": ["x", "y"], "platform": [[0, 0]]}),
     "view.platform: expected 2 rows, one for each time"),
    (lambda d: d.update(view={"format": "endoik-scene", "t": [0, 1], "space": "world",
                              "labels": ["x", "y"], "target": [float("nan"), 0]}),
     "view.target: expected finite numbers"),
])
def test_view_refuses_malformed_results(tmp_path: Path, edit: Callable[[dict], Any],
                                        message: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    data = _result()
    edit(data)
    Path("r.json").write_text(json.dumps(data))
    refused(invoke("view", "r.json"), message)
    assert not Path("r.html").exists()


def test_view_draws_a_well_formed_result(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("r.json").write_text(json.dumps(_result()))
    res = invoke("view", "r.json", "-q")
    assert res.exit_code == 0, res.output
    assert "<html" in Path("r.html").read_text()[:2000]
    refused(invoke("view", "r.json", "--out", "r.json"), "--out: expected a file name ending")


# --- 16. the Python API raises endoik's errors, not Python's ------------------------------------
@pytest.mark.parametrize("call, error, message", [
    (lambda: mf.parse_number("T", BIG), InvalidInputError, "finite real number"),
    (lambda: ek.convergence.lambda_star_chained_form(1e300, 1.0), InvalidInputError,
     r"eps: expected a number in \(0.0, 1e\+150\]"),
    (lambda: ek.convergence.lambda_min_chained_form(1e-3, 1e300), InvalidInputError,
     r"eta: expected a number in \[0.0, 1e\+150\]"),
    (lambda: ek.Basis.fourier(1, T=3e-308), InvalidInputError, r"T: expected a horizon in"),
    (lambda: ek.Basis.legendre(2, T=1e200), InvalidInputError, r"T: expected a horizon in"),
    (lambda: mf.model_from_dict({"name": "m", "k": ["x"], "x": ["x"],
                                        "assumptions": {"y": "positive"}}),
     ModelError, r"\[model\].assumptions: expected a table of declared symbols"),
])
def test_the_api_raises_endoik_errors(call: Callable[[], Any], error: type,
                                      message: str) -> None:
    with pytest.raises(error, match=message):
        call()


def test_the_api_refuses_deep_toml(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("[model]\nk = " + "[" * 2000 + "]" * 2000 + "\n")
    with pytest.raises(InvalidInputError, match="nested too deeply"):
        mf.load_model(path)
    with pytest.raises(InvalidInputError, match="nested too deeply"):
        mf.load_problem_file(path)
