"""endoik: inverse kinematics of mobile manipulators in the endogenous configuration space."""

from . import _startup  # isort: skip  (first: it pauses the collector during the import)
from . import geometry, inverses, models, strategies, tasks
from .basis import Basis
from .constraints import ControlBounds, JointLimits, Obstacle, StateBounds
from .errors import (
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
from .geometry import Collision, Scene
from .inverses import SingularConfigurationError
from .learning import Learner, LearnResult, learn
from .model import Model
from .objectives import MinNorm
from .problem import Problem, Trajectory
from .result import BatchResult, FlowSettings, Settings, SolveResult
from .robot import Robot, State
from .solver import Replay, replay, restart_starts, solve, solve_flow, solve_many
from .status import Status
from .strategies import SRI, AdaptiveStep, FixedStep, PseudoInverse, Transpose
from .tasks import Task
from .timing import retime

_startup.resume()

__version__ = "0.1.0"

__all__ = [
    "SRI",
    "AdaptiveStep",
    "Basis",
    "BatchResult",
    "ChoiceError",
    "Collision",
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
