"""TOML model files: the ``[model]`` table read into a :class:`~endoik.Model` and written back.

A model file is data. Its expressions are read by :func:`endoik.expressions.parse_expression`
(a restricted grammar), never by SymPy's ``sympify``, which would run Python::

    [model]
    name = "unicycle-2r"
    q = ["px", "py", "theta"]        # platform posture
    u = ["v", "w"]                   # controls
    x = ["a1", "a2"]                 # arm joints (may be empty)
    params = { l1 = 1.0, l2 = 0.5 }  # numeric values of other symbols
    assumptions = { l1 = "positive", l2 = "positive" }   # optional: positive, nonnegative
    G = [["cos(theta)", "0"], ["sin(theta)", "0"], ["0", "1"]]
    k = ["px + l1*cos(theta + a1) + l2*cos(theta + a1 + a2)",
         "py + l1*sin(theta + a1) + l2*sin(theta + a1 + a2)"]

A stationary arm leaves ``q``, ``u`` and ``G`` out (or empty).
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError, ModelError
from endoik.expressions import CONSTANTS, FUNCTIONS, check_name, parse_expression
from endoik.problem.model import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["file_kind", "load_model", "model_from_dict", "model_to_toml", "read_toml"]

_RESERVED = set(FUNCTIONS) | set(CONSTANTS)


def _names(where: str, value: Any) -> list[str]:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise ModelError(f"{where}: expected a list of symbol names (strings), got {value!r}")
    if len(value) > v.MAX_DIM:
        raise ModelError(f"{where}: {len(value)} symbols; at most {v.MAX_DIM}")
    for s in value:
        if not s.isidentifier() or s.startswith("_"):
            raise ModelError(f"{where}: {s!r} is not a valid symbol name (letters, digits, _)")
        if s in _RESERVED:
            raise ModelError(f"{where}: {s!r} is a function or constant name; choose another")
        check_name(where, s)
    return list(value)


def model_from_dict(data: Mapping[str, Any], *, source: str = "model") -> Model:
    """A :class:`~endoik.Model` from the ``[model]`` table of a model file (already parsed).

    Every error names ``source`` and the offending key (``G[1][0]``, ``params.l1``, ...).

    Parameters
    ----------
    data : Mapping
        The ``[model]`` table: ``name``, ``k`` and optionally ``description``, ``q``, ``u``,
        ``x``, ``params``, ``assumptions``, ``G`` (format in the module docstring).
    source : str
        What the table came from (a file name), for the error messages.

    Returns
    -------
    Model
        The model with the table's symbols, parameter values and expressions.

    Raises
    ------
    ModelError
        An unknown or missing key, a symbol name that is invalid or given twice, a parameter
        that is not a finite number, an expression outside the grammar, a ``G`` of the wrong
        shape.
    """
    name, description = _heading(data, source)
    qn, un, xn, pn, syms, values = _symbols(data, source)
    allowed_G = {s: syms[s] for s in (*qn, *pn)}
    allowed_k = {s: syms[s] for s in (*qn, *xn, *pn)}
    k_raw = data["k"]
    if not isinstance(k_raw, list) or not k_raw:
        raise ModelError(f"{source}: [model].k: expected a non-empty list of expression "
                         f"strings, got {k_raw!r}")
    if len(k_raw) > v.MAX_DIM:
        raise ModelError(f"{source}: [model].k: {len(k_raw)} task coordinates; at most "
                         f"{v.MAX_DIM}")
    k = sp.Matrix([_expression(source, f"k[{i}]", e, allowed_k) for i, e in enumerate(k_raw)])
    G = _input_matrix(data.get("G"), source, len(qn), len(un), allowed_G)
    try:
        return Model(q=[syms[s] for s in qn], u=[syms[s] for s in un],
                     x=[syms[s] for s in xn], G=G, k=k, params=values, name=name,
                     description=description)
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from None


def _heading(data: Any, source: str) -> tuple[str, str]:
    """The checked keys of a ``[model]`` table and its ``name`` and ``description``."""
    if not isinstance(data, Mapping):
        raise ModelError(f"{source}: expected a [model] table, got {data!r}")
    known = {"name", "description", "q", "u", "x", "params", "assumptions", "G", "k"}
    extra = sorted(set(data) - known)
    if extra:
        raise ModelError(f"{source}: unknown key(s) {extra} in [model]; valid keys are "
                         f"{sorted(known)}")
    for key in ("name", "k"):
        if key not in data:
            raise ModelError(f"{source}: [model] needs the key {key!r}")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise ModelError(f"{source}: [model].name: expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise ModelError(f"{source}: [model].description: expected a string")
    return name, description


def _symbols(data: Mapping[str, Any], source: str) -> tuple[Any, ...]:
    """The symbol names ``q``, ``u``, ``x`` and ``params`` of a ``[model]`` table, each
    declared once, the SymPy symbols by name (with the table's assumptions) and the parameter
    values by symbol."""
    qn = _names(f"{source}: [model].q", data.get("q"))
    un = _names(f"{source}: [model].u", data.get("u"))
    xn = _names(f"{source}: [model].x", data.get("x"))
    params = data.get("params", {})
    if not isinstance(params, Mapping):
        raise ModelError(f"{source}: [model].params: expected a table of numbers, got "
                         f"{params!r}")
    pn = _names(f"{source}: [model].params", list(params))
    seen: dict[str, str] = {}
    for label, group in (("q", qn), ("u", un), ("x", xn), ("params", pn)):
        for s in group:
            if s in seen:
                raise ModelError(f"{source}: symbol {s!r} appears in both {seen[s]} and {label}")
            seen[s] = label
    assume = data.get("assumptions", {})
    if not isinstance(assume, Mapping) or any(
            a not in seen or val not in ("positive", "nonnegative") for a, val in assume.items()):
        raise ModelError(f"{source}: [model].assumptions: expected a table of declared symbols, "
                         f"each 'positive' or 'nonnegative', got {assume!r}")
    syms = {s: sp.Symbol(s, **({assume[s]: True} if s in assume else {"real": True}))
            for s in (*qn, *un, *xn, *pn)}
    values: dict[sp.Symbol, float] = {}
    for s in pn:
        val = params[s]
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
            raise ModelError(f"{source}: [model].params.{s}: expected a finite number, got "
                             f"{val!r}")
        values[syms[s]] = float(val)
    return qn, un, xn, pn, syms, values


def _expression(source: str, where: str, text: Any, allowed: Mapping[str, sp.Symbol]
                ) -> sp.Expr:
    """One expression of a model file, read by the grammar over the ``allowed`` symbols."""
    if isinstance(text, bool):
        raise ModelError(f"{source}: {where}: expected an expression string, got {text!r}")
    if isinstance(text, int | float):
        text = repr(text)
    if not isinstance(text, str):
        raise ModelError(f"{source}: {where}: expected an expression string, got {text!r}")
    try:
        return parse_expression(text, allowed)
    except ModelError as exc:
        raise type(exc)(f"{source}: {where}: {exc}") from None


def _input_matrix(G_raw: Any, source: str, n: int, m: int,
                  allowed: Mapping[str, sp.Symbol]) -> Any:
    """The matrix ``G(q)`` of eq. (1), ``n`` rows of ``m`` expressions; None for a stationary
    arm (``n = 0``), which must give none."""
    if not n:
        if G_raw not in (None, []):
            raise ModelError(f"{source}: [model].G: a stationary arm (q empty) has no G")
        return None
    if not isinstance(G_raw, list) or len(G_raw) != n:
        raise ModelError(f"{source}: [model].G: expected {n} rows (one per q), got "
                         f"{G_raw!r}")
    rows = []
    for i, row in enumerate(G_raw):
        if not isinstance(row, list) or len(row) != m:
            raise ModelError(f"{source}: [model].G[{i}]: expected {m} entries (one "
                             f"per u), got {row!r}")
        rows.append([_expression(source, f"G[{i}][{j}]", e, allowed) for j, e in enumerate(row)])
    return sp.Matrix(rows)


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The tables of the TOML file ``path``, read as data (a regular file of at most 16
    MiB).

    Parameters
    ----------
    path : str or Path
        The file.
    what : str
        What the file is (``"model file"``, ``"problem"``), the parameter an error names.

    Returns
    -------
    dict
        The parsed tables.

    Raises
    ------
    InvalidInputError
        No such file, a file that cannot be read, or text that is not valid TOML.
    """
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(what, str(p), "an existing TOML file")
    try:
        from endoik._io import read_regular

        return tomllib.loads(read_regular(p, 16 << 20).decode())
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(what, str(p), f"valid TOML ({exc})") from None
    except RecursionError:
        raise InvalidInputError(what, str(p), "valid TOML that can be read (tables or arrays "
                                "nested too deeply)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(what, str(p), f"a readable TOML file ({exc})") from None


def file_kind(data: Mapping[str, Any]) -> str:
    """What a parsed TOML file looks like: a model, sweep or problem file.

    Parameters
    ----------
    data : Mapping
        The parsed tables of a TOML file.

    Returns
    -------
    str
        A phrase for an error message: which kind of file it looks like.
    """
    if set(data) == {"model"} and isinstance(data["model"], Mapping):
        return "a model file (one [model] table)"
    if set(data) & {"problem", "solver", "sweep"} and all(isinstance(v_, Mapping)
                                                          for v_ in data.values()):
        return "a sweep file (tables [problem], [solver], [sweep]; run it with endoik sweep)"
    return "a problem file (top-level keys such as model = ..., target = [...])"


def load_model(path: str | Path) -> Model:
    """Read a TOML model file (format in the module docstring) into a :class:`~endoik.Model`.

    Parameters
    ----------
    path : str or Path
        The model file.

    Returns
    -------
    Model
        The model it describes.

    Raises
    ------
    InvalidInputError
        The file cannot be read or is not valid TOML.
    ModelError
        It holds other tables than ``[model]``, or a ``[model]`` that
        :func:`model_from_dict` refuses.
    """
    data = read_toml(path, "model file")
    if set(data) != {"model"}:
        raise ModelError(f"{path}: expected a model file with exactly one table [model], got "
                         f"keys {sorted(data)}: this looks like {file_kind(data)}")
    return model_from_dict(data["model"], source=str(path))


def _toml_str(text: str) -> str:
    """``text`` as a TOML basic string: JSON's escapes (quotes, backslashes, newlines and
    other control characters as ``\\uXXXX``) are TOML's."""
    return json.dumps(text, ensure_ascii=False)


def _toml_key(name: str) -> str:
    """``name`` as a TOML key: bare when TOML allows it (ASCII letters, digits, ``_``, ``-``),
    else quoted."""
    return name if name and all(c.isascii() and (c.isalnum() or c in "_-") for c in name) \
        else _toml_str(name)


def _expr_text(e: Any) -> str:
    """An expression in the grammar of model files: SymPy's text with ``Abs`` as ``abs`` and
    floats written so that they read back to the same double."""
    from sympy.printing.str import StrPrinter

    class _Printer(StrPrinter):
        def _print_Abs(self, expr: Any) -> str:
            return f"abs({self._print(expr.args[0])})"

        def _print_Float(self, expr: Any) -> str:
            return repr(float(expr))

    return str(_Printer({"order": None}).doprint(e))


def _plain(model: Model) -> tuple[Any, ...]:
    """What a model file holds of ``model`` besides its expressions: names, parameter values
    and the assumptions written in the file (positive, nonnegative)."""
    symbols = (*model.q, *model.u, *model.x, *model.param_symbols)
    assumed = tuple((str(s), bool(s.is_positive), bool(s.is_nonnegative)) for s in symbols)
    return (model.name, model.description, tuple(map(str, model.q)), tuple(map(str, model.u)),
            tuple(map(str, model.x)), tuple((str(s), float(model.params[s]))
                                            for s in model.param_symbols), assumed)


def _same_expressions(a: Model, b: Model) -> bool:
    """Whether the expressions of ``a`` and ``b`` are the same: the same trees, or (SymPy
    may order a sum read back from text otherwise) the same values at seeded points."""
    import numpy as np

    def exprs(m: Model) -> list[Any]:
        names = {s: sp.Symbol(str(s)) for s in (*m.q, *m.u, *m.x, *m.param_symbols)}
        return [e.xreplace(names) for e in (*(m.G if m.n else []), *m.k)]

    ea, eb = exprs(a), exprs(b)
    if len(ea) != len(eb):
        return False
    if all(sp.srepr(x) == sp.srepr(y) for x, y in zip(ea, eb, strict=True)):
        return True
    symbols = [sp.Symbol(str(s)) for s in (*a.q, *a.x, *a.param_symbols)]
    fa = sp.lambdify(symbols, ea, "numpy")
    fb = sp.lambdify(symbols, eb, "numpy")
    rng = np.random.default_rng(0)
    for _ in range(3):
        point = rng.uniform(0.1, 1.0, len(symbols))
        va = np.asarray(fa(*point), dtype=float)
        vb = np.asarray(fb(*point), dtype=float)
        if not np.allclose(va, vb, rtol=1e-12, atol=1e-12, equal_nan=True):
            return False
    return True


def model_to_toml(model: Model) -> str:
    """The TOML model file text of ``model``, which :func:`load_model` reads back to the same
    model (names, parameter values, positivity of the symbols, expressions); a model that a
    file cannot hold (a function outside the grammar, such as ``sign``) raises ModelError
    naming it.

    Parameters
    ----------
    model : Model
        The model to write.

    Returns
    -------
    str
        The text of its model file.

    Raises
    ------
    InvalidTypeError
        ``model`` is not an :class:`~endoik.Model`.
    ModelError
        The model cannot be written as a file that reads back to the same model.
    """
    if not isinstance(model, Model):
        raise InvalidTypeError("model", model, "an endoik.Model")

    def names(seq: Sequence[sp.Symbol]) -> str:
        return "[" + ", ".join(_toml_str(str(s)) for s in seq) + "]"

    lines = ["[model]", f"name = {_toml_str(model.name)}"]
    if model.description:
        lines.append(f"description = {_toml_str(model.description)}")
    lines += [f"q = {names(model.q)}", f"u = {names(model.u)}", f"x = {names(model.x)}"]
    params = ", ".join(f"{_toml_key(str(s))} = {float(model.params[s])!r}"
                       for s in model.param_symbols)
    lines.append(f"params = {{ {params} }}" if params else "params = {}")
    assumed = ", ".join(f"{_toml_key(str(s))} = " + _toml_str("positive" if s.is_positive
                                                               else "nonnegative")
                        for s in (*model.q, *model.u, *model.x, *model.param_symbols)
                        if s.is_positive or s.is_nonnegative)
    if assumed:
        lines.append(f"assumptions = {{ {assumed} }}")
    if model.n:
        rows = ", ".join("[" + ", ".join(_toml_str(_expr_text(model.G[i, j]))
                                         for j in range(model.m)) + "]"
                         for i in range(model.n))
        lines.append(f"G = [{rows}]")
    lines.append("k = [" + ", ".join(_toml_str(_expr_text(e)) for e in model.k) + "]")
    text = "\n".join(lines) + "\n"
    try:
        back = model_from_dict(tomllib.loads(text)["model"], source=f"model {model.name!r}")
    except ModelError as exc:
        raise ModelError(f"model {model.name!r} cannot be written as a model file: {exc}"
                         ) from None
    if _plain(back) != _plain(model) or not _same_expressions(back, model):
        raise ModelError(f"model {model.name!r} cannot be written as a model file that reads "
                         "back to the same model (an assumption other than positive or "
                         "nonnegative, or an expression the grammar writes otherwise)")
    return text
