"""SymPy -> Numba kernels for a :class:`~endoik.problem.model.Model`, cached on disk by a hash.

The generated module holds scalar functions (with common-subexpression elimination) for
``f = G(q) u``, ``A = df/dq``, ``G``, ``k``, ``C = dk/dq`` and ``D = dk/dx`` (eq. 6): one RK4
stage of the posture and its sensitivity (``model_stage``, which touches only the symbolically
non-zero entries of A and G), and the output with the Jacobian (``model_out``, sparse in C),
followed by the engine of :mod:`endoik.kernels.engine`. It is written to the cache folder, so that
Numba's own on-disk cache (``cache=True``) makes a second process start in about a second.

The cache's trust model (see ``docs/reliability.md``):

- The cache folder (:func:`cache_dir`) is used only if it is a folder owned by this user and
  not writable by others; otherwise it is ignored with one
  :class:`~endoik.errors.KernelCacheWarning` and kernels go to a private temporary folder.
  endoik creates its folders 0700 and its files 0600.
- A generated module is never imported through ``sys.path`` (nothing in the cache folder can
  shadow another module) and never from byte code: its file is compared with the source
  generated now (or, on a warm start, with the SHA-256 of a signed index record), rewritten if
  it differs, and the text itself is compiled and run.
- A process that has generated an entry signs an index record of it (``endoik_index_*.sig``):
  the key of everything the text depends on (:func:`index_key`: the model's
  :attr:`~endoik.problem.model.Model.structure_digest` and name, ``b``, ``ENDOIK_SPECIALISE``, a
  digest of the template files and the SymPy, Numba and Python versions), the module's name
  and the SHA-256 of its text. A later process with the same key runs the entry's text
  without generating it again only if the record's HMAC verifies, its key is the key asked
  for and the text read has that SHA-256; anything else (no record, a tampered or unreadable
  one, a text edited since) is ignored: the source is generated, and entry and record are
  rewritten. Other signed records (:func:`read_record`) follow the same rules.
- Numba's cache files for endoik's modules live in ``numba/`` inside the cache folder (never
  under ``~/.cache/numba`` or ``NUMBA_CACHE_DIR``) and carry an HMAC-SHA256 written by endoik
  with a per-user key (:func:`key_file`, created 0600). A file whose HMAC does not verify is
  treated as absent (compiled afresh and overwritten) *before* anything in it is unpickled.
- A cache that cannot be written (read-only, full, a folder where an entry file belongs) is
  still read when it holds valid entries; otherwise kernels go to a private temporary folder,
  or are compiled in memory, with one :class:`~endoik.errors.KernelCacheWarning`.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import functools
import hashlib
import hmac
import importlib.metadata
import io
import json
import os
import pickle
import re
import shutil
import stat
import sys
import tempfile
import threading
import warnings
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numba

from endoik import _validate
from endoik._io import read_regular, write_atomic
from endoik.errors import KernelCacheWarning, ModelError
from endoik.expressions import check_tree
from endoik.kernels.codes import engine_constants
from endoik.kernels.inline import expand

#: Most bytes of one file read from the kernel cache (a kernel module, a signed record, a
#: Numba index or data file); larger files, and files that are not regular, count as absent.
CACHE_FILE_LIMIT = 256 << 20

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["cache_dir", "index_key", "kernel_source", "key_file", "load_kernels", "read_record",
           "record_stem", "template_digest", "write_record"]

_ENGINE = Path(__file__).with_name("engine.py")
_TASKS = Path(__file__).with_name("task_engine.py")
#: Files whose text the generated source depends on beyond the model's expressions: this
#: module (the printer, CSE, the layout), the engine templates, the model (which derives
#: ``f``, ``A``, ``C``, ``D``) and the inliner (which writes the helpers into their callers);
#: the status and inverse codes enter through their text.
_TEMPLATES = (Path(__file__), _ENGINE, _TASKS,
              Path(__file__).parent.parent / "problem" / "model.py",
              Path(__file__).with_name("inline.py"))
_TEMPLATE_DIGEST: str | None = None
_RECORD = re.compile(r"^endoik_[a-z]+_[0-9a-f]{32}$")
_LOADED: dict[str, ModuleType] = {}
_BY_MODEL: dict[tuple[str, str, int | None, int, int, bool], ModuleType] = {}
_LOCK = threading.RLock()
_WARNED_FALLBACK = False
_FALLBACK: Path | None = None
#: Subfolder of the cache folder holding Numba's (signed) cache files.
NUMBA_FOLDER = "numba"
_MAGIC = b"endoik-hmac-sha256\n"
_ENTRY = re.compile(r"^endoik_kernels_[0-9a-f]{16}\.py$")
#: Folders whose generated modules endoik loads (the cache folder, the private fallback).
_ROOTS: set[str] = set()
_READ_ONLY: set[str] = set()


@functools.cache
def _printer_class() -> type:
    """The Python printer that writes ``math.*`` calls and never falls back to unsupported
    code (a subclass of SymPy's, made when kernels are first generated)."""
    from sympy.printing.pycode import PythonCodePrinter

    class _Printer(PythonCodePrinter):  # type: ignore[misc]
        def __init__(self) -> None:
            super().__init__({"fully_qualified_modules": True, "strict": True})

        def _print_Pow(self, expr: sp.Pow, rational: bool = False) -> str:
            # Numba raises ZeroDivisionError for ``0.0 ** -2`` even with error_model="numpy";
            # ``1.0/(x**2)`` gives infinity instead, which the solver reports as non_finite.
            base, ex = expr.as_base_exp()
            if ex.is_Integer and ex < 0 and ex != -1:
                return f"1.0/({self._print(sp.Pow(base, -ex, evaluate=False))})"
            return str(super()._print_Pow(expr, rational=rational))

    return _Printer


def _printer() -> Any:
    """A new printer of :func:`_printer_class`."""
    return _printer_class()()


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


def _scalar(name: str, expr: sp.Expr, printer: Any, body: list[str]) -> str:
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
            outputs: list[sp.Expr], printer: Any) -> list[str]:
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


#: The four sensitivity buffers (S, dY, dk, accS) are split into column blocks only above this
#: many bytes. Measured here (unicycle + 2R, Fourier bases, 200 steps): with the buffers
#: allocated at their literal shape, one block of up to 2046 columns (196 KB, in the L2 cache)
#: costs 4.0-4.3 ns per column and step, while blocks of 168 columns cost 4.9 ns at 1022
#: columns and 7.1 ns at 2046 (each block repeats the pass over the grid).
BLOCK_ABOVE = 1 << 20
#: Bytes of the four buffers of one block when they are split (well inside the L2 cache).
BLOCK_BYTES = 1 << 18


def block_columns(n: int, mb: int) -> int:
    """Sensitivity columns integrated together: all ``mb`` while the four (n, mb) buffers take
    at most :data:`BLOCK_ABOVE` bytes, else blocks of a multiple of 8 columns whose buffers
    take at most :data:`BLOCK_BYTES` (at least 8 columns)."""
    if n == 0 or 32 * n * mb <= BLOCK_ABOVE:
        return max(mb, 1)
    return max(8, BLOCK_BYTES // (32 * n) // 8 * 8)


def stage_functions(model: Model, b: int | None = None) -> str:
    """Source of ``model_stage``, ``model_f`` and ``model_dq``: one RK4 stage of eq. (6) using
    only the symbolically non-zero entries of ``A`` and ``G``.

    ``model_stage(q, dq, u, tab, k, b, prm, dk, c0, c1)`` returns ``G(q) u`` as a tuple of n
    floats and writes into ``dk`` the columns ``c0:c1`` of ``A(q, u) dq + G(q) P(t)`` (of the
    n x m b sensitivity), with ``q`` the posture (a tuple or an array), ``dq`` the sensitivity
    at the stage and ``tab[k]`` (b,) the tabulated basis values at the stage time; ``dq`` and
    ``dk`` hold only the block's columns (column ``c0 + j`` at ``j``). With ``b`` given, the
    basis size is a literal of the generated code (``b`` is then ignored at run time), so that
    Numba unrolls and vectorises the column loops. ``model_f(q, u, prm)`` returns ``G(q) u``
    alone, from the same common subexpressions, so that both give bit-identical postures. The
    posture travels as a tuple so that it stays in registers (an array would be re-read after
    every store to the sensitivity buffers, which might alias it). ``model_dq(dY, S, dk, w,
    ncol)`` writes the next stage's ``dq = S + w dk`` only on the rows that ``model_stage``
    reads, the columns of ``A`` with a non-zero entry: a platform's ``G(q)`` depends on few of
    its states (the unicycle's on its heading alone), and the other rows are never read.
    """
    n, m = model.n, model.m
    f, A, G = model.f, model.A, model.G
    a_nz = [(a, c) for a in range(n) for c in range(n) if not _is_zero(A[a, c])]
    g_nz = [(a, i) for a in range(n) for i in range(m) if not _is_zero(G[a, i])]
    exprs = [f[a, 0] for a in range(n)] + [A[a, c] for a, c in a_nz] + [G[a, i] for a, i in g_nz]
    replacements, reduced, unpack = _cse(model, exprs)
    printer = _printer()
    ret = "return " + _tuple([printer.doprint(reduced[a]) for a in range(n)])
    f_body = [*_needed(replacements, unpack, reduced[:n], printer), ret]
    body = _needed(replacements, unpack, reduced, printer)
    a_txt = {ac: _scalar(f"_A{ac[0]}_{ac[1]}", reduced[n + k], printer, body)
             for k, ac in enumerate(a_nz)}
    g_txt = {ai: _scalar(f"_G{ai[0]}_{ai[1]}", reduced[n + len(a_nz) + k], printer, body)
             for k, ai in enumerate(g_nz)}
    bb = "b" if b is None else str(b)
    if n:
        body.append("for j in range(c1 - c0):")
        for a in range(n):
            terms = [_product(a_txt[(a, c)], f"dq[{c}, j]") for c in range(n) if (a, c) in a_txt]
            body.append(f"    dk[{a}, j] = {' + '.join(terms) if terms else '0.0'}")
        for i in sorted({i for _a, i in g_nz}):
            # columns i b .. (i + 1) b - 1 of control i, within the block c0:c1
            # _max and _min of the engine (Numba's arithmetic of max and min); with b known,
            # the bounds are literals, and both calls are written out (see endoik.kernels.inline)
            first, last = (f"{i * b}", f"{(i + 1) * b}") if b is not None else (
                f"{i} * b", f"{i + 1} * b")
            lo = "c0" if i == 0 else f"_max(c0, {first})"
            hi = f"_min(c1, {last})"
            body.append(f"for col in range({lo}, {hi}):")
            body.append("    pj = tab[k, col]" if i == 0 else f"    pj = tab[k, col - {i} * {bb}]")
            for a, ii in g_nz:
                if ii == i:
                    body.append(f"    dk[{a}, col - c0] += {_product(g_txt[(a, i)], 'pj')}")
    body.append(ret)
    doc = (f"One RK4 stage of eq. (6), sparse: returns G(q) u (n-tuple), dk = (A dq + G P(t))"
           f"[:, c0:c1] (n, c1 - c0, the block's columns); n={n}, m={m}, b={bb}; {len(a_nz)} "
           f"non-zero entries of A, {len(g_nz)} of G.")
    # the rows of dq that model_stage reads: the columns of A with a non-zero entry
    rows = sorted({c for _a, c in a_nz})
    dq_body = ["for j in range(ncol):", *(f"    dY[{c}, j] = S[{c}, j] + w * dk[{c}, j]"
                                          for c in rows)] if rows else []
    dq_doc = (f"The next stage's sensitivity dY = S + w dk (ncol columns) on the rows that "
              f"model_stage reads, those of A's non-zero columns: {len(rows)} of n={n} "
              f"({', '.join(map(str, rows)) or 'none'}); the other rows are never read.")
    return (_emit("model_stage", "q, dq, u, tab, k, b, prm, dk, c0, c1", doc, body) + "\n"
            + _emit("model_f", "q, u, prm", f"G(q) u (n-tuple); n={n}.", f_body) + "\n"
            + _emit("model_dq", "dY, S, dk, w, ncol", dq_doc, dq_body) + "\n"
            + posture_functions(n))


def _tuple(items: list[str]) -> str:
    """A tuple display of ``items`` (``()`` when empty, ``(a,)`` for one)."""
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


def posture_functions(n: int) -> str:
    """Source of the posture's tuple arithmetic for ``n`` states: ``_vec_axpy(x, a, y)`` is
    ``x + a y``, ``_vec_load(v)`` the tuple of ``v[:n]`` and ``_vec_store(t, v)`` writes ``t``
    into ``v[:n]`` (each entry's arithmetic is that of the array loop it replaces)."""
    axpy = _tuple([f"x[{i}] + a * y[{i}]" for i in range(n)])
    load = _tuple([f"v[{i}]" for i in range(n)])
    store = [f"v[{i}] = t[{i}]" for i in range(n)]
    return (_emit("_vec_axpy", "x, a, y", f"x + a y for n-tuples; n={n}.", [f"return {axpy}"])
            + "\n" + _emit("_vec_load", "v", "The tuple of v[:n].", [f"return {load}"]) + "\n"
            + _emit("_vec_store", "t, v", "v[:n] = t.", store))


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
    printer = _printer()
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
    sensitivity columns per block (:func:`block_columns`), and the block sizes of
    :func:`block_columns` for a module that learns the basis size only at run time."""
    n, m, p, r = model.n, model.m, model.p, model.r
    blk = block_columns(n, m * b) if b is not None else -1
    return (f"_N = {n}\n_M = {m}\n_P = {p}\n_R = {r}\n_B = {-1 if b is None else b}\n"
            f"_BLK = {blk}\n_BLOCK_ABOVE = {BLOCK_ABOVE}\n_BLOCK_BYTES = {BLOCK_BYTES}\n")


def slp_vectorised() -> bool:
    """Whether the kernels compile with LLVM's SLP vectorizer (see
    :func:`endoik.kernels.adapter.vectorised`): yes, unless ``NUMBA_SLP_VECTORIZE`` says
    otherwise."""
    value = os.environ.get("NUMBA_SLP_VECTORIZE")
    if value is None:
        return True
    try:
        return int(value) != 0
    except ValueError:
        return bool(numba.config.SLP_VECTORIZE)  # type: ignore[attr-defined]


def kernel_source(model: Model, b: int | None = None) -> str:
    """Full source of the kernel module for ``model`` (sizes, model functions, then the
    engine); with ``b`` (basis functions per control) every size is a literal of the code.
    The small helpers are written into their callers (:func:`endoik.kernels.inline.expand`)."""
    n, m, p, r = model.n, model.m, model.p, model.r
    header = (f"# endoik kernels for model {model.name!r}: n={n} m={m} p={p} r={r} "
              f"b={'any' if b is None else b}\n"
              f"# parameters (prm order): {[str(s) for s in model.param_symbols]}\n"
              f"# LLVM's SLP vectorizer: {'on' if slp_vectorised() else 'off'} (see "
              "endoik.kernels.adapter.vectorised)\n")
    parts = [
        "import math",
        "",
        "import numpy as np",
        "from numba import njit",
        "",
        sizes_source(model, b),
        stage_functions(model, b),
        output_functions(model, b),
        "",
        engine_constants(),
        _TASKS.read_text(),
        engine_source(),
    ]
    return header + expand("\n".join(parts))


#: Entry points of the engine written twice: without a task (``use_task = False``) and, under
#: the name with ``_task``, with one (see the docstring of :mod:`endoik.kernels.engine`).
_TASK_VARIANTS = ("solve_loop", "recheck")


def engine_source() -> str:
    """The engine template with the task variants of :data:`_TASK_VARIANTS` appended: each the
    text of its function with ``use_task = True`` (Python drops the dead branch when it
    compiles the text, so nothing of the other variant is typed or compiled)."""
    text = _ENGINE.read_text()
    extra = []
    for name in _TASK_VARIANTS:
        start = text.rindex("\n@njit(", 0, text.index(f"\ndef {name}(")) + 1
        end = text.index("\n\n\n@njit", start)
        body = text[start:end]
        marker = "    use_task = False  #"
        if body.count(marker) != 1:
            raise ModelError(f"engine template: {name} must set use_task once")
        extra.append(body.replace(f"def {name}(", f"def {name}_task(", 1)
                     .replace(marker, "    use_task = True  #", 1))
    return text + "\n\n" + "\n\n\n".join(extra) + "\n"


def cache_dir() -> Path:
    """Kernel cache folder: ``$ENDOIK_CACHE_DIR``, else ``$XDG_CACHE_HOME/endoik``, else
    ``~/.cache/endoik``."""
    env = os.environ.get("ENDOIK_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "endoik"


def key_file() -> Path:
    """The per-user key of the cache's HMACs: ``$ENDOIK_CACHE_KEY`` (a file path), else
    ``$XDG_CONFIG_HOME/endoik/cache-key``, else ``~/.config/endoik/cache-key``. Outside the
    cache folder, so that whoever can copy files into a cache cannot also sign them."""
    env = os.environ.get("ENDOIK_CACHE_KEY")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "endoik" / "cache-key"


def _numpy_errors(source: str) -> str:
    """Kernels follow IEEE arithmetic (``error_model="numpy"``): a division by zero in a model
    gives infinity or NaN, which ends a solve with status ``non_finite``, instead of raising
    ``ZeroDivisionError`` from inside compiled code."""
    return re.sub(r"@njit\((?![^)]*error_model)", '@njit(error_model="numpy", ', source)


def _warn_once(text: str) -> None:
    global _WARNED_FALLBACK
    if not _WARNED_FALLBACK:
        _WARNED_FALLBACK = True
        warnings.warn(text, KernelCacheWarning, stacklevel=4)


# --- the key and the HMAC ---------------------------------------------------------------------
_KEY: bytes | None = None


def _private(st: os.stat_result, *, readable_by_others: bool = True) -> bool:
    """Owned by this user and not writable (nor, for a key, readable) by anyone else."""
    mask = 0o022 if readable_by_others else 0o077
    return st.st_uid == os.getuid() and not st.st_mode & mask


def _read_key(path: Path) -> bytes | None:
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode) or not _private(st, readable_by_others=False):
            return None
        data = path.read_bytes()
    except OSError:
        return None
    return data if len(data) >= 32 else None


def _key() -> bytes:
    """The HMAC key: read from :func:`key_file`, created there (0600) on first use; a key
    file that cannot be read or made gives a key for this process only (then Numba's files
    are compiled afresh in every process) with one warning."""
    global _KEY
    if _KEY is not None:
        return _KEY
    path = key_file()
    key = _read_key(path)
    if key is None and not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(os.urandom(32))
            try:
                os.link(tmp, path)  # atomic: the first process to get here makes the key
            except FileExistsError:
                pass
            finally:
                tmp.unlink(missing_ok=True)
        except OSError:
            pass
        key = _read_key(path)
    if key is None:
        _warn_once(f"kernel cache key {path} cannot be read or created (it must be a file of "
                   "this user readable by no one else); compiled kernels are not reused "
                   "across processes (set ENDOIK_CACHE_KEY to a private file)")
        key = os.urandom(32)
    _KEY = key
    return key


def _mac(path: str | Path, payload: bytes) -> bytes:
    return hmac.new(_key(), os.path.basename(path).encode() + b"\0" + payload,
                    hashlib.sha256).digest()


def _signed(path: str | Path, payload: bytes) -> bytes:
    return _MAGIC + _mac(path, payload) + payload


def _verified(path: str | Path) -> bytes | None:
    """The payload of a signed file, or None when it is missing or its HMAC does not verify
    (nothing in it is unpickled or otherwise read first)."""
    try:
        data = read_regular(path, CACHE_FILE_LIMIT)  # never a FIFO, a device or a huge file
    except OSError:
        return None
    head = len(_MAGIC) + 32
    if len(data) < head or not data.startswith(_MAGIC):
        return None
    payload = data[head:]
    if not hmac.compare_digest(data[len(_MAGIC):head], _mac(path, payload)):
        return None
    return payload


def _write_private(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, 0600 (readers see the old file or the new)."""
    write_atomic(path, data, mode=0o600)


def _write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, 0600."""
    _write_private(path, text.encode())


def _numba_entry_ok(path: Path) -> bool:
    """Whether a Numba cache file (``.nbi`` index or ``.nbc`` data) carries a valid HMAC;
    only the signature is read, nothing is unpickled."""
    return _verified(path) is not None


# --- Numba: where endoik's cache files go, and how they are signed ----------------------------
def _root_of(path: str | Path) -> str | None:
    parent = os.path.realpath(os.path.dirname(os.fspath(path)))
    return parent if parent in _ROOTS else None


def _hooks() -> bool:
    """Teach Numba where endoik's kernels are cached and to sign those files. Returns False
    (then kernels are compiled without Numba's disk cache) if this Numba lacks the hooks."""
    try:
        from numba.core import caching
        from numba.core import config as numba_config

        if getattr(caching, "_endoik_hooked", False):
            return True
        base = caching.IndexDataCacheFile
        mixin, locator = caching._SourceFileBackedLocatorMixin, caching._CacheLocator
        classes = caching.CacheImpl._locator_classes
        if getattr(numba_config, "CACHE_LOCATOR_CLASSES", None):
            return False  # the user chose the locators; endoik's files would escape them
        if not all(hasattr(base, attr) for attr in ("_load_index", "_save_index", "_load_data",
                                                     "_save_data", "_data_path", "_dump")):
            return False
    except (ImportError, AttributeError):
        return False

    class Locator(mixin, locator):  # type: ignore[misc, valid-type]
        """Numba's files of an endoik module: ``numba/`` beside it, whatever happens."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(os.path.dirname(py_file), NUMBA_FOLDER)

        def ensure_cache_path(self) -> None:
            # a cache that cannot be written is still read; saving then fails quietly
            with contextlib.suppress(OSError):
                os.makedirs(self._cache_path, mode=0o700, exist_ok=True)

        def get_cache_path(self) -> str:
            return self._cache_path

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not _ENTRY.match(os.path.basename(py_file)) or _root_of(py_file) is None:
                return None
            return cls(py_func, py_file)

    class SignedFiles(base):  # type: ignore[misc, valid-type]
        """Numba's index and data files with endoik's HMAC in front, checked before
        unpickling; a file that fails is treated as absent."""

        def _load_index(self) -> dict:
            payload = _verified(self._index_path)
            if payload is None:
                return {}
            fh = io.BytesIO(payload)
            if pickle.load(fh) != self._version:
                return {}
            stamp, overloads = pickle.loads(fh.read())
            return overloads if stamp == self._source_stamp else {}

        def _save_index(self, overloads: dict) -> None:
            fh = io.BytesIO()
            pickle.dump(self._version, fh, protocol=-1)
            fh.write(self._dump((self._source_stamp, overloads)))
            self._store(self._index_path, fh.getvalue())

        def _load_data(self, name: str) -> Any:
            payload = _verified(self._data_path(name))
            if payload is None:
                raise OSError(errno.ENOENT, "no verified cache file", name)
            return pickle.loads(payload)

        def _save_data(self, name: str, data: Any) -> None:
            self._store(self._data_path(name), self._dump(data))

        def _store(self, path: str, payload: bytes) -> None:
            try:
                _write_private(Path(path), _signed(path, payload))
            except OSError as exc:
                folder = os.path.dirname(os.path.dirname(path))
                if os.path.realpath(folder) not in _READ_ONLY:
                    _warn_once(f"kernel cache folder {folder} cannot be written "
                               f"({exc.strerror or exc}); compiled kernels are kept in "
                               "memory for this process")

    def files(cache_path: str, filename_base: str, source_stamp: Any) -> Any:
        kind = SignedFiles if os.path.basename(cache_path) == NUMBA_FOLDER and \
            _root_of(cache_path) is not None else base
        return kind(cache_path=cache_path, filename_base=filename_base,
                    source_stamp=source_stamp)

    # Numba looks the class up by this name when it makes a cache's index and data files:
    # a factory in its place routes endoik's folder to the signed files (a hook
    # Numba does not offer; its module has no type stubs, hence the setattr)
    setattr(caching, "IndexDataCacheFile", files)  # noqa: B010
    classes.insert(0, Locator)
    setattr(caching, "_endoik_hooked", True)  # noqa: B010
    return True


# --- folders ------------------------------------------------------------------------------------
class _UnusableError(Exception):
    """This cache folder cannot hold this entry (the reason is the message)."""


def _folder_state(folder: Path) -> tuple[str, bool]:
    """``(problem, writable)``: why ``folder`` cannot be trusted ("" if it can) and whether
    files can be created in it. Made (0700) if missing."""
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = os.stat(folder)
    except OSError as exc:
        return f"cannot be created ({exc.strerror or exc})", False
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder", False
    if st.st_uid != os.getuid():
        return "belongs to another user", False
    if st.st_mode & 0o022:
        return (f"is writable by other users (mode {stat.filemode(st.st_mode)}; "
                f"chmod go-w {folder} to use it)"), False
    sub = folder / NUMBA_FOLDER
    if sub.exists() or sub.is_symlink():
        try:
            sst = os.lstat(sub)
        except OSError as exc:
            return f"has an unreadable {NUMBA_FOLDER}/ ({exc.strerror or exc})", False
        if not stat.S_ISDIR(sst.st_mode):
            return f"holds {sub}, which is not a folder", False
        if not _private(sst):
            return f"holds {sub}, which is writable by others or not this user's", False
    return "", _writable(folder)


def _writable(folder: Path) -> bool:
    """Whether files can be created in ``folder``."""
    try:
        probe = folder / f".probe-{os.getpid()}-{threading.get_ident()}"
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.close(fd)
        probe.unlink()
        return True
    except OSError:
        return False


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


def _purge_numba(folder: Path, name: str, *, everything: bool = False) -> int:
    """Remove Numba cache files of module ``name`` whose HMAC does not verify (all of them
    with ``everything``); returns how many files were removed."""
    cache = folder / NUMBA_FOLDER
    removed = 0
    if not cache.is_dir():
        return 0
    for path in sorted(cache.glob(f"{name}.*")):
        if path.suffix in (".nbi", ".nbc") and (everything or not _numba_entry_ok(path)):
            with contextlib.suppress(OSError):
                path.unlink()
                removed += 1
    return removed


# --- modules ------------------------------------------------------------------------------------
def _exec_module(name: str, path: Path, source: str) -> ModuleType:
    """The module ``name`` from the generated ``source``, with ``__file__ = path`` (so that
    Numba can cache it): compiled from the text itself, never from byte code, and never
    looked up through ``sys.path``."""
    module = ModuleType(name)
    module.__file__ = str(path)
    sys.modules[name] = module  # Numba rebuilds cached functions by module name
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)  # our own generated text
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def _in_memory(name: str, source: str) -> ModuleType:
    """The kernel module compiled from ``source`` without any file (Numba's cache off)."""
    module = ModuleType(name)
    module.__file__ = f"<endoik kernels {name}>"
    sys.modules[name] = module
    code = compile(source.replace("cache=True", "cache=False"), module.__file__, "exec")
    exec(code, module.__dict__)  # our own generated source, not user text
    return module


def _load_entry(folder: Path, name: str, source: str, writable: bool = True) -> ModuleType:
    """Check, (re)write and load the cache entry ``name`` in ``folder``; raises
    :class:`_UnusableError` when the folder cannot hold it."""
    path = folder / f"{name}.py"
    try:
        current = read_regular(path, CACHE_FILE_LIMIT).decode() if path.exists() or \
            path.is_symlink() else None
    except (OSError, UnicodeDecodeError) as exc:
        if isinstance(exc, IsADirectoryError) or path.is_dir():
            raise _UnusableError(f"holds a folder where the file {path.name} belongs") from None
        current = None
    if current != source:
        if not writable:
            raise _UnusableError("cannot be written and holds no valid entry for this model")
        try:
            _write_atomic(path, source)  # Numba then sees a new source stamp and recompiles
        except OSError as exc:
            raise _UnusableError(f"cannot be written ({exc.strerror or exc})") from None
    root = os.path.realpath(folder)
    _ROOTS.add(root)
    (_READ_ONLY.add if not writable else _READ_ONLY.discard)(root)
    if writable:
        _purge_numba(folder, name)
    try:
        return _exec_module(name, path, source)
    except Exception:
        if not writable:
            raise
        # a Numba cache file that cannot be used: rebuild the entry once from scratch
        _purge_numba(folder, name, everything=True)
        return _exec_module(name, path, source)


# --- signed records and the index of entries ---------------------------------------------------
def record_stem(kind: str, key: Any) -> str:
    """The name of the record of ``kind`` for ``key`` (strict JSON): ``endoik_<kind>_`` and
    32 hex digits of the SHA-256 of the key's sorted JSON, for :func:`read_record` and
    :func:`write_record`."""
    text = json.dumps(key, sort_keys=True)
    return f"endoik_{kind}_{hashlib.sha256(text.encode()).hexdigest()[:32]}"


def read_record(stem: str) -> Any | None:
    """The JSON payload of the signed record ``stem`` (``endoik_<kind>_<32 hex digits>``) in
    the cache folder, or None when the folder cannot be trusted (see :func:`_folder_state`),
    or the record is missing, unreadable, not signed with this user's key, or not JSON."""
    if not _RECORD.match(stem):
        raise ValueError(f"not a record name: {stem!r}")
    folder = cache_dir()
    problem, _writable_now = _folder_state(folder)
    if problem:
        return None
    payload = _verified(folder / f"{stem}.sig")
    if payload is None:
        return None
    try:
        return json.loads(payload)
    except ValueError:  # UnicodeDecodeError included
        return None


def write_record(stem: str, data: Any) -> bool:
    """Sign and write ``data`` (strict JSON) as the record ``stem`` in the cache folder,
    atomically; False (and nothing written) when the folder cannot be trusted or written."""
    if not _RECORD.match(stem):
        raise ValueError(f"not a record name: {stem!r}")
    folder = cache_dir()
    problem, writable = _folder_state(folder)
    if problem or not writable:
        return False
    path = folder / f"{stem}.sig"
    try:
        payload = json.dumps(data, sort_keys=True, allow_nan=False).encode()
        _write_private(path, _signed(path, payload))
    except (OSError, ValueError):  # ValueError: not strict JSON (NaN, infinity)
        return False
    return True


def template_digest() -> str:
    """SHA-256 of the texts the kernel source is assembled from besides the model: the files
    of ``_TEMPLATES`` and the engine's constants (:func:`endoik.kernels.codes.engine_constants`);
    computed once per process."""
    global _TEMPLATE_DIGEST
    if _TEMPLATE_DIGEST is None:
        h = hashlib.sha256()
        for path in _TEMPLATES:
            data = path.read_bytes()
            h.update(f"{path.name}:{len(data)}:".encode() + data)
        h.update(engine_constants().encode())
        _TEMPLATE_DIGEST = h.hexdigest()
    return _TEMPLATE_DIGEST


@functools.cache
def sympy_version() -> str:
    """SymPy's version, read from its installed metadata (without importing it)."""
    try:
        return importlib.metadata.version("sympy")
    except importlib.metadata.PackageNotFoundError:  # not installed as a distribution
        return str(sp.__version__)


def index_key(model: Model, b: int | None) -> dict[str, Any]:
    """Everything the text of the kernel module of ``model`` for ``b`` depends on (the
    basis size after ``ENDOIK_SPECIALISE``): the key of its index record."""
    return {"structure": model.structure_digest, "name": model.name, "b": b,
            "specialise": os.environ.get("ENDOIK_SPECIALISE", "1") != "0",
            "blocks": [BLOCK_ABOVE, BLOCK_BYTES], "slp": slp_vectorised(),
            "templates": template_digest(), "sympy": sympy_version(),
            "numba": numba.__version__, "python": sys.version}


def _indexed(key: dict[str, Any]) -> tuple[str, str] | None:
    """``(module name, source)`` of the entry the signed index record of ``key`` names,
    when the record verifies and the entry's text is the one it was made with; else None."""
    record = read_record(record_stem("index", key))
    if not isinstance(record, dict) or record.get("key") != key:
        return None
    name, digest = record.get("module"), record.get("sha256")
    if not isinstance(name, str) or not _ENTRY.match(f"{name}.py") or not isinstance(digest, str):
        return None
    try:
        data = read_regular(cache_dir() / f"{name}.py", CACHE_FILE_LIMIT)
        source = data.decode()
    except (OSError, UnicodeDecodeError):
        return None
    if not hmac.compare_digest(hashlib.sha256(data).hexdigest(), digest):
        return None
    return name, source


def _index(key: dict[str, Any], module: ModuleType, source: str) -> None:
    """Sign the index record of ``key`` for ``module`` when it was loaded from the cache
    folder itself (not a private fallback, not memory)."""
    path = Path(module.__file__ or "")
    if not path.is_absolute() or os.path.realpath(path.parent) != os.path.realpath(cache_dir()):
        return
    write_record(record_stem("index", key), {"key": key, "module": module.__name__,
                                    "sha256": hashlib.sha256(source.encode()).hexdigest()})


def load_kernels(model: Model, b: int | None = None) -> ModuleType:
    """Compiled kernel module for ``model`` specialised on ``b`` basis functions per control
    (any ``b`` when None, or when the environment sets ``ENDOIK_SPECIALISE=0``: one compile
    then serves every basis size, with kernels about 1.5x slower), generated and written to
    the cache on first use.

    The model's size is checked first (at most :data:`endoik._validate.MAX_DIM` in each
    dimension, expressions bounded by :func:`endoik.expressions.check_tree`), so that no
    request spends minutes in SymPy or Numba. The cache follows the trust model of this
    module's docstring: the source is generated only when no signed index record of
    :func:`index_key` names an entry whose text verifies; an entry whose text does not match
    what was generated is rewritten; Numba's cache files are loaded only when their HMAC
    verifies. Files are
    replaced atomically, so processes compiling the same model at once all succeed. A cache
    folder that cannot be trusted or used falls back to a private temporary folder (or,
    failing that, to compiling in memory) with one
    :class:`~endoik.errors.KernelCacheWarning` per process.
    """
    if not hasattr(type(model), "structure_digest"):
        raise ModelError(f"load_kernels: expected an endoik.Model, got {type(model).__name__}")
    if os.environ.get("ENDOIK_SPECIALISE", "1") == "0":
        b = None  # kernels generic in the basis size: one compile serves every basis
    _validate.model_size(model)
    # before anything prints or hashes the expressions (SymPy orders terms numerically); a
    # model whose digest is known already (one rebuilt from the cache, see endoik.io.warm) is
    # checked only if its kernels must be generated
    checked = "structure_digest" not in vars(model)
    if checked:
        check_tree(f"model {model.name!r}: G and k", [*model.G, *model.k])
    # one module per basis size (and block layout)
    memo = (model.structure_digest, model.name, b, BLOCK_ABOVE, BLOCK_BYTES, slp_vectorised())
    with _LOCK:
        if memo in _BY_MODEL:
            return _BY_MODEL[memo]
        key = index_key(model, b)
        hit = _indexed(key) if _hooks() else None
    if hit is not None:
        name, source = hit  # the text this user's process generated for this key
    else:
        if not checked:
            check_tree(f"model {model.name!r}: G and k", [*model.G, *model.k])
        try:
            source = kernel_source(model, b)
        except Exception as exc:  # SymPy cannot print some expression as plain Python
            raise ModelError(f"model {model.name!r}: cannot generate kernels "
                             f"({type(exc).__name__}: {exc})") from exc
        source = _numpy_errors(source)
        digest = hashlib.sha256((source + numba.__version__ + sys.version).encode()
                                ).hexdigest()[:16]
        name = f"endoik_kernels_{digest}"
    with _LOCK:
        if name not in _LOADED:
            _LOADED[name] = _load(name, source)
        if hit is None:
            _index(key, _LOADED[name], source)
        _BY_MODEL[memo] = _LOADED[name]
        return _LOADED[name]


def _load(name: str, source: str) -> ModuleType:
    if not _hooks():
        _warn_once("this Numba version offers no cache hooks endoik can sign; kernels are "
                   "compiled in memory for this process")
        return _in_memory(name, source)
    folder = cache_dir()
    problem, writable = _folder_state(folder)
    if not problem:
        try:
            return _load_entry(folder, name, source, writable)
        except _UnusableError as exc:
            problem = str(exc)
    fallback = _fallback_folder()
    where = f"go to {fallback} for this process only" if fallback else "are compiled in memory"
    _warn_once(f"kernel cache folder {folder} {problem}; compiled kernels {where} "
               "(set ENDOIK_CACHE_DIR to a folder of your own)")
    if fallback is not None:
        try:
            return _load_entry(fallback, name, source, True)
        except _UnusableError:
            pass
    return _in_memory(name, source)


def kernel_info(model: Model) -> dict[str, Any]:
    """Where the kernels of ``model`` live: module name and path."""
    module = load_kernels(model)
    return {"module": module.__name__, "path": module.__file__}
