"""SymPy expressions as the text of Numba functions: the printer, CSE and the layout helpers
that :mod:`endoik.kernels.source`, :mod:`endoik.kernels.chain_source` and
:mod:`endoik.kernels.step_source` write kernels with."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["TUPLE_CHUNK", "code_printer", "common_subexpressions", "emit_function", "is_zero",
           "needed_lines", "product_text", "tuple_text"]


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


def code_printer() -> Any:
    """A new printer of :func:`_printer_class`: ``math.*`` calls, never unsupported code.

    Returns
    -------
    PythonCodePrinter
        The printer.
    """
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


def is_zero(e: sp.Expr) -> bool:
    """Whether the expression ``e`` is symbolically zero (no code is printed for it).

    Parameters
    ----------
    e : sympy.Expr
        An entry of a model's matrix.

    Returns
    -------
    bool
    """
    return sp.sympify(e) == 0


def product_text(coef: str, factor: str) -> str:
    """The text of ``coef * factor``, without a factor of 1 or -1.

    Parameters
    ----------
    coef, factor : str
        The two factors' text.

    Returns
    -------
    str
    """
    if coef in ("1", "1.0"):
        return factor
    if coef in ("-1", "-1.0"):
        return f"-{factor}"
    return f"{coef} * {factor}"


def common_subexpressions(model: Model, exprs: list[sp.Expr]
                          ) -> tuple[list[tuple[sp.Symbol, sp.Expr]], list[sp.Expr], list[str]]:
    """CSE of ``exprs`` with the model's symbols renamed to safe locals.

    Parameters
    ----------
    model : Model
        The model whose symbols ``exprs`` use.
    exprs : list of sympy.Expr
        The expressions.

    Returns
    -------
    tuple
        The replacements, the reduced expressions and the lines that unpack the model's
        symbols from the kernels' arrays.
    """
    mapping, unpack = _renamed(model)
    renamed = [sp.sympify(e).xreplace(mapping) for e in exprs]
    replacements, reduced = sp.cse(renamed, symbols=sp.numbered_symbols("_c"),
                                   optimizations="basic")
    return list(replacements), list(reduced), unpack


def needed_lines(replacements: list[tuple[sp.Symbol, sp.Expr]], unpack: list[str],
                 outputs: list[sp.Expr], printer: Any) -> list[str]:
    """Unpack and CSE lines that ``outputs`` depend on, in order (the rest is left out).

    Parameters
    ----------
    replacements, unpack
        As :func:`common_subexpressions` returns them.
    outputs : list of sympy.Expr
        The reduced expressions to be printed.
    printer : PythonCodePrinter
        A printer of :func:`code_printer`.

    Returns
    -------
    list of str
        The lines.
    """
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


#: Most items of one tuple display: CPython builds a longer one through a list, which Numba
#: cannot type; a longer tuple is written as a sum of displays of at most this many.
TUPLE_CHUNK = 30


def tuple_text(items: list[str]) -> str:
    """A tuple display of ``items`` (``()`` when empty, ``(a,)`` for one), a sum of displays
    of at most :data:`TUPLE_CHUNK` items when longer.

    Parameters
    ----------
    items : list of str
        The items' text.

    Returns
    -------
    str
    """
    if len(items) > TUPLE_CHUNK:
        return " + ".join(tuple_text(items[i:i + TUPLE_CHUNK])
                          for i in range(0, len(items), TUPLE_CHUNK))
    return "(" + ", ".join(items) + ("," if len(items) == 1 else "") + ")"


def emit_function(name: str, args: str, doc: str, body: list[str],
                  decorator: str = "@njit(cache=True, inline='always')") -> str:
    """The text of a compiled function of the kernel module.

    Parameters
    ----------
    name, args, doc : str
        Its name, its argument list and its docstring.
    body : list of str
        Its lines, without indentation.
    decorator : str
        Its decorator (default: compiled, written into its callers).

    Returns
    -------
    str
    """
    text = [decorator, f"def {name}({args}):", f'    """{doc}"""']
    text += ["    " + line for line in (body or ["pass"])]
    return "\n".join(text) + "\n"
