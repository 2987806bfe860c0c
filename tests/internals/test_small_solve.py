"""The small solve's Python layer: a result whose history, details and message are written when
read is the result the constructor makes (fields, equality, repr, JSON, pickle); the default
options' memo tells keywords of equal value and different type apart; compile seconds are
counted across solves by one listener; the fast checks of a plain problem's target and
start refuse what the full checks refuse; and a stationary arm's solve seen before (the
problem's own record, the last keywords' options, the loop run on new buffers) returns the
general path's result, whatever the status, and raises its exceptions."""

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
from endoik.solver import calls as _calls
from endoik.solver import options as _options

_ARM = {"kappa": 0.5, "h": 1.0, "tol": 1e-10, "max_iter": 1000}
_RUN_LOOP = _adapter.Engine.run_loop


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


def _record(res: ek.SolveResult) -> dict:
    """Everything a result says but its times."""
    out = res.to_dict()
    del out["time_s"], out["compile_s"]
    return {**out, "repr": repr(res), "str": str(res), "state": sorted(res.__getstate__())}


@pytest.mark.parametrize(("target", "settings", "status"), [
    ([1.2, 0.9], _ARM, "converged"),
    ([1.2, 0.9], {"kappa": 0.5, "h": 1.0, "max_iter": 3}, "max_iter"),
    ([3.6, 0.2], _ARM, "stalled"),  # out of reach
    ([1.2, 0.9], {"kappa": 0.5, "h": 50.0, "max_iter": 200}, "max_iter"),  # too long a step
    ([0.4, -1.1], {"kappa": 0.5, "h": 1.0, "div_bound": 1e-3}, "diverged"),
])
def test_the_quick_path_returns_the_general_paths_result(
        arm: ek.Problem, monkeypatch: pytest.MonkeyPatch, target: list[float],
        settings: dict, status: str) -> None:
    """A stationary arm's solve seen before runs the loop from the problem's own record
    (Engine.run_loop); with ``options=`` it takes the general path: the same result."""
    y, c0 = np.array(target), np.full(3, 0.1)
    ek.solve(arm, y, c0, **settings)  # the record and the memo are made
    runs = []
    monkeypatch.setattr(_adapter.Engine, "run_loop", lambda self, *a: runs.append(a) or
                        _RUN_LOOP(self, *a))
    quick = ek.solve(arm, y, c0, **settings)
    general = ek.solve(arm, y, c0, options=ek.Options(**settings))
    assert len(runs) == 1  # the quick path ran once, the general one did not use it
    assert "status" not in vars(quick) and "message" not in vars(quick)  # written when read
    assert _record(quick) == _record(general)
    np.testing.assert_array_equal(quick.error_norms, general.error_norms)
    assert quick.status == general.status == status
    assert quick.iterations == general.iterations
    assert quick.compile_s == 0.0 and quick.discretisation_error == 0.0


def test_a_new_problem_and_a_copy_solve_without_the_record(arm: ek.Problem) -> None:
    """The problem's record is its own: not pickled or copied, made again where needed."""
    y = np.array([0.3, 1.7])
    first = ek.solve(arm, y, **_ARM)
    assert arm._small is not None and "_small" not in arm.__getstate__()
    for other in (copy.copy(arm), pickle.loads(pickle.dumps(arm)),
                  ek.Problem(planar_arm([1, 1, 1]))):
        assert other._small is None
        assert _record(ek.solve(other, y, **_ARM)) == _record(first)
        assert other._small is not None and other._small[0] is not arm._small[0]


@pytest.mark.parametrize(("target", "c0", "name"), [
    (np.array([np.nan, 1.0]), None, "target"),
    (np.array([1.0, 1.0, 1.0]), None, "target"),
    (np.array([[1.0, 1.0]]), None, "target"),
    (np.array([1.0, 1.0], dtype=np.float32), np.full(3, np.inf), "c0"),
    (np.array([1.0, 1.0]), np.array([0.1, np.inf, 0.1]), "c0"),
    (np.array([1.0, 1.0]), np.array([0.1, 0.1]), "c0"),
    (np.array([1.0, 1.0]), "0.1", "c0"),
])
def test_a_warm_solve_refuses_what_a_first_solve_refuses(
        target: np.ndarray, c0: object, name: str) -> None:
    """The same exception, with the same message, on a fresh problem (the full checks) and
    on one solved before (the quick path's checks, the loop's finiteness codes)."""
    messages = []
    for warm in (False, True):
        pr = ek.Problem(planar_arm([1, 1, 1]))
        if warm:
            ek.solve(pr, np.array([1.0, 1.0]), np.full(3, 0.1), **_ARM)
        with pytest.raises(InvalidInputError, match=name) as info:
            ek.solve(pr, target, c0, **_ARM)
        messages.append((type(info.value), str(info.value)))
    assert messages[0] == messages[1]


def test_the_last_keywords_are_told_apart_by_type_and_value() -> None:
    first = _calls.prepared_of("endoik.solve", {"kappa": 0.5, "max_iter": 40})
    assert _calls.prepared_of("endoik.solve", {"kappa": 0.5, "max_iter": 40}) is first
    assert _calls.prepared_of("endoik.solve", {"max_iter": 40, "kappa": 0.5}).st == first.st
    with pytest.raises(InvalidInputError, match="max_iter"):
        _calls.prepared_of("endoik.solve", {"kappa": 0.5, "max_iter": 40.0})
    assert _calls.prepared_of("endoik.solve", {"kappa": 0.5, "max_iter": 40}) is first
    with pytest.raises(InvalidInputError, match="max_iter"):
        _calls.prepared_of("endoik.solve", {"kappa": 0.5, "max_iter": True})
    with pytest.raises(InvalidInputError, match="kappa"):  # compared, then refused
        _calls.prepared_of("endoik.solve", {"kappa": np.array([0.5, 0.5]), "max_iter": 40})
    other = _calls.prepared_of("endoik.solve", {"kappa": 0.25, "max_iter": 40})
    assert other.st.inverse.kappa == 0.25 and first.st.inverse.kappa == 0.5
    with pytest.raises(TypeError, match="record"):
        _calls.prepared_of("endoik.solve", {"record": True})
