"""Output files and progress: one atomic write, one JSON encoding, one progress display.

Every file endoik writes goes through a temporary file in the same folder and a rename, so a
reader (or a crash) sees the old file or the new one, never a part. JSON is strict: NaN and
infinity, which are not JSON, are written as ``null`` (see ``docs/errors.md``), so that every
JSON reader accepts the file. :class:`Outputs` checks a set of output paths before any work
and commits them together, leaving nothing behind when one of them fails;
:func:`check_clashes` refuses outputs that would overwrite an input or each other.
:func:`read_regular` is the one way files of the cache and of sweep folders are read: only
regular files, never blocking, within a size limit. :class:`FolderLock` makes one process
the only writer of a folder (an OS lock, released when the process dies).
"""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import shutil
import stat
import sys
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from endoik.errors import InvalidInputError

__all__ = ["FolderLock", "Outputs", "Progress", "atomic_path", "check_clashes", "check_output",
           "jsonable", "read_regular", "to_json", "write_atomic", "write_json"]

#: Most bytes :func:`read_regular` reads from a small record (JSON, TOML, kernel text).
RECORD_LIMIT = 64 << 20
#: Longest file name (one path component) endoik writes, its temporary name included.
NAME_MAX = 255


def jsonable(value: Any) -> Any:
    """``value`` with NumPy arrays and scalars as lists and numbers, tuples as lists, and
    every non-finite float (NaN, infinity) as None, ready for strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist"):  # NumPy arrays and scalars
        return jsonable(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "to_dict"):
        return jsonable(value.to_dict())
    return str(value)


def to_json(data: Any, *, indent: int | None = 1) -> str:
    """Strict JSON text of ``data`` (see :func:`jsonable`): any JSON reader accepts it."""
    return json.dumps(jsonable(data), indent=indent, allow_nan=False)


def _tmp(path: Path) -> Path:
    """A hidden temporary name beside ``path`` that keeps its suffixes (writers that choose a
    format by the suffix, such as figures or ``.ros.json`` exports, still see it)."""
    base, dot, rest = path.name.partition(".")
    return path.with_name(f".{base}.{os.getpid()}.{threading.get_ident()}.tmp{dot}{rest}")


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block
    ends without an exception, removed otherwise."""
    target = Path(path)
    tmp = _tmp(target)
    try:
        yield tmp
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_atomic(path: str | Path, data: str | bytes, *, mode: int = 0o666) -> None:
    """Write ``data`` to ``path`` through a temporary file (created with ``mode``, less the
    umask), an fsync and a rename."""
    with atomic_path(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` as strict JSON (:func:`to_json`), atomically."""
    write_atomic(path, to_json(data) + "\n")


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink() and p != p.parent:
        p = p.parent
    return p


def check_output(option: str, path: str | Path, *, folder: bool = False,
                 suffix: str | None = None) -> Path:
    """Check, before any work, that ``path`` can be written (a file, or a folder with
    ``folder``): it is not the other kind of thing, and its nearest existing parent is a
    writable folder. Nothing is created. Raises InvalidInputError naming ``option``."""
    p = Path(path)
    kind = "folder" if folder else "file"
    if suffix is not None and p.suffix.lower() != suffix:
        raise InvalidInputError(option, str(path), f"a file name ending in {suffix}")
    if str(path) == "" or (not folder and str(path).endswith(("/", os.sep))):
        raise InvalidInputError(option, str(path), f"a {kind} name")
    if "\0" in str(path):
        raise InvalidInputError(option, str(path), f"a {kind} name without NUL characters")
    longest = max((len(os.fsencode(part)) for part in p.parts), default=0)
    if longest > NAME_MAX or len(os.fsencode(_tmp(p).name)) > NAME_MAX:
        raise InvalidInputError(option, str(path), f"a {kind} name of at most "
                                f"{NAME_MAX - 40} bytes per folder or file name (the "
                                "temporary name it is written to is longer)")
    try:
        return _check_kind(option, path, p, folder, kind)
    except OSError as exc:
        raise InvalidInputError(option, str(path), f"a path that can be used "
                                f"({exc.strerror or exc})") from None


def _check_kind(option: str, path: str | Path, p: Path, folder: bool, kind: str) -> Path:
    if p.exists():
        if folder and not p.is_dir():
            raise InvalidInputError(option, str(path), "a folder (it is a file)")
        if not folder and p.is_dir():
            raise InvalidInputError(option, str(path), "a file name (it is a folder)")
        if not os.access(p if folder else p.parent, os.W_OK):
            raise InvalidInputError(option, str(path), f"a writable {kind} (permission denied)")
        return p
    base = _existing_ancestor(p.parent if not folder else p)
    if not base.is_dir():
        raise InvalidInputError(option, str(path), f"a {kind} whose parent is a folder ({base} "
                                "is a file)")
    if not os.access(base, os.W_OK | os.X_OK):
        raise InvalidInputError(option, str(path), f"a writable {kind} ({base} is not "
                                "writable)")
    return p


def _resolved(path: str | Path) -> Path:
    """``path`` made absolute with every symlink followed (the part that exists)."""
    return Path(os.path.realpath(os.path.abspath(os.fspath(path))))


def _same_file(a: str | Path, b: str | Path) -> bool:
    try:
        return os.path.samefile(a, b)  # hard links, bind mounts
    except OSError:
        return False


def check_clashes(inputs: dict[str, Any], outputs: dict[str, Any],
                  folders: Any = ()) -> None:
    """Refuse, before any work, an output that is an input or another output.

    ``inputs`` and ``outputs`` map an option name to a path or a list of paths (None is
    skipped); ``folders`` names the outputs that are folders. Paths are compared resolved,
    symlinks followed: an output equal to an input (or the same file by another name), two
    outputs at one path, or an output inside an output folder, are refused naming both
    options (:class:`~endoik.errors.InvalidInputError`), so that nothing is overwritten and
    nothing is written.
    """
    def items(table: dict[str, Any]) -> list[tuple[str, str, Path]]:
        out = []
        for option, value in table.items():
            values = value if isinstance(value, (list, tuple)) else [value]
            for item in values:
                if item is not None and str(item) != "":
                    out.append((option, str(item), _resolved(item)))
        return out

    ins, outs = items(inputs), items(outputs)
    folder_options = set(folders)
    for o_opt, o_raw, o_path in outs:
        for i_opt, i_raw, i_path in ins:
            if o_path == i_path or _same_file(o_raw, i_raw):
                raise InvalidInputError(o_opt, o_raw, f"a path other than the input "
                                        f"{i_opt} {i_raw!r} (it would be overwritten)")
            if o_opt in folder_options and o_path in i_path.parents and \
                    i_path.suffix.lower() in (".png", ".gif", ".html", ".json"):
                raise InvalidInputError(o_opt, o_raw, f"a folder that does not hold the "
                                        f"input {i_opt} {i_raw!r} (it could be overwritten)")
    for i, (a_opt, a_raw, a_path) in enumerate(outs):
        for b_opt, b_raw, b_path in outs[i + 1:]:
            if a_path == b_path or _same_file(a_raw, b_raw):
                raise InvalidInputError(b_opt, b_raw, f"a path other than {a_opt} {a_raw!r} "
                                        "(two outputs at one path)")
            for (x_opt, x_raw, x_path), (y_opt, y_raw, y_path) in (
                    ((a_opt, a_raw, a_path), (b_opt, b_raw, b_path)),
                    ((b_opt, b_raw, b_path), (a_opt, a_raw, a_path))):
                if x_path in y_path.parents:
                    raise InvalidInputError(y_opt, y_raw, f"a path outside {x_opt} "
                                            f"{x_raw!r} (one output inside another)")


def read_regular(path: str | Path, limit: int = RECORD_LIMIT) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes.

    Opened with ``O_NONBLOCK`` and checked with ``fstat`` before a byte is read, so a FIFO,
    a socket or a device (a symlink to ``/dev/zero``) is refused at once rather than read
    forever; a file that grows past ``limit`` while it is read is refused too. Raises
    OSError (``EINVAL`` for a file that is not regular, ``EFBIG`` for one too large), which
    the readers of the cache and of sweep folders treat as a missing or corrupt file.
    """
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    fd = os.open(path, flags)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise OSError(errno.EINVAL, "not a regular file", str(path))
        if st.st_size > limit:
            raise OSError(errno.EFBIG, f"larger than {limit} bytes", str(path))
        parts, total = [], 0
        while True:
            block = os.read(fd, min(1 << 20, limit + 1 - total))
            if not block:
                break
            parts.append(block)
            total += len(block)
            if total > limit:
                raise OSError(errno.EFBIG, f"larger than {limit} bytes", str(path))
        return b"".join(parts)
    finally:
        os.close(fd)


class FolderLock:
    """An exclusive, non-blocking OS lock (``flock``) on a folder, held until :meth:`release`.

    The kernel releases it when the process ends, however it ends (a SIGKILL included), so
    a killed writer never leaves a stale lock; a second writer is refused at once with
    :class:`~endoik.errors.InvalidInputError` naming ``option``. Nothing is written into the
    folder.
    """

    def __init__(self, option: str, folder: str | Path) -> None:
        import fcntl

        self.folder = Path(folder)
        self._fd: int | None = os.open(self.folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
                                       | getattr(os, "O_CLOEXEC", 0))
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(self._fd)
            self._fd = None
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise InvalidInputError(option, str(folder), "a folder no other process is "
                                        "writing to (another endoik sweep holds its lock; wait "
                                        "for it to end, or choose another folder)") from None
            raise

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the only descriptor releases the lock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *_: Any) -> None:
        self.release()


class Outputs:
    """Output files of one command, written to temporary names and committed together.

    ``stage(path)`` gives the temporary path to write ``path`` to (its folder is created
    and remembered); ``commit()`` renames every staged file onto its name; ``discard()``
    (also on leaving a ``with`` block by an exception) removes the staged files and the
    folders this object created, so that a refusal leaves nothing behind.
    """

    def __init__(self) -> None:
        self._staged: list[tuple[Path, Path]] = []
        self._made: list[Path] = []

    def folder(self, path: str | Path) -> Path:
        """Create ``path`` (and missing parents), remembering what was created."""
        p = Path(path)
        missing = []
        q = p
        while not q.exists() and q != q.parent:
            missing.append(q)
            q = q.parent
        p.mkdir(parents=True, exist_ok=True)
        self._made += reversed(missing)
        return p

    def stage(self, path: str | Path) -> Path:
        target = Path(path)
        self.folder(target.parent)
        tmp = _tmp(target)
        self._staged.append((tmp, target))
        return tmp

    def commit(self) -> list[str]:
        done = []
        for tmp, target in self._staged:
            if tmp.is_dir() and target.is_dir():  # a folder output (a rosbag2) replaced whole
                old = tmp.with_name(tmp.name + ".old")
                os.rename(target, old)
                os.rename(tmp, target)
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.replace(tmp, target)
            done.append(str(target))
        self._staged = []
        self._made = []
        return done

    def discard(self) -> None:
        for tmp, _ in self._staged:
            if tmp.is_dir() and not tmp.is_symlink():
                shutil.rmtree(tmp, ignore_errors=True)
            with contextlib.suppress(OSError):
                tmp.unlink()
        for folder in reversed(self._made):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if still empty
        self._staged = []
        self._made = []

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: Any, *_: Any) -> None:
        if exc_type is not None:
            self.discard()


class Progress:
    """A progress display on stderr, shown only when stderr is a terminal: named stages
    (``stage(text)``) or a count (``update(n)`` after ``Progress(total, unit=...)``)."""

    def __init__(self, total: int, *, enabled: bool | None = None, unit: str = "",
                 desc: str = "", initial: int = 0) -> None:
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self.bar: Any = None
        self.stages = not unit
        if self.enabled:
            from tqdm import tqdm

            size = shutil.get_terminal_size((80, 24))
            fmt = "{desc} [{n_fmt}/{total_fmt}] {elapsed}" if self.stages else None
            self.bar = tqdm(total=total, file=sys.stderr, leave=False, initial=initial,
                            ncols=size.columns or 80, nrows=size.lines or 24, desc=desc,
                            unit=unit or "it", **({"bar_format": fmt} if fmt else {}))

    def stage(self, text: str) -> None:
        if self.bar is not None:
            if self.bar.desc:
                self.bar.update(1)
            self.bar.set_description_str(text)

    def update(self, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()
