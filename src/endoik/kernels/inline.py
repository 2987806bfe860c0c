"""Textual inlining of the generated kernel module's small helpers, before Numba sees it.

Numba inlines a function marked ``inline='always'`` at the level of its IR: at every call site
it translates the callee's byte code again, runs its untyped passes and deep-copies its IR
twice. For the engine's helpers (array views, the posture's tuple arithmetic, one RK4 stage)
that is about a fifth of a cold start's compile, spent on functions of a few lines.
:func:`expand` does the same inlining on the source text instead: each call of such a helper
that stands as a statement of its own (``f(...)``, ``t = f(...)``, ``a, b = f(...)``,
``return f(...)``, ``if f(...):``, ``if not f(...):``), or as an argument of one, is replaced
by the helper's body with its locals renamed apart; a helper whose body is a single
``return`` of an expression, called with names and constants only, is replaced by that
expression wherever the call stands. Numba then compiles the caller as if it had been
written out by hand.

The body of an expanded helper must end in its only ``return`` (or have none), define no
functions and hold no ``global`` or ``nonlocal`` statement; a helper that does not qualify,
a call whose caller has a local of the name of one of the helper's globals, and any other
call in another position (inside an operator, a short-circuit or a loop test) are left to
Numba's own inlining. Evaluation order is kept: the arguments are evaluated left to right,
each once, before the body runs (a name or a constant is substituted as it stands, anything
else bound to a fresh local first).
"""

from __future__ import annotations

import ast
import functools
import gc
import itertools
import re
from collections.abc import Iterator
from typing import Any, TypeGuard

__all__ = ["expand", "inline_candidates"]


def _is_inline(fn: ast.FunctionDef) -> bool:
    """Whether ``fn`` is decorated ``@njit(..., inline='always')``."""
    for dec in fn.decorator_list:
        if isinstance(dec, ast.Call):
            for kw in dec.keywords:
                if (kw.arg == "inline" and isinstance(kw.value, ast.Constant)
                        and kw.value.value == "always"):
                    return True
    return False


def _returns(body: list[ast.stmt]) -> Iterator[ast.Return]:
    for node in body:
        for sub in ast.walk(node):
            if isinstance(sub, ast.Return):
                yield sub


def _expandable(fn: ast.FunctionDef) -> bool:
    """Whether ``fn``'s body has the shape :func:`expand` can write into a caller."""
    args = fn.args
    if (args.vararg or args.kwarg or args.kwonlyargs or args.posonlyargs or args.defaults
            or args.kw_defaults):
        return False
    for node in ast.walk(fn):
        if node is not fn and isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                ast.Lambda, ast.ClassDef, ast.Global,
                                                ast.Nonlocal, ast.Yield, ast.YieldFrom,
                                                ast.Try, ast.With, ast.comprehension)):
            return False
    returns = list(_returns(fn.body))
    return not returns or (len(returns) == 1 and fn.body[-1] is returns[0])


def inline_candidates(tree: ast.Module) -> dict[str, ast.FunctionDef]:
    """The module's top-level functions marked ``inline='always'`` that :func:`expand` can
    write into their callers.

    Parameters
    ----------
    tree : ast.Module
        The parsed module.

    Returns
    -------
    dict of str to ast.FunctionDef
        The functions by name.
    """
    return {node.name: node for node in tree.body
            if isinstance(node, ast.FunctionDef) and _is_inline(node) and _expandable(node)}


def _assign(targets: list[ast.expr], value: ast.expr) -> ast.Assign:
    """A new assignment (a statement needs a line number for :func:`ast.unparse`)."""
    return ast.Assign(targets=targets, value=value, lineno=0)


def _stored(fn: ast.FunctionDef) -> set[str]:
    """Names bound in ``fn``'s body (assignments and loop targets)."""
    return {node.id for node in ast.walk(fn)
            if isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del))}


def _locals(fn: ast.FunctionDef) -> set[str]:
    return {a.arg for a in fn.args.args} | _stored(fn)


def _loaded(nodes: list[ast.stmt] | ast.AST) -> set[str]:
    items = nodes if isinstance(nodes, list) else [nodes]
    return {node.id for item in items for node in ast.walk(item) if isinstance(node, ast.Name)}


def _clone(node: Any, mapping: dict[str, ast.expr]) -> Any:
    """A copy of the tree ``node`` with the names of ``mapping`` replaced by (copies of) its
    expressions (a plain recursive copy: much faster than ``copy.deepcopy`` of a tree)."""
    if isinstance(node, ast.Name):
        new = mapping.get(node.id)
        if new is None:
            return ast.Name(id=node.id, ctx=node.ctx)
        if isinstance(new, ast.Name):
            return ast.Name(id=new.id, ctx=node.ctx)
        return _clone(new, {})
    if isinstance(node, ast.expr_context):
        return node
    fields = {}
    for name in node._fields:
        value = getattr(node, name, None)
        if isinstance(value, ast.AST):
            value = _clone(value, mapping)
        elif isinstance(value, list):
            value = [_clone(v, mapping) if isinstance(v, ast.AST) else v for v in value]
        fields[name] = value
    new = type(node)(**fields)
    if isinstance(node, ast.stmt):
        new.lineno = node.lineno
    return new


def _without_docstring(body: list[ast.stmt]) -> list[ast.stmt]:
    return [stmt for stmt in body
            if not (isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant))]


class _Macro(ast.NodeTransformer):
    """Writes out, anywhere in an expression, the calls :meth:`_Expander.macro` accepts."""

    def __init__(self, expander: _Expander) -> None:
        self.expander = expander

    def visit_Call(self, node: ast.Call) -> ast.expr:
        self.generic_visit(node)
        new = self.expander.macro(node)
        return node if new is None else ast.copy_location(new, node)


def _simple(node: ast.expr) -> bool:
    """A name or a constant: substituted for a parameter as it stands."""
    return isinstance(node, (ast.Name, ast.Constant))


#: Of a written candidate: its parameters, the names it binds, its locals, its free names and
#: its body without the docstring.
_Facts = tuple[list[str], set[str], set[str], set[str], list[ast.stmt]]


class _Expander:
    """Writes the expandable helpers of one module into their callers."""

    def __init__(self, tree: ast.Module) -> None:
        self.candidates = inline_candidates(tree)
        self.counter = itertools.count()
        self.done: dict[str, ast.FunctionDef] = {}
        self.facts: dict[str, _Facts] = {}
        self.busy: set[str] = set()
        #: Names local to the function being written (its own, and those written into it).
        self.scope: set[str] = set()

    def expanded(self, name: str) -> ast.FunctionDef:
        """Candidate ``name`` with its own calls of candidates already written out."""
        if name not in self.done:
            if name in self.busy:  # recursion: left to Numba (which refuses it)
                return self.candidates[name]
            self.busy.add(name)
            fn = _clone(self.candidates[name], {})
            scope = self.scope
            self.function(fn)
            self.scope = scope
            self.busy.discard(name)
            self.done[name] = fn
            params = [a.arg for a in fn.args.args]
            own = _locals(fn)
            self.facts[name] = (params, _stored(fn), own, _loaded(fn.body) - own,
                                _without_docstring(fn.body))
        return self.done[name]

    def fresh(self, name: str) -> str:
        """A new local's name for ``name`` (a name written in before loses its mark)."""
        return f"_x{next(self.counter)}_{re.sub(r'^_x[0-9]+_', '', name)}"

    def function(self, fn: ast.FunctionDef) -> None:
        """Expand, in place, the candidate calls of ``fn``'s body."""
        self.scope = _locals(fn)
        fn.body = self.block(fn.body)

    def block(self, body: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for stmt in body:
            out.extend(self.statement(stmt))
        return out

    def statement(self, stmt: ast.stmt) -> list[ast.stmt]:
        out = self.written(stmt)
        for new in out:
            for field in ("value", "test", "iter"):
                expr = getattr(new, field, None)
                if isinstance(expr, ast.expr):
                    setattr(new, field, _Macro(self).visit(expr))
        return out

    def macro(self, node: ast.Call) -> ast.expr | None:
        """The expression a call of a candidate whose body is one ``return`` stands for, when
        every argument is a name or a constant (so nothing is evaluated twice or out of
        order); None otherwise."""
        facts = self.callee(node)
        if facts is None or not all(_simple(a) for a in node.args):
            return None
        params, _stored_names, _own, _free, body = facts
        ret = body[0] if len(body) == 1 else None
        if not isinstance(ret, ast.Return) or ret.value is None:
            return None
        return _clone(ret.value, dict(zip(params, node.args, strict=True)))

    def written(self, stmt: ast.stmt) -> list[ast.stmt]:
        for field in ("body", "orelse"):
            inner = getattr(stmt, field, None)
            if isinstance(inner, list) and inner and isinstance(inner[0], ast.stmt):
                setattr(stmt, field, self.block(inner))
        if isinstance(stmt, ast.Expr) and self.is_candidate(stmt.value):
            pre, value = self.call(stmt.value)
            return pre if _simple(value) else [*pre, ast.Expr(value=value, lineno=0)]
        if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
            return self.assign(stmt)
        if isinstance(stmt, ast.Return) and stmt.value is not None:
            pre, value = self.value(stmt.value)
            stmt.value = value
            return [*pre, stmt]
        if isinstance(stmt, ast.If):
            test = stmt.test
            negated = isinstance(test, ast.UnaryOp) and isinstance(test.op, ast.Not)
            inner = test.operand if isinstance(test, ast.UnaryOp) and negated else test
            if self.is_candidate(inner):
                pre, value = self.call(inner)
                stmt.test = ast.UnaryOp(op=ast.Not(), operand=value) if negated else value
                return [*pre, stmt]
        return [stmt]

    def callee(self, node: ast.expr) -> _Facts | None:
        """The facts of the candidate ``node`` calls, if it is a call that can be written out
        here: positional arguments, as many as the parameters, and no local of the caller
        named like the candidate or like one of its free names (which must mean in the
        caller what they mean in the candidate)."""
        if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                and node.func.id in self.candidates and not node.keywords
                and not any(isinstance(a, ast.Starred) for a in node.args)
                and node.func.id not in self.scope):
            return None
        self.expanded(node.func.id)
        facts = self.facts.get(node.func.id)  # None for a recursive call
        if facts is None or len(node.args) != len(facts[0]) or facts[3] & self.scope:
            return None
        return facts

    def is_candidate(self, node: ast.expr) -> TypeGuard[ast.Call]:
        return self.callee(node) is not None

    def value(self, node: ast.expr) -> tuple[list[ast.stmt], ast.expr]:
        """Statements to run first and the expression left for ``node``: a candidate call
        written out, a tuple display of them element by element, else ``node`` itself."""
        if self.is_candidate(node):
            return self.call(node)
        if isinstance(node, ast.Tuple) and any(self.is_candidate(e) for e in node.elts):
            pre: list[ast.stmt] = []
            elts = []
            for elt in node.elts:
                if self.is_candidate(elt):
                    p, v = self.call(elt)
                else:
                    p, v = self.bind(elt)
                pre += p
                elts.append(v)
            return pre, ast.Tuple(elts=elts, ctx=ast.Load())
        return [], node

    def bind(self, node: ast.expr) -> tuple[list[ast.stmt], ast.expr]:
        """``node`` evaluated now, into a fresh local unless it is a name or a constant."""
        if _simple(node):
            return [], node
        name = self.fresh("v")
        self.scope.add(name)
        return [_assign(targets=[ast.Name(id=name, ctx=ast.Store())], value=node)], \
            ast.Name(id=name, ctx=ast.Load())

    def call(self, node: ast.Call) -> tuple[list[ast.stmt], ast.expr]:
        """The body of the candidate ``node`` calls, renamed into the caller, and the
        expression of its value (a name, a constant or the return expression)."""
        assert isinstance(node.func, ast.Name)
        params, stored, own_locals, _free, template = self.facts[node.func.id]
        pre: list[ast.stmt] = []
        mapping: dict[str, ast.expr] = {}
        for param, arg in zip(params, node.args, strict=True):
            if self.is_candidate(arg):
                p, v = self.call(arg)
                pre += p
                p, v = self.bind(v)
            else:
                p, v = self.bind(arg)
            pre += p
            if param in stored:  # the callee rebinds it: a local of its own
                own = self.fresh(param)
                self.scope.add(own)
                pre.append(_assign(targets=[ast.Name(id=own, ctx=ast.Store())], value=v))
                v = ast.Name(id=own, ctx=ast.Load())
            mapping[param] = v
        for name in sorted(own_locals - set(params)):
            own = self.fresh(name)
            self.scope.add(own)
            mapping[name] = ast.Name(id=own, ctx=ast.Load())
        body = [_clone(stmt, mapping) for stmt in template]
        value: ast.expr = ast.Constant(value=None)
        ret = body[-1] if body else None
        if isinstance(ret, ast.Return):
            body.pop()
            value = ret.value if ret.value is not None else value
        return pre + body, value

    def assign(self, stmt: ast.Assign) -> list[ast.stmt]:
        target = stmt.targets[0]
        pre, value = self.value(stmt.value)
        if not pre:
            return [stmt]
        if (isinstance(target, ast.Tuple) and isinstance(value, ast.Tuple)
                and len(target.elts) == len(value.elts)
                and all(isinstance(t, ast.Name) for t in target.elts)):
            names = [t.id for t in target.elts if isinstance(t, ast.Name)]
            # one by one when no later value reads an earlier target (the same result)
            if len(set(names)) == len(names) and all(
                    not (_loaded(v) & set(names[:i])) for i, v in enumerate(value.elts)):
                return pre + [_assign(targets=[ast.Name(id=n, ctx=ast.Store())], value=v)
                              for n, v in zip(names, value.elts, strict=True)]
        return [*pre, _assign(targets=[target], value=value)]


@functools.lru_cache(maxsize=16)
def expand(source: str) -> str:
    """``source`` (a module) with the calls of its expandable ``inline='always'`` helpers
    written out in every function (see the module's docstring); the helpers themselves stay
    defined, for the calls left to Numba.

    The last results are kept (a process that generates one model's kernels again gets the
    same text at once), and the cyclic garbage collector waits while the trees are built: they
    hold no cycles, and in a process with many objects its full passes would cost more than
    the writing itself.

    Parameters
    ----------
    source : str
        The text of a module.

    Returns
    -------
    str
        The text with the helpers' calls written out.
    """
    paused = gc.isenabled()
    gc.disable()
    try:
        return _expand(source)
    finally:
        if paused:
            gc.enable()


def _expand(source: str) -> str:
    tree = ast.parse(source)
    expander = _Expander(tree)
    if not expander.candidates:
        return source
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            if node.name in expander.candidates:
                node.body = expander.expanded(node.name).body
            else:
                expander.function(node)
    return ast.unparse(tree) + "\n"
