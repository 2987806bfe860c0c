"""A learning history on disk: the JSON a :class:`~endoik.learning.learner.Learner` saves and
resumes from bit for bit (floats written exactly)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from endoik.errors import InvalidInputError

__all__ = ["FORMAT", "json_roundtrip", "play_from_record", "play_record", "read_history"]

#: The ``format`` entry of a saved history.
FORMAT = "endoik-learning/1"


def json_roundtrip(data: Any) -> Any:
    """``data`` as it reads back from the JSON of a history (a saved problem is compared so).

    Parameters
    ----------
    data : object
        JSON-ready data.

    Returns
    -------
    object
        ``data`` as it reads back from the JSON a history is written as.
    """
    from endoik._io import to_json

    return json.loads(to_json(data, indent=None))


def read_history(path: str | Path) -> dict[str, Any]:
    """The JSON object of a learning history, or a clear error naming ``path``.

    Parameters
    ----------
    path : str or Path
        A file written by :meth:`~endoik.learning.learner.Learner.save`.

    Returns
    -------
    dict
        The history's JSON object.

    Raises
    ------
    InvalidInputError
        A file that cannot be read, or is not a learning history.
    """
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError("path", str(path), f"a readable learning history "
                                f"({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise InvalidInputError("path", str(path), f"a learning history (format "
                                f"{FORMAT!r})")
    return data



def play_record(p: Mapping[str, Any]) -> dict[str, Any]:
    """One play of a trial, JSON-ready (arrays as lists).

    Parameters
    ----------
    p : mapping
        A play: ``measured``, ``start`` (or None), ``e`` and ``jump``.

    Returns
    -------
    dict
        The play with its arrays as lists.
    """
    return {"measured": p["measured"].tolist(),
            "start": None if p["start"] is None else p["start"].tolist(),
            "e": p["e"].tolist(), "jump": p["jump"]}


def play_from_record(p: Mapping[str, Any]) -> dict[str, Any]:
    """One play of a trial as the learner holds it, from its saved record.

    Parameters
    ----------
    p : mapping
        A saved play (see :func:`play_record`).

    Returns
    -------
    dict
        The play with its arrays as float arrays.
    """
    return {"measured": np.array(p["measured"], dtype=np.float64),
            "start": None if p["start"] is None else np.array(p["start"], dtype=np.float64),
            "e": np.array(p["e"], dtype=np.float64), "jump": float(p["jump"])}
