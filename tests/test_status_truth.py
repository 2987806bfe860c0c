"""Every status true: ``stalled`` only at a local minimum of ||e||, one reach verdict for every
strategy (the issue's examples, on the 3R arm the suite already compiles)."""

from __future__ import annotations

import numpy as np
import pytest

import endoik as ek


def _reach(c: np.ndarray) -> np.ndarray:
    x1, x12, x123 = np.cumsum(c)
    return np.array([np.cos(x1) + np.cos(x12) + np.cos(x123),
                     np.sin(x1) + np.sin(x12) + np.sin(x123)])


@pytest.mark.parametrize(("c0", "settings"), [
    ((0.0, 1e-9, 0.0), {"kappa": 0.5, "h": 0.1}),
    ((0.0, 1e-4, 0.0), {"kappa": 0.5, "h": 0.01}),
    ((0.0, 1e-9, 0.0), {"step": ek.AdaptiveStep(h0=0.01)}),
])
def test_a_saddle_of_the_stretched_arm_is_not_a_stall(arm3r, c0, settings):
    """The arm stretched along x toward (2, 0): ||J* e|| / (|J| ||e||) ~ 1e-5 there, yet the
    point is a saddle of ||e||^2 (folding any joint lowers ||e||): the solve converges, and
    the motion reaches the target (closed-form kinematics)."""
    res = ek.solve(arm3r, (2.0, 0.0), c0, max_iter=5000, **settings)
    assert res.converged, res.message
    np.testing.assert_allclose(_reach(res.c), [2.0, 0.0], atol=1e-6)


@pytest.mark.parametrize("inverse", ["sri", "pinv", "transpose"])
@pytest.mark.parametrize("step", ["fixed", "adaptive"])
def test_one_reach_verdict_for_every_strategy(arm3r, inverse, step):
    """(4, 0.5) lies at distance 4.03 (reach 3): every strategy ends ``stalled`` at the
    closest point, ||e|| = |y_d| - 3, with the arm pointing at the target."""
    yd = np.array([4.0, 0.5])
    res = ek.solve(arm3r, yd, (0.1, 0.2, 0.3), inverse=inverse, step=step)
    assert res.status == "stalled", res.message
    assert res.final_error == pytest.approx(np.linalg.norm(yd) - 3.0, abs=1e-6)
    assert "local minimum" in res.message and res.details["curvature"] > 0.0
    np.testing.assert_allclose(_reach(res.c), 3.0 * yd / np.linalg.norm(yd), atol=1e-3)


def test_batch_rows_equal_solve_after_the_stationarity_test(arm3r):
    """solve_many gives each row what solve gives it, the examination of a stop included."""
    targets = np.array([[2.0, 0.0], [4.0, 0.5], [1.0, 1.0]])
    c0s = np.array([[0.0, 1e-9, 0.0], [0.1, 0.2, 0.3], [0.3, 0.2, 0.1]])
    batch = ek.solve_many(arm3r, targets, c0s, kappa=0.5, h=0.1)
    for i in range(3):
        one = ek.solve(arm3r, targets[i], c0s[i], kappa=0.5, h=0.1)
        assert batch.status[i] == one.status
        np.testing.assert_array_equal(batch.c[i], one.c)
    assert list(batch.status) == ["converged", "stalled", "converged"]
