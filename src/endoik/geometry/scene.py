"""The world a robot moves in: a :class:`Scene` of fixed bodies, built in Python or read from
TOML.

A scene file holds arrays of tables under ``scene``, one per body::

    [[scene.box]]
    size = [0.8, 0.4, 0.02]                      # edge lengths, centred at xyz
    pose = { xyz = [1.5, 0.0, 0.9], rpy = [0, 0, 0] }
    name = "middle board"

    [[scene.sphere]]
    radius = 0.1
    pose = { xyz = [1.0, 0.5, 0.3] }

    [[scene.cylinder]]                           # also [[scene.capsule]]: axis along z
    radius = 0.05
    length = 0.7
    pose = { xyz = [2.0, 0.0, 0.35] }

    [[scene.mesh]]
    path = "chair.stl"                           # relative to the scene file
    scale = 1.0

Every error names the file, the table and the key (``shelf.toml: scene.box[1].size``).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError, InvalidTypeError, NonFiniteError, ShapeError
from endoik.geometry.shapes import SHAPES, Shape

__all__ = ["Scene", "described_body"]

_KEYS = {"box": ("size", "pose", "name"), "sphere": ("radius", "pose", "name"),
         "cylinder": ("radius", "length", "pose", "name"),
         "capsule": ("radius", "length", "pose", "name"),
         "mesh": ("path", "scale", "pose", "name")}
_REQUIRED = {"box": ("size",), "sphere": ("radius",), "cylinder": ("radius", "length"),
             "capsule": ("radius", "length"), "mesh": ("path",)}


class Scene:
    """Fixed bodies in the world (:class:`~endoik.geometry.Box`, ``Sphere``, ``Cylinder``,
    ``Capsule``, ``Mesh``), each with its pose in the world frame.

    Parameters
    ----------
    bodies : iterable of Shape
        The bodies; unnamed ones are named ``<kind><index>``.

    Raises
    ------
    InvalidTypeError
        When an entry is not a shape, or two bodies share a name.

    Examples
    --------
    >>> import endoik as ek
    >>> scene = ek.Scene([ek.geometry.Box((1, 1, 0.1), pose={"xyz": (2, 0, 0.5)})])
    >>> len(scene)
    1
    """

    def __init__(self, bodies: Iterable[Shape] = ()) -> None:
        if isinstance(bodies, Shape):
            bodies = [bodies]
        items = list(bodies)
        out: list[Shape] = []
        names: set[str] = set()
        for i, body in enumerate(items):
            if not isinstance(body, Shape):
                raise InvalidTypeError(f"bodies[{i}]", body, "an endoik.geometry shape (Box, "
                                       "Sphere, Cylinder, Capsule, Mesh)")
            name = body.name or f"{body.kind}{i}"
            if name in names:
                raise InvalidInputError(f"bodies[{i}].name", name, "a name no other body has")
            names.add(name)
            if name != body.name:
                import dataclasses

                body = dataclasses.replace(body, name=name)  # type: ignore[type-var]
            out.append(body)
        self.bodies: tuple[Shape, ...] = tuple(out)

    def __len__(self) -> int:
        return len(self.bodies)

    def __iter__(self) -> Any:
        return iter(self.bodies)

    def __repr__(self) -> str:
        kinds = ", ".join(f"{b.kind} {b.name!r}" for b in self.bodies)
        return f"Scene([{kinds}])"

    @property
    def names(self) -> tuple[str, ...]:
        """The bodies' names, in order."""
        return tuple(b.name for b in self.bodies)

    def bounding(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Bounding spheres of the bodies in the world: centres (B, 3) and radii (B,)."""
        centres, radii = [], []
        for b in self.bodies:
            c, r = b.bounding()
            centres.append(b.pose[:3, :3] @ c + b.pose[:3, 3])
            radii.append(r)
        return np.array(centres).reshape(-1, 3), np.array(radii)

    def describe(self) -> list[dict[str, Any]]:
        """A JSON-ready list of the bodies."""
        return [b.describe() for b in self.bodies]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | Sequence[Mapping[str, Any]], *,
                  source: str = "scene", base: str | os.PathLike[str] | None = None) -> Scene:
        """A scene from the ``scene`` table of a file (``{"box": [...], "sphere": [...]}``), or
        from the list :meth:`describe` writes (each body's table with its ``kind``);
        ``source`` prefixes error messages, ``base`` is the folder mesh paths are relative
        to."""
        if isinstance(data, Sequence) and not isinstance(data, (str, bytes)):
            return cls([described_body(entry, f"{source}[{i}]", base)
                        for i, entry in enumerate(data)])
        if not isinstance(data, Mapping):
            raise InvalidTypeError(source, data, "a table of body arrays (box, sphere, "
                                   "cylinder, capsule, mesh)")
        bodies: list[Shape] = []
        for kind, entries in data.items():
            if kind not in SHAPES:
                raise InvalidInputError(source, f"key {kind!r}",
                                        "keys among " + ", ".join(SHAPES))
            if isinstance(entries, Mapping):
                entries = [entries]
            if not isinstance(entries, Sequence) or isinstance(entries, (str, bytes)):
                raise InvalidTypeError(f"{source}.{kind}", entries, f"an array of tables "
                                       f"([[scene.{kind}]])")
            for i, entry in enumerate(entries):
                bodies.append(_body(kind, entry, f"{source}.{kind}[{i}]", base))
        return cls(bodies)

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Scene:
        """A scene read from the TOML file ``path`` (its ``[[scene.<kind>]]`` tables; see the
        module's docstring).

        Raises
        ------
        InvalidInputError
            Naming the file, and the table and key where the file is wrong.
        """
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError("scene", str(path), "an existing TOML file")
        try:
            with p.open("rb") as fh:
                data = tomllib.load(fh)
        except tomllib.TOMLDecodeError as exc:
            raise InvalidInputError(f"{p}", "the file", f"valid TOML ({exc})") from exc
        except UnicodeDecodeError as exc:
            raise InvalidInputError(f"{p}", "the file", "UTF-8 TOML text") from exc
        unknown = sorted(set(data) - {"scene"})
        if "scene" not in data:
            raise InvalidInputError(f"{p}", "the file", "a [scene] table with [[scene.box]], "
                                    "[[scene.sphere]], ... entries")
        if unknown:
            raise InvalidInputError(f"{p}", f"key {unknown[0]!r}", "only the scene table")
        return cls.from_dict(data["scene"], source=f"{p}: scene", base=p.parent)


def described_body(entry: Any, where: str = "body",
                   base: str | os.PathLike[str] | None = None) -> Shape:
    """One body of the list :meth:`Scene.describe` writes: its table with its ``kind``.

    Parameters
    ----------
    entry : Mapping
        The body's table (``kind`` and the kind's keys, as a scene file's table holds them).
    where : str
        Its place, which errors name.
    base : path, optional
        The folder a mesh's relative path is taken relative to.

    Returns
    -------
    Shape
        The body.

    Raises
    ------
    InvalidInputError
        Not a body's table with its kind, or a key the kind refuses (named by ``where``).

    Examples
    --------
    >>> described_body({"kind": "sphere", "radius": 0.1, "name": "ball"}).name
    'ball'
    """
    if not isinstance(entry, Mapping) or entry.get("kind") not in SHAPES:
        raise InvalidInputError(where, entry, "a body's table with its kind (one of "
                                + ", ".join(SHAPES) + ")")
    kind = entry["kind"]
    return _body(kind, {k: x for k, x in entry.items() if k != "kind"}, f"{where}.{kind}", base)


def _body(kind: str, entry: Any, where: str, base: str | os.PathLike[str] | None) -> Shape:
    """One body of a scene file, errors re-raised naming ``where`` and the key."""
    if not isinstance(entry, Mapping):
        raise InvalidTypeError(where, entry, "a table of " + ", ".join(_KEYS[kind]))
    unknown = sorted(set(entry) - set(_KEYS[kind]))
    if unknown:
        raise InvalidInputError(f"{where}.{unknown[0]}", entry[unknown[0]],
                                f"no such key; keys of a {kind}: " + ", ".join(_KEYS[kind]))
    missing = [k for k in _REQUIRED[kind] if k not in entry]
    if missing:
        raise InvalidInputError(f"{where}.{missing[0]}", "(missing)",
                                f"a value: a {kind} needs " + " and ".join(_REQUIRED[kind]))
    args = dict(entry)
    if kind == "mesh" and base is not None and isinstance(args["path"], str):
        path = Path(args["path"])
        args["path"] = str(path if path.is_absolute() else Path(base) / path)
    try:
        return SHAPES[kind](**args)
    except InvalidInputError as exc:
        key = exc.parameter.split(".", 1)[1] if "." in exc.parameter else exc.parameter
        cls = type(exc) if type(exc) in (InvalidInputError, InvalidTypeError, ShapeError,
                                         NonFiniteError) else InvalidInputError
        raise cls(f"{where}.{key}", exc.value, exc.expected) from exc
    except TypeError as exc:
        raise InvalidTypeError(where, entry, str(exc)) from exc


