"""Shipped robots, driven arms and the optional Model fields (points, limits, task)."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from urdfs import TWO_LINKS

import endoik as ek
from endoik.models import from_urdf, start_posture
from endoik.models.robots import TIAGO_ARM, example_robot_data
from endoik.problem.tasks import Task

pin = pytest.importorskip("pinocchio")



def test_tiago_catalogue_entry() -> None:
    driven = ek.models.get("tiago")  # the default: the arm's joints are driven postures
    assert (driven.n, driven.m, driven.p, driven.r) == (11, 10, 0, 12)
    assert [str(s) for s in driven.q[3:]] == ["torso_lift_joint", *TIAGO_ARM]
    model = ek.models.get("tiago", arm="static")
    assert (model.n, model.m, model.p, model.r) == (3, 2, 8, 12)
    assert [str(s) for s in model.x] == ["torso_lift_joint", *TIAGO_ARM]
    assert model.limits["torso_lift_joint"] == (0.0, 0.35)
    assert model.limits["arm_1_joint"] == pytest.approx((0.0, 2.74889357189))
    assert isinstance(model.task, Task) and model.task.name == "pose"
    assert next(iter(model.points)) == "platform" and list(model.points)[-1] == "arm_tool_link"
    assert all(p.shape == (3, 1) for p in model.points.values())


def test_ur5_car_catalogue_entry() -> None:
    assert (lambda m: (m.n, m.m, m.p))(ek.models.get("ur5-car")) == (10, 8, 0)
    model = ek.models.get("ur5-car", arm="static")
    assert (model.n, model.m, model.p, model.r) == (4, 2, 6, 12)
    assert [str(s) for s in model.q] == ["px", "py", "theta", "phi"]
    mount = sp.lambdify(model.q, model.points["mount"])(1.0, 2.0, np.pi / 2, 0.0)
    np.testing.assert_allclose(np.ravel(mount), [1.0, 2.5, 0.6], atol=1e-12)


def test_a_car_robot_bounds_its_steering_angle_at_full_lock() -> None:
    """A car-like robot's problem bounds the steering angle at the car's full lock
    (``PLATFORM_POSTURES``) with its joint limits, but for a posture the caller bounds; the
    paper's kinematic car (not a robot) stays free; the range is checked when declared."""
    from endoik.models.mounting import PLATFORM_POSTURES

    lock = PLATFORM_POSTURES["kinematic-car"]["phi"]
    for arm in ("driven", "static"):
        model = ek.models.get("ur5-car", arm=arm)
        assert model.robot.postures == {"phi": lock}
        assert ek.StateBounds("phi", *lock) in ek.Problem(model).constraints
        own = ek.Problem(model, constraints=[ek.StateBounds(3, -0.3, 0.3)]).constraints
        assert [c for c in own if isinstance(c, ek.StateBounds)] == [ek.StateBounds(3, -0.3,
                                                                                     0.3)]
        assert not any(isinstance(c, ek.StateBounds)
                       for c in ek.Problem(model, limits=False).constraints)
    assert ek.models.get("tiago").robot.postures == {}
    car = ek.models.get("kinematic-car")
    assert car.robot is None and ek.Problem(car, ek.Basis.fourier(1, T=1.0)).constraints == ()
    from endoik.problem.robot import Robot

    with pytest.raises(ek.InvalidInputError, match=r"postures\['phi'\].*lower < upper"):
        Robot(postures={"phi": (0.6, -0.6)})


@pytest.mark.slow  # the UR5 car's solve and SciPy's integration of its SymPy model
def test_a_car_robot_reaches_over_its_steering_limit_only_by_a_motion_within_it() -> None:
    """The UR5 car to a pose 2 m ahead, gripper pointing down: with the default problem less
    its steering bound, the plan steers to 2.1 rad, past tan(phi)'s pole, and is no motion
    (not converged); with the defaults it converges, and on SciPy's DOP853 integration of the
    SymPy model the pose at T is the target's and |phi(t)| <= 0.6 at 2,001 times."""
    from motion import motion

    from endoik.geometry import pose_matrix

    model = ek.models.get("ur5-car")
    target = pose_matrix({"xyz": (2.05, 0.0, 0.55), "rpy": (0.0, 1.5708, 0.0)})
    free = ek.solve(ek.Problem(model, limits=False, constraints=[ek.JointLimits()]), target)
    assert free.status != ek.Status.CONVERGED
    assert np.max(np.abs(free.trajectory.q[:, 3])) > np.pi / 2
    res = ek.solve(ek.Problem(model), target)
    assert res.status == ek.Status.CONVERGED, res.message
    pr = res.problem
    ref = motion(pr, res.c)
    assert ref.exists, ref.reason
    np.testing.assert_allclose(pr.task.pose_of(ref.y), target, atol=1e-5)
    lam = pr.split(res.c)[0].reshape(pr.m, pr.b)
    w = list(map(str, model.u)).index("w")
    t = np.linspace(0.0, pr.T, 2001)
    phi = solve_ivp(lambda s, _z: pr.basis.values(np.array([s]))[0] @ lam[w], (0.0, pr.T),
                    [pr.q0[3]], t_eval=t, rtol=1e-12, atol=1e-12).y[0]
    assert np.max(np.abs(phi)) <= 0.6 + 1e-9


def test_missing_robot_data_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    def missing(name: str):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(ek.ModelError, match=r"pip install 'endoik\[robots\]'"):
        ek.models.get("tiago")


def test_driven_arm_structure_and_start(tmp_path: Path) -> None:
    path = tmp_path / "two.urdf"
    path.write_text(TWO_LINKS)
    model = from_urdf(path, tip="tool", arm="driven", task="position")
    assert [str(s) for s in model.q] == ["px", "py", "theta", "lift", "swing"]
    assert [str(s) for s in model.u] == ["v", "w", "lift_rate", "swing_rate"]
    assert model.p == 0 and model.r == 3
    assert model.G[3:, 2:] == sp.eye(2) and model.G[3:, :2] == sp.zeros(2, 2)
    np.testing.assert_allclose(start_posture(model), [0, 0, 0, 0.275, 0.0])
    np.testing.assert_allclose(start_posture(model, [1, 2, 3], {"swing": 0.4}),
                               [1, 2, 3, 0.275, 0.4])
    with pytest.raises(ek.ChoiceError, match="joints"):
        start_posture(model, joints={"elbow": 1.0})
    with pytest.raises(ek.InvalidInputError, match="platform"):
        start_posture(model, [1.0])


@pytest.mark.slow
def test_driven_arm_motion_matches_independent_integration(tmp_path: Path) -> None:
    """K(c) of a driven arm = FK (Pinocchio) at the joints integrated with the platform
    (SciPy) under the same controls u(t) = P(t) lambda."""
    path = tmp_path / "two.urdf"
    path.write_text(TWO_LINKS)
    model = from_urdf(path, tip="tool", arm="driven", task="pose")
    q0 = start_posture(model, [0.3, -0.2, 0.4], {"swing": 0.1})
    pr = ek.Problem(model, ek.Basis.fourier(1, T=2.0), q0=q0, steps=400)
    c = np.random.default_rng(8).uniform(-0.4, 0.4, pr.s)

    def rhs(t, z):
        v, w, r1, r2 = pr.controls(c, t)[0]
        return [v * np.cos(z[2]), v * np.sin(z[2]), w, r1, r2]

    sol = solve_ivp(rhs, (0.0, 2.0), q0, rtol=1e-11, atol=1e-12, method="DOP853")
    zT = sol.y[:, -1]
    pm = pin.buildModelFromUrdf(str(path))
    data = pm.createData()
    qp = pin.neutral(pm)
    for name, val in (("lift", zT[3]), ("swing", zT[4])):
        qp[pm.joints[pm.getJointId(name)].idx_q] = val
    pin.framesForwardKinematics(pm, data, qp)
    T = data.oMf[pm.getFrameId("tool")].homogeneous
    cth, sth = np.cos(zT[2]), np.sin(zT[2])
    W = np.array([[cth, -sth, 0, zT[0]], [sth, cth, 0, zT[1]], [0, 0, 1, 0], [0, 0, 0, 1]]) @ T
    y = pr.kinematics(c)
    np.testing.assert_allclose(y[:3], W[:3, 3], atol=1e-8)
    np.testing.assert_allclose(y[3:].reshape(3, 3), W[:3, :3], atol=1e-8)
    tr = pr.trajectory(c)
    assert tr.q.shape == (401, 5)
    np.testing.assert_allclose(tr.q[-1], zT, atol=1e-8)


def test_model_optional_fields_are_checked() -> None:
    a = sp.Symbol("a")
    base = {"q": [], "u": [], "x": [a], "G": None, "k": sp.Matrix([sp.cos(a), sp.sin(a)])}
    m = ek.Model(**base, points={"tip": sp.Matrix([sp.cos(a), sp.sin(a)])},
                 limits={"a": (-1, 1)})
    assert m.limits == {"a": (-1.0, 1.0)} and list(m.points) == ["tip"]
    assert m.structure_hash == ek.Model(**base).structure_hash
    with pytest.raises(ek.ModelError, match=r"points\['tip'\]: expected 2 \(planar\) or 3"):
        ek.Model(**base, points={"tip": sp.Matrix([a, a, a, a])})
    with pytest.raises(ek.ModelError, match=r"points\['tip'\]: uses undeclared symbols \['b'\]"):
        ek.Model(**base, points={"tip": sp.Matrix([sp.Symbol("b"), a])})
    with pytest.raises(ek.ModelError, match="same dimension"):
        ek.Model(**base, points={"p": sp.Matrix([a, a]), "q": sp.Matrix([a, a, a])})
    with pytest.raises(ek.ModelError, match=r"limits: 'b' is not a joint"):
        ek.Model(**base, limits={"b": (0, 1)})
    with pytest.raises(ek.ModelError, match=r"limits\['a'\]: expected lower <= upper"):
        ek.Model(**base, limits={"a": (1, 0)})
    with pytest.raises(ek.ModelError, match="task: reads 12 raw outputs, but k has 2"):
        ek.Model(**base, task=Task.pose())
    with pytest.raises(ek.ModelError, match="task: expected an endoik.problem.tasks.Task"):
        ek.Model(**base, task="pose")
    kept = m.with_params()
    assert kept.limits == m.limits and list(kept.points) == ["tip"]


def test_points_at_evaluates_every_point() -> None:
    model = ek.models.get("unicycle-2r", l1=1.0, l2=0.5)
    pts = model.points_at([1.0, 2.0, 0.0], [0.0, np.pi / 2])
    np.testing.assert_allclose(pts, [[1.0, 2.0], [2.0, 2.0], [2.0, 2.5]], atol=1e-15)
    assert ek.models.get("chained-form").points_at([0, 0, 0], []).shape == (0, 0)


def test_catalogue_models_declare_points() -> None:
    for name in ("planar-arm", "unicycle", "kinematic-car", "unicycle-2r", "unicycle-3r"):
        model = ek.models.get(name)
        assert model.points, name
        last = list(model.points.values())[-1]
        if model.p:  # the last point is the end effector
            assert sp.simplify(last - model.k[: last.shape[0], :]) == sp.zeros(*last.shape)


def test_example_robot_data_names_missing_files() -> None:
    with pytest.raises(ek.ModelError, match="has no 'nothing/here.urdf'"):
        example_robot_data("nothing/here.urdf")


def _independent_pose(problem: ek.Problem, c: np.ndarray, path: Path) -> np.ndarray:
    """World pose of TIAGo's arm_tool_link at T, without endoik's kernels: the unicycle
    integrated by SciPy under u(t) = P(t) lambda, composed with Pinocchio's arm FK at x."""
    x = problem.split(c)[1]

    def rhs(t, z):
        v, w = problem.controls(c, t)[0]
        return [v * np.cos(z[2]), v * np.sin(z[2]), w]

    sol = solve_ivp(rhs, (0.0, problem.T), problem.q0, rtol=1e-12, atol=1e-12,
                    method="DOP853")
    px, py, th = sol.y[:, -1]
    pm = pin.buildModelFromUrdf(str(path))
    data = pm.createData()
    qp = pin.neutral(pm)
    for name, val in zip(map(str, problem.model.x), x, strict=True):
        qp[pm.joints[pm.getJointId(name)].idx_q] = val
    pin.framesForwardKinematics(pm, data, qp)
    arm = data.oMf[pm.getFrameId("arm_tool_link")].homogeneous
    ct, st = np.cos(th), np.sin(th)
    base = np.array([[ct, -st, 0, px], [st, ct, 0, py], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    return base @ arm


@pytest.mark.slow
def test_tiago_reaches_random_poses_checked_independently() -> None:
    """Random reachable 6-D poses (the pose of a random configuration with joints inside
    their limits, computed by SciPy + Pinocchio) are solved from the documented start
    (platform at rest, joints mid-range); each solution's true motion reaches the target
    within tol in position and orientation together."""
    from scipy.spatial.transform import Rotation

    model = ek.models.get("tiago", arm="static")
    path = example_robot_data("tiago_description/robots/tiago.urdf")
    problem = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=100, limits=False,
                         velocity=False)
    c0 = ek.models.start_configuration(problem)
    lim = np.array([model.limits[str(s)] for s in model.x])
    rng = np.random.default_rng(2024)
    tol = 1e-6
    for _ in range(6):
        c_true = np.concatenate([rng.uniform(-1, 1, problem.s - model.p),
                                 rng.uniform(lim[:, 0], lim[:, 1])])
        target = _independent_pose(problem, c_true, path)
        res = ek.solve(problem, target, c0, inverse=ek.SRI(1e-3),
                       step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=tol, max_iter=200)
        assert res.status == ek.Status.CONVERGED, res.message
        W = _independent_pose(problem, res.c, path)
        dp = W[:3, 3] - target[:3, 3]
        dr = Rotation.from_matrix(target[:3, :3].T @ W[:3, :3]).as_rotvec()
        assert np.sqrt(dp @ dp + dr @ dr) <= tol
        np.testing.assert_allclose(problem.pose(res.c), W, atol=2 * tol)


@pytest.mark.slow
def test_tiago_pose_within_its_joint_limits() -> None:
    """The constrained solve takes the pose task too: the URDF limits hold at the solution."""
    from endoik.constraints import model_limits

    model = ek.models.get("tiago", arm="static")
    problem = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=100,
                         constraints=model_limits(model), velocity=False)
    target = np.array([[0, 0, 1.0, 0.3], [0, 1, 0, -0.5], [-1, 0, 0, 0.5], [0, 0, 0, 1]])
    res = ek.solve(problem, target, ek.models.start_configuration(problem),
                   inverse=ek.SRI(1e-3), step=ek.AdaptiveStep(h0=1.0, h_max=1.0))
    assert res.status == ek.Status.CONVERGED, res.message
    assert res.error.shape == (6,) and np.linalg.norm(res.error) <= 1e-6
    lim = np.array([model.limits[str(s)] for s in model.x])
    assert np.all(res.x >= lim[:, 0] - 1e-9) and np.all(res.x <= lim[:, 1] + 1e-9)
    np.testing.assert_allclose(problem.pose(res.c), target, atol=1e-6)


@pytest.mark.slow
def test_tiago_out_of_reach_runs_its_second_iteration_on_the_compiled_path(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """TIAGo with its defaults (joint and speed limits: rows linear in c), a pose lifted to
    2.5 m: the first compiled run stalls, the second iteration (kappa adapted from the
    paper's) runs compiled too and the general path names the local minimum from where it
    stops; the general path alone, from the start, ends at the same minimum after as many
    iterations; the limits hold along the motion."""
    import endoik.solver.constrained as constrained_module

    pr = ek.Problem(ek.models.get("tiago"))
    c0 = pr.default_start()
    target = pr.pose(c0 + 0.3 * np.random.default_rng(0).standard_normal(pr.s)).copy()
    target[2, 3] = 2.5
    runs: list[object] = []
    real = constrained_module.linear_run

    def spy(*args: object) -> object:
        runs.append(args[3])  # the iteration's numbers
        return real(*args)  # type: ignore[arg-type]

    with monkeypatch.context() as mp:
        mp.setattr(constrained_module, "linear_run", spy)
        res = ek.solve(pr, target)
    with monkeypatch.context() as mp:
        mp.setattr(constrained_module, "linear_run", lambda *a: None)
        ref = ek.solve(pr, target)
    assert [st.kappa_min for st in runs] == [None, 1e-3]  # type: ignore[attr-defined]
    assert runs[1].kappa == 0.5  # type: ignore[attr-defined]
    assert res.status == ref.status == ek.Status.LOCAL_MINIMUM, res.message
    assert res.binding and res.iterations == ref.iterations
    assert np.linalg.norm(res.error) > 0.5
    np.testing.assert_allclose(np.linalg.norm(res.error), np.linalg.norm(ref.error), rtol=1e-6)
    assert all(r["max"] <= 1e-9 for r in res.report), res.report
