"""The motion of a solution as data a robot can execute: tables (CSV, Parquet) and ROS messages.

One sampling function, :func:`motion`, gives the samples that the figures, the animation, the
HTML view and every export share: by default the RK4 grid ``t_k = k T / steps`` of the solve,
or, with ``rate=hz``, a uniform grid on which the platform's equation ``q' = G(q) u(t)`` (eq. 1)
is integrated again with SciPy (not interpolated).

The arm's joints: in the paper's formulation the joints ``x`` are static (the part of
``c = (lambda, x)`` that is not a control coefficient), so they appear as constant columns; the
arm holds them over the whole motion. A driven arm's joints are states, so they are among the
posture columns ``q``.

Column order of :func:`to_dataframe`: ``t``, the posture (the model's q names), the controls
(u names), the arm joints (x names), the task coordinates. For a spatial task (URDF and DH
arms, TIAGo, the UR5) the task columns are the end effector's pose, named: ``ee_x, ee_y,
ee_z`` (metres), the orientation as a unit quaternion ``ee_qx, ee_qy, ee_qz, ee_qw`` (scalar
last, as ROS writes it) and as URDF's fixed-axis ``ee_roll, ee_pitch, ee_yaw`` (radians), and
``ee_yaw`` for a yaw component; any other task keeps its raw coordinates ``y0 .. y{r-1}`` (or
the model's output names). :func:`units` gives each column's unit (from ``Model.units``; an
empty text where the model declares none); CSV files state them in ``#`` comment lines above
the header, Parquet files in each field's metadata (``unit``) and in the schema's metadata
(``endoik``, a JSON object).

ROS 2: :func:`write_bag` writes a rosbag2 folder (MCAP storage, with the ``rosbags`` package;
no ROS installation is needed) holding the platform's ``geometry_msgs/msg/Twist`` commands on
``/cmd_vel``, its planned pose as ``nav_msgs/msg/Odometry`` on ``/odom``, the arm's motion as
one ``trajectory_msgs/msg/JointTrajectory`` on ``/joint_trajectory`` and the planned joint
states as ``sensor_msgs/msg/JointState`` on ``/joint_states``. :func:`ros_messages` is a JSON
view of the same messages (``*.ros.json``).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidInputError, InvalidTypeError
from endoik.solve.result import finite

__all__ = [
    "FORMATS",
    "TOPICS",
    "Motion",
    "body_twist",
    "export",
    "integrate_motion",
    "motion",
    "result_record",
    "ros_messages",
    "save_result",
    "task_table",
    "to_dataframe",
    "trajectory_record",
    "units",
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
#: Most rows of a resampled motion.
MAX_ROWS = 2_000_000
#: Topics of :func:`write_bag`, by what they carry.
TOPICS = {"cmd_vel": "/cmd_vel", "odom": "/odom", "joint_trajectory": "/joint_trajectory",
          "joint_states": "/joint_states"}


@dataclass(frozen=True)
class Motion:
    """Samples of a solution's motion: ``t`` (N,), posture ``q`` (N, n), controls ``u``
    (N, m), arm joints ``x`` (N, p) and task coordinates ``y = k(q, x)`` (N, r), with the
    column names of each part."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    q_names: tuple[str, ...]
    u_names: tuple[str, ...]
    x_names: tuple[str, ...]
    y_names: tuple[str, ...]

    @property
    def columns(self) -> list[str]:
        """Column names in table order: ``t``, q, u, x, y."""
        return ["t", *self.q_names, *self.u_names, *self.x_names, *self.y_names]

    def table(self) -> NDArray[np.float64]:
        """The samples as one array (N, 1 + n + m + p + r) in :attr:`columns` order."""
        return np.column_stack([self.t, self.q, self.u, self.x, self.y])

    def __len__(self) -> int:
        return int(self.t.shape[0])

    def take(self, index: Any) -> Motion:
        """The samples at ``index`` (an integer array or a slice)."""
        return Motion(t=self.t[index], q=self.q[index], u=self.u[index], x=self.x[index],
                      y=self.y[index], q_names=self.q_names, u_names=self.u_names,
                      x_names=self.x_names, y_names=self.y_names)


def _result(result: Any) -> Any:
    from endoik.solve.result import SolveResult

    if not isinstance(result, SolveResult):
        raise InvalidTypeError("result", result, "an endoik.SolveResult")
    return result


def output_names(model: Any) -> tuple[str, ...]:
    """Names of the task coordinates: the model's own (``output_names``) or ``y0 .. y{r-1}``.

    A name that is already a posture, control or joint name gets the prefix ``y_``.
    """
    names = getattr(model, "output_names", None)
    out = [str(s) for s in names] if names and len(names) == model.r else \
        [f"y{i}" for i in range(model.r)]
    taken = {"t", *map(str, model.q), *map(str, model.u), *map(str, model.x)}
    return tuple(f"y_{s}" if s in taken else s for s in out)


@lru_cache(maxsize=64)
def _numeric(model: Any, what: str) -> Callable[..., Any]:
    """A NumPy function of the model: ``"f"`` -> ``G(q) u`` of (q, u), ``"k"`` -> ``k(q, x)``."""
    import sympy as sp

    if what == "f":
        expr, args = model.f, [list(model.q), list(model.u)]
    else:
        expr, args = model.k, [list(model.q), list(model.x)]
    return sp.lambdify(args, list(expr.subs(model.params)), modules="numpy")


def _columns(values: Sequence[Any], size: int, count: int) -> NDArray[np.float64]:
    """The outputs of a lambdified list, each broadcast to ``count`` samples, as (count, size)."""
    out = np.empty((count, size))
    for i, val in enumerate(values):
        out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (count,))
    return out


def task_path(model: Any, q: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Task coordinates ``y = k(q, x)``, eq. (1), at N samples: q (N, n), x (N, p) -> (N, r)."""
    N = q.shape[0]
    vals = _numeric(model, "k")(list(q.T), list(x.T))
    return _columns(vals, model.r, N)


def velocity(model: Any, q: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Posture velocity ``q' = G(q) u``, eq. (1), at N samples: q (N, n), u (N, m) -> (N, n)."""
    N = q.shape[0]
    if model.n == 0:
        return np.zeros((N, 0))
    vals = _numeric(model, "f")(list(q.T), list(u.T))
    return _columns(vals, model.n, N)


def _grid(T: float, rate: float) -> NDArray[np.float64]:
    count = math.floor(T * rate * (1.0 + 1e-12)) + 1
    if count > MAX_ROWS:
        raise InvalidInputError("rate", rate, f"at most {MAX_ROWS / T:.6g} Hz for T = {T:g} "
                                f"(at most {MAX_ROWS} samples)")
    t = np.arange(count) / rate
    if T - t[-1] > 1e-9 * max(T, 1.0):
        t = np.append(t, T)
    else:
        t[-1] = min(t[-1], T)
    return t


def integrate_motion(problem: Any, c: Any, t: Any, *, rtol: float = 1e-10,
                     atol: float = 1e-12) -> NDArray[np.float64]:
    """Posture ``q(t)`` of eq. (1) under ``u(t) = P(t) lambda``, integrated with SciPy (DOP853)
    at the increasing times ``t`` in ``[0, T]``, shape (len(t), n).

    Independent of the RK4 grid of the solve: a piecewise-constant basis is integrated piece
    by piece, every other basis in one pass.
    """
    from scipy.integrate import solve_ivp

    ts = v.times("t", t)
    c = problem.config(c)
    n = problem.n
    if n == 0:
        return np.zeros((ts.size, 0))
    if ts.size and (ts[0] < 0 or ts[-1] > problem.T * (1 + 1e-12) or np.any(np.diff(ts) < 0)):
        raise InvalidInputError("t", f"times in [{ts.min():g}, {ts.max():g}]",
                                f"increasing times in [0, T = {problem.T:g}]")
    f = _numeric(problem.model, "f")
    basis = problem.basis
    if basis.kind in ("piecewise", "piecewise_constant"):
        edges = np.linspace(0.0, problem.T, basis.size + 1)
    else:
        edges = np.array([0.0, problem.T])
    out = np.empty((ts.size, n))
    q = np.array(problem.q0, dtype=np.float64)
    rhs: Callable[[float, NDArray[np.float64]], Any]
    for a, b in itertools.pairwise(edges):
        inside = (ts >= a) & ((ts < b) | (b == edges[-1]))
        if basis.kind in ("piecewise", "piecewise_constant"):
            u_piece = problem.controls(c, [0.5 * (a + b)])[0]

            def rhs_piece(_t: float, qq: NDArray[np.float64], u_piece: Any = u_piece) -> Any:
                return np.asarray(f(list(qq), list(u_piece)), dtype=np.float64)

            rhs = rhs_piece
        else:
            def rhs_time(tt: float, qq: NDArray[np.float64]) -> Any:
                return np.asarray(f(list(qq), list(problem.controls(c, [tt])[0])),
                                  dtype=np.float64)

            rhs = rhs_time
        t_seg = np.unique(np.append(ts[inside], b))
        sol = solve_ivp(rhs, (a, b), q, method="DOP853", rtol=rtol, atol=atol, t_eval=t_seg)
        if not sol.success or sol.y.shape[1] != t_seg.size:
            raise InvalidInputError("c", "a motion the integrator could not follow",
                                    f"a motion integrable on [0, T] ({sol.message})")
        out[inside] = sol.y.T[np.searchsorted(t_seg, ts[inside])]
        q = sol.y[:, -1]
    return out


def motion(result: Any, rate: float | None = None) -> Motion:
    """The solution's motion as samples; the one sampling of figures, animation and exports.

    ``rate=None``: the RK4 grid of the solve (``problem.steps + 1`` samples, the trajectory
    of :attr:`~endoik.SolveResult.trajectory`). ``rate=hz``: the uniform times ``k / hz`` in
    ``[0, T]`` (and T itself when it is not a multiple of ``1 / hz``, so the last sample is the
    motion's end), where the posture is integrated again by :func:`integrate_motion`. A
    stationary arm (n = 0) has one sample, at t = 0.
    """
    result = _result(result)
    pr = result.problem
    model = pr.model
    lam_x = pr.split(result.c)
    xs = lam_x[1]
    if rate is None or model.n == 0:
        if rate is not None:
            v.real("rate", rate, low=0.0, low_open=True)
        tr = result.trajectory
        t, q, y = np.asarray(tr.t), np.asarray(tr.q), np.asarray(tr.y)
        u = np.asarray(tr.u) if model.n else np.zeros((t.size, 0))
    else:
        rate = v.real("rate", rate, low=0.0, low_open=True)
        t = _grid(pr.T, rate)
        q = integrate_motion(pr, result.c, t)
        u = pr.controls(result.c, t)
        y = task_path(model, q, np.tile(xs, (t.size, 1)))
    x = np.tile(xs, (t.size, 1))
    return Motion(t=t.copy(), q=q.copy(), u=u.copy(), x=x, y=y.copy(),
                  q_names=tuple(map(str, model.q)), u_names=tuple(map(str, model.u)),
                  x_names=tuple(map(str, model.x)), y_names=output_names(model))


def _meta(result: Any, mo: Motion, rate: float | None) -> dict[str, Any]:
    pr = result.problem
    compile_s = getattr(result, "compile_s", None)
    return {
        "model": pr.model.name, "status": str(result.status), "T": float(pr.T),
        "samples": "rk4-grid" if rate is None else f"integrated at {float(rate):g} Hz",
        "rate_hz": None if rate is None else float(rate), "rows": len(mo),
        "target": [float(a) for a in result.target],
        "time_s": float(result.time_s),
        "compile_s": None if compile_s is None else float(compile_s),
    }


def task_table(model: Any, y: NDArray[np.float64]
               ) -> tuple[tuple[str, ...], NDArray[np.float64], tuple[str, ...]]:
    """The task coordinates of N samples as a person reads them: names, values (N, k), units.

    A spatial task (``Model.task`` built by :meth:`endoik.problem.tasks.Task.of`: URDF and DH arms)
    gives the end effector's position ``ee_x, ee_y, ee_z`` (m), for a rotation its unit
    quaternion ``ee_qx, ee_qy, ee_qz, ee_qw`` (scalar last) and URDF's fixed-axis
    ``ee_roll, ee_pitch, ee_yaw`` (rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), for a yaw
    component ``ee_yaw`` (rad). Any other task: its raw coordinates with :func:`output_names`
    and the units the model gives them (none).

    Examples
    --------
    >>> from endoik.models import unicycle_2r
    >>> task_table(unicycle_2r(), np.zeros((1, 2)))[0]
    ('y0', 'y1')
    """
    from scipy.spatial.transform import Rotation

    y = np.asarray(y, dtype=np.float64).reshape(-1, model.r)
    task = getattr(model, "task", None)
    comps = getattr(task, "components", None) or ()
    spatial = comps and all((c.kind == "linear" and c.name in ("x", "y", "z"))
                            or c.kind in ("yaw", "rotation") for c in comps)
    if not spatial:
        names = output_names(model)
        return names, y, tuple(model.units.get(nm, "") for nm in names)
    cols: list[NDArray[np.float64]] = []
    names_out: list[str] = []
    units_out: list[str] = []
    for c in comps:
        if c.kind == "linear":
            cols.append(y[:, c.raw])
            names_out.append(f"ee_{c.name}")
            units_out.append("m")
        elif c.kind == "yaw":
            cols.append(np.arctan2(y[:, c.raw + 1], y[:, c.raw]))
            names_out.append("ee_yaw")
            units_out.append("rad")
        else:
            R = y[:, c.raw:c.raw + 9].reshape(-1, 3, 3)
            rot = Rotation.from_matrix(R)
            quat = rot.as_quat()  # (x, y, z, w)
            rpy = rot.as_euler("xyz")  # extrinsic x, y, z: R = Rz(yaw) Ry(pitch) Rx(roll)
            cols += [quat[:, i] for i in range(4)] + [rpy[:, i] for i in range(3)]
            names_out += ["ee_qx", "ee_qy", "ee_qz", "ee_qw", "ee_roll", "ee_pitch", "ee_yaw"]
            units_out += ["1"] * 4 + ["rad"] * 3
    taken = {"t", *map(str, model.q), *map(str, model.u), *map(str, model.x)}
    names_out = [f"y_{nm}" if nm in taken else nm for nm in names_out]
    return tuple(names_out), np.column_stack(cols), tuple(units_out)


def units(result: Any, rate: float | None = None) -> dict[str, str]:
    """The unit of every column of :func:`to_dataframe` (``t`` in s; postures, controls and
    joints from ``Model.units``; the task's from :func:`task_table`); ``""`` where the model
    declares none (its own units)."""
    return dict(to_dataframe(result, rate).attrs["units"])


def to_dataframe(result: Any, rate: float | None = None) -> Any:
    """The motion as a pandas table: one row per sample of :func:`motion`.

    Columns: ``t``, the posture (q names), the controls (u names), the arm joints (x names,
    constant for the paper's static arm), the task coordinates (:func:`task_table`: the end
    effector's position, quaternion and roll-pitch-yaw for a pose task). ``df.attrs`` holds the
    model name, status, horizon T, the sampling, the target and ``units`` (column -> unit).
    """
    import pandas as pd

    result = _result(result)
    model = result.problem.model
    mo = motion(result, rate)
    y_names, y_vals, y_units = task_table(model, mo.y)
    columns = ["t", *mo.q_names, *mo.u_names, *mo.x_names, *y_names]
    df = pd.DataFrame(np.column_stack([mo.t, mo.q, mo.u, mo.x, y_vals]), columns=columns)
    df.attrs.update(_meta(result, mo, rate))
    declared = model.units
    df.attrs["units"] = {"t": "s", **{nm: declared.get(nm, "") for nm in
                                      (*mo.q_names, *mo.u_names, *mo.x_names)},
                         **dict(zip(y_names, y_units, strict=True))}
    return df


def _atomic(path: Path, write: Callable[[Path], object], parameter: str = "path") -> Path:
    """Write through a temporary file beside ``path``, so that no half-written file is left."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise InvalidInputError(parameter, str(path), f"a writable file ({exc.strerror})"
                                ) from None
    try:
        write(Path(tmp))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except OSError as exc:
        raise InvalidInputError(parameter, str(path), f"a writable file ({exc.strerror})"
                                ) from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _suffix(path: Path) -> str:
    name = path.name.lower()
    return next((s for s in FORMATS if name.endswith(s)), path.suffix.lower())


def write_csv(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`to_dataframe` as CSV (full float precision, a header row); returns the path.

    Above the header, ``#`` comment lines say what the table is (model, status, T, sampling)
    and the unit of each column (``# units: t [s], px [m], ...``); read it back with
    ``pandas.read_csv(path, comment="#")``.
    """
    df = to_dataframe(result, rate)
    a = df.attrs
    head = (f"# endoik motion of {a['model']}: status {a['status']}, T = {a['T']:g} s, "
            f"{a['rows']} samples ({a['samples']})\n"
            "# units: " + ", ".join(f"{c} [{u or '-'}]" for c, u in a["units"].items()) + "\n")

    def write(p: Path) -> None:
        with open(p, "w", newline="") as fh:
            fh.write(head)
            df.to_csv(fh, index=False)

    return _atomic(Path(path), write)


def write_parquet(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`to_dataframe` as Parquet (pyarrow); returns the path.

    ``df.attrs`` is kept (pandas reads it back), each field's metadata holds its ``unit`` and
    the schema's metadata key ``endoik`` holds the attributes and units as JSON.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    df = to_dataframe(result, rate)
    table = pa.Table.from_pandas(df, preserve_index=False)
    col_units = df.attrs["units"]
    fields = [f.with_metadata({"unit": col_units.get(f.name, "")}) for f in table.schema]
    meta = dict(table.schema.metadata or {})
    meta[b"endoik"] = json.dumps(dict(df.attrs)).encode()
    table = table.cast(pa.schema(fields, metadata=meta))
    return _atomic(Path(path), lambda p: pq.write_table(table, p))


# --- ROS messages -----------------------------------------------------------------------------
def _pose_indices(model: Any) -> tuple[int, int, int] | None:
    """Indices in q of the platform's x, y and heading (see
    :func:`~endoik.models.platforms.planar_pose`)."""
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
    """
    pose = _pose_indices(model)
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
class _RosPlan:
    """The samples every ROS message is made of (one computation for the bag and its JSON
    view): times ``t`` (N,); the body twist (N, 3) and the world pose ``x, y, heading`` (N, 3)
    of a planar platform (None otherwise) with the twist's mapping; the joints (arm joints and
    the platform's postures that are not its pose, such as a car's steering angle): names,
    positions and velocities (N, j); the arm's joint names (the JointTrajectory's)."""

    mo: Motion
    twist: NDArray[np.float64] | None
    pose: NDArray[np.float64] | None
    mapping: str
    names: list[str]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    arm: list[str]


def _ros_plan(result: Any, rate: float | None) -> _RosPlan:
    model = result.problem.model
    mo = motion(result, rate)
    N = len(mo)
    tw = body_twist(model, mo.q, mo.u) if model.n else None
    pose = None
    used: set[int] = set()
    ip = _pose_indices(model)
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
    return _RosPlan(mo=mo, twist=None if tw is None else tw[0], pose=pose,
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
    """
    result = _result(result)
    plan = _ros_plan(result, rate)
    mo = plan.mo
    out: dict[str, Any] = {"format": "endoik-ros", "version": 2, **_meta(result, mo, rate),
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
    """Write :func:`ros_messages` as JSON (``*.ros.json``); returns the path."""
    data = ros_messages(result, rate)
    return _atomic(Path(path), lambda p: p.write_text(json.dumps(data, indent=1)))


@lru_cache(maxsize=1)
def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _is_bag(path: Path) -> bool:
    """Whether ``path`` is a rosbag2 folder (what :func:`write_bag` may replace)."""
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
    import shutil

    from rosbags.rosbag2 import StoragePlugin, Writer

    result = _result(result)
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
    if path.exists() and not _is_bag(path):
        raise InvalidInputError("path", str(path), "a new folder name or an existing rosbag2 "
                                "folder (it holds something else)")
    plan = _ros_plan(result, rate)
    ts = _typestore()
    T = ts.types
    t0 = round(start * 1e9)
    ns = [t0 + round(float(t) * 1e9) for t in plan.mo.t]

    def stamp(n: int) -> Any:
        return T["builtin_interfaces/msg/Time"](sec=n // 1_000_000_000, nanosec=n % 1_000_000_000)

    def header(n: int, frame: str) -> Any:
        return T["std_msgs/msg/Header"](stamp=stamp(n), frame_id=frame)

    def vec(a: float, b: float, c: float) -> Any:
        return T["geometry_msgs/msg/Vector3"](x=float(a), y=float(b), z=float(c))

    def twist(a: Any) -> Any:
        return T["geometry_msgs/msg/Twist"](linear=vec(a[0], a[1], 0.0),
                                            angular=vec(0.0, 0.0, a[2]))

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        scratch = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
    except OSError as exc:
        raise InvalidInputError("path", str(path), f"a writable folder ({exc.strerror})"
                                ) from None
    try:
        bag = scratch / "bag"
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            def put(topic: str, msg: Any, n: int) -> None:
                w.write(conns[topic], n, ts.serialize_cdr(msg, msg.__msgtype__))

            conns: dict[str, Any] = {}
            kinds = {"cmd_vel": "geometry_msgs/msg/Twist", "odom": "nav_msgs/msg/Odometry",
                     "joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
                     "joint_states": "sensor_msgs/msg/JointState"}
            want = [k for k in kinds if (k in ("cmd_vel", "odom") and plan.twist is not None)
                    or (k == "joint_trajectory" and plan.arm)
                    or (k == "joint_states" and plan.names)]
            for key in want:
                conns[key] = w.add_connection(names[key], kinds[key], typestore=ts)
            if plan.twist is not None and plan.pose is not None:
                dt = float(plan.mo.t[1] - plan.mo.t[0]) if len(plan.mo) > 1 else 1.0
                for n, a in zip(ns, plan.twist, strict=True):
                    put("cmd_vel", twist(a), n)
                put("cmd_vel", twist((0.0, 0.0, 0.0)), ns[-1] + round(dt * 1e9))
                cov = np.zeros(36)
                for n, a, (x, y, th) in zip(ns, plan.twist, plan.pose, strict=True):
                    quat = T["geometry_msgs/msg/Quaternion"](
                        x=0.0, y=0.0, z=float(np.sin(0.5 * th)), w=float(np.cos(0.5 * th)))
                    pose = T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
                        orientation=quat)
                    put("odom", T["nav_msgs/msg/Odometry"](
                        header=header(n, odom_frame), child_frame_id=frame_id,
                        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                                       covariance=cov),
                        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(a),
                                                                         covariance=cov)), n)
            if plan.arm:
                k = len(plan.arm)
                Duration = T["builtin_interfaces/msg/Duration"]
                points = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
                    positions=np.array(p[:k], dtype=np.float64),
                    velocities=np.array(vv[:k], dtype=np.float64),
                    accelerations=np.zeros(0), effort=np.zeros(0),
                    time_from_start=Duration(sec=(n - t0) // 1_000_000_000,
                                             nanosec=(n - t0) % 1_000_000_000))
                    for p, vv, n in zip(plan.position, plan.velocity, ns, strict=True)]
                put("joint_trajectory", T["trajectory_msgs/msg/JointTrajectory"](
                    header=header(t0, frame_id), joint_names=list(plan.arm), points=points), t0)
            if plan.names:
                for n, p, vv in zip(ns, plan.position, plan.velocity, strict=True):
                    put("joint_states", T["sensor_msgs/msg/JointState"](
                        header=header(n, frame_id), name=list(plan.names),
                        position=np.array(p, dtype=np.float64),
                        velocity=np.array(vv, dtype=np.float64), effort=np.zeros(0)), n)
        if path.exists():
            os.rename(path, scratch / "old")
        os.rename(bag, path)
    except OSError as exc:
        raise InvalidInputError("path", str(path), f"a writable folder ({exc.strerror})"
                                ) from None
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return path


def export(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write the motion to ``path`` in the format its name ends with (see :data:`FORMATS`):
    ``.csv``, ``.parquet`` (the table of :func:`to_dataframe`), ``.ros.json``
    (:func:`ros_messages`) or ``.bag`` (a rosbag2 folder, :func:`write_bag`). Returns the
    path."""
    result = _result(result)
    if not isinstance(path, str | os.PathLike):
        raise InvalidTypeError("path", path, "a file name")
    p = Path(path)
    kind = _suffix(p)
    writers = {".csv": write_csv, ".parquet": write_parquet, ".ros.json": write_ros,
               ".bag": write_bag}
    if kind not in writers:
        raise InvalidInputError("path", str(p), "a file name ending in "
                                + ", ".join(FORMATS))
    return writers[kind](result, p, rate)


# --- the trajectory of a saved result ---------------------------------------------------------
def trajectory_record(result: Any) -> dict[str, Any]:
    """The motion on the RK4 grid as JSON-ready lists with names: the ``trajectory`` of a saved
    result, enough to draw it again without the model (see :func:`endoik.viz.viewer.write_html`).

    Keys: ``t``; ``q``, ``u``, ``x``, ``y`` (lists of rows) with ``q_names``, ``u_names``,
    ``x_names``, ``y_names``, ``y_exprs`` (the task map k as text); ``points``: the chain's
    named points per sample (``{name: rows}``, from the model's ``points``; empty where the
    model has none); ``pose``: the indices in q of the platform's x, y and heading (None
    without a planar platform).
    """
    from endoik.viz.plotting import chain_path

    result = _result(result)
    mo = motion(result)
    chain = chain_path(result.problem.model, mo.q, mo.x)
    points: dict[str, Any] = {}
    if chain is not None:
        names, P = chain
        points = {name: P[:, j].tolist() for j, name in enumerate(names)}
    return {"t": mo.t.tolist(), "q": mo.q.tolist(), "u": mo.u.tolist(), "x": mo.x.tolist(),
            "y": mo.y.tolist(), "q_names": list(mo.q_names), "u_names": list(mo.u_names),
            "x_names": list(mo.x_names), "y_names": list(mo.y_names),
            "y_exprs": [str(e) for e in result.problem.model.k], "points": points,
            "pose": _pose_indices(result.problem.model)}


def result_record(result: Any) -> dict[str, Any]:
    """The result's :meth:`~endoik.SolveResult.to_dict` with its motion (``trajectory``, see
    :func:`trajectory_record`): what ``endoik solve --json`` writes and the view reads.

    Parameters
    ----------
    result : SolveResult
        A solve's result.

    Returns
    -------
    dict
        JSON-ready (non-finite numbers as None).

    Raises
    ------
    InvalidTypeError
        If ``result`` is not a solve's result.
    """
    result = _result(result)
    return finite({**result.to_dict(), "trajectory": trajectory_record(result)})


def save_result(result: Any, path: str | Path) -> Path:
    """Write :func:`result_record` as JSON, atomically (a temporary name renamed into place).

    Parameters
    ----------
    result : SolveResult
        A solve's result.
    path : str or Path
        The JSON file.

    Returns
    -------
    Path
        The file written.

    Examples
    --------
    >>> import endoik as ek, tempfile, pathlib
    >>> res = ek.solve(ek.models.chained_form(), (1, 1, 1), [0, 0, 1, 0, 0, 0, 0, 0])
    >>> path = save_result(res, pathlib.Path(tempfile.mkdtemp()) / "r.json")
    >>> path.suffix
    '.json'
    """
    record = json.dumps(result_record(result), indent=1, allow_nan=False)
    return _atomic(Path(path), lambda tmp: tmp.write_text(record))
