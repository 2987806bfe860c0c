"""Checks of a saved result or scene before the page is drawn from it.

Every value the page reads is checked (finite times and rows, names that match the columns,
obstacles with a center and a positive radius), so that a damaged file is refused with an
error naming the entry, not drawn wrongly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError

__all__ = ["check_saved", "check_scene"]


def _finite(where: str, value: Any, *, rows: int | None = None, optional: bool = False
            ) -> NDArray[np.float64] | None:
    """``value`` as a finite float array (``rows`` rows, when given), or an error naming
    ``where``; None stays None when ``optional``."""
    if value is None and optional:
        return None
    if isinstance(value, (str, bytes, bool, dict)):
        raise InvalidInputError(where, value, "an array of numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise InvalidInputError(where, _short(value), "an array of numbers (rows of equal "
                                "length)") from None
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(where, _short(value), "finite numbers (no NaN, infinity or "
                                "null)")
    if rows is not None and (arr.ndim == 0 or arr.shape[0] != rows):
        raise InvalidInputError(where, f"{arr.shape[0] if arr.ndim else 0} rows",
                                f"{rows} rows, one for each time")
    return arr


def _short(value: Any) -> Any:
    """``value`` as it is when its text is short, else the start of its text."""
    text = repr(value)
    return value if len(text) <= 80 else text[:77] + "..."


def _strings(where: str, value: Any, count: int | None = None) -> None:
    if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
        raise InvalidInputError(where, _short(value), "a list of names")
    if count is not None and len(value) != count:
        raise InvalidInputError(where, _short(value), f"{count} names")


def check_saved(data: dict[str, Any], tr: dict[str, Any], source: str) -> None:
    """The parts of a saved result the page is drawn from: finite times, rows that match
    them, names that match the columns, a table of settings.

    Parameters
    ----------
    data : dict
        The saved result.
    tr : dict
        Its ``trajectory``.
    source : str
        The file named in error messages.

    Raises
    ------
    InvalidInputError
        An entry the page cannot be drawn from.
    """
    t = _finite(f"{source}: trajectory.t", tr["t"])
    assert t is not None
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0):
        raise InvalidInputError(f"{source}: trajectory.t", _short(tr["t"]),
                                "a non-empty list of increasing times")
    for key in ("q", "y"):
        _finite(f"{source}: trajectory.{key}", tr.get(key), rows=t.size, optional=True)
    _finite(f"{source}: target", data["target"])
    if tr.get("q_names") is not None:
        q = np.asarray(tr.get("q") if tr.get("q") is not None else np.zeros((t.size, 0)))
        _strings(f"{source}: trajectory.q_names", tr["q_names"],
                 q.reshape(t.size, -1).shape[1] if q.size else None)
    for key in ("y_names", "y_exprs"):
        if tr.get(key) is not None:
            _strings(f"{source}: trajectory.{key}", tr[key])
    pts = tr.get("points")
    if pts is not None:
        if not isinstance(pts, dict):
            raise InvalidInputError(f"{source}: trajectory.points", _short(pts),
                                    "a table of named point paths")
        for name, path in pts.items():
            _finite(f"{source}: trajectory.points.{name}", path, rows=t.size)
    settings = data.get("settings")
    if settings is not None and not isinstance(settings, dict):
        raise InvalidInputError(f"{source}: settings", _short(settings), "a table of settings")
    if isinstance(settings, dict) and settings.get("tol") is not None:
        tol = settings["tol"]
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or \
                not math.isfinite(tol) or tol <= 0:
            raise InvalidInputError(f"{source}: settings.tol", _short(tol), "a positive number")
    for key in ("obstacles",):
        if data.get(key) is not None and not isinstance(data[key], list):
            raise InvalidInputError(f"{source}: {key}", _short(data[key]), "a list")
    for i, o in enumerate(data.get("obstacles") or ()):
        _check_obstacle(f"{source}: obstacles[{i}]", o)


def _check_obstacle(where: str, o: Any) -> None:
    if not isinstance(o, dict) or "center" not in o or "radius" not in o:
        raise InvalidInputError(where, _short(o), "a table with a center and a radius")
    center = _finite(f"{where}.center", o["center"])
    if center is None or center.ndim != 1 or center.size not in (2, 3):
        raise InvalidInputError(f"{where}.center", _short(o["center"]), "2 or 3 numbers")
    radius = o["radius"]
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or \
            not math.isfinite(radius) or radius <= 0:
        raise InvalidInputError(f"{where}.radius", _short(radius), "a positive number")


def _check_robot(where: str, robot: Any, N: int) -> None:
    """The robot's collision bodies and closest approach of a saved scene: a body's points
    (V, 3) and triangles into them, poses ``R`` (N, B, 3, 3) and ``p`` (N, B, 3), and the
    distances (one per time, or null) with a finite margin."""
    if not isinstance(robot, dict) or not isinstance(robot.get("bodies"), list) or \
            not isinstance(robot.get("clearance"), dict):
        raise InvalidInputError(where, _short(robot), "bodies, their poses R and p and a "
                                "clearance")
    B = len(robot["bodies"])
    for i, body in enumerate(robot["bodies"]):
        if not isinstance(body, dict) or not isinstance(body.get("name"), str):
            raise InvalidInputError(f"{where}.bodies[{i}]", _short(body), "a named body")
        V = _finite(f"{where}.bodies[{i}].points", body.get("points"))
        F = _finite(f"{where}.bodies[{i}].faces", body.get("faces"))
        assert V is not None and F is not None
        if V.ndim != 2 or V.shape[1] != 3:
            raise InvalidInputError(f"{where}.bodies[{i}].points", f"shape {V.shape}",
                                    "rows of 3 coordinates")
        if F.size and (F.ndim != 2 or F.shape[1] != 3 or np.any(np.round(F) != F) or
                       F.min() < 0 or F.max() >= V.shape[0]):
            raise InvalidInputError(f"{where}.bodies[{i}].faces", _short(body["faces"]),
                                    "triangles of indices into the points")
    for key, tail in (("R", (B, 3, 3)), ("p", (B, 3))):
        arr = _finite(f"{where}.{key}", robot.get(key), rows=N)
        assert arr is not None
        if arr.shape[1:] != tail:
            raise InvalidInputError(f"{where}.{key}", f"shape {arr.shape}",
                                    f"shape ({N}, {', '.join(map(str, tail))})")
    cl = robot["clearance"]
    _finite(f"{where}.clearance.margin", cl.get("margin"))
    _finite(f"{where}.clearance.t", cl.get("t"), rows=N)
    _finite(f"{where}.clearance.d", cl.get("d"), rows=N, optional=True)


def check_scene(sc: dict[str, Any], source: str = "scene") -> dict[str, Any]:
    """A saved scene (``format = "endoik-scene"``) checked before it is drawn: its times,
    the rows of its paths (one per time, all finite), its names and obstacles; returns it.

    Parameters
    ----------
    sc : dict
        The saved scene.
    source : str
        The file named in error messages.

    Returns
    -------
    dict
        ``sc`` itself.

    Raises
    ------
    InvalidInputError
        An entry the page cannot be drawn from.
    """
    if "t" not in sc or "space" not in sc or "labels" not in sc:
        raise InvalidInputError(source, "a scene without t, space and labels",
                                "a scene written by endoik (endoik solve --json)")
    t = _finite(f"{source}: view.t", sc["t"])
    assert t is not None
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) < 0):
        raise InvalidInputError(f"{source}: view.t", _short(sc["t"]),
                                "a non-empty list of increasing times")
    if sc["space"] not in ("world", "task"):
        raise InvalidInputError(f"{source}: view.space", _short(sc["space"]),
                                "'world' or 'task'")
    _strings(f"{source}: view.labels", sc["labels"])
    if len(sc["labels"]) not in (2, 3):
        raise InvalidInputError(f"{source}: view.labels", _short(sc["labels"]), "2 or 3 labels")
    d = len(sc["labels"])
    for key in ("platform", "heading", "chain", "effector"):
        arr = _finite(f"{source}: view.{key}", sc.get(key), rows=t.size, optional=True)
        if arr is not None and key != "heading" and arr.shape[-1] != d:
            raise InvalidInputError(f"{source}: view.{key}", f"{arr.shape[-1]} columns",
                                    f"{d} columns, one for each label")
        if arr is not None and key == "chain" and arr.ndim != 3:
            raise InvalidInputError(f"{source}: view.chain", f"{arr.ndim} dimensions",
                                    "rows of points (time, point, coordinate)")
    target = _finite(f"{source}: view.target", sc.get("target"), optional=True)
    if target is not None and target.shape != (d,):
        raise InvalidInputError(f"{source}: view.target", _short(sc.get("target")),
                                f"{d} numbers")
    if sc.get("chain_names") is not None:
        _strings(f"{source}: view.chain_names", sc["chain_names"])
    for i, o in enumerate(sc.get("obstacles") or ()):
        _check_obstacle(f"{source}: view.obstacles[{i}]", o)
    if sc.get("robot") is not None:
        _check_robot(f"{source}: view.robot", sc["robot"], t.size)
    if not isinstance(sc.get("error_norms", []), list) or not all(
            e is None or (isinstance(e, (int, float)) and not isinstance(e, bool))
            for e in sc.get("error_norms", [])):
        raise InvalidInputError(f"{source}: view.error_norms", _short(sc.get("error_norms")),
                                "a list of numbers or null")
    return sc
