"""A small version of the randomized campaign (tests/campaign.py): no ``converged`` result
whose motion, integrated independently of the kernels, misses the target by more than tol."""

from __future__ import annotations

import numpy as np
import pytest
from campaign import _verify, draw_case, reproduction, run_case, run_cases, summarize
from conftest import paper_basis
from motion import motion

import endoik as ek
from endoik.models import get

SOLVES = 240
pytestmark = pytest.mark.usefixtures("generic_kernels")  # the cases draw many basis sizes


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    return run_cases(seed=1, solves=SOLVES, quick=True)


@pytest.mark.slow  # the 240 solves, about 20 s
def test_no_converged_result_misses_its_target(rows: list[dict]) -> None:
    s = summarize(rows)
    assert s["crashes"] == 0, [r["crash"] for r in rows if r["status"] == "crash"]
    assert s["converged"] >= SOLVES // 3, s["statuses"]
    assert s["reference_undecided"] == 0 and s["car_pole_disagreements"] == 0
    assert s["converged_wrong"] == 0, [r["reproduction"] for r in rows if r.get("miss")]


@pytest.mark.slow  # the 240 solves, about 20 s
def test_refusals_are_only_documented_ones(rows: list[dict]) -> None:
    """The campaign draws valid settings only: a refusal may only be of a piecewise-constant
    basis whose jumps are not grid points."""
    for r in rows:
        if r["status"] == "refused":
            assert r["basis"] == "piecewise" and r["divides"] is False, r["refusal"]


@pytest.mark.slow  # the 240 solves, about 20 s
def test_the_campaign_covers_what_it_claims(rows: list[dict]) -> None:
    seen = {key: {r[key] for r in rows} for key in rows[0] if key in (
        "model", "basis", "grid", "divides", "tol", "target_kind", "c0_kind", "inverse",
        "step", "metric")}
    assert seen["model"] == {"planar-arm", "chained-form", "unicycle", "kinematic-car",
                             "unicycle-2r", "unicycle-3r"}
    assert seen["basis"] == {None, "piecewise", "fourier", "legendre", "paper"}
    assert seen["grid"] == {"none", "coarse", "fine"} and seen["divides"] == {None, True, False}
    assert seen["tol"] == {1e-4, 1e-6, 1e-8, 1e-10, 1e-12}
    assert seen["target_kind"] == {"reachable", "unreachable", "random"}
    assert seen["c0_kind"] == {"default", "random", "zero"}
    assert seen["inverse"] == {"sri", "pinv", "transpose"}
    assert seen["step"] == {"fixed", "adaptive"} and seen["metric"] == {"coefficients", "L2"}
    # the car, with its steering pole, is solved and its converged results checked
    assert sum(r["model"] == "kinematic-car" and r["status"] == "converged" for r in rows) >= 5


def test_cases_are_reproducible_alone() -> None:
    """Case i depends on (seed, i) only, and its reproduction reruns the same solve."""
    case = draw_case(1, 17, quick=True)
    assert draw_case(1, 17, quick=True) == case and draw_case(2, 17, quick=True) != case
    row = run_case(case)
    scope: dict = {}
    exec(reproduction(case), scope)  # the printed reproduction is runnable code
    assert str(scope["r"].status) == row["status"]
    assert scope["r"].iterations == row["iterations"]


def test_verify_detects_a_miss() -> None:
    """The check itself can fail: the 8-step RK4 map of the paper's problem is not the motion,
    and the car steered through phi = pi/2 has no motion at all."""
    coarse = ek.Problem(get("chained-form"), paper_basis(), steps=8)
    c = np.array([0.3, -0.2, 0.5, 0.4])
    exact = motion(coarse, c).y
    assert _verify(coarse, c, exact, 1e-9)["miss"] is False
    grid_end = coarse.kinematics(c)
    assert np.linalg.norm(grid_end - exact) > 1e-4
    out = _verify(coarse, c, grid_end, 1e-6)
    assert out["miss"] is True and out["true_error"] > 1e-4
    car = ek.Problem(get("kinematic-car"), ek.Basis.fourier(0, T=1.0))
    out = _verify(car, [1.0, 2.0], car.kinematics([1.0, 2.0]), 1e-6)
    assert out["miss"] is True and out["motion_exists"] is False
