"""Build a kinematic car with a 2R arm in Python and from TOML, solve a target, plot it.

Run: python examples/custom_robot.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import endoik as ek
from endoik.io.config import load_model
from endoik.viz.plotting import plot_path

sys.path.insert(0, str(Path(__file__).parent))
from car_2r import build  # importing car_2r also registers its arm geometry for figures

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
model = build()
from_file = load_model(Path(__file__).with_name("car_2r.toml"))
assert model.structure_hash == from_file.structure_hash  # the same robot, one compiled kernel

problem = ek.Problem(model, ek.Basis.fourier(1, T=1.0))
result = ek.solve(problem, target=(2.0, 1.0))
print(result)
again = ek.solve(ek.Problem(from_file, ek.Basis.fourier(1, T=1.0)), target=(2.0, 1.0))
assert np.array_equal(result.c, again.c)
plot_path(result).savefig(out / "car_2r_path.png")
