"""The motion of a solution as data a robot can execute: tables (CSV, Parquet) and ROS messages.

:func:`export` writes the motion in the format its file name ends with (:data:`FORMATS`). The
concepts live in their own modules, and every name is importable from here as well:

- :mod:`endoik.io.motion`: :func:`motion`, the one sampling of the figures, the animation, the
  HTML view and every export (the RK4 grid of the solve, or ``rate=hz`` integrated again with
  SciPy), and :class:`Motion`, its samples.
- :mod:`endoik.io.tables`: the motion table (:func:`to_dataframe`, :func:`units`) as CSV or
  Parquet.
- :mod:`endoik.io.ros`: the ROS messages as JSON (:func:`ros_messages`, ``*.ros.json``) and the
  platform's body twist; :mod:`endoik.io.rosbag`: the rosbag2 folder (:func:`write_bag`).
- :mod:`endoik.io.record`: the JSON record of a result with its motion
  (:func:`result_record`, :func:`save_result`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from endoik.errors import InvalidInputError, InvalidTypeError
from endoik.io.atomic import replace_file
from endoik.io.motion import (
    MAX_ROWS,
    Motion,
    as_result,
    integrate_motion,
    motion,
    output_names,
    task_path,
    velocity,
)
from endoik.io.record import result_record, save_result, trajectory_record
from endoik.io.ros import TOPICS, arm_joint_names, body_twist, pose_indices, ros_messages, write_ros
from endoik.io.rosbag import is_bag, write_bag
from endoik.io.tables import task_table, to_dataframe, units, write_csv, write_parquet

__all__ = [
    "FORMATS",
    "MAX_ROWS",
    "TOPICS",
    "Motion",
    "arm_joint_names",
    "body_twist",
    "export",
    "format_of",
    "integrate_motion",
    "is_bag",
    "motion",
    "output_names",
    "pose_indices",
    "replace_file",
    "result_record",
    "ros_messages",
    "save_result",
    "task_path",
    "task_table",
    "to_dataframe",
    "trajectory_record",
    "units",
    "velocity",
    "write_bag",
    "write_csv",
    "write_parquet",
    "write_ros",
]

#: File name endings that :func:`export` writes, and what each holds.
FORMATS = {
    ".csv": "the motion table (to_dataframe) as CSV",
    ".parquet": "the motion table (to_dataframe) as Parquet",
    ".ros.json": "geometry_msgs/Twist commands and a trajectory_msgs/JointTrajectory (JSON)",
    ".bag": "a ROS 2 bag (rosbag2 folder, MCAP storage): cmd_vel, odom, joint_trajectory, "
            "joint_states",
}


def format_of(path: Path) -> str:
    """The ending of ``path`` that names its format: a key of :data:`FORMATS`, else its suffix.

    Parameters
    ----------
    path : Path
        A file name.

    Returns
    -------
    str
        ``".ros.json"`` for ``plan.ros.json``, ``".csv"`` for ``plan.CSV``, ``".txt"`` for
        ``plan.txt``.
    """
    name = path.name.lower()
    return next((s for s in FORMATS if name.endswith(s)), path.suffix.lower())


def export(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write the motion to ``path`` in the format its name ends with (see :data:`FORMATS`).

    ``.csv``, ``.parquet`` (the table of :func:`to_dataframe`), ``.ros.json``
    (:func:`ros_messages`) or ``.bag`` (a rosbag2 folder, :func:`write_bag`).

    Parameters
    ----------
    result : SolveResult
        The solution whose motion is written.
    path : str or PathLike
        The file (or bag folder) name; its ending chooses the format.
    rate : float, optional
        Samples per second (the motion integrated again, :func:`motion`); None: the RK4 grid.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InvalidTypeError
        ``result`` is not a solve's result, or ``path`` is not a file name.
    InvalidInputError
        ``path`` ends in no format of :data:`FORMATS`, or cannot be written.
    """
    result = as_result(result)
    if not isinstance(path, str | os.PathLike):
        raise InvalidTypeError("path", path, "a file name")
    p = Path(path)
    kind = format_of(p)
    writers = {".csv": write_csv, ".parquet": write_parquet, ".ros.json": write_ros,
               ".bag": write_bag}
    if kind not in writers:
        raise InvalidInputError("path", str(p), "a file name ending in "
                                + ", ".join(FORMATS))
    return writers[kind](result, p, rate)

