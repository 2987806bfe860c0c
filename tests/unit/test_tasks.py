"""Task errors: the SO(3) pose error against SciPy, exact Jacobians against finite differences,
the Numba template against NumPy, and the target checks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import endoik as ek
from endoik.kernels import task_engine
from endoik.problem.tasks import Component, Task, rotation_vector, validate_pose, wrap

RNG = np.random.default_rng(11)


def rot(vec) -> np.ndarray:
    return Rotation.from_rotvec(vec).as_matrix()


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def pose_raw(R: np.ndarray, p) -> np.ndarray:
    return np.concatenate([p, R.ravel()])


def fd(f, y: np.ndarray, h: float = 1e-6) -> np.ndarray:
    cols = []
    for i in range(y.size):
        d = np.zeros_like(y)
        d[i] = h
        cols.append((f(y + d) - f(y - d)) / (2 * h))
    return np.array(cols).T


ANGLES = [0.0, 1e-9, 1e-4, 0.049, 0.051, 0.7, 2.0, 3.0, np.pi - 1e-3, np.pi - 1e-6]


@pytest.mark.parametrize("angle", ANGLES)
def test_rotation_error_is_scipys_rotation_vector(angle: float) -> None:
    Rd = rot(RNG.normal(size=3))
    axis = unit(RNG.normal(size=3))
    R = Rd @ rot(angle * axis)
    om, _ = rotation_vector(R, Rd)
    ref = Rotation.from_matrix(Rd.T @ R).as_rotvec()
    np.testing.assert_allclose(om, ref, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(om), angle, atol=1e-9)


@pytest.mark.parametrize("angle", ANGLES)
def test_pose_error_jacobian_matches_finite_differences(angle: float) -> None:
    """dE/dy (6, 12) against central differences in all 12 raw outputs (the error is defined
    off SO(3) too), and along the group: d/dt e(R exp(t [d]x)) = Ey dR."""
    task = Task.pose(position_weight=2.0, orientation_weight=0.5)
    Rd = rot(RNG.normal(size=3))
    axis = unit(RNG.normal(size=3))
    R = Rd @ rot(angle * axis)
    target = task.target(np.block([[Rd, RNG.normal(size=(3, 1))], [np.zeros((1, 3)), 1.0]]))
    y = pose_raw(R, RNG.normal(size=3))
    e, Ey = task.error_and_jacobian(y, target)
    assert e.shape == (6,) and Ey.shape == (6, 12)
    np.testing.assert_allclose(e[:3], 2.0 * (y[:3] - target[:3]))
    np.testing.assert_allclose(np.linalg.norm(e[3:]), 0.5 * angle, atol=1e-9)
    if angle < np.pi - 1e-4:  # central differences straddle the jump at pi otherwise
        np.testing.assert_allclose(Ey, fd(lambda z: task.error(z, target), y, 1e-7),
                                   atol=2e-6 * max(1.0, 1.0 / (np.pi - angle)))
    for _ in range(3):
        d = RNG.normal(size=3)
        K = np.array([[0, -d[2], d[1]], [d[2], 0, -d[0]], [-d[1], d[0], 0]])
        dy = np.concatenate([np.zeros(3), (R @ K).ravel()])
        h = 1e-7
        plus = pose_raw(R @ rot(h * d), y[:3])
        minus = pose_raw(R @ rot(-h * d), y[:3])
        if angle < np.pi - 1e-4:
            slope = (task.error(plus, target) - task.error(minus, target)) / (2 * h)
            np.testing.assert_allclose(Ey @ dy, slope, atol=1e-6)
        else:  # one-sided, toward smaller angles, where the rotation vector is smooth
            tangent = (task.error(y, target) - task.error(minus, target)) / h
            back = (task.error(plus, target) - task.error(y, target)) / h
            assert min(np.max(np.abs(Ey @ dy - tangent)), np.max(np.abs(Ey @ dy - back))) < 1e-4


@pytest.mark.parametrize("angle", ANGLES)
def test_numba_template_equals_numpy(angle: float) -> None:
    for task in (Task.pose(orientation_weight=0.3), Task.position_yaw(yaw_weight=2.0),
                 Task.planar(), Task.of(("z", "rotation", "x"))):
        Rd = rot(RNG.normal(size=3))
        R = Rd @ rot(angle * unit(RNG.normal(size=3)))
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rd, RNG.normal(size=3)
        if task.name == "planar":
            y, target = RNG.normal(size=3) * 4, task.target([0.3, -0.2, 3.0])
        else:
            target = task.target(T)
            raw = {"x": [0.1], "y": [0.2], "z": [0.3], "yaw": [R[0, 0], R[1, 0]],
                   "rotation": list(R.ravel())}
            y = np.concatenate([raw[c.name] for c in task.components])
        e0, E0 = task.error_and_jacobian(y, target)
        e1, E1 = np.zeros(task.dim), np.full((task.dim, task.r), 7.0)
        task_engine.task_error(task.spec, y, target, task.weights, e1, E1)
        np.testing.assert_allclose(e1, e0, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(E1, E0, rtol=1e-12, atol=1e-12)


def test_headings_are_wrapped() -> None:
    np.testing.assert_allclose(wrap([3 * np.pi / 2, np.pi, -np.pi, 7.0, -0.5]),
                               [-np.pi / 2, np.pi, np.pi, 7.0 - 2 * np.pi, -0.5])
    task = Task.planar()
    e = task.error([0.0, 0.0, 3.1], task.target([0.0, 0.0, -3.1]))
    np.testing.assert_allclose(e[2], 6.2 - 2 * np.pi)
    ty = Task.position_yaw()
    e = ty.error([1.0, 2.0, np.cos(3.1), np.sin(3.1)], [0.0, 0.0, -3.1])
    np.testing.assert_allclose(e, [1.0, 2.0, 6.2 - 2 * np.pi], atol=1e-12)
    y0 = np.array([1.0, 2.0, 0.3, -0.8])
    np.testing.assert_allclose(ty.error_jacobian(y0, [0, 0, 0.2]),
                               fd(lambda z: ty.error(z, [0, 0, 0.2]), y0), atol=1e-8)


def test_converged_uses_the_weighted_norm() -> None:
    task = Task.pose(position_weight=1.0, orientation_weight=0.1)
    assert task.converged([1e-7, 0, 0, 5e-7, 0, 0], 1e-6)  # e is weighted already
    assert not task.converged([1e-6, 0, 0, 0, 1e-6, 0], 1e-6)


def test_pose_targets_are_checked() -> None:
    task = Task.pose()
    good = np.eye(4)
    np.testing.assert_allclose(task.target(good), np.r_[0, 0, 0, np.eye(3).ravel()])
    with pytest.raises(ek.ShapeError, match=r"target: expected a 4x4 homogeneous transform, "
                                            r"not shape \(3, 3\)"):
        task.target(np.eye(3))
    bad = good.copy()
    bad[0, 3] = np.nan
    with pytest.raises(ek.NonFiniteError, match="target: expected a 4x4 transform of finite"):
        task.target(bad)
    bad = good.copy()
    bad[3, 0] = 0.5
    with pytest.raises(ek.InvalidInputError, match="bottom row 0 0 0 1"):
        task.target(bad)
    bad = good.copy()
    bad[0, 1] = 0.01
    with pytest.raises(ek.InvalidInputError, match="orthonormal rotation block"):
        task.target(bad)
    bad = np.diag([1.0, 1.0, -1.0, 1.0])
    with pytest.raises(ek.InvalidInputError, match=r"det R = -1.*reflection"):
        task.target(bad)
    with pytest.raises(ek.InvalidTypeError, match="target"):
        task.target("eye")
    flat = task.target(good)
    np.testing.assert_array_equal(task.target(flat), flat)  # a flat target is taken as is
    with pytest.raises(ek.InvalidInputError, match="orthonormal"):
        task.target(np.r_[0, 0, 0, 2 * np.eye(3).ravel()])
    near = good.copy()
    near[:3, :3] = rot([1e-8, 0, 0]) + 1e-8
    validate_pose(near)  # within the 1e-6 tolerance


def test_task_construction_is_checked() -> None:
    with pytest.raises(ek.ChoiceError, match="task component"):
        Task.of(("x", "roll"))
    with pytest.raises(ek.InvalidInputError, match="each component at most once"):
        Task.of(("x", "x"))
    with pytest.raises(ek.ChoiceError, match="task"):
        Task.of("wrench")
    with pytest.raises(ek.InvalidInputError, match="weight of x"):
        Task.pose(position_weight=0.0)
    with pytest.raises(ek.InvalidInputError, match="raw outputs within"):
        Task([Component("rotation", 2, "R")], 9)
    assert Task.identity_of(3).identity and not Task.planar().identity
    assert (Task.pose().dim, Task.pose().r, Task.pose().target_size) == (6, 12, 12)
    assert (Task.position_yaw().dim, Task.position_yaw().r) == (3, 4)
