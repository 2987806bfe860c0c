"""Mobile manipulators: a unicycle carrying a planar 2R arm, and one carrying a spatial 3R arm."""

from __future__ import annotations

from typing import TYPE_CHECKING

from endoik import _validate as v
from endoik.models.platforms import Platform
from endoik.problem.model import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")


#: The unicycle's pose in its posture, and the units of its postures and controls.
_PLATFORM = Platform("unicycle", ("px", "py", "theta"))
_UNITS = {"px": "m", "py": "m", "theta": "rad", "v": "m/s", "w": "rad/s"}


def _unicycle() -> tuple[tuple[sp.Symbol, ...], tuple[sp.Symbol, ...], sp.Matrix]:
    px, py, th = sp.symbols("px py theta", real=True)
    vv, w = sp.symbols("v w", real=True)
    return (px, py, th), (vv, w), sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])


def unicycle_2r(l1: float = 1.0, l2: float = 0.5) -> Model:
    """Unicycle carrying a planar 2R arm at its reference point; task: end effector (x, y).

    ``k = (px + l1 cos(theta + a1) + l2 cos(theta + a1 + a2),
    py + l1 sin(theta + a1) + l2 sin(theta + a1 + a2))``.

    Parameters
    ----------
    l1, l2 : float
        The link lengths.

    Returns
    -------
    Model
        The model (n = 3, m = 2, p = 2, r = 2).
    """
    v.real("l1", l1, low=0.0, low_open=True)
    v.real("l2", l2, low=0.0, low_open=True)
    (px, py, th), u, G = _unicycle()
    a1, a2 = sp.symbols("a1 a2", real=True)
    L1, L2 = sp.symbols("l1 l2", positive=True)
    k = sp.Matrix([px + L1 * sp.cos(th + a1) + L2 * sp.cos(th + a1 + a2),
                   py + L1 * sp.sin(th + a1) + L2 * sp.sin(th + a1 + a2)])
    elbow = sp.Matrix([px + L1 * sp.cos(th + a1), py + L1 * sp.sin(th + a1)])
    points = {"platform": sp.Matrix([px, py]), "elbow": elbow, "tip": k}
    return Model(q=[px, py, th], u=u, x=[a1, a2], G=G, k=k, params={L1: l1, L2: l2},
                 points=points,
                 name="unicycle-2r", description="unicycle + planar 2R arm; task (x, y)",
                 platform=_PLATFORM, units={**_UNITS, "a1": "rad", "a2": "rad"})


def unicycle_3r(h: float = 0.4, l2: float = 0.5, l3: float = 0.4) -> Model:
    """Unicycle carrying a spatial 3R arm (waist yaw a1, shoulder a2, elbow a3 pitch).

    The shoulder sits at height ``h`` above the platform's reference point. With
    ``rho = l2 cos(a2) + l3 cos(a2 + a3)``, the task is
    ``(px + rho cos(theta + a1), py + rho sin(theta + a1), h + l2 sin(a2) + l3 sin(a2 + a3))``.

    Parameters
    ----------
    h : float
        Height of the shoulder above the platform's reference point.
    l2, l3 : float
        The upper and lower link lengths.

    Returns
    -------
    Model
        The model (n = 3, m = 2, p = 3, r = 3).
    """
    v.real("h", h, low=0.0)
    v.real("l2", l2, low=0.0, low_open=True)
    v.real("l3", l3, low=0.0, low_open=True)
    (px, py, th), u, G = _unicycle()
    a1, a2, a3 = sp.symbols("a1 a2 a3", real=True)
    H = sp.Symbol("h", nonnegative=True)  # the factory accepts h = 0
    L2, L3 = sp.symbols("l2 l3", positive=True)
    rho = L2 * sp.cos(a2) + L3 * sp.cos(a2 + a3)
    k = sp.Matrix([px + rho * sp.cos(th + a1), py + rho * sp.sin(th + a1),
                   H + L2 * sp.sin(a2) + L3 * sp.sin(a2 + a3)])
    r2 = L2 * sp.cos(a2)
    points = {"platform": sp.Matrix([px, py, 0]), "shoulder": sp.Matrix([px, py, H]),
              "elbow": sp.Matrix([px + r2 * sp.cos(th + a1), py + r2 * sp.sin(th + a1),
                                  H + L2 * sp.sin(a2)]), "tip": k}
    return Model(q=[px, py, th], u=u, x=[a1, a2, a3], G=G, k=k, params={H: h, L2: l2, L3: l3},
                 points=points, platform=_PLATFORM,
                 units={**_UNITS, "a1": "rad", "a2": "rad", "a3": "rad"},
                 name="unicycle-3r", description="unicycle + spatial 3R arm; task (x, y, z)")
