"""The folder of a sweep: its chunk files, their records and its manifest, owned by the sweep.

``OUT/chunk-NNNNN.parquet`` holds a chunk's rows and ``OUT/_chunk-NNNNN.json`` its record (the
sweep's digest, its row count and SHA-256); ``OUT/_sweep.json``, the manifest, holds the
sweep's digest and sizes and lists exactly the chunk files in the folder. A folder holding
anything but this sweep's files is refused before any work (:func:`check_out`); every record
is read only if it is a regular file of bounded size.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import stat
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from endoik._io import check_output, read_regular, write_atomic
from endoik.errors import InvalidInputError

if TYPE_CHECKING:
    from endoik.io.sweep_plan import Sweep

__all__ = ["CHUNK_LIMIT", "FILE_LIMIT", "MANIFEST", "check_out", "chunk_ok", "chunk_path",
           "finish", "load_results", "manifest_info", "read_record", "record_path", "sha256",
           "write_parquet_atomic"]

MANIFEST = "_sweep.json"


_FORMAT = 3


#: The files of a sweep folder: chunks, their records, the manifest, and the hidden
#: temporary files of a writer that was killed (``.NAME.<pid>...tmp...``).
_CHUNK = re.compile(r"chunk-(\d{5,})\.parquet")


_RECORD = re.compile(r"_chunk-(\d{5,})\.json")


_TEMPORARY = re.compile(r"\.(?:_?chunk-\d{5,}|_sweep)\..*tmp.*")


#: Most bytes of a sweep file, a manifest or a chunk record.
FILE_LIMIT = 16 << 20


#: Most bytes of one chunk file.
CHUNK_LIMIT = 4 << 30


def chunk_path(out_dir: Path, index: int) -> Path:
    """The file of chunk ``index`` in the folder ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        The sweep's folder.
    index : int
        The chunk.

    Returns
    -------
    Path
        ``OUT/chunk-NNNNN.parquet``.
    """
    return out_dir / f"chunk-{index:05d}.parquet"


def record_path(out_dir: Path, index: int) -> Path:
    """The record of chunk ``index`` in the folder ``out_dir``.

    Parameters
    ----------
    out_dir : Path
        The sweep's folder.
    index : int
        The chunk.

    Returns
    -------
    Path
        ``OUT/_chunk-NNNNN.json``.
    """
    return out_dir / f"_chunk-{index:05d}.json"


def sha256(path: Path) -> str:
    """SHA-256 of a chunk file, read only if it is a regular file (OSError otherwise).

    Parameters
    ----------
    path : Path
        The chunk file.

    Returns
    -------
    str
        The hexadecimal digest.
    """
    return hashlib.sha256(read_regular(path, CHUNK_LIMIT)).hexdigest()


def read_record(path: Path) -> Any:
    """A record of the folder (manifest or chunk record): a regular file of bounded size
    holding JSON; OSError or ValueError otherwise (a record nested too deeply included).

    Parameters
    ----------
    path : Path
        The record.

    Returns
    -------
    object
        The JSON value.
    """
    try:
        return json.loads(read_regular(path, FILE_LIMIT))
    except RecursionError:
        raise ValueError(f"{path.name} nests too deeply") from None


def write_parquet_atomic(frame: pd.DataFrame, path: Path) -> None:
    """Write ``frame`` as Parquet to ``path`` through a hidden temporary file beside it,
    renamed onto it, so that no half-written chunk is left.

    Parameters
    ----------
    frame : pandas.DataFrame
        The chunk's rows.
    path : Path
        The chunk file.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def chunk_ok(sweep: Sweep, out_dir: str | Path, index: int) -> bool:
    """Whether chunk ``index`` in ``out_dir`` is complete: its file and its record exist, and
    the record's digest, row count and SHA-256 match this sweep and the file.

    Parameters
    ----------
    sweep : Sweep
        The sweep.
    out_dir : str or Path
        Its folder.
    index : int
        The chunk.

    Returns
    -------
    bool
        Whether the chunk is complete.
    """
    out = Path(out_dir)
    path, rec = chunk_path(out, index), record_path(out, index)
    try:
        record = read_record(rec)
        return (isinstance(record, dict) and record.get("digest") == sweep.digest
                and record.get("rows") == len(sweep.chunk_rows(index))
                and record.get("sha256") == sha256(path))
    except (OSError, ValueError):
        return False


def manifest_info(sweep: Sweep, out: Path) -> dict[str, Any]:
    """The manifest: the sweep's digest and sizes, and the chunk files now in ``out``.

    Parameters
    ----------
    sweep : Sweep
        The sweep.
    out : Path
        Its folder.

    Returns
    -------
    dict
        The manifest, JSON-ready.
    """
    files = sorted(p.name for p in out.glob("chunk-*.parquet"))
    return {"format": _FORMAT, "digest": sweep.digest, "rows": sweep.rows,
            "chunks": sweep.chunks, "chunk": sweep.chunk, "source": sweep.source,
            "files": files}


def _foreign(sweep: Sweep, out: Path) -> None:
    """Refuse a folder holding anything but this sweep's files: a stranger's file would be
    read by ``pandas.read_parquet(OUT)`` with the chunks (or make it fail)."""
    for entry in sorted(os.scandir(out), key=lambda e: e.name):
        name = entry.name
        match = _CHUNK.fullmatch(name) or _RECORD.fullmatch(name)
        if _TEMPORARY.fullmatch(name) and entry.is_file(follow_symlinks=False):
            continue
        if match is None and name != MANIFEST:
            raise InvalidInputError("out", str(out), "a folder holding only this sweep's files "
                                    f"(it holds {name!r}; choose an empty folder or another "
                                    "one)")
        if not stat.S_ISREG(entry.stat(follow_symlinks=False).st_mode):
            raise InvalidInputError("out", str(out), f"a folder whose {name} is a regular file "
                                    "(it is a link, a folder or a device; remove it)")


def check_out(sweep: Sweep, out: Path) -> bool:
    """Check ``out`` before any work: a writable folder, empty or holding this sweep and
    nothing else. Returns whether the manifest must be (re)written.

    Parameters
    ----------
    sweep : Sweep
        The sweep.
    out : Path
        Its folder.

    Returns
    -------
    bool
        Whether the manifest must be (re)written.

    Raises
    ------
    InvalidInputError
        A folder that cannot be written or read, or holds anything but this sweep's files.
    """
    check_output("out", out, folder=True)
    if not out.exists():
        return True
    try:
        _foreign(sweep, out)
    except OSError as exc:
        raise InvalidInputError("out", str(out), f"a readable folder ({exc.strerror or exc})"
                                ) from None
    chunks = sorted(out.glob("chunk-*.parquet"))
    path = out / MANIFEST
    if not path.exists():
        if chunks:
            raise InvalidInputError("out", str(out), "an empty folder or one holding this same "
                                    f"sweep (it holds {len(chunks)} chunk files but no "
                                    f"{MANIFEST}; choose another folder)")
        return True
    try:
        old = read_record(path)
        digest = old.get("digest") if isinstance(old, dict) else None
    except (OSError, ValueError) as exc:
        if chunks:
            raise InvalidInputError("out", str(out), f"a folder whose {MANIFEST} can be read "
                                    f"({exc}); remove the folder or choose another") from None
        return True
    if digest == sweep.digest:
        for name in sorted(p.name for p in out.iterdir()):
            match = _CHUNK.fullmatch(name) or _RECORD.fullmatch(name)
            if match is not None and int(match.group(1)) >= sweep.chunks:
                raise InvalidInputError("out", str(out), f"a folder holding only this "
                                        f"sweep's chunks 0 to {sweep.chunks - 1} (it holds "
                                        f"{name!r}, of no chunk of this sweep; remove it or "
                                        "choose another folder)")
        return False
    if chunks:
        raise InvalidInputError("out", str(out), "an empty folder or one holding this same "
                                f"sweep (it holds {len(chunks)} chunks of a different sweep, "
                                f"digest {digest}, not {sweep.digest}: the sweep file or its "
                                "model changed; choose another folder)")
    return True  # a manifest without results: replace it


def finish(sweep: Sweep, out: Path) -> None:
    """Remove chunk files whose record does not verify (a writer killed between the chunk and
    its record) and write the manifest listing exactly the chunks left, which are the
    files ``pandas.read_parquet(OUT)`` reads.

    Parameters
    ----------
    sweep : Sweep
        The sweep.
    out : Path
        Its folder.

    Raises
    ------
    InvalidInputError
        The manifest cannot be written.
    """
    for path in sorted(out.glob("chunk-*.parquet")):
        match = _CHUNK.fullmatch(path.name)
        if match is None or not chunk_ok(sweep, out, int(match.group(1))):
            with contextlib.suppress(OSError):
                path.unlink()
    try:
        write_atomic(out / MANIFEST, json.dumps(manifest_info(sweep, out), indent=1) + "\n")
    except OSError as exc:
        raise InvalidInputError("out", str(out), f"a writable folder ({exc.strerror or exc})"
                                ) from None


def load_results(out_dir: str | Path, sweep: Sweep | None = None) -> pd.DataFrame:
    """All complete chunks in ``out_dir``, one row per sweep row, ordered by row.

    A chunk counts when its record verifies (row count and SHA-256; against ``sweep`` when
    given, else against the folder's ``_sweep.json``); the indices of chunks left out are in
    ``frame.attrs["missing_chunks"]``. ``pandas.read_parquet(out_dir)`` reads the same files
    without these checks.

    Parameters
    ----------
    out_dir : str or Path
        The sweep's folder.
    sweep : Sweep, optional
        The sweep its chunks are checked against.

    Returns
    -------
    pandas.DataFrame
        The rows of the complete chunks.
    """
    out = Path(out_dir)
    digest = sweep.digest if sweep is not None else None
    if digest is None:
        try:
            info = read_record(out / MANIFEST)
            digest = info.get("digest") if isinstance(info, dict) else None
        except (OSError, ValueError):
            digest = None
    frames, missing = [], []
    for path in sorted(out.glob("chunk-*.parquet")):
        match = _CHUNK.fullmatch(path.name)
        index = int(match.group(1)) if match else -1
        try:
            record = read_record(record_path(out, index))
            ok = (isinstance(record, dict) and record.get("digest") == digest
                  and record.get("sha256") == sha256(path)
                  and (sweep is None or record.get("rows") == len(sweep.chunk_rows(index))))
        except (OSError, ValueError, IndexError):
            ok = False
        if ok:
            frames.append(pd.read_parquet(path))
        else:
            missing.append(index)
    if not frames:
        frame = pd.DataFrame()
    else:
        frame = pd.concat(frames, ignore_index=True)
        frame = frame.sort_values("row", kind="stable").reset_index(drop=True)
    frame.attrs["missing_chunks"] = missing
    return frame
