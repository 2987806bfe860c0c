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
    from endoik._io import to_json

    return json.loads(to_json(data, indent=None))


def read_history(path: str | Path) -> dict[str, Any]:
    """The JSON object of a learning history, or a clear error naming ``path``."""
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
    """One play of a trial, JSON-ready (arrays as lists)."""
    return {"measured": p["measured"].tolist(),
            "start": None if p["start"] is None else p["start"].tolist(),
            "e": p["e"].tolist(), "jump": p["jump"]}


def play_from_record(p: Mapping[str, Any]) -> dict[str, Any]:
    """One play of a trial as the learner holds it, from its saved record."""
    return {"measured": np.array(p["measured"], dtype=np.float64),
            "start": None if p["start"] is None else np.array(p["start"], dtype=np.float64),
            "e": np.array(p["e"], dtype=np.float64), "jump": float(p["jump"])}
