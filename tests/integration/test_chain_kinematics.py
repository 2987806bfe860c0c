"""Arms as data: a mounted chain's output evaluated from its numbers by one compiled routine,
checked against the symbolic model (the NumPy reference of tests/reference.py, or its printed
kernels) and against Pinocchio; one kernel module shared by every chain of the same sizes."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from reference import ReferenceKernels
from urdfs import DH_TABLE

import endoik as ek
from endoik.kernels import codegen
from endoik.models import from_dh, from_urdf
from endoik.models.robots import TIAGO_URDF, example_robot_data, tiago, ur5_car
from endoik.problem.robot import DEFAULT_REST_ORDER

pin = pytest.importorskip("pinocchio")

PANDA_URDF = "panda_description/urdf/panda.urdf"


def _snake(p: int, arm: str = "static", link: float = 0.08) -> ek.Model:
    table = [(link, np.pi / 2 if i % 2 == 0 else -np.pi / 2, 0.02, 0.0) for i in range(p)]
    return from_dh(table, platform="unicycle", arm=arm, name=f"snake{p}")


def _panda(**kw: object) -> ek.Model:
    return from_urdf(example_robot_data(PANDA_URDF), tip="panda_hand",
                     base_link="panda_link0", **kw)  # type: ignore[arg-type]


MODELS = {
    "tiago-static": lambda kin: tiago(arm="static", kinematics=kin),
    "tiago-driven": lambda kin: tiago(arm="driven", kinematics=kin),
    "ur5-car-static": lambda kin: ur5_car(arm="static", kinematics=kin),
    # the README's Panda (the pose task), on a mount of its own
    "panda-driven": lambda kin: _panda(arm="driven", kinematics=kin,
                                       mount=((0.1, 0.0, 0.4), (0.0, 0.0, 0.3))),
    "dh-stationary-position": lambda kin: from_dh(DH_TABLE, platform=None, arm="static",
                                                  task="position", kinematics=kin),
    "dh-yaw": lambda kin: from_dh(DH_TABLE, platform="unicycle", arm="driven",
                                  task="position+yaw", kinematics=kin),
}


#: The models checked at the size of their robot's default rest-to-rest basis, whose chain
#: kernels the tests of the defaults (the command line, the collision scenes) compile as well;
#: the others at the Fourier basis of size 3 their other tests use.
AT_REST = {"tiago-driven"}

#: The models checked against kernels printed from their SymPy model rather than the NumPy
#: reference: the car's steering makes entries of 1e6, whose rounding a dense evaluation in
#: another order moves by 2e-10 of the largest entry, while the printed kernels share the
#: chain kernels' arithmetic for the platform and agree with them to 1e-12.
PRINTED = {"ur5-car-static"}

#: The driven robots, whose NumPy references take a second or two each: in the full suite only.
SLOW = {"panda-driven", "tiago-driven", "tiago-static"}


def _same_kinematics(pc: Any, ref: Any, c: np.ndarray) -> None:
    """``K(c)`` and ``J(c)`` of ``pc`` equal the reference's to 1e-12 of their magnitude."""
    yc, Jc = pc.kinematics_and_jacobian(c)
    ys, Js = ref.kinematics_and_jacobian(c)
    np.testing.assert_allclose(yc, ys, rtol=0, atol=1e-12 * max(1.0, np.abs(ys).max()))
    np.testing.assert_allclose(Jc, Js, rtol=0, atol=1e-12 * max(1.0, np.abs(Js).max()))


def _problem(name: str, model: ek.Model, seed: int) -> ek.Problem:
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-1.0, 1.0, model.n) if model.n else None
    basis = ek.Basis.at_rest(DEFAULT_REST_ORDER, T=1.5) if name in AT_REST else \
        ek.Basis.fourier(1, T=1.5)
    return ek.Problem(model, basis if model.n else None, q0=q0, steps=40, limits=False,
                      velocity=False)


@pytest.mark.parametrize("name", [pytest.param(name, marks=pytest.mark.slow) if name in SLOW
                                  else name for name in sorted(MODELS)])
def test_chain_kernels_match_the_symbolic_model(name: str) -> None:
    """K(c) and the Jacobian (5) J = [C S, D] of the compiled chain equal those of the SymPy
    model, evaluated by the dense NumPy reference (``tests/reference.py``: ``G``, ``k`` and
    their derivatives lambdified, RK4 with forward sensitivities; for the models of
    :data:`PRINTED`, by kernels printed from the SymPy model), at random configurations, to
    1e-12 relative to the largest entry."""
    chain, symbolic = MODELS[name]("chain"), MODELS[name]("symbolic")
    assert chain.kinematics is not None and symbolic.kinematics is None
    assert "k" not in vars(chain)  # no symbolic output was built for the kernels
    pc, ps = _problem(name, chain, 7), _problem(name, symbolic, 7)
    ref = ps if name in PRINTED else ReferenceKernels(ps)
    rng = np.random.default_rng(11)
    for _ in range(3):
        c = rng.normal(scale=0.6, size=pc.s)
        _same_kinematics(pc, ref, c)
    assert "k" not in vars(chain)


def test_lazy_symbolic_output_and_points_match_the_symbolic_model() -> None:
    """Model.k and Model.points of a chain model, built when first read, are those of the
    symbolic model; points_at (NumPy, from the chain's numbers) agrees with them."""
    import sympy as sp

    chain, symbolic = tiago(arm="static"), tiago(arm="static", kinematics="symbolic")
    assert chain.r == symbolic.r and list(chain.points) == list(symbolic.points)
    rng = np.random.default_rng(3)
    q, x = rng.normal(size=chain.n), rng.normal(size=chain.p)
    args = [*chain.q, *chain.x]
    kc = sp.lambdify(args, list(chain.k), "numpy")(*q, *x)
    ks = sp.lambdify(args, list(symbolic.k), "numpy")(*q, *x)
    np.testing.assert_allclose(kc, ks, rtol=0, atol=1e-12)
    np.testing.assert_allclose(chain.points_at(q, x), symbolic.points_at(q, x), rtol=0,
                               atol=1e-9)  # the symbolic constants drop entries below 1e-10


def _pinocchio_arm(path: str, joints: list[str], tip: str, x: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """The tip's pose (4, 4) in the URDF's root frame and its Jacobian (6, p) in the root's
    axes (LOCAL_WORLD_ALIGNED), by Pinocchio."""
    pm = pin.buildModelFromUrdf(path)
    data = pm.createData()
    qp = pin.neutral(pm)
    for name, val in zip(joints, x, strict=True):
        qp[pm.joints[pm.getJointId(name)].idx_q] = val
    frame = pm.getFrameId(tip)
    pin.computeJointJacobians(pm, data, qp)
    pin.framesForwardKinematics(pm, data, qp)
    Jf = pin.getFrameJacobian(pm, data, frame, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    cols = [pm.joints[pm.getJointId(name)].idx_v for name in joints]
    return data.oMf[frame].homogeneous, Jf[:, cols]


def test_chain_kernels_match_pinocchio_pose_and_jacobian() -> None:
    """A stationary TIAGo (no platform: the root is the world): the compiled chain's pose and
    its derivative by the joints are Pinocchio's frame placement and frame Jacobian
    (position rows; rotation rows d R / d x_j = [omega_j]x R)."""
    path = str(example_robot_data(TIAGO_URDF))
    model = from_urdf(path, tip="arm_tool_link", base_link="base_footprint", platform=None,
                      arm="static")
    pr = ek.Problem(model, None, limits=False, velocity=False)
    names = [str(s) for s in model.x]
    lim = np.array([model.limits[nm] for nm in names])
    rng = np.random.default_rng(5)
    for _ in range(4):
        x = rng.uniform(lim[:, 0], lim[:, 1])
        y, J = pr.kinematics_and_jacobian(x)
        T, Jp = _pinocchio_arm(path, names, "arm_tool_link", x)
        R = T[:3, :3]
        np.testing.assert_allclose(y[:3], T[:3, 3], rtol=0, atol=1e-10)
        np.testing.assert_allclose(y[3:].reshape(3, 3), R, rtol=0, atol=1e-10)
        np.testing.assert_allclose(J[:3], Jp[:3], rtol=0, atol=1e-10)
        for j in range(len(names)):
            w = Jp[3:, j]
            W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
            np.testing.assert_allclose(J[3:, j].reshape(3, 3), W @ R, rtol=0, atol=1e-10)


def test_one_kernel_module_serves_every_chain_of_its_sizes() -> None:
    """A moved mount, new link lengths, another robot with as many joints and (static
    joints) another number of joints load the very same compiled module; a symbolic model
    has its own."""
    b = 3
    base = _panda(arm="driven")
    moved = _panda(arm="driven", mount=((0.05, 0.0, 0.0), (0.0, 0.0, 0.0)))
    other = from_dh([(0.1 * (i + 1), 0.3, 0.05, 0.0) for i in range(7)], platform="unicycle",
                    arm="driven")
    module = codegen.load_kernels(base, b)
    for model in (moved, other):
        assert model.structure_digest == base.structure_digest
        assert codegen.load_kernels(model, b) is module
    assert not np.array_equal(moved.param_values, base.param_values)
    short, longer = _snake(7), _snake(28, link=0.05)
    assert codegen.load_kernels(short, b) is codegen.load_kernels(longer, b)
    assert codegen.load_kernels(tiago(arm="static"), b) is codegen.load_kernels(short, b)
    symbolic = _panda(arm="driven", kinematics="symbolic")
    assert codegen.load_kernels(symbolic, b) is not module


def test_one_module_serves_every_number_of_driven_joints() -> None:
    """Driven joints are counted at run time: snakes of 3 and 5 driven joints on a unicycle
    load one compiled kernel module (the same file) and one integration module, though their
    structures differ; with it, ``K(c)``, the Jacobian (5) and the sensitivities along the
    motion equal those of the SymPy model (the NumPy reference of ``tests/reference.py``) to
    1e-12 relative to the largest entry, and the two snakes' solves converge."""
    from endoik.kernels.verify_ode import verify_module

    short, longer = _snake(3, arm="driven"), _snake(5, arm="driven")
    assert (short.n, short.m, longer.n, longer.m) == (6, 5, 8, 7)
    assert short.structure_digest != longer.structure_digest
    assert short.driven_digest == longer.driven_digest
    problems = [_problem("snake", model, 7) for model in (short, longer)]
    assert problems[0].kernels is problems[1].kernels
    assert problems[0].kernels.__file__ == problems[1].kernels.__file__
    assert verify_module(problems[0]) is verify_module(problems[1])
    rng = np.random.default_rng(5)
    for p, pc in zip((3, 5), problems, strict=True):
        symbolic = from_dh([(0.08, np.pi / 2 if i % 2 == 0 else -np.pi / 2, 0.02, 0.0)
                            for i in range(p)], platform="unicycle", arm="driven",
                           kinematics="symbolic")
        ref = ReferenceKernels(_problem("snake", symbolic, 7))
        for _ in range(2):
            c = rng.normal(scale=0.6, size=pc.s)
            _same_kinematics(pc, ref, c)
        qc, Sc = pc.engine.trajectory_sensitivities(c)
        qr, Sr = ref.trajectory_sensitivities(c)
        np.testing.assert_allclose(qc, qr, rtol=0, atol=1e-12 * max(1.0, np.abs(qr).max()))
        np.testing.assert_allclose(Sc, Sr, rtol=0, atol=1e-12 * max(1.0, np.abs(Sr).max()))
        target = pc.pose(rng.normal(scale=0.3, size=pc.s))
        res = ek.solve(pc, target, ek.models.start_configuration(pc), inverse=ek.SRI(1e-3),
                       tol=1e-6, max_iter=100)
        assert res.status == ek.Status.CONVERGED, res.message


def test_a_28_joint_chain_builds_without_symbolic_output_and_reaches_poses() -> None:
    """A 28-joint DH snake on a unicycle: the model holds no SymPy output; pose targets (the
    poses of random configurations) are solved to converged, and the tip reached is the one
    the chain's NumPy evaluation (Model.points_at) gives at the solution's final posture."""
    model = _snake(28)
    assert model.p == 28 and "k" not in vars(model) and "points" not in vars(model)
    pr = ek.Problem(model, ek.Basis.fourier(1, T=2.0), steps=100, limits=False,
                    velocity=False)
    c0 = ek.models.start_configuration(pr)
    rng = np.random.default_rng(8)
    for _ in range(3):
        target = pr.pose(c0 + 0.3 * rng.standard_normal(pr.s))
        res = ek.solve(pr, target, c0, inverse=ek.SRI(1e-3),
                       step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=200)
        assert res.status == ek.Status.CONVERGED, res.message
        traj = pr.trajectory(res.c)
        tip = model.points_at(traj.q[-1], traj.x)[-1]
        np.testing.assert_allclose(tip, target[:3, 3], rtol=0, atol=1e-5)
    assert "k" not in vars(model)


def test_one_chain_module_serves_two_basis_sizes_with_the_specialised_numbers(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A chain model's kernels learn the basis size at run time: TIAGo solves a pose at two
    basis sizes with one compiled module; at the first, the solve's iterates, errors and
    Jacobian are those of a module specialised on its basis size (a literal of its code), to
    1e-12; at the second, the Jacobian is that of central differences of ``K``."""
    model = tiago(arm="static")
    target = np.array([[1.0, 0.0, 0.0, 1.2], [0.0, 1.0, 0.0, 0.6], [0.0, 0.0, 1.0, 0.8],
                       [0.0, 0.0, 0.0, 1.0]])

    def solved(order: int) -> tuple[ek.Problem, ek.SolveResult, np.ndarray]:
        pr = ek.Problem(model, ek.Basis.fourier(order, T=2.0), steps=40, limits=False,
                        velocity=False)
        c0 = ek.models.start_configuration(pr)
        res = ek.solve(pr, target, c0, inverse=ek.SRI(1e-3),
                       step=ek.AdaptiveStep(h0=1.0, h_max=1.0), tol=1e-6, max_iter=60)
        return pr, res, pr.kinematics_and_jacobian(res.c)[1]

    generic = {order: solved(order) for order in (1, 2)}
    assert generic[1][0].b != generic[2][0].b
    assert generic[1][0].kernels is generic[2][0].kernels  # one compile for both sizes
    pr2, res2, J2 = generic[2]
    assert str(res2.status) == "converged"
    eps = 1e-6
    fd = np.column_stack([(pr2.kinematics(res2.c + eps * d) - pr2.kinematics(res2.c - eps * d))
                          / (2 * eps) for d in np.eye(pr2.s)])
    np.testing.assert_allclose(J2, fd, rtol=0, atol=1e-6)
    pr, res, J = generic[1]
    monkeypatch.setattr(codegen, "CHAIN_ANY_BASIS", False)
    monkeypatch.setenv("ENDOIK_SPECIALISE", "1")
    spr, sres, sJ = solved(1)
    assert spr.kernels is not pr.kernels
    assert str(res.status) == str(sres.status) == "converged"
    assert res.iterations == sres.iterations
    np.testing.assert_allclose(res.c, sres.c, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.error_norms, sres.error_norms, rtol=0, atol=1e-12)
    np.testing.assert_allclose(J, sJ, rtol=0, atol=1e-12)
