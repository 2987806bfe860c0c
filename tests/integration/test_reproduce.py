"""End-to-end reproduction of Section 5 into a temporary folder."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import PAPER_ITERATIONS
from PIL import Image

from endoik.io import reproduce, reproduce_maps


@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    with np.errstate(invalid="raise", divide="raise", over="raise"):
        reproduce.run(out, progress=False, quick=True)
    return out


@pytest.mark.slow
def test_every_file_is_written(outdir):
    for name in reproduce.FILES:
        assert (outdir / name).is_file(), name
        assert (outdir / name).stat().st_size > 0


@pytest.mark.slow  # the quick reproduction behind the fixture takes 7 s
@pytest.mark.parametrize("name", [f for f in reproduce.FILES if f.endswith(".png")])
def test_figures_are_non_blank_images(outdir, name):
    with Image.open(outdir / name) as im:
        w, h = im.size
        assert 400 <= w <= 4000 and 300 <= h <= 3000
        px = np.asarray(im.convert("L"), dtype=np.float64)
    assert px.std() > 5.0  # not a blank canvas
    assert (px < 128).mean() > 0.005  # something is drawn


@pytest.mark.slow  # the quick reproduction behind the fixture takes 5 s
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


@pytest.mark.slow  # the same fixture
def test_report_says_the_radii_are_conditional(outdir):
    rep = json.loads((outdir / "report.json").read_text())
    md = (outdir / "report.md").read_text().lower()
    assert "guaranteed" not in md and "global radius" not in md
    assert "conditional" in md and "lambda_min(d(c_k)) >= lambda*" in md
    assert rep["condition"].startswith("conditional on lambda_min(D(c_k)) >= lambda*")


@pytest.mark.slow  # in the fast tier its fixture would run a second time on another worker
def test_map_reports_the_distribution_and_the_slow_runs(outdir):
    mp = json.loads((outdir / "report.json").read_text())["map"]
    assert mp["max_iter"] == math.ceil(reproduce.THETA_CAP / mp["h"]) == 1000
    assert mp["long_max_iter"] == math.ceil(reproduce.THETA_LONG / mp["h"])
    late = mp["late_runs"]
    assert mp["slow"] + mp["failed"] == len(late)
    assert mp["fraction_converged"] == pytest.approx(1 - len(late) / mp["runs"])
    q = mp["iterations_converged"]
    assert q["runs"] == mp["runs"] - mp["failed"]
    assert q["median"] <= q["p90"] <= q["p99"] <= q["max"]
    assert q["theta"]["max"] == pytest.approx(q["max"] * mp["h"])
    assert sum(b["slow"] for b in mp["e0"]) == mp["slow"]
    md = (outdir / "report.md").read_text()
    assert "flow time theta = k h = 100 (max_iter = 1000)" in md


@pytest.fixture(scope="module")
def small_map(tmp_path_factory, chained_module):
    """Figure 6 with a short cap (theta = 10), so that slow and failed runs occur."""
    out = tmp_path_factory.mktemp("map")
    mp = pytest.MonkeyPatch()
    mp.setattr(reproduce_maps, "THETA_CAP", 10.0)  # read where Figure 6 is made
    mp.setattr(reproduce_maps, "THETA_LONG", 40.0)
    try:
        sizes = reproduce._sizes(True) | {"map_e0_runs": 12}
        radii = {"r19": 1e-7, "tight": 0.1267, "curvature": 0.4636}
        data = reproduce.figure_6(out, chained_module, radii, sizes,
                                  np.random.default_rng(7), 7)
    finally:
        mp.undo()
    return out, data


@pytest.fixture(scope="module")
def chained_module():
    from endoik.convergence import paper_problems

    return paper_problems()[1]


@pytest.mark.slow
def test_slow_runs_are_told_from_failed_ones(small_map, chained_module):
    out, mp = small_map
    assert mp["max_iter"] == 100 and mp["long_max_iter"] == 400
    late = mp["late_runs"]
    assert any(r["slow"] for r in late) and any(not r["slow"] for r in late)
    for r in late:
        if r["slow"]:
            assert r["status"] == "converged" and 100 < r["iterations"] <= 400
        else:
            assert r["status"] != "converged"
    # each run, solved on its own with the long cap, ends the same way
    from endoik import solve

    rng = np.random.default_rng(7)
    c0 = np.asarray(reproduce.PAPER["lambda0"])
    y0 = chained_module.kinematics(c0)
    dirs = rng.normal(size=(12, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    targets = y0 + rng.uniform(0.0, 12.0, size=12)[:, None] * dirs
    e0s = np.linalg.norm(targets - y0, axis=1)
    for r in late:
        i = int(np.argmin(abs(e0s - r["e0"])))
        res = solve(chained_module, targets[i], c0, kappa=0.5, h=0.1, tol=reproduce.TOL,
                    max_iter=400)
        assert res.iterations == r["iterations"] and str(res.status) == r["status"]
    with Image.open(out / "fig6.png") as im:
        assert im.size[0] >= 800


def test_reproduce_selects_no_matplotlib_backend(monkeypatch):
    """Importing the reproduction (and its figures) must leave the user's backend alone."""
    import importlib

    import matplotlib

    import endoik.convergence.figures as figures_module

    def refuse(*args, **kwargs):
        raise AssertionError("matplotlib.use called at import")

    monkeypatch.setattr(matplotlib, "use", refuse)
    importlib.reload(figures_module)
    importlib.reload(reproduce)


@pytest.mark.slow
def test_full_convergence_map_slow_runs(tmp_path, chained_module):
    """The full map (240 runs): 17 runs miss the cap theta = 100, 16 of them only slow."""
    sizes = reproduce._sizes(False)
    radii = {"r19": 9.853063e-08, "tight": 0.126652, "curvature": 0.463635}
    mp = reproduce.figure_6(tmp_path, chained_module, radii, sizes,
                            np.random.default_rng(reproduce.SEED), reproduce.SEED)
    assert mp["runs"] == 240 and mp["fraction_converged"] == pytest.approx(223 / 240)
    assert (mp["slow"], mp["failed"]) == (16, 1)
    slow = sorted(r["iterations"] for r in mp["late_runs"] if r["slow"])
    assert slow[0] == 1093 and slow[-1] == 18189
