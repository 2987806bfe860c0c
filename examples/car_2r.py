"""A kinematic car carrying a planar 2R arm, as an endoik Model (see docs/custom-robot.md).

Use it from Python (``from car_2r import build``) or on the command line:
``endoik solve examples/car_2r.py:build --target 2 1``.
"""

import numpy as np
import sympy as sp

import endoik as ek
from endoik.viz.plotting import register_arm


def build(wheelbase: float = 1.0, l1: float = 0.6, l2: float = 0.4) -> ek.Model:
    """Car posture (px, py, theta, phi), controls (v, w), arm joints (a1, a2) at (px, py)."""
    px, py, theta, phi = sp.symbols("px py theta phi", real=True)
    v, w = sp.symbols("v w", real=True)
    a1, a2 = sp.symbols("a1 a2", real=True)
    L, L1, L2 = sp.symbols("L l1 l2", real=True)
    G = sp.Matrix([[sp.cos(theta), 0],
                   [sp.sin(theta), 0],
                   [sp.tan(phi) / L, 0],
                   [0, 1]])
    k = sp.Matrix([px + L1 * sp.cos(theta + a1) + L2 * sp.cos(theta + a1 + a2),
                   py + L1 * sp.sin(theta + a1) + L2 * sp.sin(theta + a1 + a2)])
    return ek.Model(q=[px, py, theta, phi], u=[v, w], x=[a1, a2], G=G, k=k,
                    params={L: wheelbase, L1: l1, L2: l2}, name="car-2r",
                    description="kinematic car + planar 2R arm; task (x, y)")


def arm_points(model: ek.Model, q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Base, elbow and end effector of the arm, for endoik.viz.plotting.register_arm."""
    p = {str(s): val for s, val in model.params.items()}
    px, py, theta, _ = q
    elbow = (px + p["l1"] * np.cos(theta + x[0]), py + p["l1"] * np.sin(theta + x[0]))
    tip = (elbow[0] + p["l2"] * np.cos(theta + x[0] + x[1]),
           elbow[1] + p["l2"] * np.sin(theta + x[0] + x[1]))
    return np.array([(px, py), elbow, tip])


# Figures (also those of `endoik solve examples/car_2r.py:build --plot DIR`) draw the links.
register_arm("car-2r", arm_points)

if __name__ == "__main__":  # python examples/car_2r.py: the model, and the solve of the docstring
    model = build()
    print(model)
    print(ek.solve(ek.Problem(model, ek.Basis.fourier(1, T=1.0)), target=(2.0, 1.0)))
