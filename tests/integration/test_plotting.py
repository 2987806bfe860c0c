"""Figures and animation: files produced, non-blank, of the expected size."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

import endoik as ek
from endoik.models import unicycle_2r, unicycle_3r
from endoik.viz import plotting
from endoik.viz.animation import animate, motion_frames


def png(fig: Figure, dpi: int = 100) -> np.ndarray:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    buf.seek(0)
    with Image.open(buf) as im:
        return np.asarray(im.convert("RGB"))


def assert_drawn(img: np.ndarray, size: tuple[int, int]) -> None:
    assert img.shape[:2] == (size[1], size[0])
    assert img.std() > 5, "blank image"
    colours = np.unique(img.reshape(-1, 3), axis=0)
    assert len(colours) > 20


@pytest.fixture(scope="module")
def paper3(chained: ek.Problem) -> ek.SolveResult:
    return ek.solve(chained, (2, 3, 4), (0.1, 0.1, 0.1, 0.1), kappa=0.5, h=0.1)


@pytest.fixture(scope="module")
def mobile() -> ek.SolveResult:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0))
    return ek.solve(pr, (1.0, 1.5))


@pytest.fixture(scope="module")
def spatial() -> ek.SolveResult:
    pr = ek.Problem(unicycle_3r(), ek.Basis.fourier(1, T=1.0))
    return ek.solve(pr, (1.0, 1.0, 0.6))


def test_error_history_replays_the_iteration(paper3: ek.SolveResult) -> None:
    E = plotting.error_history(paper3)
    assert E.shape == (paper3.iterations + 1, 3)
    np.testing.assert_allclose(np.linalg.norm(E, axis=1), paper3.error_norms, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(E[-1], paper3.error, atol=1e-12)


def test_error_history_of_an_adaptive_solve(chained: ek.Problem) -> None:
    """The replay follows the adaptive step rule too: its norms are the solve's."""
    res = ek.solve(chained, (1, 1, 1), step="adaptive")
    E = plotting.error_history(res)
    np.testing.assert_allclose(np.linalg.norm(E, axis=1), res.error_norms, rtol=1e-12)


def test_error_history_refuses_the_flow(chained: ek.Problem) -> None:
    res = ek.solve_flow(chained, (1, 1, 1), theta_max=5.0)
    with pytest.raises(ek.InvalidInputError, match="result"):
        plotting.error_history(res)


@pytest.mark.parametrize("name", ["plot_errors", "plot_error_components", "plot_controls",
                                  "plot_path"])
def test_figures_of_the_paper_problem(paper3: ek.SolveResult, name: str) -> None:
    fig = getattr(plotting, name)(paper3)
    assert isinstance(fig, Figure)
    size = (1100, 480) if name == "plot_path" else (600, 400)
    assert_drawn(png(fig), size)
    ax = fig.axes[0]
    assert ax.get_xlabel() and ax.get_ylabel()


def test_errors_figure_is_log_scale_and_draws_into_given_axes(paper3: ek.SolveResult) -> None:
    fig = Figure()
    ax = fig.add_subplot(1, 2, 2)
    assert plotting.plot_errors(paper3, ax=ax) is fig
    assert ax.get_yscale() == "log"
    line = ax.get_lines()[0]
    np.testing.assert_allclose(line.get_ydata(), paper3.error_norms)
    assert ax.get_legend() is not None


def test_controls_match_the_solution(paper3: ek.SolveResult) -> None:
    fig = plotting.plot_controls(paper3)
    lines = fig.axes[0].get_lines()
    t = paper3.problem.grid
    np.testing.assert_allclose(lines[0].get_ydata(), paper3.controls(t)[:, 0])
    np.testing.assert_allclose(lines[1].get_ydata(), paper3.controls(t)[:, 1])


@pytest.mark.slow
def test_path_draws_the_arm_at_T_and_the_target(mobile: ek.SolveResult) -> None:
    fig = plotting.plot_path(mobile)
    assert_drawn(png(fig), (1100, 480))
    ax = fig.axes[0]
    arm = next(ln for ln in ax.get_lines() if ln.get_label() == "arm at $T$")
    pts = np.column_stack([arm.get_xdata(), arm.get_ydata()])
    tr = mobile.trajectory
    np.testing.assert_allclose(pts[0], tr.q[-1, :2], atol=1e-12)      # base on the platform
    np.testing.assert_allclose(pts[-1], mobile.target, atol=1e-5)     # end effector on target
    target = next(ln for ln in ax.get_lines() if ln.get_label() == "target $y_d$")
    np.testing.assert_allclose([target.get_xdata()[0], target.get_ydata()[0]], mobile.target)


def test_arm_geometry_agrees_with_the_model() -> None:
    rng = np.random.default_rng(0)
    for model in (unicycle_2r(), unicycle_3r(), ek.models.planar_arm([1.0, 0.5, 0.3, 0.2])):
        for _ in range(5):
            q, x = rng.normal(size=model.n), rng.normal(size=model.p)
            pts = plotting.arm_points(model, q, x)
            assert pts is not None
            np.testing.assert_allclose(pts[-1], plotting.end_effector(model, q, x), atol=1e-12)


def test_unknown_models_fall_back_to_the_end_effector(mobile: ek.SolveResult) -> None:
    model = unicycle_2r().with_params(l1=1.0)
    assert plotting.arm_points(ek.Model(model.q, model.u, model.x, model.G, model.k,
                                        {str(k): v for k, v in model.params.items()},
                                        name="no-geometry"), np.zeros(3), np.zeros(2)) is None
    called = []

    def geom(m, q, x):
        called.append(1)
        return np.array([[q[0], q[1]], plotting.end_effector(m, q, x)])

    plotting.register_arm("my-arm", geom)
    try:
        m2 = ek.Model(model.q, model.u, model.x, model.G, model.k,
                      {str(k): v for k, v in model.params.items()}, name="my-arm")
        assert plotting.arm_points(m2, np.zeros(3), np.zeros(2)).shape == (2, 2)
        assert called
    finally:
        plotting.ARM_GEOMETRY.pop("my-arm")
    with pytest.raises(ek.InvalidInputError, match="geometry"):
        plotting.register_arm("x", 3)


def test_3d_view(spatial: ek.SolveResult, mobile: ek.SolveResult) -> None:
    fig = plotting.plot_path_3d(spatial)
    assert fig.axes[0].name == "3d"
    assert_drawn(png(fig), (650, 550))
    with pytest.raises(ek.InvalidInputError, match="r = 3"):
        plotting.plot_path_3d(mobile)


def test_stationary_arm_figures(arm3r: ek.Problem) -> None:
    res = ek.solve(arm3r, (1.5, 1.0))
    assert_drawn(png(plotting.plot_path(res)), (600, 500))
    assert isinstance(plotting.plot_controls(res), Figure)


def test_motion_frames_are_samples_of_the_motion(mobile: ek.SolveResult) -> None:
    mo = motion_frames(mobile, 7)
    assert mo.t.shape == (7,) and mo.t[-1] == pytest.approx(mobile.problem.T)
    tr = mobile.trajectory
    idx = np.searchsorted(tr.t, mo.t)
    np.testing.assert_array_equal(mo.q, tr.q[idx])        # grid samples, not interpolated
    np.testing.assert_array_equal(mo.x, np.tile(mobile.x, (7, 1)))  # the static arm holds x
    np.testing.assert_allclose(mo.y[-1], mobile.target, atol=1e-5)
    many = motion_frames(mobile, 2 * tr.t.size)            # more frames than grid points
    assert len(many) == 2 * tr.t.size and many.t[-1] == pytest.approx(mobile.problem.T)
    np.testing.assert_allclose(many.q[-1], tr.q[-1], atol=1e-6)


def test_stationary_arm_frames_move_the_joints_from_c0(arm3r: ek.Problem) -> None:
    res = ek.solve(arm3r, (1.5, 1.0))
    mo = motion_frames(res, 5)
    np.testing.assert_allclose(mo.x[0], res.c0)
    np.testing.assert_allclose(mo.x[-1], res.x)
    np.testing.assert_allclose(mo.y[-1], res.target, atol=1e-5)


def with_points(model: ek.Model, points: dict) -> ek.Model:
    """A copy of the model (the same kernels) that declares its chain's points."""
    new = ek.Model(model.q, model.u, model.x, model.G, model.k,
                   {str(k): v for k, v in model.params.items()}, name=model.name)
    object.__setattr__(new, "points", points)
    return new


def test_chain_is_drawn_from_the_model_points(mobile: ek.SolveResult) -> None:
    import sympy as sp

    base = unicycle_2r()
    px, py, th = base.q
    a1, a2 = base.x
    l1, l2 = sp.symbols("l1 l2", positive=True)
    elbow = sp.Matrix([px + l1 * sp.cos(th + a1), py + l1 * sp.sin(th + a1)])
    mid = sp.Matrix([px + l1 / 2 * sp.cos(th + a1), py + l1 / 2 * sp.sin(th + a1)])
    model = with_points(base, {"base": sp.Matrix([px, py]), "mid": mid, "elbow": elbow,
                               "tool": elbow + l2 * sp.Matrix([sp.cos(th + a1 + a2),
                                                               sp.sin(th + a1 + a2)])})
    q, x = np.array([0.3, -0.2, 0.7]), np.array([0.4, -1.1])
    names, P = plotting.chain_path(model, q[None, :], x[None, :])
    assert names == ("base", "mid", "elbow", "tool") and P.shape == (1, 4, 2)  # not 3 points
    np.testing.assert_allclose(P[0, [0, 2, 3]], plotting.arm_points(base, q, x), atol=1e-12)
    np.testing.assert_allclose(P[0, -1], plotting.end_effector(base, q, x), atol=1e-12)
    res = ek.solve(ek.Problem(model, ek.Basis.fourier(1, T=1.0)), (1.0, 1.5))
    ax = plotting.plot_path(res).axes[0]
    arm = next(ln for ln in ax.get_lines() if ln.get_label() == "arm at $T$")
    np.testing.assert_allclose(arm.get_xydata()[-1], res.target, atol=1e-5)


def test_chained_form_shows_every_coordinate(paper3: ek.SolveResult) -> None:
    fig = plotting.plot_path(paper3)
    task = fig.axes[1]
    ends = sorted(round(float(ln.get_ydata()[-1]), 4) for ln in task.get_lines()
                  if len(ln.get_ydata()) > 1)
    assert ends == [2.0, 3.0, 4.0]                        # q3 = 4 is shown
    assert [n for n, _ in plotting.figures(paper3)][-1] == "path_3d.png"
    ax = plotting.plot_path_3d(paper3).axes[0]
    assert ax.get_zlabel() == "$q_{3}$"
    assert_drawn(png(ax.figure), (650, 550))


def test_obstacles_and_active_bounds_are_marked(mobile: ek.SolveResult) -> None:
    from types import SimpleNamespace

    model = with_points(unicycle_2r(), {})
    x = mobile.x
    object.__setattr__(model, "limits", {"a1": (-1.0, float(x[0])), "a2": (-3.0, 3.0)})
    pr = ek.Problem(model, ek.Basis.fourier(1, T=1.0))
    res = ek.solve(pr, mobile.target, mobile.c0)
    np.testing.assert_array_equal(res.c, mobile.c)
    # drawn only (a Problem is immutable: set past its guard)
    object.__setattr__(res.problem, "constraints",
                       (SimpleNamespace(center=(0.6, 0.8), radius=0.2, on="platform"),))
    assert plotting.active_bounds(res) == [{"name": "a1", "side": "upper",
                                            "bound": float(x[0]), "t": 0.0}]
    assert plotting.obstacles(res.problem)[0]["radius"] == 0.2
    ax = plotting.plot_path(res).axes[0]
    assert len(ax.patches) >= 1 and any("a1 upper" in t.get_text() for t in ax.texts)


def test_spatial_gif(spatial: ek.SolveResult, tmp_path: Path) -> None:
    path = animate(spatial, tmp_path / "s.gif", frames=3, size=(200, 160))
    with Image.open(path) as im:
        assert im.n_frames == 3 and np.asarray(im.convert("RGB")).std() > 5


def test_gif_has_the_frames_and_size(mobile: ek.SolveResult, tmp_path: Path) -> None:
    path = animate(mobile, tmp_path / "sub" / "m.gif", frames=9, size=(320, 240))
    with Image.open(path) as im:
        assert im.n_frames == 9
        assert im.size == (320, 240)
        firsts = []
        for i in (0, 8):
            im.seek(i)
            arr = np.asarray(im.convert("RGB"))
            assert arr.std() > 5
            firsts.append(arr)
        assert not np.array_equal(firsts[0], firsts[1])  # the robot moved
    with pytest.raises(ek.InvalidInputError, match="gif"):
        animate(mobile, tmp_path / "m.png")
    with pytest.raises(ek.InvalidInputError, match="frames"):
        animate(mobile, tmp_path / "m.gif", frames=1)
