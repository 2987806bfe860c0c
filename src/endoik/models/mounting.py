"""An arm (a :class:`~endoik.models.spatial.Chain`) mounted on a platform: one model, eq. (1).

The platform is a model with ``n > 0`` postures, no joints (p = 0) and an output ``k`` that is
the planar pose ``(x, y, heading)`` of its reference point in the world (the catalogue's
``unicycle`` and ``kinematic-car``). The arm's base sits at ``mount`` relative to that point,
so the end-effector frame in the world is

``T(q, x) = Trans(x, y, 0) Rz(heading) mount T_arm(x)``,

and the model's output is the raw output of the task (for ``"pose"``: the position and the
rotation matrix row-major). With ``arm="static"`` the joints are the paper's constant ``x``;
with ``arm="driven"`` they are postures ``q`` with velocity controls (``G`` extended by an
identity block), so the joints move over [0, T] and ``p = 0``; their start values belong in
the problem's ``q0`` (see :func:`start_posture`).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints.rates import rates_record
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError, ModelError
from endoik.models.kinematics import ChainKinematics
from endoik.models.recorded import RecordedKinematics, RecordedMount, same_model
from endoik.models.spatial import Chain, rpy_matrix, sym_matrix, transform
from endoik.problem.model import Model, SymbolNames
from endoik.problem.platform import Platform
from endoik.problem.robot import Robot, driven_joints, home
from endoik.problem.tasks import Task, validate_pose

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["ARMS", "KINEMATICS", "PLATFORM_POSTURES", "PLATFORM_VELOCITY", "SPATIAL_PLATFORMS",
           "home", "in_world", "mount_chain", "mount_transform", "start_configuration",
           "start_posture"]

ARMS = ("static", "driven")
#: How a mounted chain's output is evaluated: ``"chain"``, its numbers read by one compiled
#: routine (:mod:`endoik.models.kinematics`); ``"symbolic"``, SymPy expressions printed into
#: the model's own kernels.
KINEMATICS = ("chain", "symbolic")
#: Catalogue platforms whose output is a planar pose (x, y, heading).
SPATIAL_PLATFORMS = ("unicycle", "kinematic-car")
#: The speed limits a catalogue platform declares for its controls when an arm is mounted on
#: it: the unicycle's forward speed ``v`` (m/s) and turn rate ``w`` (rad/s), as a
#: differential-drive base such as TIAGo's (1 m/s); the kinematic car's speed ``v`` (m/s)
#: and steering rate ``w`` (rad/s).
PLATFORM_VELOCITY: dict[str, dict[str, float]] = {
    "unicycle": {"v": 1.0, "w": 1.0},
    "kinematic-car": {"v": 1.0, "w": 0.5},
}
#: The posture ranges a catalogue platform declares when an arm is mounted on it: the
#: kinematic car's steering angle ``phi`` (rad) at full lock, 0.6 rad (34 degrees, within a
#: car's usual 30 to 40), which also keeps ``tan(phi)`` in ``theta' = v tan(phi) / L`` away
#: from its pole at ``pi/2``.
PLATFORM_POSTURES: dict[str, dict[str, tuple[float, float]]] = {
    "kinematic-car": {"phi": (-0.6, 0.6)},
}


def mount_transform(mount: Any) -> NDArray[np.float64]:
    """The 4x4 mounting transform from a 4x4 matrix, ``(xyz, rpy)`` or None (identity).

    Parameters
    ----------
    mount : array_like, tuple or None
        A 4x4 homogeneous transform, ``(xyz, rpy)`` with three numbers each, or None.

    Returns
    -------
    ndarray
        The 4x4 transform.

    Raises
    ------
    InvalidInputError
        Anything else, or a transform that is not rigid.
    """
    if mount is None:
        return np.eye(4)
    arr = None
    try:
        arr = np.asarray(mount, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is not None and arr.shape == (4, 4):
        return validate_pose(arr, "mount")
    if isinstance(mount, (tuple, list)) and len(mount) == 2:
        try:
            xyz = np.asarray(mount[0], dtype=np.float64)
            rpy = np.asarray(mount[1], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidTypeError("mount", mount, "a 4x4 transform or (xyz, rpy)") from exc
        if xyz.shape == (3,) and rpy.shape == (3,) and np.all(np.isfinite(xyz)) \
                and np.all(np.isfinite(rpy)):
            return transform(rpy_matrix(rpy), xyz)
    raise InvalidInputError("mount", mount, "a 4x4 homogeneous transform or (xyz, rpy) with "
                            "three finite numbers each")


def _platform(platform: Any) -> Model | None:
    if platform is None:
        return None
    if isinstance(platform, str):
        from endoik.models import CATALOGUE, get

        if platform in CATALOGUE and platform not in SPATIAL_PLATFORMS:
            if CATALOGUE[platform].kind == "platform":
                raise InvalidInputError(
                    "platform", platform, f"a platform whose output is a planar pose "
                    f"(x, y, heading), one of {', '.join(SPATIAL_PLATFORMS)}; {platform!r} "
                    "has no pose to mount an arm on")
            raise ChoiceError("platform", platform, SPATIAL_PLATFORMS)
        if platform not in CATALOGUE:
            raise ChoiceError("platform", platform, SPATIAL_PLATFORMS)
        return get(platform)
    if not isinstance(platform, Model):
        raise InvalidTypeError("platform", platform, "a catalogue name, a platform Model or "
                               "None")
    if platform.n == 0 or platform.p != 0 or platform.r != 3:
        raise InvalidInputError("platform", platform, "a platform Model with n > 0, p = 0 and "
                                "an output k = (x, y, heading) of 3 rows")
    return platform


def _task(task: Any) -> Task:
    if isinstance(task, Task):
        return task
    return Task.of(task)


def mount_chain(chain: Chain, *, platform: Any = "unicycle", mount: Any = None,
                task: Any = "pose", arm: str = "driven", name: str = "arm",
                description: str = "", platform_velocity: Any = None,
                kinematics: str = "chain") -> Model:
    """The model (eq. 1) of ``chain`` mounted at ``mount`` on ``platform``, for ``task``.

    Joint symbols are named after the chain's joints; ``Model.limits`` holds their limits,
    ``Model.points`` the platform's reference point, the arm's base and each joint's origin in
    world coordinates (for drawing), and ``Model.task`` the :class:`~endoik.problem.tasks.Task`
    whose raw outputs ``k`` is. ``Model.robot`` (a :class:`~endoik.problem.robot.Robot`) holds
    the speed limits: each driven joint's rate from the chain (a URDF's ``<limit velocity>``)
    and the platform's controls from ``platform_velocity``.

    Parameters
    ----------
    chain : Chain
        The arm's kinematic chain (from a URDF or DH table).
    platform : str, Model or None
        The platform: a catalogue name (``"unicycle"``, ...), a platform model, or None for a
        stationary arm.
    mount : array_like, optional
        The 4x4 transform of the arm's base in the platform's frame (default identity).
    task : str or Task
        What the end effector is compared with (default ``"pose"``).
    arm : {"driven", "static"}
        ``"driven"``: the joints are postures driven by rate controls; ``"static"``: they are
        the configuration's arm joints ``x``.
    name, description : str
        The model's name (``"-driven"`` appended for a driven arm) and description.
    platform_velocity : mapping, optional
        Control name -> speed limit of the platform's controls; default
        :data:`PLATFORM_VELOCITY` for a catalogue platform, none for another.
    kinematics : {"chain", "symbolic"}
        ``"chain"`` (the default): the output is evaluated from the chain's numbers by one
        compiled routine shared by every chain of the same sizes, and ``Model.k`` and
        ``Model.points`` are built only when read; ``"symbolic"``: SymPy expressions printed
        into kernels of this model's own.

    Returns
    -------
    Model
        The mobile manipulator's kinematics.

    Raises
    ------
    InvalidInputError
        A chain that is not one, an unknown ``arm``, platform or task.
    ModelError
        Joint names that repeat or clash with the platform's symbols.
    """
    if not isinstance(chain, Chain):
        raise InvalidTypeError("chain", chain, "an endoik.models.spatial.Chain")
    if arm not in ARMS:
        raise ChoiceError("arm", arm, ARMS)
    if kinematics not in KINEMATICS:
        raise ChoiceError("kinematics", kinematics, KINEMATICS)
    M = mount_transform(mount)
    tk = _task(task)
    args = (chain, platform, M, tk, arm, name, description, platform_velocity)
    key = _record_key(platform, arm, len(chain.joints), tk, name) \
        if kinematics == "chain" else None
    if key is not None:
        found = _recalled(key, *args)
        if found is not None:
            return found
    model, plat = _mounted(*args, kinematics)
    if key is not None:
        _remember(key, model, plat, *args)
    return model


def _mounted(chain: Chain, platform: Any, M: Any, tk: Task, arm: str, name: str,
             description: str, platform_velocity: Any, kinematics: str
             ) -> tuple[Model, Model | None]:
    """The model of :func:`mount_chain` built from SymPy expressions, and its platform."""
    plat = _platform(platform)
    xs, taken = _joint_symbols(chain, plat)
    names = [str(s) for s in xs]
    kin = ChainKinematics(chain, plat, M, tk, arm, xs) if kinematics == "chain" else None
    if kin is None:
        R_world, p_world, pts = in_world(chain, plat, M, xs)
        k = tk.raw_outputs(R_world, p_world)
    else:
        k, pts = None, {}
    limits = {nm: j.limits for nm, j in zip(names, chain.joints, strict=True)
              if j.limits is not None}
    q, u, G, x = _system(chain, plat, arm, xs, taken)
    kind = f"on {plat.name}" if plat else "stationary"
    model = Model(q=q, u=u, x=x, G=G, k=k, params=dict(plat.params) if plat else {},
                  name=f"{name}-{arm}" if arm == "driven" else name,
                  description=f"{description} ({kind}, {arm} arm, task {tk.name})",
                  points=pts, limits=limits, task=tk,
                  platform=plat.platform if plat else None,
                  units=_units(chain, dict(plat.units) if plat else {}, arm),
                  robot=_robot(chain, [str(c) for c in plat.u] if plat else None, platform,
                               platform_velocity, arm, [str(c) for c in u]),
                  kinematics=kin)
    return model, plat


# --- a chain on a catalogue platform, recalled from the kernel cache ---------------------------
#: Version of the record's layout; part of its key.
_RECORD_FORMAT = 3


def _record_key(platform: Any, arm: str, joints: int, tk: Task, name: Any
                ) -> dict[str, Any] | None:
    """Everything the record of a chain's model on ``platform`` depends on besides the
    chain's numbers (the platform, the arm's mode, the number of joints, the task, this
    package's files and the versions of Python, NumPy and SymPy), or None when such a model
    is built the usual way only (a platform model of one's own, a name that is refused)."""
    if not (platform is None or (isinstance(platform, str) and platform in SPATIAL_PLATFORMS)) \
            or not isinstance(name, str) or not name:
        return None
    from endoik.kernels.cache import package_digest
    from endoik.kernels.codegen import record_versions

    return {"format": _RECORD_FORMAT, "platform": platform, "arm": arm, "joints": joints,
            "task": tk.describe(), "sources": package_digest(), "versions": record_versions()}


def _part(model: Model, plat: Model | None) -> dict[str, Any]:
    """What a record holds of the platform's part of ``model`` (computed by the usual build)."""
    n_par = len(plat.params) if plat else 0
    descriptor = model.platform
    return {"name": plat.name if plat else None,
            "q": [str(s) for s in plat.q] if plat else [],
            "u": [str(s) for s in plat.u] if plat else [],
            "units": dict(plat.units) if plat else {},
            "descriptor": None if descriptor is None else [descriptor.kind,
                                                          list(descriptor.pose)],
            "values": model.param_values[:n_par].tolist(),
            "named": [[k, v] for k, v in model.named_params.items()],
            "digest": model.structure_digest, "driven_digest": model.driven_digest,
            "rates": rates_record(model) if model.n else None}


def _from_part(part: Any, chain: Chain, platform: Any, M: Any, tk: Task, arm: str,
               name: str, description: str, platform_velocity: Any) -> Model | None:
    """The model of a record's platform part and ``chain`` (a
    :class:`~endoik.models.recorded.RecordedMount`), or None when the part is not well formed;
    refused input raises as the usual build raises it."""
    try:
        q, u = [str(s) for s in part["q"]], [str(s) for s in part["u"]]
        units = {str(k): str(v) for k, v in dict(part["units"]).items()}
        named = {str(k): float(v) for k, v in part["named"]}
        values = np.array([float(v) for v in part["values"]], dtype=np.float64)
        descriptor = part["descriptor"]
        plat_desc = None if descriptor is None else Platform(str(descriptor[0]), (
            str(descriptor[1][0]), str(descriptor[1][1]), str(descriptor[1][2])))
        digest, plat_name = str(part["digest"]), part["name"]
        driven_digest = str(part["driven_digest"])
        g_record = part["rates"]
    except (KeyError, TypeError, ValueError, IndexError):
        return None
    if (plat_name is None) != (platform is None) or len(values) != len(named):
        return None
    taken = {*q, *u, *named}
    joints = _joint_names(chain, taken, str(plat_name or ""))
    rates = _rate_names(chain, joints, taken) if arm == "driven" else []
    names = SymbolNames(tuple(q + (joints if arm == "driven" else [])), tuple(u + rates),
                        () if arm == "driven" else tuple(joints))
    limits = {nm: (float(j.limits[0]), float(j.limits[1]))
              for nm, j in zip(joints, chain.joints, strict=True) if j.limits is not None}
    kind = f"on {plat_name}" if plat_name is not None else "stationary"
    build = functools.cache(lambda: _mounted(chain, platform, M, tk, arm, name, description,
                                             platform_velocity, "chain")[0])
    fields = {"name": f"{name}-{arm}" if arm == "driven" else name,
              "description": f"{description} ({kind}, {arm} arm, task {tk.name})",
              "task": tk, "limits": limits, "units": _units(chain, units, arm),
              "platform": plat_desc,
              "robot": _robot(chain, u if plat_name is not None else None, platform,
                              platform_velocity, arm, list(names.u)),
              "kinematics": RecordedKinematics(chain, M, tk, arm, len(q),
                                               lambda: made[0].built()),
              "structure_digest": digest, "driven_digest": driven_digest, "names": names}
    if g_record is not None and not isinstance(g_record, dict):
        return None
    # the kinematics build it, checked
    made = [RecordedMount(fields, values, named, build, g_record)]
    return made[0]


def _recalled(key: dict[str, Any], *args: Any) -> Model | None:
    """The model of ``args`` (those of :func:`_mounted`) from its record, or None."""
    from endoik.kernels.cache import read_record, record_stem

    data = read_record(record_stem("mount", key))
    if not isinstance(data, dict) or data.get("key") != key:
        return None
    return _from_part(data.get("part"), *args)


def _remember(key: dict[str, Any], model: Model, plat: Model | None, *args: Any) -> bool:
    """Record the platform's part of ``model``, built the usual way from ``args``, when the
    model rebuilt from the record (read back as JSON) is the same
    (:func:`~endoik.models.recorded.same_model`): True when written."""
    from endoik.kernels.cache import record_stem, write_record

    try:
        data = json.loads(json.dumps({"key": key, "part": _part(model, plat)},
                                     allow_nan=False))
    except (TypeError, ValueError):
        return False
    again = _from_part(data["part"], *args)
    if again is None or not same_model(again, model):
        return False
    return write_record(record_stem("mount", key), data)


def _joint_symbols(chain: Chain, plat: Model | None) -> tuple[list[sp.Symbol], set[str]]:
    """The joints' symbols, checked to be distinct and not the platform's, and the names the
    platform takes."""
    taken = {str(s) for s in ((*plat.q, *plat.u, *plat.params) if plat else ())}
    names = _joint_names(chain, taken, plat.name if plat else "")
    return [sp.Symbol(nm, real=True) for nm in names], taken


def _joint_names(chain: Chain, taken: set[str], plat_name: str) -> list[str]:
    """The joints' names, checked to be distinct and not among the platform's ``taken``."""
    names = [j.name for j in chain.joints]
    if len(set(names)) != len(names):
        raise ModelError(f"{chain.source}: joint names repeat in the chain {names}")
    clash = sorted(set(names) & taken)
    if clash:
        raise ModelError(f"{chain.source}: joint names {clash} are symbols of the platform "
                         f"{plat_name!r}")
    return names


def _rate_names(chain: Chain, names: list[str], taken: set[str]) -> list[str]:
    """The driven joints' rate controls' names, checked not to clash with other symbols."""
    rates = [f"{nm}_rate" for nm in names]
    clash = sorted(set(rates) & (taken | set(names)))
    if clash:
        raise ModelError(f"{chain.source}: joint-rate symbols {clash} clash with other "
                         "symbols")
    return rates


def _units(chain: Chain, plat_units: Mapping[str, str], arm: str) -> dict[str, str]:
    """The units of the platform's symbols and of each joint (and its rate)."""
    units = dict(plat_units)
    for j in chain.joints:
        units[j.name] = "m" if j.kind == "prismatic" else "rad"
        if arm == "driven":
            units[f"{j.name}_rate"] = units[j.name] + "/s"
    return units


def in_world(chain: Chain, plat: Model | None, M: Any, xs: list[sp.Symbol]
              ) -> tuple[sp.Matrix, sp.Matrix, dict[str, sp.Matrix]]:
    """The tip's rotation and position in world coordinates and the named points (the
    platform's reference point, the mount, each link's origin, the tip) of ``chain`` mounted
    at ``M`` on ``plat``, in SymPy.

    Parameters
    ----------
    chain : Chain
        The arm.
    plat : Model or None
        The platform (its output the planar pose), or None.
    M : ndarray
        The mount (4, 4).
    xs : list of sympy.Symbol
        The joints' symbols.

    Returns
    -------
    tuple
        The rotation (3, 3), the position (3, 1) and the points, name -> (3, 1).
    """
    tip, points = chain.forward(xs)
    Rm = sym_matrix(M[:3, :3])
    pm = sym_matrix(M[:3, 3:4])
    if plat is not None:
        px, py, th = (plat.k[i, 0] for i in range(3))
        c, s = sp.cos(th), sp.sin(th)
        Rp = sp.Matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        pp = sp.Matrix([px, py, 0])
    else:
        Rp, pp = sp.eye(3), sp.zeros(3, 1)
    Rb = Rp * Rm
    pb = pp + Rp * pm

    def world(p: sp.Matrix) -> sp.Matrix:
        return pb + Rb * p

    R_world = Rb * tip.R
    p_world = world(tip.p)
    pts: dict[str, sp.Matrix] = {}
    if plat is not None:
        pts["platform"] = pp
    pts["mount"] = pb
    for link, p in points:
        pts[link] = world(p)
    pts[chain.tip] = p_world
    return R_world, p_world, pts


def _system(chain: Chain, plat: Model | None, arm: str, xs: list[sp.Symbol], taken: set[str]
            ) -> tuple[list[sp.Symbol], list[sp.Symbol], Any, list[sp.Symbol]]:
    """``(q, u, G, x)`` of eq. (1): a static arm's joints are ``x``; a driven arm's are
    postures appended to the platform's, each driven by its own rate control."""
    if arm == "static":
        q = list(plat.q) if plat else []
        u = list(plat.u) if plat else []
        return q, u, plat.G if plat else None, xs
    names = [str(s) for s in xs]
    rates = [sp.Symbol(nm, real=True) for nm in _rate_names(chain, names, taken)]
    q = (list(plat.q) if plat else []) + xs
    u = (list(plat.u) if plat else []) + rates
    n0, m0, p = (plat.n, plat.m, len(xs)) if plat else (0, 0, len(xs))
    G = sp.zeros(n0 + p, m0 + p)
    if plat is not None:
        G[:n0, :m0] = plat.G
    G[n0:, m0:] = sp.eye(p)
    return q, u, G, []


def _robot(chain: Chain, plat_u: list[str] | None, platform: Any, platform_velocity: Any,
           arm: str, controls: list[str]) -> Robot:
    """The speed limits of the mounted arm's controls (see :func:`mount_chain`): the
    platform's controls ``plat_u`` (None: no platform) and all ``controls``, by name; and a
    catalogue platform's posture ranges (:data:`PLATFORM_POSTURES`)."""
    if platform_velocity is None:
        declared = PLATFORM_VELOCITY.get(platform, {}) if isinstance(platform, str) else {}
    else:
        declared = platform_velocity
    velocity = dict(Robot(declared).velocity)  # checked
    names = set(controls)
    if plat_u is not None:
        unknown = sorted(set(velocity) - set(plat_u))
        if unknown:
            raise ChoiceError("platform_velocity", unknown[0], list(plat_u))
    elif velocity:
        raise InvalidInputError("platform_velocity", platform_velocity,
                                "None for a stationary arm (it has no platform)")
    if arm == "driven":
        for j in chain.joints:
            if j.velocity is not None and f"{j.name}_rate" in names:
                velocity[f"{j.name}_rate"] = float(j.velocity)
    ranges = PLATFORM_POSTURES.get(platform, {}) if isinstance(platform, str) and \
        plat_u is not None else {}
    return Robot(velocity, postures=ranges)


def start_posture(model: Model, platform: Sequence[float] | None = None,
                  joints: Mapping[str, float] | Sequence[float] | None = None
                  ) -> NDArray[np.float64]:
    """``q0`` for a model: the platform's start (default zeros) followed, for a driven arm,
    by its joints' start values (default: :func:`home`, the middle of each joint's limits).

    ``joints`` is a mapping joint name -> value or a sequence in the order of the model's
    driven joints.

    Parameters
    ----------
    model : Model
        A mounted model (its joints' limits in ``Model.limits``).
    platform : sequence of float, optional
        The platform's start posture.
    joints : mapping or sequence of float, optional
        The driven joints' start values.

    Returns
    -------
    ndarray
        ``q0`` (n,).
    """
    if not isinstance(model, Model):
        raise InvalidTypeError("model", model, "an endoik.Model")
    driven = driven_joints(model)
    n_plat = model.n - len(driven)
    base = np.zeros(n_plat) if platform is None else np.asarray(platform, dtype=np.float64)
    if base.shape != (n_plat,) or not np.all(np.isfinite(base)):
        raise InvalidInputError("platform", platform, f"{n_plat} finite start values of the "
                                "platform posture")
    vals = []
    names = list(driven)
    if isinstance(joints, Mapping):
        unknown = sorted(set(joints) - set(names))
        if unknown:
            raise ChoiceError("joints", unknown[0], names)
    elif joints is not None:
        seq = np.asarray(joints, dtype=np.float64)
        if seq.shape != (len(names),):
            raise InvalidInputError("joints", joints, f"{len(names)} joint values")
        joints = dict(zip(names, seq.tolist(), strict=True))
    for nm in names:
        lo, hi = model.limits.get(nm, (-np.inf, np.inf))
        val = float(joints[nm]) if joints and nm in joints else home(lo, hi)
        if not np.isfinite(val):
            raise InvalidInputError(f"joints[{nm}]", val, "a finite number")
        vals.append(val)
    return np.concatenate([base, np.array(vals)])


def start_configuration(problem: Any) -> NDArray[np.float64]:
    """A documented start ``c0 = (lambda, x)`` for a problem on a mounted arm: every control
    coefficient 0 (the platform at rest at ``q0``) and every static joint at :func:`home`
    (the middle of its limits).

    Parameters
    ----------
    problem : Problem
        A problem on a mounted arm.

    Returns
    -------
    ndarray
        ``c0`` (s,).
    """
    model = problem.model
    x = [home(*model.limits.get(s, (-np.inf, np.inf))) for s in model.names.x]
    return np.concatenate([np.zeros(problem.s - model.p), np.array(x, dtype=np.float64)])
