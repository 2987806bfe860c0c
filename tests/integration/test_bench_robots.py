"""The TIAGo benchmark's CasADi peer computes the same map as endoik: K(c) to 1e-10."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))

ca = pytest.importorskip("casadi", reason="casadi (the test extra) is needed for the IPOPT peer")
bench_robots = pytest.importorskip("bench_robots")


@pytest.fixture(scope="module")
def tiago() -> tuple:
    """The benchmark's problem and start (the kernels load once for the module)."""
    return bench_robots.tiago_problem()


def test_casadi_map_equals_endoik_kinematics_on_tiago(tiago: tuple) -> None:
    pr, c0 = tiago
    C = bench_robots.random_configurations(pr, 3, seed=5)
    c, y, _ = bench_robots.casadi_map(pr)
    K = ca.Function("K", [c], [y])
    for ci in [c0, *C]:
        got = np.asarray(K(ci)).ravel()
        np.testing.assert_allclose(got, pr.kinematics(ci), rtol=0, atol=1e-10)
    # the configurations move the platform: the map is not only the arm's FK
    assert np.ptp([pr.kinematics(ci)[:2] for ci in C], axis=0).min() > 0.05


def test_random_configurations_keep_the_joint_limits(tiago: tuple) -> None:
    pr, _ = tiago
    C = bench_robots.random_configurations(pr, 50, seed=1)
    assert all(bench_robots.within_limits(pr, ci[pr.m * pr.b:]) for ci in C)


def test_ipopt_peer_reaches_a_reachable_pose_checked_by_endoik(tiago: tuple) -> None:
    pr, c0 = tiago
    target = pr.pose(bench_robots.random_configurations(pr, 1, seed=3)[0])
    run, _, _ = bench_robots.ipopt_solver(pr, c0)
    out = run(target)
    assert out["success"]
    assert np.linalg.norm(pr.error(out["c"], target)) <= bench_robots.TOL
    assert bench_robots.pose_error(pr.pose(out["c"]), target) <= bench_robots.TOL


def test_true_pose_is_the_motion_without_the_rk4_grid(tiago: tuple) -> None:
    pr, _ = tiago
    c = bench_robots.random_configurations(pr, 1, seed=8, scale=1.0)[0]
    fine = pr.refined(1600)
    np.testing.assert_allclose(bench_robots.TruePose(pr)(c), fine.pose(c), rtol=0, atol=1e-9)
    # and the 100-step grid alone is measurably off at this size of controls
    assert np.max(np.abs(pr.pose(c) - fine.pose(c))) > 1e-9
