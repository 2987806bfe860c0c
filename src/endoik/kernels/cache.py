"""The kernel cache's trust model: its folders, the per-user key and the signed records.

(see ``docs/reliability.md``)

- The cache folder (:func:`cache_dir`) is used only if it is a folder owned by this user and
  not writable by others (:func:`folder_state`); otherwise it is ignored with one
  :class:`~endoik.errors.KernelCacheWarning` and kernels go to a private temporary folder
  (:func:`fallback_folder`). endoik creates its folders 0700 and its files 0600.
- A generated module is never imported through ``sys.path`` (nothing in the cache folder can
  shadow another module) and never from byte code: its file is compared with the source
  generated now (or, on a warm start, with the SHA-256 of a signed index record), rewritten if
  it differs, and the text itself is compiled and run (:mod:`endoik.kernels.codegen`).
- A process that has generated an entry signs an index record of it (``endoik_index_*.sig``):
  the key of everything the text depends on (:func:`endoik.kernels.codegen.index_key`), the
  module's name and the SHA-256 of its text. A later process with the same key runs the
  entry's text without generating it again only if the record's HMAC verifies, its key is the
  key asked for and the text read has that SHA-256; anything else (no record, a tampered or
  unreadable one, a text edited since) is ignored: the source is generated, and entry and
  record are rewritten. Other signed records (:func:`read_record`) follow the same rules.
- Numba's cache files for endoik's modules live in ``numba/`` inside the cache folder (never
  under ``~/.cache/numba`` or ``NUMBA_CACHE_DIR``) and carry an HMAC-SHA256 written by endoik
  with a per-user key (:func:`key_file`, created 0600; see :mod:`endoik.kernels.numba_cache`).
  A file whose HMAC does not verify is treated as absent (compiled afresh and overwritten)
  *before* anything in it is unpickled.
- A cache that cannot be written (read-only, full, a folder where an entry file belongs) is
  still read when it holds valid entries; otherwise kernels go to a private temporary folder,
  or are compiled in memory, with one :class:`~endoik.errors.KernelCacheWarning`.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import hmac
import json
import os
import re
import shutil
import stat
import tempfile
import threading
import warnings
from pathlib import Path
from typing import Any

from endoik._io import read_regular, write_atomic
from endoik.errors import KernelCacheWarning

__all__ = ["CACHE_FILE_LIMIT", "NUMBA_FOLDER", "UnusableError", "cache_dir", "fallback_folder",
           "folder_state", "key_file", "package_digest", "private", "read_record", "record_stem",
           "signed", "verified", "warn_once", "write_private", "write_record", "write_text"]

#: Most bytes of one file read from the kernel cache (a kernel module, a signed record, a
#: Numba index or data file); larger files, and files that are not regular, count as absent.
CACHE_FILE_LIMIT = 256 << 20
#: Subfolder of the cache folder holding Numba's (signed) cache files.
NUMBA_FOLDER = "numba"
_RECORD = re.compile(r"^endoik_[a-z]+_[0-9a-f]{32}$")
_MAGIC = b"endoik-hmac-sha256\n"
_WARNED_FALLBACK = False
_FALLBACK: Path | None = None


def cache_dir() -> Path:
    """The kernel cache folder.

    Returns
    -------
    Path
        ``$ENDOIK_CACHE_DIR``, else ``$XDG_CACHE_HOME/endoik``, else ``~/.cache/endoik``.
    """
    env = os.environ.get("ENDOIK_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "endoik"


def key_file() -> Path:
    """The file of the per-user key of the cache's HMACs.

    It lies outside the cache folder, so that whoever can copy files into a cache cannot also
    sign them.

    Returns
    -------
    Path
        ``$ENDOIK_CACHE_KEY`` (a file path), else ``$XDG_CONFIG_HOME/endoik/cache-key``, else
        ``~/.config/endoik/cache-key``.
    """
    env = os.environ.get("ENDOIK_CACHE_KEY")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "endoik" / "cache-key"


def warn_once(text: str) -> None:
    """Issue ``text`` as a :class:`~endoik.errors.KernelCacheWarning`, once per process.

    Parameters
    ----------
    text : str
        The warning's message; later calls are silent.
    """
    global _WARNED_FALLBACK
    if not _WARNED_FALLBACK:
        _WARNED_FALLBACK = True
        warnings.warn(text, KernelCacheWarning, stacklevel=4)


# --- the key and the HMAC ---------------------------------------------------------------------
_KEY: bytes | None = None


def private(st: os.stat_result, *, readable_by_others: bool = True) -> bool:
    """Whether a file is owned by this user and not writable (nor, for a key, readable) by
    anyone else.

    Parameters
    ----------
    st : os.stat_result
        The file's status.
    readable_by_others : bool
        Whether others may read it (False for the key).

    Returns
    -------
    bool
    """
    mask = 0o022 if readable_by_others else 0o077
    return st.st_uid == os.getuid() and not st.st_mode & mask


def _read_key(path: Path) -> bytes | None:
    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode) or not private(st, readable_by_others=False):
            return None
        data = path.read_bytes()
    except OSError:
        return None
    return data if len(data) >= 32 else None


def _key() -> bytes:
    """The HMAC key: read from :func:`key_file`, created there (0600) on first use; a key
    file that cannot be read or made gives a key for this process only (then Numba's files
    are compiled afresh in every process) with one warning."""
    global _KEY
    if _KEY is not None:
        return _KEY
    path = key_file()
    key = _read_key(path)
    if key is None and not path.exists():
        try:
            path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
            tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(os.urandom(32))
            try:
                os.link(tmp, path)  # atomic: the first process to get here makes the key
            except FileExistsError:
                pass
            finally:
                tmp.unlink(missing_ok=True)
        except OSError:
            pass
        key = _read_key(path)
    if key is None:
        warn_once(f"kernel cache key {path} cannot be read or created (it must be a file of "
                  "this user readable by no one else); compiled kernels are not reused "
                  "across processes (set ENDOIK_CACHE_KEY to a private file)")
        key = os.urandom(32)
    _KEY = key
    return key


def _mac(path: str | Path, payload: bytes) -> bytes:
    return hmac.new(_key(), os.path.basename(path).encode() + b"\0" + payload,
                    hashlib.sha256).digest()


def signed(path: str | Path, payload: bytes) -> bytes:
    """The bytes of the signed file ``path`` holding ``payload``.

    Parameters
    ----------
    path : str or Path
        Where the file goes: its name is part of what the HMAC signs.
    payload : bytes
        The content.

    Returns
    -------
    bytes
        A magic line, the HMAC-SHA256 of the name and the payload under this user's key,
        then the payload.
    """
    return _MAGIC + _mac(path, payload) + payload


def verified(path: str | Path) -> bytes | None:
    """The payload of a signed file, checked before anything in it is unpickled or read.

    Parameters
    ----------
    path : str or Path
        A file written with :func:`signed`.

    Returns
    -------
    bytes or None
        The payload; None when the file is missing, not regular, larger than
        :data:`CACHE_FILE_LIMIT` or its HMAC does not verify.
    """
    try:
        data = read_regular(path, CACHE_FILE_LIMIT)  # never a FIFO, a device or a huge file
    except OSError:
        return None
    head = len(_MAGIC) + 32
    if len(data) < head or not data.startswith(_MAGIC):
        return None
    payload = data[head:]
    if not hmac.compare_digest(data[len(_MAGIC):head], _mac(path, payload)):
        return None
    return payload


def write_private(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically, 0600 (readers see the old file or the new).

    Parameters
    ----------
    path : Path
        The file.
    data : bytes
        Its new content.
    """
    write_atomic(path, data, mode=0o600)


def write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically, 0600.

    Parameters
    ----------
    path : Path
        The file.
    text : str
        Its new content, encoded as UTF-8.
    """
    write_private(path, text.encode())


# --- folders ------------------------------------------------------------------------------------
class UnusableError(Exception):
    """This cache folder cannot hold this entry (the reason is the message)."""


def folder_state(folder: Path) -> tuple[str, bool]:
    """Whether a cache folder can be trusted and written; made (0700) if missing.

    Parameters
    ----------
    folder : Path
        The cache folder.

    Returns
    -------
    tuple of (str, bool)
        ``(problem, writable)``: why ``folder`` cannot be trusted ("" if it can) and whether
        files can be created in it.
    """
    try:
        folder.mkdir(parents=True, exist_ok=True, mode=0o700)
        st = os.stat(folder)
    except OSError as exc:
        return f"cannot be created ({exc.strerror or exc})", False
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder", False
    if st.st_uid != os.getuid():
        return "belongs to another user", False
    if st.st_mode & 0o022:
        return (f"is writable by other users (mode {stat.filemode(st.st_mode)}; "
                f"chmod go-w {folder} to use it)"), False
    sub = folder / NUMBA_FOLDER
    if sub.exists() or sub.is_symlink():
        try:
            sst = os.lstat(sub)
        except OSError as exc:
            return f"has an unreadable {NUMBA_FOLDER}/ ({exc.strerror or exc})", False
        if not stat.S_ISDIR(sst.st_mode):
            return f"holds {sub}, which is not a folder", False
        if not private(sst):
            return f"holds {sub}, which is writable by others or not this user's", False
    return "", _writable(folder)


def _writable(folder: Path) -> bool:
    """Whether files can be created in ``folder``."""
    try:
        probe = folder / f".probe-{os.getpid()}-{threading.get_ident()}"
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.close(fd)
        probe.unlink()
        return True
    except OSError:
        return False


def fallback_folder() -> Path | None:
    """A private temporary folder for this process's kernels, removed at exit.

    Returns
    -------
    Path or None
        The folder (the same one on every call), or None if none can be made.
    """
    global _FALLBACK
    if _FALLBACK is None:
        try:
            _FALLBACK = Path(tempfile.mkdtemp(prefix=f"endoik-{os.getpid()}-"))
            atexit.register(shutil.rmtree, _FALLBACK, ignore_errors=True)
        except OSError:
            return None
    return _FALLBACK


# --- signed records and the index of entries ---------------------------------------------------
@functools.cache
def package_digest() -> str:
    """SHA-256 of the name and text of every file of this package (not its byte-code caches):
    part of the key of a record whose content this package's code computed.

    Returns
    -------
    str
        64 hex digits.
    """
    root = Path(__file__).parent.parent
    h = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if "__pycache__" in path.parts or not path.is_file():
            continue
        data = path.read_bytes()
        h.update(f"{path.relative_to(root).as_posix()}:{len(data)}:".encode() + data)
    return h.hexdigest()


def record_stem(kind: str, key: Any) -> str:
    """The name of the record of ``kind`` for ``key``, for :func:`read_record` and
    :func:`write_record`.

    Parameters
    ----------
    kind : str
        Lower-case letters: what the record holds (``index``, ``problem``, ``urdf``).
    key : object
        Strict JSON: everything the record's content depends on.

    Returns
    -------
    str
        ``endoik_<kind>_`` and 32 hex digits of the SHA-256 of the key's sorted JSON.
    """
    text = json.dumps(key, sort_keys=True)
    return f"endoik_{kind}_{hashlib.sha256(text.encode()).hexdigest()[:32]}"


def read_record(stem: str) -> Any | None:
    """The JSON payload of the signed record ``stem`` in the cache folder.

    Parameters
    ----------
    stem : str
        ``endoik_<kind>_<32 hex digits>`` (:func:`record_stem`).

    Returns
    -------
    object or None
        The payload; None when the folder cannot be trusted (see :func:`folder_state`), or
        the record is missing, unreadable, not signed with this user's key, or not JSON.

    Raises
    ------
    ValueError
        When ``stem`` is not a record's name.
    """
    if not _RECORD.match(stem):
        raise ValueError(f"not a record name: {stem!r}")
    folder = cache_dir()
    problem, _writable_now = folder_state(folder)
    if problem:
        return None
    payload = verified(folder / f"{stem}.sig")
    if payload is None:
        return None
    try:
        return json.loads(payload)
    except ValueError:  # UnicodeDecodeError included
        return None


def write_record(stem: str, data: Any) -> bool:
    """Sign and write ``data`` as the record ``stem`` in the cache folder, atomically.

    Parameters
    ----------
    stem : str
        ``endoik_<kind>_<32 hex digits>`` (:func:`record_stem`).
    data : object
        Strict JSON (no NaN nor infinity).

    Returns
    -------
    bool
        Whether it was written; False (and nothing written) when the folder cannot be
        trusted or written, or ``data`` is not strict JSON.

    Raises
    ------
    ValueError
        When ``stem`` is not a record's name.
    """
    if not _RECORD.match(stem):
        raise ValueError(f"not a record name: {stem!r}")
    folder = cache_dir()
    problem, writable = folder_state(folder)
    if problem or not writable:
        return False
    path = folder / f"{stem}.sig"
    try:
        payload = json.dumps(data, sort_keys=True, allow_nan=False).encode()
        write_private(path, signed(path, payload))
    except (OSError, ValueError):  # ValueError: not strict JSON (NaN, infinity)
        return False
    return True


