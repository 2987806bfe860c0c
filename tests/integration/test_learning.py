"""Iterative learning on a plant (endoik.learning): the update (11) with L = h J^SRI (13)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import endoik as ek
from endoik.io.config import build_problem
from endoik.learning import Broyden, Learner, LearnStatus, Measurement, Replan, learn
from endoik.learning.operators import broyden_update
from endoik.learning.plants import ModelPlant
from endoik.models import unicycle_2r
from endoik.solver import inverses

TARGET = [1.2, 0.6]


@pytest.fixture(scope="module")
def pr() -> ek.Problem:
    """unicycle-2r on the basis and grid the suite already compiles (Fourier, b = 3)."""
    return ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)


@pytest.fixture(scope="module")
def plan(pr: ek.Problem) -> np.ndarray:
    return ek.solve(pr, TARGET, tol=1e-10).c


@pytest.fixture(scope="module")
def plant(pr: ek.Problem) -> ModelPlant:
    return ModelPlant(pr, params={"l1": 1.04, "l2": 0.48}, gains=[1.05, 0.97],
                      joint_offsets=[0.02, -0.01])


def _rho(pr: ek.Problem, plant: ModelPlant, c: np.ndarray, kappa: float) -> float:
    _, Jp = plant.error_and_jacobian(c, TARGET)
    _, J = pr.error_and_jacobian(c, TARGET)
    return float(max(abs(np.linalg.eigvals(np.eye(2) - Jp @ inverses.sri(J, kappa)))))


def test_contraction_matches_spectral_radius(pr, plan, plant):
    """Near the plant's solution e_{k+1} = (I - J_p J^SRI) e_k: the measured error contracts
    per trial by rho(I - J_plant J^SRI), to 10 %, for two regularisations."""
    for kappa in (0.1, 0.5):
        lr = Learner(pr, TARGET, plan, kappa=kappa, h=1.0, tol=1e-12)
        for _ in range(7):
            lr.tell(plant(lr.ask()))
        errs = lr.error_norms
        rho = _rho(pr, plant, lr.c, kappa)
        ratios = errs[3:] / errs[2:-1]
        assert 0.01 < rho < 0.9
        np.testing.assert_allclose(ratios, rho, rtol=0.10)
        # and the open-loop miss fell by orders of magnitude
        assert errs[-1] < 1e-2 * errs[0]


def test_update_is_eq_13_with_the_measured_error(pr, plan, plant):
    lr = Learner(pr, TARGET, plan, kappa=0.2, h=0.7, tol=1e-9)
    measured = plant(lr.ask())
    lr.tell(measured)
    _, J = pr.error_and_jacobian(plan, TARGET)
    e = np.asarray(measured) - np.asarray(TARGET)
    expected = plan - 0.7 * inverses.sri(J, 0.2) @ e
    np.testing.assert_allclose(lr.c, expected, rtol=0, atol=1e-14)
    rec = lr.history[0]
    assert rec["error"] == pytest.approx(np.linalg.norm(e), rel=1e-14)
    assert rec["model_error"] < 1e-9


def test_learn_result_and_status(pr, plan, plant):
    res = learn(pr, plant, TARGET, plan, trials=10, tol=1e-6)
    assert res.status == LearnStatus.CONVERGED and res.converged
    assert res.error_norms[-1] <= 1e-6 < res.error_norms[0]
    assert res.trials == len(res.measurements) == len(res.model_errors)
    # the model's own error grows while the plant's falls: the learned c is not the model's
    assert res.model_errors[0] < 1e-9 < res.model_errors[-1]
    assert str(res).startswith("LearnResult(converged)")
    short = learn(pr, plant, TARGET, plan, trials=2, tol=1e-12)
    assert short.status == "max_trials" and "raise `trials`" in short.message


def test_open_loop_plan_is_the_models_converged_solve(pr, plan):
    lr = Learner(pr, TARGET)
    np.testing.assert_allclose(lr.ask().c, plan, atol=1e-6)
    assert "model's plan" in lr.plan_message


def test_max_move_bounds_each_update(pr, plan, plant):
    lr = Learner(pr, TARGET, plan, tol=1e-9, max_move=1e-3)
    for _ in range(3):
        lr.tell(plant(lr.ask()))
    moves = [r["move"] for r in lr.history]
    assert max(moves) <= 1e-3 * (1 + 1e-12)
    assert moves[0] == pytest.approx(1e-3)


def test_constrained_step_keeps_the_joint_limit(pr, plan):
    """A joint offset makes learning want to move a1 beyond its limit; the constrained step
    of (12) keeps it, and learning still lowers the measured miss through the other joints."""
    a1 = plan[-2]
    limit = ek.JointLimits(upper=a1 + 0.002, joints=["a1"])
    prc = ek.Problem(pr.model, pr.basis, steps=pr.steps, constraints=[limit])
    plant = ModelPlant(pr, joint_offsets=[-0.03, 0.0])
    free = Learner(pr, TARGET, plan, tol=1e-9)
    free.tell(plant(free.ask()))
    assert free.c[-2] > a1 + 0.01  # the unconstrained update would break the limit
    lr = Learner(prc, TARGET, plan, tol=1e-9)
    for _ in range(4):
        lr.tell(plant(lr.ask()))
        assert lr.c[-2] <= a1 + 0.002 + 1e-9
    errs = lr.error_norms
    assert errs[-1] < 0.1 * errs[0]
    assert "constrained" in lr.history[0]["operator"]


def test_dry_run_refuses_a_start_that_breaks_a_constraint(pr, plan):
    prc = ek.Problem(pr.model, pr.basis, steps=pr.steps,
                     constraints=[ek.JointLimits(upper=plan[-2] - 0.1, joints=["a1"])])
    with pytest.raises(ek.InvalidInputError, match="c0.*dry run.*a1"):
        Learner(prc, TARGET, plan)


@pytest.mark.parametrize(("bad", "error", "match"), [
    ([1.2, float("nan")], ek.NonFiniteError, "measured"),
    ([1.2, 0.6, 0.0], ek.ShapeError, "measured: expected length 2"),
    ([7.0, 7.0], ek.InvalidInputError, "measured.*raise max_jump"),
])
def test_bad_measurement_is_refused_and_history_kept(pr, plan, plant, bad, error, match):
    lr = Learner(pr, TARGET, plan, tol=1e-9)
    lr.tell(plant(lr.ask()))
    before = json.dumps(lr.to_dict())
    with pytest.raises(error, match=match):
        lr.tell(bad)
    assert json.dumps(lr.to_dict()) == before


def test_bad_start_is_refused(pr, plan, plant):
    lr = Learner(pr, TARGET, plan)
    with pytest.raises(ek.ShapeError, match="start"):
        lr.tell(plant(lr.ask()), start=[0.0, 0.0])
    assert not lr.history and not lr.plays


def test_start_relative_error(pr, plan):
    """A platform that started displaced and turned: the error relative to the real start is
    the model's prediction taken off, so the plan measured from there has no error."""
    from endoik.learning.learner import _at_start

    start = np.array([0.01, -0.02, 0.03])
    y = _at_start(pr, start).kinematics(plan)
    lr = Learner(pr, TARGET, plan)
    e = lr.measured_error(y, start)
    assert np.linalg.norm(e) < 1e-9
    assert np.linalg.norm(lr.measured_error(y)) > 0.01


def test_save_and_resume_bit_for_bit(pr, plan, plant, tmp_path):
    for operator in ("model", Broyden()):
        a = Learner(pr, TARGET, plan, operator=operator, tol=1e-12, repeats=2)
        for _ in range(5):  # 2.5 trials of 2 plays: a pending play is saved too
            a.tell(plant(a.ask()))
        path = a.save(tmp_path / "trials.json")
        b = Learner.load(path, pr)
        assert b.to_dict() == a.to_dict()
        for _ in range(5):
            ta, tb = a.ask(), b.ask()
            assert np.array_equal(ta.c, tb.c) and ta.play == tb.play
            m = plant(ta)
            a.tell(m)
            b.tell(m)
        assert np.array_equal(a.c, b.c)
        assert np.array_equal(a.error_norms, b.error_norms)
        assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())


def test_load_refuses_another_problem(pr, plan, plant, tmp_path):
    a = Learner(pr, TARGET, plan)
    path = a.save(tmp_path / "t.json")
    other = ek.Problem(pr.model, pr.basis, steps=60)
    with pytest.raises(ek.InvalidInputError, match="problem"):
        Learner.load(path, other)
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(ek.InvalidInputError, match="learning history"):
        Learner.load(tmp_path / "x.json", pr)


def test_noise_floor(pr, plan):
    """Measurement noise of 1 mm per coordinate: the spread of repeated plays of the plan is
    estimated, and learning ends at noise_floor (not converged, tol being below the noise)."""
    sigma = 1e-3
    noisy = ModelPlant(pr, gains=[1.05, 0.97], joint_offsets=[0.02, -0.01], noise=sigma,
                       seed=3)
    res = learn(pr, noisy, TARGET, plan, trials=20, tol=1e-5, probe=6)
    assert res.status == LearnStatus.NOISE_FLOOR
    assert "noise_floor" in res.message
    # rms norm of a 2-D Gaussian of sigma per axis is sqrt(2) sigma
    assert 0.5 * np.sqrt(2) * sigma < res.spread < 2.0 * np.sqrt(2) * sigma
    assert res.error_norms[0] > 5 * res.spread
    assert np.all(res.error_norms[-3:] <= 3.0 * res.spread)
    # the step shrinks at the floor: h / (1 + j) on the j-th trial there
    hs = [r["h"] for r in res.history]
    assert hs[0] == 1.0 and hs[-1] < 0.5


def test_replan_operator(pr, plan, plant):
    res = learn(pr, plant, TARGET, plan, trials=10, tol=1e-6, operator=Replan())
    assert res.converged
    assert res.trials <= 6


def test_broyden_learns_and_falls_back(pr, plan, plant):
    res = learn(pr, plant, TARGET, plan, trials=10, tol=1e-8, operator="broyden")
    assert res.converged
    ops = [r["operator"] for r in res.history]
    assert "broyden" in ops


def test_broyden_update_is_a_least_change_secant():
    rng = np.random.default_rng(0)
    J, E = rng.normal(size=(2, 5)), rng.normal(size=(2, 5))
    M = np.diag(rng.uniform(0.5, 2.0, 5))
    dc, de = rng.normal(size=5), rng.normal(size=2)
    E1 = broyden_update(E, J, M, dc, de)
    np.testing.assert_allclose((J + E1) @ dc, de, atol=1e-12)
    # least change in the M metric: the change is rank one along M dc
    w = rng.normal(size=5)
    w -= (w @ M @ dc) / (dc @ M @ dc) * dc
    np.testing.assert_allclose((E1 - E) @ w, 0.0, atol=1e-12)


def test_measurement_object_and_stopped_learner(pr, plan, plant):
    lr = Learner(pr, TARGET, plan, tol=1e-12, max_trials=1)
    tr = lr.ask()
    assert list(tr.motion.columns) == ["t", "px", "py", "theta", "v", "w", "a1", "a2",
                                       "y0", "y1"]
    assert tr.motion.attrs["trial"] == 0
    with pytest.raises(ek.InvalidInputError, match="start"):
        lr.tell(Measurement(plant(tr), [0.0, 0.0, 0.0]), start=[0.0, 0.0, 0.0])
    lr.tell(Measurement(plant(tr), [0.0, 0.0, 0.0]))
    assert lr.history[0]["plays"][0]["start"].tolist() == [0.0, 0.0, 0.0]
    assert lr.status == "max_trials"
    with pytest.raises(ek.InvalidInputError, match="learner"):
        lr.ask()


def test_bad_options(pr, plan):
    with pytest.raises(ek.InvalidInputError, match="step"):
        Learner(pr, TARGET, plan, step=ek.AdaptiveStep())
    with pytest.raises(ek.InvalidInputError, match="max_move"):
        Learner(pr, TARGET, plan, max_move=-1.0)
    with pytest.raises(ek.ChoiceError, match="operator"):
        Learner(pr, TARGET, plan, operator="newton")
    with pytest.raises(ek.InvalidTypeError, match="plant"):
        learn(pr, "robot", TARGET, plan)


def test_a_problem_timed_automatically_is_refused():
    """A robot's default problem (T='auto') times each solve to a horizon of its own; the
    learner plays and learns its trials on one, so it asks for a fixed T (no solve is run)."""
    model = ek.models.get("tiago")
    with pytest.raises(ek.InvalidInputError, match=r"problem: expected a problem of a fixed "
                                                   r"horizon.*give it its T"):
        Learner(ek.Problem(model), np.eye(4))


@pytest.mark.slow  # TIAGo's plan, constrained, twice
def test_cli_learns_a_robot_on_its_timed_horizon(tmp_path, capsys):
    """``endoik learn start tiago`` without -T: the robot's plan timed to its speed limits,
    its horizon rounded up to 0.01 s and saved in the history's build options; trial 0's
    motion, integrated again, ends at the target within the robot's speeds, and ``learn
    tell`` rebuilds the same problem (before, trial 0 was the timed plan's c played on T = 1,
    0.24 m off its target)."""
    from endoik.app.cli import main
    from endoik.io.export import integrate_motion
    from endoik.problem import robot
    from endoik.problem.tasks import pose_from_xyz_rpy

    out = tmp_path / "trials.json"
    with pytest.raises(SystemExit) as info:
        main(["learn", "start", "tiago", "--target", "0.6", "0.1", "0.8", "0", "0", "0",
              "--out", str(out)])
    assert info.value.code == 1  # running: trial 0 to play
    build = Learner.saved_options(out)
    target = pose_from_xyz_rpy([0.6, 0.1, 0.8], [0.0, 0.0, 0.0])
    timed = ek.solve(ek.Problem(ek.models.get("tiago")), target)
    assert build["T"] == pytest.approx(np.ceil(timed.problem.T * 100) / 100, abs=1e-12)
    lr = Learner.load(out, build_problem(build))
    pr, c = lr.problem, lr.ask().c
    assert pr.timing == "fixed" and build["T"] == pr.T
    q_end = integrate_motion(pr, c, [pr.T])[0]
    tool = pr.pose(c)  # the model's pose at T from the posture the SciPy motion reaches
    np.testing.assert_allclose(q_end, pr.trajectory(c).q[-1], atol=1e-7)
    np.testing.assert_allclose(tool[:3, 3], [0.6, 0.1, 0.8], atol=1e-6)
    ts = np.linspace(0.0, pr.T, 2001)
    speeds = np.abs(pr.controls(c, ts)).max(axis=0)
    assert np.all(speeds <= pr.model.robot.bounds(pr.model.u) * (1 + 1e-9))
    assert robot.driven_joints(pr.model)  # the driven arm: the joints move along the motion
    # trial 0 is the plan on this horizon: SciPy's motion from the SymPy model reaches the
    # pose, within the URDF's limits, from rest to rest
    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    import bench_motions

    plan = ek.solve(pr, target, tol=lr.plan_tol)
    assert plan.converged and np.array_equal(plan.c, c)
    checks = bench_motions.check_motion(plan, target)
    assert checks["ok"], checks
    capsys.readouterr()
    with pytest.raises(SystemExit) as info:
        main(["learn", "start", "tiago", "--target", "0.6", "0.1", "0.8", "0", "0", "0",
              "--c0", *["0.1"] * pr.s, "--out", str(tmp_path / "c0.json")])
    assert info.value.code == 2 and "-T/--horizon" in capsys.readouterr().err
    assert not (tmp_path / "c0.json").exists()


def test_cli_start_tell_status(tmp_path, capsys):
    from endoik.app.cli import main

    out = tmp_path / "trials.json"

    def run(*args: str) -> int:
        with pytest.raises(SystemExit) as info:
            main(list(args))
        return int(info.value.code)

    assert run("learn", "start", "unicycle-2r", "--target", "1.2", "0.6", "--steps", "50",
               "--kappa", "0.01", "--out", str(out)) == 1
    assert (tmp_path / "trials.trial-0.csv").exists()
    assert (tmp_path / "trials.trial-0.ros.json").exists()
    lr = Learner.load(out, build_problem(Learner.saved_options(out)))
    c0 = lr.ask().c
    y = lr.problem.kinematics(c0)
    assert run("learn", "tell", str(out), "--measured", str(y[0] + 0.01),
               str(y[1] - 0.01)) == 1
    lr1 = Learner.load(out, build_problem(Learner.saved_options(out)))
    assert lr1.k == 1 and (tmp_path / "trials.trial-1.csv").exists()
    y1 = lr1.problem.kinematics(lr1.c) + np.array([0.01, -0.01])  # the same offset
    assert run("learn", "tell", str(out), "--measured", *map(str, y1)) == 0
    capsys.readouterr()
    assert run("learn", "status", str(out)) == 0
    text = capsys.readouterr().out
    assert "converged" in text and "measured ||e||" in text
    before = out.read_text()
    assert run("learn", "tell", str(out), "--measured", "1.2") == 2
    assert "Error: --measured: expected length 2" in capsys.readouterr().err
    assert run("learn", "tell", str(out), "--measured", *map(str, y1), "--start", "0") == 2
    assert "Error: --start: expected length 3" in capsys.readouterr().err
    assert out.read_text() == before


def test_a_trial_that_fails_its_dry_run_is_refused(pr, plan, plant, monkeypatch):
    """An update whose model motion breaks a joint limit at every halving of the step: the
    learner refuses it (status refused) and hands out no further trial."""
    limit = ek.JointLimits(upper=plan[-2] + 1e-4, joints=["a1"])
    prc = ek.Problem(pr.model, pr.basis, steps=pr.steps, constraints=[limit])
    lr = Learner(prc, TARGET, plan, tol=1e-9)
    push = np.zeros(pr.s)
    push[-2] = 1.0  # a1 up by 1 rad: still 0.016 rad past the limit after six halvings
    monkeypatch.setattr(lr, "_step", lambda rec, prev, h: (push, "model"))
    c_before = lr.c.copy()
    assert lr.tell(plant(lr.ask())) == LearnStatus.REFUSED
    assert "dry run" in lr.message and "a1" in lr.message
    assert np.array_equal(lr.c, c_before) and len(lr.history) == 1
    with pytest.raises(ek.InvalidInputError, match="learner.*refused"):
        lr.ask()


def test_trial_exports_say_what_they_are(pr, plan, tmp_path):
    lr = Learner(pr, TARGET, plan)
    path = lr.ask().export(tmp_path / "t.ros.json")
    meta = json.loads(path.read_text())
    assert meta["status"] == "learning trial 0" and meta["model"] == "unicycle-2r"
    assert len(meta["cmd_vel"]["commands"]) == pr.steps + 1


def test_pose_task_learns_from_measured_4x4_poses():
    """TIAGo (the suite's problem: the 6-D pose task, 12 raw outputs): the plant is measured as
    4x4 poses, the error is the task's 6-D (position, rotation vector) error, and the
    contraction per trial is rho(I - J_plant J^SRI) to 10 %."""
    from endoik.problem.tasks import pose_from_xyz_rpy

    # the paper's formulation on TIAGo (static arm joints x, no robot defaults)
    pr = ek.Problem(ek.models.get("tiago", arm="static"), ek.Basis.fourier(1, T=1.0),
                    limits=False, velocity=False)
    target = pose_from_xyz_rpy([1.2, 0.6, 0.8], [0.1, -0.2, 0.3])
    plant = ModelPlant(pr, gains=[1.03, 0.98], joint_offsets=np.full(pr.p, 0.01))
    lr = Learner(pr, target, tol=1e-9)
    assert plant(lr.ask()).shape == (4, 4)
    for _ in range(6):
        lr.tell(plant(lr.ask()))
    errs = lr.error_norms
    _, Jp = plant.error_and_jacobian(lr.c, pr.target(target))
    _, J = pr.error_and_jacobian(lr.c, target)
    rho = float(max(abs(np.linalg.eigvals(np.eye(6) - Jp @ inverses.sri(J, 0.1)))))
    np.testing.assert_allclose(errs[4:] / errs[3:-1], rho, rtol=0.10)
    assert errs[-1] < 1e-3 * errs[0]
    # a measured 4x4 with a rotation that is not one is refused, and nothing is recorded
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ek.InvalidInputError, match="measured"):
        lr.tell(bad)
    assert len(lr.history) == 6
