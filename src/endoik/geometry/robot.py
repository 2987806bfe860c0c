"""The robot's collision geometry: bodies fixed to the frames of a mounted chain.

A :class:`RobotGeometry` holds the collision bodies of a mobile manipulator, each fixed to one
frame of the chain: frame 0 is the arm's base on the platform (the platform's pose ``(x, y,
heading)`` times the mount), frame ``i`` the child link of the chain's ``i``-th moving joint.
:meth:`RobotGeometry.from_urdf` takes them from a URDF's ``collision`` elements: every link
joined by fixed joints to a frame of the chain, and the links beyond a joint that is not in the
chain (a head, the fingers) at that joint's zero. For a model without a URDF,
:class:`~endoik.geometry.capsules.CapsuleGeometry` puts capsules between consecutive points of
``Model.points``.

:meth:`RobotGeometry.evaluate` gives, at many postures at once, every body's pose in the world
and the quantities the collision rows need: the platform's point and each joint's world axis and
origin, from which :meth:`Poses.point_jacobian` forms ``dp/dz`` of a point fixed to a body with
respect to the generalised coordinates ``z = (x, y, heading, joints)``.
"""

from __future__ import annotations

import fnmatch
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import ModelError
from endoik.geometry.poses import Poses
from endoik.geometry.reach import body_gains
from endoik.geometry.shapes import Box, Cylinder, Mesh, Shape, Sphere

__all__ = ["BoundGeometry", "Poses", "RobotBody", "RobotGeometry"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class RobotBody:
    """One collision body of a robot, fixed to one frame of its chain.

    Parameters
    ----------
    name : str
        The body's name in labels.
    link : str
        The link it comes from.
    frame : int
        The frame it is fixed to (0: the arm's base on the platform; i: the child link of the
        chain's i-th moving joint).
    shape : Shape
        Its shape, posed relative to the frame.
    """

    name: str
    link: str
    frame: int
    shape: Shape


def _rz(th: Array) -> Array:
    c, s = np.cos(th), np.sin(th)
    out = np.zeros((th.size, 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 2, 2] = 1.0
    return out


def _axis_rotation(a: Array, q: Array) -> Array:
    """Rodrigues' rotation (N, 3, 3) by angles ``q`` (N,) about the unit axis ``a`` (3,)."""
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3)[None] + np.sin(q)[:, None, None] * K[None] + \
        (1.0 - np.cos(q))[:, None, None] * (K @ K)[None]


@dataclass
class BoundGeometry:
    """A geometry on one model.

    Parameters
    ----------
    zrows : list of (str, int)
        Each generalised coordinate ``z`` as a posture ``("q", i)`` or a static joint
        ``("x", j)``.
    rigid : bool
        Whether the bodies move rigidly with the platform (static joints: self distances
        constant along the motion).
    evaluate : callable
        ``evaluate(q (N, n), x (p,))``, the bodies' poses.
    home : (ndarray, ndarray)
        A posture and joints ``(q, x)`` at which pairs already touching are not checked.
    speeds : callable
        ``speeds(speed, rates, x, poses) -> (N, B, m)`` (``poses`` at the samples): per
        interval, body and control the gains of :func:`~endoik.geometry.reach.body_gains`.
    """

    zrows: list[tuple[str, int]]
    rigid: bool
    evaluate: Any
    home: tuple[Array, Array]
    speeds: Any = None


@dataclass
class RobotGeometry:
    """The collision bodies of a robot, fixed to the frames of its chain.

    Built by :meth:`from_urdf`, :meth:`tiago` or :meth:`ur5_car`; bound to
    a model by :class:`~endoik.geometry.Collision`.

    Parameters
    ----------
    bodies : tuple of RobotBody
        The collision bodies.
    joints : tuple of str
        The chain's moving joints, in order (the names of the model's joint symbols).
    kinds : tuple of str
        ``"revolute"`` or ``"prismatic"`` per joint.
    axes_local : tuple of ndarray
        Each joint's axis in its own frame.
    constants : tuple of ndarray
        The chain's constant transforms between joints.
    mount : ndarray, shape (4, 4)
        The arm's base on the platform.
    platform : bool
        Whether the chain stands on a platform whose pose is the first three postures.
    tip : str
        The chain's tip link.
    """

    bodies: tuple[RobotBody, ...]
    joints: tuple[str, ...]
    kinds: tuple[str, ...]
    axes_local: tuple[Array, ...]
    constants: tuple[Array, ...]
    mount: Array
    platform: bool = True
    tip: str = ""
    local_centres: Array = field(init=False)
    shape_centres: Array = field(init=False)
    radii: Array = field(init=False)

    def __post_init__(self) -> None:
        bs = [(b.shape.pose, *b.shape.bounding()) for b in self.bodies]
        self.shape_centres = np.array([c for _, c, _ in bs], dtype=np.float64).reshape(-1, 3)
        self.local_centres = np.array([P[:3, :3] @ c + P[:3, 3] for P, c, _ in bs]).reshape(-1, 3)
        self.radii = np.array([r for _, _, r in bs])
        self._coal: list[Any] | None = None

    @property
    def nz(self) -> int:
        """Number of generalised coordinates ``z``: the platform's 3 (if any) and the joints."""
        return (3 if self.platform else 0) + len(self.joints)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(b.name for b in self.bodies)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_coal"] = None  # coal's objects are made again on first use
        return state

    def coal_shapes(self) -> list[Any]:
        """The bodies' coal geometries (made once)."""
        if self._coal is None:
            self._coal = [b.shape.coal() for b in self.bodies]
        return self._coal

    def _frames(self, base: Array | None, joints: Array
                ) -> tuple[list[Array], list[Array], Array, Array]:
        """The chain's frames in the world at N postures: rotations and origins of frames 0..p
        and of the frame after the last constant (the tip), with each joint's world axis and
        origin (N, p, 3)."""
        N = joints.shape[0]
        p = len(self.joints)
        R = np.repeat(self.mount[None, :3, :3], N, axis=0)
        o = np.repeat(self.mount[None, :3, 3], N, axis=0)
        if self.platform:
            assert base is not None
            Rp = _rz(base[:, 2])
            pos = np.zeros((N, 3))
            pos[:, :2] = base[:, :2]
            o = pos + np.einsum("nij,nj->ni", Rp, o)
            R = Rp @ R
        frames_R, frames_o = [R], [o]
        axes = np.zeros((N, p, 3))
        origins = np.zeros((N, p, 3))
        for i in range(p):
            C = self.constants[i]
            o = o + np.einsum("nij,j->ni", R, C[:3, 3])
            R = R @ C[:3, :3]
            a = self.axes_local[i]
            axes[:, i] = np.einsum("nij,j->ni", R, a)
            origins[:, i] = o
            if self.kinds[i] == "prismatic":
                o = o + axes[:, i] * joints[:, i:i + 1]
            else:
                R = R @ _axis_rotation(a, joints[:, i])
            frames_R.append(R)
            frames_o.append(o)
        C = self.constants[-1]
        frames_R.append(R @ C[:3, :3])
        frames_o.append(o + np.einsum("nij,j->ni", R, C[:3, 3]))
        return frames_R, frames_o, axes, origins

    def evaluate(self, base: Array | None, joints: Array) -> Poses:
        """Poses at N postures: ``base`` (N, 3) the platform's ``(x, y, heading)`` (None
        without a platform), ``joints`` (N, p) the joint values."""
        N = joints.shape[0]
        frames_R, frames_o, axes, origins = self._frames(base, joints)
        B = len(self.bodies)
        Rb = np.empty((N, B, 3, 3))
        pb = np.empty((N, B, 3))
        for b, body in enumerate(self.bodies):
            Fr, Fo = frames_R[body.frame], frames_o[body.frame]
            P = body.shape.pose
            Rb[:, b] = Fr @ P[:3, :3]
            pb[:, b] = Fo + np.einsum("nij,j->ni", Fr, P[:3, 3])
        pos = None
        if self.platform:
            assert base is not None
            pos = np.zeros((N, 3))
            pos[:, :2] = base[:, :2]
        return Poses(Rb, pb, pos, axes, origins, self)

    def tip_position(self, base: Array | None, joints: Array) -> Array:
        """The chain's tip in the world (N, 3) (to check a geometry against its model)."""
        return self._frames(base, joints)[1][-1]

    #: Bodies on frames at most this many joints apart are not checked against each other
    #: (a wrist's links, one small link between them, touch by design).
    ADJACENT = 2

    def adjacent(self, a: int, b: int) -> bool:
        """Whether bodies ``a`` and ``b`` are on frames at most :attr:`ADJACENT` joints apart
        (never checked against each other)."""
        return abs(self.bodies[a].frame - self.bodies[b].frame) <= self.ADJACENT

    def bind(self, model: Any) -> BoundGeometry:
        """The geometry on ``model`` (checked by :func:`check_against`)."""
        idx, _, static = check_against(self, model)
        zrows = ([("q", 0), ("q", 1), ("q", 2)] if self.platform else []) + [
            ("x", j) if static else ("q", j) for j in idx]
        limits = dict(getattr(model, "limits", None) or {})
        q = np.zeros(model.n)
        x = np.zeros(model.p)
        for name, j in zip(self.joints, idx, strict=True):
            val = float(np.clip(0.0, *limits.get(name, (-np.inf, np.inf))))
            if static:
                x[j] = val
            else:
                q[j] = val

        def evaluate(qs: Array, xs: Array) -> Poses:
            N = qs.shape[0]
            jv = (np.repeat(xs[idx][None, :], N, axis=0) if idx else np.zeros((N, 0))) \
                if static else qs[:, idx]
            return self.evaluate(qs[:, :3] if self.platform else None, jv)

        def speeds(speed: Any, rates: Any, xs: Array, poses: Poses) -> Array:
            return body_gains(self, zrows, (speed, rates), xs, poses)
        return BoundGeometry(zrows, static, evaluate, (q, x), speeds)

    # --- builders ---------------------------------------------------------------------------
    @classmethod
    def from_urdf(cls, path: str | os.PathLike[str], *, tip: str, base_link: str | None = None,
                  mount: Any = None, platform: bool = True, exclude: Sequence[str] = (),
                  keep: Sequence[str] = (), min_radius: float = 5e-3) -> RobotGeometry:
        """The collision bodies of the chain ``base_link`` -> ``tip`` of a URDF file.

        Parameters
        ----------
        path, tip, base_link, mount
            As for :func:`endoik.models.from_urdf` (the same values as the model's).
        platform : bool
            Whether the chain stands on a platform (False: a stationary arm).
        exclude, keep : sequence of str
            Link-name patterns (``fnmatch``) whose bodies are left out, and patterns kept
            although ``exclude`` matches them.
        min_radius : float
            Bodies whose bounding sphere is smaller are left out (the URDF's placeholder
            spheres of 1 mm, for instance).

        Raises
        ------
        ModelError
            When the file cannot be read or a mesh it names cannot be found.
        """
        from endoik.models.mounting import mount_transform
        from endoik.models.urdf import load_chain, read_urdf

        chain = load_chain(path, tip=tip, base_link=base_link)
        urdf = read_urdf(Path(path))
        children: dict[str, list[Any]] = {}
        for j in urdf.robot.joints:
            children.setdefault(j.parent, []).append(j)
        links = {link.name: link for link in urdf.robot.links}
        chain_joints = [jt.name for jt in chain.joints]
        # the frame of each chain link: base 0, child of moving joint i -> i (1-based); the
        # links along the chain between moving joints are reached by fixed joints below
        frame_of_link = {chain.base: (0, np.eye(4))}
        for i, jt in enumerate(chain.joints):
            frame_of_link[jt.link] = (i + 1, np.eye(4))
        stack = list(frame_of_link.items())
        placed: dict[str, tuple[int, Array]] = {}
        while stack:
            name, (frame, T) = stack.pop()
            if name in placed:
                continue
            placed[name] = (frame, T)
            for j in children.get(name, []):
                if j.name in chain_joints:
                    continue
                origin = np.eye(4) if j.origin is None else np.asarray(j.origin, dtype=float)
                if j.child not in placed:
                    stack.append((j.child, (frame, T @ origin)))
        bodies: list[RobotBody] = []
        for name, (frame, T) in placed.items():
            link = links.get(name)
            if link is None:
                continue
            if any(fnmatch.fnmatch(name, pat) for pat in exclude) and not any(
                    fnmatch.fnmatch(name, pat) for pat in keep):
                continue
            for idx, col in enumerate(link.collisions):
                shape = _urdf_shape(col, Path(path), name)
                if shape is None:
                    continue
                shape = shape.moved(T)
                if shape.bounding()[1] < min_radius:
                    continue
                label = name if len(link.collisions) == 1 else f"{name}[{idx}]"
                bodies.append(RobotBody(label, name, frame, shape))
        bodies.sort(key=lambda b: (b.frame, b.name))
        consts = chain.constants
        return cls(tuple(bodies), tuple(chain_joints), tuple(j.kind for j in chain.joints),
                   tuple(np.asarray(j.axis, dtype=float) for j in chain.joints),
                   tuple(np.asarray(c, dtype=float) for c in consts), mount_transform(mount),
                   platform=platform, tip=tip)

    @classmethod
    def tiago(cls) -> RobotGeometry:
        """TIAGo's collision bodies (:func:`endoik.models.tiago`): its base (the URDF's base
        collision mesh, the footprint), the torso, the head at its zero, the arm's links and
        the hand as the URDF's ``hand_safety_box``; the wheels, casters and fingers, inside
        these, are left out."""
        from endoik.models.robots import TIAGO_URDF, example_robot_data

        return _shipped("tiago", lambda: cls.from_urdf(
            example_robot_data(TIAGO_URDF), tip="arm_tool_link", base_link="base_footprint",
            exclude=("hand_*", "wheel_*", "caster_*", "base_antenna_*", "arm_tool_link"),
            keep=("hand_safety_box",)))

    @classmethod
    def ur5_car(cls, mount: Any = ((0.5, 0.0, 0.6), (0.0, 0.0, 0.0)),
                deck: Any = (1.0, 0.8, 0.5)) -> RobotGeometry:
        """The UR5's collision meshes on a car (:func:`endoik.models.ur5_car`, same ``mount``)
        and the car's footprint: a box of ``deck`` = (length, width, height) from the ground
        up, its rear edge 0.2 m behind the rear axle."""
        from endoik.models.robots import UR5_URDF, example_robot_data

        geo = _shipped(("ur5", repr(mount)), lambda: cls.from_urdf(
            example_robot_data(UR5_URDF), tip="ee_link", base_link="base_link", mount=mount))
        L, W, H = (float(a) for a in deck)
        M = geo.mount
        # the deck in the platform's frame, expressed on frame 0 (the arm's base)
        T = np.eye(4)
        T[:3, 3] = (-0.2 + L / 2, 0.0, H / 2)
        local = np.linalg.inv(M) @ T
        body = RobotBody("deck", "deck", 0, Box((L, W, H - 1e-3), pose=local))
        return cls((body, *geo.bodies), geo.joints, geo.kinds, geo.axes_local, geo.constants,
                   geo.mount, platform=True, tip=geo.tip)


_SHIPPED: dict[Any, RobotGeometry] = {}


def _shipped(key: Any, build: Any) -> RobotGeometry:
    """A shipped robot's geometry, built once per process (reading the URDF and its meshes)."""
    if key not in _SHIPPED:
        _SHIPPED[key] = build()
    return _SHIPPED[key]


def _package_path(filename: str, urdf: Path) -> Path:
    """The file of a URDF mesh reference (``package://pkg/rest`` looked up in the folders above
    the URDF file, ``file://`` or a relative path)."""
    if filename.startswith("package://"):
        rest = filename[len("package://"):]
        pkg, _, tail = rest.partition("/")
        for parent in urdf.resolve().parents:
            if parent.name == pkg:
                return parent / tail
            if (parent / pkg).is_dir():
                return parent / pkg / tail
        raise ModelError(f"URDF file {str(urdf)!r}: mesh {filename!r}: no folder {pkg!r} above "
                         "the file")
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    p = Path(filename)
    return p if p.is_absolute() else urdf.parent / p


def _urdf_shape(col: Any, urdf: Path, link: str) -> Shape | None:
    """A URDF collision element as a shape in its link's frame."""
    g = col.geometry
    pose = np.eye(4) if col.origin is None else np.asarray(col.origin, dtype=float)
    if g.box is not None:
        return Box(tuple(float(a) for a in g.box.size), pose=pose, name=link)
    if g.sphere is not None:
        return Sphere(float(g.sphere.radius), pose=pose, name=link)
    if g.cylinder is not None:
        return Cylinder(float(g.cylinder.radius), float(g.cylinder.length), pose=pose,
                        name=link)
    if g.mesh is not None:
        path = _package_path(g.mesh.filename, urdf)
        if not path.is_file():
            raise ModelError(f"URDF file {str(urdf)!r}: link {link!r}: mesh {str(path)!r} "
                             "not found")
        scale = 1.0 if g.mesh.scale is None else tuple(float(a) for a in
                                                        np.broadcast_to(g.mesh.scale, (3,)))
        return Mesh(str(path), scale=scale, pose=pose, name=link)
    return None


def check_against(geometry: RobotGeometry, model: Any) -> tuple[list[int], int, bool]:
    """How ``geometry``'s joints and platform map onto ``model``.

    Parameters
    ----------
    geometry : RobotGeometry
        The robot's bodies.
    model : Model
        The model they are bound to.

    Returns
    -------
    tuple
        The posture indices of the joints (driven arm) or the static joint indices, the number
        of platform postures, and whether the joints are static.

    Raises
    ------
    ModelError
        They do not match: different names, a platform whose pose is not the first three
        postures, a mount that does not reproduce the model's tip.
    """
    qn = [str(s) for s in model.q]
    xn = [str(s) for s in model.x]
    names = list(geometry.joints)
    if all(n in xn for n in names) and names:
        idx, static = [xn.index(n) for n in names], True
    elif all(n in qn for n in names) and names:
        idx, static = [qn.index(n) for n in names], False
    elif not names:
        idx, static = [], True
    else:
        raise ModelError(f"collision geometry: its joints {names} are not the model "
                         f"{model.name!r}'s joints (x = {xn}, q = {qn})")
    nplat = model.n - (0 if static else len(names))
    if geometry.platform and nplat < 3:
        raise ModelError(f"collision geometry: the platform's pose is read as the first three "
                         f"postures, but model {model.name!r} has {nplat}")
    if not geometry.platform and nplat:
        raise ModelError(f"collision geometry: built for a stationary arm, but model "
                         f"{model.name!r} has a platform")
    # the tip of the geometry's chain against the model's own point of it
    pts = dict(getattr(model, "points", None) or {})
    if geometry.tip in pts:
        rng = np.random.default_rng(0)
        q = rng.uniform(-0.5, 0.5, model.n)
        x = rng.uniform(-0.5, 0.5, model.p)
        jv = x[idx] if static else q[idx]
        base = q[None, :3] if geometry.platform else None
        mine = geometry.tip_position(base, jv[None, :])[0]
        theirs = np.asarray(model.points_at(q, x))[list(pts).index(geometry.tip)]
        if theirs.size == 3 and not np.allclose(mine, theirs, atol=1e-9):
            raise ModelError(f"collision geometry: its chain puts {geometry.tip!r} at "
                             f"{np.round(mine, 6).tolist()} where model {model.name!r} has "
                             f"{np.round(theirs, 6).tolist()}; build both with the same mount")
    return idx, nplat, static
