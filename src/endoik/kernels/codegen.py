"""The kernel module of a :class:`~endoik.problem.model.Model`: generated, cached, loaded.

:func:`load_kernels` is the one way to a model's compiled kernels. The module's text comes
from :mod:`endoik.kernels.source` (SymPy printed as Numba functions, then the engine); it is
written to the cache folder so that Numba's own on-disk cache (``cache=True``, signed by
:mod:`endoik.kernels.numba_cache`) makes a second process start in about a second; and a signed
index record (:func:`index_key`) lets that process skip generating the text again. The rules
by which anything in the cache is trusted are those of :mod:`endoik.kernels.cache`.
"""

from __future__ import annotations

import functools
import hashlib
import hmac
import importlib.metadata
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from endoik import _validate
from endoik._io import read_regular
from endoik.errors import ModelError
from endoik.expressions import check_tree
from endoik.kernels import numba_cache
from endoik.kernels import source as text
from endoik.kernels.cache import (
    CACHE_FILE_LIMIT,
    NUMBA_FOLDER,
    UnusableError,
    cache_dir,
    fallback_folder,
    folder_state,
    key_file,
    read_record,
    record_stem,
    warn_once,
    write_record,
    write_text,
)
from endoik.kernels.driven_source import driven_chain
from endoik.kernels.source import (
    kernel_source,
    numpy_errors,
    output_functions,
    slp_vectorised,
    stage_functions,
    template_digest,
)

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = [
    "CACHE_FILE_LIMIT",
    "NUMBA_FOLDER",
    "cache_dir",
    "index_key",
    "kernel_info",
    "kernel_source",
    "key_file",
    "load_generated",
    "load_kernels",
    "output_functions",
    "read_record",
    "record_stem",
    "slp_vectorised",
    "stage_functions",
    "sympy_version",
    "template_digest",
    "write_record",
]

#: Whether the kernels of a model given by a chain's numbers take the basis size at run time:
#: one compile then serves every basis size, moved mount and chain of the model's sizes (see
#: :func:`load_kernels`). Their sensitivity pass steps column by column
#: (:mod:`endoik.kernels.step_source`), which needs no literal basis size to be as fast as the
#: specialised kernels, with the same numbers bit for bit.
CHAIN_ANY_BASIS = True
_LOADED: dict[str, ModuleType] = {}
_BY_MODEL: dict[tuple[str, str, int | None, int, int, bool, str], ModuleType] = {}
_LOCK = threading.RLock()


# --- modules ------------------------------------------------------------------------------------
def _exec_module(name: str, path: Path, source: str) -> ModuleType:
    """The module ``name`` from the generated ``source``, with ``__file__ = path`` (so that
    Numba can cache it): compiled from the text itself, never from byte code, and never
    looked up through ``sys.path``."""
    module = ModuleType(name)
    module.__file__ = str(path)
    sys.modules[name] = module  # Numba rebuilds cached functions by module name
    try:
        exec(compile(source, str(path), "exec"), module.__dict__)  # our own generated text
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def _in_memory(name: str, source: str) -> ModuleType:
    """The kernel module compiled from ``source`` without any file (Numba's cache off)."""
    module = ModuleType(name)
    module.__file__ = f"<endoik kernels {name}>"
    sys.modules[name] = module
    code = compile(source.replace("cache=True", "cache=False"), module.__file__, "exec")
    exec(code, module.__dict__)  # our own generated source, not user text
    return module


def _load_entry(folder: Path, name: str, source: str, writable: bool = True) -> ModuleType:
    """Check, (re)write and load the cache entry ``name`` in ``folder``; raises
    :class:`~endoik.kernels.cache.UnusableError` when the folder cannot
    hold it."""
    path = folder / f"{name}.py"
    try:
        current = read_regular(path, CACHE_FILE_LIMIT).decode() if path.exists() or \
            path.is_symlink() else None
    except (OSError, UnicodeDecodeError) as exc:
        if isinstance(exc, IsADirectoryError) or path.is_dir():
            raise UnusableError(f"holds a folder where the file {path.name} belongs") from None
        current = None
    if current != source:
        if not writable:
            raise UnusableError("cannot be written and holds no valid entry for this model")
        try:
            write_text(path, source)  # Numba then sees a new source stamp and recompiles
        except OSError as exc:
            raise UnusableError(f"cannot be written ({exc.strerror or exc})") from None
    numba_cache.trust_root(folder, writable)
    if writable:
        numba_cache.purge(folder, name)
    try:
        return _exec_module(name, path, source)
    except Exception:
        if not writable:
            raise
        # a Numba cache file that cannot be used: rebuild the entry once from scratch
        numba_cache.purge(folder, name, everything=True)
        return _exec_module(name, path, source)


@functools.cache
def sympy_version() -> str:
    """SymPy's version, read from its installed metadata (without importing it).

    Returns
    -------
    str
    """
    try:
        return importlib.metadata.version("sympy")
    except importlib.metadata.PackageNotFoundError:  # not installed as a distribution
        return str(sp.__version__)


def record_versions(*, numba_too: bool = False) -> dict[str, str]:
    """The versions a record of the kernel cache depends on besides this package's files:
    Python's, NumPy's and SymPy's (and Numba's).

    Parameters
    ----------
    numba_too : bool
        Whether Numba's version is one of them.

    Returns
    -------
    dict
        Name to version.
    """
    out = {"python": sys.version, "numpy": np.__version__, "sympy": sympy_version()}
    if numba_too:
        out["numba"] = numba.__version__
    return out


def index_key(model: Model, b: int | None) -> dict[str, Any]:
    """Everything the text of the kernel module of ``model`` for ``b`` depends on: the key of
    its index record.

    Parameters
    ----------
    model : Model
        The model.
    b : int or None
        The basis size after ``ENDOIK_SPECIALISE`` (None: any).

    Returns
    -------
    dict
        The model's structure digest (less the number of a chain's driven joints, which
        kernels for any ``b`` count at run time) and name, ``b``, ``ENDOIK_SPECIALISE``, the
        block layout, the SLP setting, :func:`template_digest` and the SymPy, Numba and
        Python versions.
    """
    return {"structure": _structure(model, b), "name": _kernel_name(model), "b": b,
            "specialise": os.environ.get("ENDOIK_SPECIALISE", "0") != "0",
            "blocks": [text.BLOCK_ABOVE, text.BLOCK_BYTES], "slp": slp_vectorised(),
            "templates": template_digest(), "sympy": sympy_version(),
            "numba": numba.__version__, "python": sys.version}


def _structure(model: Model, b: int | None) -> str:
    """The digest of what the kernels of ``model`` for ``b`` are made of: its structure
    digest, or, for a chain's driven joints counted at run time (``b`` None), the digest of
    the platform's part alone (``Model.driven_digest``)."""
    return model.driven_digest if b is None and driven_chain(model) else model.structure_digest


def _kernel_name(model: Model) -> str:
    """The name the kernels of ``model`` are known by: its own, or ``"chain"`` for a model
    given by a chain's numbers (whose kernels serve every chain of its sizes)."""
    return "chain" if getattr(model, "kinematics", None) is not None else model.name


def _checked_expressions(model: Model) -> list[Any]:
    """The expressions printed into the kernels of ``model``: ``G`` and ``k``, or ``G``
    alone and the platform's pose for a model given by a chain's numbers."""
    kin = getattr(model, "kinematics", None)
    if kin is not None:
        return [*model.G, *kin.pose]
    return [*model.G, *model.k]


def _indexed(key: dict[str, Any]) -> tuple[str, str] | None:
    """``(module name, source)`` of the entry the signed index record of ``key`` names,
    when the record verifies and the entry's text is the one it was made with; else None."""
    record = read_record(record_stem("index", key))
    if not isinstance(record, dict) or record.get("key") != key:
        return None
    name, digest = record.get("module"), record.get("sha256")
    if not isinstance(name, str) or not numba_cache.ENTRY.match(f"{name}.py") \
            or not isinstance(digest, str):
        return None
    try:
        data = read_regular(cache_dir() / f"{name}.py", CACHE_FILE_LIMIT)
        source = data.decode()
    except (OSError, UnicodeDecodeError):
        return None
    if not hmac.compare_digest(hashlib.sha256(data).hexdigest(), digest):
        return None
    return name, source


def _index(key: dict[str, Any], module: ModuleType, source: str) -> None:
    """Sign the index record of ``key`` for ``module`` when it was loaded from the cache
    folder itself (not a private fallback, not memory)."""
    path = Path(module.__file__ or "")
    if not path.is_absolute() or os.path.realpath(path.parent) != os.path.realpath(cache_dir()):
        return
    write_record(record_stem("index", key), {"key": key, "module": module.__name__,
                                    "sha256": hashlib.sha256(source.encode()).hexdigest()})


def load_kernels(model: Model, b: int | None = None) -> ModuleType:
    """Compiled kernel module for ``model``, generated and written to the cache on first use.

    Parameters
    ----------
    model : Model
        The model.
    b : int, optional
        Basis functions per control the module is specialised on where the environment
        sets ``ENDOIK_SPECIALISE=1`` (and the model is not given by a chain's numbers,
        ``Model.kinematics``, while :data:`CHAIN_ANY_BASIS`); by default, and when None,
        the module serves any ``b`` (one compile for every basis size). A module for any
        ``b`` steps the sensitivity column by column (:mod:`endoik.kernels.step_source`):
        the same numbers as the specialised module's, bit for bit, in no more time per
        iteration (docs/benchmarks.md).

    Returns
    -------
    ModuleType
        The kernel module (one per model, basis size or any, and block layout in a
        process).

    Raises
    ------
    ModelError
        When ``model`` is not a model, is too large, or its kernels cannot be generated.

    Notes
    -----
    The model's size is checked first (at most :data:`endoik._validate.MAX_DIM` in each
    dimension, expressions bounded by :func:`endoik.expressions.check_tree`), so that no
    request spends minutes in SymPy or Numba. The cache follows the trust model of
    :mod:`endoik.kernels.cache`: the source is generated only when no signed index record of
    :func:`index_key` names an entry whose text verifies; an entry whose text does not match
    what was generated is rewritten; Numba's cache files are loaded only when their HMAC
    verifies. Files are
    replaced atomically, so processes compiling the same model at once all succeed. A cache
    folder that cannot be trusted or used falls back to a private temporary folder (or,
    failing that, to compiling in memory) with one
    :class:`~endoik.errors.KernelCacheWarning` per process.
    """
    if not hasattr(type(model), "structure_digest"):
        raise ModelError(f"load_kernels: expected an endoik.Model, got {type(model).__name__}")
    if os.environ.get("ENDOIK_SPECIALISE", "0") == "0" or (
            CHAIN_ANY_BASIS and getattr(model, "kinematics", None) is not None):
        b = None  # kernels generic in the basis size: one compile serves every basis
    _validate.model_size(model)
    # before anything prints or hashes the expressions (SymPy orders terms numerically); a
    # model whose digest is known already (one rebuilt from the cache, see endoik.io.warm) is
    # checked only if its kernels must be generated
    checked = "structure_digest" not in vars(model)
    if checked:
        check_tree(f"model {model.name!r}: G and k", _checked_expressions(model))
    # one module per basis size (and block layout, and compiled inverses declared)
    memo = (_structure(model, b), _kernel_name(model), b, text.BLOCK_ABOVE, text.BLOCK_BYTES,
            slp_vectorised(), template_digest())
    with _LOCK:
        if memo in _BY_MODEL:
            return _BY_MODEL[memo]
        key = index_key(model, b)
        hit = _indexed(key) if numba_cache.install() else None
    if hit is not None:
        name, source = hit  # the text this user's process generated for this key
    else:
        if not checked:
            check_tree(f"model {model.name!r}: G and k", _checked_expressions(model))
        name, source = _generated(model, b)
    with _LOCK:
        if name not in _LOADED:
            _LOADED[name] = _load(name, source)
        if hit is None:
            _index(key, _LOADED[name], source)
        _BY_MODEL[memo] = _LOADED[name]
        return _LOADED[name]


def load_generated(key: dict[str, Any], generate: Callable[[], str]) -> ModuleType:
    """The compiled module of generated kernel text other than a model's own (such as
    :func:`endoik.kernels.source.verify_source`), cached and indexed as :func:`load_kernels`
    caches one: ``generate`` runs only when no signed index record of ``key`` names an entry
    whose text verifies (so that a warm process needs no SymPy).

    Parameters
    ----------
    key : dict
        Strict JSON: everything the text depends on.
    generate : callable
        Returns the module's text (``error_model="numpy"`` is added to its ``@njit``).

    Returns
    -------
    ModuleType
        The module (one per text in a process).
    """
    with _LOCK:
        hit = _indexed(key) if numba_cache.install() else None
    if hit is not None:
        name, source = hit
    else:
        source = numpy_errors(generate())
        digest = hashlib.sha256((source + numba.__version__ + sys.version).encode()
                                ).hexdigest()[:16]
        name = f"endoik_kernels_{digest}"
    with _LOCK:
        if name not in _LOADED:
            _LOADED[name] = _load(name, source)
        if hit is None:
            _index(key, _LOADED[name], source)
        return _LOADED[name]


def _generated(model: Model, b: int | None) -> tuple[str, str]:
    """``(module name, source)`` of the kernel module of ``model`` for ``b``, generated now."""
    try:
        source = kernel_source(model, b)
    except Exception as exc:  # SymPy cannot print some expression as plain Python
        raise ModelError(f"model {model.name!r}: cannot generate kernels "
                         f"({type(exc).__name__}: {exc})") from exc
    source = numpy_errors(source)
    digest = hashlib.sha256((source + numba.__version__ + sys.version).encode()
                            ).hexdigest()[:16]
    return f"endoik_kernels_{digest}", source


def _load(name: str, source: str) -> ModuleType:
    """The module ``name`` of ``source``: from the cache folder, a private fallback folder or
    memory, whichever can hold it first (with one warning when it is not the cache folder)."""
    if not numba_cache.install():
        warn_once("this Numba version offers no cache hooks endoik can sign; kernels are "
                   "compiled in memory for this process")
        return _in_memory(name, source)
    folder = cache_dir()
    problem, writable = folder_state(folder)
    if not problem:
        try:
            return _load_entry(folder, name, source, writable)
        except UnusableError as exc:
            problem = str(exc)
    fallback = fallback_folder()
    where = f"go to {fallback} for this process only" if fallback else "are compiled in memory"
    warn_once(f"kernel cache folder {folder} {problem}; compiled kernels {where} "
               "(set ENDOIK_CACHE_DIR to a folder of your own)")
    if fallback is not None:
        try:
            return _load_entry(fallback, name, source, True)
        except UnusableError:
            pass
    return _in_memory(name, source)


def kernel_info(model: Model) -> dict[str, Any]:
    """Where the kernels of ``model`` live.

    Parameters
    ----------
    model : Model
        The model (its kernels are loaded).

    Returns
    -------
    dict
        ``module`` (its name) and ``path`` (its file).
    """
    module = load_kernels(model)
    return {"module": module.__name__, "path": module.__file__}
