"""Bare nonholonomic platforms (p = 0): chained form (Section 5.2), unicycle, kinematic car.

Each platform whose posture holds a planar pose declares it with a :class:`Platform`
descriptor (``Model.platform``): which posture coordinates are the position ``x, y`` and the
heading, so that exports (ROS messages, tables) and figures read the pose from the model, not
from the names of its symbols. A mounted arm carries its platform's descriptor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..model import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from .._lazy import deferred

    sp = deferred("sympy")

__all__ = ["HEADING_NAMES", "POSITION_NAMES", "Platform", "chained_form", "kinematic_car",
           "planar_pose", "unicycle"]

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

    Examples
    --------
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


def chained_form(n: int = 3) -> Model:
    """Chained-form system, Section 5.2: ``q1' = u1``, ``q2' = u2``, ``qi' = u1 q(i-1)`` (i >= 3).

    Output ``y = q``; for n = 3 this is the paper's example with ``q3' = u1 q2``.
    """
    n = v.integer("n", n, low=2, high=50)
    q = sp.symbols(f"q1:{n + 1}", real=True)
    u = sp.symbols("u1:3", real=True)
    G = sp.zeros(n, 2)
    G[0, 0] = 1
    G[1, 1] = 1
    for i in range(2, n):
        G[i, 0] = q[i - 1]
    return Model(q=q, u=u, x=[], G=G, k=sp.Matrix(q), name="chained-form",
                 description=f"{n}-state chained form q1'=u1, q2'=u2, qi'=u1 q(i-1); y = q")


def unicycle() -> Model:
    """Unicycle: ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = w``; y = (x, y, theta)."""
    px, py, th = sp.symbols("px py theta", real=True)
    vv, w = sp.symbols("v w", real=True)
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
    return Model(q=[px, py, th], u=[vv, w], x=[], G=G, k=sp.Matrix([px, py, th]),
                 points={"platform": sp.Matrix([px, py])}, name="unicycle",
                 description="unicycle platform; task (x, y, heading)",
                 platform=Platform("unicycle", ("px", "py", "theta")),
                 units={"px": "m", "py": "m", "theta": "rad", "v": "m/s", "w": "rad/s"})


def kinematic_car(wheelbase: float = 1.0) -> Model:
    """Kinematic car (rear-axle reference point), posture ``(x, y, theta, phi)``.

    ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = v tan(phi) / L``, ``phi' = w``;
    task ``(x, y, theta)``; parameter ``L`` (wheelbase).
    """
    L_val = v.real("wheelbase", wheelbase, low=0.0, low_open=True)
    px, py, th, ph = sp.symbols("px py theta phi", real=True)
    vv, w = sp.symbols("v w", real=True)
    L = sp.Symbol("L", positive=True)
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [sp.tan(ph) / L, 0], [0, 1]])
    points = {"rear axle": sp.Matrix([px, py]),
              "front axle": sp.Matrix([px + L * sp.cos(th), py + L * sp.sin(th)])}
    return Model(q=[px, py, th, ph], u=[vv, w], x=[], G=G, k=sp.Matrix([px, py, th]),
                 params={L: L_val}, points=points, name="kinematic-car",
                 description="kinematic car with steering angle; task (x, y, heading)",
                 platform=Platform("kinematic-car", ("px", "py", "theta")),
                 units={"px": "m", "py": "m", "theta": "rad", "phi": "rad", "v": "m/s",
                        "w": "rad/s"})
