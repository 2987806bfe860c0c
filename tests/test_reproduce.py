"""End-to-end reproduction of Section 5 into a temporary folder."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import PAPER_ITERATIONS
from PIL import Image

from endoik import reproduce


@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        reproduce.run(out, progress=False, quick=True)
    return out


def test_every_file_is_written(outdir):
    for name in reproduce.FILES:
        assert (outdir / name).is_file(), name
        assert (outdir / name).stat().st_size > 0


@pytest.mark.parametrize("name", [f for f in reproduce.FILES if f.endswith(".png")])
def test_figures_are_non_blank_images(outdir, name):
    with Image.open(outdir / name) as im:
        w, h = im.size
        assert 400 <= w <= 4000 and 300 <= h <= 3000
        px = np.asarray(im.convert("L"), dtype=np.float64)
    assert px.std() > 5.0  # not a blank canvas
    assert (px < 128).mean() > 0.005  # something is drawn


def test_report_rows(outdir):
    rep = json.loads((outdir / "report.json").read_text())
    assert "M = I" in rep["metric"]
    rows = rep["rows"]
    assert rows and all(set(r) >= {"quantity", "paper", "computed", "agrees"} for r in rows)
    by = {r["quantity"]: r for r in rows}
    r19 = by["radius r (19), chained form, kappa = 0.5, h = 0.1"]
    assert r19["paper"] == 5.065060 and r19["agrees"] is False and r19["computed"] < 1e-6
    assert by["radius: the paper's evident computation (diagnostic)"]["agrees"] is True
    for i, e0 in enumerate([0.959413, 2.055071, 4.686812]):
        row = next(r for r in rows if r["quantity"].startswith(f"problem {i + 1}: ||e0||"))
        assert row["paper"] == e0 and row["agrees"] is True
        assert abs(row["computed"] - e0) < 5e-7
        conv = next(r for r in rows if r["quantity"] == f"problem {i + 1}: converges")
        assert conv["agrees"] is True
    assert by["chained form: Lipschitz constant omega = 4 delta"]["agrees"] is True
    assert by["3R: Lipschitz constant omega = 3 delta"]["agrees"] is True
    for q in ("3R: true min of lambda_min(D) over |s3| >= eps (estimate)",
              "chained form: true min of lambda_min(D) (estimate)"):
        assert by[q]["agrees"] is True  # the paper's bounds are valid
    assert [p["iterations"] for p in rep["problems"]] == list(PAPER_ITERATIONS)
    md = (outdir / "report.md").read_text()
    assert "| quantity | paper | computed | agrees |" in md and "fig1.png" in md
