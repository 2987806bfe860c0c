"""A platform's planar pose: the :class:`Platform` descriptor a model declares, and the pose
read from a model that declares none.

Exports (ROS messages, tables), figures and mounting read the pose of a model's platform from
``Model.platform``, not from the names of its symbols.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from endoik.errors import InvalidInputError, InvalidTypeError

__all__ = ["HEADING_NAMES", "POSITION_NAMES", "Platform", "planar_pose"]

#: Posture names read as the planar position and heading of a model that declares no
#: :class:`Platform` (a model file or factory of a user's own).
POSITION_NAMES = (("px", "py"), ("x", "y"))
HEADING_NAMES = ("theta", "th", "heading", "yaw", "psi")


@dataclass(frozen=True)
class Platform:
    """A platform's planar pose in its posture: the names of the coordinates that are the
    position ``x``, ``y`` (metres, in the world frame) and the heading (radians, about z).

    Parameters
    ----------
    kind : str
        What the platform is (``"unicycle"``, ``"kinematic-car"``, or a name of one's own).
    pose : tuple of 3 str
        Posture symbol names of ``x``, ``y`` and the heading, in that order.

    Examples
    --------
    >>> Platform("unicycle", ("px", "py", "theta")).pose
    ('px', 'py', 'theta')
    """

    kind: str
    pose: tuple[str, str, str]

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or not self.kind:
            raise InvalidTypeError("kind", self.kind, "a non-empty platform name")
        pose = tuple(self.pose) if isinstance(self.pose, Sequence) and \
            not isinstance(self.pose, str) else ()
        if len(pose) != 3 or not all(isinstance(nm, str) and nm for nm in pose) or \
                len(set(pose)) != 3:
            raise InvalidInputError("pose", self.pose, "three distinct posture names (x, y, "
                                    "heading)")
        object.__setattr__(self, "pose", pose)


def planar_pose(model: Any) -> tuple[int, int, int] | None:
    """Indices in ``q`` of the platform's ``x``, ``y`` and heading, or None without a planar pose.

    A model's declared :class:`Platform` (``model.platform``) decides; a model that declares
    none (a user's model file or factory) is read by its posture names: ``px, py`` or ``x, y``
    with a heading named ``theta``, ``th``, ``heading``, ``yaw`` or ``psi``.

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    tuple of int or None
        The indices of ``x``, ``y`` and the heading in ``q``.

    Examples
    --------
    >>> from endoik.models import unicycle
    >>> planar_pose(unicycle())
    (0, 1, 2)
    """
    names = [str(s) for s in getattr(model, "q", ())]
    declared = getattr(model, "platform", None)
    if isinstance(declared, Platform):
        x, y, heading = declared.pose
        return names.index(x), names.index(y), names.index(heading)
    for px, py in POSITION_NAMES:
        if px in names and py in names:
            found = next((names.index(h) for h in HEADING_NAMES if h in names), None)
            if found is not None:
                return names.index(px), names.index(py), found
    return None
