"""ROS 2 bags of the motion read back with rosbags' reader: topics, types, counts, stamps, and
that the messages replay the motion; tables of a pose task with named columns and units."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline
from urdfs import TWO_LINKS

import endoik as ek
from endoik.app.cli import _gather, cli
from endoik.io import export
from endoik.models import kinematic_car, unicycle_2r

TYPES = get_typestore(Stores.ROS2_HUMBLE)


@pytest.fixture(scope="module")
def mobile() -> ek.SolveResult:
    """The exports' own problem (tests/integration/test_export.py):
    unicycle-2r, Fourier b = 3, 50 steps."""
    pr = ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    return ek.solve(pr, (1.0, 1.5))


def read_bag(path: Path) -> dict[str, list[tuple[int, object]]]:
    """Every message of a bag by topic: (bag time in ns, message), and each topic's type."""
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(path) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        counts = {c.topic: c.msgcount for c in reader.connections}
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, TYPES.deserialize_cdr(raw, conn.msgtype)))
    assert {k: len(v) for k, v in out.items()} == counts
    out["_types"] = types  # type: ignore[assignment]
    return out


def seconds(stamp: object) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec  # type: ignore[attr-defined]


def test_bag_topics_types_counts_and_stamps(mobile: ek.SolveResult, tmp_path: Path) -> None:
    path = export.write_bag(mobile, tmp_path / "plan.bag", rate=25, start=100.0)
    assert (path / "metadata.yaml").is_file() and any(path.glob("*.mcap"))
    bag = read_bag(path)
    assert bag["_types"] == {"/cmd_vel": "geometry_msgs/msg/Twist",
                             "/odom": "nav_msgs/msg/Odometry",
                             "/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
                             "/joint_states": "sensor_msgs/msg/JointState"}
    t = np.arange(26) / 25.0                      # 25 Hz on [0, 1]: 26 samples, T the last
    ns = 100 * 10**9 + np.round(t * 1e9).astype(np.int64)
    assert [m[0] for m in bag["/cmd_vel"]] == [*ns.tolist(), ns[-1] + 40_000_000]
    stop = bag["/cmd_vel"][-1][1]
    assert (stop.linear.x, stop.linear.y, stop.angular.z) == (0.0, 0.0, 0.0)
    assert [m[0] for m in bag["/odom"]] == ns.tolist()
    assert [m[0] for m in bag["/joint_states"]] == ns.tolist()
    for n, msg in bag["/odom"]:
        assert round(seconds(msg.header.stamp) * 1e9) == n
        assert msg.header.frame_id == "odom" and msg.child_frame_id == "base_link"
    for n, msg in bag["/joint_states"]:
        assert round(seconds(msg.header.stamp) * 1e9) == n and msg.name == ["a1", "a2"]
        np.testing.assert_array_equal(msg.position, mobile.x)
        np.testing.assert_array_equal(msg.velocity, [0.0, 0.0])
    [(n0, jt)] = bag["/joint_trajectory"]
    assert n0 == ns[0] and seconds(jt.header.stamp) == 100.0
    assert jt.header.frame_id == "base_link" and jt.joint_names == ["a1", "a2"]
    assert len(jt.points) == 26
    for point, tk in zip(jt.points, t, strict=True):
        assert seconds(point.time_from_start) == pytest.approx(tk, abs=1e-9)
        np.testing.assert_array_equal(point.positions, mobile.x)   # the static arm holds x
        np.testing.assert_array_equal(point.velocities, [0.0, 0.0])


def test_a_bags_metadata_says_what_the_motion_is(mobile: ek.SolveResult,
                                                 tmp_path: Path) -> None:
    """custom_data of metadata.yaml (rosbag2's key-value strings): the status, model, horizon
    and target of the table's header and the message file; a result that is not converged
    says so there too."""
    from ruamel.yaml import YAML  # rosbags' own YAML library

    def custom(path: Path) -> dict[str, object]:
        info = YAML(typ="safe").load((path / "metadata.yaml").read_text())
        return dict(info["rosbag2_bagfile_information"]["custom_data"])

    path = export.write_bag(mobile, tmp_path / "plan.bag")
    with Reader(path) as reader:  # the bag stays readable
        assert reader.message_count > 0
    about = custom(path)
    assert about["endoik.status"] == "converged"  # texts as they are, the rest as JSON
    assert about["endoik.model"] == mobile.problem.model.name
    assert json.loads(about["endoik.T"]) == mobile.problem.T
    assert json.loads(about["endoik.rows"]) == 51
    assert json.loads(about["endoik.target"]) == list(mobile.target)
    short = ek.solve(mobile.problem, (3.0, 2.5), max_iter=1)
    assert short.status == ek.Status.MAX_ITER
    assert custom(export.write_bag(short, tmp_path / "short.bag"))["endoik.status"] == "max_iter"


def test_bag_twists_replay_the_planned_motion(mobile: ek.SolveResult, tmp_path: Path) -> None:
    """The Twist commands integrated in the body frame (as a base controller would) give the
    planned poses on /odom and the unicycle's motion integrated here from u(t)."""
    bag = read_bag(export.write_bag(mobile, tmp_path / "plan.bag", rate=40))
    cmds = bag["/cmd_vel"][:-1]                    # the last is the stop
    t = np.array([n for n, _ in cmds]) * 1e-9
    tw = np.array([[m.linear.x, m.linear.y, m.angular.z] for _, m in cmds])
    np.testing.assert_allclose(tw[:, :2], np.column_stack([mobile.controls(t)[:, 0],
                                                           np.zeros(t.size)]), atol=1e-12)
    np.testing.assert_allclose(tw[:, 2], mobile.controls(t)[:, 1], atol=1e-12)
    spline = CubicSpline(t, tw)

    def body(tt: float, p: np.ndarray) -> list[float]:
        vx, vy, wz = spline(tt)
        return [math.cos(p[2]) * vx - math.sin(p[2]) * vy,
                math.sin(p[2]) * vx + math.cos(p[2]) * vy, wz]

    replay = solve_ivp(body, (0.0, 1.0), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12).y.T
    odom = np.array([[m.pose.pose.position.x, m.pose.pose.position.y,
                      2 * math.atan2(m.pose.pose.orientation.z, m.pose.pose.orientation.w)]
                     for _, m in bag["/odom"]])
    np.testing.assert_allclose(replay, odom, atol=2e-6)

    def unicycle(tt: float, q: np.ndarray) -> list[float]:
        v, w = mobile.controls([tt])[0]
        return [v * math.cos(q[2]), v * math.sin(q[2]), w]

    truth = solve_ivp(unicycle, (0.0, 1.0), [0.0, 0.0, 0.0], t_eval=t, rtol=1e-11,
                      atol=1e-12).y.T
    np.testing.assert_allclose(odom, truth, atol=1e-8)


def test_car_steering_is_a_joint_state_with_its_rate(tmp_path: Path) -> None:
    """A posture that is not the platform's pose (the car's steering angle phi, driven by w)
    is a JointState with velocity w; the Twist's yaw rate is v tan(phi) / L."""
    pr = ek.Problem(kinematic_car(), ek.Basis.fourier(1, T=1.0), steps=100)
    res = ek.solve(pr, (1.0, 1.0, math.pi / 2), max_iter=3)
    bag = read_bag(export.write_bag(res, tmp_path / "car.bag", rate=20))
    assert "/joint_trajectory" not in bag
    t = np.arange(21) / 20.0
    phi = export.integrate_motion(pr, res.c, t)[:, 3]
    u = res.controls(t)
    states = bag["/joint_states"]
    assert [m.name for _, m in states] == [["phi"]] * 21
    np.testing.assert_allclose([m.position[0] for _, m in states], phi, atol=1e-12)
    np.testing.assert_allclose([m.velocity[0] for _, m in states], u[:, 1], atol=1e-12)
    wz = [m.angular.z for _, m in bag["/cmd_vel"][:-1]]
    np.testing.assert_allclose(wz, u[:, 0] * np.tan(phi) / 1.0, atol=1e-12)


def test_a_bag_is_written_whole_or_not_at_all(mobile: ek.SolveResult, tmp_path: Path) -> None:
    path = export.export(mobile, tmp_path / "plan.bag")          # the RK4 grid: 51 samples
    assert len(read_bag(path)["/odom"]) == 51
    export.export(mobile, path, rate=10)                          # a bag is replaced whole
    assert len(read_bag(path)["/odom"]) == 11
    (tmp_path / "other.bag").mkdir()
    (tmp_path / "other.bag" / "notes.txt").write_text("mine")
    with pytest.raises(ek.InvalidInputError, match="rosbag2 folder"):
        export.write_bag(mobile, tmp_path / "other.bag")
    assert [p.name for p in (tmp_path / "other.bag").iterdir()] == ["notes.txt"]
    with pytest.raises(ek.InvalidInputError, match="topics"):
        export.write_bag(mobile, tmp_path / "x.bag", topics={"cmd": "/c"})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.bag", "plan.bag"]


def test_cli_exports_a_bag(mobile: ek.SolveResult, tmp_path: Path) -> None:
    out = tmp_path / "plan.bag"
    args = ["solve", "unicycle-2r", "--target", "1,1.5", "--steps", "50", "--quiet",
            "--export", str(out), "--export-rate", "20"]
    res = CliRunner().invoke(cli, args, prog_name="endoik")
    assert res.exit_code == 0, res.output
    bag = read_bag(out)
    assert len(bag["/odom"]) == 21 and len(bag["/cmd_vel"]) == 22
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.bag"]
    res = CliRunner().invoke(cli, args, prog_name="endoik")        # again, over the bag
    assert res.exit_code == 0, res.output
    assert len(read_bag(out)["/odom"]) == 21


#: A quick solve of TIAGo's pose (the settings of tests/cli/test_cli_pose.py).
FAST = ("--inverse", "sri", "--kappa", "1e-3", "--step", "adaptive", "--h", "1",
        "--max-iter", "200", "--steps", "100", "-T", "2")


def test_pose_task_tables_have_named_columns_and_units(tmp_path: Path) -> None:
    args = ["solve", "tiago", "--target", "1.2", "0.6", "0.8", "0.1", "-0.2", "0.3", *FAST,
            "--json", str(tmp_path / "r.json"), "--export", str(tmp_path / "m.csv"),
            "--export", str(tmp_path / "m.parquet")]
    res = CliRunner().invoke(cli, _gather(args), prog_name="endoik")
    assert res.exit_code == 0, res.output
    lines = (tmp_path / "m.csv").read_text().splitlines()
    # the catalogue's TIAGo is a robot: its arm is driven (joints are postures, their rates
    # controls) by default
    assert lines[0].startswith("# endoik motion of tiago-driven: status converged")
    assert lines[1].startswith("# units: t [s], px [m], py [m], theta [rad], "
                               "torso_lift_joint [m], arm_1_joint [rad]")
    assert "v [m/s], w [rad/s], torso_lift_joint_rate [m/s], arm_1_joint_rate [rad/s]" \
        in lines[1]
    assert lines[1].endswith("ee_x [m], ee_y [m], ee_z [m], ee_qx [1], ee_qy [1], ee_qz [1], "
                             "ee_qw [1], ee_roll [rad], ee_pitch [rad], ee_yaw [rad]")
    df = pd.read_csv(tmp_path / "m.csv", comment="#")
    joints = ["torso_lift_joint", *(f"arm_{i}_joint" for i in range(1, 8))]
    rates = [f"{j}_rate" for j in joints]
    assert list(df.columns) == ["t", "px", "py", "theta", *joints, "v", "w", *rates, "ee_x",
                                "ee_y", "ee_z", "ee_qx", "ee_qy", "ee_qz", "ee_qw", "ee_roll",
                                "ee_pitch", "ee_yaw"]
    pose = np.array(json.loads((tmp_path / "r.json").read_text())["pose"])  # the pose at T
    end = df.iloc[-1]
    np.testing.assert_allclose(end[["ee_x", "ee_y", "ee_z"]], pose[:3, 3], atol=1e-12)
    x, y, z, w = end[["ee_qx", "ee_qy", "ee_qz", "ee_qw"]]
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    np.testing.assert_allclose(R, pose[:3, :3], atol=1e-12)       # the quaternion's rotation
    np.testing.assert_allclose(end[["ee_roll", "ee_pitch", "ee_yaw"]], (0.1, -0.2, 0.3),
                               atol=1e-6)                          # the target's rpy
    schema = pq.read_schema(tmp_path / "m.parquet")
    assert schema.field("ee_qw").metadata == {b"unit": b"1"}
    assert schema.field("torso_lift_joint").metadata == {b"unit": b"m"}
    meta = json.loads(schema.metadata[b"endoik"])
    assert meta["units"]["arm_1_joint"] == "rad" and meta["model"] == "tiago-driven"
    back = pd.read_parquet(tmp_path / "m.parquet")
    pd.testing.assert_frame_equal(back, df, check_exact=False, rtol=0, atol=1e-15)




@pytest.mark.slow
def test_a_driven_arm_moves_in_the_joint_trajectory(tmp_path: Path) -> None:
    """A driven arm (tests/integration/test_robots.py's two-link URDF and basis, so the
    kernels of its
    slow test, compiled once for both): the JointTrajectory's positions are
    the joints integrated here from their rate controls, its velocities those controls; the
    table's units follow the joint kinds (m for the prismatic lift, rad for the swing)."""
    from endoik.models import from_urdf, start_posture
    from endoik.problem.tasks import pose_from_xyz_rpy

    (tmp_path / "two.urdf").write_text(TWO_LINKS)
    model = from_urdf(tmp_path / "two.urdf", tip="tool", arm="driven", task="pose")
    q0 = start_posture(model, [0.3, -0.2, 0.4], {"swing": 0.1})
    pr = ek.Problem(model, ek.Basis.fourier(1, T=2.0), q0=q0, steps=400)
    res = ek.solve(pr, pose_from_xyz_rpy([0.8, 0.1, 0.5], [0.0, 0.0, 0.0]), max_iter=2)
    bag = read_bag(export.write_bag(res, tmp_path / "arm.bag", rate=10))
    [(_, jt)] = bag["/joint_trajectory"]
    assert jt.joint_names == ["lift", "swing"]
    t = np.array([seconds(p.time_from_start) for p in jt.points])
    np.testing.assert_allclose(t, np.arange(21) / 10.0, atol=1e-9)
    u = res.controls(t)

    def rhs(tt: float, z: np.ndarray) -> list[float]:
        return list(res.controls([tt])[0][2:])

    joints = solve_ivp(rhs, (0.0, 2.0), q0[3:], t_eval=t, rtol=1e-11, atol=1e-12).y.T
    np.testing.assert_allclose([p.positions for p in jt.points], joints, atol=1e-8)
    np.testing.assert_allclose([p.velocities for p in jt.points], u[:, 2:], atol=1e-12)
    np.testing.assert_allclose(jt.points[0].positions, q0[3:], atol=0)   # starts at q0
    units = export.units(res, rate=10)
    assert (units["lift"], units["swing"], units["lift_rate"], units["swing_rate"]) == \
        ("m", "rad", "m/s", "rad/s")
