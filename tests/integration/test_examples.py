"""Every script in examples/ runs and writes what it says."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PAPER_ITERATIONS

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
OUTPUTS = {
    "paper_chained_form.py": ["chained_errors.png", "chained_controls.png"],
    "mobile_manipulator.py": ["unicycle_2r_path.png", "unicycle_2r.gif"],
    "planar_arm.py": [],
    "custom_robot.py": ["car_2r_path.png"],
    "car_2r.py": [],
    "tiago.py": ["tiago-pose.png"],
    "ur5_car.py": ["ur5_car_pose.png"],
    "constrained_motions.py": ["constrained-motions.png"],
    "collision_scenes.py": ["collision-shelf.csv", "collision-doorway.csv", "collision-box.csv"],
}
EXPECT = {
    "paper_chained_form.py": "y_d = (2, 3, 4): ||e0|| = 4.686812, converged after "
                             f"{PAPER_ITERATIONS[2]}",
    "mobile_manipulator.py": "status='converged'",
    "planar_arm.py": "pinv : singular",
    "custom_robot.py": "status='converged'",
    "car_2r.py": "Model('car-2r', n=4, m=2, p=2, r=2, params={'L': 1.0, 'l1': 0.6, "
                 "'l2': 0.4})\nSolveResult(status='converged'",
    "tiago.py": "status='converged'",
    "ur5_car.py": "status='converged'",
    "constrained_motions.py": "steering bounded converged",
    "collision_scenes.py": "shelf converged",
}


def test_every_example_is_listed() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(OUTPUTS)


@pytest.mark.parametrize("name", sorted(OUTPUTS))
@pytest.mark.slow
def test_example_runs(name: str, tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, str(EXAMPLES / name), str(tmp_path)], cwd=tmp_path,
                         capture_output=True, text=True, timeout=300,
                         env=os.environ | {"MPLBACKEND": "Agg"})
    assert res.returncode == 0, res.stderr
    assert EXPECT[name] in res.stdout
    for out in OUTPUTS[name]:
        assert (tmp_path / out).stat().st_size > 1000


def test_convergence_map_sweep_example() -> None:
    """The sweep example parses, and its first chunk equals one-by-one solves."""
    import numpy as np

    import endoik as ek
    from endoik.io.sweep import load_sweep, solve_chunk

    sweep = load_sweep(EXAMPLES / "convergence_map.toml")
    assert sweep.targets.shape == (1000, 3) and sweep.chunks == 10
    assert set(np.unique(sweep.kappas)) <= {0.1, 0.5, 2.0}
    pr = sweep.problem()
    rows = solve_chunk(sweep, 0, pr)
    assert len(rows) == 100 and (rows["status"] == "converged").mean() > 0.8
    for i in (0, 57):
        one = ek.solve(pr, sweep.targets[i], sweep.c0s[i], kappa=float(sweep.kappas[i]),
                       h=float(sweep.hs[i]), tol=1e-6, max_iter=1000)
        assert one.status == rows["status"][i] and one.iterations == rows["iterations"][i]
