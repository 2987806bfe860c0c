"""The one patch to Numba's caching: where endoik's cache files go, and how they are signed.

Numba's on-disk cache (``cache=True``) would write its index and data files of a generated
kernel module beside the module or under ``NUMBA_CACHE_DIR`` and unpickle whatever it finds
there. For endoik's modules (:data:`ENTRY`, in a folder that :func:`trust_root` registered)
:func:`install` puts those files in ``numba/`` inside the cache folder and wraps each in an
HMAC of :mod:`endoik.kernels.cache`, checked before anything is unpickled; a file that fails is
treated as absent. It checks first that this Numba has the hooks it relies on (its caching
classes and their methods); without them it changes nothing and kernels are compiled without
Numba's disk cache.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import pickle
import re
from pathlib import Path
from types import ModuleType
from typing import Any

from endoik.kernels.cache import NUMBA_FOLDER, signed, verified, warn_once, write_private

__all__ = ["ENTRY", "entry_ok", "install", "purge", "trust_root"]

#: File names of endoik's generated kernel modules.
ENTRY = re.compile(r"^endoik_kernels_[0-9a-f]{16}\.py$")
#: Folders whose generated modules endoik loads (the cache folder, the private fallback).
_ROOTS: set[str] = set()
_READ_ONLY: set[str] = set()
_CLASSES = ("_SourceFileBackedLocatorMixin", "_CacheLocator", "CacheImpl")
_METHODS = ("_load_index", "_save_index", "_load_data", "_save_data", "_data_path", "_dump")


def trust_root(folder: Path, writable: bool) -> None:
    """Let Numba cache the endoik modules of ``folder`` in its signed ``numba/`` subfolder.

    Parameters
    ----------
    folder : Path
        A folder endoik loads generated modules from.
    writable : bool
        Whether it can be written (when not, failing saves are not warned about).
    """
    root = os.path.realpath(folder)
    _ROOTS.add(root)
    (_READ_ONLY.add if not writable else _READ_ONLY.discard)(root)


def _root_of(path: str | Path) -> str | None:
    parent = os.path.realpath(os.path.dirname(os.fspath(path)))
    return parent if parent in _ROOTS else None


def entry_ok(path: Path) -> bool:
    """Whether a Numba cache file carries a valid HMAC; only the signature is read.

    Parameters
    ----------
    path : Path
        A ``.nbi`` index or ``.nbc`` data file.

    Returns
    -------
    bool
        True when its HMAC verifies (nothing is unpickled).
    """
    return verified(path) is not None


def purge(folder: Path, name: str, *, everything: bool = False) -> int:
    """Remove the Numba cache files of module ``name`` whose HMAC does not verify.

    Parameters
    ----------
    folder : Path
        The cache folder (Numba's files are in its ``numba/``).
    name : str
        The generated module's name.
    everything : bool
        Remove all of them, verified or not.

    Returns
    -------
    int
        How many files were removed.
    """
    cache = folder / NUMBA_FOLDER
    removed = 0
    if not cache.is_dir():
        return 0
    for path in sorted(cache.glob(f"{name}.*")):
        if path.suffix in (".nbi", ".nbc") and (everything or not entry_ok(path)):
            with contextlib.suppress(OSError):
                path.unlink()
                removed += 1
    return removed


def _caching() -> ModuleType | None:
    """Numba's caching module when it has the hooks endoik relies on, else None."""
    try:
        from numba.core import caching
        from numba.core import config as numba_config

        if getattr(caching, "_endoik_hooked", False):
            return caching
        base = caching.IndexDataCacheFile
        if not all(hasattr(caching, attr) for attr in _CLASSES) or \
                not hasattr(caching.CacheImpl, "_locator_classes"):
            return None
        if getattr(numba_config, "CACHE_LOCATOR_CLASSES", None):
            return None  # the user chose the locators; endoik's files would escape them
        if not all(hasattr(base, attr) for attr in _METHODS):
            return None
    except (ImportError, AttributeError):
        return None
    return caching


def _locator(caching: ModuleType) -> type:
    """The locator of Numba's files of an endoik module: ``numba/`` beside it."""
    mixin, locator = caching._SourceFileBackedLocatorMixin, caching._CacheLocator

    class Locator(mixin, locator):  # type: ignore[misc, valid-type]
        """Numba's files of an endoik module: ``numba/`` beside it, whatever happens."""

        def __init__(self, py_func: Any, py_file: str) -> None:
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            self._cache_path = os.path.join(os.path.dirname(py_file), NUMBA_FOLDER)

        def ensure_cache_path(self) -> None:
            # a cache that cannot be written is still read; saving then fails quietly
            with contextlib.suppress(OSError):
                os.makedirs(self._cache_path, mode=0o700, exist_ok=True)

        def get_cache_path(self) -> str:
            return self._cache_path

        @classmethod
        def from_function(cls, py_func: Any, py_file: str) -> Any:
            if not ENTRY.match(os.path.basename(py_file)) or _root_of(py_file) is None:
                return None
            return cls(py_func, py_file)

    return Locator


def _signed_files(base: type) -> type:
    """Numba's index and data files (``base``) with endoik's HMAC in front."""

    class SignedFiles(base):  # type: ignore[misc, valid-type]
        """Numba's index and data files with endoik's HMAC in front, checked before
        unpickling; a file that fails is treated as absent."""

        def _load_index(self) -> dict:
            payload = verified(self._index_path)
            if payload is None:
                return {}
            fh = io.BytesIO(payload)
            if pickle.load(fh) != self._version:
                return {}
            stamp, overloads = pickle.loads(fh.read())
            return overloads if stamp == self._source_stamp else {}

        def _save_index(self, overloads: dict) -> None:
            fh = io.BytesIO()
            pickle.dump(self._version, fh, protocol=-1)
            fh.write(self._dump((self._source_stamp, overloads)))
            self._store(self._index_path, fh.getvalue())

        def _load_data(self, name: str) -> Any:
            payload = verified(self._data_path(name))
            if payload is None:
                raise OSError(errno.ENOENT, "no verified cache file", name)
            return pickle.loads(payload)

        def _save_data(self, name: str, data: Any) -> None:
            self._store(self._data_path(name), self._dump(data))

        def _store(self, path: str, payload: bytes) -> None:
            try:
                write_private(Path(path), signed(path, payload))
            except OSError as exc:
                folder = os.path.dirname(os.path.dirname(path))
                if os.path.realpath(folder) not in _READ_ONLY:
                    warn_once(f"kernel cache folder {folder} cannot be written "
                              f"({exc.strerror or exc}); compiled kernels are kept in "
                              "memory for this process")

    return SignedFiles


def install() -> bool:
    """Teach Numba where endoik's kernels are cached and to sign those files (once).

    Returns
    -------
    bool
        True when the hooks are in place; False (then kernels are compiled without Numba's
        disk cache) if this Numba lacks them or the user chose Numba's cache locators.
    """
    caching = _caching()
    if caching is None:
        return False
    if getattr(caching, "_endoik_hooked", False):
        return True
    base = caching.IndexDataCacheFile
    signed_files = _signed_files(base)

    def files(cache_path: str, filename_base: str, source_stamp: Any) -> Any:
        kind = signed_files if os.path.basename(cache_path) == NUMBA_FOLDER and \
            _root_of(cache_path) is not None else base
        return kind(cache_path=cache_path, filename_base=filename_base,
                    source_stamp=source_stamp)

    # Numba looks the class up by this name when it makes a cache's index and data files:
    # a factory in its place routes endoik's folder to the signed files (a hook
    # Numba does not offer; its module has no type stubs, hence the setattr)
    setattr(caching, "IndexDataCacheFile", files)  # noqa: B010
    caching.CacheImpl._locator_classes.insert(0, _locator(caching))
    setattr(caching, "_endoik_hooked", True)  # noqa: B010
    return True
