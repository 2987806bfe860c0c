"""A MuJoCo plant: a differential-drive mobile manipulator in frictional contact with a floor.

The plant is generated as MJCF from a catalogue model (``unicycle-2r``, ``unicycle-3r``, and
TIAGo's URDF arm, ``tiago`` with its arm driven or static): a chassis on two driven wheels and
two passive casters (spheres on ball joints), every one in frictional contact with the floor,
and the arm's joints on position servos. For TIAGo the arm's bodies, joints, axes and origins
are the URDF chain endoik parsed (:func:`~endoik.models.urdf.load_chain`), mounted where
:func:`~endoik.models.mounting.mount_chain` mounts it, with capsules along the links for
inertia; a driven arm's servos track the joints' trajectory of the motion, a static arm's hold
``x``. A trial's motion
table is played as a robot would play it: the commanded ``(v, w)`` are read from the table at a
fixed control rate and held (zero-order hold), turned into wheel speeds with the *nominal*
wheel radius and track, and tracked by a PI wheel-speed loop driving the wheel motors; the arm
servos hold the commanded joints. The plant knows the true geometry; the learner knows only
the model. The mismatch knobs: wheel radii, track, joint offsets, link lengths (2R/3R),
friction (and its variation from trial to trial), the wheel loop's gains and integral action,
sensor noise, reset errors, and a seed.

MuJoCo is an optional dependency (``pip install endoik[sim]``), imported when a plant is made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, EndoikError, InvalidInputError, InvalidTypeError
from endoik.learning.options import with_keywords
from endoik.learning.trials import Measurement
from endoik.problem.problem import Problem

if TYPE_CHECKING:
    from endoik.learning.trials import Trial
    from endoik.models.spatial import Chain

__all__ = ["SUPPORTED", "URDF_SUPPORTED", "MujocoOptions", "MujocoPlant", "mjcf"]

Array = NDArray[np.float64]
#: Catalogue models the plant is generated for.
SUPPORTED = ("unicycle-2r", "unicycle-3r")
#: Catalogue models with a URDF arm on a differential drive the plant is generated for (TIAGo
#: with its arm driven, the default, or static).
URDF_SUPPORTED = ("tiago-driven", "tiago")


def _unsupported(name: str) -> ChoiceError:
    """The error for a model no plant is generated for, naming the catalogue's models that
    have one (TIAGo by its catalogue name, whichever its arm's mode)."""
    return ChoiceError("model", name, SUPPORTED + URDF_SUPPORTED,
                       expected="a model the MuJoCo plant is generated for: "
                       + ", ".join(SUPPORTED) + " or tiago (its arm driven or static)")


def _mujoco() -> Any:
    try:
        import mujoco
    except ImportError as exc:
        raise EndoikError("the MuJoCo plant needs the optional dependency mujoco>=3: "
                          "pip install 'endoik[sim]'") from exc
    return mujoco


@dataclass(frozen=True)
class _Geometry:
    """The true robot the MJCF describes."""

    name: str
    params: dict[str, float]
    radii: tuple[float, float]  # left, right wheel radius
    track: float
    friction: float
    mount: float  # height of the arm's base above the ground
    chain: Chain | None = None  # a URDF arm: its chain ...
    root: Array | None = None  # ... and where its base link sits on the platform (4x4)
    chassis: float = 12.0  # mass (kg) of the chassis


def _num(a: float) -> str:
    """A number for MJCF, written exactly (``repr`` round-trips a double)."""
    return repr(float(a))


def _vec(a: Any) -> str:
    return " ".join(_num(x) for x in np.asarray(a, dtype=np.float64).ravel())


def _frame(T: Array) -> str:
    """``pos`` and ``quat`` attributes of a 4x4 transform."""
    quat = np.zeros(4)
    _mujoco().mju_mat2Quat(quat, np.ascontiguousarray(T[:3, :3]).ravel())
    return f'pos="{_vec(T[:3, 3])}" quat="{_vec(quat)}"'


def _chain_arm(chain: Chain, root: Array) -> tuple[str, tuple[str, ...]]:
    """Nested bodies of ``chain`` from ``root`` (the chain's base in the chassis frame): body
    i sits at the constant transform before joint i, the joint (hinge or slide along its unit
    axis) at the body's origin, a capsule from there to the next joint's origin, and the
    ``tip`` site at the last constant. The arm is gravity compensated (as a robot's arm
    controller is), so the servos hold the commanded joints exactly at rest."""
    frame = root @ chain.constants[0]
    opened: list[str] = []
    for joint, after in zip(chain.joints, chain.constants[1:], strict=True):
        kind = "slide" if joint.kind == "prismatic" else "hinge"
        length = float(np.linalg.norm(after[:3, 3]))
        geom = (f'<geom type="capsule" fromto="0 0 0 {_vec(after[:3, 3])}" size="0.03" '
                if length > 1e-4 else '<geom type="sphere" size="0.03" ')
        opened.append(f"""
        <body name="{joint.link or joint.name}" {_frame(frame)} gravcomp="1">
          <joint name="{joint.name}" type="{kind}" axis="{_vec(joint.axis)}" damping="0.5"
                 armature="0.05"/>
          {geom}mass="0.5" contype="0" conaffinity="0"/>""")
        frame = after
    tip = f"""
          <site name="tip" {_frame(frame)} size="0.01"/>"""
    return "".join(opened) + tip + "\n        </body>" * len(opened), \
        tuple(j.name for j in chain.joints)


def _arm(geo: _Geometry, r0: float) -> tuple[str, tuple[str, ...]]:
    """The arm's bodies of ``geo`` in MJCF (inside the chassis body at the axle height ``r0``)
    and its joints' names."""
    arm_z = geo.mount - r0
    p = geo.params
    joints: tuple[str, ...]
    if geo.chain is not None:
        # the chain's base link is on the ground below the platform's reference point, and the
        # chassis body is at the wheels' axle height r0
        assert geo.root is not None
        drop = np.eye(4)
        drop[2, 3] = -r0
        arm, joints = _chain_arm(geo.chain, drop @ geo.root)
    elif geo.name == "unicycle-2r":
        arm = f"""
        <body name="link1" pos="0 0 {arm_z}">
          <joint name="a1" type="hinge" axis="0 0 1" damping="0.5"/>
          <geom type="capsule" fromto="0 0 0 {p['l1']} 0 0" size="0.02" mass="0.4"
                contype="0" conaffinity="0"/>
          <body name="link2" pos="{p['l1']} 0 0">
            <joint name="a2" type="hinge" axis="0 0 1" damping="0.5"/>
            <geom type="capsule" fromto="0 0 0 {p['l2']} 0 0" size="0.015" mass="0.25"
                  contype="0" conaffinity="0"/>
            <site name="tip" pos="{p['l2']} 0 0" size="0.01"/>
          </body>
        </body>"""
        joints = ("a1", "a2")
    else:  # unicycle-3r
        arm = f"""
        <body name="waist" pos="0 0 {arm_z}">
          <joint name="a1" type="hinge" axis="0 0 1" damping="0.5"/>
          <geom type="cylinder" size="0.03 0.02" mass="0.3" contype="0" conaffinity="0"/>
          <body name="upper">
            <joint name="a2" type="hinge" axis="0 -1 0" damping="0.5"/>
            <geom type="capsule" fromto="0 0 0 {p['l2']} 0 0" size="0.02" mass="0.3"
                  contype="0" conaffinity="0"/>
            <body name="fore" pos="{p['l2']} 0 0">
              <joint name="a3" type="hinge" axis="0 -1 0" damping="0.5"/>
              <geom type="capsule" fromto="0 0 0 {p['l3']} 0 0" size="0.015" mass="0.2"
                    contype="0" conaffinity="0"/>
              <site name="tip" pos="{p['l3']} 0 0" size="0.01"/>
            </body>
          </body>
        </body>"""
        joints = ("a1", "a2", "a3")
    return arm, joints


def mjcf(geo: _Geometry, *, timestep: float = 0.002) -> str:
    """The MJCF text of the robot ``geo`` on a floor (the base at the origin).

    Parameters
    ----------
    geo : _Geometry
        The true robot: wheel radii, track, friction, the arm's mount and links.
    timestep : float
        Physics time step (s).

    Returns
    -------
    str
        The MJCF document: the floor, the chassis on its wheels and casters, the arm with its
        ``tip`` site, the wheel motors and the arm's position servos.
    """
    rl, rr = geo.radii
    r0 = 0.5 * (rl + rr)
    half = 0.5 * geo.track
    rc = 0.04  # caster radius
    mu = geo.friction
    arm, joints = _arm(geo, r0)
    servos = "\n".join(f'    <position name="servo_{j}" joint="{j}" kp="800" kv="40"/>'
                       for j in joints)
    return f"""<mujoco model="endoik-{geo.name}">
  <option timestep="{timestep}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="100 100 0.1" friction="{mu} 0.005 0.0001"/>
    <body name="base" pos="0 0 {r0}">
      <freejoint name="base"/>
      <geom name="chassis" type="box" size="0.22 0.15 0.04" pos="0 0 0.06" mass="{geo.chassis:g}"
            contype="0" conaffinity="0"/>
      <body name="wheel_l" pos="0 {half} 0">
        <joint name="wheel_l" type="hinge" axis="0 1 0" damping="0.02" frictionloss="0.05"/>
        <geom type="cylinder" size="{rl} 0.02" euler="90 0 0" mass="0.6"
              friction="{mu} 0.005 0.0001"/>
      </body>
      <body name="wheel_r" pos="0 {-half} 0">
        <joint name="wheel_r" type="hinge" axis="0 1 0" damping="0.02" frictionloss="0.05"/>
        <geom type="cylinder" size="{rr} 0.02" euler="90 0 0" mass="0.6"
              friction="{mu} 0.005 0.0001"/>
      </body>{_caster("caster_f", 0.18, rc, r0, mu)}{_caster("caster_b", -0.18, rc, r0, mu)}{arm}
    </body>
  </worldbody>
  <actuator>
    <motor name="motor_l" joint="wheel_l" ctrlrange="-20 20"/>
    <motor name="motor_r" joint="wheel_r" ctrlrange="-20 20"/>
{servos}
  </actuator>
</mujoco>
"""


def _caster(name: str, x: float, rc: float, r0: float, mu: float) -> str:
    """A passive caster: a sphere of radius ``rc`` on a ball joint, in frictional contact."""
    return f"""
      <body name="{name}" pos="{x} 0 {rc - r0}">
        <joint name="{name}" type="ball" damping="0.001"/>
        <geom type="sphere" size="{rc}" mass="0.2" friction="{mu} 0.005 0.0001"/>
      </body>"""


def _yaw(quat: Array) -> float:
    w, x, y, z = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _urdf_chain() -> tuple[Chain, Array]:
    """The chain and mount of a catalogue URDF arm (what :func:`~endoik.models.robots.tiago`
    mounts: ``base_footprint`` -> ``arm_tool_link`` at the platform's reference point)."""
    from endoik.models.robots import TIAGO_URDF, example_robot_data
    from endoik.models.urdf import load_chain

    chain = load_chain(example_robot_data(TIAGO_URDF), tip="arm_tool_link",
                       base_link="base_footprint")
    return chain, np.eye(4)


@dataclass(frozen=True)
class MujocoOptions:
    """The true robot and its controller of a :class:`MujocoPlant`, as given (checked when the
    plant is made; the keywords of :class:`MujocoPlant` are these fields).

    Parameters
    ----------
    wheel_radius, track : float
        The nominal wheel radius and track (m).
    wheel_scale : (float, float)
        True left and right wheel radii as factors of the nominal.
    track_scale : float
        True track as a factor of the nominal.
    joint_offsets : array_like, optional
        Offsets between the commanded and the true arm joints.
    params : dict, optional
        True link parameters by the model's names (2R/3R only).
    friction, friction_var : float
        Sliding friction coefficient, and its relative standard deviation between trials.
    kp, ki : float
        Gains of the PI wheel-speed loop.
    control_rate : float
        Rate (Hz) at which the commands are read from the motion and held.
    noise : float
        Standard deviation (m) of the sensor noise.
    reset_pos, reset_angle : float
        Standard deviations of the reset error of the start position (m) and heading (rad).
    settle : float
        Seconds the robot stands before the motion starts.
    timestep : float
        Physics time step (s).
    seed : int
        Seed of the noise, reset errors and friction variation.

    Examples
    --------
    >>> MujocoOptions(noise=1e-3).noise
    0.001
    """

    wheel_radius: float = 0.1
    track: float = 0.4
    wheel_scale: Any = (1.0, 1.0)
    track_scale: float = 1.0
    joint_offsets: Any = None
    params: dict[str, float] | None = None
    friction: float = 1.0
    friction_var: float = 0.0
    kp: float = 4.0
    ki: float = 40.0
    control_rate: float = 50.0
    noise: float = 0.0
    reset_pos: float = 0.0
    reset_angle: float = 0.0
    settle: float = 0.3
    timestep: float = 0.002
    seed: int = 0


class MujocoPlant:
    """A simulated differential-drive mobile manipulator that plays a trial and measures it.

    Parameters
    ----------
    problem : Problem
        The model's problem: ``unicycle-2r`` or ``unicycle-3r`` (the tip's position is
        measured), or TIAGo (``tiago``, its arm driven or static; the tip frame's pose is
        measured, a 4x4 for the pose task): the nominal geometry.
    wheel_radius, track : float
        The nominal wheel radius and track (m) the controller converts ``(v, w)`` with.
    wheel_scale : (float, float)
        True left and right wheel radii as factors of the nominal.
    track_scale : float
        True track as a factor of the nominal.
    joint_offsets : array_like, optional
        Offsets (rad, or m for a prismatic joint) between the commanded and the true arm
        joints, one per arm joint (for TIAGo: the torso lift and the 7 arm joints, driven or
        static).
    params : dict, optional
        True link parameters by the model's names (default the model's); 2R/3R only.
    friction : float
        Sliding friction coefficient of wheels, casters and floor.
    friction_var : float
        Relative standard deviation of the friction from trial to trial.
    kp, ki : float
        Gains of the PI wheel-speed loop (N m per rad/s, and per rad); ``ki = 0`` is a loop
        without integral action.
    control_rate : float
        Rate (Hz) at which ``(v, w)`` (and a driven arm's joint set points) are read from the
        motion and held.
    noise : float
        Standard deviation (m) of the sensor noise on every measured coordinate (end effector
        position and start position).
    reset_pos, reset_angle : float
        Standard deviations of the reset error of the start position (m) and heading (rad).
    settle : float
        Seconds the robot stands before the motion starts (contacts settle).
    timestep : float
        Physics time step (s).
    seed : int
        Seed of the noise, reset errors and friction variation.
    settings : MujocoOptions, optional
        All of the above at once (a keyword given beside it takes its place).

    Raises
    ------
    ChoiceError
        A model the plant is not generated for, or an unknown link parameter.
    InvalidInputError
        A 2R/3R problem with a task of its own, or ``params`` for a URDF arm.

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.get("tiago", arm="static"))  # doctest: +SKIP
    >>> plant = MujocoPlant(pr, joint_offsets=[0.0] + [0.01] * 7)  # doctest: +SKIP
    >>> ek.learn(pr, plant, target, trials=3)  # doctest: +SKIP
    """

    def __init__(self, problem: Problem, *, settings: MujocoOptions | None = None,
                 **keywords: Any) -> None:
        o = with_keywords(MujocoOptions() if settings is None else settings, keywords,
                          "MujocoPlant.__init__()")
        wheel_radius, track, wheel_scale, track_scale = (o.wheel_radius, o.track,
                                                         o.wheel_scale, o.track_scale)
        joint_offsets, params, friction, friction_var = (o.joint_offsets, o.params,
                                                         o.friction, o.friction_var)
        kp, ki, control_rate, noise, reset_pos, reset_angle, settle, timestep, seed = (
            o.kp, o.ki, o.control_rate, o.noise, o.reset_pos, o.reset_angle, o.settle,
            o.timestep, o.seed)
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        name = problem.model.name
        if name not in SUPPORTED + URDF_SUPPORTED:
            raise _unsupported(name)
        self.urdf = name in URDF_SUPPORTED
        if not self.urdf and problem.task is not None:
            raise InvalidInputError("problem", problem, "a problem with the model's own task "
                                    "(the tip's position), which the plant measures")
        if self.urdf and params is not None:
            raise InvalidInputError("params", params, "None for a URDF arm (its geometry is "
                                    "the URDF's; mismatch it with joint_offsets)")
        self.mj = _mujoco()
        self.problem = problem
        self.R = v.real("wheel_radius", wheel_radius, low=0.0, low_open=True)
        self.track = v.real("track", track, low=0.0, low_open=True)
        ws = v.vector("wheel_scale", wheel_scale, 2)
        true = dict(problem.model.named_params)
        for key, val in (params or {}).items():
            if key not in true:
                raise ChoiceError("params", key, sorted(true))
            true[key] = v.real(f"params.{key}", val, low=0.0, low_open=True)
        self.friction = v.real("friction", friction, low=0.0, low_open=True)
        self.friction_var = v.real("friction_var", friction_var, low=0.0, high=0.5)
        chain, root = _urdf_chain() if self.urdf else (None, None)
        self.geometry = _Geometry(
            name=name, params=true, radii=(self.R * ws[0], self.R * ws[1]),
            track=self.track * v.real("track_scale", track_scale, low=0.0, low_open=True),
            friction=self.friction, mount=true.get("h", 0.3), chain=chain, root=root,
            # a tall robot's base (TIAGo's, with its torso) is heavy: it keeps the wheels'
            # traction when the arm's inertia swings about it
            chassis=30.0 if self.urdf else 12.0)
        #: The arm's joints, in the order of the offsets (the model's x, or its driven postures).
        self.joints = tuple(j.name for j in chain.joints) if chain is not None else \
            tuple(f"a{i + 1}" for i in range(problem.p))
        q_names = [str(s) for s in problem.model.q]
        self.driven = self.urdf and all(j in q_names for j in self.joints)
        self._q_joints = [q_names.index(j) for j in self.joints] if self.driven else []
        na = len(self.joints)
        self.offsets = np.zeros(na) if joint_offsets is None else \
            v.vector("joint_offsets", joint_offsets, na)
        self.kp = v.real("kp", kp, low=0.0)
        self.ki = v.real("ki", ki, low=0.0)
        self.control_rate = v.real("control_rate", control_rate, low=0.0, low_open=True)
        self.noise = v.real("noise", noise, low=0.0)
        self.reset_pos = v.real("reset_pos", reset_pos, low=0.0)
        self.reset_angle = v.real("reset_angle", reset_angle, low=0.0)
        self.settle = v.real("settle", settle, low=0.0)
        self.timestep = v.real("timestep", timestep, low=1e-5, high=0.05)
        self.rng = np.random.default_rng(v.integer("seed", seed, low=0))
        self._build()

    def _build(self) -> None:
        """The MuJoCo model and data of the true robot, and the ids the plays read."""
        self.xml = mjcf(self.geometry, timestep=self.timestep)
        self.model = self.mj.MjModel.from_xml_string(self.xml)
        self.data = self.mj.MjData(self.model)
        self._floor = self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_GEOM, "floor")
        self._tip = self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_SITE, "tip")
        self._base = self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_BODY, "base")
        jid = [self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_JOINT, n)
               for n in ("wheel_l", "wheel_r")]
        self._wheel_dof = [int(self.model.jnt_dofadr[j]) for j in jid]
        self._arm_q = [int(self.model.jnt_qposadr[self.mj.mj_name2id(
            self.model, self.mj.mjtObj.mjOBJ_JOINT, n)]) for n in self.joints]
        self.last_start: Array | None = None
        #: The tip frame (4x4) at the end of the last play.
        self.last_pose: Array = np.eye(4)

    def _reset(self, x: Array) -> Array:
        """The robot placed at the start posture (with the reset error) and the arm at the
        true joints (``x`` commanded plus the offsets); returns the true start posture."""
        mj, m, d = self.mj, self.model, self.data
        mj.mj_resetData(m, d)
        q0 = self.problem.q0
        px = q0[0] + self.rng.normal(0.0, self.reset_pos) if self.reset_pos else q0[0]
        py = q0[1] + self.rng.normal(0.0, self.reset_pos) if self.reset_pos else q0[1]
        th = q0[2] + self.rng.normal(0.0, self.reset_angle) if self.reset_angle else q0[2]
        d.qpos[0:3] = [px, py, 0.5 * sum(self.geometry.radii)]
        d.qpos[3:7] = [math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
        for k, a in enumerate(self._arm_q):
            d.qpos[a] = x[k] + self.offsets[k]
        mu = self.friction * (1.0 + self.rng.normal(0.0, self.friction_var)) \
            if self.friction_var else self.friction
        m.geom_friction[:, 0] = max(mu, 1e-3)
        d.ctrl[2:] = x + self.offsets
        mj.mj_forward(m, d)
        return np.array([px, py, th])

    def start_joints(self) -> Array:
        """The arm's commanded joints at the start: a driven arm's from the problem's ``q0``
        (zeros for a static arm, whose joints are the trial's ``x``)."""
        if not self.driven:
            return np.zeros(len(self.joints))
        return np.asarray(self.problem.q0, dtype=np.float64)[self._q_joints]

    def tip_frame(self, x: Any) -> Array:
        """The tip frame (4x4) of the robot placed at the start posture with the arm at the
        commanded joints ``x`` (the offsets added), from MuJoCo's kinematics alone: nothing is
        simulated, so this is the plant's true geometry at rest."""
        xs = v.vector("x", x, len(self.joints))
        self._reset(xs)
        return self._tip_pose()

    def _tip_pose(self) -> Array:
        d = self.data
        T = np.eye(4)
        T[:3, :3] = np.asarray(d.site_xmat[self._tip]).reshape(3, 3)
        T[:3, 3] = d.site_xpos[self._tip]
        return T

    def play(self, u_of_t: Any, x: Array, T: float, joints_of_t: Any = None
             ) -> tuple[Array, Array]:
        """Simulate the controls ``u_of_t(t) -> (v, w)`` for ``T`` seconds with the arm at
        ``x`` (and, for a driven arm, its servos following ``joints_of_t(t)``); returns the
        true end effector at T (its position; the 4x4 frame is :attr:`last_pose`) and the
        measured start posture of the platform."""
        mj, m, d = self.mj, self.model, self.data
        self._reset(np.asarray(x, dtype=np.float64))
        dt = m.opt.timestep
        integ = np.zeros(2)
        settle = round(self.settle / dt)
        for _ in range(settle):
            d.ctrl[:2] = 0.0
            mj.mj_step(m, d)
        base = d.xpos[self._base]
        start = np.array([base[0], base[1], _yaw(d.xquat[self._base])])
        steps = round(T / dt)
        hold = max(1, round(1.0 / (self.control_rate * dt)))
        half = 0.5 * self.track
        ref = np.zeros(2)
        for i in range(steps):
            if i % hold == 0:
                vv, w = u_of_t(i * dt)
                ref = np.array([(vv - w * half) / self.R, (vv + w * half) / self.R])
                if joints_of_t is not None:
                    d.ctrl[2:] = np.asarray(joints_of_t(i * dt)) + self.offsets
            speed = d.qvel[self._wheel_dof]
            err = ref - speed
            integ += err * dt
            d.ctrl[:2] = np.clip(self.kp * err + self.ki * integ, -20.0, 20.0)
            mj.mj_step(m, d)
        self.last_pose = self._tip_pose()
        return self.last_pose[:3, 3].copy(), start

    def __call__(self, trial: Trial) -> Measurement:
        """Play ``trial.motion`` and measure the end effector at T (and the start posture):
        the tip's position for 2R/3R; for a URDF arm the tip frame, a 4x4 for a pose task (the
        task's own vector otherwise)."""
        pr = self.problem
        table = trial.motion
        t = table["t"].to_numpy()
        controls = [str(s) for s in pr.model.u]
        u = table[controls[:2]].to_numpy()

        def u_of_t(tt: float) -> tuple[float, float]:
            return float(np.interp(tt, t, u[:, 0])), float(np.interp(tt, t, u[:, 1]))

        joints_of_t = None
        if self.driven:
            path = table[list(self.joints)].to_numpy()
            x = path[0]

            def joints_of_t(tt: float) -> Array:
                return np.array([np.interp(tt, t, path[:, k]) for k in range(path.shape[1])])
        else:
            x = table[[str(s) for s in pr.model.x]].to_numpy()[0]
        tip, start = self.play(u_of_t, x, pr.T, joints_of_t)
        if self.noise:
            tip = tip + self.rng.normal(0.0, self.noise, 3)
            start[:2] += self.rng.normal(0.0, self.noise, 2)
        if self.driven:  # the joints' start as the encoders read it (offsets are not seen)
            start = np.concatenate([start, x])
        self.last_start = start
        if not self.urdf:
            return Measurement(tip[:pr.dim].copy(), start)
        pose = self.last_pose.copy()
        pose[:3, 3] = tip
        task = pr.task
        value = pose if task is None or task.is_pose else task.target(pose)
        return Measurement(value, start)
