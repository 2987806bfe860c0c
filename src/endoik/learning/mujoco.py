"""A MuJoCo plant: a differential-drive mobile manipulator in frictional contact with a floor.

The plant is generated as MJCF from a catalogue model (``unicycle-2r``, ``unicycle-3r``): a
chassis on two driven wheels and two passive casters (spheres on ball joints), every one in
frictional contact with the floor, and the arm's joints on position servos. A trial's motion
table is played as a robot would play it: the commanded ``(v, w)`` are read from the table at a
fixed control rate and held (zero-order hold), turned into wheel speeds with the *nominal*
wheel radius and track, and tracked by a PI wheel-speed loop driving the wheel motors; the arm
servos hold the commanded joints. The plant knows the true geometry; the learner knows only
the model. The mismatch knobs: wheel radii, track, joint offsets, link lengths, friction (and
its variation from trial to trial), the wheel loop's gains and integral action, sensor noise,
reset errors, and a seed.

MuJoCo is an optional dependency (``pip install endoik[sim]``), imported when a plant is made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import ChoiceError, EndoikError, InvalidInputError, InvalidTypeError
from ..problem import Problem
from .learner import Measurement

if TYPE_CHECKING:
    from .learner import Trial

__all__ = ["SUPPORTED", "MujocoPlant", "mjcf"]

Array = NDArray[np.float64]
#: Catalogue models the plant is generated for.
SUPPORTED = ("unicycle-2r", "unicycle-3r")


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


def mjcf(geo: _Geometry, *, timestep: float = 0.002) -> str:
    """The MJCF text of the robot ``geo`` on a floor (the base at the origin)."""
    rl, rr = geo.radii
    r0 = 0.5 * (rl + rr)
    half = 0.5 * geo.track
    rc = 0.04  # caster radius
    mu = geo.friction
    arm_z = geo.mount - r0
    p = geo.params
    if geo.name == "unicycle-2r":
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
        joints: tuple[str, ...] = ("a1", "a2")
    else:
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
    servos = "\n".join(f'    <position name="servo_{j}" joint="{j}" kp="800" kv="40"/>'
                       for j in joints)

    def caster(name: str, x: float) -> str:
        return f"""
      <body name="{name}" pos="{x} 0 {rc - r0}">
        <joint name="{name}" type="ball" damping="0.001"/>
        <geom type="sphere" size="{rc}" mass="0.2" friction="{mu} 0.005 0.0001"/>
      </body>"""

    return f"""<mujoco model="endoik-{geo.name}">
  <option timestep="{timestep}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="100 100 0.1" friction="{mu} 0.005 0.0001"/>
    <body name="base" pos="0 0 {r0}">
      <freejoint name="base"/>
      <geom name="chassis" type="box" size="0.22 0.15 0.04" pos="0 0 0.06" mass="12"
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
      </body>{caster("caster_f", 0.18)}{caster("caster_b", -0.18)}{arm}
    </body>
  </worldbody>
  <actuator>
    <motor name="motor_l" joint="wheel_l" ctrlrange="-20 20"/>
    <motor name="motor_r" joint="wheel_r" ctrlrange="-20 20"/>
{servos}
  </actuator>
</mujoco>
"""


def _yaw(quat: Array) -> float:
    w, x, y, z = quat
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MujocoPlant:
    """A simulated differential-drive mobile manipulator that plays a trial and measures it.

    Parameters
    ----------
    problem : Problem
        The model's problem (``unicycle-2r`` or ``unicycle-3r``): the nominal geometry.
    wheel_radius, track : float
        The nominal wheel radius and track (m) the controller converts ``(v, w)`` with.
    wheel_scale : (float, float)
        True left and right wheel radii as factors of the nominal.
    track_scale : float
        True track as a factor of the nominal.
    joint_offsets : array_like, optional
        (p,) offsets (rad) between the commanded and the true arm joints.
    params : dict, optional
        True link parameters by the model's names (default the model's).
    friction : float
        Sliding friction coefficient of wheels, casters and floor.
    friction_var : float
        Relative standard deviation of the friction from trial to trial.
    kp, ki : float
        Gains of the PI wheel-speed loop (N m per rad/s, and per rad); ``ki = 0`` is a loop
        without integral action.
    control_rate : float
        Rate (Hz) at which ``(v, w)`` are read from the motion and held.
    noise : float
        Standard deviation (m) of the sensor noise on every measured coordinate (end effector
        and start position).
    reset_pos, reset_angle : float
        Standard deviations of the reset error of the start position (m) and heading (rad).
    settle : float
        Seconds the robot stands before the motion starts (contacts settle).
    timestep : float
        Physics time step (s).
    seed : int
        Seed of the noise, reset errors and friction variation.
    """

    def __init__(self, problem: Problem, *, wheel_radius: float = 0.1, track: float = 0.4,
                 wheel_scale: Any = (1.0, 1.0), track_scale: float = 1.0,
                 joint_offsets: Any = None, params: dict[str, float] | None = None,
                 friction: float = 1.0, friction_var: float = 0.0, kp: float = 4.0,
                 ki: float = 40.0, control_rate: float = 50.0, noise: float = 0.0,
                 reset_pos: float = 0.0, reset_angle: float = 0.0, settle: float = 0.3,
                 timestep: float = 0.002, seed: int = 0) -> None:
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        if problem.model.name not in SUPPORTED:
            raise ChoiceError("model", problem.model.name, SUPPORTED)
        if problem.task is not None:
            raise InvalidInputError("problem", problem, "a problem with the model's own task "
                                    "(the tip's position), which the plant measures")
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
        self.geometry = _Geometry(
            name=problem.model.name, params=true, radii=(self.R * ws[0], self.R * ws[1]),
            track=self.track * v.real("track_scale", track_scale, low=0.0, low_open=True),
            friction=self.friction, mount=true.get("h", 0.3))
        self.offsets = np.zeros(problem.p) if joint_offsets is None else \
            v.vector("joint_offsets", joint_offsets, problem.p)
        self.kp = v.real("kp", kp, low=0.0)
        self.ki = v.real("ki", ki, low=0.0)
        self.control_rate = v.real("control_rate", control_rate, low=0.0, low_open=True)
        self.noise = v.real("noise", noise, low=0.0)
        self.reset_pos = v.real("reset_pos", reset_pos, low=0.0)
        self.reset_angle = v.real("reset_angle", reset_angle, low=0.0)
        self.settle = v.real("settle", settle, low=0.0)
        self.timestep = v.real("timestep", timestep, low=1e-5, high=0.05)
        self.rng = np.random.default_rng(v.integer("seed", seed, low=0))
        self.xml = mjcf(self.geometry, timestep=self.timestep)
        self.model = self.mj.MjModel.from_xml_string(self.xml)
        self.data = self.mj.MjData(self.model)
        self._floor = self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_GEOM, "floor")
        self._tip = self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_SITE, "tip")
        self._base = self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_BODY, "base")
        jid = [self.mj.mj_name2id(self.model, self.mj.mjtObj.mjOBJ_JOINT, n)
               for n in ("wheel_l", "wheel_r")]
        self._wheel_dof = [int(self.model.jnt_dofadr[j]) for j in jid]
        names = [f"a{i + 1}" for i in range(problem.p)]
        self._arm_q = [int(self.model.jnt_qposadr[self.mj.mj_name2id(
            self.model, self.mj.mjtObj.mjOBJ_JOINT, n)]) for n in names]
        self.last_start: Array | None = None

    def _reset(self, x: Array) -> Array:
        """The robot placed at the start posture (with the reset error) and the arm at the
        true joints; returns the true start posture."""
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

    def play(self, u_of_t: Any, x: Array, T: float) -> tuple[Array, Array]:
        """Simulate the controls ``u_of_t(t) -> (v, w)`` for ``T`` seconds with the arm at
        ``x``; returns the true end effector at T and the measured start posture."""
        mj, m, d = self.mj, self.model, self.data
        self._reset(x)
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
            speed = d.qvel[self._wheel_dof]
            err = ref - speed
            integ += err * dt
            d.ctrl[:2] = np.clip(self.kp * err + self.ki * integ, -20.0, 20.0)
            mj.mj_step(m, d)
        tip = np.array(d.site_xpos[self._tip])
        return tip, start

    def __call__(self, trial: Trial) -> Measurement:
        """Play ``trial.motion`` and measure the end effector at T (and the start posture)."""
        pr = self.problem
        table = trial.motion
        t = table["t"].to_numpy()
        u = table[[str(s) for s in pr.model.u]].to_numpy()
        x = table[[str(s) for s in pr.model.x]].to_numpy()[0]

        def u_of_t(tt: float) -> tuple[float, float]:
            return float(np.interp(tt, t, u[:, 0])), float(np.interp(tt, t, u[:, 1]))

        tip, start = self.play(u_of_t, x, pr.T)
        y = tip[:pr.dim].copy()
        if self.noise:
            y += self.rng.normal(0.0, self.noise, y.shape)
            start[:2] += self.rng.normal(0.0, self.noise, 2)
        self.last_start = start
        return Measurement(y, start)
