"""The collision kind of problem files and the command line: ``[constraints.collision]``.

A problem file's table (or ``--constraint "collision scene=FILE ..."``) gives
:class:`~endoik.geometry.Collision`'s fields: ``scene``, ``margin``, ``self_collision``,
``ignore`` and ``stride``. The scene is a scene file (relative to the problem file, see
:func:`endoik.io.config.build_problem`), a ``scene`` table as a scene file holds it, or the
bodies as :meth:`Scene.describe` writes them, which is how a saved result's rerun block holds
them. The robot's bodies are the model's shipped geometry: a custom
:class:`~endoik.geometry.RobotGeometry` is built in Python, not named in a file.
"""

from __future__ import annotations

import os
from typing import Any

from endoik.constraints import ConstraintParser, register
from endoik.errors import InvalidInputError, relabel
from endoik.geometry.collision import Collision
from endoik.geometry.scene import Scene

__all__: list[str] = []


class _Parser(ConstraintParser):
    """``scene`` is required (a file, a table or a list of bodies, read here as a scene)."""

    def check(self, fields: dict[str, Any], entry: Any, where: str) -> None:
        scene = fields.get("scene")
        if scene is None:
            raise InvalidInputError(where, entry, "a table with scene (a scene file, or its "
                                    "bodies)")
        if isinstance(scene, (str, os.PathLike)):
            try:
                fields["scene"] = Scene.load(scene)
            except InvalidInputError as exc:
                if exc.parameter != "scene":  # an error inside the file names the file
                    raise
                raise relabel(exc, f"{where}.scene") from None
        else:
            fields["scene"] = Scene.from_dict(scene, source=f"{where}.scene")


register(_Parser("collision", Collision, ("scene", "margin", "self_collision", "ignore",
                                          "stride"), aliases=("collisions",)))
