"""A chain's model on a catalogue platform and a basis recalled from the kernel cache's records:
the same numbers, names and kernel key as built the usual way, expressions built when read."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import endoik as ek
from endoik.kernels import cache, codegen
from endoik.models import from_dh
from endoik.models.recorded import RecordedMount, same_model
from endoik.problem.basis_record import Printed


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """An empty kernel cache folder of this test's own (records only: nothing compiles)."""
    monkeypatch.setenv("ENDOIK_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _arm(lengths, names=None, arm="driven", platform="unicycle", mount=None):
    rows = [{"a": a, "alpha": np.pi / 2, "d": 0.05, "theta": 0.0,
             "name": None if names is None else names[i], "limits": (-2.0, 2.0 + i),
             "velocity": 1.5 + i} for i, a in enumerate(lengths)]
    return from_dh(rows, platform=platform, arm=arm, mount=mount, name="arm")


@pytest.mark.parametrize(("arm", "platform"), [("driven", "unicycle"), ("static", "unicycle"),
                                               ("driven", "kinematic-car"), ("static", None)])
def test_a_record_serves_another_chain_of_the_same_sizes(own_cache, arm, platform):
    first = _arm([0.3, 0.2, 0.1], arm=arm, platform=platform)
    assert type(first) is ek.Model  # built the usual way, then recorded
    other = _arm([0.5, 0.4, 0.25], names=["hip", "knee", "ankle"], arm=arm,
                 platform=platform, mount=((0.1, 0.0, 0.3), (0.0, 0.0, 0.2)))
    assert isinstance(other, RecordedMount)
    assert "G" not in vars(other) and "q" not in vars(other)
    with pytest.MonkeyPatch.context() as mp:  # the same chain, built the usual way
        mp.setenv("ENDOIK_CACHE_DIR", str(own_cache.parent / "elsewhere"))
        usual = _arm([0.5, 0.4, 0.25], names=["hip", "knee", "ankle"], arm=arm,
                     platform=platform, mount=((0.1, 0.0, 0.3), (0.0, 0.0, 0.2)))
    assert type(usual) is ek.Model
    assert same_model(other, usual)
    assert codegen.index_key(other, None) == codegen.index_key(usual, None)
    assert other.names == usual.names and (other.n, other.m, other.p, other.r) == (
        usual.n, usual.m, usual.p, usual.r)
    assert np.array_equal(other.param_values, usual.param_values)
    assert other.robot == usual.robot and other.limits == usual.limits
    assert repr(other) == repr(usual)
    q = np.linspace(0.1, 0.9, other.n)
    x = np.linspace(-0.3, 0.3, other.p)
    # reading an expression builds the model: the same symbols and expressions
    assert other.G == usual.G and other.q == usual.q and other.u == usual.u
    assert other.k == usual.k
    assert "G" in vars(other)
    assert np.array_equal(other.points_at(q, x), usual.points_at(q, x))
    assert other.structure_digest == usual.structure_digest
    assert other.kinematics.platform is other.built().kinematics.platform


def test_a_recalled_model_pickles_as_the_model_and_takes_new_parameters(own_cache):
    assert type(_arm([0.3, 0.2], platform="kinematic-car")) is ek.Model
    other = _arm([0.4, 0.1], platform="kinematic-car")
    assert isinstance(other, RecordedMount)
    back = pickle.loads(pickle.dumps(other))
    assert type(back) is ek.Model and same_model(back, other)
    moved = other.with_params(L=2.0)
    assert type(moved) is ek.Model and moved.named_params == {"L": 2.0}


def test_a_record_that_does_not_match_the_model_is_refused_when_read(own_cache):
    _arm([0.3, 0.2])
    (stem,) = [p.stem for p in own_cache.glob("endoik_mount_*.sig")]
    data = cache.read_record(stem)
    data["part"]["digest"] = "0" * 64
    assert cache.write_record(stem, data)
    other = _arm([0.4, 0.1])
    assert isinstance(other, RecordedMount) and other.structure_digest == "0" * 64
    with pytest.raises(ek.ModelError, match="does not match"):
        _ = other.G
    with pytest.raises(ek.ModelError, match="does not match"):  # through its kinematics too
        _ = _arm([0.4, 0.1]).kinematics.pose
    data["part"]["q"] = 7
    assert cache.write_record(stem, data)
    assert type(_arm([0.4, 0.1])) is ek.Model  # a record not well formed: built as usual


def test_a_recalled_model_refuses_what_the_usual_build_refuses(own_cache):
    _arm([0.3, 0.2])
    with pytest.raises(ek.ModelError, match="symbols of the platform"):
        _arm([0.3, 0.2], names=["px", "b"])
    with pytest.raises(ek.ChoiceError, match="platform_velocity"):
        from_dh([(0.3, 0.0, 0.0, 0.0), (0.2, 0.0, 0.0, 0.0)], platform_velocity={"z": 1.0})


# horizons whose coefficients SymPy turns into binary fractions' Rationals: their texts are
# not written out (basis_record.printed), the basis is built by SymPy and recorded
@pytest.mark.parametrize("make", [lambda: ek.Basis.fourier(2, T=4.0),
                                  lambda: ek.Basis.legendre(3, T=2.0),
                                  lambda: ek.Basis.at_rest(3, T=8.0, smooth=True)])
def test_a_recalled_basis_evaluates_as_the_basis_built_the_usual_way(own_cache, make):
    usual = make()
    assert not isinstance(usual._numeric, Printed)
    again = make()
    assert isinstance(again._numeric, Printed)
    assert (again.kind, again.size, again.order, again.T) == (usual.kind, usual.size,
                                                              usual.order, usual.T)
    ts = np.linspace(0.0, usual.T, 301)
    assert np.array_equal(again.values(ts), usual.values(ts))
    assert np.array_equal(again.gram(2), usual.gram(2))
    assert again.function_texts == usual.function_texts
    assert tuple(again.functions) == tuple(usual.functions)  # built now
    assert np.array_equal(again.derivatives(ts), usual.derivatives(ts))
    assert pickle.loads(pickle.dumps(again)).function_texts == usual.function_texts
