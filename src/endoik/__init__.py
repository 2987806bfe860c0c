"""endoik: inverse kinematics of mobile manipulators in the endogenous configuration space.

The collision geometry (:mod:`endoik.geometry`, ``Collision``, ``Scene``) and the learning
loop (``Learner``, ``LearnResult``, ``learn``) are imported when first read: a solve uses
neither.
"""

from endoik import _startup  # isort: skip  (first: it pauses the collector during the import)
from typing import TYPE_CHECKING

from endoik import models
from endoik.constraints import ControlBounds, JointLimits, Obstacle, StateBounds
from endoik.errors import (
    ChoiceError,
    EndoikError,
    ExpressionError,
    InvalidInputError,
    InvalidTypeError,
    KernelCacheWarning,
    ModelError,
    NonFiniteError,
    ShapeError,
)
from endoik.problem import tasks
from endoik.problem.basis import Basis
from endoik.problem.model import Model
from endoik.problem.problem import Problem, Trajectory
from endoik.problem.robot import Robot, State
from endoik.problem.tasks import Task
from endoik.solver import inverses, strategies
from endoik.solver.inverses import SingularConfigurationError
from endoik.solver.objectives import MinNorm
from endoik.solver.options import Options
from endoik.solver.result import BatchResult, ConstrainedResult, FlowSettings, Settings, SolveResult
from endoik.solver.solver import Replay, replay, restart_starts, solve, solve_flow, solve_many
from endoik.solver.strategies import SRI, AdaptiveStep, FixedStep, PseudoInverse, Transpose
from endoik.solver.timing import retime
from endoik.status import Status

if TYPE_CHECKING:
    from endoik import geometry
    from endoik.geometry import Collision, Scene
    from endoik.learning import Learner, LearnResult, learn

_startup.resume()

#: Names of the packages a solve does not import, imported when first read.
_DEFERRED = {"geometry": "endoik.geometry", "Collision": "endoik.geometry",
             "Scene": "endoik.geometry", "Learner": "endoik.learning",
             "LearnResult": "endoik.learning", "learn": "endoik.learning"}


def __getattr__(name: str) -> object:
    """The package or name ``name`` of :data:`_DEFERRED`, imported now."""
    if name not in _DEFERRED:
        raise AttributeError(f"module 'endoik' has no attribute {name!r}")
    import importlib

    module = importlib.import_module(_DEFERRED[name])
    value = module if name == "geometry" else getattr(module, name)
    globals()[name] = value
    return value

__version__ = "0.1.0"

__all__ = [
    "SRI",
    "AdaptiveStep",
    "Basis",
    "BatchResult",
    "ChoiceError",
    "Collision",
    "ConstrainedResult",
    "ControlBounds",
    "EndoikError",
    "ExpressionError",
    "FixedStep",
    "FlowSettings",
    "InvalidInputError",
    "InvalidTypeError",
    "JointLimits",
    "KernelCacheWarning",
    "LearnResult",
    "Learner",
    "MinNorm",
    "Model",
    "ModelError",
    "NonFiniteError",
    "Obstacle",
    "Options",
    "Problem",
    "PseudoInverse",
    "Replay",
    "Robot",
    "Scene",
    "Settings",
    "ShapeError",
    "SingularConfigurationError",
    "SolveResult",
    "State",
    "StateBounds",
    "Status",
    "Task",
    "Trajectory",
    "Transpose",
    "__version__",
    "geometry",
    "inverses",
    "learn",
    "models",
    "replay",
    "restart_starts",
    "retime",
    "solve",
    "solve_flow",
    "solve_many",
    "strategies",
    "tasks",
]
