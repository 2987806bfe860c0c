"""Pose targets on the command line and in problem files: 16 numbers, x y z roll pitch yaw,
4 rows, or a table {xyz, rpy}; a matrix that is not rigid is refused with exit 2."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from cli_runner import invoke
from scipy.spatial.transform import Rotation

from endoik.io.config import build_problem
from endoik.problem.tasks import pose_from_xyz_rpy, rpy_of, validate_pose

#: A quick solve of TIAGo's pose (the settings of examples/tiago.py).
FAST = ("--inverse", "sri", "--kappa", "1e-3", "--step", "adaptive", "--h", "1",
        "--max-iter", "200", "--steps", "100", "-T", "2")
#: FAST with one iteration (an option is given once: a repeated one is refused).
ONE_STEP = tuple("1" if i > 0 and FAST[i - 1] == "--max-iter" else a for i, a in enumerate(FAST))
XYZ_RPY = (1.2, 0.6, 0.8, 0.1, -0.2, 0.3)



def _words(values: object) -> list[str]:
    return [repr(float(v)) for v in np.ravel(values)]


def test_rpy_is_urdf_fixed_axis_xyz() -> None:
    rng = np.random.default_rng(4)
    for rpy in rng.uniform(-3, 3, (20, 3)) * [1, 0.5, 1]:
        T = pose_from_xyz_rpy([1, 2, 3], rpy)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_euler("xyz", rpy).as_matrix(),
                                   atol=1e-14)
        np.testing.assert_allclose(rpy_of(T[:3, :3]), rpy, atol=1e-12)
        validate_pose(T)
    # gimbal lock: pitch = pi/2, where only roll - yaw is defined
    R = pose_from_xyz_rpy([0, 0, 0], [0.4, math.pi / 2, 0.1])[:3, :3]
    np.testing.assert_allclose(pose_from_xyz_rpy([0, 0, 0], rpy_of(R))[:3, :3], R, atol=1e-12)


def test_solve_tiago_with_xyz_rpy_json_gives_the_pose_at_T(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    res = invoke("solve", "tiago", "--target", *map(str, XYZ_RPY), *FAST, "--json", str(out))
    assert res.exit_code == 0, res.output
    assert "pose at T    xyz [1.2, 0.6, 0.8] rpy [0.1, -0.2, 0.3]" in res.output
    data = json.loads(out.read_text())
    want = pose_from_xyz_rpy(XYZ_RPY[:3], XYZ_RPY[3:])
    np.testing.assert_allclose(data["target_pose"], want, atol=1e-15)
    pose = np.array(data["pose"])
    assert np.linalg.norm(pose[:3, 3] - want[:3, 3]) <= 1e-6
    angle = Rotation.from_matrix(want[:3, :3].T @ pose[:3, :3]).magnitude()
    assert angle <= 1e-6
    # the pose is that of the returned c, on the problem the rerun options rebuild
    pr = build_problem({k: data["rerun"][k] for k in ("model", "basis", "basis_size", "T",
                                                      "steps")})
    np.testing.assert_allclose(pose, pr.pose(data["c"]), atol=1e-12)
    # the rerun options hold the target as a 4x4 pose, and a problem file takes it back
    np.testing.assert_allclose(data["rerun"]["target"], want, atol=1e-15)
    (tmp_path / "again.toml").write_text(f'model = "tiago"\ntarget = '
                                         f'{json.dumps(data["rerun"]["target"])}\n')
    res2 = invoke("solve", "--problem", str(tmp_path / "again.toml"), *FAST, "--json",
                  str(tmp_path / "r2.json"))
    assert res2.exit_code == 0, res2.output
    np.testing.assert_array_equal(json.loads((tmp_path / "r2.json").read_text())["c"],
                                  data["c"])


@pytest.mark.slow  # three TIAGo processes
def test_the_pose_forms_give_the_same_target(tmp_path: Path) -> None:
    want = pose_from_xyz_rpy(XYZ_RPY[:3], XYZ_RPY[3:])
    forms = {"rows": f"target = {json.dumps(want.tolist())}",
             "table": f"target = {{ xyz = {list(XYZ_RPY[:3])}, rpy = {list(XYZ_RPY[3:])} }}",
             "six": f"target = {list(XYZ_RPY)}",
             "sixteen": f"target = {want.ravel().tolist()}"}
    flat = np.concatenate([want[:3, 3], want[:3, :3].ravel()])
    for name, line in forms.items():
        path = tmp_path / f"{name}.toml"
        path.write_text(f'model = "tiago"\n{line}\n')
        res = invoke("solve", "--problem", str(path), *ONE_STEP, "--json",
                     str(tmp_path / f"{name}.json"))
        assert res.exit_code in (0, 1), (name, res.output)
        got = json.loads((tmp_path / f"{name}.json").read_text())["target"]
        np.testing.assert_allclose(got, flat, atol=1e-15, err_msg=name)
    res = invoke("solve", "tiago", "--target", *_words(want), *ONE_STEP,
                 "--json", str(tmp_path / "cli16.json"))
    assert res.exit_code in (0, 1), res.output
    np.testing.assert_allclose(json.loads((tmp_path / "cli16.json").read_text())["target"],
                               flat, atol=1e-15)


@pytest.mark.parametrize(("target", "words"), [
    (np.diag([1.1, 1.0, 1.0, 1.0]), "orthonormal"),           # a scaled rotation
    (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),           # det -1
    (np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1.0]]), "bottom row"),
])
def test_a_matrix_that_is_not_rigid_exits_2(target: np.ndarray, words: str) -> None:
    res = invoke("solve", "tiago", "--target", *_words(target))
    assert res.exit_code == 2, res.output
    assert "--target" in res.output and words in res.output


def test_wrong_count_names_the_pose_forms() -> None:
    res = invoke("solve", "tiago", "--target", "1", "2", "3")
    assert res.exit_code == 2, res.output
    assert "--target" in res.output and "roll pitch yaw" in res.output
    res = invoke("solve", "tiago")
    assert res.exit_code == 2 and "roll pitch yaw" in res.output, res.output
    # a task without a rotation keeps its vector
    res = invoke("solve", "chained-form", "--target", *["1"] * 16)
    assert res.exit_code == 2 and "length 3, not 16" in res.output, res.output


@pytest.mark.parametrize(("line", "words"), [
    ('target = { xyz = [1, 2], rpy = [0, 0, 0] }', "target.xyz (in "),
    ('target = { xyz = [1, 2, 3], rpy = [0, 0] }', "target.rpy (in "),
    ('target = { xyz = [1, 2, 3], ypr = [0, 0, 0] }', "xyz = [x, y, z]"),
    ('target = [[1, 0, 0, 0], [0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 1]]', "rows of equal length"),
    ('target = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]', "4x4"),
])
def test_bad_pose_in_a_problem_file_exits_2(tmp_path: Path, line: str, words: str) -> None:
    path = tmp_path / "p.toml"
    path.write_text(f'model = "tiago"\n{line}\n')
    res = invoke("solve", "--problem", str(path))
    assert res.exit_code == 2, res.output
    assert words in res.output and "target" in res.output


def test_a_table_target_for_a_task_without_a_pose_exits_2(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text('model = "chained-form"\ntarget = { xyz = [1, 2, 3] }\n')
    res = invoke("solve", "--problem", str(path))
    assert res.exit_code == 2 and "has none" in res.output, res.output


def test_an_export_rate_too_high_names_the_option_and_writes_nothing(tmp_path: Path) -> None:
    """A rate that would make more samples than a table may hold is refused (exit 2) naming
    --export-rate, the rate given and the file, and no file is left."""
    out = tmp_path / "big.csv"
    res = invoke("solve", "unicycle-2r", "--target", "1", "1.5", "--steps", "40", "--export",
                 str(out), "--export-rate", "1e9", "-q")
    assert res.exit_code == 2, res.output
    assert "--export-rate: expected at most" in res.stderr and "Hz" in res.stderr
    assert f"for {out}" in res.stderr and "got 1000000000.0" in res.stderr
    assert not out.exists() and list(tmp_path.iterdir()) == []
