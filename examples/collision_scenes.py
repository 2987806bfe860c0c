"""Collision-free whole-body motions: TIAGo into a shelf, TIAGo through a doorway to a table,
a UR5 on a car reaching over a box.

Each scene is a TOML file in ``examples/scenes`` (``ek.Scene.load``); ``ek.Collision`` keeps
every body of the robot's collision geometry (from its URDF; the car's deck as a box) at least
2 cm from every body of the scene and from the robot's own bodies three or more joints away,
along the whole motion, with the model's joint limits. The base's speed and turn (or steering)
rate are a first-order Fourier series on T = 2 s; the arm's joints are constant.

Run: python examples/collision_scenes.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import endoik as ek
from endoik.constraints import model_limits
from endoik.io.export import write_csv

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
scenes = Path(__file__).resolve().parent / "scenes"


def pose(xyz, down=False):
    """The gripper at ``xyz`` pointing forward (or, for the UR5, its approach axis down)."""
    T = np.eye(4)
    if down:
        T[:3, :3] = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]
    T[:3, 3] = xyz
    return T


cases = [("shelf", "tiago", "shelf.toml", pose((1.5, 0.0, 0.85))),
         ("doorway", "tiago", "doorway.toml", pose((2.45, 0.1, 0.86))),
         ("box", "ur5-car", "box.toml", pose((2.05, 0.0, 0.55), down=True))]
report = []
for name, robot, scene_file, target in cases:
    model = ek.models.get(robot, arm="static")  # the arm's joints x held over the motion
    scene = ek.Scene.load(scenes / scene_file)
    problem = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=100,
                         constraints=[ek.Collision(scene, margin=0.02), *model_limits(model)],
                         velocity=False)
    c0 = ek.models.start_configuration(problem)
    result = ek.solve(problem, target, c0, inverse=ek.SRI(1e-3),
                      step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=300)
    pairs = [r for r in result.report if r["label"].startswith("Collision")]
    worst = max(pairs, key=lambda r: r["max"])
    line = (f"{name} {result.status.value}: {result.iterations} iterations, closest pair "
            f"{worst['label'][11:]} at t = {worst['at']:.3g} s, clearance above the margin "
            f"at least {-worst['max']:.4f} m")
    print(line)
    report.append(line)
    write_csv(result, out / f"collision-{name}.csv")  # x, y, theta and the joints by name
(out / "collision-scenes.txt").write_text("\n".join(report) + "\n")
