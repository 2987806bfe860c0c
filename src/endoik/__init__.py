"""endoik: inverse kinematics of mobile manipulators in the endogenous configuration space."""

from . import _startup  # isort: skip  (first: it pauses the collector during the import)
from . import inverses, models, strategies, tasks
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
from .inverses import SingularConfigurationError
from .model import Model
from .objectives import MinNorm
from .problem import Problem, Trajectory
from .result import BatchResult, FlowSettings, Settings, SolveResult
from .solver import Replay, replay, restart_starts, solve, solve_flow, solve_many
from .status import Status
from .strategies import SRI, AdaptiveStep, FixedStep, PseudoInverse, Transpose
from .tasks import Task

_startup.resume()

__version__ = "0.1.0"

__all__ = [
    "SRI",
    "AdaptiveStep",
    "Basis",
    "BatchResult",
    "ChoiceError",
    "ControlBounds",
    "EndoikError",
    "ExpressionError",
    "FixedStep",
    "FlowSettings",
    "InvalidInputError",
    "InvalidTypeError",
    "JointLimits",
    "KernelCacheWarning",
    "MinNorm",
    "Model",
    "ModelError",
    "NonFiniteError",
    "Obstacle",
    "Problem",
    "PseudoInverse",
    "Replay",
    "Settings",
    "ShapeError",
    "SingularConfigurationError",
    "SolveResult",
    "StateBounds",
    "Status",
    "Task",
    "Trajectory",
    "Transpose",
    "__version__",
    "inverses",
    "models",
    "replay",
    "restart_starts",
    "solve",
    "solve_flow",
    "solve_many",
    "strategies",
    "tasks",
]
