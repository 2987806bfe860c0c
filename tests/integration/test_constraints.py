"""Constraints along the motion, checked on the motion integrated independently of the kernels.

Every check integrates ``q' = G(q) P(t) lambda`` with SciPy's ``solve_ivp`` (G and the basis
functions lambdified from SymPy, nothing from the compiled kernels) and evaluates the
constraints on a grid 20 times finer than the RK4 grid.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from nlp_peer import TrueMotion as Motion

import endoik as ek
from endoik.constraints import (
    ControlBounds,
    JointLimits,
    Obstacle,
    StateBounds,
    bind,
    constraint_from_text,
    constraints_from_dict,
    model_limits,
)
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError, ShapeError
from endoik.io.export import save_result
from endoik.models import chained_form, kinematic_car, planar_arm, unicycle_2r
from endoik.solver.constrained import solve_constrained


def _status(res: object) -> str:
    return str(getattr(res.status, "value", res.status))  # type: ignore[attr-defined]


def test_sensitivities_at_every_grid_point_are_derivatives(chained: ek.Problem) -> None:
    """The trajectory kernel's S_k = dq_k/dlambda equals central differences, and q_k the
    RK4 trajectory, at every grid point."""
    bc = bind(chained, [StateBounds("q3", -5, 5)], factor=1)
    c = np.array([0.3, -0.2, 0.5, 0.1])
    mo = bc.motion(c)
    np.testing.assert_allclose(mo.q, chained.trajectory(c).q, rtol=0, atol=1e-14)
    eps = 1e-6
    for j in range(4):
        d = np.zeros(4)
        d[j] = eps
        fd = (bc.motion(c + d, sensitivities=False).q - bc.motion(c - d, sensitivities=False).q)
        np.testing.assert_allclose(mo.S[:, :, j], fd / (2 * eps), rtol=0, atol=1e-8)


def test_control_bounds_on_the_paper_problem(chained: ek.Problem) -> None:
    """(2, 3, 4) with |u| <= 0.6: the free solve exceeds it, the constrained one reaches the
    target with u2 at the bound, and |u(t)| <= 0.6 on the fine grid of the true motion."""
    free = ek.solve(chained, (2.0, 3.0, 4.0), step="fixed")
    assert np.abs(Motion(chained, free.c).u).max() > 0.75
    res = solve_constrained(chained, (2.0, 3.0, 4.0), constraints=[ControlBounds(-0.6, 0.6)],
                            step="fixed")
    assert _status(res) == "converged"
    mo = Motion(chained, res.c)
    assert np.linalg.norm(mo.y_T - [2.0, 3.0, 4.0]) <= 2e-6
    assert np.abs(mo.u).max() <= 0.6
    assert np.abs(mo.u).max() >= 0.6 - 1e-4
    assert any("u2(t) <= 0.6" in b for b in res.binding)


@pytest.mark.slow
def test_certified_control_bound_holds_between_samples() -> None:
    """On a coarse check grid the reported bound on max u(t) is never below the true maximum
    (dense sampling), for Fourier and Legendre bases."""
    rng = np.random.default_rng(5)
    for basis in (ek.Basis.fourier(4, T=1.0), ek.Basis.legendre(5, T=2.0)):
        pr = ek.Problem(chained_form(), basis, steps=8)
        bc = bind(pr, [ControlBounds(-1.0, 1.0)], factor=1)
        for _ in range(3):
            c = rng.normal(size=pr.s)
            vals, _ = bc.check(c)
            u = pr.controls(c, np.linspace(0.0, basis.T, 200001))
            true = np.concatenate([[u[:, 0].max() - 1, -u[:, 0].min() - 1],
                                   [u[:, 1].max() - 1, -u[:, 1].min() - 1]])
            order = [0, 1, 2, 3]  # u1 <=, u1 >=, u2 <=, u2 >= (the rows' order)
            assert np.all(vals[order] >= true - 1e-12)


def test_joint_limits_on_the_3r_arm(arm3r: ek.Problem) -> None:
    """(1, 1.5) with x <= 1.2: the free solution has x3 = 1.217, the constrained one stops
    x3 at the limit and still reaches the target."""
    free = ek.solve(arm3r, (1.0, 1.5))
    assert free.c[2] > 1.2
    res = solve_constrained(arm3r, (1.0, 1.5), constraints=[JointLimits(-0.3, 1.2)])
    assert _status(res) == "converged"
    mo = Motion(arm3r, res.c)
    assert np.linalg.norm(mo.y_T - [1.0, 1.5]) <= 1e-6
    assert np.all(res.c <= 1.2) and np.all(res.c >= -0.3)
    assert res.c[2] == pytest.approx(1.2, abs=1e-9)
    assert res.binding == ("JointLimits: x3 <= 1.2",)


def test_keep_out_disc_for_the_platform() -> None:
    """unicycle-2r to (2, 0): the free path passes 0.1 from (0.6, 0); with a keep-out disc
    of radius 0.3 the platform's true path stays outside it, touching it up to the
    between-sample margin (the bound on the platform's speed, 1.07 m/s here, times half the
    check grid's spacing 2e-3: 1.07e-3)."""
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    free = ek.solve(pr, (2.0, 0.0), step="adaptive", h=0.5)
    assert np.hypot(Motion(pr, free.c).q[:, 0] - 0.6, Motion(pr, free.c).q[:, 1]).min() < 0.15
    res = solve_constrained(pr, (2.0, 0.0), constraints=[Obstacle((0.6, 0.0), 0.3)], h=0.5,
                            kappa=0.05)
    assert _status(res) == "converged"
    mo = Motion(pr, res.c)
    dist = np.hypot(mo.q[:, 0] - 0.6, mo.q[:, 1])
    assert dist.min() >= 0.3 - 1e-8
    assert dist.min() <= 0.3 + 1.5e-3
    assert np.linalg.norm(mo.y_T - [2.0, 0.0]) <= 2e-6
    assert any("Obstacle" in b for b in res.binding)


def test_steering_bound_of_the_car() -> None:
    """The car to (1, 1, pi/2) steers to 0.95 rad when free; with |phi| <= 0.6 the true
    steering angle stays within the bound and reaches it."""
    pr = ek.Problem(kinematic_car(), ek.Basis.fourier(1, T=1.0), steps=100)
    target = (1.0, 1.0, math.pi / 2)
    free = ek.solve(pr, target, step="adaptive", h=1.0, kappa=0.01)
    assert Motion(pr, free.c).q[:, 3].max() > 0.9
    res = solve_constrained(pr, target, constraints=[StateBounds("phi", -0.6, 0.6)],
                            step="adaptive", h=1.0, kappa=0.01)
    assert _status(res) == "converged"
    mo = Motion(pr, res.c)
    assert np.abs(mo.q[:, 3]).max() <= 0.6 + 1e-8
    assert np.abs(mo.q[:, 3]).max() >= 0.6 - 1e-3
    assert np.linalg.norm(mo.y_T - np.array(target)) <= 2e-6


def test_limits_on_a_driven_joint_hold_along_the_motion() -> None:
    """A joint driven by a control is a posture (the car's steering angle phi, driven by w):
    JointLimits naming it hold for every t."""
    pr = ek.Problem(kinematic_car(), ek.Basis.fourier(1, T=1.0), steps=100)
    target = (1.0, 1.0, math.pi / 2)
    res = solve_constrained(pr, target, constraints=[JointLimits(-0.7, 0.7, joints=["phi"])],
                            step="adaptive", h=1.0, kappa=0.01)
    assert _status(res) == "converged"
    mo = Motion(pr, res.c)
    assert np.abs(mo.q[:, 3]).max() <= 0.7 + 1e-8
    assert np.linalg.norm(mo.y_T - np.array(target)) <= 2e-6
    assert any("JointLimits: phi(t) <= 0.7" in b for b in res.binding)


def test_obstacle_on_the_end_effector_of_a_stationary_arm(arm3r: ek.Problem) -> None:
    """A disc around the free solution's end effector path cannot be entered; the target
    outside the disc is reached."""
    obstacle = Obstacle((1.1, 1.3), 0.5, on="end_effector")
    res = solve_constrained(arm3r, (1.1, 1.5), constraints=[obstacle])
    assert _status(res) == "local_minimum"  # the target lies inside the disc
    assert "Obstacle" in res.message and "closest point reached" in res.message
    pr = ek.Problem(planar_arm([1, 1, 1]), constraints=[obstacle])
    res = ek.solve(pr, (1.1, 1.5), restarts=3)
    assert _status(res) == "infeasible" and "none of the 4 starts" in res.message
    res = solve_constrained(arm3r, (0.4, 1.9), constraints=[obstacle])
    assert _status(res) == "converged"
    y = np.array(Motion(arm3r, res.c).y_T)
    assert np.hypot(*(y - [1.1, 1.3])) >= 0.5 - 1e-9


def test_infeasible_control_bound_names_the_constraint(chained: ek.Problem) -> None:
    """|u| <= 0.1 cannot bring q1 to 1 (q1(T) <= 0.2 pi): infeasible, naming u1 and u2."""
    res = solve_constrained(chained, (1.0, 1.0, 1.0), constraints=[ControlBounds(-0.1, 0.1)])
    assert _status(res) == "local_minimum"
    assert any("u1(t) <= 0.1" in b for b in res.binding)
    assert "u1(t) <= 0.1" in res.message
    assert np.abs(Motion(chained, res.c).u).max() <= 0.1 + 1e-9


def test_infeasible_joint_limits_and_start_posture(arm3r: ek.Problem) -> None:
    res = solve_constrained(arm3r, (0.0, 2.5), constraints=[JointLimits(-0.1, 0.1)])
    assert _status(res) == "local_minimum"
    assert "x1 <= 0.1" in res.message
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=20, q0=[0.0, 0.0, 1.0])
    res = solve_constrained(pr, (1.0, 0.5), constraints=[StateBounds("theta", -0.5, 0.5)])
    assert _status(res) == "infeasible"
    assert res.iterations == 0
    assert "q0" in res.message and "theta(t) <= 0.5" in res.message


def test_converged_never_violates_a_constraint(chained: ek.Problem) -> None:
    """Across bounds from loose to infeasible, every converged result holds its bound on
    the true motion, and the others are not reported converged."""
    seen = set()
    for bound in (0.9, 0.5, 0.4, 0.3):
        res = solve_constrained(chained, (2.0, 3.0, 4.0), constraints=[ControlBounds(-bound,
                                                                                     bound)],
                                step="adaptive", h=0.5, max_iter=400)
        seen.add(_status(res))
        mo = Motion(chained, res.c)
        ok = np.abs(mo.u).max() <= bound and np.linalg.norm(mo.y_T - [2, 3, 4]) <= 2e-6
        assert (_status(res) == "converged") <= ok
    assert "converged" in seen and "local_minimum" in seen


def test_bad_constraints_are_refused_naming_the_field(chained: ek.Problem,
                                                      arm3r: ek.Problem) -> None:
    with pytest.raises(ShapeError, match="ControlBounds.lower"):
        bind(chained, [ControlBounds([-1, -1, -1], 1)])
    with pytest.raises(InvalidInputError, match="ControlBounds.lower"):
        bind(chained, [ControlBounds(1, -1)])
    with pytest.raises(ChoiceError, match="JointLimits.joints"):
        bind(arm3r, [JointLimits(-1, 1, joints=["x9"])])
    with pytest.raises(ChoiceError, match="StateBounds.state"):
        bind(chained, [StateBounds("phi", -1, 1)])
    with pytest.raises(ChoiceError, match="Obstacle.on"):
        bind(chained, [Obstacle((0, 0), 1, on="elbow")])
    with pytest.raises(InvalidInputError, match="Obstacle.radius"):
        Obstacle((0, 0), -1)
    with pytest.raises(ShapeError, match="Obstacle.center"):
        Obstacle((0, 0, 0, 0), 1)
    with pytest.raises(InvalidInputError, match="stationary arm"):
        bind(arm3r, [ControlBounds(-1, 1)])
    with pytest.raises(InvalidTypeError, match="constraints"):
        bind(chained, ["control-bounds"])  # type: ignore[list-item]
    with pytest.raises(InvalidInputError, match="StateBounds.lower"):
        StateBounds(0, 1, -1)


def test_constraints_from_a_problem_file_table() -> None:
    data = {"control-bounds": {"lower": -1, "upper": [1, 2]},
            "joint_limits": {"lower": [-1, -2], "upper": 1, "joints": ["a1", "a2"]},
            "state_bounds": [{"state": "phi", "lower": -0.5, "upper": 0.5}],
            "obstacles": [{"center": [1, 0], "radius": 0.3},
                          {"center": [0, 1, 1], "radius": 0.2, "on": "end_effector"}]}
    out = constraints_from_dict(data)
    assert out == [ControlBounds(-1, [1, 2]), JointLimits([-1, -2], 1, joints=["a1", "a2"]),
                   StateBounds("phi", -0.5, 0.5), Obstacle((1, 0), 0.3),
                   Obstacle((0, 1, 1), 0.2, on="end_effector")]
    with pytest.raises(InvalidInputError, match="constraints: expected keys among"):
        constraints_from_dict({"walls": []})
    with pytest.raises(InvalidInputError, match=r"constraints.obstacles\[0\]"):
        constraints_from_dict({"obstacles": [{"center": [1, 0], "size": 1}, {}]})
    with pytest.raises(InvalidInputError, match="center and radius"):
        constraints_from_dict({"obstacles": {"center": [1, 0]}})


def test_constraints_from_the_command_line() -> None:
    assert constraint_from_text("control-bounds lower=-1 upper=1") == ControlBounds(-1, 1)
    assert constraint_from_text("joint-limits lower=-1,-2 upper=1,2") == \
        JointLimits([-1, -2], [1, 2])
    assert constraint_from_text("state-bounds state=phi lower=-0.5 upper=0.5") == \
        StateBounds("phi", -0.5, 0.5)
    assert constraint_from_text("state-bounds state=3 upper=0.5") == StateBounds(3, None, 0.5)
    assert constraint_from_text("obstacle center=1,0 radius=0.3 on=end_effector") == \
        Obstacle((1, 0), 0.3, on="end_effector")
    with pytest.raises(ChoiceError, match="constraint"):
        constraint_from_text("wall x=1")
    with pytest.raises(InvalidInputError, match="key=value"):
        constraint_from_text("obstacle center")


def test_model_limits_become_joint_limits() -> None:
    class WithLimits:
        def __init__(self) -> None:
            self.limits = {"a1": (-1.0, 1.0), "a2": (-0.5, 2.0)}
            self.name = "m"

    assert model_limits(WithLimits()) == [JointLimits([-1.0, -0.5], [1.0, 2.0],
                                                      joints=["a1", "a2"])]
    assert model_limits(planar_arm()) == []


def test_solve_takes_the_problems_constraints(chained: ek.Problem) -> None:
    """ek.solve on a Problem with constraints runs the constrained step (same result as
    solve_constrained), with the strategies and shorthand of ek.solve; the flow refuses
    constrained problems, the batch solves them row by row."""
    pr = ek.Problem(chained.model, chained.basis, constraints=[ek.ControlBounds(-0.6, 0.6)])
    res = ek.solve(pr, (2.0, 3.0, 4.0), inverse=ek.SRI(0.1), step=ek.AdaptiveStep(h0=0.5))
    same = solve_constrained(chained, (2.0, 3.0, 4.0), constraints=[ControlBounds(-0.6, 0.6)],
                             kappa=0.1, step="adaptive", h=0.5)
    assert res.status == ek.Status.CONVERGED
    np.testing.assert_array_equal(res.c, same.c)
    assert res.settings.inverse == ek.SRI(0.1)
    assert res.discretisation_error < 1e-8
    with pytest.raises(InvalidInputError, match="without constraints"):
        ek.solve_flow(pr, (2.0, 3.0, 4.0))
    batch = ek.solve_many(pr, [(2.0, 3.0, 4.0)], inverse=ek.SRI(0.1),
                          step=ek.AdaptiveStep(h0=0.5))
    np.testing.assert_array_equal(batch.c[0], res.c)
    assert batch.status[0] == res.status


def test_result_saves_the_constraints_account(chained: ek.Problem, tmp_path: object) -> None:
    import json
    from pathlib import Path

    res = solve_constrained(chained, (2.0, 3.0, 4.0), constraints=[ControlBounds(None, 0.6)],
                            step="adaptive", h=0.5, kappa=0.1)
    path = Path(str(tmp_path)) / "r.json"
    save_result(res, path)
    data = json.loads(path.read_text())
    assert data["status"] == "converged"
    labels = [entry["label"] for entry in data["report"]]
    assert labels == ["ControlBounds: u1(t) <= 0.6", "ControlBounds: u2(t) <= 0.6"]
    assert all(entry["max"] <= 1e-9 for entry in data["report"])
    assert data["details"]["constraints"] == [{"kind": "control_bounds", "lower": None,
                                               "upper": 0.6}]


def test_an_adaptive_kappa_keeps_every_iterate_clear_and_stays_in_its_range() -> None:
    """Levenberg and Marquardt's kappa (``StepOptions.kappa_min``, a robot's default on
    nonlinear constraints): unicycle-2r to (2, 0) past a keep-out disc, from SRI(0.05) down to
    1e-3 with the adaptive step. Every iterate's motion keeps the disc on the check grid
    (``check`` within ``ctol``; the start keeps it), kappa stays in [1e-3, 0.05], and the
    solve converges in fewer iterations than with kappa held at 0.05 (39), from the same
    start; the motion of its end, integrated by SciPy, keeps the disc and reaches the
    target. (From 0.5 the two end apart: held, converged after 336 iterations; adapted, a
    local minimum against the disc after 10, docs/benchmarks.md.)"""
    from dataclasses import replace

    from endoik.constraints import bind
    from endoik.solver.constrained_iteration import Iteration
    from endoik.solver.constrained_step import step_options

    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    bc = bind(pr, [Obstacle((0.6, 0.0), 0.3)], factor=10)
    settings = ek.Options(kappa=0.05, step="adaptive", h=1.0, tol=1e-6, max_iter=400).settings
    fixed = step_options(settings, ctol=1e-6, factor=10, window=25, stall_rtol=1e-6)
    adaptive = replace(fixed, kappa_min=1e-3)
    yd = np.array([2.0, 0.0])
    c0 = np.full(pr.s, 0.05)
    assert np.all(bc.check(c0)[0] <= 1e-6)

    class Recorded(Iteration):
        def _advance(self, *args: object) -> bool:  # type: ignore[override]
            took = super()._advance(*args)  # type: ignore[arg-type]
            self.path.append((self.c.copy(), self.st.kappa))
            return took

    runs = {}
    for name, st in (("fixed", fixed), ("adaptive", adaptive)):
        run = Recorded.__new__(Recorded)
        run.path = []
        Iteration.__init__(run, pr, bc, None, st, yd, c0)
        run.iterate(st.max_iter)
        runs[name] = run
    ad = runs["adaptive"]
    assert str(ad.status) == str(runs["fixed"].status) == "converged"
    assert ad.it < runs["fixed"].it
    kappas = [k for _, k in ad.path]
    assert min(kappas) < 0.05 and all(1e-3 <= k <= 0.05 for k in kappas)
    for c, _ in ad.path:
        assert np.all(bc.check(c)[0] <= 1e-6)
    mo = Motion(pr, ad.c)
    assert np.hypot(mo.q[:, 0] - 0.6, mo.q[:, 1]).min() >= 0.3 - 1e-8
    assert np.linalg.norm(mo.y_T - yd) <= 2e-6
