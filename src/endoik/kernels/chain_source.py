"""The text of ``model_out`` and ``model_k`` of a model given by a chain's numbers.

A model whose output is a serial chain held as numbers (``Model.kinematics``, see
:mod:`endoik.models.kinematics`) gets, in place of the printed ``k``, ``C`` and ``D`` of
:func:`endoik.kernels.source.output_functions`, two functions that evaluate the platform's
planar pose from its SymPy expressions and then the chain by
:func:`endoik.kernels.chain.chain_frames`, reading the chain's numbers from ``prm``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from endoik.kernels.printing import (
    code_printer,
    common_subexpressions,
    emit_function,
    is_zero,
    needed_lines,
    product_text,
    tuple_text,
)

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["chain_output_functions"]


def chain_output_functions(model: Model, b: int | None = None) -> str:
    """Source of ``model_out`` and ``model_k`` of a model given by a chain's numbers
    (``Model.kinematics``): the platform's pose printed from SymPy, the chain evaluated by
    :func:`endoik.kernels.chain.chain_frames` from the numbers after the parameters in
    ``prm``.

    Parameters
    ----------
    model : Model
        The model, its ``kinematics`` a :class:`~endoik.models.kinematics.ChainKinematics`.
    b : int, optional
        Basis functions per control, a literal of the code; None: known at run time.

    Returns
    -------
    str
        The two functions' text, and the module constant ``_SEL`` (the raw outputs' entries
        of the end frame).

    Notes
    -----
    The arguments are those of :func:`output_functions`. The text depends on the sizes, the
    platform's pose expressions and the task's layout, not on a number of the chain.
    """
    kin = model.kinematics
    n, r, n0 = model.n, model.r, kin.n0
    pose = list(kin.pose)
    dpose = [(k, a, e) for k in range(len(pose)) for a in range(n0)
             if not is_zero(e := sp.diff(pose[k], model.q[a]))]
    replacements, reduced, unpack = common_subexpressions(model, pose + [e for _k, _a, e in dpose])
    printer = code_printer()
    head = needed_lines(replacements, unpack, reduced, printer)
    k_head = needed_lines(replacements, unpack, reduced[:len(pose)], printer)
    at = [printer.doprint(e) for e in reduced[:len(pose)]] if n0 else ["0.0"] * 3
    off = len(model.param_symbols)
    driven = kin.arm == "driven"
    mb = "mb" if b is None else str(model.m * b)
    # driven joints with b known at run time: n = n0 + p counted then (endoik.kernels.driven_source)
    run_time = driven and b is None
    states, count = (f"{n0} + npj",) * 2 if run_time else (str(max(n, 1)), str(n))
    cq = f"{r} * ({states})" if run_time else str(r * max(n, 1))
    # one buffer: the joints, the end frame, its derivatives, the chain's own and C
    load = [f"npj = int(prm[{off}])", "ws = chain_space(npj)",
            f"buf = np.empty(ws + 60 + 13 * npj + {cq})",
            "qj = buf[ws:ws + npj]", "end = buf[ws + npj:ws + npj + 12]",
            "for j in range(npj):",
            f"    qj[j] = q[{n0} + j]" if driven else "    qj[j] = x[j]"]
    call = f"chain_frames({at[0]}, {at[1]}, {at[2]}, qj, prm, {off}"
    k_body = [*k_head, *load, "none = buf[0:0].reshape((0, 0))",
              f"{call}, False, end, none, none, buf[:ws])",
              f"for i in range({r}):", "    y[i] = end[_SEL[i]]"]
    body = [*head, *load, "o = ws + npj + 12", "dpose = buf[o:o + 36].reshape((12, 3))",
            "djoint = buf[o + 36:o + 36 + 12 * npj].reshape((12, npj))",
            f"{call}, True, end, dpose, djoint, buf[:ws])",
            f"Cq = buf[o + 36 + 12 * npj:o + 36 + 12 * npj + {cq}]"
            f".reshape(({r}, {states}))",
            f"for i in range({r}):", "    e = _SEL[i]", "    y[i] = end[e]"]
    for a in range(n0):
        terms = [product_text(printer.doprint(reduced[len(pose) + j]), f"dpose[e, {k}]")
                 for j, (k, aa, _e) in enumerate(dpose) if aa == a]
        body.append(f"    Cq[i, {a}] = {' + '.join(terms) if terms else '0.0'}")
    body += ["    for j in range(npj):",
             f"        Cq[i, {n0} + j] = djoint[e, j]" if driven else
             f"        J[i, {mb} + j] = djoint[e, j]"]
    if n:
        body += _product_lines(r, count, mb, run_time)
    doc = (f"y = k(q, x) (r,) and J = [C S, D] (r, m b + p), eq. (5), of a chain read from "
           f"prm[{off}:]; r={r}, n={count} ({n0} of the platform), m b={mb}, "
           f"{'driven' if driven else 'static'} joints.")
    sel = f"_SEL = {tuple_text([str(i) for i in kin.selection])}\n\n"
    # called once per evaluation, not written into the loop: they allocate their buffers,
    # so they are compiled with reference counting (see endoik.kernels.engine)
    own = "@njit(cache=True, _nrt=True)"
    return (sel + emit_function("model_out", "q, x, S, prm, mb, y, J", doc, body, own) + "\n"
            + emit_function("model_k", "q, x, prm, y", f"y = k(q, x) (r,) of the chain; r={r}.",
                    k_body, own))


def _product_lines(r: int, n: str, mb: str, by_rows: bool) -> list[str]:
    """Lines of ``J[:, :mb] = Cq S`` for ``Cq`` (r, n) and ``S`` (n, mb): each entry the sum
    of its terms in the order of the states, from 0.0; ``by_rows``, the sums of a row of
    ``J`` advanced together, state by state (the same arithmetic, over contiguous columns;
    for ``n`` known at run time)."""
    if by_rows:
        return [f"for i in range({r}):", f"    for col in range({mb}):", "        J[i, col] = 0.0",
                f"    for a in range({n}):", "        w = Cq[i, a]",
                f"        for col in range({mb}):", "            J[i, col] += w * S[a, col]"]
    return [f"for col in range({mb}):", f"    for i in range({r}):", "        acc = 0.0",
            f"        for a in range({n}):", "            acc += Cq[i, a] * S[a, col]",
            "        J[i, col] = acc"]
