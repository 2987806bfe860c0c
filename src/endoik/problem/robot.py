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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError

__all__ = ["DEFAULT_HORIZON", "DEFAULT_REST_ORDER", "Robot", "State", "driven_joints", "home"]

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

    Examples
    --------
    >>> Robot({"v": 1.0, "w": 1.0}).bounds(["v", "w", "a_rate"]).tolist()
    [1.0, 1.0, inf]
    """

    velocity: Mapping[str, float] = field(default_factory=dict)
    acceleration: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "velocity", _limits("velocity", self.velocity))
        object.__setattr__(self, "acceleration", _limits("acceleration", self.acceleration))

    def bounds(self, controls: Sequence[Any], which: str = "velocity") -> NDArray[np.float64]:
        """The limit of each of ``controls`` (names or symbols), ``inf`` where none is known."""
        table = self.velocity if which == "velocity" else self.acceleration
        return np.array([table.get(str(c), np.inf) for c in controls], dtype=np.float64)


def home(lower: float = -np.inf, upper: float = np.inf) -> float:
    """A joint's documented start value: the middle of its limits, 0 without limits (or
    0 clipped into a one-sided range)."""
    if np.isfinite(lower) and np.isfinite(upper):
        return 0.5 * (lower + upper)
    return float(np.clip(0.0, lower, upper))


def driven_joints(model: Any) -> list[str]:
    """The names of the postures of ``model`` that are driven arm joints (their rate
    ``<name>_rate`` is a control)."""
    rates = {str(u) for u in model.u}
    return [str(s) for s in model.q if f"{s}_rate" in rates]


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
                                    f"({', '.join(str(s) for s in model.q[:n_plat])})")
        if not driven:
            if self.joints is not None and model.p == 0:
                raise InvalidInputError("State.joints", self.joints,
                                        f"None: model {model.name!r} has no arm joints")
            return base.astype(np.float64)
        return np.concatenate([base, self.joint_values(model, driven)])

    def x0(self, model: Any) -> NDArray[np.float64]:
        """The start of a static arm's joints ``x`` (p,): as given, else their home."""
        return self.joint_values(model, [str(s) for s in model.x])

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description."""
        joints = self.joints
        return {"base": None if self.base is None else list(self.base),
                "joints": dict(joints) if isinstance(joints, Mapping)
                else (None if joints is None else list(joints))}
