"""TIAGo reaches a 6-D pose on its differential-drive base: the whole motion over [0, T].

The platform's speed and turn rate are expanded in a first-order Fourier basis on T = 2 s;
the torso lift and the 7 arm joints are the paper's constant joints x. The target is a 4x4
pose: the gripper 1.2 m ahead and 0.6 m to the left of the start, 0.8 m above the floor,
pointing forward and level. The start is documented (`start_configuration`: the platform at
rest, every joint at the middle of its limits).

Run: python examples/tiago.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

import endoik as ek

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
model = ek.models.get("tiago", arm="static")  # the paper's constant joints x
# the URDF's joint limits hold (exact rows in x); T is fixed, so no timing to speed limits
problem = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=100, velocity=False)
target = np.array([[1.0, 0.0, 0.0, 1.2],
                   [0.0, 1.0, 0.0, 0.6],
                   [0.0, 0.0, 1.0, 0.8],
                   [0.0, 0.0, 0.0, 1.0]])
c0 = ek.models.start_configuration(problem)
result = ek.solve(problem, target, c0, inverse=ek.SRI(1e-3),
                  step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=200)
print(result)
print("pose at T:\n", np.round(problem.pose(result.c), 6))
for name, value in zip(map(str, model.x), result.x, strict=True):
    print(f"  {name:17s} {value: .4f}  limits {model.limits[name]}")

# the motion: platform path, end-effector path, and the arm at t = 0 and t = T
tr = result.trajectory
fig = Figure(figsize=(6, 5), layout="constrained")
ax = fig.add_subplot(projection="3d")
ax.plot(tr.q[:, 0], tr.q[:, 1], 0 * tr.q[:, 0], color="C0", label="platform path")
ax.plot(tr.y[:, 0], tr.y[:, 1], tr.y[:, 2], "--", color="C1", label="gripper path")
for q, style, label in ((tr.q[0], ":", "t = 0"), (tr.q[-1], "-", "t = T")):
    pts = model.points_at(q, result.x)
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], style + "o", color="k", ms=3, label=f"arm at {label}")
ax.plot([target[0, 3]], [target[1, 3]], [target[2, 3]], "*", color="C3", ms=14, label="target")
ax.set_xlabel("x [m]")
ax.set_ylabel("y [m]")
ax.set_zlabel("z [m]")
ax.set_aspect("equal")
ax.legend(fontsize="small")
fig.savefig(out / "tiago-pose.png")
