"""A unicycle carrying a 2R arm reaches a point; draw its path and animate the motion.

Run: python examples/mobile_manipulator.py [OUT_DIR]
"""

import sys
from pathlib import Path

import endoik as ek
from endoik.viz.animation import animate
from endoik.viz.plotting import plot_path

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
model = ek.models.get("unicycle-2r", l1=1.0, l2=0.5)
problem = ek.Problem(model, ek.Basis.fourier(1, T=1.0))  # {1, sin 2 pi t, cos 2 pi t}
result = ek.solve(problem, target=(1.0, 1.5))
print(result)
plot_path(result).savefig(out / "unicycle_2r_path.png")
animate(result, out / "unicycle_2r.gif", frames=30)
