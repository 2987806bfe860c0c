"""The shape of the code: the size limits, private names kept private, numpydoc sections.

The limits are those of ``tools/layout.py`` (modules of at most 600 lines, functions of at
most 80 lines and 10 parameters, the compiled kernels aside); the import direction is
``lint-imports``' contract in ``pyproject.toml``.
"""

from __future__ import annotations

import ast
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "src" / "endoik"


def _layout():
    spec = importlib.util.spec_from_file_location("layout", ROOT / "tools" / "layout.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["layout"] = module
    spec.loader.exec_module(module)
    return module


def test_no_module_function_or_parameter_list_over_the_limits() -> None:
    assert _layout().limits(PACKAGE) == []


def test_the_limits_are_measured_on_a_file_that_breaks_them(tmp_path: Path) -> None:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    body = "\n".join(f"    x{i} = {i}" for i in range(90))
    args = ", ".join(f"a{i}" for i in range(11))
    (pkg / "big.py").write_text(f"def long():\n{body}\n\n\ndef wide({args}):\n    pass\n"
                                + "#\n" * 600)
    found = _layout().limits(pkg)
    assert any("big.py:" in f and "long: 91 lines" in f for f in found)
    assert any("wide: 11 parameters" in f for f in found)
    assert any(f.startswith("big.py: ") and "lines (> 600)" in f for f in found)


def _private_imports(root: Path) -> list[str]:
    """``from endoik.x import _name`` where ``_name`` is not a module: a private name of
    another module."""
    out = []
    for path in sorted(root.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.ImportFrom) or not (node.module or "").startswith(
                    "endoik"):
                continue
            base = root.parent / Path(*node.module.split("."))
            for alias in node.names:
                if not alias.name.startswith("_"):
                    continue
                if (base / f"{alias.name}.py").exists() or (base / alias.name).is_dir():
                    continue  # a private module of the package, not a name inside a module
                out.append(f"{path.relative_to(root)}:{node.lineno} {node.module}.{alias.name}")
    return out


def test_no_module_imports_a_private_name_of_another() -> None:
    assert _private_imports(PACKAGE) == []


def test_the_private_name_check_finds_one(tmp_path: Path) -> None:
    pkg = tmp_path / "endoik"
    pkg.mkdir()
    (pkg / "a.py").write_text("def _hidden():\n    pass\n")
    (pkg / "b.py").write_text("from endoik.a import _hidden\nfrom endoik import _a_module\n")
    (pkg / "_a_module.py").write_text("")
    assert _private_imports(pkg) == ["b.py:1 endoik.a._hidden"]


def test_every_public_definition_has_its_numpydoc_sections() -> None:
    import endoik

    assert _layout().docs(PACKAGE, set(endoik.__all__)) == []


def test_no_name_of_the_package_hides_a_subpackage() -> None:
    """``import endoik.x.y as z`` and ``endoik.x.y`` reach the module: no function or class
    of ``endoik`` takes the name of a subpackage (``ek.solve`` is the function, its package
    ``endoik.solver``)."""
    import importlib

    import endoik

    for folder in sorted(p for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()):
        module = importlib.import_module(f"endoik.{folder.name}")
        assert getattr(endoik, folder.name) is module, folder.name
