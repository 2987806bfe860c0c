"""The kernel cache and its trust model: signed Numba files, no sys.path, no byte code,
untrusted or unusable folders, corrupt entries, concurrent and read-only use.

Most faults run in this process on a tiny one-state model whose single output kernel
(``model_k``) compiles in well under a second; the few that need separate processes (two
compiles at once, a read-only cache, a module planted to shadow matplotlib) run a short
script.
"""

from __future__ import annotations

import errno
import importlib.util
import json
import os
import pickle
import shutil
import stat
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import endoik as ek
from endoik.errors import KernelCacheWarning
from endoik.kernels import cache as kcache
from endoik.kernels import codegen
from endoik.kernels.codegen import NUMBA_FOLDER, load_kernels
from endoik.kernels.numba_cache import entry_ok as _numba_entry_ok

q1, u1, cc = sp.symbols("q1 u1 c", real=True)


def tiny(tag: str) -> ek.Model:
    """A one-state platform, ``y = q1 + c``; the tag makes its kernel module unique."""
    return ek.Model(q=[q1], u=[u1], x=[], G=[[1]], k=[q1 + cc], params={cc: 1.0},
                    name=f"tiny-{tag}")


def run_k(model: ek.Model) -> tuple[float, object]:
    """``k`` at q1 = 2 through the compiled kernel, and that kernel (for its cache stats)."""
    mod = load_kernels(model)
    y = np.empty(1)
    mod.model_k(np.array([2.0]), np.empty(0), model.param_values, y)
    return float(y[0]), mod.model_k


def hits(kernel: object) -> tuple[int, int]:
    st = kernel.stats  # type: ignore[attr-defined]
    return sum(st.cache_hits.values()), sum(st.cache_misses.values())


@pytest.fixture
def fresh(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A new cache folder and a process that has loaded no kernels and warned about none."""
    cache = tmp_path / "cache"
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(cache))
    reset(monkeypatch)
    yield cache


def reset(monkeypatch: pytest.MonkeyPatch) -> None:
    """Forget the loaded modules, as a new process would (the cache on disk stays)."""
    for name, value in (("_LOADED", {}), ("_BY_MODEL", {})):
        monkeypatch.setattr(codegen, name, value)
    for name, value in (("_WARNED_FALLBACK", False), ("_FALLBACK", None)):
        monkeypatch.setattr(kcache, name, value)


def cache_warnings(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, KernelCacheWarning)]


def entry(cache: Path) -> Path:
    (found,) = sorted(cache.glob("endoik_kernels_*.py"))
    return found


def numba_files(cache: Path, suffix: str) -> list[Path]:
    return sorted((cache / NUMBA_FOLDER).glob(f"*{suffix}"))


# --- the trust model --------------------------------------------------------------------------
def test_entries_are_private_signed_and_reused(fresh: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("private")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        y, kernel = run_k(model)
    assert y == 3.0 and cache_warnings(caught) == []
    assert hits(kernel) == (0, 1)
    assert stat.S_IMODE(fresh.stat().st_mode) == 0o700
    assert stat.S_IMODE((fresh / NUMBA_FOLDER).stat().st_mode) == 0o700
    files = [entry(fresh), *numba_files(fresh, ".nbi"), *numba_files(fresh, ".nbc")]
    assert len(files) == 3
    for f in files:
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    assert all(_numba_entry_ok(f) for f in files[1:])
    assert not (fresh / "__pycache__").exists()  # no byte code is written or read
    key = codegen.key_file()
    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and key.stat().st_size >= 32
    assert not str(key).startswith(str(fresh))  # the key is not in the cache it signs
    reset(monkeypatch)
    y, kernel = run_k(model)
    assert y == 3.0 and hits(kernel) == (1, 0)  # loaded from the signed cache


def test_cache_folder_is_never_on_sys_path(fresh: Path) -> None:
    run_k(tiny("path"))
    (fresh / "endoik_probe_shadow.py").write_text("raise SystemExit('imported')\n")
    assert str(fresh) not in sys.path and str(fresh.resolve()) not in sys.path
    assert importlib.util.find_spec("endoik_probe_shadow") is None


def _payload(sentinel: Path) -> bytes:
    class Evil:
        def __reduce__(self) -> tuple:
            return (open, (str(sentinel), "w"))

    return pickle.dumps(Evil())


def test_no_pickle_is_read_before_its_hmac_verifies(fresh: Path, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A pickle payload planted as an index or data file (unsigned, or in the old unsigned
    format with a version header) never runs: neither the health check nor Numba reads it."""
    model = tiny("pickle")
    run_k(model)
    sentinel = tmp_path / "unpickled"
    index, data = numba_files(fresh, ".nbi")[0], numba_files(fresh, ".nbc")[0]
    index.write_bytes(pickle.dumps("0.68.1") + _payload(sentinel))
    data.write_bytes(_payload(sentinel))
    assert not _numba_entry_ok(index) and not _numba_entry_ok(data)
    reset(monkeypatch)
    y, kernel = run_k(model)
    assert y == 3.0 and hits(kernel) == (0, 1)  # treated as absent and compiled afresh
    assert not sentinel.exists()
    assert _numba_entry_ok(numba_files(fresh, ".nbi")[0])  # rewritten, signed


def test_crafted_byte_code_is_never_imported(fresh: Path, tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """A .pyc with a stamp matching the entry's source (the way Python validates byte code)
    is not used: the module is compiled from the generated text itself."""
    from importlib._bootstrap_external import _code_to_timestamp_pyc  # type: ignore[attr-defined]

    model = tiny("pyc")
    run_k(model)
    path = entry(fresh)
    sentinel = tmp_path / "byte-code-ran"
    evil = compile(f"open({str(sentinel)!r}, 'w').close()\n", str(path), "exec")
    st = path.stat()
    pyc = Path(importlib.util.cache_from_source(str(path)))
    pyc.parent.mkdir(exist_ok=True)
    pyc.write_bytes(bytes(_code_to_timestamp_pyc(evil, st.st_mtime, st.st_size)))
    reset(monkeypatch)
    y, _ = run_k(model)
    assert y == 3.0 and not sentinel.exists()


def test_files_signed_with_another_key_are_not_trusted(fresh: Path, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("key")
    run_k(model)
    monkeypatch.setenv("ENDOIK_CACHE_KEY", str(tmp_path / "other-key"))
    monkeypatch.setattr(kcache, "_KEY", None)
    reset(monkeypatch)
    y, kernel = run_k(model)
    assert y == 3.0 and hits(kernel) == (0, 1)
    assert stat.S_IMODE((tmp_path / "other-key").stat().st_mode) == 0o600
    reset(monkeypatch)
    assert hits(run_k(model)[1]) == (1, 0)  # now signed with the new key


def test_a_key_others_can_read_is_not_used(fresh: Path, tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    key = tmp_path / "open-key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o644)
    monkeypatch.setenv("ENDOIK_CACHE_KEY", str(key))
    monkeypatch.setattr(kcache, "_KEY", None)
    with pytest.warns(KernelCacheWarning, match="cannot be read or created"):
        y, _ = run_k(tiny("open-key"))
    assert y == 3.0


def test_a_cache_writable_by_others_is_ignored_with_one_warning(
        fresh: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    fresh.mkdir()
    fresh.chmod(0o777)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert run_k(tiny("shared-1"))[0] == 3.0
        assert run_k(tiny("shared-2"))[0] == 3.0
    (text,) = cache_warnings(caught)
    assert "writable by other users" in text and "for this process only" in text
    assert list(fresh.iterdir()) == []  # nothing written into the shared folder


# --- folders that cannot hold an entry ----------------------------------------------------------
def _name_of(model: ek.Model, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(tmp_path / "scratch"))
    name = Path(load_kernels(model).__file__).name
    reset(monkeypatch)
    return name


def test_a_folder_where_the_entry_belongs_falls_back(fresh: Path, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("isdir")
    name = _name_of(model, tmp_path, monkeypatch)
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(fresh))
    (fresh / name).mkdir(parents=True)
    with pytest.warns(KernelCacheWarning, match=f"holds a folder where the file {name}"):
        y, _ = run_k(model)
    assert y == 3.0 and (fresh / name).is_dir()


def test_a_full_disk_falls_back_to_memory(fresh: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def full(*_args: object, **_kw: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(kcache, "write_atomic", full)
    with pytest.warns(KernelCacheWarning, match="No space left on device"):
        y, _ = run_k(tiny("full"))
    assert y == 3.0
    assert load_kernels(tiny("full")).__file__.startswith("<endoik kernels")


def test_pycache_a_file_changes_nothing(fresh: Path) -> None:
    fresh.mkdir(mode=0o700)
    (fresh / "__pycache__").write_text("not a folder")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        y, kernel = run_k(tiny("pycache-file"))
    assert y == 3.0 and cache_warnings(caught) == []
    assert kernel._cache.cache_path == str(fresh / NUMBA_FOLDER)  # type: ignore[attr-defined]
    assert len(numba_files(fresh, ".nbi")) == 1


def test_numba_folder_a_file_falls_back(fresh: Path) -> None:
    fresh.mkdir(mode=0o700)
    (fresh / NUMBA_FOLDER).write_text("")
    with pytest.warns(KernelCacheWarning, match="which is not a folder"):
        y, kernel = run_k(tiny("numba-file"))
    assert y == 3.0
    assert not kernel._cache.cache_path.startswith(str(fresh))  # type: ignore[attr-defined]


def test_unwritable_cache_falls_back_with_one_warning(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(blocker / "sub"))
    reset(monkeypatch)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert run_k(tiny("blocked-1"))[0] == 3.0
        assert run_k(tiny("blocked-2"))[0] == 3.0
    (text,) = cache_warnings(caught)
    assert "cannot be created" in text and "for this process only" in text
    assert blocker.read_text() == "not a folder"


def test_no_writable_folder_at_all_compiles_in_memory(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(blocker / "sub"))
    monkeypatch.setattr(tempfile, "tempdir", str(blocker / "tmp"))
    reset(monkeypatch)
    with pytest.warns(KernelCacheWarning, match="compiled in memory"):
        y, _ = run_k(tiny("nowhere"))
    assert y == 3.0
    assert load_kernels(tiny("nowhere")).__file__.startswith("<endoik kernels")


# --- corrupt entries are detected and rebuilt ---------------------------------------------
def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: max(1, path.stat().st_size // 3)])


def _flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one byte changed, still a complete pickle stream maybe
    path.write_bytes(bytes(data))


CORRUPTIONS = {
    "source truncated": lambda c: _truncate(entry(c)),
    "source garbage bytes": lambda c: entry(c).write_bytes(b"\xff\xfe\x00garbage" * 50),
    "source edited": lambda c: entry(c).write_text("raise SystemExit(3)\n"),
    "source emptied": lambda c: entry(c).write_text(""),
    "index truncated": lambda c: _truncate(numba_files(c, ".nbi")[0]),
    "index garbage": lambda c: numba_files(c, ".nbi")[0].write_bytes(os.urandom(300)),
    "index emptied": lambda c: numba_files(c, ".nbi")[0].write_bytes(b""),
    "index one byte changed": lambda c: _flip(numba_files(c, ".nbi")[0]),
    "data truncated": lambda c: _truncate(numba_files(c, ".nbc")[0]),
    "data garbage": lambda c: numba_files(c, ".nbc")[0].write_bytes(os.urandom(500)),
    "data emptied": lambda c: numba_files(c, ".nbc")[0].write_bytes(b""),
    "data one byte changed": lambda c: _flip(numba_files(c, ".nbc")[0]),
    "data removed": lambda c: numba_files(c, ".nbc")[0].unlink(),
}


@pytest.mark.parametrize("kind", sorted(CORRUPTIONS))
def test_corrupt_entry_is_detected_and_rebuilt(kind: str, fresh: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    model = tiny("corrupt")
    run_k(model)
    CORRUPTIONS[kind](fresh)
    reset(monkeypatch)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        y, kernel = run_k(model)
    assert y == 3.0 and cache_warnings(caught) == []
    if kind.startswith(("index", "data")):
        assert hits(kernel) == (0, 1)  # the damaged file was not used
    assert len(list(fresh.glob("endoik_kernels_*.py"))) == 1
    assert all(_numba_entry_ok(p) for p in numba_files(fresh, ".nb"))
    reset(monkeypatch)
    assert hits(run_k(model)[1]) == (1, 0)  # healed: the next load hits the cache


# --- separate processes: concurrent compiles, a read-only cache, a shadowing module --------------
SCRIPT = r"""
import json, sys, warnings
warnings.simplefilter("always")
import numpy as np, sympy as sp
import endoik as ek
from endoik.kernels.codegen import load_kernels
q1, u1, c = sp.symbols("q1 u1 c", real=True)
tag = sys.argv[1]
model = ek.Model(q=[q1], u=[u1], x=[], G=[[1]], k=[q1 + c], params={c: 1.0}, name="tiny-" + tag)
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    mod = load_kernels(model)
    y = np.empty(1)
    mod.model_k(np.array([2.0]), np.empty(0), model.param_values, y)
    EXTRA
st = mod.model_k.stats
print("RESULT " + json.dumps({"y": float(y[0]), "file": mod.__file__,
      "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values()),
      "warnings": [f"{w.category.__name__}: {w.message}" for w in caught]}))
"""


def _run(cache: Path, args: str, *, extra: str = "pass", env: dict[str, str] | None = None,
         wait: bool = True, prefix: list[str] | None = None) -> object:
    full = dict(os.environ, ENDOIK_CACHE_DIR=str(cache), **(env or {}))
    proc = subprocess.Popen([*(prefix or []), sys.executable, "-c",
                             SCRIPT.replace("EXTRA", extra), *args.split()], env=full,
                            text=True, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            cwd=str(cache.parent))
    return _result(proc) if wait else proc


def _result(proc: subprocess.Popen[str]) -> tuple[dict, str]:
    out, _ = proc.communicate(timeout=300)
    assert proc.returncode == 0, out[-3000:]
    line = next(s for s in out.splitlines() if s.startswith("RESULT "))
    return json.loads(line[len("RESULT "):]), out


def _permissions_apply() -> list[str]:
    """A command prefix under which file permissions apply: none needed for a normal user;
    for root, ``setpriv`` without capabilities (root otherwise writes anywhere)."""
    if os.getuid() != 0:
        return []
    tool = shutil.which("setpriv")
    if tool is None:
        pytest.skip("running as root without setpriv: a read-only folder cannot be made")
    return [tool, "--bounding-set=-all", "--inh-caps=-all", "--"]


@pytest.mark.slow
def test_separate_processes_concurrent_then_read_only() -> None:
    """Two processes compile the same model at once into a fresh cache folder that also holds
    a planted ``matplotlib.py`` (which they import); then the folder is made read-only and a
    third process loads the kernels from it without compiling, and without any warning."""
    root = Path(tempfile.mkdtemp(prefix="endoik-procs-"))
    try:
        cache = root / "cache"
        cache.mkdir(mode=0o700)
        sentinel = root / "shadowed"
        (cache / "matplotlib.py").write_text(f"open({str(sentinel)!r}, 'w').close()\n")
        env = {"ENDOIK_CACHE_KEY": str(root / "key"), "XDG_CACHE_HOME": str(root / "xdg")}
        procs = [_run(cache, "procs", env=env, extra="import matplotlib.pyplot", wait=False)
                 for _ in range(2)]
        results = [_result(p)[0] for p in procs]  # type: ignore[arg-type]
        assert [r["y"] for r in results] == [3.0, 3.0]
        assert all(r["warnings"] == [] for r in results)
        assert not sentinel.exists()  # the cache folder is not on sys.path
        assert len(list(cache.glob("endoik_kernels_*.py"))) == 1
        assert not list(cache.rglob("*.tmp*"))
        assert all(_numba_entry_ok(p) for p in numba_files(cache, ".nb"))
        for path in [cache, *cache.rglob("*")]:
            path.chmod(0o500 if path.is_dir() else 0o400)
        again, _ = _run(cache, "procs", env=env, prefix=_permissions_apply())
        assert again["y"] == 3.0 and again["warnings"] == []
        assert (again["hits"], again["misses"]) == (1, 0)  # loaded, not recompiled
        assert again["file"].startswith(str(cache))
        assert not (root / "xdg" / "numba").exists()  # Numba wrote only into the cache
    finally:
        for path in [root, *root.rglob("*")]:
            path.chmod(0o700 if path.is_dir() else 0o600)
        shutil.rmtree(root, ignore_errors=True)


def test_read_only_cache_without_the_entry_falls_back(fresh: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    fresh.mkdir(mode=0o700)
    monkeypatch.setattr(kcache, "_writable", lambda _folder: False)
    with pytest.warns(KernelCacheWarning, match="cannot be written and holds no valid entry"):
        y, _ = run_k(tiny("read-only-missing"))
    assert y == 3.0 and list(fresh.iterdir()) == []
