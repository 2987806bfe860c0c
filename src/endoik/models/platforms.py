"""Bare nonholonomic platforms (p = 0): chained form (Section 5.2), unicycle, kinematic car.

Each platform whose posture holds a planar pose declares it with a :class:`Platform`
descriptor (``Model.platform``): which posture coordinates are the position ``x, y`` and the
heading, so that exports (ROS messages, tables) and figures read the pose from the model, not
from the names of its symbols. A mounted arm carries its platform's descriptor.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from endoik import _validate as v
from endoik.problem.model import Model
from endoik.problem.platform import HEADING_NAMES, POSITION_NAMES, Platform, planar_pose

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["HEADING_NAMES", "POSITION_NAMES", "Platform", "chained_form", "kinematic_car",
           "planar_pose", "unicycle"]

def chained_form(n: int = 3) -> Model:
    """Chained-form system, Section 5.2: ``q1' = u1``, ``q2' = u2``, ``qi' = u1 q(i-1)`` (i >= 3).

    Output ``y = q``; for n = 3 this is the paper's example with ``q3' = u1 q2``.

    Parameters
    ----------
    n : int
        The posture dimension, 2 to 50.

    Returns
    -------
    Model
        The platform (m = 2, p = 0, r = n).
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
    """Unicycle: ``x' = v cos(theta)``, ``y' = v sin(theta)``, ``theta' = w``; y = (x, y, theta).

    Returns
    -------
    Model
        The platform (n = 3, m = 2, p = 0, r = 3).
    """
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

    Parameters
    ----------
    wheelbase : float
        The distance ``L`` between the axles.

    Returns
    -------
    Model
        The platform (n = 4, m = 2, p = 0, r = 3).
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
