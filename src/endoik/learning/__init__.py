"""Trials on a plant: iterative learning control (11) with the error measured on the robot.

:class:`Learner` (ask/tell) and :func:`learn` (blocking, against a callable plant), the
learning operators of :mod:`endoik.learning.operators`, and the plants of
:mod:`endoik.learning.plants` (a deterministic :class:`~endoik.learning.plants.ModelPlant`, and
the MuJoCo :class:`~endoik.learning.mujoco.MujocoPlant` of the optional extra ``sim``).
"""

from __future__ import annotations

from endoik.learning.history import FORMAT
from endoik.learning.learner import Learner, learn
from endoik.learning.operators import Broyden, ModelJacobian, Replan
from endoik.learning.options import LearnOptions
from endoik.learning.trials import LearnResult, LearnStatus, Measurement, Trial

__all__ = ["FORMAT", "Broyden", "LearnOptions", "LearnResult", "LearnStatus", "Learner",
           "Measurement", "ModelJacobian", "Replan", "Trial", "learn"]
