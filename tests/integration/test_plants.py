"""Plants of endoik.learning: the deterministic ModelPlant and the MuJoCo plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

import endoik as ek
from endoik.io.export import task_path
from endoik.learning import Learner
from endoik.learning.learner import run
from endoik.learning.plants import ModelPlant
from endoik.models import unicycle_2r, unicycle_3r
from endoik.problem.robot import DEFAULT_REST_ORDER

pytest.importorskip("mujoco")
from endoik.learning.mujoco import MujocoPlant


@pytest.fixture(scope="module")
def pr() -> ek.Problem:
    """unicycle-2r on the basis the suite already compiles (Fourier, b = 3), T = 2 s."""
    return ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=2.0), steps=50)


def test_model_plant_jacobian_against_finite_differences(pr):
    plant = ModelPlant(pr, params={"l1": 1.1}, gains=[1.2, 0.9], joint_offsets=[0.1, -0.2])
    rng = np.random.default_rng(7)
    target = [1.0, 0.5]
    for _ in range(2):
        c = rng.uniform(-0.5, 0.5, pr.s)
        _, J = plant.error_and_jacobian(c, target)
        eps = 1e-6
        fd = np.column_stack([(plant.output(c + eps * d) - plant.output(c - eps * d)) / (2 * eps)
                              for d in np.eye(pr.s)])
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-8)
        # the plant is the model at the configuration it really executes
        np.testing.assert_allclose(plant.output(c), plant.problem.kinematics(plant.true_c(c)))


def _drive(plant: MujocoPlant, v: float, w: float, T: float) -> tuple[np.ndarray, np.ndarray]:
    """A rest-to-rest drive v(t) = v sin(pi t / T), w(t) = w sin(pi t / T), arm straight."""
    def u(t: float) -> tuple[float, float]:
        s = math.sin(math.pi * t / T)
        return v * s, w * s

    return plant.play(u, np.zeros(plant.problem.p), T)


def test_mujoco_drive_matches_the_closed_form(pr):
    """Straight: the platform travels int v = 2 v T / pi (x the true wheel radius / nominal);
    turning on the spot: the heading turns 2 w T / pi (x nominal / true track)."""
    T, v = 2.0, 0.3
    reach = 1.5  # l1 + l2, the arm straight ahead
    for scale in (1.0, 1.03):
        plant = MujocoPlant(pr, wheel_scale=(scale, scale), settle=0.1)
        tip, start = _drive(plant, v, 0.0, T)
        travel = tip[0] - start[0] - reach
        assert travel == pytest.approx(scale * 2 * v * T / math.pi, rel=0.02)
        assert abs(tip[1] - start[1]) < 2e-3
    plant = MujocoPlant(pr, track_scale=1.1, settle=0.1)
    tip, start = _drive(plant, 0.0, 0.5, T)
    heading = math.atan2(tip[1] - start[1], tip[0] - start[0])
    assert heading == pytest.approx(2 * 0.5 * T / math.pi / 1.1, rel=0.03)


def test_mujoco_3r_arm_on_its_servos_matches_the_model():
    pr3 = ek.Problem(unicycle_3r(), ek.Basis.fourier(1, T=1.0))  # no kernel is compiled
    plant = MujocoPlant(pr3, settle=0.5, joint_offsets=[0.0, 0.0, 0.0])
    x = np.array([0.4, 0.3, -0.5])
    tip, start = plant.play(lambda t: (0.0, 0.0), x, 0.2)
    q = start[None, :]
    model_tip = task_path(pr3.model, q, x[None, :])[0]
    np.testing.assert_allclose(tip, model_tip, atol=3e-3)  # servo sag under gravity only


def test_learning_on_mujoco_reduces_the_measured_miss():
    """Calibration errors on the plant, a rest-to-rest basis (u(0) = u(T) = 0; b = 3, the
    size the suite compiles): two learning trials bring a 6 cm miss below 2 mm."""
    import sympy as sp

    t, T = sp.Symbol("t"), 3.0
    basis = ek.Basis.from_functions([sp.sin(k * sp.pi * t / T) for k in (1, 2, 3)], t=t, T=T)
    pr = ek.Problem(unicycle_2r(), basis, steps=100)
    plant = MujocoPlant(pr, wheel_scale=(1.03, 1.02), track_scale=1.02,
                        joint_offsets=[0.01, 0.01], settle=0.1)
    target = [2.6, 0.8]
    lr = Learner(pr, target, tol=1e-4, max_trials=3)
    res = run(lr, plant)
    errs = res.error_norms
    assert errs[0] > 0.03  # the open-loop plan misses on the plant
    assert errs[1] < 0.1 * errs[0]
    assert errs[2] < 0.1 * errs[1] and errs[2] < 2e-3
    assert res.model_errors[0] < 1e-6


def test_mujoco_plant_refuses_other_models():
    arm = ek.Problem(ek.models.planar_arm([1, 1]))
    with pytest.raises(ek.ChoiceError, match=r"^model: expected a model the MuJoCo plant is "
                       r"generated for: unicycle-2r, unicycle-3r or tiago \(its arm driven or "
                       r"static\), got 'planar-arm-2r'$"):
        MujocoPlant(arm)


def test_cli_learn_run_on_mujoco(capsys):
    from endoik.app.cli import main

    with pytest.raises(SystemExit) as info:
        main(["learn", "run", "unicycle-2r", "--target", "1.2", "0.6", "--steps", "50",
              "--trials", "1", "--wheel-scale", "1.03", "1.02"])
    assert info.value.code == 1  # one trial: the open-loop plan, which misses
    out = capsys.readouterr().out
    assert "max_trials: 1 trials measured" in out and "measured ||e||" in out


def test_mujoco_missing_is_a_clear_error(pr, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "mujoco", None)  # as if it were not installed
    with pytest.raises(ek.EndoikError, match=r"pip install 'endoik\[sim\]'"):
        MujocoPlant(pr)


# --- TIAGo: a URDF arm on the differential drive ------------------------------------------------
@pytest.fixture(scope="module")
def tiago_driven() -> ek.Problem:
    """TIAGo with its arm driven (the catalogue's default), the problem shape the suite
    compiles (the defaults' rest-to-rest basis, T = 2 s, 100 steps: ``endoik learn run``
    below)."""
    return ek.Problem(ek.models.get("tiago"), ek.Basis.at_rest(DEFAULT_REST_ORDER, T=2.0),
                      steps=100)


@pytest.fixture(scope="module")
def tiago_static() -> ek.Problem:
    """TIAGo with the paper's static arm joints x (the problem
    tests/integration/test_learning.py compiles)."""
    return ek.Problem(ek.models.get("tiago", arm="static"), ek.Basis.fourier(1, T=1.0),
                      limits=False, velocity=False)


def _pinocchio_tool(joints: dict[str, float]) -> np.ndarray:
    """arm_tool_link in base_footprint's frame at ``joints`` (Pinocchio reads the URDF)."""
    pin = pytest.importorskip("pinocchio")
    from endoik.models.robots import TIAGO_URDF, example_robot_data

    pm = pin.buildModelFromUrdf(str(example_robot_data(TIAGO_URDF)))
    data = pm.createData()
    qp = pin.neutral(pm)
    for name, val in joints.items():
        qp[pm.joints[pm.getJointId(name)].idx_q] = val
    pin.framesForwardKinematics(pm, data, qp)
    base = data.oMf[pm.getFrameId("base_footprint")].homogeneous
    return np.linalg.solve(base, data.oMf[pm.getFrameId("arm_tool_link")].homogeneous)


def test_tiago_plant_is_the_urdf_chain(tiago_driven, tiago_static):
    """The plant's tip frame at rest is endoik's pose and Pinocchio's forward kinematics of the
    URDF: at the home configuration, and with joint offsets (the true joints)."""
    from endoik.models.mounting import start_configuration

    plant = MujocoPlant(tiago_driven)
    assert plant.driven and plant.joints[0] == "torso_lift_joint" and len(plant.joints) == 8
    home = plant.start_joints()
    c = start_configuration(tiago_driven)  # the base at rest at q0, the arm at home
    np.testing.assert_allclose(plant.tip_frame(home), tiago_driven.pose(c), atol=1e-9)
    np.testing.assert_allclose(plant.tip_frame(home),
                               _pinocchio_tool(dict(zip(plant.joints, home, strict=True))),
                               atol=1e-9)
    offsets = np.array([0.02, 0.1, -0.05, 0.2, -0.1, 0.3, -0.2, 0.1])
    shifted = MujocoPlant(tiago_static, joint_offsets=offsets)
    assert not shifted.driven
    x = np.array([0.1, 0.5, -0.3, -1.0, 1.2, 0.4, -0.6, 0.7])
    c_true = np.concatenate([np.zeros(tiago_static.s - 8), x + offsets])
    np.testing.assert_allclose(shifted.tip_frame(x), tiago_static.pose(c_true), atol=1e-9)


def test_tiago_plant_standing_still_holds_the_home_pose(tiago_driven):
    """Simulated (contacts settled, servos in the loop, the base not commanded to move), the
    tip stays where the model puts it, but for the wheels' and casters' sink into the floor."""
    from endoik.models.mounting import start_configuration

    plant = MujocoPlant(tiago_driven, settle=0.2)
    tip, start = plant.play(lambda t: (0.0, 0.0), plant.start_joints(), 0.2)
    want = tiago_driven.pose(start_configuration(tiago_driven))
    np.testing.assert_allclose(tip, want[:3, 3], atol=1e-3)
    np.testing.assert_allclose(plant.last_pose[:3, :3], want[:3, :3], atol=1e-3)
    np.testing.assert_allclose(start, 0.0, atol=1e-4)


@pytest.mark.parametrize("arm", ["driven", "static"])
def test_learning_on_the_tiago_plant_reduces_the_measured_miss(arm, tiago_driven, tiago_static):
    """Joint offsets of 0.01 rad on TIAGo's seven arm joints, a target 12 cm from the home
    pose: the measured (4x4) pose error falls trial by trial on the simulated plant."""
    from endoik.models.mounting import start_configuration

    pr = tiago_driven if arm == "driven" else tiago_static
    plant = MujocoPlant(pr, joint_offsets=[0.0] + [0.01] * 7, settle=0.1)
    target = pr.pose(start_configuration(pr))
    target[:3, 3] += [0.1, 0.05, -0.03]
    lr = Learner(pr, target, tol=1e-4, max_trials=3)
    first = plant(lr.ask())
    assert first.value.shape == (4, 4) and first.start.shape == (pr.n,)
    res = run(lr, plant)
    errs = res.error_norms
    assert res.model_errors[0] < 1e-6  # trial 0 is the model's converged plan ...
    assert errs[0] > 5e-3  # ... which misses on the plant
    assert errs[1] < 0.2 * errs[0]
    assert errs[2] < 0.5 * errs[1]


def test_tiago_plant_refuses_bad_knobs(tiago_static):
    with pytest.raises(ek.InvalidInputError, match="params"):
        MujocoPlant(tiago_static, params={"l1": 1.0})
    with pytest.raises(ek.ShapeError, match="joint_offsets"):
        MujocoPlant(tiago_static, joint_offsets=[0.01, 0.01])


def test_cli_learn_run_on_the_tiago_plant(capsys):
    """``endoik learn run tiago``: the robot's defaults (its limits, the constrained step), the
    problem shape the suite compiles; the measured miss falls trial by trial, below --tol on
    the plant at the third trial."""
    from endoik.app.cli import main

    with pytest.raises(SystemExit) as info:
        main(["learn", "run", "tiago", "--target", "0.83", "0.21", "0.56", "1.445", "0.62",
              "0.72", "--steps", "100", "-T", "2", "--trials", "3", "--joint-offsets", "0",
              *["0.01"] * 7])
    assert info.value.code == 0  # within --tol (1e-3) on the plant at the third trial
    out = capsys.readouterr().out
    assert out.startswith("tiago-driven:")
    assert "status: converged: trial 2 measured" in out
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["0"], ["1"],
                                                                              ["2"])]
    errs = [float(r[2]) for r in rows]
    assert len(errs) == 3 and errs[0] > 5e-3 and errs[2] < errs[1] < 0.8 * errs[0]
