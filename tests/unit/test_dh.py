"""Arms from DH tables: the textbook matrices, Pinocchio, a closed form, and the refusals."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from urdfs import DH_TABLE as TABLE

import endoik as ek
from endoik.models import from_dh

pin = pytest.importorskip("pinocchio")


def Rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def Rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def Tr(x=0.0, z=0.0):
    T = np.eye(4)
    T[0, 3], T[2, 3] = x, z
    return T


def textbook(table, q, convention):
    """Product of the DH matrices with the joint variables added to theta or d."""
    T = np.eye(4)
    for (a, alpha, d, theta, kind), qi in zip(table, q, strict=True):
        th = theta + qi if kind == "revolute" else theta
        dd = d + qi if kind == "prismatic" else d
        if convention == "standard":
            T = T @ Rz(th) @ Tr(z=dd) @ Tr(x=a) @ Rx(alpha)
        else:
            T = T @ Rx(alpha) @ Tr(x=a) @ Rz(th) @ Tr(z=dd)
    return T


def pinocchio_standard(table, q):
    """The standard-DH arm built joint by joint in Pinocchio: joint i about/along z at the
    previous row's matrix, the tool frame at the last row's matrix."""
    model = pin.Model()
    parent = 0
    place = pin.SE3.Identity()
    for i, (a, alpha, d, theta, kind) in enumerate(table):
        joint = pin.JointModelRZ() if kind == "revolute" else pin.JointModelPZ()
        parent = model.addJoint(parent, joint, place, f"q{i + 1}")
        place = pin.SE3(Rz(theta) @ Tr(z=d) @ Tr(x=a) @ Rx(alpha))
    fid = model.addFrame(pin.Frame("tool", parent, place, pin.FrameType.OP_FRAME))
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.asarray(q, dtype=float))
    return data.oMf[fid].homogeneous


def fk(model):
    f = sp.lambdify([*model.q, *model.x], list(model.k), "numpy")
    return lambda x: np.array(f(*x), dtype=float)


@pytest.mark.parametrize("convention", ["standard", "modified"])
def test_dh_matches_the_textbook_matrices(convention: str) -> None:
    model = from_dh(TABLE, convention=convention, platform=None, arm="static")
    assert [str(s) for s in model.x] == [f"q{i}" for i in range(1, 7)]
    f = fk(model)
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(-2, 2, 6)
        y = f(q)
        T = textbook(TABLE, q, convention)
        np.testing.assert_allclose(y[:3], T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(y[3:].reshape(3, 3), T[:3, :3], atol=1e-12)


def test_standard_dh_matches_pinocchio() -> None:
    f = fk(from_dh(TABLE, platform=None, arm="static"))
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = rng.uniform(-2, 2, 6)
        y = f(q)
        T = pinocchio_standard(TABLE, q)
        np.testing.assert_allclose(y[:3], T[:3, 3], atol=1e-10)
        np.testing.assert_allclose(y[3:].reshape(3, 3), T[:3, :3], atol=1e-10)


def test_planar_2r_closed_form() -> None:
    model = from_dh([(1.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0, 0.0)], platform=None, arm="static",
                    task="position")
    q = (0.4, -1.1)
    np.testing.assert_allclose(
        fk(model)(q), [np.cos(0.4) + 0.5 * np.cos(-0.7), np.sin(0.4) + 0.5 * np.sin(-0.7), 0.0],
        atol=1e-14)


def test_mapping_rows_name_and_limit_joints() -> None:
    model = from_dh([{"a": 0.3, "name": "shoulder", "limits": (-1, 1)},
                     {"d": 0.2, "kind": "prismatic", "name": "slide"}], platform="unicycle",
                    arm="static")
    assert [str(s) for s in model.x] == ["shoulder", "slide"]
    assert model.limits == {"shoulder": (-1.0, 1.0)}
    assert (model.n, model.m, model.r) == (3, 2, 12)


def test_bad_tables_are_refused() -> None:
    with pytest.raises(ek.ChoiceError, match="convention"):
        from_dh(TABLE, convention="craig")
    with pytest.raises(ek.InvalidTypeError, match="table"):
        from_dh([], platform=None)
    with pytest.raises(ek.InvalidTypeError, match=r"table\[1\]"):
        from_dh([(0, 0, 0, 0), (0, 0, 0)], platform=None)
    with pytest.raises(ek.InvalidInputError, match=r"table\[0\]: expected finite"):
        from_dh([(np.inf, 0, 0, 0)], platform=None)
    with pytest.raises(ek.ChoiceError, match=r"table\[0\] kind"):
        from_dh([(0, 0, 0, 0, "spherical")], platform=None)
    with pytest.raises(ek.InvalidInputError, match=r"unknown: offset"):
        from_dh([{"a": 1, "offset": 2}], platform=None)
    with pytest.raises(ek.InvalidInputError, match="distinct joint names"):
        from_dh([{"name": "j"}, {"name": "j"}], platform=None)
