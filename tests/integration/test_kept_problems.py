"""A problem solved with constraints is dropped with its last reference: the bound
constraints and packed rows its solves keep refer to it, and are kept on it, not beside it."""

from __future__ import annotations

import gc
import pickle
import weakref
from collections.abc import Callable

import numpy as np
import pytest

import endoik as ek
from endoik.geometry import Box, Collision, Scene
from endoik.problem.robot import DEFAULT_REST_ORDER


def _gone_after_solves(make: Callable[[], ek.Problem], target: np.ndarray) -> bool:
    pr = make()  # made here: an argument would be held by the caller's frame
    for _ in range(2):  # the second solve reads what the first kept
        res = ek.solve(pr, target, max_iter=30)
        assert np.all(np.isfinite(res.c))
    pickle.loads(pickle.dumps(pr))  # what solves keep is not part of the definition
    gone = weakref.ref(pr)
    del pr, res
    gc.collect()
    return gone() is None


def test_a_problem_with_linear_constraints_is_collected() -> None:
    T = np.eye(4)
    T[:3, 3] = (1.0, 0.2, 0.8)
    assert _gone_after_solves(lambda: ek.Problem(ek.models.get("tiago")), T)  # joint limits


@pytest.mark.slow  # TIAGo shelf solves under the collision rows, about 5 s
def test_a_problem_with_a_collision_constraint_is_collected() -> None:
    scene = Scene([Box((0.4, 0.8, 0.02), pose={"xyz": (1.1, 0.0, 0.7)}, name="board")])
    T = np.eye(4)
    T[:3, 3] = (0.9, 0.1, 0.9)
    assert _gone_after_solves(lambda: ek.Problem(
        ek.models.get("tiago"), ek.Basis.at_rest(DEFAULT_REST_ORDER, T=2.0), steps=20,
        constraints=[Collision(scene)], velocity=False), T)
