"""Model expressions from text by a restricted grammar: data, never code.

SymPy's own string parsing (``sympify``, ``parse_expr``) evaluates Python, so a model file could
run anything. :func:`parse_expression` instead parses the text with :mod:`ast` and builds the
SymPy expression itself from an allow-list of node types: numbers, declared names, the
operators ``+ - * / **`` (and unary ``+ -``), calls of the functions in :data:`FUNCTIONS`, and
the constants in :data:`CONSTANTS`. Everything else is refused with an
:class:`~endoik.errors.ExpressionError` naming the offending part; nothing in the text is run.

Work is bounded before SymPy sees a number: every constant part is first evaluated in double
precision by :func:`magnitude` (a walk over the tree with :mod:`math`, never SymPy's
arbitrary-precision ``evalf``), and a constant beyond :data:`MAX_MAGNITUDE` (an exponent
tower such as ``exp(exp(100))``) or without a real value (``asin(2)``) is refused; SymPy
would otherwise spend minutes in ``mpmath`` printing or comparing it. Text whose Unicode
compatibility form differs from itself (``ｓｉｎ``, the ligature ``ﬁ``) is refused, because
Python's parser would silently fold it into another name. :func:`check_tree` bounds the size
and depth of expressions given as SymPy objects in the same way.
"""

from __future__ import annotations

import ast
import math
import re
import unicodedata
from collections.abc import Callable, Iterable, Mapping
from functools import lru_cache
from typing import TYPE_CHECKING, Any

from endoik._lazy import LazyMapping
from endoik.errors import EndoikError, ExpressionError, InvalidInputError, InvalidTypeError

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = [
    "CONSTANTS",
    "FUNCTIONS",
    "MAX_DEPTH",
    "MAX_DIGITS",
    "MAX_LENGTH",
    "MAX_MAGNITUDE",
    "MAX_NODES",
    "MAX_TREE_DEPTH",
    "MAX_TREE_NODES",
    "check_name",
    "check_tree",
    "magnitude",
    "parse_expression",
    "parse_number",
]

#: Functions an expression may call, with their number of arguments (SymPy's own functions,
#: looked up when first called: listing the names imports nothing).
FUNCTIONS: Mapping[str, tuple[Callable[..., sp.Expr], int]] = LazyMapping(
    ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "exp",
     "log", "sqrt", "abs"),
    lambda: {
        "sin": (sp.sin, 1), "cos": (sp.cos, 1), "tan": (sp.tan, 1),
        "asin": (sp.asin, 1), "acos": (sp.acos, 1), "atan": (sp.atan, 1),
        "atan2": (sp.atan2, 2), "sinh": (sp.sinh, 1), "cosh": (sp.cosh, 1),
        "tanh": (sp.tanh, 1), "exp": (sp.exp, 1), "log": (sp.log, 1), "sqrt": (sp.sqrt, 1),
        "abs": (sp.Abs, 1)})
#: Named constants.
CONSTANTS: Mapping[str, sp.Expr] = LazyMapping(("pi", "E"), lambda: {"pi": sp.pi, "E": sp.E})
#: Longest accepted text, in characters.
MAX_LENGTH = 10_000
#: Deepest accepted nesting of operations.
MAX_DEPTH = 64
#: Most syntax nodes in one expression.
MAX_NODES = 10_000
#: Most decimal digits of any exact number met while building (bounds ``2**2**2**99``).
MAX_DIGITS = 400
#: Largest magnitude of any constant part of an expression (double precision ends at 1.8e308).
MAX_MAGNITUDE = 1e300
#: Most nodes of the expressions of one model given as SymPy objects (all entries together).
MAX_TREE_NODES = 200_000
#: Deepest nesting of one expression given as a SymPy object.
MAX_TREE_DEPTH = 200

_BINARY = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_NAMES = {
    ast.BitXor: "'^' (use ** for powers)", ast.FloorDiv: "'//'", ast.Mod: "'%'",
    ast.MatMult: "'@'", ast.LShift: "'<<'", ast.RShift: "'>>'", ast.BitOr: "'|'",
    ast.BitAnd: "'&'", ast.Invert: "'~'", ast.Not: "'not'",
    ast.Attribute: "attribute access", ast.Subscript: "subscripts", ast.Lambda: "lambdas",
    ast.ListComp: "comprehensions", ast.SetComp: "comprehensions",
    ast.DictComp: "comprehensions", ast.GeneratorExp: "comprehensions",
    ast.Compare: "comparisons", ast.BoolOp: "'and'/'or'", ast.IfExp: "conditional expressions",
    ast.NamedExpr: "assignments", ast.Starred: "starred arguments", ast.JoinedStr: "strings",
    ast.List: "lists", ast.Tuple: "tuples", ast.Set: "sets", ast.Dict: "dictionaries",
    ast.Await: "'await'", ast.Yield: "'yield'", ast.YieldFrom: "'yield'", ast.Slice: "slices",
}


def _digits(value: sp.Expr) -> int:
    """Decimal digits of an exact number (numerator or denominator, whichever is longer)."""
    if isinstance(value, sp.Rational):
        p, q = abs(int(value.p)), int(value.q)
        return max(len(str(p)) if p < 10**MAX_DIGITS else MAX_DIGITS + 1,
                   len(str(q)) if q < 10**MAX_DIGITS else MAX_DIGITS + 1)
    return 0


#: A number as the grammar takes it: ASCII decimal digits, an optional decimal point and
#: exponent (the sign is an operator); the same syntax as every number endoik reads.
DECIMAL = re.compile(r"(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


class _Builder:
    """Walks the syntax tree, building SymPy objects node by node."""

    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol]) -> None:
        self.text = text
        self.symbols = symbols
        self.nodes = 0

    def part(self, node: ast.AST) -> str:
        seg = ast.get_source_segment(self.text, node) or ast.dump(node)[:60]
        seg = " ".join(seg.split())
        return repr(seg if len(seg) <= 60 else seg[:57] + "...")

    def fail(self, node: ast.AST, why: str) -> ExpressionError:
        return ExpressionError(f"expression {_clip(self.text)}: {why} in {self.part(node)}",
                               text=self.text, part=ast.get_source_segment(self.text, node))

    def checked(self, node: ast.AST, value: sp.Expr) -> sp.Expr:
        if _digits(value) > MAX_DIGITS:
            raise self.fail(node, f"a number with more than {MAX_DIGITS} digits")
        if value.has(sp.zoo, sp.nan, sp.oo, -sp.oo):
            raise self.fail(node, "an infinite or undefined value (division by zero?)")
        if value.has(sp.I):
            raise self.fail(node, "a complex value")
        for part in (value, *value.args):
            if isinstance(part, sp.Expr) and not part.free_symbols:
                why = _unbounded(part)
                if why:
                    raise self.fail(node, why)
        return value

    def build(self, node: ast.AST, depth: int) -> sp.Expr:
        self.nodes += 1
        if self.nodes > MAX_NODES:
            raise self.fail(node, f"more than {MAX_NODES} terms")
        if depth > MAX_DEPTH:
            raise self.fail(node, f"nesting deeper than {MAX_DEPTH}")
        if isinstance(node, ast.Constant):
            return self.constant(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, (ast.USub, ast.UAdd)):
                operand = self.build(node.operand, depth + 1)
                return self.checked(node, -operand if isinstance(node.op, ast.USub) else operand)
            raise self.fail(node, f"the operator {_NAMES.get(type(node.op), 'unknown')} "
                                  "is not allowed")
        if isinstance(node, ast.BinOp):
            return self.binary(node, depth)
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        what = _NAMES.get(type(node), f"'{type(node).__name__}' syntax")
        raise self.fail(node, f"{what} not allowed")

    def constant(self, node: ast.Constant) -> sp.Expr:
        value = node.value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            kind = ("strings" if isinstance(value, (str, bytes))
                    else f"{type(value).__name__} values")
            raise self.fail(node, f"{kind} not allowed")
        written = ast.get_source_segment(self.text, node)
        if written is not None and not DECIMAL.fullmatch(written):
            raise self.fail(node, "a number written otherwise than in decimal digits (no "
                                  "hexadecimal, octal or binary, no underscores)")
        if isinstance(value, int):
            if value.bit_length() > MAX_DIGITS * 3.33:
                raise self.fail(node, f"a number with more than {MAX_DIGITS} digits")
            return sp.Integer(value)
        if not math.isfinite(value):
            raise self.fail(node, "a number too large to be finite")
        if (value != 0.0 and abs(value) < _TINY) or (value == 0.0 and written is not None and
                                                      re.search(r"[1-9]",
                                                                re.split(r"[eE]", written)[0])):
            raise self.fail(node, f"a number that is 0 or at least {_TINY:.3g} in magnitude "
                                  "(it is subnormal or underflows)")
        return sp.Float(value)

    def name(self, node: ast.Name) -> sp.Expr:
        if node.id in self.symbols:
            return self.symbols[node.id]
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        if node.id in FUNCTIONS:
            raise self.fail(node, f"the function {node.id!r} used without arguments")
        declared = sorted(self.symbols) + sorted(CONSTANTS)
        raise self.fail(node, f"the undeclared name {node.id!r} (declared: "
                              f"{', '.join(declared) if declared else 'none'})")

    def binary(self, node: ast.BinOp, depth: int) -> sp.Expr:
        op = _BINARY.get(type(node.op))
        if op is None:
            raise self.fail(node, f"the operator {_NAMES.get(type(node.op), 'unknown')} "
                                  "is not allowed")
        if op == "**":
            a = self.build(node.left, depth + 1)
            b = self.build(node.right, depth + 1)
            self.power_guard(node, a, b)
            return self.checked(node, sp.Pow(a, b))
        # a chain ``t1 + t2 - t3 ...`` (or ``f1 * f2 / f3 ...``) is one level, however long:
        # walk its left spine in a loop rather than by recursion.
        family = ("+", "-") if op in ("+", "-") else ("*", "/")
        chain: list[tuple[str, ast.BinOp]] = []
        left: ast.AST = node
        while isinstance(left, ast.BinOp) and _BINARY.get(type(left.op)) in family:
            chain.append((_BINARY[type(left.op)], left))
            left = left.left
            self.nodes += 1
            if self.nodes > MAX_NODES:
                raise self.fail(node, f"more than {MAX_NODES} terms")
        value = self.build(left, depth + 1)
        for sym, part in reversed(chain):
            b = self.build(part.right, depth + 1)
            if sym == "+":
                value = sp.Add(value, b)
            elif sym == "-":
                value = sp.Add(value, -b)
            elif sym == "*":
                value = sp.Mul(value, b)
            else:
                if b.is_zero:
                    raise self.fail(part, "a division by zero")
                value = sp.Mul(value, sp.Pow(b, -1))
            value = self.checked(part, value)
        return value

    def power_guard(self, node: ast.BinOp, base: sp.Expr, exponent: sp.Expr) -> None:
        """Refuse powers SymPy would evaluate to enormous numbers before any work is done."""
        if not exponent.is_Number:
            return
        e = abs(float(exponent)) if _digits(exponent) <= 20 else math.inf
        if base.is_Number:
            size = abs(float(base)) if _digits(base) <= 300 else math.inf
            if isinstance(base, sp.Rational):
                size = max(abs(int(base.p)), int(base.q), 1)
            scale = math.log10(size) if size and size > 1 else 0.0
            if isinstance(base, sp.Float) and size and size < 1:
                scale = -math.log10(size) if size > 0 else 0.0
            if e * scale > MAX_DIGITS:
                raise self.fail(node, f"a power whose value has more than {MAX_DIGITS} digits")
        elif e > 1000:
            raise self.fail(node, "an exponent larger than 1000")

    def call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            what = _NAMES.get(type(node.func), "computed functions")
            raise self.fail(node, f"{what} not allowed; call one of {', '.join(FUNCTIONS)}")
        fname = node.func.id
        if fname not in FUNCTIONS or fname in self.symbols:
            raise self.fail(node, f"the function {fname!r} is not allowed; choose from "
                                  f"{', '.join(FUNCTIONS)}")
        if node.keywords:
            raise self.fail(node, f"keyword arguments not allowed ({fname} takes positional "
                                  "arguments)")
        func, arity = FUNCTIONS[fname]
        if len(node.args) != arity:
            raise self.fail(node, f"{fname} with {len(node.args)} arguments (expected {arity})")
        args = [self.build(a, depth + 1) for a in node.args]
        return self.checked(node, func(*args))


def _clip(text: str) -> str:
    one = " ".join(text.split())
    return repr(one if len(one) <= 80 else one[:77] + "...")


def parse_expression(text: str, symbols: Mapping[str, sp.Symbol]) -> sp.Expr:
    """A SymPy expression from ``text``, using only the declared ``symbols`` (name -> Symbol).

    The grammar: numbers, declared names, ``pi``, ``E``, ``+ - * / **``, unary minus, and calls
    ``sin cos tan asin acos atan atan2 sinh cosh tanh exp log sqrt abs``. Attribute access,
    subscripts, lambdas, comprehensions, keyword arguments, strings, undeclared names, powers
    with enormous values, text longer than :data:`MAX_LENGTH` characters and nesting deeper
    than :data:`MAX_DEPTH` raise :class:`~endoik.errors.ExpressionError`. The text is never
    evaluated: nothing in it runs.

    Parameters
    ----------
    text : str
        The expression.
    symbols : mapping
        Name -> SymPy symbol of every name the text may use.

    Returns
    -------
    sympy.Expr
        The expression.

    Raises
    ------
    ExpressionError
        Text outside the grammar, or beyond its limits.
    """
    if not isinstance(text, str):
        raise ExpressionError(f"expression: expected a string, got {type(text).__name__} "
                              f"{_clip(repr(text))}", text=None, part=None)
    for key, sym in symbols.items():
        if not isinstance(key, str) or not key.isidentifier():
            raise ExpressionError(f"symbols: names must be identifiers, got {key!r}")
        check_name(f"symbols[{key!r}]", key)
        if not isinstance(sym, sp.Symbol):
            raise ExpressionError(f"symbols[{key!r}]: expected a SymPy Symbol, got {sym!r}")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"expression {_clip(text)}: longer than {MAX_LENGTH} characters "
                              f"({len(text)})", text=text)
    if not text.strip():
        raise ExpressionError("expression: empty text", text=text)
    folded = _folding(text)
    if folded:
        raise ExpressionError(f"expression {_clip(text)}: {folded}", text=text, part=folded)
    # Python's own parser fails badly on very deep brackets: refuse them before parsing.
    if _bracket_depth(text) > MAX_DEPTH:
        raise ExpressionError(f"expression {_clip(text)}: brackets nested deeper than "
                              f"{MAX_DEPTH}", text=text)
    flat = " ".join(text.split())  # line breaks (multi-line TOML strings) are plain spaces
    if "#" in flat or "\\" in flat:
        raise ExpressionError(f"expression {_clip(text)}: comments and line continuations not "
                              "allowed (the character '#' or a backslash)", text=text)
    try:
        tree = ast.parse(flat, mode="eval")
    except SyntaxError as exc:
        where = f" at column {exc.offset}" if exc.offset else ""
        raise ExpressionError(f"expression {_clip(text)}: not valid syntax{where} "
                              f"({exc.msg})", text=text) from None
    except (ValueError, RecursionError, MemoryError) as exc:
        raise ExpressionError(f"expression {_clip(text)}: cannot be read ({exc})",
                              text=text) from None
    builder = _Builder(flat, symbols)
    try:
        return builder.build(tree.body, 0)
    except RecursionError:
        raise ExpressionError(f"expression {_clip(text)}: nested too deeply", text=text) from None


def _bracket_depth(text: str) -> int:
    depth = deepest = 0
    for ch in text:
        if ch in "([{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in ")]}":
            depth -= 1
    return deepest


# --- bounds on numbers, names and trees -------------------------------------------------------
def _folding(text: str) -> str:
    """Why ``text`` is not its own Unicode compatibility (NFKC) form, or ``""``."""
    if text.isascii() or unicodedata.normalize("NFKC", text) == text:
        return ""
    for ch in text:
        folded = unicodedata.normalize("NFKC", ch)
        if folded != ch:
            return (f"the character {ch!r} (U+{ord(ch):04X}), which Python reads as "
                    f"{folded!r}; write {folded!r} itself")
    return "text that Python reads differently after Unicode normalisation (NFKC)"


def check_name(where: str, name: str) -> None:
    """Refuse a symbol name that Python's parser would fold into another (``ﬁ`` -> ``fi``).

    Parameters
    ----------
    where : str
        Where the name is declared, for the message.
    name : str
        The symbol's name.

    Raises
    ------
    ExpressionError
        A name that NFKC normalisation changes.
    """
    why = _folding(name)
    if why:
        raise ExpressionError(f"{where}: the name {name!r} cannot be written in an expression: "
                              f"{why}", text=name, part=name)


@lru_cache(maxsize=1)
def _math1() -> dict[type, Callable[[float], float]]:
    """SymPy's functions of one argument and their floating-point counterparts."""
    return {sp.sin: math.sin, sp.cos: math.cos, sp.tan: math.tan, sp.asin: math.asin,
            sp.acos: math.acos, sp.atan: math.atan, sp.sinh: math.sinh, sp.cosh: math.cosh,
            sp.tanh: math.tanh, sp.exp: math.exp, sp.log: math.log, sp.Abs: abs}


def _approx(e: sp.Basic) -> float | None:
    """``e`` (no free symbols) in double precision by :mod:`math`, or None for a node type
    this walk does not know; raises OverflowError, ValueError or ZeroDivisionError."""
    stack: list[tuple[sp.Basic, bool]] = [(e, False)]
    values: dict[sp.Basic, float | None] = {}
    while stack:
        node, ready = stack.pop()
        if node in values:
            continue
        if not ready:
            stack.append((node, True))
            stack.extend((a, False) for a in node.args if a not in values)
            continue
        if isinstance(node, sp.Rational):
            p, q = int(node.p), int(node.q)
            if max(abs(p), q).bit_length() > 1100:
                raise OverflowError("too many digits")
            values[node] = p / q
        elif isinstance(node, (sp.Float, sp.NumberSymbol)):
            values[node] = float(node)
        else:
            args = [values.get(a) for a in node.args]
            if any(a is None for a in args):
                values[node] = None
            elif isinstance(node, sp.Add):
                values[node] = math.fsum(args)  # type: ignore[arg-type]
            elif isinstance(node, sp.Mul):
                values[node] = math.prod(args)  # type: ignore[arg-type]
            elif isinstance(node, sp.Pow):
                values[node] = math.pow(args[0], args[1])  # type: ignore[arg-type]
            elif isinstance(node, sp.atan2):
                values[node] = math.atan2(args[0], args[1])  # type: ignore[arg-type]
            elif type(node) in _math1() and len(args) == 1:
                values[node] = _math1()[type(node)](args[0])  # type: ignore[arg-type]
            else:
                values[node] = None
        v = values[node]
        if v is not None and not math.isfinite(v):
            raise OverflowError("not finite")
    return values[e]


@lru_cache(maxsize=4096)
def _unbounded(e: sp.Expr) -> str:
    """Why the constant ``e`` may not be used, or ``""`` (see :func:`magnitude`)."""
    try:
        v = _approx(e)
    except OverflowError:
        return f"a number too large (beyond {MAX_MAGNITUDE:g} in magnitude)"
    except (ValueError, ZeroDivisionError):
        return "a complex or undefined value"
    if v is not None and abs(v) > MAX_MAGNITUDE:
        return f"a number too large (beyond {MAX_MAGNITUDE:g} in magnitude)"
    return ""


def magnitude(e: sp.Expr) -> float | None:
    """The value of the constant expression ``e`` in double precision, evaluated by
    :mod:`math` node by node (so in microseconds, whatever ``e`` is), or None when ``e``
    holds a function this walk does not know. Raises
    :class:`~endoik.errors.ExpressionError` for a constant beyond :data:`MAX_MAGNITUDE` or
    without a real value.

    Parameters
    ----------
    e : sympy.Expr
        A constant expression.

    Returns
    -------
    float or None
        Its value, or None where the walk does not know a function of it.
    """
    why = _unbounded(e)
    if why:
        raise ExpressionError(f"constant {_clip(sp.srepr(e))}: {why}")
    return _approx(e)


def check_tree(where: str, exprs: Iterable[sp.Basic]) -> None:
    """Refuse SymPy expressions too large or too deep to generate kernels from, or holding a
    constant beyond :data:`MAX_MAGNITUDE`, before any SymPy algorithm (CSE, printing) runs.

    The limits are :data:`MAX_TREE_NODES` nodes over all of ``exprs`` and
    :data:`MAX_TREE_DEPTH` levels; the walk is iterative, so it costs at most that many steps.

    Parameters
    ----------
    where : str
        What the expressions are, for the message.
    exprs : iterable of sympy.Basic
        The expressions.

    Raises
    ------
    ExpressionError
        Expressions beyond the limits.
    """
    nodes = 0
    for i, expr in enumerate(exprs):
        stack: list[tuple[sp.Basic, int]] = [(expr, 1)]
        while stack:
            node, depth = stack.pop()
            nodes += 1
            if nodes > MAX_TREE_NODES:
                raise ExpressionError(f"{where}: more than {MAX_TREE_NODES} terms in all; "
                                      "simplify the model or split it")
            if depth > MAX_TREE_DEPTH:
                raise ExpressionError(f"{where}[{i}]: nested deeper than {MAX_TREE_DEPTH}")
            if isinstance(node, sp.Expr) and node.args and not node.free_symbols:
                why = _unbounded(node)
                if why:
                    raise ExpressionError(f"{where}[{i}]: {why}")
                continue
            stack.extend((a, depth + 1) for a in node.args)


# --- numbers ------------------------------------------------------------------------------------
#: The smallest normal double (below it, numbers are subnormal and lose precision).
_TINY = 2.2250738585072014e-308
#: A number written plainly (sign, digits, decimal point, exponent), read without the grammar.
_LITERAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def parse_number(name: str, value: Any) -> float:
    """A finite real number from a number or a constant expression text such as ``"2*pi"``.

    The one number parser of endoik: command-line options, problem, model and sweep files
    read numbers with it. Text is a plain decimal number (ASCII digits, an optional sign,
    decimal point and exponent; no underscores, no hexadecimal) or an expression of the
    restricted grammar, whose constants are bounded before SymPy evaluates them
    (``exp(exp(100))`` is refused at once instead of running for minutes). A value beyond
    double precision (an integer of 309 digits or more) or a subnormal one (nonzero and
    below 2.2e-308 in magnitude, which has lost its precision) is refused.

    Parameters
    ----------
    name : str
        The value's name, for the message.
    value : float, int or str
        A number or a constant expression text.

    Returns
    -------
    float
        The number.

    Raises
    ------
    InvalidInputError
        Not a finite real number within double precision, or text outside the grammar.
    """
    if isinstance(value, bool):
        raise InvalidTypeError(name, value, "a real number")
    if isinstance(value, int | float):
        if isinstance(value, int) and value.bit_length() > 1024:
            raise InvalidInputError(name, value, "a finite real number")
        out = float(value)
    elif isinstance(value, str) and _LITERAL.fullmatch(value):
        # a plain number: what the grammar reads from it (Python's own literal, as SymPy's
        # Integer or Float, whose zero has no sign), without SymPy
        # float() rounds a decimal integer as int() then float() would, with no limit on
        # the digits and no OverflowError (an integer beyond double precision is inf)
        number = float(value)
        if number == 0.0 and re.search(r"[1-9]", re.split(r"[eE]", value)[0]):
            raise InvalidInputError(name, value, "a number that is 0 or at least "
                                    f"{_TINY:.3g} in magnitude (it underflows)")
        out = number if number != 0.0 else 0.0
    elif isinstance(value, str) and re.fullmatch(r"\s*[+-]?\s*(nan|inf|infinity)\s*", value,
                                                 re.IGNORECASE):
        raise InvalidInputError(name, value, "a finite real number")
    elif isinstance(value, str):
        try:
            out = float(parse_expression(value, {}))
        except (EndoikError, TypeError, ValueError, OverflowError) as exc:
            raise InvalidInputError(name, value, "a real number or a constant expression "
                                    f"such as '2*pi' ({exc})") from exc
    else:
        raise InvalidTypeError(name, value, "a real number")
    if not math.isfinite(out):
        raise InvalidInputError(name, value, "a finite real number")
    if out != 0.0 and abs(out) < _TINY:
        raise InvalidInputError(name, value, "a number that is 0 or at least "
                                f"{_TINY:.3g} in magnitude (a subnormal number)")
    return out
