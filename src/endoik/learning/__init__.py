"""Trials on a plant: iterative learning control (11) with the error measured on the robot.

:class:`Learner` (ask/tell) and :func:`learn` (blocking, against a callable plant), the
learning operators of :mod:`endoik.learning.operators`, and the plants of
:mod:`endoik.learning.plants` (a deterministic :class:`~endoik.learning.plants.ModelPlant`, and
the MuJoCo :class:`~endoik.learning.mujoco.MujocoPlant` of the optional extra ``sim``).
"""

from __future__ import annotations

from endoik.learning.learner import (
           FORMAT,
           Learner,
           LearnResult,
           LearnStatus,
           Measurement,
           Trial,
           learn,
)
from endoik.learning.operators import Broyden, ModelJacobian, Replan

__all__ = ["FORMAT", "Broyden", "LearnResult", "LearnStatus", "Learner", "Measurement",
           "ModelJacobian", "Replan", "Trial", "learn"]
