"""Robots on the command line by their files: `models --urdf`, `solve --urdf` (the README's
Panda, checked against Pinocchio), `--dh table.toml`, the model's own joint limits, refused
constraints, and the --json rerun block solving the same problem again."""

from __future__ import annotations

import json
import math
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from cli_runner import invoke
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

import endoik as ek
from endoik.models import from_dh
from endoik.models.robots import example_robot_data
from endoik.models.robotspec import load_dh, robot_from_spec

pin = pytest.importorskip("pinocchio")

README = Path(__file__).resolve().parents[2] / "README.md"
PANDA = "panda_description/urdf/panda.urdf"



def readme_lines() -> list[str]:
    m = re.search(r"<!-- readme-urdf -->\s*```sh\n(.*?)```", README.read_text(), re.S)
    assert m, "no sh block after <!-- readme-urdf --> in README.md"
    return m.group(1).strip().splitlines()


@pytest.mark.unit
def test_readme_finds_the_panda_with_the_path_helper() -> None:
    first = readme_lines()[0]
    code = re.search(r'python -c "(.*)"\)$', first).group(1)
    scope: dict = {}
    printed: list[str] = []
    scope["print"] = lambda *a: printed.append(" ".join(map(str, a)))
    exec(code, scope)
    assert printed == [str(example_robot_data(PANDA))]


@pytest.mark.unit
def test_models_urdf_lists_joints_limits_and_tips() -> None:
    path = str(example_robot_data(PANDA))
    line = readme_lines()[1].replace('"$PANDA"', shlex.quote(path))
    res = invoke(*shlex.split(line)[1:])
    assert res.exit_code == 0, res.output
    assert "panda_joint4          revolute   [-3.0718, -0.0698]     2.175" in res.output
    assert "panda_hand_tcp (7)" in res.output and "panda_rightfinger" not in \
        res.output.split("tips")[1]                               # a mimic joint above it
    res = invoke("models", "--urdf", path, "--tip", "panda_hand_tcp", "--json")
    info = json.loads(res.output)
    pm = pin.buildModelFromUrdf(path)                               # Pinocchio's reading
    names = [f"panda_joint{i}" for i in range(1, 8)]
    assert [j["name"] for j in info["chain"]["joints"]] == names
    for j in info["chain"]["joints"]:
        k = pm.joints[pm.getJointId(j["name"])].idx_q
        assert j["limits"] == pytest.approx([pm.lowerPositionLimit[k],
                                             pm.upperPositionLimit[k]], abs=1e-12)
    by_name = {j["name"]: j for j in info["joints"]}
    assert by_name["panda_joint5"]["velocity"] == pytest.approx(
        pm.velocityLimit[pm.joints[pm.getJointId("panda_joint5")].idx_v])
    bad = invoke("models", "--urdf", path, "--tip", "panda_hnd")
    assert bad.exit_code == 2 and "did you mean 'panda_hand'" in bad.output
    assert invoke("models", "--tip", "x").exit_code == 2


@pytest.mark.unit
def test_robot_options_are_refused_alone_or_together(tmp_path: Path) -> None:
    path = str(example_robot_data(PANDA))
    for args, words in [(("--tip", "panda_hand"), "--tip: only with --urdf"),
                        (("--urdf", path), "--tip: missing"),
                        (("tiago", "--urdf", path, "--tip", "x"), "either MODEL"),
                        (("--urdf", path, "--dh", path), "one of them"),
                        (("--urdf", str(tmp_path / "no.urdf"), "--tip", "a"),
                         "--urdf: expected an existing file")]:
        res = invoke("solve", *args, "--target", "1", "2", "3")
        assert res.exit_code == 2 and words in res.output, (args, res.output)


DH_TOML = """name = "two-link"
convention = "standard"
tool = { xyz = [0.1, 0, 0] }

[[joint]]
name = "shoulder"
a = 1.0
limits = ["-pi/2", "pi/2"]

[[joint]]
name = "elbow"
a = 0.5
alpha = 0
"""


@pytest.mark.unit
def test_dh_table_file_is_the_table_of_from_dh(tmp_path: Path) -> None:
    (tmp_path / "arm.toml").write_text(DH_TOML)
    table = load_dh(tmp_path / "arm.toml")
    assert table["rows"][0]["limits"] == [-math.pi / 2, math.pi / 2]
    model = robot_from_spec({"dh": "arm.toml", "platform": "none", "task": "position",
                             "arm": "static"}, base=tmp_path)
    want = from_dh([(1.0, 0, 0, 0), (0.5, 0, 0, 0)], platform=None, task="position",
                   tool=((0.1, 0, 0), (0, 0, 0)), arm="static")
    assert [str(s) for s in model.x] == ["shoulder", "elbow"] and model.name == "two-link"
    assert model.limits == {"shoulder": (-math.pi / 2, math.pi / 2)}
    a, b = sp.symbols("a b")
    subs = dict(zip(model.x, (a, b), strict=True))
    closed = sp.Matrix([1.0 * sp.cos(a) + 0.6 * sp.cos(a + b),
                        1.0 * sp.sin(a) + 0.6 * sp.sin(a + b), 0])   # the planar 2R arm
    assert sp.simplify(model.k.subs(subs) - closed) == sp.zeros(3, 1)
    assert sp.simplify(want.k.subs(dict(zip(want.x, (a, b), strict=True))) - closed) == \
        sp.zeros(3, 1)
    (tmp_path / "bad.toml").write_text('[[joint]]\na = "one"\n')
    with pytest.raises(Exception, match=r"bad.toml: joint\[0\].a"):
        load_dh(tmp_path / "bad.toml")
    res = invoke("solve", "--dh", str(tmp_path / "bad.toml"), "--target", "1", "1", "0")
    assert res.exit_code == 2 and "joint[0].a" in res.output
    res = invoke("solve", "--dh", str(tmp_path / "arm.toml"), "--tip", "x", "--target", "1")
    assert res.exit_code == 2 and "only with --urdf" in res.output


@pytest.mark.unit
def test_a_dh_table_file_declares_joint_speeds(tmp_path: Path) -> None:
    """A row's ``velocity`` is the joint's top speed, as ``from_dh``'s rows take it (the
    robot's control bounds and timing); a bad one, or a key no row has, names its row."""
    (tmp_path / "arm.toml").write_text(DH_TOML.replace('a = 0.5\n', 'a = 0.5\nvelocity = 1.5\n'))
    table = load_dh(tmp_path / "arm.toml")
    assert table["rows"][1]["velocity"] == 1.5 and "velocity" not in table["rows"][0]
    model = robot_from_spec({"dh": "arm.toml", "platform": "unicycle"}, base=tmp_path)
    assert model.robot.velocity["elbow_rate"] == 1.5 and "shoulder_rate" not in \
        model.robot.velocity
    for text, message in (("velocity = -1", r"arm.toml: joint\[0\]\.velocity: expected a "
                                            r"positive joint speed"),
                          ("speed = 1", r"arm.toml: joint\[0\]: expected keys among name, "
                                        r"kind, a, alpha, d, theta, limits, velocity, got "
                                        r"\"key 'speed'\"")):
        (tmp_path / "arm.toml").write_text(f"[[joint]]\na = 0.5\n{text}\n")
        with pytest.raises(ek.InvalidInputError, match=message):
            load_dh(tmp_path / "arm.toml")


def _joint_limits(problem: object) -> list[object]:
    """The problem's JointLimits (a robot's problem also bounds its speeds, ControlBounds)."""
    from endoik.constraints import JointLimits

    return [c for c in problem.constraints if isinstance(c, JointLimits)]  # type: ignore[attr-defined]


@pytest.mark.unit
def test_constraints_of_the_model_and_constraints_of_nothing() -> None:
    base = ("solve", "unicycle-2r", "--target", "1", "1.5", "--steps", "50")
    res = invoke(*base, "--constraint", "control-bounds")
    assert res.exit_code == 2 and "constrains nothing" in res.output
    res = invoke(*base, "--constraint", "state-bounds state=theta lower=-inf upper=inf")
    assert res.exit_code == 2 and "expected numbers separated by commas, got '-inf'" in res.output
    res = invoke(*base, "--constraint", "joint-limits")
    assert res.exit_code == 2 and "carries no joint limits" in res.output
    # without bounds, joint-limits is the model's own limits (the URDF's), read afresh here
    from endoik.constraints import JointLimits
    from endoik.io.config import build_problem

    pm = pin.buildModelFromUrdf(str(example_robot_data("tiago_description/robots/tiago.urdf")))
    names = ["torso_lift_joint", *(f"arm_{i}_joint" for i in range(1, 8))]
    idx = [pm.joints[pm.getJointId(nm)].idx_q for nm in names]
    for text in ("joint-limits", "joint-limits model"):
        [con] = _joint_limits(build_problem({"model": "tiago", "constraints": [text]}))
        assert isinstance(con, JointLimits) and list(con.joints) == names
        np.testing.assert_allclose(con.lower, pm.lowerPositionLimit[idx], atol=1e-12)
        np.testing.assert_allclose(con.upper, pm.upperPositionLimit[idx], atol=1e-12)
    [con] = _joint_limits(build_problem({"model": "tiago", "constraints": [
        "joint-limits joints=arm_4_joint"]}))
    assert con.joints == ("arm_4_joint",)
    assert con.lower == pytest.approx((pm.lowerPositionLimit[idx[4]],))
    res = invoke("solve", "tiago", "--target", *["0.5"] * 6, "--constraint",
                 "joint-limits joints=arm_9_joint")
    assert res.exit_code == 2 and "'arm_9_joint' has none" in res.output


@pytest.mark.slow
def test_readme_solves_the_panda_and_its_rerun_block_solves_it_again(tmp_path: Path) -> None:
    """The README's command on example-robot-data's Panda (a new robot: one compile): the
    pose at T is Pinocchio's forward kinematics at the solution's joints on the platform's
    pose at T; the rerun block gives the same c; the bag holds the arm's joints."""
    path = str(example_robot_data(PANDA))
    line = readme_lines()[2].replace('"$PANDA"', shlex.quote(path))
    args = shlex.split(line)[1:]
    target = [float(a) for a in args[args.index("--target") + 1:]]
    out = tmp_path / "r.json"
    res = invoke(*args, "--json", str(out),
                 "--export", str(tmp_path / "plan.bag"))
    assert res.exit_code == 0, res.output
    assert "model        panda.urdf -> panda_hand_tcp on unicycle" in res.output
    data = json.loads(out.read_text())
    # a robot's arm is driven by default: its joints are the postures after the platform's
    q_end = np.array(data["trajectory"]["q"][-1])
    px, py, th = q_end[:3]
    x = q_end[3:]
    pm = pin.buildModelFromUrdf(path)
    dat = pm.createData()
    qp = pin.neutral(pm)
    for i, val in enumerate(x):
        qp[pm.joints[pm.getJointId(f"panda_joint{i + 1}")].idx_q] = val
    pin.framesForwardKinematics(pm, dat, qp)
    arm = dat.oMf[pm.getFrameId("panda_hand_tcp")].homogeneous
    c, s = math.cos(th), math.sin(th)
    world = np.array([[c, -s, 0, px], [s, c, 0, py], [0, 0, 1, 0], [0, 0, 0, 1]]) @ arm
    np.testing.assert_allclose(data["pose"], world, atol=1e-8)
    np.testing.assert_allclose(world[:3, 3], target[:3], atol=2e-6)
    rerun = data["rerun"]
    assert rerun["model"] == {"urdf": path, "tip": "panda_hand_tcp"}
    res2 = invoke("solve", "--problem", str(out), "--json", str(tmp_path / "r2.json"), "-q")
    assert res2.exit_code == 0, res2.output
    again = json.loads((tmp_path / "r2.json").read_text())
    assert again["c"] == data["c"] and again["rerun"] == rerun
    types = get_typestore(Stores.ROS2_HUMBLE)
    with Reader(tmp_path / "plan.bag") as reader:
        [(conn, _, raw)] = [m for m in reader.messages() if m[0].topic == "/joint_trajectory"]
        jt = types.deserialize_cdr(raw, conn.msgtype)
    assert jt.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    q_start = np.array(data["trajectory"]["q"][0])
    np.testing.assert_allclose(jt.points[0].positions, q_start[3:], atol=1e-12)  # from home
    np.testing.assert_allclose(jt.points[-1].positions, x, atol=1e-9)  # to the joints at T
    np.testing.assert_allclose(jt.points[0].velocities, 0.0, atol=1e-9)  # rest to rest
    np.testing.assert_allclose(jt.points[-1].velocities, 0.0, atol=1e-9)


def test_rerun_block_carries_constraints_objective_and_strategy(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    res = invoke("solve", "unicycle-2r", "--target", "1", "1.5", "--steps", "50",
                 "--constraint", "control-bounds lower=-1.5 upper=1.5",
                 "--constraint", "state-bounds state=theta upper=0.9", "--objective",
                 "min-norm", "--step", "adaptive", "--h", "1", "--c0", *["0.2"] * 8,
                 "--json", str(out), "-q")
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    rerun = data["rerun"]
    assert rerun["constraints"] == {"control_bounds": [{"lower": -1.5, "upper": 1.5}],
                                    "state_bounds": [{"state": "theta", "lower": None,
                                                      "upper": 0.9}]}
    assert rerun["objective"] == "min-norm" and rerun["step"] == "adaptive"
    assert rerun["c0"] == [0.2] * 8
    res = invoke("solve", "--problem", str(out), "--json", str(tmp_path / "r2.json"), "-q")
    assert res.exit_code == 0, res.output
    again = json.loads((tmp_path / "r2.json").read_text())
    assert again["c"] == data["c"] and again["status"] == data["status"]
    assert again["rerun"] == rerun
    # without the constraints the answer differs: the rerun did use them
    free = {k: val for k, val in rerun.items() if k not in ("constraints", "objective")}
    (tmp_path / "free.json").write_text(json.dumps(free))
    res = invoke("solve", "--problem", str(tmp_path / "free.json"), "--json",
                 str(tmp_path / "r3.json"), "-q")
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "r3.json").read_text())["c"] != data["c"]


@pytest.mark.unit
def test_a_problem_file_names_a_robot_by_its_file(tmp_path: Path) -> None:
    from endoik.io.config import build_problem, load_problem_file

    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "arm.toml").write_text(DH_TOML)
    (tmp_path / "problem.toml").write_text(
        'model = { dh = "arms/arm.toml", platform = "kinematic-car", task = "position" }\n'
        "target = [1, 1, 0]\n")
    opts = load_problem_file(tmp_path / "problem.toml")
    pr = build_problem({k: opts[k] for k in ("model",)}, base=tmp_path)
    car = robot_from_spec({**opts["model"], "platform": "car"}, base=tmp_path)
    assert car.platform.kind == "kinematic-car" and car.structure_digest == \
        pr.model.structure_digest
    # a robot's arm is driven by default: its joints are postures, moved from the start state
    assert [str(s) for s in pr.model.q] == ["px", "py", "theta", "phi", "shoulder", "elbow"]
    assert list(pr.model.x) == [] and pr.r == 3
    assert pr.model.platform.kind == "kinematic-car"
    assert pr.model.units["phi"] == "rad" and pr.model.units["shoulder"] == "rad"
    (tmp_path / "bad.toml").write_text('model = { dh = "arms/arm.toml", colour = "red" }\n')
    res = invoke("solve", "--problem", str(tmp_path / "bad.toml"), "--target", "1", "1", "0")
    assert res.exit_code == 2 and "'colour'" in res.output
