"""The size limits of the code and the numpydoc sections of its public definitions.

Run from the repository root: ``python tools/layout.py [--docs] [paths...]``. Lists every
module over 600 lines, function over 80 lines and function with more than 10 parameters
(``self``/``cls`` not counted) outside the kernel templates, and with ``--docs`` every public
function or class whose docstring lacks a numpydoc section it needs (``Parameters`` when it
takes any, ``Returns`` when it returns a value, ``Examples`` for the names that ``endoik``
exports). The suite's ``tests/unit/test_layout.py`` holds the same limits.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

MODULE_LINES, FUNCTION_LINES, PARAMETERS = 600, 80, 10
#: Compiled kernels and their templates: Numba signatures are positional by design.
KERNEL_FILES = ("kernels/engine.py", "kernels/task_engine.py", "kernels/qp.py")


def _params(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = fn.args
    names = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    k = len(names) + (a.vararg is not None) + (a.kwarg is not None)
    return k - (1 if names and names[0].arg in ("self", "cls") else 0)


def _compiled(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    for dec in fn.decorator_list:
        target = dec.func if isinstance(dec, ast.Call) else dec
        name = target.attr if isinstance(target, ast.Attribute) else getattr(target, "id", "")
        if name in ("njit", "jit", "cfunc", "intrinsic", "vectorize", "guvectorize"):
            return True
    return False


def limits(root: Path) -> list[str]:
    """Every breach of the size limits under ``root`` (the package folder)."""
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel in KERNEL_FILES:
            continue
        text = path.read_text()
        n = text.count("\n")
        if n > MODULE_LINES:
            out.append(f"{rel}: {n} lines (> {MODULE_LINES})")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and not _compiled(node):
                length = node.end_lineno - node.lineno + 1
                if length > FUNCTION_LINES:
                    out.append(f"{rel}:{node.lineno} {node.name}: {length} lines")
                if _params(node) > PARAMETERS:
                    out.append(f"{rel}:{node.lineno} {node.name}: {_params(node)} parameters")
    return out


def _returns_value(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    if fn.returns is not None:
        return not (isinstance(fn.returns, ast.Constant) and fn.returns.value is None)
    return any(isinstance(n, ast.Return) and n.value is not None for n in ast.walk(fn))


def docs(root: Path, exported: set[str]) -> list[str]:
    """Public definitions under ``root`` whose docstring lacks a section they need."""
    out = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if any(part.startswith("_") and part != "__init__.py" for part in rel.split("/")) \
                or rel in KERNEL_FILES:
            continue
        tree = ast.parse(path.read_text())
        for node in tree.body:
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) \
                    or node.name.startswith("_"):
                continue
            doc = ast.get_docstring(node) or ""
            need = []
            if isinstance(node, ast.ClassDef):
                init = next((b for b in node.body if isinstance(b, ast.FunctionDef)
                             and b.name == "__init__"), None)
                fields = [b for b in node.body if isinstance(b, ast.AnnAssign)]
                if (init is not None and _params(init) > 0) or fields:
                    need.append("Parameters")
            else:
                if _params(node) > 0:
                    need.append("Parameters")
                if _returns_value(node):
                    need.append("Returns")
            if node.name in exported:
                need.append("Examples")
            missing = [s for s in need if f"{s}\n{'-' * len(s)}" not in doc]
            if missing:
                out.append(f"{rel}:{node.lineno} {node.name}: no {', '.join(missing)}")
    return out


def main(argv: list[str]) -> int:
    root = Path("src/endoik")
    found = limits(root)
    if "--docs" in argv:
        sys.path.insert(0, "src")
        import endoik

        found += docs(root, set(endoik.__all__))
    print("\n".join(found) or "within the limits")
    return 1 if found else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
