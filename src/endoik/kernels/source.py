"""The text of a model's kernel module: SymPy expressions printed as Numba functions.

The generated module holds scalar functions (with common-subexpression elimination) for
``f = G(q) u``, ``A = df/dq``, ``G``, ``k``, ``C = dk/dq`` and ``D = dk/dx`` (eq. 6): one RK4
stage of the posture and its sensitivity (``model_stage``, which touches only the symbolically
non-zero entries of A and G), and the output with the Jacobian (``model_out``, sparse in C),
followed by the engine of :mod:`endoik.kernels.engine` (:func:`kernel_source`); a module
that learns the basis size at run time also holds the column-by-column step of
:mod:`endoik.kernels.step_source`, which its engine calls in place of the staged one, and the
module of a chain's driven joints prints the platform's part alone and reads the number of
joints at run time (:mod:`endoik.kernels.driven_source`). What
else the text depends on, the template files and the engine's constants, is summed up by
:func:`template_digest`, a part of the cache's key (:mod:`endoik.kernels.codegen`).
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numba

from endoik.errors import ModelError
from endoik.kernels.codes import direction_source, engine_constants
from endoik.kernels.driven_source import (
    driven_chain,
    driven_engine,
    joint_functions,
    platform_part,
)
from endoik.kernels.inline import expand
from endoik.kernels.printing import code_printer as _printer
from endoik.kernels.printing import common_subexpressions as _cse
from endoik.kernels.printing import emit_function as _emit
from endoik.kernels.printing import is_zero as _is_zero
from endoik.kernels.printing import needed_lines as _needed
from endoik.kernels.printing import product_text as _product
from endoik.kernels.printing import tuple_text as _tuple
from endoik.kernels.step_source import column_step_functions

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["BLOCK_ABOVE", "BLOCK_BYTES", "arm_size", "block_columns", "engine_source",
           "kernel_source", "numpy_errors", "output_functions", "posture_functions", "sizes_source",
           "slp_vectorised", "stage_functions", "template_digest"]

_ENGINE = Path(__file__).with_name("engine.py")
_TASKS = Path(__file__).with_name("task_engine.py")
_CHAIN = Path(__file__).with_name("chain.py")
#: Files whose text the generated source depends on beyond the model's expressions: this
#: module (the printer, CSE, the layout), the engine templates, the model (which derives
#: ``f``, ``A``, ``C``, ``D``) and the inliner (which writes the helpers into their callers);
#: the status and inverse codes enter through their text.
_TEMPLATES = (Path(__file__), _ENGINE, _TASKS, _CHAIN,
              Path(__file__).parent.parent / "problem" / "model.py",
              Path(__file__).with_name("inline.py"), Path(__file__).with_name("printing.py"),
              Path(__file__).with_name("chain_source.py"),
              Path(__file__).with_name("step_source.py"),
              Path(__file__).with_name("driven_source.py"))
_TEMPLATE_DIGEST: str | None = None
_DECLARED = ""
#: The comment of the engine template whose place the compiled inverses' directions take.
_DIRECTIONS = "# @directions:"


def _scalar(name: str, expr: sp.Expr, printer: Any, body: list[str]) -> str:
    """Text standing for ``expr``: a number or symbol inline, anything else bound to ``name``."""
    if expr.is_Number or expr.is_Symbol:
        return printer.doprint(expr)
    body.append(f"{name} = {printer.doprint(expr)}")
    return name


#: The four sensitivity buffers (S, dY, dk, accS) are split into column blocks only above this
#: many bytes. Measured here (unicycle + 2R, Fourier bases, 200 steps): with the buffers
#: allocated at their literal shape, one block of up to 2046 columns (196 KB, in the L2 cache)
#: costs 4.0-4.3 ns per column and step, while blocks of 168 columns cost 4.9 ns at 1022
#: columns and 7.1 ns at 2046 (each block repeats the pass over the grid).
BLOCK_ABOVE = 1 << 20
#: Bytes of the four buffers of one block when they are split (well inside the L2 cache).
BLOCK_BYTES = 1 << 18


def block_columns(n: int, mb: int) -> int:
    """Sensitivity columns integrated together, in one block or in blocks of a multiple of 8.

    Parameters
    ----------
    n : int
        States of the model.
    mb : int
        Sensitivity columns, ``m b``.

    Returns
    -------
    int
        All ``mb`` while the four (n, mb) buffers take at most :data:`BLOCK_ABOVE` bytes, else
        a multiple of 8 (at least 8) whose buffers take at most :data:`BLOCK_BYTES`.
    """
    if n == 0 or 32 * n * mb <= BLOCK_ABOVE:
        return max(mb, 1)
    return max(8, BLOCK_BYTES // (32 * n) // 8 * 8)


def stage_functions(model: Model, b: int | None = None) -> str:
    """Source of ``model_stage``, ``model_f`` and ``model_dq``: one RK4 stage of eq. (6) using
    only the symbolically non-zero entries of ``A`` and ``G``.

    Parameters
    ----------
    model : Model
        The model whose ``f``, ``A`` and ``G`` are printed.
    b : int, optional
        Basis functions per control, a literal of the code; None: known at run time.

    Returns
    -------
    str
        The functions' text, followed by :func:`posture_functions`.

    Notes
    -----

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
    return (_emit("model_stage", "q, dq, u, tab, k, b, prm, dk, c0, c1", doc, body) + "\n"
            + _emit("model_f", "q, u, prm", f"G(q) u (n-tuple); n={n}.", f_body) + "\n"
            + _dq_function(n, a_nz) + "\n" + posture_functions(n))


def _dq_function(n: int, a_nz: list[tuple[int, int]]) -> str:
    """Source of ``model_dq`` for the non-zero entries ``a_nz`` of ``A``."""
    # the rows of dq that model_stage reads: the columns of A with a non-zero entry
    rows = sorted({c for _a, c in a_nz})
    dq_body = ["for j in range(ncol):", *(f"    dY[{c}, j] = S[{c}, j] + w * dk[{c}, j]"
                                          for c in rows)] if rows else []
    dq_doc = (f"The next stage's sensitivity dY = S + w dk (ncol columns) on the rows that "
              f"model_stage reads, those of A's non-zero columns: {len(rows)} of n={n} "
              f"({', '.join(map(str, rows)) or 'none'}); the other rows are never read.")
    return _emit("model_dq", "dY, S, dk, w, ncol", dq_doc, dq_body)


def posture_functions(n: int) -> str:
    """Source of the posture's tuple arithmetic for ``n`` states.

    ``_vec_axpy(x, a, y)`` is ``x + a y``, ``_vec_load(v)`` the tuple of ``v[:n]`` and
    ``_vec_store(t, v)`` writes ``t`` into ``v[:n]`` (each entry's arithmetic is that of the
    array loop it replaces).

    Parameters
    ----------
    n : int
        States of the posture.

    Returns
    -------
    str
        The three functions' text.
    """
    axpy = _tuple([f"x[{i}] + a * y[{i}]" for i in range(n)])
    load = _tuple([f"v[{i}]" for i in range(n)])
    store = [f"v[{i}] = t[{i}]" for i in range(n)]
    return (_emit("_vec_axpy", "x, a, y", f"x + a y for n-tuples; n={n}.", [f"return {axpy}"])
            + "\n" + _emit("_vec_load", "v", "The tuple of v[:n].", [f"return {load}"]) + "\n"
            + _emit("_vec_store", "t, v", "v[:n] = t.", store))


def output_functions(model: Model, b: int | None = None) -> str:
    """Source of ``model_out`` and ``model_k``: ``y = k(q(T), x)`` and the Jacobian (5)
    ``J = [C(T) S(T), D(T)]`` using only the non-zero entries of ``C``.

    Parameters
    ----------
    model : Model
        The model whose ``k``, ``C`` and ``D`` are printed.
    b : int, optional
        Basis functions per control, a literal of the code; None: known at run time.

    Returns
    -------
    str
        The two functions' text.

    Notes
    -----

    ``model_out(q, x, S, prm, mb, y, J)`` with ``S`` (n, m b) the sensitivity at T writes ``y``
    (r,) and ``J`` (r, m b + p) (``mb`` a literal when ``b`` is given); ``model_k(q, x, prm, y)``
    writes ``y`` alone, bit-identical.
    """
    if getattr(model, "kinematics", None) is not None:
        from endoik.kernels.chain_source import chain_output_functions

        return chain_output_functions(model, b)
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


def sizes_source(model: Model, b: int | None) -> str:
    """Module constants of the sizes the engine is specialised on (``-1``: known only at run
    time).

    Parameters
    ----------
    model : Model
        The model, for ``_N, _M, _P, _R``.
    b : int or None
        Basis functions per control (``_B``), or None.

    Returns
    -------
    str
        Assignments of ``_N, _M, _P, _R``, ``_B``, ``_BLK`` (sensitivity columns per block,
        :func:`block_columns`) and the block sizes of :func:`block_columns` for a module that
        learns the basis size only at run time; for a chain's driven joints there, ``_N`` and
        ``_M`` are -1 and ``_DN`` is the platform's states less its controls (the engine
        reads ``n = m + _DN``, :mod:`endoik.kernels.driven_source`).
    """
    n, m, p, r = model.n, model.m, arm_size(model), model.r
    blk = block_columns(n, m * b) if b is not None else -1
    joints = ""
    if b is None and driven_chain(model):  # the driven joints counted at run time
        kin = model.kinematics  # n - m: the platform's states less its controls
        n, m, joints = -1, -1, f"_DN = {kin.n0 - (model.m - kin.p)}\n"
    return (f"_N = {n}\n_M = {m}\n_P = {p}\n_R = {r}\n_B = {-1 if b is None else b}\n"
            f"_BLK = {blk}\n_BLOCK_ABOVE = {BLOCK_ABOVE}\n_BLOCK_BYTES = {BLOCK_BYTES}\n"
            + joints)


def arm_size(model: Model) -> int:
    """The number of static joints ``p`` the kernels of ``model`` are specialised on: the
    model's, or -1 (known at run time) for static joints given by a chain's numbers.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    int
    """
    kin = getattr(model, "kinematics", None)
    return -1 if kin is not None and kin.arm == "static" else model.p


def slp_vectorised() -> bool:
    """Whether the kernels compile with LLVM's SLP vectorizer.

    Returns
    -------
    bool
        True unless ``NUMBA_SLP_VECTORIZE`` says otherwise (see
        :func:`endoik.kernels.adapter.vectorised`).
    """
    value = os.environ.get("NUMBA_SLP_VECTORIZE")
    if value is None:
        return True
    try:
        return int(value) != 0
    except ValueError:
        return bool(numba.config.SLP_VECTORIZE)  # type: ignore[attr-defined]


def kernel_source(model: Model, b: int | None = None) -> str:
    """Full source of the kernel module for ``model``: sizes, model functions, then the engine.

    Parameters
    ----------
    model : Model
        The model whose expressions are printed.
    b : int, optional
        Basis functions per control: every size is then a literal of the code.

    Returns
    -------
    str
        The module's text, its small helpers written into their callers
        (:func:`endoik.kernels.inline.expand`).
    """
    n, m, r = model.n, model.m, model.r
    p = arm_size(model) if arm_size(model) >= 0 else "any"
    chain = getattr(model, "kinematics", None) is not None
    driven = b is None and driven_chain(model)  # one module for every number of joints
    printed = platform_part(model) if driven else model
    sizes = f"n={printed.n}+any m={printed.m}+any" if driven else f"n={n} m={m}"
    # the text names no model: a chain's kernels serve every chain of its sizes, a symbolic
    # model's every model of the same expressions (a file's copy of a built-in one)
    title = "a chain model" if chain else "a symbolic model"
    header = (f"# endoik kernels for {title}: {sizes} p={p} r={r} "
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
        stage_functions(printed, b),
        column_step_functions(printed, driven) if b is None else "",
        joint_functions(printed.n, printed.m) if driven else "",
        _CHAIN.read_text() if chain else "",
        output_functions(model, b),
        "",
        engine_constants(),
        _TASKS.read_text(),
        engine_source(columns=b is None, driven=driven),
    ]
    return header + expand("\n".join(parts))


#: Entry points of the engine written twice: without a task (``use_task = False``) and, under
#: the name with ``_task``, with one (see the docstring of :mod:`endoik.kernels.engine`).
_TASK_VARIANTS = ("solve_loop", "recheck")
#: The engine's call of its staged sensitivity step, in ``_propagate_sens`` and
#: ``trajectory_sens`` (see :func:`engine_source`).
_STAGED_CALL = "= _sens_step("


def _with_directions(text: str) -> str:
    """The engine template ``text`` with the compiled inverses' directions in place of its
    ``@directions`` comment (the comment's lines up to the blank line after them)."""
    start = text.find(f"\n{_DIRECTIONS}")
    if start < 0:
        raise ModelError(f"engine template: no {_DIRECTIONS} comment")
    end = text.index("\n\n", start + 1)
    return text[:start + 1] + direction_source().rstrip("\n") + text[end:]


def engine_source(columns: bool = False, driven: bool = False) -> str:
    """The engine template with the task variants of :data:`_TASK_VARIANTS` appended.

    Each variant is the text of its function with ``use_task = True`` (Python drops the dead
    branch when it compiles the text, so nothing of the other variant is typed or compiled).
    The compiled inverses' directions and their dispatch ``_direction``
    (:func:`endoik.kernels.codes.direction_source`) take the place of the template's
    ``@directions`` comment.

    Parameters
    ----------
    columns : bool
        Whether the sensitivity passes step column by column (``model_sens_step`` of
        :func:`endoik.kernels.step_source.column_step_functions`, for a module that learns
        the basis size at run time) instead of stage by stage (the engine's ``_sens_step``).
    driven : bool
        Whether the module serves every number of driven joints of a chain, the number of
        states and controls read at run time
        (:func:`endoik.kernels.driven_source.driven_engine`; with ``columns``).

    Returns
    -------
    str
        The engine's text.

    Raises
    ------
    ModelError
        When the template does not set ``use_task`` once in a variant's function, holds no
        ``@directions`` comment, or does not call ``_sens_step`` in its two sensitivity passes.
    """
    text = _with_directions(_ENGINE.read_text())
    if columns:
        if text.count(_STAGED_CALL) != 2:
            raise ModelError("engine template: _propagate_sens and trajectory_sens must each "
                             "call _sens_step once")
        text = text.replace(_STAGED_CALL, "= model_sens_step(")
        if driven:
            text = driven_engine(text)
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


def numpy_errors(source: str) -> str:
    """``source`` with every ``@njit`` following IEEE arithmetic (``error_model="numpy"``).

    A division by zero in a model then gives infinity or NaN, which ends a solve with status
    ``non_finite``, instead of raising ``ZeroDivisionError`` from inside compiled code.

    Parameters
    ----------
    source : str
        Text of a kernel module.

    Returns
    -------
    str
        The text with ``error_model="numpy"`` added to each ``@njit(`` that lacks one.
    """
    return re.sub(r"@njit\((?![^)]*error_model)", '@njit(error_model="numpy", ', source)



def template_digest() -> str:
    """SHA-256 of the texts the kernel source is assembled from besides the model.

    Those are the files of ``_TEMPLATES``, the engine's constants
    (:func:`endoik.kernels.codes.engine_constants`) and the compiled inverses' directions
    (:func:`endoik.kernels.codes.direction_source`); computed once per process and again
    after an inverse is declared.

    Returns
    -------
    str
        64 hex digits.
    """
    global _TEMPLATE_DIGEST, _DECLARED
    declared = engine_constants() + direction_source()
    if _TEMPLATE_DIGEST is None or declared != _DECLARED:
        h = hashlib.sha256()
        for path in _TEMPLATES:
            data = path.read_bytes()
            h.update(f"{path.name}:{len(data)}:".encode() + data)
        h.update(declared.encode())
        _TEMPLATE_DIGEST, _DECLARED = h.hexdigest(), declared
    return _TEMPLATE_DIGEST
