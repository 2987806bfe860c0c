"""A mounted chain held as numbers (Model.kinematics): its layout, digest and refusals, with
no kernel compiled."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from urdfs import TWO_LINKS

import endoik as ek
from endoik.errors import ChoiceError, InvalidInputError, ModelError
from endoik.models import from_dh, from_urdf
from endoik.models.kinematics import end_selection
from endoik.problem.tasks import Task

TABLE = [(0.3, np.pi / 2, 0.1, 0.0), (0.25, 0.0, 0.0, 0.2, "prismatic"), (0.2, 0.0, 0.0, 0.0)]


def test_numbers_follow_the_parameters_in_their_layout() -> None:
    """16 numbers before the joints and 16 per joint, after the platform's parameters: the
    count, the mount's translation, mount x first constant, then kind, axis, constant."""
    model = from_dh(TABLE, platform="kinematic-car", arm="static",
                    mount=((0.5, 0.0, 0.6), (0.0, 0.0, 0.3)))
    kin = model.kinematics
    nums = kin.numbers
    assert nums.shape == (16 + 16 * 3,)
    assert nums[0] == 3
    np.testing.assert_allclose(nums[1:4], [0.5, 0.0, 0.6])
    np.testing.assert_allclose(nums[4:16], (kin.mount @ kin.chain.constants[0])[:3].ravel())
    assert [nums[16 + 16 * j] for j in range(3)] == [0.0, 1.0, 0.0]  # revolute, prismatic
    np.testing.assert_allclose(nums[17:20], [0.0, 0.0, 1.0])
    platform = ek.models.get("kinematic-car")
    assert len(model.param_values) == len(platform.params) + nums.size
    np.testing.assert_array_equal(model.param_values[len(platform.params):], nums)


def test_the_digest_holds_the_sizes_not_the_numbers() -> None:
    """A moved mount, other lengths and (static joints) another count keep the digest; the
    arm's mode, the task and the driven joints' count change it."""
    a = from_dh(TABLE, arm="static")
    moved = from_dh([(0.5, 0.1, 0.0, 0.0)] * 5, arm="static", mount=((0.1, 0.2, 0.3), (0, 0, 1)))
    assert a.structure_digest == moved.structure_digest
    assert a.structure_digest != from_dh(TABLE, arm="driven").structure_digest
    assert a.structure_digest != from_dh(TABLE, arm="static", task="position").structure_digest
    assert from_dh(TABLE, arm="driven").structure_digest != \
        from_dh(TABLE[:2], arm="driven").structure_digest
    assert a.with_params().kinematics is a.kinematics
    assert a.with_params().structure_digest == a.structure_digest


def test_symbolic_output_is_built_only_when_read() -> None:
    model = from_urdf_two()
    assert "k" not in vars(model) and "points" not in vars(model)
    assert model.r == 12
    k = model.k
    assert isinstance(k, sp.Matrix) and k.shape == (12, 1)
    symbolic = from_urdf_two(kinematics="symbolic")
    assert list(model.points) == list(symbolic.points)
    assert sp.simplify(model.k - symbolic.k) == sp.zeros(12, 1)


def from_urdf_two(**kw: object) -> ek.Model:
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "two.urdf"
        path.write_text(TWO_LINKS)
        return from_urdf(path, tip="tool", **kw)  # type: ignore[arg-type]


def test_end_selection_lays_out_the_raw_outputs() -> None:
    assert end_selection(Task.of("pose")) == tuple(range(12))
    assert end_selection(Task.of("position")) == (0, 1, 2)
    assert end_selection(Task.of("position+yaw")) == (0, 1, 3, 6)
    with pytest.raises(InvalidInputError, match="task"):
        end_selection(Task.planar())


def test_refusals_name_the_parameter() -> None:
    with pytest.raises(ChoiceError, match="kinematics"):
        from_dh(TABLE, kinematics="numeric")
    chain = from_dh(TABLE, arm="static")
    with pytest.raises(ModelError, match="k, points"):
        ek.Model(chain.q, chain.u, chain.x, chain.G, sp.Matrix([1]), kinematics=chain.kinematics)
    with pytest.raises(ModelError, match="kinematics"):
        ek.Model(chain.q, chain.u, chain.x, chain.G, None, kinematics=object())
