"""Arms from URDF: the serial chain from a base link to a tip link, parsed with yourdfpy.

The file is read by :mod:`yourdfpy` (no meshes are loaded); the chain of joints from
``base_link`` to ``tip`` becomes a :class:`~endoik.models.spatial.Chain` (revolute,
continuous, prismatic and fixed joints; origins with xyz and rpy; joint axes, normalised), and
:func:`from_urdf` mounts it on a platform with :func:`~endoik.models.mounting.mount_chain`.
Joint names become the model's ``x`` symbols (or posture symbols for ``arm="driven"``); the
joint limits of revolute and prismatic joints are carried as ``Model.limits``.

What a file yields is cached, so that a later process builds the chain without importing
yourdfpy (and trimesh and SciPy with it): a JSON record of the chain's numbers (joint names,
kinds, axes, limits and links, the constant transforms, the root link), keyed by the SHA-256
of the file's bytes, ``tip`` and ``base_link``, and signed like the kernel cache's files
(:func:`endoik.kernels.codegen.read_record`; see ``docs/reliability.md``). A record is used only
when
its HMAC verifies and it holds exactly that key; a file that cannot be parsed into a chain
is never recorded, so its error is raised again each time, as without the cache.
"""

from __future__ import annotations

import difflib
import hashlib
import logging
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from endoik._lazy import import_deferring
from endoik.errors import InvalidTypeError, ModelError
from endoik.models.spatial import JOINT_KINDS, Chain, Joint
from endoik.problem.model import Model

__all__ = ["SUPPORTED_JOINTS", "from_urdf", "load_chain"]

#: Joint types a chain may hold; ``continuous`` is a revolute joint without limits.
SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic", "fixed")


class _Collect(logging.Handler):
    """Collects what yourdfpy logs while it reads a file (it logs, and then recovers, when
    the XML is not well formed)."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def read_urdf(path: Path) -> Any:
    """The yourdfpy model of ``path``; ModelError naming the file when it cannot be read.

    Parameters
    ----------
    path : Path
        The URDF file.

    Returns
    -------
    yourdfpy.URDF
        The parsed robot (meshes not loaded).

    Raises
    ------
    ModelError
        The file cannot be read or parsed, with yourdfpy's messages.
    """
    yourdfpy = import_deferring("yourdfpy", "trimesh")  # meshes are not loaded
    logger = logging.getLogger("yourdfpy.urdf")
    handler = _Collect()
    logger.addHandler(handler)
    propagate = logger.propagate
    logger.propagate = False
    try:
        urdf = yourdfpy.URDF.load(str(path), build_scene_graph=False,
                                  build_collision_scene_graph=False, load_meshes=False,
                                  load_collision_meshes=False)
    except Exception as exc:  # yourdfpy raises many kinds on malformed files
        detail = handler.messages[0] if handler.messages else f"{type(exc).__name__}: {exc}"
        raise ModelError(f"URDF file {str(path)!r} cannot be read: {detail}") from exc
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate
    errors = [m for m in handler.messages if "different parsing approach" not in m]
    if handler.messages:
        raise ModelError(f"URDF file {str(path)!r} is not well-formed XML: "
                         f"{errors[0] if errors else handler.messages[0]}")
    if not urdf.robot.links:
        raise ModelError(f"URDF file {str(path)!r} has no <link>")
    check_tree(urdf.robot, str(path))
    return urdf


def check_tree(robot: Any, source: str) -> None:
    """Refuse a URDF ``robot`` that is not a tree of links, naming the link or joint: a link
    or joint name that is empty or used twice, a joint whose parent or child is not a
    declared link, a link that is the child of two joints. yourdfpy accepts all of these,
    and a chain read from such a file would depend on which joint it met first.

    Parameters
    ----------
    robot : yourdfpy.URDF
        The parsed file.
    source : str
        The file's name, for messages.

    Raises
    ------
    ModelError
        The file is not a tree of links.
    """
    links: set[str] = set()
    for link in robot.links:
        name = link.name
        if not isinstance(name, str) or not name.strip():
            raise ModelError(f"URDF file {source!r}: a <link> without a name")
        if name in links:
            raise ModelError(f"URDF file {source!r}: the link {name!r} is declared twice")
        links.add(name)
    joints: set[str] = set()
    parent_of: dict[str, str] = {}
    for joint in robot.joints:
        name = joint.name
        if not isinstance(name, str) or not name.strip():
            raise ModelError(f"URDF file {source!r}: a <joint> without a name (between "
                             f"{joint.parent!r} and {joint.child!r})")
        if name in joints:
            raise ModelError(f"URDF file {source!r}: the joint {name!r} is declared twice")
        joints.add(name)
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in links:
                raise ModelError(f"URDF file {source!r}: joint {name!r}: its {role} link "
                                 f"{link!r} is not a declared <link>")
        if joint.child in parent_of:
            raise ModelError(f"URDF file {source!r}: link {joint.child!r} has two parent "
                             f"joints, {parent_of[joint.child]!r} and {name!r} (a URDF is a "
                             "tree: each link has at most one)")
        parent_of[joint.child] = name


def _link_error(path: Path, role: str, name: str, links: list[str]) -> ModelError:
    close = difflib.get_close_matches(name, links, n=3)
    hint = f"; did you mean {', '.join(map(repr, close))}?" if close else \
        f"; its links are {', '.join(map(repr, sorted(links)[:8]))}" + \
        (", ..." if len(links) > 8 else "")
    return ModelError(f"URDF file {str(path)!r}: {role} {name!r} is not a link{hint}")


def load_chain(path: str | os.PathLike[str], *, tip: str, base_link: str | None = None
               ) -> Chain:
    """The serial chain from ``base_link`` (default: the root of ``tip``'s tree) to ``tip``.

    Raises :class:`~endoik.errors.ModelError` naming the file and the link when the file
    cannot be read, a link does not exist, ``tip`` does not descend from ``base_link``, or
    the chain holds a mimic joint or a joint type other than revolute, continuous, prismatic
    and fixed.

    Parameters
    ----------
    path : path-like
        The URDF file.
    tip : str
        The last link of the chain.
    base_link : str, optional
        The first link (default the root of ``tip``'s tree).

    Returns
    -------
    Chain
        The serial chain.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidTypeError("path", path, "a URDF file path")
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"URDF file {str(path)!r} does not exist" + (
            " as a regular file" if path.exists() else ""))
    if not isinstance(tip, str) or not tip:
        raise InvalidTypeError("tip", tip, "a link name")
    if base_link is not None and (not isinstance(base_link, str) or not base_link):
        raise InvalidTypeError("base_link", base_link, "a link name or None")
    from endoik.kernels import codegen  # the cache folder and its signatures (this imports Numba)

    digest = _file_digest(path)
    key = _record_key(digest, tip, base_link) if digest is not None else None
    if key is not None:
        cached = _from_record(codegen.read_record(codegen.record_stem("urdf", key)), key, path, tip)
        if cached is not None:
            return cached
    chain = _parse(path, tip, base_link)
    if key is not None and _file_digest(path) == digest:  # the bytes parsed are the bytes keyed
        codegen.write_record(codegen.record_stem("urdf", key), _to_record(chain, key))
    return chain


# --- the record of a parsed chain --------------------------------------------------------------
#: Version of the record's layout; part of its key.
_RECORD_FORMAT = 2


def _file_digest(path: Path) -> str | None:
    from endoik._io import read_regular

    try:
        return hashlib.sha256(read_regular(path, 64 << 20)).hexdigest()
    except OSError:
        return None  # the parser then reports why the file cannot be read


def _record_key(digest: str, tip: str, base_link: str | None) -> dict[str, Any]:
    """What the chain depends on: the file's bytes, the two links, this parser (its text)
    and the NumPy that multiplied the constant transforms."""
    parser = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    return {"format": _RECORD_FORMAT, "sha256": digest, "tip": tip, "base_link": base_link,
            "parser": parser, "numpy": np.__version__}


def _to_record(chain: Chain, key: dict[str, Any]) -> dict[str, Any]:
    return {"key": key, "base": chain.base,
            "joints": [[j.name, j.kind, list(j.axis), None if j.limits is None
                        else list(j.limits), j.link, j.velocity] for j in chain.joints],
            "constants": [c.ravel().tolist() for c in chain.constants]}


def _numbers(value: Any, count: int) -> list[float] | None:
    if not isinstance(value, list) or len(value) != count or \
            not all(isinstance(v, float | int) and not isinstance(v, bool) for v in value):
        return None
    out = [float(v) for v in value]
    return out if all(math.isfinite(v) for v in out) else None


def _from_record(record: Any, key: dict[str, Any], path: Path, tip: str) -> Chain | None:
    """The chain a verified record holds, or None when it is not a record of ``key`` or not
    well formed (then the file is parsed again)."""
    if not isinstance(record, dict) or record.get("key") != key:
        return None
    joints, constants, base = record.get("joints"), record.get("constants"), record.get("base")
    if not isinstance(joints, list) or not isinstance(constants, list) or \
            not isinstance(base, str) or len(constants) != len(joints) + 1:
        return None
    parsed: list[Joint] = []
    for item in joints:
        if not isinstance(item, list) or len(item) != 6:
            return None
        name, kind, axis, limits, link, velocity = item
        speed = None if velocity is None else _numbers([velocity], 1)
        if velocity is not None and (speed is None or not speed[0] > 0):
            return None
        unit = _numbers(axis, 3)
        bounds = None if limits is None else _numbers(limits, 2)
        if not isinstance(name, str) or kind not in JOINT_KINDS or unit is None or \
                (limits is not None and bounds is None) or not isinstance(link, str):
            return None
        parsed.append(Joint(name, kind, (unit[0], unit[1], unit[2]),
                            None if bounds is None else (bounds[0], bounds[1]), link,
                            None if speed is None else speed[0]))
    mats = []
    for c in constants:
        flat = _numbers(c, 16)
        if flat is None:
            return None
        mats.append(np.array(flat, dtype=np.float64).reshape(4, 4))
    return Chain(tuple(parsed), tuple(mats), source=str(path), base=base, tip=tip)


def _parse(path: Path, tip: str, base_link: str | None) -> Chain:
    """The chain from ``base_link`` to ``tip`` parsed by yourdfpy (see :func:`load_chain`)."""
    urdf = read_urdf(path)
    links = [link.name for link in urdf.robot.links]
    if tip not in links:
        raise _link_error(path, "tip", tip, links)
    if base_link is not None and base_link not in links:
        raise _link_error(path, "base_link", base_link, links)
    parent_joint = {j.child: j for j in urdf.robot.joints}
    chain = []
    link = tip
    seen = {tip}
    while link != base_link and link in parent_joint:
        joint = parent_joint[link]
        chain.append(joint)
        link = joint.parent
        if link in seen:
            raise ModelError(f"URDF file {str(path)!r}: the joints above link {tip!r} form "
                             f"a loop at link {link!r}")
        seen.add(link)
    if base_link is not None and link != base_link:
        raise ModelError(f"URDF file {str(path)!r}: tip {tip!r} is not connected to "
                         f"base_link {base_link!r} (the chain above {tip!r} ends at its root "
                         f"{link!r})")
    root = link
    chain.reverse()
    joints: list[Joint] = []
    constants: list[np.ndarray] = [np.eye(4)]
    for j in chain:
        origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=np.float64)
        constants[-1] = constants[-1] @ origin
        if j.mimic is not None:
            raise ModelError(f"URDF file {str(path)!r}: joint {j.name!r} (above link "
                             f"{j.child!r}) mimics joint {j.mimic.joint!r}; mimic joints are "
                             "not supported")
        if j.type not in SUPPORTED_JOINTS:
            raise ModelError(f"URDF file {str(path)!r}: joint {j.name!r} (above link "
                             f"{j.child!r}) has type {j.type!r}; supported types are "
                             f"{', '.join(SUPPORTED_JOINTS)}")
        if j.type == "fixed":
            continue
        axis = np.asarray(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=np.float64)
        norm = float(np.linalg.norm(axis))
        if axis.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
            raise ModelError(f"URDF file {str(path)!r}: joint {j.name!r} has axis "
                             f"{axis.tolist()}; expected a non-zero 3-vector")
        limits = None
        if j.type != "continuous" and j.limit is not None and j.limit.lower is not None \
                and j.limit.upper is not None:
            lo, hi = float(j.limit.lower), float(j.limit.upper)
            if not lo <= hi:
                raise ModelError(f"URDF file {str(path)!r}: joint {j.name!r} has lower limit "
                                 f"{lo} above upper limit {hi}")
            limits = (lo, hi)
        velocity = None
        if j.limit is not None and j.limit.velocity is not None:
            velocity = float(j.limit.velocity)
            if not velocity > 0 or not math.isfinite(velocity):
                velocity = None  # a URDF's 0 (or nonsense) means no limit is given
        unit = axis / norm
        joints.append(Joint(j.name, "prismatic" if j.type == "prismatic" else "revolute",
                            (float(unit[0]), float(unit[1]), float(unit[2])), limits, j.child,
                            velocity))
        constants.append(np.eye(4))
    return Chain(tuple(joints), tuple(constants), source=str(path), base=root, tip=tip)


def from_urdf(path: str | os.PathLike[str], *, tip: str, platform: Any = "unicycle",
              base_link: str | None = None, mount: Any = None, task: Any = "pose",
              arm: str = "driven", platform_velocity: Any = None,
              kinematics: str = "chain") -> Model:
    """A mobile manipulator (eq. 1) whose arm is the URDF chain from ``base_link`` to ``tip``.

    ``platform``: a catalogue name (``"unicycle"``, ``"kinematic-car"``), a platform
    :class:`~endoik.Model` whose output ``k`` is the planar pose ``(x, y, heading)`` of the
    point the arm is mounted on, or None for a stationary arm. ``mount``: where ``base_link``
    sits on the platform, a 4x4 transform or ``(xyz, rpy)`` (default: at the reference
    point). ``task``: ``"pose"`` (output ``k`` = position (3) and rotation matrix row-major
    (9)), ``"position"``, ``"position+yaw"``, a tuple of components, or a
    :class:`~endoik.problem.tasks.Task`. ``arm``: ``"driven"`` (the default: joints are postures
    driven by velocity controls, moving from the start state) or ``"static"`` (the paper's
    constant joints ``x``). The model is a robot (``Model.robot``): its joints' URDF
    ``<limit velocity>`` and the platform's ``platform_velocity`` (default: the platform's
    declared limits, see :data:`~endoik.models.mounting.PLATFORM_VELOCITY`) bound its
    controls. See :func:`~endoik.models.mounting.mount_chain`.

    Parameters
    ----------
    path : path-like
        The URDF file.
    tip : str
        The end effector's link.
    platform, mount, task, arm, platform_velocity
        As described above.
    kinematics : {"chain", "symbolic"}
        As for :func:`~endoik.models.mounting.mount_chain`.
    base_link : str, optional
        The arm's first link (default the root of ``tip``'s tree).

    Returns
    -------
    Model
        The mobile manipulator's kinematics.
    """
    from endoik.models.mounting import mount_chain

    chain = load_chain(path, tip=tip, base_link=base_link)
    name = f"{Path(chain.source).stem}-{tip}"
    return mount_chain(chain, platform=platform, mount=mount, task=task, arm=arm, name=name,
                       description=f"{chain.base} -> {tip} of {Path(chain.source).name}",
                       platform_velocity=platform_velocity, kinematics=kinematics)
