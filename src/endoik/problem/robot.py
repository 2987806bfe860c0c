"""What makes a model a robot: its speed limits, its home, and the state a motion starts from.

A model of eq. (1) built from a robot description (:func:`endoik.models.from_urdf`,
:func:`~endoik.models.from_dh`, the catalogue's ``tiago`` and ``ur5-car``) carries a
:class:`Robot` in ``Model.robot``. A :class:`~endoik.Problem` on such a model takes the
robot's defaults: its joint limits (``Model.limits``) as :class:`~endoik.JointLimits`, its
velocity limits as bounds on the controls (or, with ``T="auto"``, as the limits the motion is
timed to, see :func:`endoik.retime`), the arm driven from a :class:`State`, and a
rest-to-rest basis (:meth:`endoik.Basis.at_rest`). The paper's models carry no robot and keep
the paper's formulation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError

if TYPE_CHECKING:
    from endoik.problem.model import Model

__all__ = ["DEFAULT_HORIZON", "DEFAULT_REST_ORDER", "Defaults", "Robot", "State", "driven_joints",
           "home", "robot_defaults"]

#: Functions per control of a robot's default rest-to-rest basis.
DEFAULT_REST_ORDER = 4
#: The nominal horizon (s) a robot's motion is planned on before it is timed (``T="auto"``).
DEFAULT_HORIZON = 1.0


def _limits(name: str, value: Any) -> dict[str, float]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise InvalidTypeError(name, value, "a mapping of control names to positive numbers")
    out: dict[str, float] = {}
    for key, val in value.items():
        if not isinstance(key, str) or isinstance(val, bool):
            raise InvalidTypeError(f"{name}[{key!r}]", val, "a positive number per control name")
        try:
            num = float(val)
        except (TypeError, ValueError) as exc:
            raise InvalidTypeError(f"{name}[{key!r}]", val, "a positive number") from exc
        if not num > 0 or np.isnan(num):
            raise InvalidInputError(f"{name}[{key!r}]", val, "a positive number (or inf)")
        out[key] = num
    return out


def _ranges(name: str, value: Any) -> dict[str, tuple[float, float]]:
    if not isinstance(value, Mapping):
        raise InvalidTypeError(name, value, "a mapping of posture names to (lower, upper)")
    out: dict[str, tuple[float, float]] = {}
    for key, pair in value.items():
        where = f"{name}[{key!r}]"
        if not isinstance(key, str) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise InvalidTypeError(where, pair, "(lower, upper) per posture name")
        lo, hi = (v.real(where, b) for b in pair)
        if not lo < hi:
            raise InvalidInputError(where, pair, "lower < upper")
        out[key] = (lo, hi)
    return out


@dataclass(frozen=True)
class Robot:
    """The limits of a robot's motion, by control name (``Model.u``).

    Parameters
    ----------
    velocity : mapping str -> float
        The largest ``|u_i|`` of each control: a driven joint's rate ``<joint>_rate`` (the
        URDF's ``<limit velocity>``) and the platform's own controls (``v`` in m/s, ``w`` in
        rad/s, as the platform declares them). A control without an entry is not limited.
    acceleration : mapping str -> float
        The largest ``|u_i'|`` of each control, where known (URDF files carry none).
    postures : mapping str -> (float, float)
        The range ``(lower, upper)`` of each platform posture its hardware limits, by name
        (``Model.q``): the kinematic car's steering angle ``phi``. A problem on the robot
        bounds them along the motion (:class:`~endoik.StateBounds`) with its joint limits.

    Examples
    --------
    >>> Robot({"v": 1.0, "w": 1.0}).bounds(["v", "w", "a_rate"]).tolist()
    [1.0, 1.0, inf]
    """

    velocity: Mapping[str, float] = field(default_factory=dict)
    acceleration: Mapping[str, float] = field(default_factory=dict)
    postures: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", _limits("velocity", self.velocity))
        object.__setattr__(self, "acceleration", _limits("acceleration", self.acceleration))
        object.__setattr__(self, "postures", _ranges("postures", self.postures))

    def bounds(self, controls: Sequence[Any], which: str = "velocity") -> NDArray[np.float64]:
        """The limit of each of ``controls`` (names or symbols), ``inf`` where none is known."""
        table = self.velocity if which == "velocity" else self.acceleration
        return np.array([table.get(str(c), np.inf) for c in controls], dtype=np.float64)


def home(lower: float = -np.inf, upper: float = np.inf) -> float:
    """A joint's documented start value: the middle of its limits, 0 without limits (or
    0 clipped into a one-sided range).

    Parameters
    ----------
    lower, upper : float
        The joint's limits (infinite: none).

    Returns
    -------
    float
        The start value.
    """
    if np.isfinite(lower) and np.isfinite(upper):
        return 0.5 * (lower + upper)
    return float(np.clip(0.0, lower, upper))


def driven_joints(model: Any) -> list[str]:
    """The names of the postures of ``model`` that are driven arm joints (their rate
    ``<name>_rate`` is a control).

    Parameters
    ----------
    model : Model
        The model.

    Returns
    -------
    list of str
        The driven joints' names, in the order of ``q``.
    """
    names = model.names
    rates = set(names.u)
    return [s for s in names.q if f"{s}_rate" in rates]


@dataclass(frozen=True)
class State:
    """Where a robot is at ``t = 0``: its platform's posture and its arm's joints.

    Parameters
    ----------
    base : sequence of float, optional
        The platform's posture, e.g. ``(x, y, theta)`` of a unicycle (``(x, y, theta, phi)``
        of the kinematic car); default all zeros.
    joints : mapping str -> float or sequence of float, optional
        The arm's joints by name, or in the order of the model's joints; a joint not given
        starts at its :func:`home` (the middle of its limits, 0 without limits).

    Examples
    --------
    >>> State(base=(1.0, 0.0, 0.5)).base
    (1.0, 0.0, 0.5)
    """

    base: Sequence[float] | None = None
    joints: Mapping[str, float] | Sequence[float] | None = None

    def __post_init__(self) -> None:
        if self.base is not None:
            try:
                arr = np.asarray(self.base, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidTypeError("State.base", self.base, "a sequence of numbers") from exc
            if arr.ndim != 1 or not np.all(np.isfinite(arr)):
                raise InvalidInputError("State.base", self.base, "a sequence of finite numbers")
            object.__setattr__(self, "base", tuple(float(a) for a in arr))
        if self.joints is not None and not isinstance(self.joints, Mapping):
            try:
                arr = np.asarray(self.joints, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidTypeError("State.joints", self.joints,
                                       "a mapping of joint names to numbers or a sequence") from exc
            if arr.ndim != 1:
                raise InvalidInputError("State.joints", self.joints, "a flat sequence of numbers")
            object.__setattr__(self, "joints", tuple(float(a) for a in arr))

    def joint_values(self, model: Any, names: Sequence[str]) -> NDArray[np.float64]:
        """The start of the joints ``names`` of ``model``: as given, else their home."""
        joints = self.joints
        if isinstance(joints, Mapping):
            known = set(names)
            unknown = sorted(set(joints) - known)
            if unknown:
                raise ChoiceError("State.joints", unknown[0], list(names))
        elif joints is not None:
            if len(joints) != len(names):
                raise InvalidInputError("State.joints", list(joints),
                                        f"{len(names)} joint values ({', '.join(names)})")
            joints = dict(zip(names, joints, strict=True))
        limits = dict(getattr(model, "limits", None) or {})
        vals = []
        for nm in names:
            lo, hi = limits.get(nm, (-np.inf, np.inf))
            val = float(joints[nm]) if joints and nm in joints else home(lo, hi)
            if not np.isfinite(val):
                raise InvalidInputError(f"State.joints[{nm}]", val, "a finite number")
            vals.append(val)
        return np.array(vals, dtype=np.float64)

    def q0(self, model: Any) -> NDArray[np.float64]:
        """The start posture ``q0`` (n,) of ``model``: the platform's posture followed by its
        driven joints (a static arm's joints are not postures, see :meth:`x0`)."""
        driven = driven_joints(model)
        n_plat = model.n - len(driven)
        base = np.zeros(n_plat) if self.base is None else np.asarray(self.base)
        if base.shape != (n_plat,):
            raise InvalidInputError("State.base", None if self.base is None else list(self.base),
                                    f"{n_plat} numbers, the posture of the platform "
                                    f"({', '.join(model.names.q[:n_plat])})")
        if not driven:
            if self.joints is not None and model.p == 0:
                raise InvalidInputError("State.joints", self.joints,
                                        f"None: model {model.name!r} has no arm joints")
            return base.astype(np.float64)
        return np.concatenate([base, self.joint_values(model, driven)])

    def x0(self, model: Any) -> NDArray[np.float64]:
        """The start of a static arm's joints ``x`` (p,): as given, else their home."""
        return self.joint_values(model, list(model.names.x))

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description."""
        joints = self.joints
        return {"base": None if self.base is None else list(self.base),
                "joints": dict(joints) if isinstance(joints, Mapping)
                else (None if joints is None else list(joints))}


@dataclass(frozen=True)
class Defaults:
    """A problem's settings after :func:`robot_defaults`.

    Parameters
    ----------
    basis : Basis or None
        The control basis (a robot's rest-to-rest basis when none was given).
    q0 : array_like or None
        The start posture (from the start state when there is one).
    constraints : tuple or object
        The constraints, a robot's joint limits and speed bounds appended.
    start : State or None
        The start state.
    x_start : ndarray or None
        The start of a static arm's joints from the start state.
    timing : {"auto", "fixed"}
        Whether a solve times the motion to the speed limits.
    """

    basis: Any
    q0: Any
    constraints: Any
    start: State | None
    x_start: NDArray[np.float64] | None
    timing: str


def robot_defaults(model: Model, basis: Any, q0: Any, constraints: Any, start: Any,
                   limits: Any, velocity: Any, T: Any) -> Defaults:
    """A problem's settings with a robot's defaults filled in (see :class:`~endoik.Problem`).

    Parameters
    ----------
    model : Model
        The problem's model; a robot (``Model.robot``) takes the defaults.
    basis, q0, constraints, start, limits, velocity, T
        The settings as given to :class:`~endoik.Problem`.

    Returns
    -------
    Defaults
        The basis, ``q0``, constraints, start state and timing of the problem.

    Raises
    ------
    InvalidInputError
        A setting of the wrong type or one that contradicts another (``T`` with a basis,
        ``q0`` with a start state, ``velocity`` for a model without speed limits).
    """
    from endoik.problem.basis import Basis

    robot = getattr(model, "robot", None)  # a model recorded by endoik.io.warm has none
    for name, flag in (("limits", limits), ("velocity", velocity)):
        if flag is not None and not isinstance(flag, bool):
            raise InvalidTypeError(name, flag, "True, False or None (the model's default)")
    auto = False
    if T is not None:
        if isinstance(T, str):
            if T != "auto":
                raise ChoiceError("T", T, ["auto", "a positive number"])
            auto = True
        else:
            T = v.real("T", T, low=0.0, low_open=True)
            if basis is not None:
                raise InvalidInputError("T", T, "None when a basis is given (the horizon "
                                        "is the basis's T), or 'auto'")
    if basis is None and model.n > 0 and (robot is not None or T is not None):
        if T is None:
            auto = True  # a robot's default: timed to its speed limits
        basis = Basis.at_rest(DEFAULT_REST_ORDER,
                              T=DEFAULT_HORIZON if T is None or auto else T)
    if auto and model.n == 0:
        raise InvalidInputError("T", T, "None for a stationary arm (it has no motion to "
                                "time)")
    if start is not None and not isinstance(start, State):
        raise InvalidTypeError("start", start, "an endoik.State or None")
    if start is None and robot is not None and q0 is None:
        start = State()
    x_start = None
    if start is not None:
        if q0 is not None:
            raise InvalidInputError("q0", q0, "None when a start state is given (the "
                                    "state sets q0)")
        q0 = start.q0(model)
        x_start = start.x0(model) if model.p else None
    constraints = _with_robot_bounds(model, constraints, limits, velocity, auto)
    return Defaults(basis, q0, constraints, start, x_start, "auto" if auto else "fixed")

def _with_robot_bounds(model: Model, constraints: Any, limits: Any, velocity: Any,
                       auto: bool) -> Any:
    """The constraints with a robot's joint limits and speed bounds appended where wanted and
    not given (a constraint set that is not a list or tuple is kept as it is)."""
    from endoik.constraints import ControlBounds, JointLimits

    robot = getattr(model, "robot", None)
    user = ([] if constraints is None else list(constraints)
            if isinstance(constraints, (list, tuple)) else constraints)
    if isinstance(user, list):
        extra: list[Any] = []
        want_limits = robot is not None if limits is None else limits
        if want_limits and (limits or model.limits) and not any(
                isinstance(cn, JointLimits) for cn in user):
            extra.append(JointLimits())  # refused when the model has no limits
        want_v = (robot is not None and not auto) if velocity is None else velocity
        if want_v and not any(isinstance(cn, ControlBounds) for cn in user):
            if robot is None:
                raise InvalidInputError("velocity", velocity, "False or None: model "
                                        f"{model.name!r} is not a robot (Model.robot is "
                                        "None), so it has no speed limits")
            vmax = robot.bounds(model.names.u)
            if np.isfinite(vmax).any():
                extra.append(ControlBounds(tuple(-vmax), tuple(vmax)))
            elif velocity:
                raise InvalidInputError("velocity", velocity, f"False or None: robot "
                                        f"{model.name!r} declares no speed limits")
        if want_limits and robot is not None:  # the platform's posture ranges (a car's lock)
            extra += _posture_bounds(model, robot, user)
        constraints = (*user, *extra)
    return constraints


def _posture_bounds(model: Model, robot: Robot, user: list[Any]) -> list[Any]:
    """:class:`~endoik.StateBounds` of the robot's posture ranges, but for a posture that a
    given state bound names (by name or index)."""
    from endoik.constraints import StateBounds

    names = list(model.names.q)
    given = {names[cn.state] if isinstance(cn.state, int) and 0 <= cn.state < len(names)
             else cn.state for cn in user if isinstance(cn, StateBounds)}
    return [StateBounds(name, lo, hi) for name, (lo, hi) in robot.postures.items()
            if name in names and name not in given]
