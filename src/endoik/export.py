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
(u names), the arm joints (x names), the task coordinates (``y0 .. y{r-1}``, or the model's
output names where it has them). Units are the model's (SI and radians for the catalogue).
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

from . import _validate as v
from .errors import InvalidInputError, InvalidTypeError

__all__ = [
    "FORMATS",
    "Motion",
    "body_twist",
    "export",
    "integrate_motion",
    "motion",
    "ros_messages",
    "to_dataframe",
    "trajectory_record",
    "write_csv",
    "write_parquet",
    "write_ros",
]

#: File name endings that :func:`export` writes, and what each holds.
FORMATS = {
    ".csv": "the motion table (to_dataframe) as CSV",
    ".parquet": "the motion table (to_dataframe) as Parquet",
    ".ros.json": "geometry_msgs/Twist commands and a trajectory_msgs/JointTrajectory (JSON)",
}
#: Most rows of a resampled motion.
MAX_ROWS = 2_000_000
#: Posture names read as the platform's planar position and heading.
POSITION_NAMES = (("px", "py"), ("x", "y"))
HEADING_NAMES = ("theta", "th", "heading", "yaw", "psi")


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
    from .result import SolveResult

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
    for a, b in itertools.pairwise(edges):
        inside = (ts >= a) & ((ts < b) | (b == edges[-1]))
        if basis.kind in ("piecewise", "piecewise_constant"):
            u_piece = problem.controls(c, [0.5 * (a + b)])[0]

            def rhs(_t: float, qq: NDArray[np.float64], u_piece: Any = u_piece) -> Any:
                return np.asarray(f(list(qq), list(u_piece)), dtype=np.float64)
        else:
            def rhs(tt: float, qq: NDArray[np.float64]) -> Any:
                return np.asarray(f(list(qq), list(problem.controls(c, [tt])[0])),
                                  dtype=np.float64)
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


def to_dataframe(result: Any, rate: float | None = None) -> Any:
    """The motion as a pandas table: one row per sample of :func:`motion`.

    Columns: ``t``, the posture (q names), the controls (u names), the arm joints (x names,
    constant for the paper's static arm), the task coordinates (``y0 ..`` or the model's output
    names). ``df.attrs`` holds the model name, status, horizon T, the sampling and the target.
    """
    import pandas as pd

    result = _result(result)
    mo = motion(result, rate)
    df = pd.DataFrame(mo.table(), columns=mo.columns)
    df.attrs.update(_meta(result, mo, rate))
    return df


def _atomic(path: Path, write: Callable[[Path], None], parameter: str = "path") -> Path:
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
    """Write :func:`to_dataframe` as CSV (full float precision, a header row); returns the path."""
    df = to_dataframe(result, rate)
    return _atomic(Path(path), lambda p: df.to_csv(p, index=False))


def write_parquet(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`to_dataframe` as Parquet (pyarrow; ``df.attrs`` kept); returns the path."""
    df = to_dataframe(result, rate)
    return _atomic(Path(path), lambda p: df.to_parquet(p, index=False, engine="pyarrow"))


# --- ROS messages -----------------------------------------------------------------------------
def _pose_indices(model: Any) -> tuple[int, int, int] | None:
    names = [str(s) for s in model.q]
    for px, py in POSITION_NAMES:
        if px in names and py in names:
            ith = next((names.index(h) for h in HEADING_NAMES if h in names), None)
            if ith is not None:
                return names.index(px), names.index(py), ith
    return None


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

    A platform whose posture has a planar position and heading (``px, py, theta``; also
    ``x, y`` and ``th``, ``heading``, ``yaw``, ``psi``) moves with the world velocity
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
    ``model.arm_joints`` (where the model has them).
    """
    xs = [str(s) for s in model.x]
    qs = [str(s) for s in model.q]
    driven = set(getattr(model, "arm_joints", None) or ()) | set(getattr(model, "limits", None)
                                                                 or {})
    iq = [i for i, s in enumerate(qs) if s in driven]
    return [qs[i] for i in iq] + xs, list(range(len(xs))), iq


def ros_messages(result: Any, rate: float | None = None, *, frame_id: str = "base_link"
                 ) -> dict[str, Any]:
    """The motion as ROS messages, JSON-ready (no ROS installation needed).

    ``cmd_vel``: the platform's velocity commands, ``geometry_msgs/msg/Twist`` in the
    platform's frame (see :func:`body_twist`), one per sample with its ``time_from_start``
    (``builtin_interfaces/Duration``); the commands are samples of the continuous controls
    ``u(t)``: publish each at its time (or interpolate between them), and a zero Twist after
    the last. None when the platform is not planar (the raw ``controls`` are always there).
    ``joint_trajectory``: the arm as a ``trajectory_msgs/msg/JointTrajectory`` (joint names,
    points with positions, velocities and time_from_start); the paper's static joints are
    held, with zero velocities; None without an arm. Each ``twist`` and the
    ``joint_trajectory`` load into their messages as they are (for example with
    ``rosidl_runtime_py.set_message_fields``).
    """
    result = _result(result)
    model = result.problem.model
    mo = motion(result, rate)
    out: dict[str, Any] = {"format": "endoik-ros", "version": 1, **_meta(result, mo, rate)}
    stamps = [_duration(t) for t in mo.t]
    tw = body_twist(model, mo.q, mo.u) if model.n else None
    if tw is None:
        out["cmd_vel"] = None
    else:
        twist, how = tw
        out["cmd_vel"] = {
            "type": "geometry_msgs/msg/Twist", "frame_id": frame_id, "mapping": how,
            "commands": [{"time_from_start": st, "twist": {"linear": _vec3(a[0], a[1], 0.0),
                                                           "angular": _vec3(0.0, 0.0, a[2])}}
                         for st, a in zip(stamps, twist, strict=True)],
        }
    names, ix, iq = arm_joint_names(model)
    if names:
        qd = velocity(model, mo.q, mo.u) if iq else np.zeros((len(mo), 0))
        pos = np.column_stack([mo.q[:, iq], mo.x[:, ix]])
        vel = np.column_stack([qd[:, iq], np.zeros((len(mo), len(ix)))])
        out["joint_trajectory"] = {
            "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
            "joint_names": names,
            "points": [{"positions": p.tolist(), "velocities": w.tolist(),
                        "time_from_start": st} for p, w, st in zip(pos, vel, stamps,
                                                                   strict=True)],
        }
    else:
        out["joint_trajectory"] = None
    out["controls"] = {"names": list(mo.u_names), "t": mo.t.tolist(), "u": mo.u.tolist()}
    return out


def write_ros(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write :func:`ros_messages` as JSON (``*.ros.json``); returns the path."""
    data = ros_messages(result, rate)
    return _atomic(Path(path), lambda p: p.write_text(json.dumps(data, indent=1)))


def export(result: Any, path: str | Path, rate: float | None = None) -> Path:
    """Write the motion to ``path`` in the format its name ends with (see :data:`FORMATS`):
    ``.csv``, ``.parquet`` (the table of :func:`to_dataframe`) or ``.ros.json``
    (:func:`ros_messages`). Returns the path."""
    result = _result(result)
    if not isinstance(path, str | os.PathLike):
        raise InvalidTypeError("path", path, "a file name")
    p = Path(path)
    kind = _suffix(p)
    writers = {".csv": write_csv, ".parquet": write_parquet, ".ros.json": write_ros}
    if kind not in writers:
        raise InvalidInputError("path", str(p), "a file name ending in "
                                + ", ".join(FORMATS))
    return writers[kind](result, p, rate)


# --- the trajectory of a saved result ---------------------------------------------------------
def trajectory_record(result: Any) -> dict[str, Any]:
    """The motion on the RK4 grid as JSON-ready lists with names: the ``trajectory`` of a saved
    result, enough to draw it again without the model (see :func:`endoik.viewer.write_html`).

    Keys: ``t``; ``q``, ``u``, ``x``, ``y`` (lists of rows) with ``q_names``, ``u_names``,
    ``x_names``, ``y_names``, ``y_exprs`` (the task map k as text); ``points``: the chain's
    named points per sample (``{name: rows}``, from the model's ``points``; empty where the
    model has none).
    """
    from .plotting import chain_path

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
            "y_exprs": [str(e) for e in result.problem.model.k], "points": points}
