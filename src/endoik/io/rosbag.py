"""The motion as a ROS 2 bag: a rosbag2 folder with MCAP storage, written with ``rosbags``.

No ROS installation is needed. The bag holds the platform's ``geometry_msgs/msg/Twist``
commands on ``/cmd_vel``, its planned pose as ``nav_msgs/msg/Odometry`` on ``/odom``, the arm's
motion as one ``trajectory_msgs/msg/JointTrajectory`` on ``/joint_trajectory`` and the planned
joint states as ``sensor_msgs/msg/JointState`` on ``/joint_states`` (the samples of
:func:`endoik.io.ros.ros_plan`, those of the JSON view :func:`endoik.io.ros.ros_messages`).
"""

from __future__ import annotations

import json
import os
import tempfile
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError
from endoik.io.motion import as_result, motion_meta
from endoik.io.ros import TOPICS, RosPlan, ros_plan

__all__ = ["is_bag", "write_bag"]


@lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def is_bag(path: Path) -> bool:
    """Whether ``path`` is a rosbag2 folder (what :func:`write_bag` may replace).

    Parameters
    ----------
    path : Path
        A path.

    Returns
    -------
    bool
        True for a folder of ``metadata.yaml`` and storage files only.
    """
    return path.is_dir() and (path / "metadata.yaml").is_file() and all(
        p.is_file() and (p.name == "metadata.yaml" or p.suffix in (".mcap", ".db3"))
        for p in path.iterdir())


def write_bag(result: Any, path: str | Path, rate: float | None = None, *,
              start: float = 0.0, frame_id: str = "base_link", odom_frame: str = "odom",
              topics: dict[str, str] | None = None) -> Path:
    """Write the motion as a ROS 2 bag: a rosbag2 folder with MCAP storage (``rosbags``).

    The samples are those of :func:`motion` (the RK4 grid, or ``rate`` Hz integrated again);
    a sample at time ``t`` has the bag time and header stamp ``start + t`` (seconds since the
    epoch; default 0, so that stamps read as time from the start of the motion). Topics
    (rename them with ``topics``, a mapping of the keys of :data:`TOPICS`):

    - ``/cmd_vel``, ``geometry_msgs/msg/Twist``: the platform's body twist (:func:`body_twist`;
      frame ``frame_id``) at every sample, then one zero Twist a sample period after T (the
      stop); only for a planar platform.
    - ``/odom``, ``nav_msgs/msg/Odometry``: the planned pose of ``frame_id`` in ``odom_frame``
      (position ``x, y``, the heading as a quaternion about z) and its body twist, at every
      sample; only for a planar platform.
    - ``/joint_trajectory``, ``trajectory_msgs/msg/JointTrajectory``: one message at
      ``start`` (header frame ``frame_id``) with the arm's joints, positions and velocities
      at every sample (``time_from_start = t``); the paper's static joints are held, with zero
      velocities; only with an arm.
    - ``/joint_states``, ``sensor_msgs/msg/JointState``: the planned joint positions and
      velocities at every sample: the arm's joints and the platform's postures that are not
      its pose (a car's steering angle ``phi``).

    The bag's ``metadata.yaml`` says what the motion is in its ``custom_data``, as the table's
    header and the message file do (:func:`~endoik.io.motion.motion_meta` under
    ``endoik.<key>``: texts as they are, numbers, lists and null as JSON): ``endoik.status``
    first of all, so that a motion that is not converged is never mistaken for one.

    The bag is written in a temporary folder beside ``path`` and renamed onto it, so that no
    half-written bag is left; an existing rosbag2 folder at ``path`` is replaced, anything
    else there is refused.

    Parameters
    ----------
    result : SolveResult
        The solution whose motion is written.
    path : str or PathLike
        The bag's folder (``plan.bag``).
    rate : float, optional
        Samples per second (the motion integrated again, :func:`motion`); None: the RK4 grid.
    start : float
        Bag time of ``t = 0``, seconds since the epoch (``time.time()`` for now).
    frame_id, odom_frame : str
        The platform's frame (Twist, Odometry's child, the joint messages' headers) and the
        frame its planned pose is given in.
    topics : dict, optional
        Topic names by the keys of :data:`TOPICS`, each starting with ``/``.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InvalidInputError
        ``path`` exists and is not a rosbag2 folder, or cannot be written; ``rate``, ``start``
        or ``topics`` out of range.

    Examples
    --------
    >>> import endoik as ek
    >>> from endoik.models import unicycle_2r
    >>> res = ek.solve(ek.Problem(unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50),
    ...                (1.0, 1.5))                                      # doctest: +SKIP
    >>> write_bag(res, "plan.bag", rate=50)                            # doctest: +SKIP
    """
    result = as_result(result)
    path, names, t0 = _bag_options(path, start, frame_id, odom_frame, topics)
    plan = ros_plan(result, rate)
    # what the table's header and the message file say of the motion (its status above all)
    about = {f"endoik.{k}": a if isinstance(a, str) else json.dumps(a) for k, a in
             motion_meta(result, plan.mo, rate).items()}
    _BagMessages(_typestore(), t0, frame_id, odom_frame, about).replace(path, plan, names)
    return path


def _bag_options(path: Any, start: Any, frame_id: Any, odom_frame: Any,
                 topics: dict[str, str] | None) -> tuple[Path, dict[str, str], int]:
    """The checked options of :func:`write_bag`: the bag's folder (new, or a rosbag2 folder
    to replace), the topic names by the keys of :data:`TOPICS` and the bag time of ``t = 0``
    in nanoseconds."""
    if not isinstance(path, str | os.PathLike):
        raise InvalidTypeError("path", path, "a folder name")
    path = Path(path)
    start = v.real("start", start, low=0.0)
    for label, frame in (("frame_id", frame_id), ("odom_frame", odom_frame)):
        if not isinstance(frame, str):
            raise InvalidTypeError(label, frame, "a frame name")
    names = dict(TOPICS)
    if topics is not None:
        unknown = sorted(set(topics) - set(TOPICS))
        if unknown or not all(isinstance(t, str) and t.startswith("/") for t in topics.values()):
            raise InvalidInputError("topics", topics, "a mapping of "
                                    + ", ".join(TOPICS) + " to topic names starting with /")
        names.update(topics)
    if path.exists() and not is_bag(path):
        raise InvalidInputError("path", str(path), "a new folder name or an existing rosbag2 "
                                "folder (it holds something else)")
    return path, names, round(start * 1e9)


#: The message type of each topic of :data:`TOPICS`.
_KINDS = {"cmd_vel": "geometry_msgs/msg/Twist", "odom": "nav_msgs/msg/Odometry",
          "joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
          "joint_states": "sensor_msgs/msg/JointState"}


class _BagMessages:
    """The messages of one bag, made from the types of ``typestore``: stamps at ``t0`` plus a
    sample's time (nanoseconds), headers in the platform's frame or the odometry frame; the
    texts ``about`` the motion go to its metadata's ``custom_data``."""

    def __init__(self, typestore: Any, t0: int, frame_id: str, odom_frame: str,
                 about: dict[str, str]) -> None:
        self.ts = typestore
        self.T = typestore.types
        self.t0 = t0
        self.frame_id = frame_id
        self.odom_frame = odom_frame
        self.writer: Any = None
        self.conns: dict[str, Any] = {}
        self.about = about

    def stamp(self, n: int) -> Any:
        return self.T["builtin_interfaces/msg/Time"](sec=n // 1_000_000_000,
                                                     nanosec=n % 1_000_000_000)

    def header(self, n: int, frame: str) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self.stamp(n), frame_id=frame)

    def vec(self, a: float, b: float, c: float) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(a), y=float(b), z=float(c))

    def twist(self, a: Any) -> Any:
        return self.T["geometry_msgs/msg/Twist"](linear=self.vec(a[0], a[1], 0.0),
                                                 angular=self.vec(0.0, 0.0, a[2]))

    def put(self, topic: str, msg: Any, n: int) -> None:
        self.writer.write(self.conns[topic], n, self.ts.serialize_cdr(msg, msg.__msgtype__))

    def replace(self, path: Path, plan: RosPlan, names: dict[str, str]) -> None:
        """Write the bag in a scratch folder beside ``path``, then rename it onto ``path``
        (an existing bag there is moved aside and removed with the scratch folder)."""
        import shutil

        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            scratch = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
        except OSError as exc:
            raise InvalidInputError("path", str(path), f"a writable folder ({exc.strerror})"
                                    ) from None
        try:
            bag = scratch / "bag"
            self.write(bag, plan, names)
            if path.exists():
                os.rename(path, scratch / "old")
            os.rename(bag, path)
        except OSError as exc:
            raise InvalidInputError("path", str(path), f"a writable folder ({exc.strerror})"
                                    ) from None
        finally:
            shutil.rmtree(scratch, ignore_errors=True)

    def write(self, bag: Path, plan: RosPlan, names: dict[str, str]) -> None:
        """Write the rosbag2 folder ``bag``: a connection per topic the motion has, then the
        platform's commands and odometry, the arm's trajectory and the joint states."""
        from rosbags.rosbag2 import StoragePlugin, Writer

        ns = [self.t0 + round(float(t) * 1e9) for t in plan.mo.t]
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            self.writer, self.conns = w, {}
            for key, text in self.about.items():  # metadata.yaml's custom_data
                w.set_custom_data(key, text)
            want = [k for k in _KINDS if (k in ("cmd_vel", "odom") and plan.twist is not None)
                    or (k == "joint_trajectory" and plan.arm)
                    or (k == "joint_states" and plan.names)]
            for key in want:
                self.conns[key] = w.add_connection(names[key], _KINDS[key], typestore=self.ts)
            if plan.twist is not None and plan.pose is not None:
                self.platform(plan, ns)
            if plan.arm:
                self.trajectory(plan, ns)
            if plan.names:
                self.joint_states(plan, ns)

    def platform(self, plan: RosPlan, ns: list[int]) -> None:
        """``/cmd_vel`` at every sample and a zero Twist a sample period after T, then
        ``/odom`` (the planned pose and its body twist) at every sample."""
        T = self.T
        assert plan.twist is not None and plan.pose is not None
        dt = float(plan.mo.t[1] - plan.mo.t[0]) if len(plan.mo) > 1 else 1.0
        for n, a in zip(ns, plan.twist, strict=True):
            self.put("cmd_vel", self.twist(a), n)
        self.put("cmd_vel", self.twist((0.0, 0.0, 0.0)), ns[-1] + round(dt * 1e9))
        cov = np.zeros(36)
        for n, a, (x, y, th) in zip(ns, plan.twist, plan.pose, strict=True):
            quat = T["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=float(np.sin(0.5 * th)), w=float(np.cos(0.5 * th)))
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                orientation=quat)
            self.put("odom", T["nav_msgs/msg/Odometry"](
                header=self.header(n, self.odom_frame), child_frame_id=self.frame_id,
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=self.twist(a),
                                                                 covariance=cov)), n)

    def trajectory(self, plan: RosPlan, ns: list[int]) -> None:
        """One ``/joint_trajectory`` message at ``t0``: the arm's joints at every sample."""
        T, t0 = self.T, self.t0
        k = len(plan.arm)
        Duration = T["builtin_interfaces/msg/Duration"]
        points = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.array(p[:k], dtype=np.float64),
            velocities=np.array(vv[:k], dtype=np.float64),
            accelerations=np.zeros(0), effort=np.zeros(0),
            time_from_start=Duration(sec=(n - t0) // 1_000_000_000,
                                     nanosec=(n - t0) % 1_000_000_000))
            for p, vv, n in zip(plan.position, plan.velocity, ns, strict=True)]
        self.put("joint_trajectory", T["trajectory_msgs/msg/JointTrajectory"](
            header=self.header(t0, self.frame_id), joint_names=list(plan.arm), points=points),
            t0)

    def joint_states(self, plan: RosPlan, ns: list[int]) -> None:
        """``/joint_states`` at every sample: positions and velocities of every joint."""
        for n, p, vv in zip(ns, plan.position, plan.velocity, strict=True):
            self.put("joint_states", self.T["sensor_msgs/msg/JointState"](
                header=self.header(n, self.frame_id), name=list(plan.names),
                position=np.array(p, dtype=np.float64),
                velocity=np.array(vv, dtype=np.float64), effort=np.zeros(0)), n)
