"""Constrained motions beside the unconstrained ones (the figure of docs/constraints.md).

Three solves, each first without and then with a constraint: the paper's chained form to
(2, 3, 4) with |u| <= 0.6, unicycle-2R to (2, 0) with a keep-out disc for the platform, and
the kinematic car to (1, 1, pi/2) with its steering angle |phi| <= 0.6. Writes
``constrained-motions.png`` into the folder given (default: the current one).

    python examples/constrained_motions.py [OUT_DIR]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import sympy as sp

import endoik as ek
from endoik.models import chained_form, kinematic_car, unicycle_2r
from endoik.viz.plotting import arm_points


def main(out: Path) -> None:
    t = sp.Symbol("t")
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.0))

    # the chained form: controls u(t), free and with |u| <= 0.6
    paper = ek.Basis.from_functions([1, sp.sin(t)], t=t, T=2 * sp.pi)
    pr = ek.Problem(chained_form(), paper)
    free = ek.solve(pr, (2.0, 3.0, 4.0))
    bound = ek.solve(ek.Problem(chained_form(), paper, constraints=[ek.ControlBounds(-0.6, 0.6)]),
                     (2.0, 3.0, 4.0))
    print(f"chained form: free {free.status}, max |u| = "
          f"{np.abs(free.controls(np.linspace(0, 2 * np.pi, 2001))).max():.3f}; "
          f"bounded {bound.status}: {bound.message}")
    ts = np.linspace(0.0, 2 * np.pi, 1001)
    ax = axes[0]
    for i, colour in enumerate(("tab:blue", "tab:orange")):
        ax.plot(ts, free.controls(ts)[:, i], "--", color=colour, label=f"u{i + 1} free")
        ax.plot(ts, bound.controls(ts)[:, i], "-", color=colour, label=f"u{i + 1}, |u| <= 0.6")
    ax.axhline(0.6, color="k", lw=0.8, ls=":")
    ax.axhline(-0.6, color="k", lw=0.8, ls=":")
    ax.set(title="chained form to (2, 3, 4): controls", xlabel="t", ylabel="u(t)")
    ax.legend(fontsize=7)

    # unicycle-2R: the platform's path, free and around a keep-out disc
    basis = ek.Basis.fourier(1, T=1.0)
    disc = ek.Obstacle((0.6, 0.0), 0.3)
    pr = ek.Problem(unicycle_2r(), basis, steps=100)
    free = ek.solve(pr, (2.0, 0.0), step="adaptive", h=0.5)
    kept = ek.solve(ek.Problem(unicycle_2r(), basis, steps=100, constraints=[disc]), (2.0, 0.0),
                    kappa=0.05, h=0.5)
    print(f"unicycle-2r: free {free.status}; with the disc {kept.status}: {kept.message}")
    ax = axes[1]
    ax.add_patch(plt.Circle(disc.center, disc.radius, color="tab:red", alpha=0.25))
    for res, style, label in ((free, "--", "free"), (kept, "-", "keep-out disc")):
        q = res.trajectory.q
        ax.plot(q[:, 0], q[:, 1], style, color="tab:blue", label=f"platform, {label}")
        arm = arm_points(pr.model, q[-1], res.x)
        if arm is not None:
            ax.plot(arm[:, 0], arm[:, 1], style + "o", color="tab:gray", ms=3, lw=1.2)
    ax.plot(2.0, 0.0, "k*", label="end-effector target")
    ax.set(title="unicycle-2R to (2, 0): platform path, arm at T", xlabel="x", ylabel="y",
           aspect="equal")
    ax.legend(fontsize=7, loc="lower right")

    # the kinematic car: steering angle phi(t), free and with |phi| <= 0.6
    target = (1.0, 1.0, math.pi / 2)
    pr = ek.Problem(kinematic_car(), basis, steps=100)
    free = ek.solve(pr, target, step="adaptive", h=1.0, kappa=0.01)
    steer = ek.solve(ek.Problem(kinematic_car(), basis, steps=100,
                                constraints=[ek.StateBounds("phi", -0.6, 0.6)]), target,
                     step="adaptive", h=1.0, kappa=0.01)
    print(f"kinematic car: free {free.status}; steering bounded {steer.status}: {steer.message}")
    ax = axes[2]
    for res, style, label in ((free, "--", "free"), (steer, "-", "|phi| <= 0.6")):
        tr = res.trajectory
        ax.plot(tr.t, tr.q[:, 3], style, color="tab:green", label=f"phi, {label}")
    ax.axhline(0.6, color="k", lw=0.8, ls=":")
    ax.axhline(-0.6, color="k", lw=0.8, ls=":")
    ax.set(title="car to (1, 1, pi/2): steering angle", xlabel="t", ylabel="phi(t) [rad]")
    ax.legend(fontsize=7)

    fig.tight_layout()
    path = out / "constrained-motions.png"
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("."))
