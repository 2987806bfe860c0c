"""Motions a robot can execute: rest-to-rest bases, start states, robot defaults, timing.

Checked against closed forms (the sine series), finite differences (basis derivatives), and
the motion integrated again by SciPy (:func:`endoik.io.export.integrate_motion`) whose speeds
are read off by differencing its samples.
"""

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import endoik as ek
from endoik.constraints import bind
from endoik.io.export import integrate_motion
from endoik.models import chained_form, tiago, unicycle_2r
from endoik.problem import robot

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))


# --- the rest-to-rest bases ---------------------------------------------------------------
@pytest.mark.parametrize("smooth", [False, True])
def test_rest_basis_vanishes_at_both_ends(smooth: bool) -> None:
    b = ek.Basis.at_rest(5, T=2.5, smooth=smooth)
    assert b.kind == ("rest-smooth" if smooth else "rest") and b.size == 5
    ends = b.values([0.0, 2.5])
    assert np.abs(ends).max() <= 1e-15
    if smooth:
        assert np.abs(b.derivatives([0.0, 2.5])).max() <= 1e-12
    ts = np.linspace(0.0, 2.5, 7)
    k = np.arange(1, 6)
    want = (1 - np.cos(2 * np.pi * np.outer(ts, k) / 2.5)) if smooth \
        else np.sin(np.pi * np.outer(ts, k) / 2.5)
    np.testing.assert_allclose(b.values(ts), want, rtol=0, atol=1e-14)


def test_basis_derivatives_match_finite_differences() -> None:
    b = ek.Basis.at_rest(4, T=1.3)
    ts = np.linspace(0.1, 1.2, 5)
    dt = 1e-6
    fd = (b.values(ts + dt) - b.values(ts - dt)) / (2 * dt)
    np.testing.assert_allclose(b.derivatives(ts), fd, rtol=0, atol=1e-7)
    with pytest.raises(ek.InvalidInputError, match="basis"):
        ek.Basis.piecewise_constant(3, T=1.0).derivatives([0.5])


@pytest.mark.parametrize("make", [lambda T: ek.Basis.fourier(2, T=T),
                                  lambda T: ek.Basis.legendre(3, T=T),
                                  lambda T: ek.Basis.at_rest(3, T=T, smooth=True)])
def test_rescaled_basis_is_the_same_function_of_t_over_T(make) -> None:
    b = make(1.0)
    r = b.rescaled(3.0)
    ts = np.linspace(0.0, 1.0, 9)
    np.testing.assert_allclose(r.values(3.0 * ts), b.values(ts), rtol=0, atol=1e-13)


def test_rest_basis_refuses_bad_input() -> None:
    with pytest.raises(ek.InvalidInputError, match="order"):
        ek.Basis.at_rest(0, T=1.0)
    with pytest.raises(ek.InvalidTypeError, match="smooth"):
        ek.Basis.at_rest(2, T=1.0, smooth=1)


# --- JointLimits() means the model's own limits; a constraint of nothing is refused --------
def test_joint_limits_without_bounds_are_the_models_own() -> None:
    model = unicycle_2r()
    limited = ek.Model(model.q, model.u, model.x, model.G, model.k, params=model.params,
                       limits={"a1": (-1.0, 1.5)})
    pr = ek.Problem(limited, ek.Basis.fourier(1, T=1.0), steps=50)
    bc = bind(pr, [ek.JointLimits()])
    assert bc.labels == ["JointLimits: a1 <= 1.5", "JointLimits: a1 >= -1"]
    assert ek.JointLimits().describe() == {"kind": "joint_limits", "lower": None,
                                           "upper": None, "joints": None}
    with pytest.raises(ek.InvalidInputError, match="JointLimits.joints"):
        bind(pr, [ek.JointLimits(joints=["a2"])])


def test_a_constraint_that_constrains_nothing_is_refused() -> None:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    with pytest.raises(ek.InvalidInputError, match="carries no joint limits"):
        bind(pr, [ek.JointLimits()])
    with pytest.raises(ek.InvalidInputError, match="constrain nothing"):
        bind(pr, [ek.JointLimits(-math.inf, math.inf)])
    with pytest.raises(ek.InvalidInputError, match="constrain nothing"):
        bind(pr, [ek.ControlBounds()])
    with pytest.raises(ek.InvalidInputError, match="constrain nothing"):
        bind(pr, [ek.StateBounds("theta")])


# --- robot defaults and start states -------------------------------------------------------
@pytest.fixture(scope="module")
def tiago_model() -> ek.Model:
    pytest.importorskip("yourdfpy")
    return tiago()


def test_a_robot_problem_takes_the_robots_defaults(tiago_model: ek.Model) -> None:
    m = tiago_model
    pr = ek.Problem(m)
    assert pr.timing == "auto" and pr.basis.kind == "rest" and m.p == 0
    assert pr.constraints == (ek.JointLimits(),)
    names = [str(s) for s in m.q]
    home = [0.5 * (m.limits[nm][0] + m.limits[nm][1]) for nm in names[3:]]
    np.testing.assert_array_equal(pr.q0, [0.0, 0.0, 0.0, *home])
    # URDF velocity limits and the platform's declared ones bound the controls
    assert m.robot.velocity["arm_1_joint_rate"] == 2.7 and m.robot.velocity["v"] == 1.0
    fixed = ek.Problem(m, ek.Basis.at_rest(4, T=3.0))
    assert fixed.timing == "fixed"
    cb = [cn for cn in fixed.constraints if isinstance(cn, ek.ControlBounds)]
    assert cb and cb[0].upper == tuple(m.robot.bounds(m.u))
    # each switchable off
    off = ek.Problem(m, ek.Basis.fourier(1, T=1.0), limits=False, velocity=False)
    assert off.constraints == () and off.timing == "fixed"
    state = ek.State(base=(1.0, 2.0, 0.5), joints={"arm_4_joint": 1.0})
    moved = ek.Problem(m, start=state)
    assert moved.q0[:3].tolist() == [1.0, 2.0, 0.5]
    assert moved.q0[names.index("arm_4_joint")] == 1.0
    assert moved.q0[names.index("arm_1_joint")] == pr.q0[names.index("arm_1_joint")]


def test_a_robots_solve_takes_the_robots_inverse(tiago_model: ek.Model) -> None:
    """A robot's solve with no inverse given takes SRI(ROBOT_KAPPA); one given (as an inverse,
    as the shorthand kappa, or by name) is kept; the paper's models keep
    the paper's SRI(0.5). On a reachable pose the robot's inverse converges in fewer
    iterations than SRI(0.5) (the contraction kappa / (kappa + lambda) per step)."""
    from endoik.solver.options import ROBOT_KAPPA, robot_options

    pr = ek.Problem(tiago_model, ek.Basis.at_rest(3, T=2.0), velocity=False)
    bench = pytest.importorskip("bench_motions")
    target = bench.random_poses(tiago_model, 1, seed=3)[0]
    res = ek.solve(pr, target)
    assert res.settings.inverse == ek.SRI(ROBOT_KAPPA) and res.converged, res.message
    paper = ek.solve(pr, target, kappa=0.5)
    assert paper.settings.inverse == ek.SRI(0.5)
    assert res.iterations < paper.iterations, (res.iterations, paper.iterations)
    assert ek.solve(pr, target, inverse=ek.SRI(0.2), max_iter=1).settings.inverse == \
        ek.SRI(0.2)
    assert robot_options(ek.Options(inverse="pinv")) == ek.Options(inverse="pinv")
    assert robot_options(ek.Options(tol=1e-7)) == ek.Options(tol=1e-7,
                                                             inverse=ek.SRI(ROBOT_KAPPA))
    chained = ek.Problem(chained_form(3), ek.Basis.fourier(1, T=1.0))
    assert ek.solve(chained, [1.0, 1.0, 1.0]).settings.inverse == ek.SRI(0.5)


def test_start_state_errors_name_the_parameter(tiago_model: ek.Model) -> None:
    with pytest.raises(ek.InvalidInputError, match="State.base"):
        ek.Problem(tiago_model, start=ek.State(base=(1.0, 2.0)))
    with pytest.raises(ek.ChoiceError, match="State.joints"):
        ek.Problem(tiago_model, start=ek.State(joints={"elbow": 1.0}))
    with pytest.raises(ek.InvalidInputError, match="q0"):
        ek.Problem(tiago_model, start=ek.State(), q0=np.zeros(tiago_model.n))
    with pytest.raises(ek.ChoiceError, match="T"):
        ek.Problem(tiago_model, T="soon")


def test_the_papers_models_keep_the_papers_formulation(chained: ek.Problem) -> None:
    assert chained.model.robot is None and chained.constraints == ()
    assert chained.timing == "fixed" and chained.start is None
    np.testing.assert_array_equal(chained.default_start(), np.full(chained.s, 0.1))
    assert chained_form().robot is None and unicycle_2r().robot is None
    with pytest.raises(ek.InvalidInputError, match="velocity"):
        ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), velocity=True)


# --- timing -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def mm() -> ek.Problem:
    """Unicycle + 2R arm on Fourier(1) and 50 steps (the kernels the suite compiles)."""
    return ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)


def _speeds(pr: ek.Problem, c: np.ndarray, samples: int = 4001) -> np.ndarray:
    """|v| and |w| of the motion integrated by SciPy, by central differences of its samples."""
    ts = np.linspace(0.0, pr.T, samples)
    q = integrate_motion(pr, c, ts)
    d = np.gradient(q, ts, axis=0, edge_order=2)
    return np.column_stack([np.hypot(d[:, 0], d[:, 1]), np.abs(d[:, 2])])


def test_retime_meets_the_speed_limits_exactly_on_the_integrated_motion(mm: ek.Problem) -> None:
    res = ek.solve(mm, (1.5, 0.8))
    assert res.converged
    timed = ek.retime(res, velocity={"v": 0.4, "w": 0.9})
    info = timed.details["timing"]
    assert timed.converged and info["T"] == pytest.approx(info["scale"] * mm.T, rel=1e-15)
    speeds = _speeds(timed.problem, timed.c)
    ratio = max(speeds[:, 0].max() / 0.4, speeds[:, 1].max() / 0.9)
    assert abs(ratio - 1.0) <= 0.01
    assert info["velocity_ratio"] == pytest.approx(1.0, abs=1e-9)
    # the path is kept: the same end point from the independently integrated motion
    end = integrate_motion(timed.problem, timed.c, [timed.problem.T])[0]
    np.testing.assert_allclose(end, integrate_motion(mm, res.c, [mm.T])[0], atol=1e-8)
    assert np.linalg.norm(timed.problem.kinematics(timed.c) - [1.5, 0.8]) <= 1e-6


def test_retime_to_an_acceleration_limit(mm: ek.Problem) -> None:
    res = ek.solve(mm, (1.5, 0.8))
    timed = ek.retime(res, velocity=100.0, acceleration={"v": 0.3})
    pr, c = timed.problem, timed.c
    ts = np.linspace(0.0, pr.T, 4001)
    v = pr.controls(c, ts)[:, 0]
    acc = np.abs(np.gradient(v, ts, edge_order=2)).max()
    assert abs(acc / 0.3 - 1.0) <= 0.01
    assert timed.details["timing"]["acceleration_ratio"] == pytest.approx(1.0, abs=1e-9)


def test_retime_refuses_what_it_cannot_time(mm: ek.Problem) -> None:
    res = ek.solve(mm, (1.5, 0.8))
    with pytest.raises(ek.InvalidInputError, match="velocity"):
        ek.retime(res)  # the paper's model declares no speed limits
    with pytest.raises(ek.InvalidInputError, match="velocity"):
        ek.retime(res, velocity=-1.0)
    with pytest.raises(ek.InvalidTypeError, match="result"):
        ek.retime("result", velocity=1.0)


@pytest.mark.slow
def test_a_motion_the_rescaling_cannot_keep_is_solved_again_within_the_speed_limits(
        tiago_model: ek.Model, monkeypatch: pytest.MonkeyPatch) -> None:
    """A converged auto-timed solve whose rescaled motion misses ``tol`` (a rounding edge,
    forced here by a re-check that reports the error above ``tol`` once) is not returned on
    its planned horizon, whose speeds break the limits: it is solved again on the timed
    horizon with the speed limits as control bounds. That motion, integrated by SciPy from
    the SymPy model, reaches the target and keeps every wheel and joint within its limit."""
    from motion import motion

    from endoik.solver import solver

    pr = ek.Problem(tiago_model)
    rng = np.random.default_rng(4)
    target = pr.pose(pr.default_start() + 0.3 * rng.standard_normal(pr.s))
    plain = ek.solve(pr, target)
    scale = plain.details["timing"]["scale"]
    assert plain.converged and scale > 1.0  # the planned horizon is too short for the limits
    vmax = tiago_model.robot.bounds(tiago_model.u)
    planned = plain.c.copy()
    planned[:pr.m * pr.b] *= scale
    ts = np.linspace(0.0, pr.T, 2001)
    assert np.any(np.abs(pr.controls(planned, ts)).max(axis=0) > vmax)
    recheck, calls = solver.recheck, []

    def off_once(problem: ek.Problem, c: np.ndarray, yd: np.ndarray) -> tuple:
        err, delta, e = recheck(problem, c, yd)
        calls.append(problem.T)
        return (err + 1.0, delta, e) if len(calls) == 1 else (err, delta, e)

    monkeypatch.setattr(solver, "recheck", off_once)
    res = ek.solve(pr, target)
    monkeypatch.undo()
    info = res.details["timing"]
    assert "solved again" in info["note"] and calls[0] == pytest.approx(info["T"])
    assert res.converged and abs(res.problem.T - plain.problem.T) <= 1e-12 * plain.problem.T
    assert any(isinstance(cn, ek.ControlBounds) for cn in res.problem.constraints)
    fine = res.problem
    speeds = np.abs(fine.controls(res.c, np.linspace(0.0, fine.T, 2001))).max(axis=0)
    assert np.all(speeds <= vmax * (1 + 1e-9))
    ref = motion(fine, res.c)
    assert ref.exists and np.linalg.norm(ref.y - fine.target(target)) <= 1e-5


# --- done when: TIAGo with the defaults -------------------------------------------------
@pytest.mark.slow
def test_tiago_default_motions_are_executable(tiago_model: ek.Model) -> None:
    """Two random reachable poses with nothing but the defaults: converged, and on 1,000
    samples of the motion integrated again the joints stay within the URDF's position and
    velocity limits, the motion starts at the start state and is at rest at 0 and T, and
    the fastest joint or wheel runs at its limit (the timing)."""
    bench = pytest.importorskip("bench_motions")
    pr = ek.Problem(tiago_model)
    poses = bench.random_poses(tiago_model, 3, seed=0)
    for target in (poses[0], poses[2]):
        res = ek.solve(pr, target)
        assert res.converged, res.message
        checks = bench.check_motion(res, target)
        assert checks["ok"], checks
        assert checks["timed"], checks


@pytest.mark.slow
def test_a_default_motion_whose_free_plan_breaks_a_limit_is_timed_once(
        tiago_model: ek.Model) -> None:
    """A pose whose unconstrained plan lowers the torso below its limit: the constrained solve
    first tries that plan, then iterates on the bounds; the motion is timed once, after, so
    the result's c is of the result's own horizon (checked on the motion integrated again)."""
    from endoik.problem.tasks import pose_from_xyz_rpy

    bench = pytest.importorskip("bench_motions")
    target = pose_from_xyz_rpy([1.2, 0.6, 0.8], [0.0, 0.0, 0.0])
    # the plan of SRI(0.5) lowers the torso below its limit (the robot's own inverse, SRI(1e-3),
    # plans one within the limits: no constraint binds)
    res = ek.solve(ek.Problem(tiago_model), target, kappa=0.5)
    assert res.converged, res.message
    assert res.final_error <= res.settings.tol
    assert pytest.approx(res.details["timing"]["T"]) == res.problem.T
    # where a constraint binds is said on the timed horizon (torso at its limit at t = T)
    ats = [r["at"] for r in res.report if r["active"]]
    assert ats and pytest.approx(res.problem.T, rel=1e-9) == max(ats)
    assert f"(at t = {res.problem.T:.4g})" in res.message
    checks = bench.check_motion(res, target)
    assert checks["ok"] and checks["timed"], checks


@pytest.mark.slow
def test_a_result_that_is_not_converged_is_timed_too(tiago_model: ek.Model) -> None:
    """A default solve stopped by its iteration limit far from its target: its motion (what
    is exported, viewed and played) is timed as a converged one's, every control within the
    robot's speed on the exported table, on the planned motion's path to the same end, the
    status and the error kept."""
    from endoik.io.export import to_dataframe
    from endoik.problem.tasks import pose_from_xyz_rpy

    pr = ek.Problem(tiago_model)
    res = ek.solve(pr, pose_from_xyz_rpy([9.0, 9.0, 0.8], [0.0, 0.0, 0.0]), max_iter=5)
    assert res.status == "max_iter" and res.final_error > 0.1
    info = res.details["timing"]
    assert info["T_planned"] == pr.T == 1.0 and res.problem.T == info["T"] > 2.0
    assert info["velocity_ratio"] == pytest.approx(1.0, abs=1e-9)
    table = to_dataframe(res)
    limits = tiago_model.robot.bounds(tiago_model.u)
    ratio = max(float(np.abs(table[name].to_numpy()).max()) / lim
                for name, lim in zip(["v", "w", *[f"{j}_rate" for j in
                                      robot.driven_joints(tiago_model)]], limits, strict=True))
    assert 0.99 <= ratio <= 1.0 + 1e-9
    # the same path and end: the planned motion is the timed one's controls scaled back
    planned = res.c.copy()
    planned[:pr.m * pr.b] *= info["scale"]
    end = integrate_motion(res.problem, res.c, [res.problem.T])[0]
    np.testing.assert_allclose(end, integrate_motion(pr, planned, [pr.T])[0], atol=1e-8)
    np.testing.assert_allclose(res.problem.kinematics(res.c), pr.kinematics(planned), atol=1e-8)


def test_the_times_of_a_message_follow_the_timing() -> None:
    from endoik.solver.timing import _times_scaled

    text = "active: a >= 0 (at t = 1); b <= 2 (at t in [0.25, 0.5]); c (at t = 1e-05)"
    assert _times_scaled(text, 2.0) == ("active: a >= 0 (at t = 2); b <= 2 (at t in [0.5, 1]);"
                                        " c (at t = 2e-05)")


def test_dh_rows_and_platforms_declare_speed_limits() -> None:
    from endoik.models import from_dh

    model = from_dh([{"a": 0.3, "name": "shoulder", "limits": (-1, 1), "velocity": 2.0},
                     {"d": 0.2, "kind": "prismatic", "name": "slide"}],
                    platform="kinematic-car", platform_velocity={"v": 0.5})
    assert model.robot.velocity == {"v": 0.5, "shoulder_rate": 2.0}
    np.testing.assert_array_equal(model.robot.bounds(model.u), [0.5, np.inf, 2.0, np.inf])
    with pytest.raises(ek.ChoiceError, match="platform_velocity"):
        from_dh([(0.3, 0, 0, 0)], platform="unicycle", platform_velocity={"speed": 1.0})
    with pytest.raises(ek.InvalidInputError, match="velocity"):
        from_dh([{"a": 0.3, "velocity": -1.0}], platform="unicycle")


def test_urdf_velocity_limits_are_pinocchios(tiago_model: ek.Model) -> None:
    """Every driven joint's rate limit is the URDF's <limit velocity>, as Pinocchio reads it."""
    pin = pytest.importorskip("pinocchio")
    from endoik.models.robots import TIAGO_URDF, example_robot_data

    pm = pin.buildModelFromUrdf(str(example_robot_data(TIAGO_URDF)))
    for name in robot.driven_joints(tiago_model):
        jid = pm.getJointId(name)
        want = float(pm.velocityLimit[pm.joints[jid].idx_v])
        assert tiago_model.robot.velocity[f"{name}_rate"] == want, name
