"""The restricted expression grammar: model text is data, and nothing in it runs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import sympy as sp
from budget import bounded_work

from endoik.errors import ExpressionError, ModelError
from endoik.expressions import (
    FUNCTIONS,
    MAX_DEPTH,
    MAX_LENGTH,
    MAX_TREE_DEPTH,
    MAX_TREE_NODES,
    check_name,
    check_tree,
    magnitude,
    parse_expression,
)

q1, q2, l1 = sp.symbols("q1 q2 l1", real=True)
SYMS = {"q1": q1, "q2": q2, "l1": l1}


@pytest.mark.parametrize(("text", "expected"), [
    ("q1", q1),
    ("l1*cos(q1) + sin(q2)", l1 * sp.cos(q1) + sp.sin(q2)),
    ("-q1**2", -q1**2),
    ("+q1 - -q2", q1 + q2),
    ("q1 / 2", q1 / 2),
    ("1/3", sp.Rational(1, 3)),
    ("2.5e-1 * q1", sp.Float(0.25) * q1),
    ("pi/2 + E", sp.pi / 2 + sp.E),
    ("atan2(q2, q1)", sp.atan2(q2, q1)),
    ("sqrt(1 - q1**2)", sp.sqrt(1 - q1**2)),
    ("abs(q1)", sp.Abs(q1)),
    ("exp(log(l1))", l1),
    ("asin(q1) + acos(q1) + atan(q1)", sp.asin(q1) + sp.acos(q1) + sp.atan(q1)),
    ("sinh(q1)*cosh(q2)/tanh(l1)", sp.sinh(q1) * sp.cosh(q2) / sp.tanh(l1)),
    ("tan(q1)**-1", 1 / sp.tan(q1)),
    ("2**10", sp.Integer(1024)),
    ("  q1\n + q2 ", q1 + q2),
    ("(((q1)))", q1),
])
def test_accepted(text: str, expected: sp.Expr) -> None:
    assert sp.simplify(parse_expression(text, SYMS) - expected) == 0


def test_every_listed_function_is_accepted() -> None:
    for name, (_, arity) in FUNCTIONS.items():
        text = f"{name}({', '.join(['q1 + 2'] * arity)})"
        assert parse_expression(text, SYMS).has(q1)


@pytest.mark.slow
def test_long_sums_and_products_are_fine() -> None:
    text = " + ".join(f"{i}*q1**{i % 4}*cos({i}*q2)" for i in range(300))
    expr = parse_expression(text, SYMS)
    assert expr.free_symbols == {q1, q2}
    assert parse_expression("*".join(["q1"] * 500), SYMS) == q1**500


@pytest.mark.parametrize(("text", "match"), [
    ("__import__('os').system('true')", "attribute access not allowed"),
    ("__import__('os')", "function '__import__' is not allowed"),
    ("eval('1')", "function 'eval' is not allowed"),
    ("exec('x=1')", "function 'exec' is not allowed"),
    ("open('/etc/passwd')", "function 'open' is not allowed"),
    ("q1.__class__", "attribute access not allowed in 'q1.__class__'"),
    ("sp.sin(q1)", "attribute access not allowed"),
    ("().__class__.__bases__[0].__subclasses__()", "not allowed"),
    ("(lambda: 1)()", "lambdas not allowed"),
    ("(lambda x: x)", "lambdas not allowed"),
    ("[q1 for q1 in (1, 2)]", "comprehensions not allowed"),
    ("sum(q for q in (1, 2))", "function 'sum' is not allowed"),
    ("sin(q1)[0]", "subscripts not allowed"),
    ("q1[0]", "subscripts not allowed in 'q1\\[0\\]'"),
    ("sin(x=q1)", "keyword arguments not allowed"),
    ("'q1'", "strings not allowed"),
    ("b'q1'", "strings not allowed"),
    ("f'{q1}'", "strings not allowed"),
    ("None", "NoneType values not allowed"),
    ("True", "bool values not allowed"),
    ("1j", "complex values not allowed"),
    ("...", "ellipsis values not allowed"),
    ("q3 + q1", "undeclared name 'q3'"),
    ("t", "undeclared name 't' \\(declared: l1, q1, q2, E, pi\\)"),
    ("sin", "function 'sin' used without arguments"),
    ("sin(q1, q2)", "sin with 2 arguments \\(expected 1\\)"),
    ("atan2(q1)", "atan2 with 1 arguments \\(expected 2\\)"),
    ("q1 ^ 2", "'\\^' \\(use \\*\\* for powers\\)"),
    ("q1 // 2", "operator '//' is not allowed"),
    ("q1 % 2", "operator '%' is not allowed"),
    ("~q1", "operator '~' is not allowed"),
    ("not q1", "operator 'not' is not allowed"),
    ("q1 < q2", "comparisons not allowed"),
    ("q1 and q2", "'and'/'or' not allowed"),
    ("q1 if q2 else l1", "conditional expressions not allowed"),
    ("(q1 := 2)", "assignments not allowed"),
    ("(q1, q2)", "tuples not allowed"),
    ("[q1]", "lists not allowed"),
    ("{q1: 1}", "dictionaries not allowed"),
    ("{q1}", "sets not allowed"),
    ("sin(*q1)", "starred arguments not allowed"),
    ("2**2**2**99", "power whose value has more than 400 digits in '2\\*\\*2\\*\\*99'"),
    ("9**9**9", "power whose value has more than 400 digits"),
    ("10**1000", "more than 400 digits"),
    ("0.5**100000", "more than 400 digits"),
    ("(1/7)**5000", "more than 400 digits"),
    ("q1**(10**9)", "exponent larger than 1000"),
    ("1e999 * q1", "too large to be finite"),
    ("1/0", "division by zero in '1/0'"),
    ("q1/(q2 - q2)", "division by zero"),
    ("log(0)", "infinite or undefined value"),
    ("sqrt(-1)", "complex value"),
    ("log(-2)", "complex value"),
    ("q1 +", "not valid syntax"),
    ("q1 q2", "not valid syntax"),
    ("import os", "not valid syntax"),
    ("x = 1", "not valid syntax"),
    ("q1; q2", "not valid syntax"),
    ("", "empty text"),
    ("   ", "empty text"),
    ("(" * (MAX_DEPTH + 1) + "q1" + ")" * (MAX_DEPTH + 1), "brackets nested deeper than 64"),
    ("-" * 5000 + "q1", "cannot be read|nested"),
    ("sin(" * 70 + "q1" + ")" * 70, "nesting deeper than 64|brackets nested deeper"),
    ("q1 + " * (MAX_LENGTH // 4) + "q1", "longer than 10000 characters"),
    ("9" * 5000, "not valid syntax|more than 400 digits"),
])
def test_refused(text: str, match: str) -> None:
    with pytest.raises(ExpressionError, match=match):
        parse_expression(text, SYMS)


def test_refusal_is_a_model_error_carrying_the_part() -> None:
    with pytest.raises(ModelError) as info:
        parse_expression("q1 + q2.imag", SYMS)
    assert isinstance(info.value, ValueError)
    assert info.value.part == "q2.imag"
    assert info.value.text == "q1 + q2.imag"


@pytest.mark.parametrize("value", [1, 2.0, None, sp.Symbol("q1"), b"q1"])
def test_text_must_be_a_string(value: object) -> None:
    with pytest.raises(ExpressionError, match="expected a string"):
        parse_expression(value, SYMS)  # type: ignore[arg-type]


def test_symbol_table_is_checked() -> None:
    with pytest.raises(ExpressionError, match="names must be identifiers"):
        parse_expression("q1", {"q 1": q1})
    with pytest.raises(ExpressionError, match="expected a SymPy Symbol"):
        parse_expression("q1", {"q1": 3})  # type: ignore[dict-item]


def test_declared_name_shadows_function_name_but_cannot_be_called() -> None:
    s = sp.Symbol("exp")
    assert parse_expression("exp + 1", {"exp": s}) == s + 1
    with pytest.raises(ExpressionError, match="function 'exp' is not allowed"):
        parse_expression("exp(1)", {"exp": s})


CODE_RUNNERS = [
    "__import__('pathlib').Path({p!r}).touch()",
    "__import__('os').system('touch {p}')",
    "open({p!r}, 'w')",
    "(lambda: open({p!r}, 'w'))()",
    "[open({p!r}, 'w') for _ in (1,)]",
    "q1.__class__.__init__.__globals__['__builtins__']['open']({p!r}, 'w')",
    "exec(\"open({p!r}, 'w')\")",
    "eval(\"open({p!r}, 'w')\")",
    "sin(open({p!r}, 'w'))",
    "q1 + (open({p!r}, 'w') and 1)",
]


@pytest.mark.parametrize("template", CODE_RUNNERS)
def test_code_in_an_expression_never_runs(template: str, tmp_path: Path) -> None:
    sentinel = tmp_path / "ran"
    text = template.format(p=str(sentinel))
    with pytest.raises(ExpressionError, match="not allowed"):
        parse_expression(text, SYMS)
    assert not sentinel.exists()


def test_hostile_powers_are_refused_quickly() -> None:
    for text in ("2**2**2**99", "9**9**9**9", "(10**300)**(10**300)", "2.0**2**2**2**2**2"):
        with bounded_work(10, text), pytest.raises(ExpressionError):
            parse_expression(text, SYMS)


# --- bounded numbers: refused within a second, never minutes in mpmath or CSE ----------------
TOWERS = [
    ("exp(exp(exp(100)))", "number too large"),
    ("sin(exp(exp(100)))", "number too large"),
    ("q1 + sin(exp(exp(100)))", "number too large .* in 'exp\\(exp\\(100\\)\\)'"),
    ("cos(q1) * exp(exp(7))", "number too large"),
    ("exp(700) * exp(700) * q1", "number too large"),
    ("exp(1000) - exp(1000) + q1", "number too large"),
    ("10**350 * q1", "number too large"),
    ("1e300 * 1e10 + q1", "number too large"),
    ("sinh(1000)", "number too large"),
    ("asin(2) + q1", "complex or undefined value"),
    ("acos(-3)", "complex or undefined value"),
    ("log(-1e-300)", "complex value|complex or undefined"),
    ("tan(exp(exp(50)))", "number too large"),
    ("atan2(exp(exp(60)), 1)", "number too large"),
]


@pytest.mark.parametrize(("text", "match"), TOWERS)
def test_unbounded_constants_are_refused_at_once(text: str, match: str) -> None:
    with bounded_work(10, text), pytest.raises(ExpressionError, match=match):
        parse_expression(text, SYMS)


@pytest.mark.parametrize(("text", "value"), [
    ("exp(690) / exp(690)", 1.0), ("sin(1e300)", -0.8178819121159085), ("exp(-1e300)", 0.0),
    ("log(1e-300)", -690.7755278982137), ("2*pi", 2 * math.pi), ("sqrt(2)**2", 2.0),
])
def test_large_but_bounded_constants_are_fine(text: str, value: float) -> None:
    with bounded_work(10, text):
        expr = parse_expression(text, {})
    assert float(expr) == pytest.approx(value, rel=1e-15, abs=1e-300)
    assert magnitude(expr) == pytest.approx(value, rel=1e-12, abs=1e-300)


# --- Unicode: nothing is folded silently into another name -----------------------------------
@pytest.mark.parametrize(("text", "match"), [
    ("\uff53\uff49\uff4e(q1)", "U\\+FF53.*reads as 's'"),  # full-width "sin"
    ("q\u2081 + 1", "U\\+2081"),  # subscript one: q1 after folding
    ("\u2460 + q1", "U\\+2460"),  # circled digit one
    ("q1\u00b2", "U\\+00B2|not valid syntax"),
])
def test_text_that_unicode_folds_is_refused(text: str, match: str) -> None:
    with pytest.raises(ExpressionError, match=match):
        parse_expression(text, SYMS)


def test_names_that_unicode_folds_are_refused() -> None:
    fi = sp.Symbol("\ufb01")
    with pytest.raises(ExpressionError, match="reads as 'fi'"):
        parse_expression("1", {"\ufb01": fi})
    with pytest.raises(ExpressionError, match="reads as 'fi'"):
        check_name("x", "\ufb01")
    theta = sp.Symbol("\u03b8")  # Greek letters are their own normal form: accepted
    assert parse_expression("\u03b8 + 1", {"\u03b8": theta}) == theta + 1


# --- SymPy objects: size, depth and constants checked before code generation -----------------
@pytest.mark.slow
def test_check_tree_bounds_sympy_input() -> None:
    check_tree("k", [q1 + sp.cos(q2), sp.exp(sp.Integer(690))])
    deep = q1
    for _ in range(MAX_TREE_DEPTH + 1):
        deep = sp.sin(deep)
    wide = sp.Add(*sp.symbols(f"z0:{MAX_TREE_NODES // 3 + 10}"), evaluate=False)
    with bounded_work(50, "check_tree"):
        with pytest.raises(ExpressionError, match="nested deeper"):
            check_tree("k", [deep])
        with pytest.raises(ExpressionError, match="number too large"):
            check_tree("k", [q1 + sp.sin(sp.exp(sp.exp(100)))])
        with pytest.raises(ExpressionError, match=f"more than {MAX_TREE_NODES} terms"):
            check_tree("k", [wide, wide, wide])
