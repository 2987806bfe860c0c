"""Robots named by their files: a URDF chain or a DH table (TOML) on a platform, as a model spec.

A model spec may be, besides a catalogue name, ``file.toml`` or ``file.py:factory``, a mapping
that names a robot's own file (the command line's ``--urdf``/``--dh`` options and a problem
file's ``model = { urdf = "robot.urdf", tip = "tool0" }`` build it, and the ``--json`` rerun
block holds it):

- ``urdf`` (a URDF file) with ``tip`` (the end-effector link) and optionally ``base_link``
  (the arm's first link; default the root of ``tip``'s tree): :func:`~endoik.models.from_urdf`;
- ``dh`` (a DH table in TOML, see :func:`load_dh`): :func:`~endoik.models.from_dh`;
- either with ``platform`` (``"unicycle"``, ``"kinematic-car"`` or ``"car"``, or ``"none"``
  for a stationary arm; default ``"unicycle"``), ``task`` (``"pose"``, ``"position"``,
  ``"position+yaw"``; default ``"pose"``), ``arm`` (``"static"`` or ``"driven"``, the default) and
  ``mount`` (``{ xyz = [...], rpy = [...] }``, where the arm's base sits on the platform).

The DH table's TOML format::

    name = "my-arm"              # optional; the model's name [dh-arm]
    convention = "standard"      # or "modified" (Craig) [standard]
    tool = { xyz = [0, 0, 0.1], rpy = [0, 0, 0] }   # optional, after the last row

    [[joint]]                    # one table per row, base to tip
    name = "shoulder"            # optional [q1, q2, ...]
    kind = "revolute"            # or "prismatic" [revolute]
    a = 0.0                      # metres
    alpha = "pi/2"               # radians; numbers or constant texts such as "pi/2"
    d = 0.333                    # metres
    theta = 0.0                  # radians (the offset of a revolute joint)
    limits = [-2.9, 2.9]         # optional, radians (metres for a prismatic joint)
    velocity = 2.0               # optional, the largest joint speed (rad/s, m/s): with it the
                                 # motion is timed to it and the controls bounded by it
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.problem.model import Model

__all__ = ["DH_KEYS", "PLATFORMS", "ROBOT_KEYS", "is_robot_spec", "load_dh",
           "robot_from_spec", "urdf_summary"]

#: Keys of a robot spec.
ROBOT_KEYS = ("urdf", "dh", "tip", "base_link", "platform", "task", "arm", "mount")
#: Platforms a robot spec may name (``"car"`` is ``"kinematic-car"``; ``"none"``: a
#: stationary arm).
PLATFORMS = ("unicycle", "kinematic-car", "car", "none")
#: Keys of a DH table file and of each of its ``[[joint]]`` rows.
DH_KEYS = ("name", "convention", "tool", "joint")
_ROW_KEYS = ("name", "kind", "a", "alpha", "d", "theta", "limits", "velocity")


def is_robot_spec(spec: Any) -> bool:
    """Whether a model spec is a robot's own file (a mapping with ``urdf`` or ``dh``).

    Parameters
    ----------
    spec : object
        A model spec of a problem file.

    Returns
    -------
    bool
        Whether it is a mapping with ``urdf`` or ``dh``.
    """
    return isinstance(spec, Mapping) and ("urdf" in spec or "dh" in spec)


def _path(spec: Mapping[str, Any], key: str, base: Path | None) -> Path:
    value = spec[key]
    if not isinstance(value, str | os.PathLike) or not str(value):
        raise InvalidTypeError(f"model.{key}", value, "a file name")
    path = Path(value)
    if base is not None and not path.is_absolute():
        path = base / path
    if not path.is_file():
        raise InvalidInputError(f"model.{key}", str(value), f"an existing file ({path} not "
                                "found)")
    return path


def _mount(value: Any) -> Any:
    if value is None or not isinstance(value, Mapping):
        return value
    unknown = sorted(set(value) - {"xyz", "rpy"})
    if unknown:
        raise InvalidInputError("model.mount", value, "a table { xyz = [x, y, z], rpy = [roll, "
                                "pitch, yaw] }")
    return (value.get("xyz", (0.0, 0.0, 0.0)), value.get("rpy", (0.0, 0.0, 0.0)))


def robot_from_spec(spec: Mapping[str, Any], base: Path | None = None) -> Model:
    """The model of a robot spec (see the module's text): a URDF chain or a DH table mounted
    on a platform. Relative file names are taken relative to ``base``.

    Parameters
    ----------
    spec : mapping
        The robot spec.
    base : Path, optional
        The folder relative file names are taken in (default the working folder).

    Returns
    -------
    Model
        The robot's model.

    Raises
    ------
    InvalidInputError
        An unknown key, both or neither of ``urdf`` and ``dh``, a missing file, ``tip``
        missing for a URDF, a platform, task or arm not among the choices (each names its
        key, ``model.tip``, ``model.platform``, ...).
    ModelError
        The file cannot be read into a chain (it names the file and the link or joint).

    Examples
    --------
    >>> robot_from_spec({"urdf": "robot.urdf", "tip": "tool0"})           # doctest: +SKIP
    """
    from endoik.models.dh import from_dh
    from endoik.models.urdf import from_urdf

    if not isinstance(spec, Mapping):
        raise InvalidTypeError("model", spec, "a table with urdf or dh")
    unknown = sorted(set(spec) - set(ROBOT_KEYS))
    if unknown:
        raise InvalidInputError("model", f"key {unknown[0]!r}", "keys among "
                                + ", ".join(ROBOT_KEYS))
    if ("urdf" in spec) == ("dh" in spec):
        raise InvalidInputError("model", dict(spec), "exactly one of urdf (a URDF file) and dh "
                                "(a DH table file)")
    platform = spec.get("platform", "unicycle")
    if platform not in PLATFORMS:
        raise ChoiceError("model.platform", platform, PLATFORMS)
    task = spec.get("task", "pose")
    if not isinstance(task, str):
        raise InvalidTypeError("model.task", task, "a task name: pose, position or "
                               "position+yaw")
    kw: dict[str, Any] = {"platform": None if platform == "none" else
                          "kinematic-car" if platform == "car" else platform,
                          "task": task, "mount": _mount(spec.get("mount"))}
    if "arm" in spec:  # else the builder's default: a robot's arm is driven
        kw["arm"] = spec["arm"]
    if "urdf" in spec:
        path = _path(spec, "urdf", base)
        if "dh" in spec or spec.get("tip") is None:
            raise InvalidInputError("model.tip", None, "the end-effector link of the URDF "
                                    "(--tip LINK; `endoik models --urdf FILE` lists them)")
        return from_urdf(path, tip=spec["tip"], base_link=spec.get("base_link"), **kw)
    for key in ("tip", "base_link"):
        if spec.get(key) is not None:
            raise InvalidInputError(f"model.{key}", spec[key], "nothing for a DH table (a "
                                    "URDF option)")
    table = load_dh(_path(spec, "dh", base))
    return from_dh(table["rows"], convention=table["convention"], tool=table["tool"],
                   name=table["name"], **kw)


def _read_toml(path: Path) -> dict[str, Any]:
    """The tables of a TOML file; InvalidInputError (``dh``) naming it when it cannot be read."""
    if not path.is_file():
        raise InvalidInputError("dh", str(path), "an existing TOML file")
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise InvalidInputError("dh", str(path), f"valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInputError("dh", str(path), f"a readable TOML file ({exc})") from None


def _number(name: str, value: Any) -> float:
    """A finite number from a number or a constant text (``"pi/2"``), read by the restricted
    grammar of :func:`endoik.expressions.parse_expression` (never by ``eval``)."""
    from endoik.errors import EndoikError
    from endoik.expressions import parse_expression

    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise InvalidTypeError(name, value, "a real number or a constant text such as 'pi/2'")
    try:
        out = float(parse_expression(value, {})) if isinstance(value, str) else float(value)
    except (EndoikError, TypeError, ValueError, OverflowError) as exc:
        raise InvalidInputError(name, value, "a real number or a constant expression such "
                                f"as 'pi/2' ({exc})") from exc
    if not math.isfinite(out):
        raise InvalidInputError(name, value, "a finite real number")
    return out


def load_dh(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A DH table file (TOML, format in the module's text) as ``{"rows", "convention",
    "tool", "name"}``, the arguments of :func:`~endoik.models.from_dh`.

    Numbers may be constant texts (``"pi/2"``). Raises InvalidInputError naming the file and
    key (``arm.toml: joint[2].alpha``) for an unknown key, a missing ``[[joint]]`` or a value
    that is not a number.

    Parameters
    ----------
    path : path-like
        The TOML file.

    Returns
    -------
    dict
        ``{"rows", "convention", "tool", "name"}``.
    """
    p = Path(path)
    data = _read_toml(p)
    where = p.name
    unknown = sorted(set(data) - set(DH_KEYS))
    if unknown:
        raise InvalidInputError(f"{where}: {unknown[0]}", data[unknown[0]], "keys among "
                                + ", ".join(DH_KEYS))
    joints = data.get("joint")
    if not isinstance(joints, list) or not joints:
        raise InvalidInputError(f"{where}: joint", joints, "one [[joint]] table per DH row")
    rows = []
    for i, row in enumerate(joints):
        at = f"{where}: joint[{i}]"
        if not isinstance(row, Mapping):
            raise InvalidTypeError(at, row, "a [[joint]] table")
        bad = sorted(set(row) - set(_ROW_KEYS))
        if bad:
            raise InvalidInputError(at, f"key {bad[0]!r}", "keys among " + ", ".join(_ROW_KEYS))
        out: dict[str, Any] = {k: row[k] for k in ("name", "kind") if k in row}
        for k in ("a", "alpha", "d", "theta"):
            if k in row:
                out[k] = _number(f"{at}.{k}", row[k])
        if "limits" in row:
            lim = row["limits"]
            if not isinstance(lim, list) or len(lim) != 2:
                raise InvalidInputError(f"{at}.limits", lim, "[lower, upper]")
            out["limits"] = [_number(f"{at}.limits", b) for b in lim]
        if "velocity" in row:
            out["velocity"] = _number(f"{at}.velocity", row["velocity"])
            if out["velocity"] <= 0:
                raise InvalidInputError(f"{at}.velocity", row["velocity"],
                                        "a positive joint speed (rad/s, or m/s for a "
                                        "prismatic joint)")
        rows.append(out)
    tool = data.get("tool")
    if tool is not None:
        if not isinstance(tool, Mapping) or set(tool) - {"xyz", "rpy"}:
            raise InvalidInputError(f"{where}: tool", tool, "a table { xyz = [...], rpy = "
                                    "[...] }")
        tool = ([_number(f"{where}: tool.xyz", x) for x in tool.get("xyz", (0, 0, 0))],
                [_number(f"{where}: tool.rpy", x) for x in tool.get("rpy", (0, 0, 0))])
    name = data.get("name", "dh-arm")
    if not isinstance(name, str) or not name:
        raise InvalidTypeError(f"{where}: name", name, "a non-empty model name")
    return {"rows": rows, "convention": data.get("convention", "standard"), "tool": tool,
            "name": name}


def urdf_summary(path: str | os.PathLike[str], *, tip: str | None = None,
                 base_link: str | None = None) -> dict[str, Any]:
    """What a URDF offers an IK problem: its root link, every joint (name, type, parent and
    child links, position limits, velocity limit), the links a ``tip`` may be (those with a
    revolute, continuous or prismatic joint between them and ``base_link``, with that count),
    and, with ``tip``, the chain from ``base_link`` to it (:func:`~endoik.models.urdf.load_chain`).

    Raises ModelError naming the file (and the link) when it cannot be read.

    Parameters
    ----------
    path : path-like
        The URDF file.
    tip : str, optional
        A link whose chain is also described.
    base_link : str, optional
        Where that chain starts (default the root of ``tip``'s tree).

    Returns
    -------
    dict
        The root, the joints, the candidate tips and, with ``tip``, the chain.
    """
    from endoik.models.urdf import load_chain, read_urdf

    p = Path(path)
    from endoik.errors import ModelError

    if not p.is_file():
        raise ModelError(f"URDF file {str(p)!r} does not exist")
    urdf = read_urdf(p)
    robot = urdf.robot
    parent = {j.child: j for j in robot.joints}
    links = [link.name for link in robot.links]
    roots = [nm for nm in links if nm not in parent]
    start = base_link
    if start is not None and start not in links:
        load_chain(p, tip=start, base_link=None)  # raises the named error
    joints = []
    for j in robot.joints:
        lim = j.limit
        joints.append({
            "name": j.name, "type": j.type, "parent": j.parent, "child": j.child,
            "limits": None if j.type in ("continuous", "fixed") or lim is None
            or lim.lower is None or lim.upper is None else [float(lim.lower), float(lim.upper)],
            "velocity": None if lim is None or lim.velocity is None else float(lim.velocity),
            "mimic": None if j.mimic is None else j.mimic.joint})
    tips = []
    for nm in links:
        count, link, ok = 0, nm, True
        while link != start and link in parent:
            j = parent[link]
            if j.mimic is not None or j.type not in ("revolute", "continuous", "prismatic",
                                                     "fixed"):
                ok = False
            count += j.type != "fixed"
            link = j.parent
        if ok and count and (start is None or link == start):
            tips.append({"link": nm, "joints": count})
    out: dict[str, Any] = {"file": str(p), "robot": robot.name, "root": roots[0] if roots
                           else None, "base_link": base_link, "joints": joints, "tips": tips}
    if tip is not None:
        chain = load_chain(p, tip=tip, base_link=base_link)
        out["chain"] = {"base": chain.base, "tip": chain.tip,
                        "joints": [{"name": j.name, "kind": j.kind,
                                    "limits": None if j.limits is None else list(j.limits)}
                                   for j in chain.joints]}
    return out
