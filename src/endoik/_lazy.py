"""Start-up cost: SymPy is imported on first use, not by ``import endoik``.

SymPy's import is a large part of a warm ``endoik solve`` (see docs/benchmarks.md). A problem
whose model, basis and kernels come from the cache (see :mod:`endoik.io.warm`) is solved
without any symbolic work, so the modules that build models and generate code refer to SymPy through
:func:`deferred`, a stand-in for the module that imports it when one of its names is first
read. Type checkers see the real module (``if TYPE_CHECKING: import sympy as sp``).
:class:`LazyMapping` and :class:`LazySequence` likewise make their values on first read (the
names of SymPy's functions; the numbers a result reports but its solve does not need), and
:func:`import_deferring` imports a module whose top imports a large package it uses only in
some functions (yourdfpy, which imports trimesh and SciPy's ``spatial`` with it, though
reading a robot's chain uses neither).
"""

from __future__ import annotations

import gc
import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from types import ModuleType
from typing import Any, TypeVar, overload

V = TypeVar("V")

__all__ = ["LazyMapping", "LazySequence", "deferred", "import_deferring"]


class _Deferred:
    """A stand-in for the module ``name``: reading any attribute imports the module (once;
    Python's import system keeps it) and returns the module's attribute."""

    __slots__ = ("_module", "_name")

    def __init__(self, name: str) -> None:
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        module = self._module
        if module is None:
            # SymPy's import makes several hundred thousand long-lived objects and almost no
            # garbage: the cyclic collector's passes during it would only traverse them
            was = gc.isenabled()
            gc.disable()
            try:
                module = self._module = importlib.import_module(self._name)
            finally:
                if was:
                    gc.enable()
        return getattr(module, attr)

    def __repr__(self) -> str:
        state = "imported" if self._module is not None else "not imported yet"
        return f"<deferred module {self._name!r} ({state})>"


_DEFERRED: dict[str, _Deferred] = {}


def deferred(name: str) -> Any:
    """The stand-in for the module ``name`` (one per name), imported on first use."""
    if name not in _DEFERRED:
        _DEFERRED[name] = _Deferred(name)
    return _DEFERRED[name]


class _Standin(ModuleType):
    """The package ``name`` while a module that imports it is imported: its submodules import
    from the package's own folder (their files, not its ``__init__``), a name read during
    that import (an annotation) is a placeholder, and a name read afterwards imports the
    package and rebinds the importing modules' references to it."""

    def __init__(self, name: str, path: list[str]) -> None:
        super().__init__(name)
        self.__path__ = path
        self.__package__ = name
        self._importing = True
        self._rebind: list[ModuleType] = []
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str) -> Any:
        if attr in ("_importing", "_rebind", "_module") or (
                self._importing and attr.startswith("__")):
            raise AttributeError(attr)
        if self._importing:  # evaluated at definition time only, never called
            return type(f"{self.__name__}.{attr}", (), {"__module__": self.__name__})
        return getattr(self._module or self._real(), attr)

    def _real(self) -> ModuleType:
        """The package, imported now; its submodules imported before are its attributes."""
        name = self.__name__
        if sys.modules.get(name) is self:
            del sys.modules[name]
        real = importlib.import_module(name)
        for key, module in list(sys.modules.items()):
            head, _, child = key.partition(".")
            if head == name and child and "." not in child and not hasattr(real, child):
                setattr(real, child, module)
        for module in self._rebind:
            for key, value in list(vars(module).items()):
                if value is self:
                    setattr(module, key, real)
        self._module = real
        return real


def import_deferring(name: str, package: str) -> ModuleType:
    """Import the module ``name`` with the package ``package`` imported only when one of its
    names is read after the import (at once where ``package`` is imported already, or cannot
    be found).

    Parameters
    ----------
    name : str
        The module to import.
    package : str
        The package its import imports but, in what the caller uses, never calls.

    Returns
    -------
    ModuleType
        The module ``name``.

    Notes
    -----
    Annotations that ``name`` reads from ``package`` while it is imported are placeholders
    (classes named after them, used by nothing at run time); every other use sees the real
    package, imported then.
    """
    spec = None if package in sys.modules or name in sys.modules else \
        importlib.util.find_spec(package)
    if spec is None or spec.submodule_search_locations is None:
        return importlib.import_module(name)
    standin = _Standin(package, list(spec.submodule_search_locations))
    before = set(sys.modules)
    sys.modules[package] = standin
    try:
        module = importlib.import_module(name)
    except BaseException:
        for key in set(sys.modules) - before:
            del sys.modules[key]
        raise
    finally:
        standin._importing = False
    standin._rebind = [sys.modules[key] for key in set(sys.modules) - before
                       if isinstance(sys.modules[key], ModuleType)
                       and sys.modules[key] is not standin]
    return module


class LazyMapping(Mapping[str, V]):
    """A read-only mapping whose keys are known at once and whose values are made on first
    read (by ``build``, once): the names of SymPy's functions and constants, listed without
    importing SymPy."""

    def __init__(self, keys: tuple[str, ...], build: Callable[[], dict[str, V]]) -> None:
        self._keys = keys
        self._build = build
        self._values: dict[str, V] | None = None

    def _made(self) -> dict[str, V]:
        if self._values is None:
            values = self._build()
            if tuple(values) != self._keys:
                raise RuntimeError(f"LazyMapping: built {tuple(values)}, declared {self._keys}")
            self._values = values
        return self._values

    def __getitem__(self, key: str) -> V:
        if key not in self._keys:
            raise KeyError(key)
        return self._made()[key]

    def __contains__(self, key: object) -> bool:
        return key in self._keys

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def __repr__(self) -> str:
        return f"LazyMapping({list(self._keys)})"


class LazySequence(Sequence[V]):
    """A read-only sequence whose length is known at once and whose items are made on first
    read (by ``build``, once): numbers a result reports but whose solve does not need them.
    It compares equal to any sequence of the same items and pickles as a tuple."""

    def __init__(self, size: int, build: Callable[[], tuple[V, ...]]) -> None:
        self._size = size
        self._build: Callable[[], tuple[V, ...]] | None = build
        self._items: tuple[V, ...] | None = None

    def _made(self) -> tuple[V, ...]:
        if self._items is None:
            assert self._build is not None
            items = tuple(self._build())
            if len(items) != self._size:
                raise RuntimeError(f"LazySequence: built {len(items)} items, declared "
                                   f"{self._size}")
            self._items, self._build = items, None
        return self._items

    @overload
    def __getitem__(self, index: int) -> V: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[V, ...]: ...

    def __getitem__(self, index: int | slice) -> V | tuple[V, ...]:
        return self._made()[index]

    def __len__(self) -> int:
        return self._size

    def __iter__(self) -> Iterator[V]:
        return iter(self._made())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Sequence) or isinstance(other, str):
            return NotImplemented
        return self._made() == tuple(other)

    def __hash__(self) -> int:
        return hash(self._made())

    def __reduce__(self) -> tuple[Any, ...]:
        return (tuple, (self._made(),))

    def __repr__(self) -> str:
        return repr(self._made())
