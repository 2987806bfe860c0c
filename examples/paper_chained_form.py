"""The paper's Section 5.2: the chained form reaches y_d = (2, 3, 4) in 155 iterations.

Run: python examples/paper_chained_form.py [OUT_DIR]
"""

import sys
from pathlib import Path

import sympy as sp

import endoik as ek
from endoik.models import chained_form
from endoik.viz.plotting import plot_controls, plot_errors

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
t = sp.Symbol("t")
basis = ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)  # u = lambda_1 + lambda_2 sin t
problem = ek.Problem(chained_form(), basis, steps=200)
for target in [(1, 1, 1), (-1, 1, -1), (2, 3, 4)]:
    result = ek.solve(problem, target, (0.1, 0.1, 0.1, 0.1), kappa=0.5, h=0.1)
    print(f"y_d = {target}: ||e0|| = {result.error_norms[0]:.6f}, {result.status} after "
          f"{result.iterations} iterations")
plot_errors(result).savefig(out / "chained_errors.png")
plot_controls(result).savefig(out / "chained_controls.png")
