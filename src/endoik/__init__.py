"""endoik: inverse kinematics of mobile manipulators in the endogenous configuration space."""

from . import inverses, models
from .basis import Basis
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
from .model import Model
from .problem import Problem, Trajectory
from .solve import BatchResult, SolveResult, solve, solve_flow, solve_many

__version__ = "0.1.0"

__all__ = [
    "Basis",
    "BatchResult",
    "ChoiceError",
    "EndoikError",
    "ExpressionError",
    "InvalidInputError",
    "InvalidTypeError",
    "KernelCacheWarning",
    "Model",
    "ModelError",
    "NonFiniteError",
    "Problem",
    "ShapeError",
    "SolveResult",
    "Trajectory",
    "__version__",
    "inverses",
    "models",
    "solve",
    "solve_flow",
    "solve_many",
]
