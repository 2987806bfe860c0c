"""The HTML view: its scene, the page, and the page in a real headless browser (Chromium)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from PIL import Image

import endoik as ek
from endoik.io import export
from endoik.models import unicycle_2r, unicycle_3r
from endoik.viz import viewer


@pytest.fixture(scope="module")
def mobile() -> ek.SolveResult:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    return ek.solve(pr, (1.0, 1.5))


@pytest.fixture(scope="module")
def spatial() -> ek.SolveResult:
    pr = ek.Problem(unicycle_3r(), ek.Basis.fourier(1, T=1.0), steps=50)
    res = ek.solve(pr, (1.0, 1.0, 0.6))
    # a keep-out ball, as the constraints of a problem carry it (set after the solve: only
    # the drawing is tested here)
    object.__setattr__(res.problem, "constraints", (
        SimpleNamespace(center=(0.6, 0.2, 0.2), radius=0.15, on="end_effector"),
        SimpleNamespace(lower=-1.0, upper=1.0)))                  # no center: not an obstacle
    return res


def test_scene_holds_the_motion(mobile: ek.SolveResult) -> None:
    sc = viewer.scene(mobile)
    tr = mobile.trajectory
    assert sc["space"] == "world" and sc["labels"] == ["x", "y"]
    np.testing.assert_array_equal(sc["platform"], tr.q[:, :2])
    np.testing.assert_array_equal(sc["heading"], tr.q[:, 2])
    chain = np.asarray(sc["chain"])
    assert chain.shape == (51, 3, 2)
    np.testing.assert_allclose(chain[:, 0], tr.q[:, :2], atol=1e-12)   # base on the platform
    np.testing.assert_allclose(chain[:, -1], tr.y, atol=1e-12)         # tip = k(q, x)
    np.testing.assert_array_equal(sc["target"], mobile.target)
    np.testing.assert_array_equal(sc["error_norms"], mobile.error_norms)
    assert sc["obstacles"] == [] and json.loads(json.dumps(sc)) == sc


def test_saved_result_gives_the_same_scene(mobile: ek.SolveResult, tmp_path: Path) -> None:
    data = mobile.to_dict()
    data["trajectory"] = export.trajectory_record(mobile)
    (tmp_path / "r.json").write_text(json.dumps(data))
    again = viewer.read_result(tmp_path / "r.json")
    sc = viewer.scene(mobile)
    for key in ("platform", "heading", "chain", "effector", "target", "error_norms", "t"):
        np.testing.assert_allclose(again[key], sc[key], atol=1e-15, err_msg=key)
    assert again["labels"] == sc["labels"] and again["model"] == "unicycle-2r"
    (tmp_path / "bad.json").write_text('{"status": "converged"}')
    with pytest.raises(ek.InvalidInputError, match="trajectory"):
        viewer.read_result(tmp_path / "bad.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(ek.InvalidInputError, match="JSON"):
        viewer.read_result(tmp_path / "broken.json")


def test_page_is_self_contained_with_slider_and_play(spatial: ek.SolveResult,
                                                     tmp_path: Path) -> None:
    sc = viewer.scene(spatial)
    assert sc["labels"] == ["x", "y", "z"] and len(sc["obstacles"]) == 1
    assert sc["obstacles"][0]["center"] == [0.6, 0.2, 0.2]
    fig = viewer.figure(sc, frames=20)
    assert len(fig.frames) == 20
    assert [b.label for b in fig.layout.updatemenus[0].buttons] == ["Play", "Pause"]
    assert len(fig.layout.sliders[0].steps) == 20
    kinds = {type(tr).__name__ for tr in fig.data}
    assert {"Scatter3d", "Mesh3d", "Scatter"} <= kinds
    path = viewer.write_html(spatial, tmp_path / "v.html")
    page = path.read_text()
    assert "<script src=" not in page and "cdn.plot.ly" not in page.split("</head>")[0]
    assert len(page) > 2_000_000           # plotly.js is inside the page
    assert "<title>endoik: unicycle-3r</title>" in page
    with pytest.raises(ek.InvalidInputError, match="html"):
        viewer.write_html(spatial, tmp_path / "v.png")


# --- in a real browser ------------------------------------------------------------------------
CHROMIUM_PATHS = ("/usr/bin/chromium", "/usr/bin/chromium-browser", "/usr/bin/google-chrome")

RECORDER = """<script>
window.__errors = [];
window.addEventListener("error", function (e) { window.__errors.push("error: " + e.message); });
window.addEventListener("unhandledrejection",
                        function (e) { window.__errors.push("rejection: " + e.reason); });
(function () {
  var original = console.error;
  console.error = function () {
    window.__errors.push("console.error: " + Array.prototype.join.call(arguments, " "));
    original.apply(console, arguments);
  };
})();
window.addEventListener("load", function () {
  setTimeout(function () {
    var plots = document.querySelectorAll(".js-plotly-plot");
    var gd = plots[0];
    var report = {errors: window.__errors, plots: plots.length,
                  frames: gd && gd._transitionData ? gd._transitionData._frames.length : 0,
                  canvases: document.querySelectorAll("canvas").length,
                  sliders: document.querySelectorAll(".slider-container").length};
    var pre = document.createElement("pre");
    pre.id = "endoik-report";
    pre.style.display = "none";
    pre.textContent = JSON.stringify(report);
    document.body.appendChild(pre);
  }, 1500);
});
</script>"""


def chromium() -> str:
    found = next((p for p in CHROMIUM_PATHS if os.access(p, os.X_OK)), None) or \
        shutil.which("chromium")
    if found is None:
        pytest.skip("headless browser test skipped: Chromium not found at "
                    f"{', '.join(CHROMIUM_PATHS)} or on PATH (Debian: apt-get install -y "
                    "chromium)")
    return found


def browser(exe: str, profile: Path, *args: str) -> subprocess.Popen:
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             "--no-first-run", "--disable-extensions", f"--user-data-dir={profile}",
             "--virtual-time-budget=10000", "--enable-logging=stderr", "--v=0"]
    return subprocess.Popen([exe, *flags, *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def report(dom: str) -> dict:
    m = re.search(r'<pre id="endoik-report"[^>]*>(.*?)</pre>', dom, re.S)
    assert m, "the page's report is missing from the DOM: its scripts did not run"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.slow
def test_page_renders_in_headless_chromium(spatial: ek.SolveResult, tmp_path: Path) -> None:
    exe = chromium()
    page = viewer.write_html(spatial, tmp_path / "view.html")
    probed = tmp_path / "probed.html"  # the page, with a script that records every error
    probed.write_text(page.read_text().replace("<head>", "<head>" + RECORDER, 1))
    broken = tmp_path / "broken.html"  # the detector must see an error when there is one
    broken.write_text("<html><head>" + RECORDER + "</head><body><script>notDefined();"
                      "</script></body></html>")
    shot = tmp_path / "shot.png"
    runs = [browser(exe, tmp_path / "p1", f"--screenshot={shot}", "--window-size=1280,800",
                    "--dump-dom", probed.as_uri()),
            browser(exe, tmp_path / "p2", "--dump-dom", broken.as_uri())]
    outs = [run.communicate(timeout=120) for run in runs]
    assert all(run.returncode == 0 for run in runs), [o[1][-2000:] for o in outs]

    rep = report(outs[0][0])
    assert rep["errors"] == [], rep["errors"]
    assert rep["plots"] == 1 and rep["frames"] == 51 and rep["sliders"] == 1
    assert rep["canvases"] >= 1                    # the WebGL scene was created
    assert "Uncaught" not in outs[0][1]
    bad = report(outs[1][0])
    assert any("notDefined" in e for e in bad["errors"])
    assert "Uncaught" in outs[1][1]

    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB")).astype(float)
    assert img.shape == (800, 1280, 3)
    assert img.std() > 20, "blank page"
    assert (img.min(axis=2) < 235).mean() > 0.05    # not a white page
    scene = img[90:620, :840]                        # the 3-D scene: the black arm drawn in it
    assert (scene.max(axis=2) < 40).sum() > 150, "the 3-D scene did not render"
