"""Exports of the motion: the table, its resampling, CSV/Parquet, ROS messages, end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import sympy as sp
from click.testing import CliRunner
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import endoik as ek
from endoik.app.cli import cli
from endoik.io import export
from endoik.models import kinematic_car, unicycle_2r


@pytest.fixture(scope="module")
def mobile() -> ek.SolveResult:
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    return ek.solve(pr, (1.0, 1.5))


@pytest.fixture(scope="module")
def paper3(chained: ek.Problem) -> ek.SolveResult:
    return ek.solve(chained, (2, 3, 4), (0.1, 0.1, 0.1, 0.1), kappa=0.5, h=0.1)


def unicycle_motion(result: ek.SolveResult, t: np.ndarray) -> np.ndarray:
    """The unicycle's posture under the solution's controls, integrated here with RK45."""
    def rhs(tt: float, q: np.ndarray) -> list[float]:
        v, w = result.controls([tt])[0]
        return [v * np.cos(q[2]), v * np.sin(q[2]), w]

    sol = solve_ivp(rhs, (0.0, result.problem.T), result.problem.q0, t_eval=t, rtol=1e-11,
                    atol=1e-12)
    return sol.y.T


def test_table_holds_the_rk4_samples_with_names(mobile: ek.SolveResult) -> None:
    df = export.to_dataframe(mobile)
    assert list(df.columns) == ["t", "px", "py", "theta", "v", "w", "a1", "a2", "y0", "y1"]
    tr = mobile.trajectory
    assert len(df) == mobile.problem.steps + 1
    np.testing.assert_array_equal(df["t"], tr.t)
    np.testing.assert_array_equal(df[["px", "py", "theta"]], tr.q)
    np.testing.assert_array_equal(df[["v", "w"]], mobile.controls(tr.t))
    np.testing.assert_array_equal(df[["a1", "a2"]], np.tile(mobile.x, (len(df), 1)))
    # the task columns are k(q, x), written out here in closed form (l1 = 1, l2 = 0.5)
    a = df["theta"] + df["a1"]
    np.testing.assert_allclose(df["y0"], df["px"] + np.cos(a) + 0.5 * np.cos(a + df["a2"]),
                               atol=1e-12)
    np.testing.assert_allclose(df["y1"], df["py"] + np.sin(a) + 0.5 * np.sin(a + df["a2"]),
                               atol=1e-12)
    np.testing.assert_allclose(df[["y0", "y1"]].iloc[-1], mobile.target, atol=1e-6)
    assert df.attrs["model"] == "unicycle-2r" and df.attrs["samples"] == "rk4-grid"


def test_resampling_integrates_the_motion(mobile: ek.SolveResult) -> None:
    df = export.to_dataframe(mobile, rate=6.5)
    t = df["t"].to_numpy()
    np.testing.assert_allclose(t[:-1], np.arange(7) / 6.5)        # uniform at 6.5 Hz ...
    assert t[-1] == mobile.problem.T                                # ... and the end, T
    np.testing.assert_allclose(export.to_dataframe(mobile, rate=8)["t"], np.arange(9) / 8)
    np.testing.assert_allclose(df[["px", "py", "theta"]], unicycle_motion(mobile, t),
                               atol=1e-9)
    np.testing.assert_allclose(df[["v", "w"]], mobile.controls(t))
    fine = export.to_dataframe(mobile, rate=50)                     # on the RK4 grid's times
    np.testing.assert_allclose(fine[["px", "py", "theta"]], mobile.trajectory.q, atol=1e-7)
    for bad in (0, -1.0, float("nan"), "fast"):
        with pytest.raises(ek.InvalidInputError, match="rate"):
            export.to_dataframe(mobile, rate=bad)
    with pytest.raises(ek.InvalidInputError, match="rate"):
        export.to_dataframe(mobile, rate=1e9)


def test_piecewise_constant_controls_are_integrated_piece_by_piece() -> None:
    pr = ek.Problem(unicycle_2r(), ek.Basis.piecewise_constant(3, T=1.0), steps=60)
    res = ek.solve(pr, (1.0, 1.5), max_iter=30)
    t = np.linspace(0.0, 1.0, 13)
    np.testing.assert_allclose(export.integrate_motion(pr, res.c, t),
                               unicycle_motion(res, t), atol=1e-8)
    np.testing.assert_allclose(export.integrate_motion(res.problem, res.c, res.problem.grid),
                               res.trajectory.q, atol=1e-8)   # the RK4 grid's motion, too


def test_csv_and_parquet_read_back(mobile: ek.SolveResult, tmp_path: Path) -> None:
    df = export.to_dataframe(mobile)
    back = pd.read_csv(export.export(mobile, tmp_path / "m.csv"), comment="#")
    pd.testing.assert_frame_equal(back, df, check_exact=True)
    back = pd.read_parquet(export.export(mobile, tmp_path / "sub" / "m.parquet"))
    pd.testing.assert_frame_equal(back, df, check_exact=True)
    assert back.attrs["model"] == "unicycle-2r"


def test_bad_paths_leave_nothing_behind(mobile: ek.SolveResult, tmp_path: Path) -> None:
    with pytest.raises(ek.InvalidInputError, match=r"path.*\.csv, \.parquet, \.ros\.json, \.bag"):
        export.export(mobile, tmp_path / "m.txt")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(ek.InvalidInputError, match="writable"):
        export.export(mobile, tmp_path / "dir.csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.csv"]
    with pytest.raises(ek.InvalidTypeError, match="result"):
        export.to_dataframe("not a result")


def replay_twists(ros: dict) -> np.ndarray:
    """Integrate the Twist commands (body frame) from the origin, as a small node would."""
    cmds = ros["cmd_vel"]["commands"]
    t = np.array([c["time_from_start"]["sec"] + 1e-9 * c["time_from_start"]["nanosec"]
                  for c in cmds])
    tw = np.array([[c["twist"]["linear"]["x"], c["twist"]["linear"]["y"],
                    c["twist"]["angular"]["z"]] for c in cmds])
    spline = CubicSpline(t, tw)

    def rhs(tt: float, p: np.ndarray) -> list[float]:
        vx, vy, wz = spline(tt)
        c, s = np.cos(p[2]), np.sin(p[2])
        return [c * vx - s * vy, s * vx + c * vy, wz]

    return solve_ivp(rhs, (t[0], t[-1]), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-11,
                     atol=1e-12).y.T


def test_ros_twists_replay_the_platform_path(mobile: ek.SolveResult, tmp_path: Path) -> None:
    path = export.export(mobile, tmp_path / "m.ros.json")
    ros = json.loads(path.read_text())
    assert ros["cmd_vel"]["type"] == "geometry_msgs/msg/Twist"
    first = ros["cmd_vel"]["commands"][0]["twist"]
    v, w = mobile.controls([0.0])[0]
    assert first["linear"]["x"] == pytest.approx(v) and first["angular"]["z"] == pytest.approx(w)
    assert first["linear"]["y"] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(replay_twists(ros), mobile.trajectory.q, atol=2e-6)
    jt = ros["joint_trajectory"]
    assert jt["joint_names"] == ["a1", "a2"] and len(jt["points"]) == 51
    for point, t in zip(jt["points"], mobile.trajectory.t, strict=True):
        np.testing.assert_array_equal(point["positions"], mobile.x)   # the static arm holds x
        assert point["velocities"] == [0.0, 0.0]
        stamp = point["time_from_start"]
        assert stamp["sec"] + 1e-9 * stamp["nanosec"] == pytest.approx(t, abs=1e-9)
        assert 0 <= stamp["nanosec"] < 10**9


def test_chained_form_exports_its_unicycle(paper3: ek.SolveResult) -> None:
    ros = export.ros_messages(paper3)
    assert "theta = atan(q2)" in ros["cmd_vel"]["mapping"]
    assert ros["joint_trajectory"] is None
    xyth = replay_twists(ros)          # the unicycle (x, y, theta) = (q1, q3, atan q2)
    q = paper3.trajectory.q
    np.testing.assert_allclose(xyth, np.column_stack([q[:, 0], q[:, 2], np.arctan(q[:, 1])]),
                               atol=1e-5)


def test_car_body_twist_is_speed_and_yaw_rate() -> None:
    model = kinematic_car(wheelbase=0.7)
    rng = np.random.default_rng(3)
    q = rng.uniform(-1.2, 1.2, size=(9, 4))
    u = rng.normal(size=(9, 2))
    tw, how = export.body_twist(model, q, u)
    np.testing.assert_allclose(tw, np.column_stack([u[:, 0], np.zeros(9),
                                                    u[:, 0] * np.tan(q[:, 3]) / 0.7]),
                               atol=1e-12)
    assert "theta" in how
    arm = ek.models.planar_arm([1, 1])
    assert export.body_twist(arm, np.zeros((2, 0)), np.zeros((2, 0))) is None


def test_driven_joints_come_from_the_posture() -> None:
    px, py, th, a = sp.symbols("px py theta a", real=True)
    v, w, wa = sp.symbols("v w wa", real=True)
    model = ek.Model(q=[px, py, th, a], u=[v, w, wa], x=[],
                     G=sp.Matrix([[sp.cos(th), 0, 0], [sp.sin(th), 0, 0], [0, 1, 0],
                                  [0, 0, 1]]),
                     k=sp.Matrix([px + sp.cos(th + a), py + sp.sin(th + a)]), name="driven")
    object.__setattr__(model, "limits", {"a": (-2.0, 2.0)})
    names, ix, iq = export.arm_joint_names(model)
    assert names == ["a"] and ix == [] and iq == [3]


def test_end_to_end_cli(mobile: ek.SolveResult, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["solve", "unicycle-2r", "--target", "1,1.5", "--steps", "50", "--quiet",
            "--export", str(out / "traj.csv"), "--export", str(out / "traj.ros.json"),
            "--html", str(out / "view.html"), "--json", str(out / "result.json")]
    res = CliRunner().invoke(cli, args, prog_name="endoik")
    assert res.exit_code == 0, res.output
    df = pd.read_csv(out / "traj.csv", comment="#")
    tr = mobile.trajectory
    np.testing.assert_array_equal(df["t"], tr.t)
    np.testing.assert_array_equal(df[["px", "py", "theta"]], tr.q)
    np.testing.assert_array_equal(df[["v", "w"]], tr.u)
    np.testing.assert_array_equal(df[["a1", "a2"]], np.tile(mobile.x, (len(tr.t), 1)))
    np.testing.assert_array_equal(df[["y0", "y1"]], tr.y)
    ros = json.loads((out / "traj.ros.json").read_text())
    np.testing.assert_allclose(replay_twists(ros), tr.q, atol=2e-6)
    page = (out / "view.html").read_text()
    assert "Plotly" in page and "<script src=" not in page
    res = CliRunner().invoke(cli, ["view", str(out / "result.json"), "--out",
                                   str(out / "again.html")], prog_name="endoik")
    assert res.exit_code == 0, res.output
    assert (out / "again.html").stat().st_size > 1_000_000
    bad = CliRunner().invoke(cli, ["solve", "unicycle-2r", "--target", "1,1.5", "--export",
                                   str(out / "traj.txt")], prog_name="endoik")
    assert bad.exit_code == 2 and "--export" in bad.output and ".ros.json" in bad.output
