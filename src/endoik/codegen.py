"""SymPy -> Numba kernels for a :class:`~endoik.model.Model`, cached on disk by a hash.

The generated module holds scalar functions (with common-subexpression elimination) for
``f = G(q) u``, ``A = df/dq``, ``G``, ``k``, ``C = dk/dq`` and ``D = dk/dx`` (eq. 6), followed by
the engine of :mod:`endoik.engine`. It is written to the cache folder and imported by name, so
that Numba's own on-disk cache (``cache=True``) makes a second process start in about a second.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numba
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

from .model import Model

__all__ = ["cache_dir", "kernel_source", "load_kernels"]

_ENGINE = Path(__file__).with_name("engine.py")
_LOADED: dict[str, ModuleType] = {}
_LOCK = threading.Lock()
_WARNED_FALLBACK = False


class _Printer(PythonCodePrinter):
    """Python printer that writes ``math.*`` calls and never falls back to unsupported code."""

    def __init__(self) -> None:
        super().__init__({"fully_qualified_modules": True, "strict": True})


def _renamed(model: Model) -> tuple[dict[sp.Symbol, sp.Symbol], list[str]]:
    """Safe local names for every symbol, and the lines that unpack them from arrays."""
    mapping: dict[sp.Symbol, sp.Symbol] = {}
    lines: list[str] = []
    for prefix, array, syms in (("q", "q", model.q), ("u", "u", model.u), ("x", "x", model.x),
                                ("p", "prm", model.param_symbols)):
        for i, s in enumerate(syms):
            local = sp.Symbol(f"_{prefix}{i}", real=True)
            mapping[s] = local
            lines.append(f"{local} = {array}[{i}]")
    return mapping, lines


def _function(name: str, args: str, doc: str, model: Model,
              outputs: list[tuple[str, sp.Matrix]]) -> str:
    mapping, unpack = _renamed(model)
    exprs: list[sp.Expr] = []
    slots: list[str] = []
    for array, mat in outputs:
        rows, cols = mat.shape
        for i in range(rows):
            for j in range(cols):
                exprs.append(sp.sympify(mat[i, j]).xreplace(mapping))
                slots.append(f"{array}[{i}]" if array in ("f", "y") else f"{array}[{i}, {j}]")
    used = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    replacements, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("_c"), optimizations="basic")
    printer = _Printer()
    names = {str(s) for s in used}
    body = [line for line in unpack if line.split(" = ")[0] in names]
    body += [f"{sym} = {printer.doprint(expr)}" for sym, expr in replacements]
    body += [f"{slot} = {printer.doprint(expr)}" for slot, expr in zip(slots, reduced, strict=True)]
    if not body:
        body = ["pass"]
    text = ["@njit(cache=True)", f"def {name}({args}):", f'    """{doc}"""']
    text += ["    " + line for line in body]
    return "\n".join(text) + "\n"


def kernel_source(model: Model) -> str:
    """Full source of the kernel module for ``model`` (model functions, then the engine)."""
    G, f, A = model.G, model.f, model.A
    k, C, D = model.k, model.C, model.D
    n, m, p, r = model.n, model.m, model.p, model.r
    parts = [
        f"# endoik kernels for model {model.name!r}: n={n} m={m} p={p} r={r}",
        f"# parameters (prm order): {[str(s) for s in model.param_symbols]}",
        "import math",
        "",
        "import numpy as np",
        "from numba import njit, prange",
        "",
        _function("model_fAG", "q, u, prm, f, A, G",
                  f"f = G(q) u (n,), A = df/dq (n, n), G (n, m); n={n}, m={m}.", model,
                  [("f", f), ("A", A), ("G", G)]),
        _function("model_f", "q, u, prm, f", f"f = G(q) u (n,); n={n}.", model, [("f", f)]),
        _function("model_kCD", "q, x, prm, y, C, D",
                  f"y = k(q, x) (r,), C = dk/dq (r, n), D = dk/dx (r, p); r={r}, p={p}.", model,
                  [("y", k), ("C", C), ("D", D)]),
        _function("model_k", "q, x, prm, y", f"y = k(q, x) (r,); r={r}.", model, [("y", k)]),
        "",
        _ENGINE.read_text(),
    ]
    return "\n".join(parts)


def cache_dir() -> Path:
    """Kernel cache folder: ``$ENDOIK_CACHE_DIR``, else ``$XDG_CACHE_HOME/endoik``, else
    ``~/.cache/endoik``."""
    env = os.environ.get("ENDOIK_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "endoik"


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}-{threading.get_ident()}"
        probe.write_text("")
        probe.unlink()
        return True
    except OSError:
        return False


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _import(folder: Path, name: str) -> ModuleType:
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    importlib.invalidate_caches()
    return importlib.import_module(name)


def load_kernels(model: Model) -> ModuleType:
    """Compiled kernel module for ``model``, generated and written to the cache on first use.

    A cache entry whose text does not match what would be generated is rewritten; an
    unwritable cache folder falls back to a private temporary folder with one warning.
    """
    global _WARNED_FALLBACK
    source = kernel_source(model)
    digest = hashlib.sha256((source + numba.__version__ + sys.version).encode()).hexdigest()[:16]
    name = f"endoik_kernels_{digest}"
    with _LOCK:
        if name in _LOADED:
            return _LOADED[name]
        folder = cache_dir()
        if not _writable(folder):
            fallback = Path(tempfile.gettempdir()) / f"endoik-{os.getuid()}-{os.getpid()}"
            if not _WARNED_FALLBACK:
                warnings.warn(f"kernel cache folder {folder} is not writable; compiled kernels "
                              f"go to {fallback} for this process only", stacklevel=2)
                _WARNED_FALLBACK = True
            folder = fallback
            folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{name}.py"
        try:
            current = path.read_text() if path.exists() else None
        except (OSError, UnicodeDecodeError):
            current = None
        if current != source:
            _write_atomic(path, source)
        module = _import(folder, name)
        _LOADED[name] = module
        return module


def kernel_info(model: Model) -> dict[str, Any]:
    """Where the kernels of ``model`` live: module name and path."""
    module = load_kernels(model)
    return {"module": module.__name__, "path": module.__file__}
