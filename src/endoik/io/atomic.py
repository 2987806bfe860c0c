"""Files written whole or not at all: through a temporary file renamed onto the target."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from endoik.errors import InvalidInputError

__all__ = ["replace_file"]


def replace_file(path: Path, write: Callable[[Path], object], parameter: str = "path") -> Path:
    """Write through a temporary file beside ``path``, so that no half-written file is left.

    Parameters
    ----------
    path : Path
        The file to write; its folder is made where it is missing.
    write : callable
        Writes the contents into the temporary file it is given.
    parameter : str
        The name an error gives for ``path``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InvalidInputError
        The file cannot be written (a read-only folder, a full disk).
    """
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise InvalidInputError(parameter, str(path), f"a writable file ({exc.strerror})"
                                ) from None
    try:
        write(Path(tmp))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        raise InvalidInputError(parameter, str(path), f"a writable file ({exc.strerror})"
                                ) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
