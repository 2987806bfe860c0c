"""The paper's Section 5.1 arm: a planar 3R arm through a singular start, SRI vs pseudo-inverse.

Run: python examples/planar_arm.py
"""

import endoik as ek

problem = ek.Problem(ek.models.planar_arm([1.0, 1.0, 1.0]))
stretched = (0.0, 0.0, 0.0)  # arm fully stretched: a singular configuration
for inverse, kappa in [("sri", 0.5), ("pinv", None)]:
    result = ek.solve(problem, (1.5, 1.0), stretched, inverse=inverse, kappa=kappa)
    print(f"{inverse:5s}: {result.status:10s} {result.iterations:5d} iterations, "
          f"x = {result.x.round(4)}")
