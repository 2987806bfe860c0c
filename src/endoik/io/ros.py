"""The motion as ROS messages: the platform's body twist, its planned pose and the arm's joints.

:func:`ros_messages` is a JSON view (``*.ros.json``) of the messages that
:func:`endoik.io.rosbag.write_bag` writes into a rosbag2 folder: the platform's
``geometry_msgs/msg/Twist`` commands, its planned pose, the arm's motion as one
``trajectory_msgs/msg/JointTrajectory`` and the planned joint states. One computation,
:func:`ros_plan`, gives the samples of both.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.io.atomic import replace_file
from endoik.io.motion import Motion, as_result, motion, motion_meta, velocity

__all__ = ["TOPICS", "RosPlan", "arm_joint_names", "body_twist", "pose_indices", "ros_messages",
           "ros_plan", "write_ros"]


#: Topics of :func:`write_bag`, by what they carry.
TOPICS = {"cmd_vel": "/cmd_vel", "odom": "/odom", "joint_trajectory": "/joint_trajectory",
          "joint_states": "/joint_states"}


def pose_indices(model: Any) -> tuple[int, int, int] | None:
    """Indices in q of the platform's x, y and heading (see
    :func:`~endoik.models.platforms.planar_pose`).

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    tuple of int or None
        ``(ix, iy, itheta)``, or None without a planar platform.
    """
    from endoik.models.platforms import planar_pose

    return planar_pose(model)


def _is_chained_form(model: Any) -> bool:
    import sympy as sp

    if model.n != 3 or model.m != 2:
        return False
    q = model.q
    return sp.simplify(model.G - sp.Matrix([[1, 0], [0, 1], [q[1], 0]])) == sp.zeros(3, 2)


def body_twist(model: Any, q: NDArray[np.float64], u: NDArray[np.float64]
               ) -> tuple[NDArray[np.float64], str] | None:
    """The platform's body twist ``(v_x, v_y, omega_z)`` (N, 3) at postures q (N, n) under
    controls u (N, m), and how it was obtained; None for a platform that is not planar.

    A platform whose posture has a planar position and heading (declared by the model's
    :class:`~endoik.models.platforms.Platform`, else read by the names ``px, py, theta``;
    also ``x, y`` and ``th``, ``heading``, ``yaw``, ``psi``) moves with the world velocity
    ``q' = G(q) u`` of eq. (1); its body twist is that velocity rotated into the platform's
    frame: ``v_x = cos(theta) px' + sin(theta) py'``, ``v_y = -sin(theta) px' + cos(theta) py'``,
    ``omega_z = theta'``. For a unicycle (differential drive) this is ``v_x = v``,
    ``omega_z = w``; for the kinematic car ``v_x = v``, ``omega_z = v tan(phi) / L``.
    The 3-state chained form ``(q1, q2, q3)`` is the unicycle in chained coordinates
    ``q1 = x``, ``q2 = tan(theta)``, ``q3 = y`` (valid for ``|theta| < pi/2``); its twist is that
    unicycle's: ``v_x = u1 sqrt(1 + q2^2)``, ``omega_z = u2 / (1 + q2^2)``.

    Parameters
    ----------
    model : Model
        The model.
    q : ndarray
        Postures (N, n).
    u : ndarray
        Controls (N, m).

    Returns
    -------
    tuple or None
        ``(twist, mapping)``: the twists (N, 3) and a text saying how they were obtained; None
        for a platform that is not planar.
    """
    pose = pose_indices(model)
    N = q.shape[0]
    if pose is not None:
        ix, iy, ith = pose
        qd = velocity(model, q, u)
        c, s = np.cos(q[:, ith]), np.sin(q[:, ith])
        tw = np.column_stack([c * qd[:, ix] + s * qd[:, iy], -s * qd[:, ix] + c * qd[:, iy],
                              qd[:, ith]])
        names = [str(model.q[i]) for i in pose]
        return tw, (f"body twist of the planar pose ({', '.join(names)}): linear.x, linear.y "
                    f"= d({names[0]}, {names[1]})/dt in the platform's frame, angular.z = "
                    f"d{names[2]}/dt")
    if _is_chained_form(model):
        w2 = 1.0 + q[:, 1] ** 2
        tw = np.column_stack([u[:, 0] * np.sqrt(w2), np.zeros(N), u[:, 1] / w2])
        return tw, ("chained form as a unicycle: x = q1, y = q3, theta = atan(q2); linear.x = "
                    "u1 sqrt(1 + q2^2), angular.z = u2 / (1 + q2^2)")
    return None


def _duration(t: float) -> dict[str, int]:
    """``builtin_interfaces/Duration`` of ``t`` seconds (``sec``, ``nanosec``)."""
    ns = round(float(t) * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _vec3(a: float, b: float, c: float) -> dict[str, float]:
    return {"x": float(a), "y": float(b), "z": float(c)}


def arm_joint_names(model: Any) -> tuple[list[str], list[int], list[int]]:
    """The arm's joints: names, their indices in x (static joints) and in q (driven joints).

    Driven joints are the posture coordinates named in ``model.limits`` or in
    ``model.arm_joints`` (where the model has them), and those driven by a control named
    after them (``joint_rate``, as :func:`~endoik.models.mount_chain` makes a driven arm).

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    tuple
        ``(names, ix, iq)``: the driven joints' names then the static ones', their indices in x
        and in q.
    """
    xs = [str(s) for s in model.x]
    qs = [str(s) for s in model.q]
    rates = {str(s) for s in model.u}
    driven = set(getattr(model, "arm_joints", None) or ()) | set(getattr(model, "limits", None)
                                                                 or {}) | \
        {s for s in qs if f"{s}_rate" in rates}
    iq = [i for i, s in enumerate(qs) if s in driven]
    return [qs[i] for i in iq] + xs, list(range(len(xs))), iq


@dataclass(frozen=True)
class RosPlan:
    """The samples every ROS message is made of (one computation for the bag and its JSON
    view): times ``t`` (N,); the body twist (N, 3) and the world pose ``x, y, heading`` (N, 3)
    of a planar platform (None otherwise) with the twist's mapping; the joints (arm joints and
    the platform's postures that are not its pose, such as a car's steering angle): names,
    positions and velocities (N, j); the arm's joint names (the JointTrajectory's).

    Parameters
    ----------
    mo : Motion
        The samples.
    twist, pose : ndarray or None
        Body twist (N, 3) and world pose (N, 3) of a planar platform.
    mapping : str
        How the twist was obtained (:func:`body_twist`).
    names : list of str
        The joints of the joint states.
    position, velocity : ndarray
        Their positions and velocities (N, j).
    arm : list of str
        The joints of the JointTrajectory (the first ``len(arm)`` of ``names``).
    """

    mo: Motion
    twist: NDArray[np.float64] | None
    pose: NDArray[np.float64] | None
    mapping: str
    names: list[str]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    arm: list[str]


def ros_plan(result: Any, rate: float | None) -> RosPlan:
    """The samples of the ROS messages of ``result``'s motion (:class:`RosPlan`): one
    computation for the bag and its JSON view.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    rate : float or None
        Samples per second; None: the RK4 grid.

    Returns
    -------
    RosPlan
        The samples of every message.
    """
    model = result.problem.model
    mo = motion(result, rate)
    N = len(mo)
    tw = body_twist(model, mo.q, mo.u) if model.n else None
    pose = None
    used: set[int] = set()
    ip = pose_indices(model)
    if ip is not None:
        pose = mo.q[:, list(ip)].copy()
        used = set(ip)
    elif tw is not None:  # the chained form as a unicycle: (x, y, theta) = (q1, q3, atan q2)
        pose = np.column_stack([mo.q[:, 0], mo.q[:, 2], np.arctan(mo.q[:, 1])])
        used = {0, 1, 2}
    arm, ix, iq = arm_joint_names(model)
    qd = velocity(model, mo.q, mo.u) if model.n else np.zeros((N, 0))
    rest = [i for i in range(model.n) if i not in used and i not in iq] if pose is not None \
        else []
    position = np.column_stack([mo.q[:, iq], mo.x[:, ix], mo.q[:, rest]])
    vel = np.column_stack([qd[:, iq], np.zeros((N, len(ix))), qd[:, rest]])
    names = [*arm, *(str(model.q[i]) for i in rest)]
    return RosPlan(mo=mo, twist=None if tw is None else tw[0], pose=pose,
                    mapping="" if tw is None else tw[1], names=names, position=position,
                    velocity=vel, arm=arm)


def ros_messages(result: Any, rate: float | None = None, *, frame_id: str = "base_link"
                 ) -> dict[str, Any]:
    """The motion as ROS messages, JSON-ready: a view of the messages of :func:`write_bag`.

    ``cmd_vel``: the platform's velocity commands, ``geometry_msgs/msg/Twist`` in the
    platform's frame (see :func:`body_twist`), one per sample with its ``time_from_start``
    (``builtin_interfaces/Duration``); the commands are samples of the continuous controls
    ``u(t)``: publish each at its time (or interpolate between them), and a zero Twist after
    the last. None when the platform is not planar (the raw ``controls`` are always there).
    ``joint_trajectory``: the arm as a ``trajectory_msgs/msg/JointTrajectory`` (joint names,
    points with positions, velocities and time_from_start); the paper's static joints are
    held, with zero velocities; None without an arm. Each ``twist`` and the
    ``joint_trajectory`` load into their messages as they are (for example with
    ``rosidl_runtime_py.set_message_fields``). ``topics``: the bag's topic of each.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    rate : float, optional
        Samples per second; None: the RK4 grid.
    frame_id : str
        The platform's frame.

    Returns
    -------
    dict
        JSON-ready messages.

    Raises
    ------
    InvalidTypeError
        ``result`` is not a solve's result.
    """
    result = as_result(result)
    plan = ros_plan(result, rate)
    mo = plan.mo
    out: dict[str, Any] = {"format": "endoik-ros", "version": 2, **motion_meta(result, mo, rate),
                           "topics": dict(TOPICS)}
    stamps = [_duration(t) for t in mo.t]
    if plan.twist is None:
        out["cmd_vel"] = None
    else:
        out["cmd_vel"] = {
            "type": "geometry_msgs/msg/Twist", "frame_id": frame_id, "mapping": plan.mapping,
            "commands": [{"time_from_start": st, "twist": {"linear": _vec3(a[0], a[1], 0.0),
                                                           "angular": _vec3(0.0, 0.0, a[2])}}
                         for st, a in zip(stamps, plan.twist, strict=True)],
        }
    if plan.arm:
        k = len(plan.arm)
        out["joint_trajectory"] = {
            "type": "trajectory_msgs/msg/JointTrajectory",
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": frame_id},
            "joint_names": list(plan.arm),
            "points": [{"positions": p[:k].tolist(), "velocities": w[:k].tolist(),
                        "time_from_start": st}
                       for p, w, st in zip(plan.position, plan.velocity, stamps, strict=True)],
        }
    else:
        out["joint_trajectory"] = None
    out["controls"] = {"names": list(mo.u_names), "t": mo.t.tolist(), "u": mo.u.tolist()}
    return out


def write_ros(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`ros_messages` as JSON (``*.ros.json``); returns the path.

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    path : str or Path
        The file.
    rate : float, optional
        Samples per second; None: the RK4 grid.

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    InvalidInputError
        The file cannot be written.
    """
    data = ros_messages(result, rate)
    return replace_file(Path(path), lambda p: p.write_text(json.dumps(data, indent=1)))
