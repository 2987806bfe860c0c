"""Start-up cost: the cyclic garbage collector is paused while :mod:`endoik` is imported, and
what the import left alive is frozen.

Importing Numba and NumPy creates about a hundred thousand long-lived objects and almost no
garbage, so the collector's passes during the import would only traverse them again and
again; and with the collector merely paused, its first passes after the import (and the one
at the interpreter's exit) would traverse them all once more. :func:`resume` therefore moves
everything alive at the end of the import out of the collector's generations
(:func:`gc.freeze`; :func:`gc.unfreeze` undoes it) and turns the collector back on (if it was
on): later passes skip the modules' objects, which live as long as the process anyway.
:func:`settle` is for a process that endoik owns, the command line: it freezes again after
the command line's own imports, and only then turns the collector on.

For the ``endoik`` command it also sets ``OPENBLAS_THREAD_TIMEOUT`` (unless set), so that
OpenBLAS's idle threads sleep rather than spin (their spinning is CPU a warm start does
not need).

The import also loads SciPy's ``cython_blas`` extension on its own (see
:func:`_load_cython_blas`), so that Numba's first dispatch does not import the whole of
``scipy.linalg`` to find it.
"""

from __future__ import annotations

import gc
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

_WAS_ENABLED = gc.isenabled()
gc.disable()

#: Whether this process is the ``endoik`` command (its console script, not a file
#: ``endoik.py``): its collector stays off until :func:`settle`, past the command line's own
#: imports (click), which would otherwise start a full collection over everything the import
#: left alive (60-80 ms) just before it is frozen.
_ARGV0 = Path((getattr(sys, "argv", None) or [""])[0])
_COMMAND = _ARGV0.stem == "endoik" and _ARGV0.suffix.lower() in ("", ".exe")

#: For the ``endoik`` command, unless set already: OpenBLAS's idle worker threads go to sleep
#: at once rather than spinning for about 2^28 cycles. NumPy and SciPy each load an OpenBLAS
#: that starts a pool of them, and their spinning costs a warm start CPU time on the
#: other cores (on two cores, some of the command's own time too). Large BLAS calls still run
#: on every core; the threads only take a little longer to wake for the next one.
if _COMMAND and "numpy" not in sys.modules:
    os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")


def resume() -> None:
    """Freeze what the import left alive and turn the collector back on if it was on before
    the import (for the ``endoik`` command: at :func:`settle`)."""
    if _WAS_ENABLED and not _COMMAND:
        gc.freeze()
        gc.enable()


def settle() -> None:
    """Freeze what start-up left alive, for a process endoik owns (the command line), and turn
    the collector back on if it was on."""
    gc.freeze()
    if _WAS_ENABLED:
        gc.enable()


_BLAS = "scipy.linalg.cython_blas"


class _BindBlas(importlib.abc.MetaPathFinder):
    """Once ``scipy.linalg`` is imported, bind the ``cython_blas`` loaded before it to it.

    A submodule loaded before its package is found by every import statement, but is not an
    attribute of the package (``scipy.linalg.cython_blas``) unless the import system loads it
    after the package; this finder restores that, and then leaves :data:`sys.meta_path`.
    """

    def find_spec(self, fullname: str, path: Any, target: Any = None) -> Any:
        if fullname != "scipy.linalg":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(fullname, path)
        loader = None if spec is None else spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        run = loader.exec_module

        def exec_module(module: ModuleType) -> None:
            run(module)
            if _BLAS in sys.modules and not hasattr(module, "cython_blas"):
                setattr(module, "cython_blas", sys.modules[_BLAS])  # noqa: B010

        loader.exec_module = exec_module  # type: ignore[method-assign]
        return spec


def _load_cython_blas() -> None:
    """Load SciPy's ``cython_blas`` on its own, before Numba looks for it.

    On its first dispatch Numba checks that BLAS is there by importing
    ``scipy.linalg.cython_blas``, which first runs ``scipy.linalg``'s package initialiser:
    all of SciPy's linear algebra, its array-API layer and ``numpy.f2py``, none of
    which the kernels use. The extension module itself needs none of that, so it is loaded here
    from its file under its own name; Numba's import finds it in :data:`sys.modules` and takes
    its function pointers from it as before. Where the file is not found or does not load,
    nothing changes and Numba imports it the usual way.
    """
    if _BLAS in sys.modules or "scipy.linalg" in sys.modules:
        return
    scipy = importlib.util.find_spec("scipy")
    if scipy is None or not scipy.submodule_search_locations:
        return
    for folder in scipy.submodule_search_locations:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = Path(folder, "linalg", "cython_blas" + suffix)
            spec = importlib.util.spec_from_file_location(_BLAS, path)
            if not path.is_file() or spec is None or spec.loader is None:
                continue
            module = importlib.util.module_from_spec(spec)
            sys.modules[_BLAS] = module
            try:
                spec.loader.exec_module(module)
            except ImportError:
                del sys.modules[_BLAS]
                continue
            sys.meta_path.insert(0, _BindBlas())
            return


_load_cython_blas()
