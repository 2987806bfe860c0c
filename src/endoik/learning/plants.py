"""Plants: what plays a trial's motion and measures the end effector at T.

A plant is any callable ``plant(trial) -> measured`` (or a
:class:`~endoik.learning.Measurement` with the measured start posture). The learner never sees
inside it; it never sees the model. Two ship:

- :class:`ModelPlant`, deterministic: the same endoik model with perturbed parameters, control
  gains and joint offsets, so its Jacobian is known exactly (:meth:`ModelPlant.jacobian`) and
  the contraction of learning can be checked against ``rho(I - J_plant J^SRI)``;
- :class:`~endoik.learning.mujoco.MujocoPlant` (optional extra ``endoik[sim]``): a physics
  simulation of a differential-drive base with the arm on position servos.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import InvalidTypeError
from endoik.problem.problem import Problem

if TYPE_CHECKING:
    from endoik.learning.learner import Trial

__all__ = ["ModelPlant", "flat_of"]  # and MujocoPlant, imported on first use

Array = NDArray[np.float64]


def flat_of(problem: Problem, y: Array) -> Any:
    """Raw outputs ``y`` (r,) as a measurement in the target's format: a 4x4 pose for a pose
    task, the flat task vector for another task, ``y`` itself without one.

    Parameters
    ----------
    problem : Problem
        The problem whose target format is used.
    y : ndarray, shape (r,)
        The model's raw outputs.

    Returns
    -------
    ndarray
        The measurement.
    """
    task = problem.task
    if task is None:
        return np.array(y, dtype=np.float64)
    if task.is_pose:
        return task.pose_of(y)
    out = np.zeros(task.target_size)
    for code, ri, ti, _ei in task.spec:
        if code == 2:
            out[ti] = math.atan2(y[ri + 1], y[ri])
        elif code == 3:
            out[ti:ti + 9] = y[ri:ri + 9]
        else:
            out[ti] = y[ri]
    return out


class ModelPlant:
    """A deterministic plant: the model with perturbed parameters, gains and joint offsets.

    The plant's kinematics are ``K_p(c) = K'(S c + d)``: ``K'`` the model with ``params``
    changed (:meth:`~endoik.Model.with_params`, same compiled kernels), ``S`` scaling each
    control's coefficients by its gain (a wheel radius or track mismatch scales v and w), and
    ``d`` offsetting the arm joints. Its Jacobian is ``J_p(c) = J'(S c + d) S``.

    Parameters
    ----------
    problem : Problem
        The model's problem (basis, T, start, grid, task).
    params : dict, optional
        True parameter values by name (e.g. link lengths).
    gains : array_like, optional
        (m,) factors on the controls, default 1.
    joint_offsets : array_like, optional
        (p,) offsets of the arm joints, default 0.
    noise : float
        Standard deviation of a Gaussian added to every measured coordinate.
    seed : int
        Seed of the noise.
    """

    def __init__(self, problem: Problem, *, params: dict[str, float] | None = None,
                 gains: Any = None, joint_offsets: Any = None, noise: float = 0.0,
                 seed: int = 0) -> None:
        if not isinstance(problem, Problem):
            raise InvalidTypeError("problem", problem, "an endoik.Problem")
        model = problem.model.with_params(**params) if params else problem.model
        kw: dict[str, Any] = {"R": problem.R, "W": problem.W} if problem.metric == "L2" else {}
        self.problem = Problem(model, problem.basis, q0=problem.q0, steps=problem.steps,
                               metric=problem.metric, task=problem.task, **kw) \
            if model.n else Problem(model, task=problem.task)
        m, b, p = problem.m, problem.b, problem.p
        g = np.ones(m) if gains is None else v.vector("gains", gains, m)
        self.S = np.diag(np.concatenate([np.repeat(g, b), np.ones(p)]))
        self.d = np.zeros(problem.s)
        if joint_offsets is not None:
            self.d[m * b:] = v.vector("joint_offsets", joint_offsets, p)
        self.noise = v.real("noise", noise, low=0.0)
        self.rng = np.random.default_rng(v.integer("seed", seed, low=0))

    def true_c(self, c: Any) -> Array:
        """The configuration the plant really executes, ``S c + d``."""
        return v.own(self.S @ self.problem.config(c) + self.d)

    def output(self, c: Any) -> Array:
        """The plant's raw outputs at T, ``K'(S c + d)`` (r,), without noise."""
        return self.problem.kinematics(self.true_c(c))

    def error_and_jacobian(self, c: Any, target: Any) -> tuple[Array, Array]:
        """The plant's task error and its Jacobian ``J_p = J'(S c + d) S`` (dim, s)."""
        e, J = self.problem.error_and_jacobian(self.true_c(c), target)
        return e, J @ self.S

    def __call__(self, trial: Trial) -> Any:
        """Play ``trial`` and measure the end effector at T (with noise)."""
        out = flat_of(self.problem, self.output(trial.c))
        if self.noise:
            if out.shape == (4, 4):
                out[:3, 3] += self.rng.normal(0.0, self.noise, 3)
            else:
                out = out + self.rng.normal(0.0, self.noise, out.shape)
        return out


def __getattr__(name: str) -> Any:
    if name == "MujocoPlant":
        from endoik.learning.mujoco import MujocoPlant

        return MujocoPlant
    raise AttributeError(name)
