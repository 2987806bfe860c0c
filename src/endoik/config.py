"""Models and problems as files: the TOML model format, problem files, and model specs.

A model file is data. Its expressions are read by :func:`endoik.expressions.parse_expression`
(a restricted grammar), never by SymPy's ``sympify``, which would run Python::

    [model]
    name = "unicycle-2r"
    q = ["px", "py", "theta"]        # platform posture
    u = ["v", "w"]                   # controls
    x = ["a1", "a2"]                 # arm joints (may be empty)
    params = { l1 = 1.0, l2 = 0.5 }  # numeric values of other symbols
    G = [["cos(theta)", "0"], ["sin(theta)", "0"], ["0", "1"]]
    k = ["px + l1*cos(theta + a1) + l2*cos(theta + a1 + a2)",
         "py + l1*sin(theta + a1) + l2*sin(theta + a1 + a2)"]

A stationary arm leaves ``q``, ``u`` and ``G`` out (or empty). A *problem file* holds the
options of ``endoik solve`` as top-level keys (see :data:`PROBLEM_KEYS`). A *model spec*
names a model: a catalogue name (``chained-form``), a TOML model file (``robot.toml``) or a
Python factory (``path/to/file.py:factory``).
"""

from __future__ import annotations

import importlib.util
import math
import sys
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import sympy as sp

from .basis import Basis
from .errors import ChoiceError, EndoikError, InvalidInputError, ModelError
from .expressions import CONSTANTS, FUNCTIONS, parse_expression
from .model import Model
from .models import CATALOGUE

__all__ = [
    "BASIS_KINDS",
    "PROBLEM_KEYS",
    "default_basis",
    "load_model",
    "load_problem_file",
    "make_basis",
    "model_from_dict",
    "model_to_toml",
    "parse_number",
    "resolve_model",
]

#: Basis kinds by name; ``size`` is the order K (fourier, 2K+1 functions), the degree
#: (legendre, degree+1 functions) or the number of pieces (piecewise); ``paper`` is the paper's
#: ``{1, sin t}`` (Section 5.2) and takes no size.
BASIS_KINDS = ("paper", "fourier", "legendre", "piecewise")

#: Keys of a problem file, with the kind of value each takes.
PROBLEM_KEYS: dict[str, str] = {
    "model": "a model spec: catalogue name, file.toml or file.py:factory",
    "lengths": "a list of link lengths (planar-arm)",
    "params": "a table of model parameter values, e.g. { l1 = 1.0 }",
    "target": "a list of r numbers",
    "c0": "a list of s numbers",
    "q0": "a list of n numbers",
    "basis": "one of " + ", ".join(BASIS_KINDS),
    "basis_size": "an integer",
    "T": "a positive number (or text such as '2*pi')",
    "steps": "an integer",
    "metric": "'coefficients' or 'L2'",
    "kappa": "a positive number",
    "h": "a positive number",
    "tol": "a positive number",
    "max_iter": "an integer",
    "inverse": "'sri', 'pinv' or 'transpose'",
    "step": "'fixed' or 'adaptive'",
}
_T_PAPER = 2 * math.pi
_t = sp.Symbol("t", real=True)
_RESERVED = set(FUNCTIONS) | set(CONSTANTS)


# --- numbers ----------------------------------------------------------------------------------
def parse_number(name: str, value: Any) -> float:
    """A finite real number from a number or a constant expression text such as ``"2*pi"``."""
    if isinstance(value, bool):
        raise InvalidInputError(name, value, "a real number")
    if isinstance(value, int | float):
        out = float(value)
    elif isinstance(value, str):
        try:
            expr = parse_expression(value, {})
            out = float(expr)
        except (EndoikError, TypeError, ValueError) as exc:
            raise InvalidInputError(name, value, "a real number or a constant expression "
                                    "such as '2*pi'") from exc
    else:
        raise InvalidInputError(name, value, "a real number")
    if not math.isfinite(out):
        raise InvalidInputError(name, value, "a finite real number")
    return out


# --- TOML model files -------------------------------------------------------------------------
def _names(where: str, value: Any) -> list[str]:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(s, str) for s in value):
        raise ModelError(f"{where}: expected a list of symbol names (strings), got {value!r}")
    for s in value:
        if not s.isidentifier() or s.startswith("_"):
            raise ModelError(f"{where}: {s!r} is not a valid symbol name (letters, digits, _)")
        if s in _RESERVED:
            raise ModelError(f"{where}: {s!r} is a function or constant name; choose another")
    return list(value)


def model_from_dict(data: Mapping[str, Any], *, source: str = "model") -> Model:
    """A :class:`~endoik.Model` from the ``[model]`` table of a model file (already parsed).

    Every error names ``source`` and the offending key (``G[1][0]``, ``params.l1``, ...).
    """
    if not isinstance(data, Mapping):
        raise ModelError(f"{source}: expected a [model] table, got {data!r}")
    known = {"name", "description", "q", "u", "x", "params", "G", "k"}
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
    syms = {s: sp.Symbol(s, real=True) for s in (*qn, *un, *xn, *pn)}
    values: dict[sp.Symbol, float] = {}
    for s in pn:
        val = params[s]
        if isinstance(val, bool) or not isinstance(val, int | float) or not math.isfinite(val):
            raise ModelError(f"{source}: [model].params.{s}: expected a finite number, got "
                             f"{val!r}")
        values[syms[s]] = float(val)
    allowed_G = {s: syms[s] for s in (*qn, *pn)}
    allowed_k = {s: syms[s] for s in (*qn, *xn, *pn)}

    def expr(where: str, text: Any, allowed: Mapping[str, sp.Symbol]) -> sp.Expr:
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

    k_raw = data["k"]
    if not isinstance(k_raw, list) or not k_raw:
        raise ModelError(f"{source}: [model].k: expected a non-empty list of expression "
                         f"strings, got {k_raw!r}")
    k = sp.Matrix([expr(f"k[{i}]", e, allowed_k) for i, e in enumerate(k_raw)])
    G_raw = data.get("G")
    if qn:
        if not isinstance(G_raw, list) or len(G_raw) != len(qn):
            raise ModelError(f"{source}: [model].G: expected {len(qn)} rows (one per q), got "
                             f"{G_raw!r}")
        rows = []
        for i, row in enumerate(G_raw):
            if not isinstance(row, list) or len(row) != len(un):
                raise ModelError(f"{source}: [model].G[{i}]: expected {len(un)} entries (one "
                                 f"per u), got {row!r}")
            rows.append([expr(f"G[{i}][{j}]", e, allowed_G) for j, e in enumerate(row)])
        G: Any = sp.Matrix(rows)
    else:
        if G_raw not in (None, []):
            raise ModelError(f"{source}: [model].G: a stationary arm (q empty) has no G")
        G = None
    try:
        return Model(q=[syms[s] for s in qn], u=[syms[s] for s in un],
                     x=[syms[s] for s in xn], G=G, k=k, params=values, name=name,
                     description=description)
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from None


def _read_toml(path: str | Path, what: str) -> dict[str, Any]:
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError(what, str(p), "an existing TOML file")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(what, str(p), f"valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(what, str(p), f"a readable TOML file ({exc})") from None


def load_model(path: str | Path) -> Model:
    """Read a TOML model file (format in the module docstring) into a :class:`~endoik.Model`."""
    data = _read_toml(path, "model file")
    if set(data) != {"model"}:
        raise ModelError(f"{path}: expected exactly one table [model], got keys "
                         f"{sorted(data)}")
    return model_from_dict(data["model"], source=str(path))


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def model_to_toml(model: Model) -> str:
    """The TOML model file text of ``model`` (readable back by :func:`load_model`)."""
    if not isinstance(model, Model):
        raise InvalidInputError("model", model, "an endoik.Model")

    def names(seq: Sequence[sp.Symbol]) -> str:
        return "[" + ", ".join(_toml_str(str(s)) for s in seq) + "]"

    lines = ["[model]", f"name = {_toml_str(model.name)}"]
    if model.description:
        lines.append(f"description = {_toml_str(model.description)}")
    lines += [f"q = {names(model.q)}", f"u = {names(model.u)}", f"x = {names(model.x)}"]
    params = ", ".join(f"{s} = {model.params[s]!r}" for s in model.param_symbols)
    lines.append(f"params = {{ {params} }}" if params else "params = {}")
    if model.n:
        rows = ", ".join("[" + ", ".join(_toml_str(sp.sstr(model.G[i, j]))
                                         for j in range(model.m)) + "]"
                         for i in range(model.n))
        lines.append(f"G = [{rows}]")
    lines.append("k = [" + ", ".join(_toml_str(sp.sstr(e)) for e in model.k) + "]")
    return "\n".join(lines) + "\n"


# --- model specs ------------------------------------------------------------------------------
def _load_factory(spec: str) -> Model:
    file, _, func = spec.rpartition(":")
    path = Path(file)
    if not path.is_file():
        raise InvalidInputError("model", spec, f"file.py:factory with an existing file "
                                f"({file} not found)")
    if not func.isidentifier():
        raise InvalidInputError("model", spec, "file.py:factory with a function name after ':'")
    name = f"_endoik_user_{abs(hash(str(path.resolve())))}"
    loader = importlib.util.spec_from_file_location(name, path)
    if loader is None or loader.loader is None:
        raise InvalidInputError("model", spec, "a Python file that can be imported")
    module = importlib.util.module_from_spec(loader)
    sys.modules[name] = module
    loader.loader.exec_module(module)
    factory = getattr(module, func, None)
    if not callable(factory):
        raise InvalidInputError("model", spec, f"a function {func!r} defined in {file}")
    model = factory()
    if not isinstance(model, Model):
        raise InvalidInputError("model", spec, f"{func}() to return an endoik.Model, it returned "
                                f"{type(model).__name__}")
    return model


def resolve_model(spec: str, *, lengths: Sequence[float] | None = None,
                  params: Mapping[str, float] | None = None, base: Path | None = None) -> Model:
    """The model named by ``spec``: a catalogue name, ``file.toml`` or ``file.py:factory``.

    ``lengths`` builds the planar arm with those links (planar-arm only); ``params`` sets
    parameter values (:meth:`~endoik.Model.with_params`). Relative file names are taken
    relative to ``base`` (for example the folder of a problem file).
    """
    if not isinstance(spec, str) or not spec:
        raise InvalidInputError("model", spec, "a model name, file.toml or file.py:factory")

    def rel(p: str) -> str:
        return str(base / p) if base is not None and not Path(p).is_absolute() else p

    if spec.endswith(".toml"):
        model = load_model(rel(spec))
    elif ".py:" in spec:
        model = _load_factory(rel(spec))
    elif spec in CATALOGUE:
        kwargs: dict[str, Any] = {}
        if lengths is not None:
            kwargs["lengths"] = list(lengths)
        if lengths is not None and spec != "planar-arm":
            raise InvalidInputError("lengths", list(lengths), "no --lengths except with "
                                    "planar-arm")
        model = CATALOGUE[spec].factory(**kwargs)
    else:
        raise ChoiceError("model", spec, [*sorted(CATALOGUE), "FILE.toml", "FILE.py:FACTORY"])
    if lengths is not None and spec not in CATALOGUE:
        raise InvalidInputError("lengths", list(lengths), "no --lengths except with planar-arm")
    if params:
        names = sorted(str(s) for s in model.params)
        for key in params:
            if key not in names:
                raise InvalidInputError("params", key, f"a parameter of {model.name}: "
                                        + (", ".join(names) if names else "it has none"))
        values = {k: parse_number(f"params.{k}", v) for k, v in params.items()}
        model = model.with_params(**values)
    return model


# --- bases ------------------------------------------------------------------------------------
def default_basis(model: Model) -> tuple[str, int | None, float]:
    """``(kind, size, T)`` used when none is given: the paper's ``{1, sin t}`` on ``T = 2 pi``
    for ``chained-form``, a first-order Fourier basis (``{1, sin wt, cos wt}``) on ``T = 1``
    for every other platform."""
    if model.name == "chained-form":
        return "paper", None, _T_PAPER
    return "fourier", 1, 1.0


def platform_basis(model: Model, kind: str | None = None, size: int | None = None,
                   T: float | None = None) -> Basis | None:
    """The basis of a problem for ``model``: :func:`default_basis` with any of ``kind``,
    ``size`` and ``T`` overriding it (a new ``kind`` drops the default size); None for a
    stationary arm."""
    if model.n == 0:
        return None
    kind0, size0, T0 = default_basis(model)
    if kind is not None:
        kind0, size0 = kind, None
    return make_basis(kind0, size0 if size is None else size, T0 if T is None else T)


def make_basis(kind: str, size: int | None, T: float) -> Basis:
    """A control basis by kind name (one of :data:`BASIS_KINDS`), size and horizon ``T``."""
    if kind not in BASIS_KINDS:
        raise ChoiceError("basis", kind, BASIS_KINDS)
    if kind == "paper":
        if size is not None:
            raise InvalidInputError("basis_size", size, "no size with basis 'paper' ({1, sin t})")
        return Basis.from_functions([sp.Integer(1), sp.sin(_t)], t=_t, T=T)
    if size is None:
        size = 1 if kind != "piecewise" else 4
    if kind == "fourier":
        return Basis.fourier(size, T=T)
    if kind == "legendre":
        return Basis.legendre(size, T=T)
    return Basis.piecewise_constant(size, T=T)


# --- problem files ----------------------------------------------------------------------------
def load_problem_file(path: str | Path) -> dict[str, Any]:
    """The options of a problem file (TOML, keys of :data:`PROBLEM_KEYS`) as a dictionary.

    Keys may be written with dashes or underscores (``max-iter`` or ``max_iter``); unknown
    keys are refused, naming the valid ones. A relative model file name is resolved against
    the problem file's folder (see ``resolve_model(base=...)``).
    """
    data = _read_toml(path, "problem")
    out: dict[str, Any] = {}
    for key, val in data.items():
        norm = key.replace("-", "_")
        if norm not in PROBLEM_KEYS:
            raise InvalidInputError("problem", f"{path}: key {key!r}",
                                    "keys among " + ", ".join(sorted(PROBLEM_KEYS)))
        out[norm] = val
    return out
