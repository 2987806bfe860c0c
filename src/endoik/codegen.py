"""SymPy -> Numba kernels for a :class:`~endoik.model.Model`, cached on disk by a hash.

The generated module holds scalar functions (with common-subexpression elimination) for
``f = G(q) u``, ``A = df/dq``, ``G``, ``k``, ``C = dk/dq`` and ``D = dk/dx`` (eq. 6): one RK4
stage of the posture and its sensitivity (``model_stage``, which touches only the symbolically
non-zero entries of A and G), and the output with the Jacobian (``model_out``, sparse in C),
followed by the engine of :mod:`endoik.engine`. It is written to the cache folder and imported by
name, so that Numba's own on-disk cache (``cache=True``) makes a second process start in about a
second.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import importlib
import os
import pickle
import pickletools
import re
import shutil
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

from .errors import KernelCacheWarning, ModelError
from .model import Model
from .status import engine_constants

__all__ = ["cache_dir", "kernel_source", "load_kernels"]

_ENGINE = Path(__file__).with_name("engine.py")
_LOADED: dict[str, ModuleType] = {}
_LOCK = threading.Lock()
_WARNED_FALLBACK = False
_FALLBACK: Path | None = None


class _Printer(PythonCodePrinter):
    """Python printer that writes ``math.*`` calls and never falls back to unsupported code."""

    def __init__(self) -> None:
        super().__init__({"fully_qualified_modules": True, "strict": True})

    def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
        # Numba raises ZeroDivisionError for ``0.0 ** -2`` even with error_model="numpy";
        # ``1.0/(x**2)`` gives infinity instead, which the solver reports as non_finite.
        base, ex = expr.as_base_exp()
        if ex.is_Integer and ex < 0 and ex != -1:
            return f"1.0/({self._print(sp.Pow(base, -ex, evaluate=False))})"
        return super()._print_Pow(expr, rational=rational)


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


def _is_zero(e: sp.Expr) -> bool:
    return sp.sympify(e) == 0


def _scalar(name: str, expr: sp.Expr, printer: _Printer, body: list[str]) -> str:
    """Text standing for ``expr``: a number or symbol inline, anything else bound to ``name``."""
    if expr.is_Number or expr.is_Symbol:
        return printer.doprint(expr)
    body.append(f"{name} = {printer.doprint(expr)}")
    return name


def _product(coef: str, factor: str) -> str:
    if coef in ("1", "1.0"):
        return factor
    if coef in ("-1", "-1.0"):
        return f"-{factor}"
    return f"{coef} * {factor}"


def _cse(model: Model, exprs: list[sp.Expr]) -> tuple[list[tuple[sp.Symbol, sp.Expr]],
                                                      list[sp.Expr], list[str]]:
    """CSE of ``exprs`` with the model's symbols renamed: replacements, reduced, unpack lines."""
    mapping, unpack = _renamed(model)
    renamed = [sp.sympify(e).xreplace(mapping) for e in exprs]
    replacements, reduced = sp.cse(renamed, symbols=sp.numbered_symbols("_c"),
                                   optimizations="basic")
    return list(replacements), list(reduced), unpack


def _needed(replacements: list[tuple[sp.Symbol, sp.Expr]], unpack: list[str],
            outputs: list[sp.Expr], printer: _Printer) -> list[str]:
    """Unpack and CSE lines that ``outputs`` depend on, in order (the rest is left out)."""
    need: set[sp.Symbol] = set().union(*(sp.sympify(e).free_symbols for e in outputs)) \
        if outputs else set()
    keep: list[tuple[sp.Symbol, sp.Expr]] = []
    for sym, expr in reversed(replacements):
        if sym in need:
            keep.append((sym, expr))
            need |= expr.free_symbols
    names = {str(sym) for sym in need}
    body = [line for line in unpack if line.split(" = ")[0] in names]
    return body + [f"{sym} = {printer.doprint(expr)}" for sym, expr in reversed(keep)]


#: Bytes of the four sensitivity buffers (S, dY, dk, accS) of one column block, meant to stay
#: in the L1 cache (32-48 KB here) together with what the stage reads.
BLOCK_BYTES = 16384
#: The buffers are split into blocks only above this size: measured here, blocks cost more
#: than they save until the buffers reach about twice the L1 cache.
BLOCK_ABOVE = 65536


def block_columns(n: int, mb: int) -> int:
    """Sensitivity columns integrated together: all ``mb`` while the four (n, mb) buffers take
    at most :data:`BLOCK_ABOVE` bytes, else blocks of a multiple of 8 columns whose buffers
    take at most :data:`BLOCK_BYTES` (at least 8 columns)."""
    if n == 0 or 32 * n * mb <= BLOCK_ABOVE:
        return max(mb, 1)
    return max(8, BLOCK_BYTES // (32 * n) // 8 * 8)


def stage_functions(model: Model, b: int | None = None) -> str:
    """Source of ``model_stage`` and ``model_f``: one RK4 stage of eq. (6) using only the
    symbolically non-zero entries of ``A`` and ``G``.

    ``model_stage(q, dq, u, tab, k, b, prm, kq, dk, c0, c1)``: ``kq = G(q) u`` (n,) and columns
    ``c0:c1`` of ``dk = A(q, u) dq + G(q) P(t)`` (n, m b), with ``dq`` (n, m b) the sensitivity
    at the stage and ``tab[k]`` (b,) the tabulated basis values at the stage time. With ``b``
    given, the basis size is a literal of the generated code (``b`` is then ignored at run
    time), so that Numba unrolls and vectorises the column loops. ``model_f(q, u, prm, kq)``
    writes ``kq`` alone, from the same common subexpressions, so that both give bit-identical
    postures.
    """
    n, m = model.n, model.m
    f, A, G = model.f, model.A, model.G
    a_nz = [(a, c) for a in range(n) for c in range(n) if not _is_zero(A[a, c])]
    g_nz = [(a, i) for a in range(n) for i in range(m) if not _is_zero(G[a, i])]
    exprs = [f[a, 0] for a in range(n)] + [A[a, c] for a, c in a_nz] + [G[a, i] for a, i in g_nz]
    replacements, reduced, unpack = _cse(model, exprs)
    printer = _Printer()
    kq = [f"kq[{a}] = {printer.doprint(reduced[a])}" for a in range(n)]
    f_body = _needed(replacements, unpack, reduced[:n], printer) + kq
    body = _needed(replacements, unpack, reduced, printer) + kq
    a_txt = {ac: _scalar(f"_A{ac[0]}_{ac[1]}", reduced[n + k], printer, body)
             for k, ac in enumerate(a_nz)}
    g_txt = {ai: _scalar(f"_G{ai[0]}_{ai[1]}", reduced[n + len(a_nz) + k], printer, body)
             for k, ai in enumerate(g_nz)}
    bb = "b" if b is None else str(b)
    if n:
        body.append("for col in range(c0, c1):")
        for a in range(n):
            terms = [_product(a_txt[(a, c)], f"dq[{c}, col]") for c in range(n) if (a, c) in a_txt]
            body.append(f"    dk[{a}, col] = {' + '.join(terms) if terms else '0.0'}")
        for i in sorted({i for _a, i in g_nz}):
            # columns i b .. (i + 1) b - 1 of control i, within the block c0:c1
            lo = "c0" if i == 0 else f"max(c0, {i} * {bb})"
            hi = f"min(c1, {bb})" if i == 0 else f"min(c1, {i + 1} * {bb})"
            body.append(f"for col in range({lo}, {hi}):")
            body.append("    pj = tab[k, col]" if i == 0 else f"    pj = tab[k, col - {i} * {bb}]")
            for a, ii in g_nz:
                if ii == i:
                    body.append(f"    dk[{a}, col] += {_product(g_txt[(a, i)], 'pj')}")
    doc = (f"One RK4 stage of eq. (6), sparse: kq = G(q) u (n,), dk[:, c0:c1] = (A dq + G P(t))"
           f"[:, c0:c1] (n, m b); n={n}, m={m}, b={bb}; {len(a_nz)} non-zero entries of A, "
           f"{len(g_nz)} of G.")
    return (_emit("model_stage", "q, dq, u, tab, k, b, prm, kq, dk, c0, c1", doc, body) + "\n"
            + _emit("model_f", "q, u, prm, kq", f"kq = G(q) u (n,); n={n}.", f_body))


def output_functions(model: Model, b: int | None = None) -> str:
    """Source of ``model_out`` and ``model_k``: ``y = k(q(T), x)`` and the Jacobian (5)
    ``J = [C(T) S(T), D(T)]`` using only the non-zero entries of ``C``.

    ``model_out(q, x, S, prm, mb, y, J)`` with ``S`` (n, m b) the sensitivity at T writes ``y``
    (r,) and ``J`` (r, m b + p) (``mb`` a literal when ``b`` is given); ``model_k(q, x, prm, y)``
    writes ``y`` alone, bit-identical.
    """
    n, p, r = model.n, model.p, model.r
    k, C, D = model.k, model.C, model.D
    c_nz = [(i, a) for i in range(r) for a in range(n) if not _is_zero(C[i, a])]
    exprs = [k[i, 0] for i in range(r)] + [C[i, a] for i, a in c_nz] + \
        [D[i, j] for i in range(r) for j in range(p)]
    replacements, reduced, unpack = _cse(model, exprs)
    printer = _Printer()
    ys = [f"y[{i}] = {printer.doprint(reduced[i])}" for i in range(r)]
    k_body = _needed(replacements, unpack, reduced[:r], printer) + ys
    body = _needed(replacements, unpack, reduced, printer) + ys
    c_txt = {ia: _scalar(f"_C{ia[0]}_{ia[1]}", reduced[r + kk], printer, body)
             for kk, ia in enumerate(c_nz)}
    mb = "mb" if b is None else str(model.m * b)
    off = r + len(c_nz)
    for i in range(r):
        for j in range(p):
            col = str(int(mb) + j) if b is not None else f"mb + {j}"
            body.append(f"J[{i}, {col}] = {printer.doprint(reduced[off + i * p + j])}")
    if n:
        body.append(f"for col in range({mb}):")
        for i in range(r):
            terms = [_product(c_txt[(i, a)], f"S[{a}, col]") for a in range(n) if (i, a) in c_txt]
            body.append(f"    J[{i}, col] = {' + '.join(terms) if terms else '0.0'}")
    doc = (f"y = k(q, x) (r,) and J = [C S, D] (r, m b + p), eq. (5), sparse in C; r={r}, "
           f"n={n}, p={p}, m b={mb}; {len(c_nz)} non-zero entries of C.")
    return (_emit("model_out", "q, x, S, prm, mb, y, J", doc, body) + "\n"
            + _emit("model_k", "q, x, prm, y", f"y = k(q, x) (r,); r={r}.", k_body))


def _emit(name: str, args: str, doc: str, body: list[str]) -> str:
    text = ["@njit(cache=True, inline='always')", f"def {name}({args}):", f'    """{doc}"""']
    text += ["    " + line for line in (body or ["pass"])]
    return "\n".join(text) + "\n"


def sizes_source(model: Model, b: int | None) -> str:
    """Module constants of the sizes the engine is specialised on (``-1``: known only at run
    time): ``_N, _M, _P, _R`` of the model, ``_B`` basis functions per control, ``_BLK``
    sensitivity columns per block (:func:`block_columns`)."""
    n, m, p, r = model.n, model.m, model.p, model.r
    blk = block_columns(n, m * b) if b is not None else -1
    return (f"_N = {n}\n_M = {m}\n_P = {p}\n_R = {r}\n_B = {-1 if b is None else b}\n"
            f"_BLK = {blk}\n")


def kernel_source(model: Model, b: int | None = None) -> str:
    """Full source of the kernel module for ``model`` (sizes, model functions, then the
    engine); with ``b`` (basis functions per control) every size is a literal of the code."""
    n, m, p, r = model.n, model.m, model.p, model.r
    parts = [
        f"# endoik kernels for model {model.name!r}: n={n} m={m} p={p} r={r} "
        f"b={'any' if b is None else b}",
        f"# parameters (prm order): {[str(s) for s in model.param_symbols]}",
        "import math",
        "",
        "import numpy as np",
        "from numba import njit, prange",
        "",
        sizes_source(model, b),
        stage_functions(model, b),
        output_functions(model, b),
        "",
        engine_constants(),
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


def _numpy_errors(source: str) -> str:
    """Kernels follow IEEE arithmetic (``error_model="numpy"``): a division by zero in a model
    gives infinity or NaN, which ends a solve with status ``non_finite``, instead of raising
    ``ZeroDivisionError`` from inside compiled code."""
    return re.sub(r"@njit\((?![^)]*error_model)", '@njit(error_model="numpy", ', source)


def _writable(folder: Path) -> bool:
    """Whether files can be created in ``folder`` (made if missing)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}-{threading.get_ident()}"
        probe.write_text("")
        probe.unlink()
        return True
    except OSError:
        return False


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: readers in other
    processes see the old file or the new one, never a part."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _complete_pickle(data: bytes) -> bool:
    """Whether ``data`` is one whole pickle stream, checked opcode by opcode without
    unpickling anything (unpickling a Numba data file would import the kernel module)."""
    try:
        last = None
        for op, _arg, pos in pickletools.genops(data):
            last = (op.name, pos)
        return last is not None and last[0] == "STOP" and last[1] == len(data) - 1
    except Exception:
        return False


def _numba_entry_ok(index: Path) -> bool:
    """Whether a Numba cache index (``.nbi``) and the data files (``.nbc``) it names can be
    read back the way Numba reads them (a truncated or garbled file makes Numba raise)."""
    try:
        with open(index, "rb") as fh:
            version = pickle.load(fh)
            data = fh.read()
        if version != numba.__version__:
            return True  # Numba ignores another version's index and overwrites it
        _stamp, overloads = pickle.loads(data)
        for data_name in dict(overloads).values():
            path = index.parent / str(data_name)
            if path.exists() and not _complete_pickle(path.read_bytes()):
                return False
        return True
    except Exception:
        return False


def _purge_numba(folder: Path, name: str, *, everything: bool = False) -> int:
    """Remove unreadable Numba cache files of module ``name`` (all of them with
    ``everything``); returns how many index files were removed."""
    cache = folder / "__pycache__"
    removed = 0
    if not cache.is_dir():
        return 0
    for index in sorted(cache.glob(f"{name}.*.nbi")):
        if everything or not _numba_entry_ok(index):
            prefix = index.name[: -len(".nbi")]
            for stale in cache.glob(f"{prefix}.*"):
                with contextlib.suppress(OSError):
                    stale.unlink()
            removed += 1
    if everything:
        for stale in cache.glob(f"{name}.*"):
            with contextlib.suppress(OSError):
                stale.unlink()
    return removed


def _import(folder: Path, name: str) -> ModuleType:
    """Import the generated module ``name`` from ``folder`` by its name (so that Numba's
    on-disk cache works across processes)."""
    if str(folder) not in sys.path:
        sys.path.insert(0, str(folder))
    importlib.invalidate_caches()
    return importlib.import_module(name)


def _in_memory(name: str, source: str) -> ModuleType:
    """The kernel module compiled from ``source`` without any file (Numba's cache off)."""
    module = ModuleType(name)
    module.__file__ = f"<endoik kernels {name}>"
    sys.modules[name] = module
    code = compile(source.replace("cache=True", "cache=False"), module.__file__, "exec")
    exec(code, module.__dict__)  # our own generated source, not user text
    return module


def _fallback_folder() -> Path | None:
    """A private temporary folder for this process's kernels, or None if none can be made."""
    global _FALLBACK
    if _FALLBACK is None:
        try:
            _FALLBACK = Path(tempfile.mkdtemp(prefix=f"endoik-{os.getpid()}-"))
            atexit.register(shutil.rmtree, _FALLBACK, ignore_errors=True)
        except OSError:
            return None
    return _FALLBACK


def _warn_once(text: str) -> None:
    global _WARNED_FALLBACK
    if not _WARNED_FALLBACK:
        _WARNED_FALLBACK = True
        warnings.warn(text, KernelCacheWarning, stacklevel=4)


def load_kernels(model: Model, b: int | None = None) -> ModuleType:
    """Compiled kernel module for ``model`` specialised on ``b`` basis functions per control
    (any ``b`` when None), generated and written to the cache on first use.

    A cache entry whose text does not match what would be generated (truncated, edited) is
    rewritten; unreadable Numba cache files (``__pycache__/*.nbi``, ``*.nbc``) are removed so
    that Numba compiles afresh; an entry that still fails to import is rebuilt once from
    scratch. Files are replaced atomically, so processes compiling the same model at once all
    succeed. An unwritable cache folder falls back to a private temporary folder (or, failing
    that, to compiling in memory) with one :class:`~endoik.errors.KernelCacheWarning` per
    process.
    """
    try:
        source = kernel_source(model, b)
    except Exception as exc:  # SymPy cannot print some expression as plain Python
        raise ModelError(f"model {model.name!r}: cannot generate kernels "
                         f"({type(exc).__name__}: {exc})") from exc
    source = _numpy_errors(source)
    digest = hashlib.sha256((source + numba.__version__ + sys.version).encode()).hexdigest()[:16]
    name = f"endoik_kernels_{digest}"
    with _LOCK:
        if name in _LOADED:
            return _LOADED[name]
        folder: Path | None = cache_dir()
        if not _writable(folder):
            bad = folder
            folder = _fallback_folder()
            where = f"go to {folder} for this process only" if folder else "are compiled in memory"
            _warn_once(f"kernel cache folder {bad} is not writable; compiled kernels {where} "
                       "(set ENDOIK_CACHE_DIR to a writable folder)")
        if folder is None:
            module = _in_memory(name, source)
        else:
            module = _load_entry(folder, name, source)
        _LOADED[name] = module
        return module


def _load_entry(folder: Path, name: str, source: str) -> ModuleType:
    """Check, (re)write and import the cache entry ``name`` in ``folder``."""
    path = folder / f"{name}.py"
    try:
        current = path.read_text() if path.exists() else None
    except (OSError, UnicodeDecodeError):
        current = None
    if current != source:
        _write_atomic(path, source)  # Numba then sees a new source stamp and recompiles
    _purge_numba(folder, name)
    try:
        return _import(folder, name)
    except Exception:
        # a corrupt byte-code file or similar: rebuild the entry once from scratch
        sys.modules.pop(name, None)
        _purge_numba(folder, name, everything=True)
        _write_atomic(path, source)
        return _import(folder, name)


def kernel_info(model: Model) -> dict[str, Any]:
    """Where the kernels of ``model`` live: module name and path."""
    module = load_kernels(model)
    return {"module": module.__name__, "path": module.__file__}
