"""The inverse kinematics problem: kinematics (2), Jacobian (5), adjoint (8), dexterity (9)."""

from __future__ import annotations

import copy
import weakref
from dataclasses import dataclass, field, fields
from types import ModuleType
from typing import Any, TypedDict, Unpack, cast

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik._kept import KEPT
from endoik.errors import ChoiceError, ImmutableError, InvalidInputError, InvalidTypeError
from endoik.kernels.adapter import Engine
from endoik.problem.basis import Basis
from endoik.problem.model import Model
from endoik.problem.robot import robot_defaults
from endoik.problem.tasks import Task
from endoik.problem.whitening import Whitening, metric_of

__all__ = ["METRICS", "Problem", "Trajectory"]

METRICS = ("coefficients", "L2")


@dataclass(frozen=True)
class Trajectory:
    """Motion on the time grid: ``t`` (N+1,), platform ``q`` (N+1, n), end effector ``y``
    (N+1, r), controls ``u`` (N+1, m) and the (constant) arm joints ``x`` (p,).

    Parameters
    ----------
    t : ndarray
        The time grid (N+1,).
    q : ndarray
        Platform postures (N+1, n).
    y : ndarray
        End-effector outputs (N+1, r).
    u : ndarray
        Controls (N+1, m).
    x : ndarray
        Arm joints (p,).

    Examples
    --------
    >>> import endoik as ek
    >>> pr = ek.Problem(ek.models.unicycle_2r(), ek.Basis.fourier(1, T=1.0), steps=50)
    >>> ek.Trajectory is type(pr.trajectory(pr.default_start()))
    True
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    y: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]


class ProblemOptions(TypedDict, total=False):
    """The keyword settings of :class:`Problem` (see its Parameters).

    Parameters
    ----------
    q0, steps, metric, R, W, constraints, task, start, limits, velocity, T
        As for :class:`Problem`.
    """

    q0: Any
    steps: int
    metric: str
    R: Any
    W: Any
    constraints: Any
    task: Any
    start: Any
    limits: bool | None
    velocity: bool | None
    T: Any


@dataclass(frozen=True)
class _Options:
    """The keyword settings of :class:`Problem` with their defaults."""

    q0: Any = None
    steps: int = 200
    metric: str = "coefficients"
    R: Any = None
    W: Any = None
    constraints: Any = ()
    task: Any = None
    start: Any = None
    limits: bool | None = None
    velocity: bool | None = None
    T: Any = None


_OPTIONS = frozenset(f.name for f in fields(_Options))


@dataclass
class _Beside:
    """What a problem keeps beside its definition: its kernels' adapter (with their workspace),
    the problem on other grids and without its constraints."""

    engine: Engine
    refined: dict[int, Problem] = field(default_factory=dict)
    free: Problem | None = None


#: Each live problem's :class:`_Beside`, dropped with the problem: the engine reads the problem
#: through a weak proxy, so that the entry does not keep its key alive.
_BESIDE: weakref.WeakKeyDictionary[Problem, _Beside] = weakref.WeakKeyDictionary()


def _grid_steps(basis: Basis | None, steps: int) -> int:
    """``steps`` rounded up to a multiple of the pieces of a piecewise-constant basis, so that
    every jump lies on a grid point."""
    if basis is not None and basis.kind == "piecewise" and steps % basis.size:
        return basis.size * -(-steps // basis.size)
    return steps


class Problem:
    """The inverse kinematics problem: a model, a control basis, horizon T, start and metric.

    ``c = (lambda, x)`` in R^s, s = m b + p, lambda control-major (see :class:`Basis`).

    Parameters
    ----------
    model : Model
        The kinematics (1).
    basis : Basis, optional
        The control basis on ``[0, T]`` (T comes from it); None for a stationary arm (n = 0),
        where ``c = x``.
    q0 : array_like, optional
        Start posture (n,), default 0.
    steps : int
        RK4 steps on ``[0, T]``. With a piecewise-constant basis the grid must hold every jump:
        ``steps`` is rounded up to a multiple of the number of pieces.
    metric : {"coefficients", "L2"}
        ``"coefficients"`` uses ``M = I`` (the paper's Section 5); ``"L2"`` the inner product
        (3), ``M = blockdiag(Q, W)`` with ``Q = int P' R P dt``.
    R : array_like or callable, optional
        (m, m) matrix or a callable of t, the metric of the controls (L2 only), default I.
    W : array_like, optional
        (p, p) metric of the arm joints (L2 only), default I.
    constraints : sequence, optional
        Constraints along the motion (see :mod:`endoik.constraints`).
    task : Task, optional
        What of the raw output ``K(c)`` (r,) is compared with the target (see
        :mod:`endoik.problem.tasks`): default the model's own ``Model.task``, and without one the
        paper's ``e = K(c) - y_d``. A pose task takes 4x4 targets and has a 6-D error.
    start : State, optional
        Where the robot is at ``t = 0`` (:class:`~endoik.problem.robot.State`): the platform's
        posture and the arm's joints. For a robot the default is ``State()``, the platform at
        the origin and every joint at its home (the middle of its limits); it sets ``q0``
        (which is then not given) and the start of a static arm's joints.
    limits : bool, optional
        Keep the arm's joints within the model's own limits (``JointLimits()``); default on
        for a robot (``Model.robot``), off otherwise.
    velocity : bool, optional
        Bound each control by the robot's speed limits (``ControlBounds``); default on for a
        robot whose horizon is fixed. With ``T="auto"`` the motion is instead timed to those
        limits after the solve (:func:`endoik.retime`).
    T : float or "auto", optional
        The horizon when no basis is given (a robot's default basis is then
        :meth:`Basis.at_rest` on it), or ``"auto"``: plan on a nominal horizon and let the
        solve rescale time to the shortest horizon meeting the speed limits, the default for
        a robot without a basis.

    Raises
    ------
    InvalidInputError
        A parameter of the wrong type, shape or range, or an L2 metric whose Gram matrix is
        singular or ill-conditioned (a degenerate basis).

    Examples
    --------
    The paper's formulation on a robot, every robot default switched off:

    >>> import endoik as ek  # doctest: +SKIP
    >>> ek.Problem(ek.models.tiago(arm="static"), ek.Basis.fourier(3, T=1.0),
    ...            limits=False, velocity=False)  # doctest: +SKIP
    """

    #: Largest accepted condition number of the metric M.
    MAX_CONDITION = 1e12
    _small: tuple[Any, ...] | None = None  # what solves read of it (solver.calls.small)

    def __init__(self, model: Model, basis: Basis | None = None,
                 **options: Unpack[ProblemOptions]) -> None:
        for key in options:
            if key not in _OPTIONS:
                raise TypeError(f"Problem.__init__() got an unexpected keyword argument {key!r}")
        o = _Options(**options)
        if not isinstance(model, Model):
            raise InvalidTypeError("model", model, "an endoik.Model")
        self.model = model
        d = robot_defaults(model, basis, o.q0, o.constraints, o.start, o.limits, o.velocity, o.T)
        basis, q0, constraints = d.basis, d.q0, d.constraints
        #: The start state (None: ``q0`` as given).
        self.start = d.start
        self._x_start = d.x_start
        #: ``"auto"``: a solve times the motion to the speed limits; ``"fixed"``: T as given.
        self.timing = d.timing
        #: The task, or None for ``e = K(c) - y_d`` (an identity task is the same).
        self.task: Task | None = self._checked_task(model, o.task)
        n, m, p = model.n, model.m, model.p
        #: (n, m, p, r, dim), read often: the model's sizes come from SymPy matrices
        self._sizes = (n, m, p, model.r, self.task.dim if self.task is not None else model.r)
        if n == 0:
            if basis is not None:
                raise InvalidInputError("basis", basis, "None for a stationary arm (n = 0)")
        elif not isinstance(basis, Basis):
            raise InvalidTypeError("basis", basis, "an endoik.Basis for a platform (n > 0)")
        self.basis = basis
        self.steps = _grid_steps(basis, v.integer("steps", o.steps, low=1, high=10_000_000))
        self.q0 = np.zeros(n) if q0 is None else v.vector("q0", q0, n)
        metric = o.metric
        if not isinstance(metric, str) or metric not in METRICS:
            raise ChoiceError("metric", metric, METRICS)
        self.metric = metric
        b = basis.size if basis is not None else 0
        v.check_problem_memory(steps=self.steps if n else 0, b=b, model=model,
                               names="steps and basis")
        self._b = b
        self._s = m * b + p
        self._T = basis.T if basis is not None else 0.0
        self._M, self._Minv, self._whitening = metric_of(basis, m, p, metric, o.R, o.W,
                                                         self.MAX_CONDITION)
        self.R = o.R
        self.W = o.W
        self._euclid = metric == "coefficients"
        self._prm = model.param_values
        self._tabulate()
        self._bind(constraints)
        self._frozen = True  # every derived table is built: no assignment from here on

    @staticmethod
    def _checked_task(model: Model, task: Any) -> Task | None:
        """The task compared with the target (the model's own when None is given), checked
        against the model's raw outputs; None for an identity task."""
        task = model.task if task is None else task
        if task is not None:
            if not isinstance(task, Task):
                raise InvalidTypeError("task", task, "an endoik.problem.tasks.Task or None")
            if task.r != model.r:
                raise InvalidInputError("task", task, f"a task reading the model's r = "
                                        f"{model.r} raw outputs, not {task.r}")
        return None if task is None or task.identity else task

    def _bind(self, constraints: Any) -> None:
        """Sets :attr:`constraints`, refusing too many or any that does not fit the model."""
        from endoik.constraints import bind

        self.constraints = tuple(constraints) if constraints is not None else ()
        if len(self.constraints) > v.MAX_CONSTRAINTS:
            raise InvalidInputError("constraints", f"{len(self.constraints)} constraints",
                                    f"at most {v.MAX_CONSTRAINTS} constraints (each one "
                                    "adds its rows to every iteration)")
        if self.constraints:
            bind(self, self.constraints)  # refuse what does not fit the model now

    def __setattr__(self, name: str, value: Any) -> None:
        if self.__dict__.get("_frozen") and not name.startswith("_"):
            raise ImmutableError(name, value, "no assignment: a Problem is immutable after "
                                 "construction, its tables derived from its settings (use "
                                 "problem.refined(steps) for another grid, or build a new "
                                 "Problem)")
        super().__setattr__(name, value)
        self.__dict__.pop("_small", None)
        beside = _BESIDE.get(self)
        if beside is not None:  # the kernels' arguments are gathered again
            beside.engine._loop_args = beside.engine._metric = None

    def _beside(self) -> _Beside:
        """The engine and derived problems kept beside this problem (made on first use)."""
        beside = _BESIDE.get(self)
        if beside is None:
            beside = _BESIDE[self] = _Beside(Engine(cast(Problem, weakref.proxy(self))))
        return beside

    @property
    def _engine(self) -> Engine:
        return self._beside().engine

    def __getstate__(self) -> dict[str, Any]:
        """The problem without its compiled kernels (a module cannot be pickled) and what
        solves kept with it: unpickled, it loads them again from the kernel cache."""
        state = dict(self.__dict__)
        for key in ("_engine", "_refined", "_free", "_small", KEPT):  # not the definition
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def _tabulate(self) -> None:
        """Basis values at the RK4 stage times ``t_k``, ``t_k + h/2``, ``t_k + h``."""
        basis = self.basis
        self._ht = self.T / self.steps if self.n > 0 else 0.0
        if basis is None:
            self._tab1 = self._tab2 = self._tab4 = np.zeros((0, 0))
            return
        N = self.steps
        if basis.kind == "piecewise":
            # jumps lie on grid points: step k lies inside piece (k P) // N, in integers
            tab = np.zeros((N, basis.size))
            tab[np.arange(N), (np.arange(N) * basis.size) // N] = 1.0
            self._tab1 = self._tab2 = self._tab4 = tab
        else:
            grid = np.arange(N) * self.ht
            self._tab1 = basis.values(grid, side="right")
            self._tab2 = basis.values(grid + 0.5 * self.ht)
            self._tab4 = basis.values(grid + self.ht, side="left")
        if self.whitening is not None:
            self._white_tabs = tuple(self.whitening.table(tab)
                                    for tab in (self.tab1, self.tab2, self.tab4))

    def refined(self, steps: int) -> Problem:
        """The same problem on a grid of ``steps`` RK4 steps (sharing the compiled kernels)."""
        steps = v.integer("steps", steps, low=1, high=10_000_000)
        if steps == self.steps:
            return self
        refined = self._beside().refined
        if steps not in refined:
            new = copy.copy(self)
            new.__dict__["_frozen"] = False  # its tables are derived here, then frozen
            new.steps = _grid_steps(self.basis, steps)
            new._tabulate()
            new._engine._module = self._engine.module
            new._frozen = True
            refined[steps] = new
        return refined[steps]

    def _unconstrained(self) -> Problem:
        """The same problem without its constraints (sharing the compiled kernels), kept; its
        horizon is fixed (the constrained solve that asks for it times the motion once)."""
        if not self.constraints:
            return self
        beside = self._beside()
        if beside.free is None:
            free = copy.copy(self)
            free.__dict__["constraints"] = ()
            free.__dict__["timing"] = "fixed"
            free._engine._module = self._engine.module
            beside.free = free
        return beside.free

    # --- derived from the definition (read-only) ----------------------------------------------
    @property
    def b(self) -> int:
        """Number of basis functions (0 without a basis)."""
        return self._b

    @property
    def s(self) -> int:
        """Dimension of the configuration ``c = (lambda, x)``: ``s = m b + p``."""
        return self._s

    @property
    def T(self) -> float:
        """The horizon, the basis's T (0 for a stationary arm)."""
        return self._T

    @property
    def M(self) -> NDArray[np.float64]:
        """The metric of the inner product (3), (s, s): ``I`` or ``blockdiag(Q, W)``."""
        return self._M

    @property
    def Minv(self) -> NDArray[np.float64]:
        """The inverse of :attr:`M`, (s, s)."""
        return self._Minv

    @property
    def euclid(self) -> bool:
        """Whether the metric is ``M = I`` (``metric="coefficients"``)."""
        return self._euclid

    @property
    def whitening(self) -> Whitening | None:
        """The loop's orthonormalised coordinates (see :mod:`endoik.problem.whitening`), or
        None."""
        return self._whitening

    @property
    def prm(self) -> NDArray[np.float64]:
        """The model's parameter values, in the order of ``Model.param_symbols``."""
        return self._prm

    @property
    def ht(self) -> float:
        """The RK4 step ``T / steps`` (0 for a stationary arm)."""
        return self._ht

    @property
    def tab1(self) -> NDArray[np.float64]:
        """Basis values (steps, b) at the RK4 stage times ``t_k``."""
        return self._tab1

    @property
    def tab2(self) -> NDArray[np.float64]:
        """Basis values (steps, b) at the RK4 stage times ``t_k + h/2``."""
        return self._tab2

    @property
    def tab4(self) -> NDArray[np.float64]:
        """Basis values (steps, b) at the RK4 stage times ``t_k + h``."""
        return self._tab4

    @property
    def white_tabs(self) -> tuple[NDArray[np.float64], ...]:
        """The tables of the orthonormalised basis, for the compiled loop (only with a
        :attr:`whitening`)."""
        return self._white_tabs

    @property
    def x_start(self) -> NDArray[np.float64] | None:
        """The start of a static arm's joints from the start state (None without one)."""
        return self._x_start

    # --- sizes and kernels ------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Platform posture dimension."""
        return self._sizes[0]

    @property
    def m(self) -> int:
        """Number of platform controls."""
        return self._sizes[1]

    @property
    def p(self) -> int:
        """Number of arm joints."""
        return self._sizes[2]

    @property
    def r(self) -> int:
        """Task-space dimension."""
        return self._sizes[3]

    @property
    def dim(self) -> int:
        """Size of the task error e (r without a task; 6 for a pose task)."""
        return self._sizes[4]

    @property
    def engine(self) -> Engine:
        """The adapter to the compiled kernels (compiled on first use)."""
        return self._engine

    @property
    def kernels(self) -> ModuleType:
        """The compiled kernel module of the model (generated and cached on first use)."""
        return self._engine.module

    @property
    def grid(self) -> NDArray[np.float64]:
        """The RK4 time grid ``t_k = k T / steps``, shape (steps+1,) (one point if n = 0)."""
        return np.linspace(0.0, self.T, self.steps + 1) if self.n else np.zeros(1)

    def config(self, c: Any, name: str = "c") -> NDArray[np.float64]:
        """``c`` checked: a finite vector of length s."""
        return v.vector(name, c, self.s)

    def target(self, y: Any, name: str = "target") -> NDArray[np.float64]:
        """A target checked, as the flat vector the solver compares with: a finite vector of
        length r, or with a task what :meth:`Task.target` accepts (a 4x4 pose for a pose
        task)."""
        if self.task is not None:
            return self.task.target(y, name)
        return v.vector(name, y, self.r)

    def task_error(self, y: Any, target: NDArray[np.float64]) -> NDArray[np.float64]:
        """The error (10) of a raw output ``y`` (r,) against a checked ``target``, (dim,)."""
        if self.task is not None:
            return self.task.error(y, target)
        return np.asarray(y, dtype=np.float64) - target

    def error_and_jacobian(self, c: Any, target: Any) -> tuple[NDArray[np.float64],
                                                               NDArray[np.float64]]:
        """The error (10) (dim,) at ``c`` and its Jacobian ``Ey J`` (dim, s)."""
        yd = self.target(target)
        y, J = self.kinematics_and_jacobian(c)
        if self.task is None:
            return y - yd, J
        e, Ey = self.task.error_and_jacobian(y, yd)
        return e, Ey @ J

    def pose(self, c: Any) -> NDArray[np.float64]:
        """The end-effector pose at T as a 4x4 matrix (for a task with position and rotation,
        such as ``"pose"``)."""
        from endoik.problem.tasks import pose

        return pose(self, c)

    def split(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lambda, x)`` from ``c``."""
        c = self.config(c)
        mb = self.m * self.b
        return c[:mb], c[mb:]

    # --- eqs. (2), (5), (8), (9) ------------------------------------------------------------
    def kinematics(self, c: Any) -> NDArray[np.float64]:
        """Kinematics ``K(c) = k(q(T), x)``, eq. (2), shape (r,), on the RK4 grid."""
        return self._engine.forward(self.config(c), False)[1]

    def kinematics_and_jacobian(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``K(c)`` (r,) and the Jacobian (5), (r, s), from one sensitivity integration."""
        _ok, y, J = self._engine.forward(self.config(c), True)
        return y, J

    def jacobian(self, c: Any) -> NDArray[np.float64]:
        """Jacobian ``J(c) = [C(T) S(T), D(T)]``, eq. (5), shape (r, s); exact for the RK4 map."""
        return self.kinematics_and_jacobian(c)[1]

    def adjoint(self, c: Any) -> NDArray[np.float64]:
        """Adjoint Jacobian ``J*(c) = M^-1 J(c)'``, eq. (8) in coefficients, shape (s, r)."""
        return self.Minv @ self.jacobian(c).T

    def dexterity(self, c: Any) -> NDArray[np.float64]:
        """Dexterity matrix ``D(c) = J M^-1 J'``, eq. (9), shape (r, r).

        With ``metric="L2"`` this is the dexterity matrix (9) restricted to the basis: the
        operator ``J J*`` of the finite-dimensional configuration space.
        """
        J = self.jacobian(c)
        D = J @ self.Minv @ J.T
        return 0.5 * (D + D.T)

    def inner(self, c1: Any, c2: Any) -> float:
        """Inner product (3) of two configurations: ``c1' M c2``."""
        return float(self.config(c1, "c1") @ self.M @ self.config(c2, "c2"))

    def norm(self, c: Any) -> float:
        """RW-norm (4): ``sqrt(c' M c)``."""
        return float(np.sqrt(self.inner(c, c)))

    def error(self, c: Any, target: Any) -> NDArray[np.float64]:
        """Task-space error ``e = K(c) - y_d``, eq. (10) (the task's error with a task)."""
        return self.task_error(self.kinematics(c), self.target(target))

    def controls(self, c: Any, t: Any) -> NDArray[np.float64]:
        """Controls ``u(t) = P(t) lambda`` at times ``t``, shape (len(t), m)."""
        lam, _ = self.split(c)
        ts = v.times("t", t)
        if self.basis is None:
            return np.zeros((ts.size, 0))
        return self.basis.controls(lam, ts, self.m)

    def trajectory(self, c: Any) -> Trajectory:
        """Platform and end-effector trajectories on the RK4 grid, as in :meth:`kinematics`."""
        c = self.config(c)
        qs, ys = self._engine.trajectory(c)
        t = self.grid
        return Trajectory(t=t, q=qs, y=ys, u=self.controls(c, t), x=self.split(c)[1].copy())

    def default_start(self) -> NDArray[np.float64]:
        """The documented default start: every coefficient and joint 0.1 (the paper's lambda0);
        with a start state, a static arm's joints start where the state puts them.

        It is non-singular for the catalogue models: the platform moves, and no arm is
        stretched or folded.
        """
        c0 = np.full(self.s, 0.1)
        if self.x_start is not None:
            c0[self.m * self.b:] = self.x_start
        return c0

    def describe(self) -> dict[str, Any]:
        """Settings as a JSON-ready dictionary (enough to rebuild the problem)."""
        def matrix(value: Any) -> Any:
            if value is None:
                return None
            if callable(value):
                return "callable"
            return np.asarray(value, dtype=np.float64).tolist()

        return {
            "model": self.model.name, "n": self.n, "m": self.m, "p": self.p, "r": self.r,
            "s": self.s, "basis": self.basis.describe() if self.basis else None,
            "T": self.T, "steps": self.steps, "q0": self.q0.tolist(), "metric": self.metric,
            "R": matrix(self.R), "W": matrix(self.W),
            "params": self.model.named_params,
            "constraints": [getattr(cn, "describe", lambda cn=cn: repr(cn))()
                            for cn in self.constraints],
            "task": self.task.describe() if self.task is not None else None,
            "start": self.start.describe() if self.start is not None else None,
            "timing": self.timing,
        }

    def __repr__(self) -> str:
        return (f"Problem({self.model.name!r}, s={self.s}, T={self.T:g}, steps={self.steps}, "
                f"metric={self.metric!r})")
