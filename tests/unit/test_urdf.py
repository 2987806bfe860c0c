"""Arms from URDF: forward kinematics against Pinocchio, refusals pinned by type and message."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import endoik as ek
from endoik.models import from_urdf
from endoik.models.robots import example_robot_data
from endoik.models.urdf import load_chain

pin = pytest.importorskip("pinocchio")

SYNTHETIC = """<?xml version="1.0"?>
<robot name="synthetic">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="tool"/><link name="other"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="l1"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.7 1.1"/>
    <axis xyz="0 0 2"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="slide" type="prismatic">
    <parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.25 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="1 1 0"/>
    <limit lower="0" upper="0.4" effort="1" velocity="1"/>
  </joint>
  <joint name="weld" type="fixed">
    <parent link="l2"/><child link="l3"/>
    <origin xyz="0.05 0 0.12" rpy="0 0.4 -0.2"/>
  </joint>
  <joint name="spin" type="continuous">
    <parent link="l3"/><child link="l4"/>
    <origin xyz="0 0 0.2"/>
    <axis xyz="0.3 -0.4 1.2"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="l4"/><child link="tool"/>
    <origin xyz="0.07 0.01 0.03" rpy="-2.0 0.1 3.0"/>
  </joint>
  <joint name="side" type="revolute">
    <parent link="base"/><child link="other"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
</robot>
"""


def write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def numeric_fk(model: ek.Model):
    """``(q, x) -> (p (3,), R (3, 3))`` of a pose model by SymPy lambdify (an independent path
    from the generated kernels)."""
    f = sp.lambdify([*model.q, *model.x], list(model.k), "numpy")

    def fk(q, x):
        y = np.array(f(*q, *x), dtype=float)
        return y[:3], y[3:].reshape(3, 3)

    return fk


def pin_fk(path: Path, tip: str, values: dict[str, float], base: str | None = None):
    """Pinocchio's pose of ``tip`` (relative to ``base`` when given) at joint ``values``."""
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    q = pin.neutral(model)
    for name, val in values.items():
        jm = model.joints[model.getJointId(name)]
        if jm.nq == 2:  # continuous: (cos, sin)
            q[jm.idx_q:jm.idx_q + 2] = np.cos(val), np.sin(val)
        else:
            q[jm.idx_q] = val
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    T = data.oMf[model.getFrameId(tip)].homogeneous
    if base is not None:
        T = np.linalg.inv(data.oMf[model.getFrameId(base)].homogeneous) @ T
    return T


def random_joints(model: ek.Model, rng: np.random.Generator) -> np.ndarray:
    out = []
    for s in model.x:
        lo, hi = model.limits.get(str(s), (-np.pi, np.pi))
        out.append(rng.uniform(max(lo, -np.pi), min(hi, np.pi)))
    return np.array(out)


def check_against_pinocchio(model, path, tip, base=None, trials=5, seed=0):
    rng = np.random.default_rng(seed)
    fk = numeric_fk(model)
    for _ in range(trials):
        x = random_joints(model, rng)
        p, R = fk(np.zeros(model.n), x)
        T = pin_fk(path, tip, dict(zip(map(str, model.x), x, strict=True)), base)
        np.testing.assert_allclose(p, T[:3, 3], rtol=0, atol=1e-10)
        np.testing.assert_allclose(R, T[:3, :3], rtol=0, atol=1e-10)


def test_synthetic_chain_matches_pinocchio(tmp_path: Path) -> None:
    """Prismatic, fixed and continuous joints, rpy origins and non-unit axes."""
    path = write(tmp_path, SYNTHETIC)
    model = from_urdf(path, tip="tool", platform=None, arm="static")
    assert [str(s) for s in model.x] == ["j1", "slide", "spin"]
    assert model.limits == {"j1": (-1.5, 1.5), "slide": (0.0, 0.4)}
    assert model.n == 0 and model.r == 12
    check_against_pinocchio(model, path, "tool", trials=8)


def test_synthetic_subchain_from_a_base_link(tmp_path: Path) -> None:
    path = write(tmp_path, SYNTHETIC)
    model = from_urdf(path, tip="tool", base_link="l2", platform=None, arm="static")
    assert [str(s) for s in model.x] == ["spin"]
    check_against_pinocchio(model, path, "tool", base="l2")


@pytest.mark.parametrize(("relative", "tip", "base", "p"), [
    ("tiago_description/robots/tiago.urdf", "arm_tool_link", "base_footprint", 8),
    ("ur_description/urdf/ur5_robot.urdf", "ee_link", "base_link", 6),
    ("panda_description/urdf/panda.urdf", "panda_link8", None, 7),
])
def test_shipped_arms_match_pinocchio(relative: str, tip: str, base: str | None,
                                      p: int) -> None:
    path = example_robot_data(relative)
    model = from_urdf(path, tip=tip, base_link=base, platform=None, arm="static")
    assert model.p == p
    check_against_pinocchio(model, path, tip, base=base)


def test_tiago_on_its_base_composes_the_platform_pose() -> None:
    """k(q, x) = Trans(x, y, 0) Rz(theta) T_arm(x) with T_arm from Pinocchio."""
    model = ek.models.get("tiago", arm="static")
    path = example_robot_data("tiago_description/robots/tiago.urdf")
    fk = numeric_fk(model)
    rng = np.random.default_rng(3)
    for _ in range(3):
        q = rng.uniform(-2, 2, 3)
        x = random_joints(model, rng)
        p, R = fk(q, x)
        T = pin_fk(path, "arm_tool_link", dict(zip(map(str, model.x), x, strict=True)))
        c, s = np.cos(q[2]), np.sin(q[2])
        B = np.array([[c, -s, 0, q[0]], [s, c, 0, q[1]], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        W = B @ T
        np.testing.assert_allclose(p, W[:3, 3], atol=1e-10)
        np.testing.assert_allclose(R, W[:3, :3], atol=1e-10)


def test_mount_as_matrix_and_as_xyz_rpy(tmp_path: Path) -> None:
    path = write(tmp_path, SYNTHETIC)
    xyz, rpy = (0.3, -0.1, 0.5), (0.1, 0.2, -0.3)
    a = from_urdf(path, tip="tool", mount=(xyz, rpy))
    from endoik.models.spatial import rpy_matrix, transform

    b = from_urdf(path, tip="tool", mount=transform(rpy_matrix(rpy), xyz))
    fa, fb = numeric_fk(a), numeric_fk(b)
    q, x = np.array([0.2, -0.4, 0.9]), np.array([0.3, 0.1, -0.5])
    np.testing.assert_allclose(fa(q, x)[0], fb(q, x)[0], atol=1e-14)
    T = pin_fk(path, "tool", {"j1": 0.3, "slide": 0.1, "spin": -0.5})
    c, s = np.cos(0.9), np.sin(0.9)
    B = np.array([[c, -s, 0, 0.2], [s, c, 0, -0.4], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    W = B @ transform(rpy_matrix(rpy), xyz) @ T
    np.testing.assert_allclose(fa(q, x)[0], W[:3, 3], atol=1e-10)
    np.testing.assert_allclose(fa(q, x)[1], W[:3, :3], atol=1e-10)


def test_points_run_from_platform_to_tip(tmp_path: Path) -> None:
    model = from_urdf(write(tmp_path, SYNTHETIC), tip="tool")
    assert list(model.points)[:2] == ["platform", "mount"]
    assert list(model.points)[-1] == "tool"
    tip = sp.lambdify([*model.q, *model.x], model.points["tool"])(0.1, 0.2, 0.3, 0.4, 0.1, 0.2)
    y = sp.lambdify([*model.q, *model.x], model.k[:3, 0])(0.1, 0.2, 0.3, 0.4, 0.1, 0.2)
    np.testing.assert_allclose(np.ravel(tip), np.ravel(y))


# --- refusals ---------------------------------------------------------------------------------

def test_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ek.ModelError, match=r"nope\.urdf' does not exist"):
        from_urdf(tmp_path / "nope.urdf", tip="tool")


@pytest.mark.parametrize("text", ["<robot name='a'><link name='a'/", "not xml at all", ""])
def test_broken_file_is_named(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, text, "broken.urdf")
    with pytest.raises(ek.ModelError, match=r"broken\.urdf'.*(cannot be read|not well-formed)"):
        from_urdf(path, tip="a")


def test_unknown_tip_and_base_are_named(tmp_path: Path) -> None:
    path = write(tmp_path, SYNTHETIC)
    with pytest.raises(ek.ModelError, match=r"robot\.urdf': tip 'tol' is not a link; did you "
                                            r"mean 'tool'"):
        from_urdf(path, tip="tol")
    with pytest.raises(ek.ModelError, match=r"base_link 'bse' is not a link"):
        from_urdf(path, tip="tool", base_link="bse")


def test_disconnected_links_are_refused(tmp_path: Path) -> None:
    path = write(tmp_path, SYNTHETIC)
    with pytest.raises(ek.ModelError, match=r"tip 'tool' is not connected to base_link "
                                            r"'other'.*root 'base'"):
        load_chain(path, tip="tool", base_link="other")


def test_mimic_and_other_joint_types_are_refused(tmp_path: Path) -> None:
    mimic = SYNTHETIC.replace('<axis xyz="0.3 -0.4 1.2"/>',
                              '<axis xyz="0.3 -0.4 1.2"/><mimic joint="j1" multiplier="2"/>')
    with pytest.raises(ek.ModelError, match=r"joint 'spin' \(above link 'l4'\) mimics joint "
                                            r"'j1'; mimic joints are not supported"):
        from_urdf(write(tmp_path, mimic), tip="tool")
    floating = SYNTHETIC.replace('name="weld" type="fixed"', 'name="weld" type="floating"')
    with pytest.raises(ek.ModelError, match=r"joint 'weld' .* has type 'floating'; supported "
                                            r"types are revolute, continuous, prismatic, fixed"):
        from_urdf(write(tmp_path, floating, "f.urdf"), tip="tool")


def test_zero_axis_is_refused(tmp_path: Path) -> None:
    text = SYNTHETIC.replace('<axis xyz="0 0 2"/>', '<axis xyz="0 0 0"/>')
    with pytest.raises(ek.ModelError, match=r"joint 'j1' has axis \[0.0, 0.0, 0.0\]"):
        from_urdf(write(tmp_path, text), tip="tool")


def test_bad_arguments_are_refused(tmp_path: Path) -> None:
    path = write(tmp_path, SYNTHETIC)
    with pytest.raises(ek.InvalidTypeError, match="tip"):
        from_urdf(path, tip=3)
    with pytest.raises(ek.InvalidTypeError, match="path"):
        from_urdf(42, tip="tool")
    with pytest.raises(ek.ChoiceError, match="arm"):
        from_urdf(path, tip="tool", arm="wiggly")
    with pytest.raises(ek.InvalidInputError, match=r"platform: .*'chained-form' has no pose"):
        from_urdf(path, tip="tool", platform="chained-form")
    with pytest.raises(ek.InvalidInputError, match=r"platform: expected a platform Model"):
        from_urdf(path, tip="tool", platform=ek.models.get("unicycle-2r"))
    with pytest.raises(ek.InvalidInputError, match=r"mount: expected a 4x4"):
        from_urdf(path, tip="tool", mount=(1, 2))
    scaled = np.eye(4)
    scaled[:3, :3] *= 2.0
    with pytest.raises(ek.InvalidInputError, match=r"mount: expected an orthonormal"):
        from_urdf(path, tip="tool", mount=scaled)
    with pytest.raises(ek.ChoiceError, match="task"):
        from_urdf(path, tip="tool", task="wrench")


@pytest.mark.slow
def test_a_urdf_is_read_without_importing_trimesh_and_trimesh_works_when_used(tmp_path):
    """yourdfpy is imported with trimesh deferred: reading a chain imports neither trimesh's
    ``__init__`` nor SciPy's ``spatial``, the chain equals the one read with trimesh imported,
    and yourdfpy's own use of trimesh afterwards (its scene graph) gets the real package."""
    import json
    import subprocess
    import sys

    urdf = tmp_path / "synthetic.urdf"
    urdf.write_text(SYNTHETIC)
    script = f"""
import json, sys
from endoik.models.urdf import load_chain
chain = load_chain({str(urdf)!r}, tip="tool", base_link="base")
out = {{"trimesh": "trimesh.base" in sys.modules, "spatial": "scipy.spatial" in sys.modules,
       "xyz": [list(map(float, j.axis)) for j in chain.joints]}}
import yourdfpy
scene = yourdfpy.URDF.load({str(urdf)!r}).scene
import trimesh
out["scene"] = isinstance(scene, trimesh.Scene)
out["rebound"] = yourdfpy.urdf.trimesh is sys.modules["trimesh"]
out["children"] = trimesh.typed is sys.modules["trimesh.typed"]
print(json.dumps(out))
"""
    env = {**__import__("os").environ, "ENDOIK_CACHE_DIR": str(tmp_path / "cache")}
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                          env=env, check=True)
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["trimesh"] is False and out["spatial"] is False
    here = load_chain(str(urdf), tip="tool", base_link="base")
    assert out["xyz"] == [list(map(float, j.axis)) for j in here.joints]
    assert out["scene"] is True and out["rebound"] is True and out["children"] is True
