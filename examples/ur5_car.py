"""A UR5 on a car-like base picks from the floor: a 6-D pose reached by the whole motion.

The car (rear-axle reference point, wheelbase 1 m) carries the UR5 0.5 m ahead of the axle
and 0.6 m up; its speed and steering rate are expanded in a first-order Fourier basis on
T = 2 s, and the six arm joints are the paper's constant joints x. The target is a 4x4 pose
2 m ahead and 1 m to the left of the start, 0.3 m above the floor, with the tool's approach
axis (x of ``ee_link``) pointing straight down. The car cannot move sideways: the solution
steers it there. The start is documented (`start_configuration`: the car at rest, every
joint at the middle of its limits).

Run: python examples/ur5_car.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import endoik as ek

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
model = ek.models.get("ur5-car", arm="static")  # the paper's constant joints x
problem = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=100, velocity=False)
target = np.array([[0.0, 0.0, 1.0, 2.0],
                   [0.0, 1.0, 0.0, 1.0],
                   [-1.0, 0.0, 0.0, 0.3],
                   [0.0, 0.0, 0.0, 1.0]])
c0 = ek.models.start_configuration(problem)
result = ek.solve(problem, target, c0, inverse=ek.SRI(1e-3),
                  step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=300)
print(result)
print("pose at T:\n", np.round(problem.pose(result.c), 6))
tr = result.trajectory
print(f"steering angle over [0, T]: {tr.q[:, 3].min():.3f} .. {tr.q[:, 3].max():.3f} rad")

fig = Figure(figsize=(6, 5), layout="constrained")
ax = fig.add_subplot(projection="3d")
ax.plot(tr.q[:, 0], tr.q[:, 1], 0 * tr.q[:, 0], color="C0", label="rear-axle path")
ax.plot(tr.y[:, 0], tr.y[:, 1], tr.y[:, 2], "--", color="C1", label="tool path")
pts = model.points_at(tr.q[-1], result.x)
ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], "-o", color="k", ms=3, label="arm at t = T")
ax.plot([target[0, 3]], [target[1, 3]], [target[2, 3]], "*", color="C3", ms=14, label="target")
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.set_zlabel("z [m]")
ax.set_aspect("equal")
ax.legend(fontsize="small")
fig.savefig(out / "ur5_car_pose.png")
