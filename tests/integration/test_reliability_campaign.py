"""The reliability campaign (tools/reliability_campaign.py) in its quick form: 97 cases of four
families, every status judged independently, no false verdict; and the judge itself can
fail (a converged result of a coarse grid, a path through a thin disc, a point that is no
minimum)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import paper_basis

import endoik as ek
from endoik.models import get, planar_arm

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))

pytestmark = pytest.mark.usefixtures("generic_kernels")  # the cases draw many basis sizes


@pytest.mark.slow  # 97 solves and their judges, about a minute
def test_the_quick_campaign_finds_no_false_verdict(tmp_path: Path) -> None:
    import reliability_campaign as rc

    code = rc.main(["--quick", "--seed", "1", "--out", str(tmp_path)])
    summary = json.loads((tmp_path / "summary-1.json").read_text())
    assert summary["false"] == 0, summary["false_rows"]
    assert code == 0
    assert summary["solves"] == 97
    assert set(summary["statuses"]) == {"catalogue", "functions", "closed", "constrained"}
    verdicts = {v for fam in summary["verdicts"].values() for v in fam}
    assert "true" in verdicts and "confirmed" in verdicts
    # resumable: a second run reads the chunk it wrote and solves nothing
    again = rc.main(["--quick", "--seed", "1", "--out", str(tmp_path)])
    assert again == 0 and len(list(tmp_path.glob("chunk-1-*.json"))) == 1


@pytest.mark.slow
def test_the_judge_detects_false_verdicts() -> None:
    """A converged result that only the 8-step grid reaches, a path through a disc of radius
    0.01 that the samples of the motion find, and a point that is no minimum."""
    from reliability_judge import judge_motion, least_squares_reach

    coarse = ek.Problem(get("chained-form"), paper_basis(), steps=8)
    c = np.array([0.3, -0.2, 0.5, 0.4])
    grid_end = coarse.kinematics(c)
    assert judge_motion(coarse, c, grid_end, 1e-6, [])["reached"] is False
    fine = ek.Problem(get("unicycle"), ek.Basis.fourier(0, T=1.0), steps=50)
    c = np.array([1.0, 0.0])  # straight along x from the origin to (1, 0)
    end = fine.kinematics(c)
    assert judge_motion(fine, c, end, 1e-8, [])["reached"] is True
    disc = {"kind": "obstacle", "center": [0.5, 0.005], "radius": 0.01}
    out = judge_motion(fine, c, end, 1e-8, [disc])
    assert out["reached"] is False and out["violation"] == pytest.approx(0.005, abs=1e-6)
    arm = ek.Problem(planar_arm([1, 1, 1]))
    found = least_squares_reach(arm, np.array([1.0, 1.0]), [np.array([0.3, 0.2, 0.1])], 1e-6)
    assert found[0] is not None
