"""The kernel cache: corrupt entries rebuilt, concurrent compiles safe, unwritable folders."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from endoik.codegen import _complete_pickle, _numba_entry_ok

SCRIPT = r"""
import json, sys, warnings
warnings.simplefilter("always")
import sympy as sp
import endoik as ek
from endoik.codegen import load_kernels
from endoik.models import chained_form, unicycle
t = sp.Symbol("t")
P = ek.Problem(chained_form(), ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi))
mode = sys.argv[1]
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    if mode == "two-models":
        load_kernels(unicycle())
        load_kernels(unicycle())
    if mode == "tiny":
        import tempfile
        import numpy as np
        tempfile.tempdir = sys.argv[2]  # no writable temporary folder either
        mod = load_kernels(chained_form())
        y = np.empty(3)
        mod.model_k(np.array([1.0, 2.0, 3.0]), np.empty(0), np.empty(0), y)
        out = {"y": y.tolist()}
    else:
        y, J = P.kinematics_and_jacobian([0.3, -0.2, 0.5, 0.1])
        out = {"status": "ok", "c": y.tobytes().hex() + J.tobytes().hex()}
out["warnings"] = [f"{w.category.__name__}: {w.message}" for w in caught]
out["file"] = P.kernels.__file__
print("RESULT " + json.dumps(out))
"""


def _run(cache: Path | str, mode: str = "solve", env: dict[str, str] | None = None,
         wait: bool = True) -> subprocess.Popen[str] | tuple[dict, str]:
    full = dict(os.environ, ENDOIK_CACHE_DIR=str(cache), NUMBA_DEBUG_CACHE="1",
                **(env or {}))
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, *mode.split()], env=full, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    if not wait:
        return proc
    return _result(proc)


def _result(proc: subprocess.Popen[str]) -> tuple[dict, str]:
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out[-3000:]
    line = next(s for s in out.splitlines() if s.startswith("RESULT "))
    return json.loads(line[len("RESULT "):]), out


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """Two processes compile the same model at once into a fresh cache folder."""
    cache = tmp_path_factory.mktemp("kernel-cache")
    procs = [_run(cache, wait=False) for _ in range(2)]
    results = [_result(p)[0] for p in procs]  # type: ignore[arg-type]
    assert results[0]["status"] == results[1]["status"] == "ok"
    assert results[0]["c"] == results[1]["c"]
    return cache, results[0]


def _entries(cache: Path) -> list[Path]:
    return sorted(cache.glob("endoik_kernels_*.py"))


def test_concurrent_compiles_leave_one_valid_entry(built: tuple[Path, dict]) -> None:
    cache, ref = built
    entries = _entries(cache)
    assert len(entries) == 1
    assert not list(cache.rglob("*.tmp")) and not list(cache.rglob("*.tmp.*"))
    indexes = list((cache / "__pycache__").glob("*.nbi"))
    assert indexes and all(_numba_entry_ok(i) for i in indexes)
    res, log = _run(cache)
    assert res["c"] == ref["c"]
    assert "saved to" not in log  # everything came from the cache: nothing recompiled


def _pick(cache: Path, func: str, suffix: str) -> Path:
    """The cache file of kernel ``func`` (or, if Numba has not rewritten it, of any kernel)."""
    folder = cache / "__pycache__"
    found = sorted(folder.glob(f"endoik_kernels_*.{func}-*{suffix}"))
    return (found or sorted(folder.glob(f"endoik_kernels_*{suffix}")))[0]


def _nbi(cache: Path, func: str) -> Path:
    return _pick(cache, func, ".nbi")


def _nbc(cache: Path, func: str) -> Path:
    return _pick(cache, func, ".1.nbc")


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: max(1, path.stat().st_size // 3)])


CORRUPTIONS = {
    "source truncated": lambda c: _truncate(_entries(c)[0]),
    "source garbage bytes": lambda c: _entries(c)[0].write_bytes(b"\xff\xfe\x00garbage" * 50),
    "source edited": lambda c: _entries(c)[0].write_text("raise SystemExit(3)\n"),
    "source emptied": lambda c: _entries(c)[0].write_text(""),
    "index truncated": lambda c: _truncate(_nbi(c, "forward")),
    "index garbage": lambda c: _nbi(c, "forward").write_bytes(os.urandom(300)),
    "index emptied": lambda c: _nbi(c, "forward").write_bytes(b""),
    "data truncated": lambda c: _truncate(_nbc(c, "forward")),
    "data garbage": lambda c: _nbc(c, "forward").write_bytes(b"\x80\xaf" + os.urandom(500)),
    "data emptied": lambda c: _nbc(c, "forward").write_bytes(b""),
    "data removed": lambda c: _nbc(c, "forward").unlink(),
}


QUICK = ("source truncated", "index truncated", "data garbage", "data removed")


@pytest.mark.parametrize("kind", [k if k in QUICK else pytest.param(k, marks=pytest.mark.slow)
                                  for k in CORRUPTIONS])
def test_corrupt_entry_is_detected_and_rebuilt(kind: str, built: tuple[Path, dict]) -> None:
    cache, ref = built
    CORRUPTIONS[kind](cache)
    res, _ = _run(cache)
    assert res["status"] == "ok" and res["c"] == ref["c"]
    assert res["warnings"] == []
    assert len(_entries(cache)) == 1
    indexes = list((cache / "__pycache__").glob("*.nbi"))
    assert all(_numba_entry_ok(i) for i in indexes)


def test_complete_pickle_check() -> None:
    import pickle

    data = pickle.dumps({"a": b"x" * 1000, "b": (1, 2.5)})
    assert _complete_pickle(data)
    assert not _complete_pickle(data[:-1])
    assert not _complete_pickle(data[: len(data) // 2])
    assert not _complete_pickle(b"")
    assert not _complete_pickle(b"\xff" * 40)
    assert not _complete_pickle(data + b"trailing")


def test_unwritable_cache_falls_back_with_one_warning(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    res, _ = _run(blocker / "sub", mode="two-models")
    assert res["status"] == "ok"
    cache_warnings = [w for w in res["warnings"] if w.startswith("KernelCacheWarning")]
    assert len(cache_warnings) == 1, res["warnings"]
    assert "is not writable" in cache_warnings[0] and "for this process only" in cache_warnings[0]
    assert not str(res["file"]).startswith(str(blocker))
    assert blocker.read_text() == "not a folder"


def test_no_writable_folder_at_all_compiles_in_memory(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    res, _ = _run(blocker / "sub", mode=f"tiny {blocker / 'tmp'}")
    assert res["y"] == [1.0, 2.0, 3.0]
    assert len(res["warnings"]) == 1 and "compiled in memory" in res["warnings"][0]
    assert res["file"].startswith("<endoik kernels")
