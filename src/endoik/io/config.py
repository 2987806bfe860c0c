"""Configuration: model files, model specs, bases by name, problem files, one problem builder.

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

A stationary arm leaves ``q``, ``u`` and ``G`` out (or empty). A *problem file* holds the
options of ``endoik solve`` as top-level keys (see :data:`PROBLEM_KEYS`). A *model spec*
names a model: a catalogue name (``chained-form``), a TOML model file (``robot.toml``) or a
Python factory (``path/to/file.py:factory``). A factory spec **runs the Python file** (it is
imported, as ``python file.py`` would run it): name only files you trust.

:func:`build_problem` turns the problem options (``model``, ``lengths``, ``params``,
``basis``, ``basis_size``, ``T``, ``steps``, ``q0``, ``metric``) into a
:class:`~endoik.Problem`; the command line and sweeps both use it, so a key means the same
everywhere. ``basis_size`` is always the number of basis functions per control, ``b``.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import json
import math
import sys
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from endoik import _validate as v
from endoik.errors import ChoiceError, EndoikError, InvalidInputError, InvalidTypeError, ModelError
from endoik.expressions import CONSTANTS, FUNCTIONS, check_name, parse_expression, parse_number
from endoik.models import CATALOGUE, CatalogueEntry
from endoik.problem.basis import Basis
from endoik.problem.model import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = [
    "BASIS_KINDS",
    "DEFAULT_BASIS",
    "PROBLEM_KEYS",
    "SOLVER_KEYS",
    "basis_name",
    "build_problem",
    "check_solver",
    "default_basis",
    "load_model",
    "load_problem_file",
    "make_basis",
    "model_from_dict",
    "model_sources",
    "model_to_toml",
    "parse_number",
    "parse_target",
    "platform_basis",
    "relabel",
    "resolve_model",
]

#: Basis kinds by name, the names of :attr:`endoik.Basis.kind` (``paper`` is the paper's
#: ``{1, sin t}`` of Section 5.2, a :meth:`~endoik.Basis.from_functions` basis of 2 functions).
#: Every size is the number of functions per control ``b``: ``fourier`` takes an odd size
#: ``2K+1`` (order K), ``legendre`` size ``degree+1``, ``piecewise`` one per piece.
BASIS_KINDS = ("paper", "fourier", "legendre", "piecewise", "rest", "rest-smooth")
#: The basis of a platform whose catalogue entry names none: ``(kind, size, T)``, a
#: first-order Fourier basis ``{1, sin wt, cos wt}`` on ``T = 1``.
DEFAULT_BASIS: tuple[str, int, float] = ("fourier", 3, 1.0)
#: Size of each kind when a kind is given without one.
_DEFAULT_SIZE = {"paper": 2, "fourier": 3, "legendre": 2, "piecewise": 4, "rest": 4,
                 "rest-smooth": 4}

#: Keys of a problem file, with the kind of value each takes.
PROBLEM_KEYS: dict[str, str] = {
    "model": "a model spec: catalogue name, file.toml or file.py:factory",
    "lengths": "a list of link lengths (planar-arm)",
    "params": "a table of model parameter values, e.g. { l1 = 1.0 }",
    "target": "a list of r numbers; for a pose task a 4x4 pose ([[...], ...], 4 rows), 16 "
              "numbers (row-major), 6 numbers x y z roll pitch yaw, or { xyz = [...], "
              "rpy = [...] }",
    "c0": "a list of s numbers",
    "q0": "a list of n numbers",
    "basis": "one of " + ", ".join(BASIS_KINDS),
    "basis_size": "an integer: basis functions per control",
    "T": "a positive number (or text such as '2*pi')",
    "steps": "an integer",
    "metric": "'coefficients' or 'L2'",
    "kappa": "a positive number",
    "h": "a positive number",
    "tol": "a positive number",
    "max_iter": "an integer",
    "inverse": "'sri', 'pinv' or 'transpose'",
    "step": "'fixed' or 'adaptive'",
    "restarts": "an integer: more starts within the joint limits where the first does not "
                "converge",
    "constraints": "a table of constraints along the motion: control_bounds, joint_limits, "
                   "state_bounds, obstacles (see docs/constraints.md)",
    "objective": "'min-norm' or a table { kind = 'min-norm', ref = [...], weight = ... }",
}
#: Keys that describe the problem (what :func:`build_problem` reads).
BUILD_KEYS = ("model", "lengths", "params", "basis", "basis_size", "T", "steps", "q0", "metric",
              "constraints")
#: Solver settings shared by problem files and sweeps, checked by :func:`check_solver`.
SOLVER_KEYS = ("kappa", "h", "tol", "max_iter", "inverse", "step", "h_max", "grow", "shrink",
               "h_min", "rcond", "div_bound", "time_limit", "verify", "max_refinements",
               "restarts")
INVERSES = ("sri", "pinv", "transpose")
STEPS = ("fixed", "adaptive")
#: Largest accepted ``max_iter`` (as :func:`endoik.solve`).
MAX_ITER = 10_000_000
_T_PAPER = 2 * math.pi
_RESERVED = set(FUNCTIONS) | set(CONSTANTS)


def relabel(exc: InvalidInputError, parameter: str) -> InvalidInputError:
    """A copy of ``exc`` (same class) naming ``parameter`` instead of ``exc.parameter``."""
    new = type(exc).__new__(type(exc))
    new.__dict__.update(exc.__dict__)
    new.parameter = parameter
    text = str(exc)
    prefix = f"{exc.parameter}: "
    new.args = (parameter + ": " + (text[len(prefix):] if text.startswith(prefix) else text),)
    new.__cause__ = exc.__cause__
    return new


# --- numbers ----------------------------------------------------------------------------------
# parse_number, the one number parser, lives beside the grammar it uses (endoik.expressions).


def _numbers(name: str, value: Any) -> list[float]:
    if isinstance(value, int | float | str) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list | tuple) or not value:
        raise InvalidTypeError(name, value, "a list of numbers")
    return [parse_number(name, x) for x in value]


#: How a pose target may be written (on the command line and in problem files).
POSE_FORMS = ("16 numbers (a 4x4 homogeneous pose, row-major), 6 numbers x y z roll pitch yaw "
              "(metres, radians; URDF's fixed-axis rpy: R = Rz(yaw) Ry(pitch) Rx(roll)), or "
              "the 4x4 matrix as 4 rows")


def parse_target(problem: Any, value: Any, name: str = "target") -> Any:
    """The flat target of ``problem`` (checked by :meth:`~endoik.Problem.target`) from what a
    command line or a problem file gives.

    Any task takes its flat vector (``problem.dim`` numbers; for a pose task the 12 values
    ``(p, R row-major)`` that a result's ``target`` holds). A pose task (x, y, z and a
    rotation, such as TIAGo's) also takes 16 numbers, a 4x4 homogeneous pose row-major; 4
    rows of 4 numbers; 6 numbers ``x y z roll pitch yaw``; or a table ``{xyz = [...], rpy =
    [...]}``, with URDF's fixed-axis roll-pitch-yaw angles in radians (``R = Rz(yaw)
    Ry(pitch) Rx(roll)``, :func:`endoik.problem.tasks.pose_from_xyz_rpy`). A matrix that is not a
    rigid transform is refused by :func:`endoik.problem.tasks.validate_pose`.
    """
    import numpy as np

    from endoik.errors import ShapeError
    from endoik.problem.tasks import pose_from_xyz_rpy

    task = getattr(problem, "task", None)
    pose = task is not None and task.is_pose
    size = task.target_size if task is not None else problem.r
    if isinstance(value, Mapping):
        if not pose:
            raise InvalidTypeError(name, dict(value), f"a list of {problem.dim} numbers (a "
                                   "table {xyz, rpy} is a pose, and this task has none)")
        extra = sorted(set(value) - {"xyz", "rpy"})
        if extra or "xyz" not in value:
            raise InvalidInputError(name, dict(value), "a table { xyz = [x, y, z], rpy = "
                                    "[roll, pitch, yaw] } (rpy optional, default 0 0 0)")
        return problem.target(pose_from_xyz_rpy(_numbers(f"{name}.xyz", value["xyz"]),
                                                _numbers(f"{name}.rpy",
                                                         value.get("rpy", [0, 0, 0])), name),
                              name)
    if isinstance(value, list | tuple) and value and all(isinstance(r, list | tuple)
                                                         for r in value):
        rows = [_numbers(f"{name}[{i}]", r) for i, r in enumerate(value)]
        if len({len(r) for r in rows}) != 1:
            raise ShapeError(name, value, "rows of equal length (a 4x4 pose: 4 rows of 4)")
        return problem.target(np.array(rows), name)
    nums = _numbers(name, value)
    if pose and len(nums) == 16 and size != 16:
        return problem.target(np.array(nums).reshape(4, 4), name)
    if pose and len(nums) == 6 and size != 6:
        return problem.target(pose_from_xyz_rpy(nums[:3], nums[3:], name), name)
    if pose and len(nums) != size:
        raise ShapeError(name, nums, f"a pose: {POSE_FORMS}; or the flat target of {size} "
                         f"numbers (p, R row-major)")
    return problem.target(nums, name)  # a list: its error message shows the numbers


# --- TOML model files -------------------------------------------------------------------------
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
    """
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
    if len(k_raw) > v.MAX_DIM:
        raise ModelError(f"{source}: [model].k: {len(k_raw)} task coordinates; at most "
                         f"{v.MAX_DIM}")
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
        from endoik._io import read_regular

        return tomllib.loads(read_regular(p, 16 << 20).decode())
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError(what, str(p), f"valid TOML ({exc})") from None
    except RecursionError:
        raise InvalidInputError(what, str(p), "valid TOML that can be read (tables or arrays "
                                "nested too deeply)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError(what, str(p), f"a readable TOML file ({exc})") from None


def _kind_of(data: Mapping[str, Any]) -> str:
    """What a parsed TOML file looks like: a model, sweep or problem file."""
    if set(data) == {"model"} and isinstance(data["model"], Mapping):
        return "a model file (one [model] table)"
    if set(data) & {"problem", "solver", "sweep"} and all(isinstance(v_, Mapping)
                                                          for v_ in data.values()):
        return "a sweep file (tables [problem], [solver], [sweep]; run it with endoik sweep)"
    return "a problem file (top-level keys such as model = ..., target = [...])"


def load_model(path: str | Path) -> Model:
    """Read a TOML model file (format in the module docstring) into a :class:`~endoik.Model`."""
    data = _read_toml(path, "model file")
    if set(data) != {"model"}:
        raise ModelError(f"{path}: expected a model file with exactly one table [model], got "
                         f"keys {sorted(data)}: this looks like {_kind_of(data)}")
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
    naming it."""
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


# --- model specs ------------------------------------------------------------------------------
def _spec_path(spec: str, base: Path | None) -> tuple[Path, str]:
    """``(file, factory)`` of a file spec (factory empty for TOML), relative to ``base``."""
    file, func = (spec.rpartition(":")[0], spec.rpartition(":")[2]) if ".py:" in spec \
        else (spec, "")
    path = Path(file)
    if base is not None and not path.is_absolute():
        path = base / path
    return path, func


def _load_factory(spec: str, path: Path, func: str) -> Model:
    """Import ``path`` (this runs its code) and call ``func()``."""
    if not path.is_file():
        raise InvalidInputError("model", spec, f"file.py:factory with an existing file "
                                f"({path} not found)")
    if not func.isidentifier():
        raise InvalidInputError("model", spec, "file.py:factory with a function name after ':'")
    name = f"_endoik_user_{hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:16]}"
    loader = importlib.util.spec_from_file_location(name, path)
    if loader is None or loader.loader is None:
        raise InvalidInputError("model", spec, "a Python file that can be imported")
    module = importlib.util.module_from_spec(loader)
    sys.modules[name] = module
    try:
        loader.loader.exec_module(module)
    except Exception as exc:  # the user's file: a syntax error, a missing import, a raise
        sys.modules.pop(name, None)
        raise InvalidInputError("model", spec, f"a Python file that runs ({_raised(exc)})"
                                ) from exc
    factory = getattr(module, func, None)
    if not callable(factory):
        raise InvalidInputError("model", spec, f"a function {func!r} defined in {path}")
    try:
        model = factory()
    except EndoikError:
        raise
    except Exception as exc:  # the user's factory raised
        raise InvalidInputError("model", spec, f"{func}() to return an endoik.Model; it raised "
                                f"{_raised(exc)}") from exc
    if not isinstance(model, Model):
        raise InvalidInputError("model", spec, f"{func}() to return an endoik.Model, it returned "
                                f"{type(model).__name__}")
    return model


def _raised(exc: BaseException) -> str:
    """``Type: message`` of an exception raised by a user's code, on one line."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text[:300]}" if text else type(exc).__name__


def model_sources(spec: str, base: Path | None = None) -> list[Path]:
    """The files a model spec reads (the TOML file or the Python file), for digests."""
    if not isinstance(spec, str) or spec in CATALOGUE:
        return []
    if spec.endswith(".toml") or ".py:" in spec:
        return [_spec_path(spec, base)[0]]
    return []


def _check_spec(spec: Any) -> str:
    if isinstance(spec, Mapping):  # a robot's own file is resolved before (see _resolve)
        raise InvalidTypeError("model", "a [model] table", "a model spec (name, file.toml or "
                               "file.py:factory); a [model] table belongs in a model file, "
                               "given to endoik solve as MODEL")
    if not isinstance(spec, str) or not spec:
        raise InvalidTypeError("model", spec, "a model name, file.toml or file.py:factory")
    return spec


def _with_params(model: Model, entry: CatalogueEntry | None, lengths: list[float] | None,
                 params: Mapping[str, Any]) -> Model:
    names = sorted(str(s) for s in model.params)
    values: dict[str, float] = {}
    for key, val in params.items():
        if key not in names:
            raise InvalidInputError("params", key, f"a parameter of {model.name}: "
                                    + (", ".join(names) if names else "it has none"))
        values[key] = parse_number(f"params.{key}", val)
    if entry is not None:
        # the factory checks its own arguments (l1 > 0, ...): build through it where it takes
        # the parameters by name, so that --param l1=-1 is refused as the factory refuses it
        accepted = inspect.signature(entry.factory).parameters
        kwargs: dict[str, Any] = {k: val for k, val in values.items() if k in accepted}
        if lengths is not None:
            kwargs["lengths"] = lengths
        if kwargs:
            try:
                model = entry.factory(**kwargs)
            except InvalidInputError as exc:
                raise relabel(exc, f"params.{exc.parameter}" if exc.parameter in values
                              else exc.parameter) from None
    try:
        return model.with_params(**values)
    except ModelError as exc:
        raise InvalidInputError("params", dict(values), str(exc)) from None


def _resolve(spec: Any, lengths: Any, params: Any, base: Path | None
             ) -> tuple[Model, CatalogueEntry | None]:
    from endoik.models.robotspec import is_robot_spec, robot_from_spec

    if is_robot_spec(spec):  # {urdf = FILE, tip = LINK, ...} or {dh = FILE, ...}
        if lengths is not None:
            raise InvalidInputError("lengths", lengths, "no --lengths except with planar-arm")
        model = robot_from_spec(spec, base)
        return (_with_params(model, None, None, params) if params else model), None
    spec = _check_spec(spec)
    lens = None if lengths is None else _numbers("lengths", lengths)
    if params is not None and not isinstance(params, Mapping):
        raise InvalidTypeError("params", params, "a table of NAME = number")
    entry = CATALOGUE.get(spec)
    if spec.endswith(".toml"):
        model = load_model(_spec_path(spec, base)[0])
    elif ".py:" in spec:
        model = _load_factory(spec, *_spec_path(spec, base))
    elif entry is not None:
        if lens is not None and spec != "planar-arm":
            raise InvalidInputError("lengths", lens, "no --lengths except with planar-arm")
        model = entry.factory(**({"lengths": lens} if lens is not None else {}))
    else:
        raise ChoiceError("model", spec, [*sorted(CATALOGUE), "FILE.toml", "FILE.py:FACTORY"])
    if lens is not None and entry is None:
        raise InvalidInputError("lengths", lens, "no --lengths except with planar-arm")
    if params:
        model = _with_params(model, entry, lens, params)
    return model, entry


def resolve_model(spec: str, *, lengths: Sequence[float] | None = None,
                  params: Mapping[str, Any] | None = None, base: Path | None = None) -> Model:
    """The model named by ``spec``: a catalogue name, ``file.toml`` or ``file.py:factory``.

    ``lengths`` builds the planar arm with those links (planar-arm only); ``params`` sets
    parameter values, checked as the catalogue factory checks them (``l1 > 0``) and against
    the parameter symbols' assumptions (a positive symbol takes a positive value). Relative
    file names are taken relative to ``base`` (for example the folder of a problem file). A
    ``file.py:factory`` spec imports, hence runs, that file.
    """
    return _resolve(spec, lengths, params, base)[0]


# --- bases ------------------------------------------------------------------------------------
def default_basis(entry: CatalogueEntry | str | None) -> tuple[str, int, float]:
    """``(kind, size, T)`` used when none is given: the catalogue entry's own basis (the
    paper's ``{1, sin t}`` on ``T = 2 pi`` for ``chained-form``), else
    :data:`DEFAULT_BASIS` (also for every model that is not from the catalogue, whatever its
    name). ``entry`` is a catalogue entry, a catalogue name, or None."""
    if isinstance(entry, str):
        entry = CATALOGUE.get(entry)
    if isinstance(entry, CatalogueEntry) and entry.basis is not None:
        return entry.basis
    return DEFAULT_BASIS


def _size(size: Any, kind: str) -> int:
    if isinstance(size, bool) or not isinstance(size, int):
        raise InvalidTypeError("basis_size", size, "an integer: basis functions per control")
    if kind == "paper":
        if size != 2:
            raise InvalidInputError("basis_size", size, "2 with basis 'paper' ({1, sin t}) or "
                                    "no size")
        return 2
    if kind == "fourier" and (size < 1 or size % 2 == 0):
        raise InvalidInputError("basis_size", size, "an odd number of functions 2K+1 >= 1 "
                                "with basis 'fourier' ({1, sin wt, cos wt, ...})")
    return v.integer("basis_size", size, low=1, high=v.MAX_BASIS)


def make_basis(kind: str, size: int | None, T: float) -> Basis:
    """A control basis by kind name (one of :data:`BASIS_KINDS`), size (functions per
    control; None for the kind's default) and horizon ``T``."""
    if not isinstance(kind, str) or kind not in BASIS_KINDS:
        raise ChoiceError("basis", kind, BASIS_KINDS)
    b = _DEFAULT_SIZE[kind] if size is None else _size(size, kind)
    T = v.real("T", T, low=0.0, low_open=True)
    if kind == "paper":
        t = sp.Symbol("t", real=True)
        return Basis.from_functions([sp.Integer(1), sp.sin(t)], t=t, T=T)
    if kind == "fourier":
        return Basis.fourier((b - 1) // 2, T=T)
    if kind == "legendre":
        return Basis.legendre(b - 1, T=T)
    if kind in ("rest", "rest-smooth"):  # controls zero at 0 and T (and their rates: smooth)
        return Basis.at_rest(b, T=T, smooth=kind == "rest-smooth")
    return Basis.piecewise_constant(b, T=T)


def basis_name(basis: Basis | None) -> str | None:
    """The :data:`BASIS_KINDS` name of ``basis`` (``paper`` for the paper's functions), or
    None when it has none (other functions, or no basis)."""
    if basis is None:
        return None
    if basis.kind == "functions":
        return "paper" if basis.function_texts == ("1", "sin(t)") else None
    return basis.kind if basis.kind in BASIS_KINDS else None


def _choose(model: Model, entry: CatalogueEntry | None, kind: Any, size: Any, T: Any
            ) -> tuple[str, int, float]:
    """``(kind, b, T)``: the default basis of ``model`` with the given values overriding it."""
    kind0, size0, T0 = default_basis(entry)
    if kind is not None:
        if not isinstance(kind, str) or kind not in BASIS_KINDS:
            raise ChoiceError("basis", kind, BASIS_KINDS)
        if kind != kind0:
            kind0, size0 = kind, _DEFAULT_SIZE[kind]
    b = _size(size0 if size is None else size, kind0)
    T = T0 if T is None else v.real("T", T, low=0.0, low_open=True)
    return kind0, b, T


def platform_basis(model: Model, kind: str | None = None, size: int | None = None,
                   T: float | None = None, *, entry: CatalogueEntry | None = None
                   ) -> Basis | None:
    """The basis of a problem for ``model``: :func:`default_basis` with any of ``kind``,
    ``size`` (functions per control) and ``T`` overriding it (a new ``kind`` takes that
    kind's default size); None for a stationary arm."""
    if model.n == 0:
        return None
    return make_basis(*_choose(model, entry, kind, size, T))


# --- one problem builder ----------------------------------------------------------------------
def build_problem(options: Mapping[str, Any], *, base: Path | None = None) -> Any:
    """The :class:`~endoik.Problem` described by ``options`` (keys of :data:`BUILD_KEYS`).

    ``model`` (required) is a model spec, ``lengths`` and ``params`` adjust it, ``basis``,
    ``basis_size`` (functions per control) and ``T`` override the catalogue entry's default
    basis (:func:`default_basis`), ``steps``, ``q0`` and ``metric`` go to the Problem. Keys
    that mean nothing for a stationary arm (``basis``, ``basis_size``, ``T``, ``q0``,
    ``steps``, ``metric``) are refused for one. Numbers may be constant texts such as
    ``"2*pi"``. Errors name the key; relative file names are taken relative to ``base``.
    The memory the problem's tables need is checked before they are made.
    """
    from endoik.problem.problem import Problem

    extra = sorted(set(options) - set(BUILD_KEYS))
    if extra:
        raise ChoiceError("problem key", extra[0], BUILD_KEYS)
    if options.get("model") is None:
        raise InvalidInputError("model", None, "a model name, file.toml or file.py:factory")
    model, entry = _resolve(options["model"], options.get("lengths"), options.get("params"),
                            base)
    given = {k: options[k] for k in ("basis", "basis_size", "T", "q0", "steps", "metric")
             if options.get(k) is not None}
    cons = _constraints(options.get("constraints"), model)
    if model.n == 0:
        for key, val in given.items():
            raise InvalidInputError(key, val, f"nothing: {model.name} is a stationary arm "
                                    "(n = 0) without a platform, so it has no basis, horizon, "
                                    "start posture, RK4 steps or metric to choose")
        return Problem(model, constraints=cons)
    auto = given.get("T") == "auto"
    T = None if "T" not in given or auto else parse_number("T", given["T"])
    steps = v.integer("steps", given.get("steps", 200), low=1, high=v.MAX_STEPS)
    q0 = None if "q0" not in given else v.vector("q0", _numbers("q0", given["q0"]), model.n)
    metric = given.get("metric", "coefficients")
    rest = given.get("basis", "rest")
    if getattr(model, "robot", None) is not None and rest in ("rest", "rest-smooth"):
        # a robot's defaults (see Problem): controls at rest at 0 and T, its limits on, and,
        # without a horizon (or with T = "auto"), the motion timed to its speed limits
        from endoik.problem.robot import DEFAULT_HORIZON, DEFAULT_REST_ORDER

        b = _size(given.get("basis_size", DEFAULT_REST_ORDER), rest)
        v.check_problem_memory(steps=steps, b=b, model=model, names="steps and basis_size")
        basis = make_basis(rest, b, DEFAULT_HORIZON if T is None else T)
        return Problem(model, basis, q0=q0, steps=steps, metric=metric, constraints=cons,
                       T="auto" if T is None else None)
    if auto:
        raise InvalidInputError("T", "auto", f"a number: {model.name!r} is not a robot with "
                                "speed limits to time its motion to, or its basis is not a "
                                "rest basis")
    kind, b, T = _choose(model, entry, given.get("basis"), given.get("basis_size"), T)
    v.check_problem_memory(steps=steps, b=b, model=model, names="steps and basis_size")
    basis = make_basis(kind, b, T)
    return Problem(model, basis, q0=q0, steps=steps, metric=metric, constraints=cons)


def _constraints(value: Any, model: Any) -> list[Any]:
    """Constraints from a problem file's ``[constraints]`` table or the command line's texts."""
    from endoik import constraints as cn

    if value is None:
        return []
    if isinstance(value, Mapping):
        found = cn.constraints_from_dict(value, source="constraints")
    elif isinstance(value, (list, tuple)):
        found = [_constraint_text(t, model) if isinstance(t, str) else t for t in value]
    else:
        raise InvalidTypeError("constraints", value, "a table of constraints or a list of "
                               "constraint texts")
    given = list(value) if isinstance(value, (list, tuple)) else [None] * len(found)
    for con, text in zip(found, given, strict=False):
        if _constrains_nothing(con):
            raise InvalidInputError("constraints", text if isinstance(text, str) else
                                    con.describe(), "a constraint with a finite bound (lower= "
                                    "or upper=); as given it constrains nothing")
    return cn.resolve(found, model)


def _constraint_text(text: str, model: Any) -> Any:
    """A command-line constraint: ``joint-limits`` without ``lower=``/``upper=`` (or
    ``joint-limits model``) is the model's own limits (those of ``joints=`` if given); any
    other text as :func:`endoik.constraints.constraint_from_text` reads it."""
    from endoik import constraints as cn

    head, *pairs = text.split()
    if head not in ("joint-limits", "joint_limits"):
        return cn.constraint_from_text(text)
    keys = {p.partition("=")[0] for p in pairs if "=" in p}
    words = [p for p in pairs if "=" not in p]
    if keys & {"lower", "upper"} or (words and words != ["model"]):
        return cn.constraint_from_text(text)
    limits = dict(model.limits)
    joints = [j.strip() for p in pairs if p.startswith("joints=")
              for j in p.partition("=")[2].split(",") if j.strip()]
    if not limits:
        raise InvalidInputError("constraint", text, f"lower= and upper=: {model.name!r} "
                                "carries no joint limits of its own")
    missing = [j for j in joints if j not in limits]
    if missing:
        raise InvalidInputError("constraint", text, f"joints with limits in {model.name!r}: "
                                + ", ".join(limits) + f" ({missing[0]!r} has none)")
    names = joints or list(limits)
    return cn.JointLimits([limits[j][0] for j in names], [limits[j][1] for j in names],
                          joints=names)


def _constrains_nothing(con: Any) -> bool:
    """Whether a bound constraint has every bound infinite (it would hold for any motion)."""
    import numpy as np

    if getattr(con, "kind", None) not in ("joint_limits", "control_bounds", "state_bounds"):
        return False
    bounds = [getattr(con, "lower", None), getattr(con, "upper", None)]
    if any(b is None for b in bounds):  # no bound given: the library chooses (model limits)
        return False
    return bool(all(np.all(np.isinf(np.asarray(b, dtype=np.float64))) for b in bounds))


def check_solver(options: Mapping[str, Any]) -> dict[str, Any]:
    """Solver settings (keys of :data:`SOLVER_KEYS`) checked by the very checks of
    :func:`endoik.solve` (the strategies and the solver's own), before any solve; returns
    them with constant texts such as ``"1/2"`` read as numbers. Errors name the key."""
    from endoik.solve.solver import _settings

    extra = sorted(set(options) - set(SOLVER_KEYS))
    if extra:
        raise ChoiceError("solver key", extra[0], SOLVER_KEYS)
    out = {k: (val if k in ("inverse", "step", "verify", "max_iter", "max_refinements",
                            "restarts")
               else _number(k, val)) for k, val in options.items() if val is not None}
    if "restarts" in out:  # more starts where the first does not converge (endoik.solve)
        out["restarts"] = v.integer("restarts", out["restarts"], low=0, high=10_000)
    given = {k: out.get(k) for k in ("kappa", "h", "rcond", "h_max", "grow", "shrink",
                                     "h_min")}
    settings = _settings(out.get("inverse"), out.get("step"), tol=out.get("tol", 1e-6),
                         max_iter=out.get("max_iter", 10_000), div_bound=out.get("div_bound"),
                         time_limit=out.get("time_limit"), verify=out.get("verify", True),
                         max_refinements=out.get("max_refinements", 4), **given)
    out["inverse"] = settings.inverse.name
    # the step rule as resolved from what is given; with nothing of it given it stays unset,
    # for the solve's default (a sweep that varies h per row then gets the fixed step)
    if any(k in out for k in ("step", "h", "h_max", "grow", "shrink", "h_min")):
        out["step"] = settings.step.name
    return out


def _number(key: str, value: Any) -> Any:
    """A constant text (``"1/2"``) as a number; anything else as it is, for the checks."""
    return parse_number(key, value) if isinstance(value, str) else value


# --- problem files ----------------------------------------------------------------------------
def _read_json_problem(path: str | Path) -> dict[str, Any]:
    """A problem as JSON: the ``rerun`` block of a result (``endoik solve --json``) or an
    object of problem keys; null values are left out (an infinite bound was written so)."""
    p = Path(path)
    if not p.is_file():
        raise InvalidInputError("problem", str(p), "an existing TOML or JSON file")
    try:
        data = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InvalidInputError("problem", str(p), f"a readable JSON file ({exc})") from None
    if isinstance(data, Mapping) and isinstance(data.get("rerun"), Mapping):
        data = data["rerun"]
    if not isinstance(data, Mapping):
        raise InvalidInputError("problem", str(p), "a JSON object of problem keys, or a "
                                "result with a rerun block")
    return {k: val for k, val in data.items() if val is not None}


def load_problem_file(path: str | Path) -> dict[str, Any]:
    """The options of a problem file (TOML, keys of :data:`PROBLEM_KEYS`) as a dictionary.

    Keys may be written with dashes or underscores (``max-iter`` or ``max_iter``); unknown
    keys are refused, naming the file, the key and the valid ones. A relative model file name
    is resolved against the problem file's folder (see ``build_problem(base=...)``).
    """
    from endoik.models.robotspec import is_robot_spec

    data = _read_json_problem(path) if str(path).lower().endswith(".json") else \
        _read_toml(path, "problem")
    out: dict[str, Any] = {}
    tables = [k for k, val in data.items() if isinstance(val, Mapping)
              and k not in ("params", "constraints", "objective", "target")
              and not (k == "model" and is_robot_spec(val))]
    if tables:
        raise InvalidInputError("problem", str(path), f"a problem file of top-level keys; it "
                                f"holds the table [{tables[0]}], so it looks like "
                                f"{_kind_of(data)}")
    spelled: dict[str, str] = {}
    for key, val in data.items():
        norm = key.replace("-", "_")
        if norm not in PROBLEM_KEYS:
            raise ChoiceError(f"{path}: key", key, sorted(PROBLEM_KEYS))
        if norm in out:
            raise InvalidInputError(f"{path}: {key}", val, f"one setting of {norm} (it is "
                                    f"also set as {spelled[norm]!r})")
        out[norm] = val
        spelled[norm] = key
    return out
