"""The text of one RK4 step of eq. (6) column by column, for kernels that learn ``b`` at run time.

The engine's staged step (``_sens_step`` of :mod:`endoik.kernels.engine`) advances the
sensitivity one stage at a time over every column of a block, through buffers of the
block's shape: about fifteen loops a step, each over the block's columns. With the basis size
a literal those loops are unrolled and vectorised; known only at run time, each is a loop of a
few iterations with its set-up and remainder. :func:`column_step_functions` writes the same
step the other way round: the stage coefficients (``G(q) u`` and the non-zero entries of
``A`` and ``G`` at the four stages) once per step, then one loop per control over its columns
that takes each column through the four stages in registers, on the rows of the sensitivity
that its control can move (a driven joint's control moves its joint's row alone; the other
rows of its columns stay 0). Each column's arithmetic is that of the staged step, operation
for operation, so both give the same numbers bit for bit while ``A`` is finite (a row left
out holds the 0 that the staged step computes there as ``A`` times 0).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from endoik.kernels.driven_source import joint_column_lines
from endoik.kernels.printing import code_printer, common_subexpressions, emit_function
from endoik.kernels.printing import is_zero as _is_zero
from endoik.kernels.printing import needed_lines as _needed
from endoik.kernels.printing import product_text as _product
from endoik.kernels.printing import tuple_text as _tuple

if TYPE_CHECKING:
    from endoik.problem.model import Model

__all__ = ["column_step_functions"]

#: The four stages: the posture's name, the row of the stage controls, the table of the basis.
_STAGES = (("q", 0, "p1"), ("Y", 1, "p2"), ("Y", 1, "p2"), ("Y", 2, "p4"))
#: The arguments of ``model_sens_step``: those of the engine's ``_sens_step``.
_STEP_ARGS = "q, S, U, k, tab1, tab2, tab4, b, prm, ht, dY, dk, accS, c0, c1"


def column_step_functions(model: Model, joints: bool = False) -> str:
    """Source of ``model_coefficients`` and ``model_sens_step``: one RK4 step of eq. (6) for
    the posture and the sensitivity columns ``c0:c1``, column by column.

    Parameters
    ----------
    model : Model
        The model whose ``f``, ``A`` and ``G`` are printed (as
        :func:`endoik.kernels.source.stage_functions` prints them).
    joints : bool
        Whether driven joints follow the states and controls of ``model`` (the platform's
        part of a chain, :func:`endoik.kernels.driven_source.platform_part`): their columns
        are then stepped by a loop over their number, read from ``S``'s rows
        (:func:`endoik.kernels.driven_source.joint_column_lines`).

    Returns
    -------
    str
        The two functions' text.

    Notes
    -----
    ``model_coefficients(q, u, prm)`` returns ``G(q) u`` (n entries), then the entries of
    ``A`` and of ``G`` that are neither zero nor a number, in the order of
    ``stage_functions``. ``model_sens_step(q, S, U, k, tab1, tab2, tab4, b, prm, ht, dY, dk,
    accS, c0, c1)`` has the arguments and the result of the engine's ``_sens_step`` (the
    buffers ``dY``, ``dk`` and ``accS`` are not used): the posture advanced, and ``S`` (n,
    c1 - c0) advanced in place.
    """
    n, m = model.n, model.m
    f, A, G = model.f, model.A, model.G
    a_nz = [(a, c) for a in range(n) for c in range(n) if not _is_zero(A[a, c])]
    g_nz = [(a, i) for a in range(n) for i in range(m) if not _is_zero(G[a, i])]
    exprs = [f[a, 0] for a in range(n)] + [A[a, c] for a, c in a_nz] + [G[a, i] for a, i in g_nz]
    replacements, reduced, unpack = common_subexpressions(model, exprs)
    printer = code_printer()
    entries = [*a_nz, *g_nz]
    values = reduced[n:]
    # numbers stay literals (as in model_stage, so that a factor of 1 or -1 is left out)
    bound = [k for k, e in enumerate(values) if not e.is_Number]
    coef_body = _needed(replacements, unpack, reduced, printer)
    coef_body.append("return " + _tuple([printer.doprint(reduced[a]) for a in range(n)]
                                        + [printer.doprint(values[k]) for k in bound]))
    doc = (f"G(q) u (n entries), then the {len(bound)} entries of A and G that are not numbers "
           f"(for model_sens_step); n={n}, m={m}.")
    text = [emit_function("model_coefficients", "q, u, prm", doc, coef_body)]
    tail = joint_column_lines(n, m) if joints else []
    if n == 0:  # no platform: no posture, and no sensitivity but the joints' to advance
        body = ["h6 = ht / 6.0", *tail] if joints else []
        doc = "No platform's posture (n=0): the driven joints." if joints else \
            "No posture (n=0)."
        text.append(emit_function("model_sens_step", _STEP_ARGS, doc, [*body, "return q"]))
        return "\n".join(text)
    body = ["h2 = 0.5 * ht", "h6 = ht / 6.0"]
    coef: list[dict[tuple[str, int, int], str]] = []
    for s, (posture, row, _tab) in enumerate(_STAGES):
        names = {k: f"_e{s}_{k}" for k in bound}
        fs = [f"_f{s}_{a}" for a in range(n)]
        body.append(f"{', '.join(fs + list(names.values()))}, = "
                    f"model_coefficients({posture}, U[k, {row}], prm)")
        body.append(f"kq = {_tuple(fs)}")
        if s < 3:
            body.append("acc = kq" if s == 0 else "acc = _vec_axpy(acc, 2.0, kq)")
            body.append(f"Y = _vec_axpy(q, {('h2', 'h2', 'ht')[s]}, kq)")
        coef.append({("AG"[k >= len(a_nz)], *entries[k]): names.get(k, printer.doprint(values[k]))
                     for k in range(len(entries))})
    for i in sorted({i for _a, i in g_nz}):
        body += _control_loop(n, i, a_nz, g_nz, coef)
    body += tail
    body.append("return _vec_axpy(q, h6, _vec_axpy(acc, 1.0, kq))")
    sizes = f"n={n} + p, m={m} + p (p driven joints)" if joints else f"n={n}, m={m}"
    doc = (f"One RK4 step of eq. (6) for the posture (returned) and the columns c0:c1 of S "
           f"(in place), each column through the four stages in turn; {sizes}.")
    text.append(emit_function("model_sens_step", _STEP_ARGS, doc, body))
    return "\n".join(text)


def _reached(i: int, a_nz: list[tuple[int, int]], g_nz: list[tuple[int, int]]) -> list[int]:
    """The rows of the sensitivity that control ``i`` can move: those ``G[:, i]`` drives, and
    every row whose ``A`` entry reads a row so moved (the rest of a column of control ``i``
    stays 0)."""
    reach = {a for a, ii in g_nz if ii == i}
    grown = True
    while grown:
        more = {a for a, c in a_nz if c in reach} - reach
        reach |= more
        grown = bool(more)
    return sorted(reach)


def _control_loop(n: int, i: int, a_nz: list[tuple[int, int]], g_nz: list[tuple[int, int]],
                  coef: list[dict[tuple[str, int, int], str]]) -> list[str]:
    """Lines of the loop over the columns of control ``i`` within ``c0:c1``: each column's
    four stages, with the arithmetic of ``model_stage``, ``model_dq`` and ``_sens_step``, on
    the rows control ``i`` moves (:func:`_reached`); a row it does not move holds 0 from the
    start of the pass, and is read as the literal 0.0 (what the staged step reads there
    while ``A`` is finite)."""
    rows = _reached(i, a_nz, g_nz)
    lo = "c0" if i == 0 else f"_max(c0, {i} * b)"
    lines = [f"for col in range({lo}, _min(c1, {i + 1} * b)):", "    j = col - c0"]
    at = "col" if i == 0 else f"col - {i} * b"
    lines += [f"    p{t} = tab{t}[k, {at}]" for t in (1, 2, 4)]
    lines += [f"    s{a} = S[{a}, j]" for a in rows]
    read = [c for c in sorted({c for _a, c in a_nz}) if c in rows]  # rows of dY A reads
    for s, (_posture, _row, p) in enumerate(_STAGES):
        src = "s" if s == 0 else "y"  # stage 1 reads S itself, the others dY
        for a in rows:
            terms = [_product(coef[s][("A", a, c)], f"{src}{c}" if c in rows else "0.0")
                     for c in range(n) if (a, c) in a_nz]
            value = " + ".join(terms) if terms else "0.0"
            if (a, i) in g_nz:
                value = f"{value} + {_product(coef[s][('G', a, i)], p)}"
            lines.append(f"    d{s}_{a} = {value}")
        if s == 0:
            lines += [f"    acc{a} = d0_{a}" for a in rows]
        elif s < 3:
            lines += [f"    acc{a} = acc{a} + 2.0 * d{s}_{a}" for a in rows]
        if s < 3:
            w = ("h2", "h2", "ht")[s]
            lines += [f"    y{c} = s{c} + {w} * d{s}_{c}" for c in read]
    lines += [f"    S[{a}, j] = s{a} + h6 * (acc{a} + d3_{a})" for a in rows]
    return lines
