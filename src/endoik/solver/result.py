"""What a solve returns: :class:`SolveResult` (one solve) and :class:`BatchResult` (many)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.solver.strategies import Inverse, StepRule
from endoik.status import Status

if TYPE_CHECKING:
    import pandas as pd

    from endoik.problem.problem import Problem, Trajectory

__all__ = ["DEFERRED", "WRITTEN", "BatchResult", "ConstrainedResult", "FlowSettings",
           "Settings", "SolveResult"]

Array = NDArray[np.float64]

#: The fields of a result made by ``SolveResult._deferred`` written together when one of them
#: is first read, in the order of its values (``_final_error``: ``final_error``'s value).
WRITTEN = ("status", "c", "iterations", "error", "target", "c0", "settings", "time_s",
           "evaluations", "problem", "_final_error")
_WRITTEN = frozenset(WRITTEN)
#: Where the function writing the fields of :data:`DEFERRED` lies in the values.
_SOURCE = len(WRITTEN)
#: The fields of such a result each written by its own call when first read.
DEFERRED = frozenset(("error_norms", "details", "message"))
_new = object.__new__


def norm(e: Any) -> float:
    """``||e||`` without floating-point warnings: NaN or infinity is a status, not a fault.

    Parameters
    ----------
    e : array_like
        The vector.

    Returns
    -------
    float
        Its Euclidean norm (NaN or infinity where it holds them).
    """
    with np.errstate(over="ignore", invalid="ignore"):
        return float(np.linalg.norm(np.asarray(e, dtype=np.float64)))


@dataclass(frozen=True)
class Settings:
    """The validated settings of a solve of iteration (17).

    Parameters
    ----------
    inverse : Inverse
        The Jacobian inverse (SRI, PseudoInverse, Transpose).
    step : StepRule
        The step rule (FixedStep, AdaptiveStep).
    tol : float
        The solve converges when the motion's error is at most ``tol``.
    max_iter : int
        Iteration limit (all grids together).
    div_bound : float or None
        ``||e||`` above which the solve has diverged (None: ``1e8 max(1, ||e0||)``).
    time_limit : float or None
        Wall-time limit in seconds.
    verify : bool
        Whether the motion is verified beyond the RK4 grid (and the grid refined if needed).
    max_refinements : int
        How many times the grid may be refined (or the tolerance tightened) during
        verification.


    Examples
    --------
    >>> import endoik as ek
    >>> ek.Options(kappa=0.5, h=0.1).settings.max_iter
    10000
    """

    inverse: Inverse
    step: StepRule
    tol: float
    max_iter: int
    div_bound: float | None = None
    time_limit: float | None = None
    verify: bool = True
    max_refinements: int = 4

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {"inverse": self.inverse.describe(), "step": self.step.describe(),
                "tol": self.tol, "max_iter": self.max_iter, "div_bound": self.div_bound,
                "time_limit": self.time_limit, "verify": self.verify,
                "max_refinements": self.max_refinements}


@dataclass(frozen=True)
class FlowSettings:
    """The validated settings of a solve of the flow (16) (see :func:`endoik.solve_flow`).

    Parameters
    ----------
    inverse : Inverse
        The flow's SRI inverse.
    gamma : float
        The gain of (16).
    tol, theta_max, rtol, atol : float
        The tolerance, the horizon and SciPy's tolerances.
    method : str
        SciPy's integration method.
    verify : bool
        Whether the motion is verified beyond the RK4 grid.

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> ek.solve_flow(pr, [1.0, 1.0, 1.0]).settings.method
    'LSODA'
    """

    inverse: Inverse
    gamma: float
    tol: float
    theta_max: float
    rtol: float
    atol: float
    method: str
    verify: bool = True

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings."""
        return {"flow": True, "inverse": self.inverse.describe(), "gamma": self.gamma,
                "tol": self.tol, "theta_max": self.theta_max, "rtol": self.rtol,
                "atol": self.atol, "method": self.method, "verify": self.verify}


@dataclass(frozen=True, repr=False)
class SolveResult:
    """Outcome of one solve. Print it for a summary; :attr:`status` says how it ended.

    Parameters
    ----------
    status : Status
        How the solve ended; ``converged`` only when the motion (not only its RK4 grid) reaches
        the target within ``tol``: ``final_error + discretisation_error <= tol``, re-checked
        at the returned ``c``.
    c : ndarray, shape (s,)
        The endogenous configuration reached, ``(lambda, x)``.
    iterations : int
        Iterations of (17) (for the flow (16): accepted integrator steps).
    error_norms : ndarray, shape (iterations + 1,)
        ``||e_k||`` per iteration, first entry ``||e_0||`` (for the flow: per integrator step).
    error : ndarray, shape (r,)
        The final task-space error ``e = K(c) - y_d`` on the result's RK4 grid.
    target, c0 : ndarray
        The target ``y_d`` and the start.
    settings : Settings or FlowSettings
        What was asked for.
    time_s, compile_s : float
        Seconds spent solving, and generating, compiling or loading kernels: the kernel
        module's SymPy code generation or its load from the cache (before the solve, reported
        by the first solve after it) and Numba's compiles at a kernel's first call (within
        the solve, so a first solve's ``time_s`` holds them too).
    evaluations : int
        Kinematics evaluations (for the flow: right-hand-side evaluations).
    message : str
        The status in words, with what to change.
    problem : Problem
        The problem on the grid the result was verified on (``steps`` may be finer than asked).
    discretisation_error : float
        Estimate of ``||K(c) - K_grid(c)||``, the motion's distance from the RK4 grid's map at
        ``c`` (from the same ``c`` on a grid twice as fine); 0 for a stationary arm.
    refinements : int
        How often verification refined the grid or tightened the tolerance.
    details : dict
        Facts of the run (the divergence bound used, the final step length, the last
        stationarity measure).


    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> res = ek.solve(pr, [1.0, 1.0, 1.0])
    >>> res.status, res.c.shape
    (<Status.CONVERGED: 'converged'>, (6,))
    """

    status: Status
    c: Array
    iterations: int
    error_norms: Array
    error: Array
    target: Array
    c0: Array
    settings: Settings | FlowSettings
    time_s: float
    evaluations: int
    message: str
    problem: Problem = field(compare=False)
    discretisation_error: float = 0.0
    refinements: int = 0
    compile_s: float = 0.0
    details: dict[str, Any] = field(default_factory=dict, compare=False)

    @classmethod
    def _deferred(cls, lazy: tuple[Any, ...]) -> SolveResult:
        """A result whose fields are written when first read, from ``lazy``: the values of
        :data:`WRITTEN` in its order (all written at the first read of any), then
        ``(function, *arguments)``, which writes each field of :data:`DEFERRED` when first
        read, as ``function(name, result, *arguments)``. The other fields keep their defaults
        unless set afterwards (``object.__setattr__``). A small solve's result is then one
        tuple of what the loop left (no copies, no validation: the values are the
        constructor's, already checked), its fields, message, history and details made only
        if asked for."""
        self = _new(cls)
        self.__dict__["_lazy"] = lazy
        return self

    def __getattr__(self, name: str) -> Any:
        # only reached for a field not yet written (see _deferred), which is then written once
        fields = self.__dict__
        lazy = fields.get("_lazy")
        if lazy is not None:
            if name in DEFERRED:
                value = lazy[_SOURCE](name, self, *lazy[_SOURCE + 1:])
                return fields.setdefault(name, value)
            if name in _WRITTEN:
                for key, value in zip(WRITTEN, lazy, strict=False):
                    fields.setdefault(key, value)
                return fields[name]
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def __getstate__(self) -> dict[str, Any]:
        """Every field written (the deferred ones too): the state of a result made by the
        constructor."""
        if "_lazy" in self.__dict__:
            for name in (*WRITTEN, *DEFERRED, "discretisation_error", "refinements",
                         "compile_s"):
                self.__dict__.setdefault(name, getattr(self, name))
        return {k: val for k, val in self.__dict__.items() if k != "_lazy"}

    @property
    def converged(self) -> bool:
        """Whether the motion reaches the target within ``tol`` (verified)."""
        return self.status == Status.CONVERGED

    @property
    def final_error(self) -> float:
        """``||e||`` at the returned ``c`` on the result's RK4 grid."""
        value = getattr(self, "_final_error", None)  # a deferred result's: written on read
        return norm(self.error) if value is None else value

    @property
    def steps(self) -> int:
        """RK4 steps of the grid the result was verified on."""
        return self.problem.steps

    @property
    def lam(self) -> Array:
        """Control coefficients lambda of the solution."""
        return self.problem.split(self.c)[0]

    @property
    def x(self) -> Array:
        """Arm joints x of the solution."""
        return self.problem.split(self.c)[1]

    @cached_property
    def trajectory(self) -> Trajectory:
        """Platform and end-effector trajectories of the solution on the RK4 grid (cached)."""
        return self.problem.trajectory(self.c)

    def controls(self, t: Any) -> Array:
        """Controls ``u(t)`` of the solution, shape (len(t), m)."""
        return self.problem.controls(self.c, t)

    def to_dict(self) -> dict[str, Any]:
        """Everything needed to rerun the result, JSON-ready; with the motion sampled for the
        view, :func:`endoik.io.export.result_record`."""
        out: dict[str, Any] = {
            "status": str(self.status), "converged": self.converged, "message": self.message,
            "iterations": self.iterations, "evaluations": self.evaluations,
            "final_error": self.final_error, "discretisation_error": self.discretisation_error,
            "refinements": self.refinements, "steps": self.steps,
            "time_s": self.time_s, "compile_s": self.compile_s,
            "target": self.target.tolist(), "c0": self.c0.tolist(), "c": self.c.tolist(),
            "lambda": self.lam.tolist(), "x": self.x.tolist(), "error": self.error.tolist(),
            "error_norms": self.error_norms.tolist(), "settings": self.settings.as_dict(),
            "details": self.details, "problem": self.problem.describe(),
        }
        return out

    def __repr__(self) -> str:
        return (f"SolveResult(status={str(self.status)!r}, iterations={self.iterations}, "
                f"final_error={self.final_error:.3e})")

    def __str__(self) -> str:
        with np.printoptions(precision=6, threshold=12, edgeitems=3):
            c = str(self.c)
        timing = self.details.get("timing") if isinstance(self.details, dict) else None
        timed = ""
        if timing and "velocity_ratio" in timing and timing["T"] != timing["T_planned"]:
            timed = (f"\n  timed to the speed limits: T = {timing['T']:.6g} (planned on "
                     f"{timing['T_planned']:g}, time scale {timing['scale']:.6g}); "
                     f"fastest: {timing['limiting']} at {timing['velocity_ratio']:.6g} of its "
                     "speed limit")
        return (f"{self!r}\n  {self.message}\n  discretisation error estimate "
                f"{self.discretisation_error:.2e} on {self.steps} RK4 steps{timed}\n  c = {c}")


@dataclass(frozen=True, repr=False)
class ConstrainedResult(SolveResult):
    """A :class:`~endoik.SolveResult` with the constraints' account.

    Parameters
    ----------
    binding : tuple of str
        Labels of the constraint components active at the returned ``c`` (within
        :data:`~endoik.solver.constrained_step.ACTIVE_TOL`), or of those that stopped the
        solve (status ``infeasible``), with the times where they bind.
    report : sequence of dict
        One entry per constraint component: ``label``, ``constraint`` (index in the list),
        ``max`` (the largest value of ``g`` along the motion; ``<= 0`` holds; for controls a
        bound valid between samples), ``at`` (its time) and ``active``. A tuple, or on the
        compiled constrained path a sequence whose entries are computed when first read.
    objective_value : float or None
        ``||c - c_ref||_W^2`` at ``c`` for a :class:`~endoik.solver.objectives.MinNorm` objective.


    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> res = ek.solve(pr, [1.0, 1.0, 1.0], objective=ek.MinNorm())
    >>> isinstance(res, ek.ConstrainedResult), res.binding
    (True, ())
    """

    binding: tuple[str, ...] = ()
    report: Sequence[dict[str, Any]] = field(default=(), compare=False)
    objective_value: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """:meth:`SolveResult.to_dict` with ``binding``, ``report`` and ``objective_value``."""
        out = super().to_dict()
        out["binding"] = list(self.binding)
        out["report"] = [dict(entry) for entry in self.report]
        out["objective_value"] = self.objective_value
        return out


def finite(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (valid JSON for any reader).

    Parameters
    ----------
    value : object
        A float, or a dict, list or tuple of them.

    Returns
    -------
    object
        ``value`` with non-finite floats as None (tuples as lists).
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(val) for k, val in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite(val) for val in value]
    return value


@dataclass(frozen=True, repr=False)
class BatchResult:
    """Outcome of :func:`endoik.solve_many`: one row per solve. Print it for a summary.

    Row ``i`` equals :func:`endoik.solve` of ``(targets[i], c0[i])`` bit for bit, verification
    included.


    Parameters
    ----------
    status : ndarray of Status, shape (P,)
        How each solve ended (an object array of :class:`~endoik.Status` members, each equal
        to its name).
    iterations, evaluations : ndarray of int, shape (P,)
        Iterations and kinematics evaluations per solve.
    final_error, discretisation_error : ndarray, shape (P,)
        ``||e||`` on the RK4 grid and the discretisation estimate per solve.
    c : ndarray, shape (P, s)
        The configurations reached.
    error_norms : ndarray or None
        The error histories, when recorded.
    settings : Settings
        What was asked for.
    time_s, compile_s : float
        Seconds solving, and loading or compiling kernels.
    targets, c0 : ndarray
        The targets and the starts.
    messages : tuple of str
        Each solve's status in words.

    Examples
    --------
    >>> import numpy as np
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.chained_form(3), ek.Basis.fourier(1, T=1.0))
    >>> batch = ek.solve_many(pr, np.array([[1.0, 1.0, 1.0]]))
    >>> batch.status[0] == "converged", batch.status[0] is ek.Status.CONVERGED
    (True, True)
    """

    status: NDArray[np.object_]
    iterations: NDArray[np.int64]
    final_error: Array
    c: Array
    evaluations: NDArray[np.int64]
    error_norms: Array | None
    settings: Settings
    time_s: float
    targets: Array
    c0: Array
    discretisation_error: Array
    messages: tuple[str, ...]
    compile_s: float = 0.0

    def __getattr__(self, name: str) -> Any:
        # only reached for deferred messages (see solve_many), which are then written once
        source = self.__dict__.get("_message_source") if name == "messages" else None
        if source is not None:
            return self.__dict__.setdefault("messages", tuple(source()))
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @classmethod
    def _deferred(cls, fields: dict[str, Any]) -> BatchResult:
        """A batch from its ``fields`` whose :attr:`messages` are written by
        ``fields["_message_source"]()`` when first read."""
        self = object.__new__(cls)
        object.__setattr__(self, "__dict__", fields)
        return self

    @property
    def converged(self) -> NDArray[np.bool_]:
        """Per row: whether the motion reaches its target within ``tol`` (verified)."""
        return self.status == Status.CONVERGED.value

    def __len__(self) -> int:
        return int(self.status.shape[0])

    def summary(self) -> dict[str, Any]:
        """Counts per status and quantiles of the iteration counts (JSON-ready)."""
        names, counts = np.unique(self.status, return_counts=True)
        its = self.iterations.astype(np.float64)
        q = np.quantile(its, [0.0, 0.5, 0.9, 1.0]) if len(self) else np.zeros(4)
        return {"solves": len(self), "converged": int(self.converged.sum()),
                "converged_fraction": float(self.converged.mean()) if len(self) else 0.0,
                "status_counts": {str(k): int(c) for k, c in zip(names, counts, strict=True)},
                "iterations": {"min": q[0], "median": q[1], "p90": q[2], "max": q[3]},
                "time_s": self.time_s}

    def to_dataframe(self) -> pd.DataFrame:
        """One row per solve: status, iterations, errors, the target and the solution."""
        import pandas as pd

        data: dict[str, Any] = {"status": self.status, "iterations": self.iterations,
                                "final_error": self.final_error,
                                "discretisation_error": self.discretisation_error,
                                "evaluations": self.evaluations}
        for j in range(self.targets.shape[1]):
            data[f"target_{j}"] = self.targets[:, j]
        for j in range(self.c.shape[1]):
            data[f"c_{j}"] = self.c[:, j]
        return pd.DataFrame(data)

    def __repr__(self) -> str:
        s = self.summary()
        return (f"BatchResult(solves={s['solves']}, converged={s['converged']}, "
                f"time_s={self.time_s:.3g})")

    def __str__(self) -> str:
        s = self.summary()
        counts = ", ".join(f"{k} {v}" for k, v in s["status_counts"].items())
        it = s["iterations"]
        return (f"{self!r}\n  {100 * s['converged_fraction']:.1f} % converged ({counts})\n"
                f"  iterations: median {it['median']:g}, 90 % {it['p90']:g}, max {it['max']:g}")
