"""One options object: ``Options`` holds every setting once, validated when made, and a solve
given ``options=`` equals the solve given the same keywords, bit for bit."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import endoik as ek
from endoik.solver.options import UnknownSettingError


def test_options_are_validated_when_made() -> None:
    with pytest.raises(ek.InvalidInputError, match="tol: expected"):
        ek.Options(tol=-1.0)
    with pytest.raises(ek.InvalidInputError, match="kappa: expected 0 or None"):
        ek.Options(inverse="pinv", kappa=0.5)
    with pytest.raises(ek.ChoiceError, match="method"):
        ek.Options(method="euler")
    with pytest.raises(ek.InvalidTypeError, match="record"):
        ek.Options(record=1)
    assert ek.Options(kappa=0.5, h=0.1).settings.step == ek.FixedStep(0.1)


def test_options_and_keywords_solve_alike(chained: ek.Problem) -> None:
    target = np.array([2.0, 3.0, 4.0])
    by_keywords = ek.solve(chained, target, kappa=0.5, h=0.1, tol=1e-8)
    by_options = ek.solve(chained, target, options=ek.Options(kappa=0.5, h=0.1, tol=1e-8))
    mixed = ek.solve(chained, target, options=ek.Options(kappa=0.5, h=0.1), tol=1e-8)
    for res in (by_options, mixed):
        assert res.status == by_keywords.status and res.iterations == by_keywords.iterations
        np.testing.assert_array_equal(res.c, by_keywords.c)
        assert res.message == by_keywords.message


def test_an_unknown_keyword_names_itself(chained: ek.Problem) -> None:
    with pytest.raises(UnknownSettingError, match="unexpected keyword argument 'kapa'") as info:
        ek.solve(chained, (1, 1, 1), kapa=0.5)
    assert isinstance(info.value, TypeError) and isinstance(info.value, ek.InvalidInputError)
    assert info.value.parameter == "kapa"
    again = pickle.loads(pickle.dumps(info.value))
    assert str(again) == str(info.value)
    with pytest.raises(ek.InvalidTypeError, match="options"):
        ek.solve(chained, (1, 1, 1), options={"kappa": 0.5})
    with pytest.raises(ek.InvalidInputError, match="time_limit"):
        ek.solve_many(chained, [[1.0, 1.0, 1.0]], options=ek.Options(time_limit=1.0))


def test_batch_statuses_are_members(chained: ek.Problem) -> None:
    batch = ek.solve_many(chained, np.array([[1.0, 1.0, 1.0], [2.0, 3.0, 4.0]]))
    assert batch.status.dtype == object
    assert all(isinstance(s, ek.Status) for s in batch.status)
    assert list(batch.status == "converged") == [True, True]
    assert batch.summary()["status_counts"] == {"converged": 2}


def test_a_constrained_solve_returns_an_exported_type(chained: ek.Problem) -> None:
    res = ek.solve(chained, (1.0, 1.0, 1.0), objective=ek.MinNorm())
    assert isinstance(res, ek.ConstrainedResult) and isinstance(res, ek.SolveResult)
