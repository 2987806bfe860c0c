"""The small solve's Python layer: a result whose history, details and message are written when
read is the result the constructor makes (fields, equality, repr, JSON, pickle); the default
options' memo tells keywords of equal value and different type apart; compile seconds are
counted across solves by one listener; and the fast checks of a plain problem's target and
start refuse what the full checks refuse."""

from __future__ import annotations

import copy
import dataclasses
import json
import pickle

import numpy as np
import pytest

import endoik as ek
from endoik.errors import InvalidInputError
from endoik.kernels import adapter as _adapter
from endoik.models import planar_arm
from endoik.solver import options as _options

_ARM = {"kappa": 0.5, "h": 1.0, "tol": 1e-10, "max_iter": 1000}


@pytest.fixture(scope="module")
def arm() -> ek.Problem:
    return ek.Problem(planar_arm([1, 1, 1]))


def _made(res: ek.SolveResult) -> ek.SolveResult:
    """The same result through the constructor, every field read."""
    return ek.SolveResult(**{f.name: getattr(res, f.name) for f in dataclasses.fields(res)})


def _closed_form(x: np.ndarray) -> np.ndarray:
    s = np.cumsum(x)
    return np.array([np.cos(s).sum(), np.sin(s).sum()])


def test_a_deferred_result_reads_as_the_constructed_one(arm: ek.Problem) -> None:
    res = ek.solve(arm, np.array([1.2, 0.9]), np.full(3, 0.1), **_ARM)
    assert res.converged and "message" not in vars(res) and "error_norms" not in vars(res)
    made = _made(res)
    assert res.error_norms.shape == (res.iterations + 1,)
    assert res.error_norms[0] == pytest.approx(np.linalg.norm(_closed_form(np.full(3, 0.1))
                                                              - [1.2, 0.9]), rel=1e-12)
    assert res.error_norms[-1] == res.final_error <= 1e-10
    np.testing.assert_allclose(_closed_form(res.c), [1.2, 0.9], rtol=0, atol=1e-10)
    assert res == made and repr(res) == repr(made) and str(res) == str(made)
    assert res.details == made.details and set(res.details) >= {"div_bound", "h_final",
                                                                "stationarity"}
    assert res.to_dict() == made.to_dict()
    json.dumps(res.to_dict())


def test_a_deferred_result_pickles_and_copies_as_plain_fields(arm: ek.Problem) -> None:
    res = ek.solve(arm, np.array([0.4, -1.1]), **_ARM)
    state = res.__getstate__()
    assert "_lazy" not in state
    assert {"message", "error_norms", "details"} <= set(state)
    for other in (pickle.loads(pickle.dumps(res)), copy.copy(res), copy.deepcopy(res)):
        assert other.message == res.message and other.status == res.status
        assert other.details == res.details and other.compile_s == res.compile_s
        assert other.to_dict() == res.to_dict()
        for key in ("c", "c0", "target", "error", "error_norms"):
            np.testing.assert_array_equal(getattr(other, key), getattr(res, key))


def test_a_history_read_late_is_the_loops_own(arm: ek.Problem) -> None:
    """Each result keeps its own buffers: solves after it leave its history as it was."""
    first = ek.solve(arm, np.array([1.0, 1.0]), **_ARM)
    later = [ek.solve(arm, np.array([-1.0, 0.5 * k]), **_ARM) for k in range(3)]
    again = ek.solve(arm, np.array([1.0, 1.0]), **_ARM)
    np.testing.assert_array_equal(first.error_norms, again.error_norms)
    assert first.message == again.message
    assert all(r.error_norms is not first.error_norms for r in later)


def test_the_memo_tells_equal_keywords_of_other_types_apart() -> None:
    floats = _options.options_of("endoik.solve", None, {"kappa": 0.5, "max_iter": 40})
    assert _options.options_of("endoik.solve", None, {"kappa": 0.5, "max_iter": 40}) is floats
    with pytest.raises(InvalidInputError, match="max_iter"):
        _options.options_of("endoik.solve", None, {"kappa": 0.5, "max_iter": 40.0})
    with pytest.raises(InvalidInputError, match="max_iter"):  # refused again, not remembered
        _options.options_of("endoik.solve", None, {"kappa": 0.5, "max_iter": 40.0})
    with pytest.raises(TypeError, match="record"):  # a keyword of solve_many only
        _options.options_of("endoik.solve", None, {"record": True})
    many = _options.options_of("endoik.solve_many", None, {"record": True})
    assert many.record is True
    unhashable = _options.options_of("endoik.solve", None, {"objective": None, "kappa": 0.5})
    assert unhashable.settings.inverse == floats.settings.inverse


def test_compile_seconds_come_from_one_listener_installed_once() -> None:
    from numba.core import event

    _adapter.compile_seconds()
    listeners = len(event._registered["numba:compile"])
    before = _adapter.compile_seconds()
    with _adapter.compile_timer() as span:
        pr = ek.Problem(planar_arm([1, 1, 1]))
        ek.solve(pr, [1.0, 1.0], **_ARM)
    assert len(event._registered["numba:compile"]) == listeners
    assert span.seconds == _adapter.compile_seconds() - before >= 0.0


@pytest.mark.parametrize(("target", "c0", "name"), [
    (np.array([np.nan, 1.0]), None, "target"),
    (np.array([1.0, 1.0, 1.0]), None, "target"),
    (np.array([1.0, 1.0]), np.array([0.1, np.inf, 0.1]), "c0"),
    (np.array([1.0, 1.0]), np.array([0.1, 0.1]), "c0"),
    (np.array([1, 1]), np.array([0.1, 0.1, 0.1])[::-1], None),
])
def test_the_fast_checks_refuse_what_the_full_checks_refuse(
        arm: ek.Problem, target: np.ndarray, c0: np.ndarray | None, name: str | None) -> None:
    if name is None:  # integers and a reversed view: converted by the full checks, solved
        res = ek.solve(arm, target, c0, **_ARM)
        assert res.converged and res.target.dtype == np.float64
        return
    with pytest.raises(InvalidInputError, match=name):
        ek.solve(arm, target, c0, **_ARM)
