"""The inverse kinematics problem: kinematics (2), Jacobian (5), adjoint (8), dexterity (9)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _validate as v
from .basis import Basis
from .codegen import load_kernels
from .errors import ChoiceError, InvalidInputError, InvalidTypeError
from .model import Model

__all__ = ["METRICS", "Problem", "Trajectory"]

METRICS = ("coefficients", "L2")


@dataclass(frozen=True)
class Trajectory:
    """Motion on the time grid: ``t`` (N+1,), platform ``q`` (N+1, n), end effector ``y``
    (N+1, r), controls ``u`` (N+1, m) and the (constant) arm joints ``x`` (p,)."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    y: NDArray[np.float64]
    u: NDArray[np.float64]
    x: NDArray[np.float64]


class Problem:
    """A model with a control basis, horizon T (from the basis), start posture and metric.

    ``c = (lambda, x)`` in R^s, s = m b + p, lambda control-major (see :class:`Basis`).
    ``metric="coefficients"`` uses ``M = I`` (the paper's Section 5); ``metric="L2"`` uses the
    inner product (3), ``M = blockdiag(Q, W)`` with ``Q = int P' R P dt`` (``R`` an (m, m) matrix
    or a callable of t, default I) and ``W`` (p, p), default I. RK4 runs on ``steps`` equal steps.
    A stationary arm (n = 0) takes no basis, and then ``c = x``.
    """

    def __init__(self, model: Model, basis: Basis | None = None, *, q0: Any = None,
                 steps: int = 200, metric: str = "coefficients", R: Any = None,
                 W: Any = None) -> None:
        if not isinstance(model, Model):
            raise InvalidTypeError("model", model, "an endoik.Model")
        self.model = model
        n, m, p = model.n, model.m, model.p
        if n == 0:
            if basis is not None:
                raise InvalidInputError("basis", basis, "None for a stationary arm (n = 0)")
        elif not isinstance(basis, Basis):
            raise InvalidTypeError("basis", basis, "an endoik.Basis for a platform (n > 0)")
        self.basis = basis
        self.steps = v.integer("steps", steps, low=1, high=10_000_000)
        self.q0 = np.zeros(n) if q0 is None else v.vector("q0", q0, n)
        if not isinstance(metric, str) or metric not in METRICS:
            raise ChoiceError("metric", metric, METRICS)
        self.metric = metric
        b = basis.size if basis is not None else 0
        self.b = b
        self.s = m * b + p
        self.T = basis.T if basis is not None else 0.0
        if metric == "coefficients":
            if R is not None or W is not None:
                raise InvalidInputError("metric", metric,
                                        "'L2' when R or W is given (coefficients uses M = I)")
            self.M = np.eye(self.s)
        else:
            Q = basis.gram(m, R) if basis is not None else np.zeros((0, 0))
            Wm = np.eye(p) if W is None else v.spd("W", W, p)
            self.M = np.zeros((self.s, self.s))
            self.M[: m * b, : m * b] = Q
            self.M[m * b :, m * b :] = Wm
        self.R = R
        self.W = W
        self.Minv = np.linalg.inv(self.M) if self.s else self.M.copy()
        self.Minv = 0.5 * (self.Minv + self.Minv.T)
        self.euclid = metric == "coefficients"
        N = self.steps if n > 0 else 0
        self.ht = self.T / self.steps if n > 0 else 0.0
        grid = np.arange(N) * self.ht
        if basis is not None:
            self.tab1 = basis.values(grid, side="right")
            self.tab2 = basis.values(grid + 0.5 * self.ht)
            self.tab4 = basis.values(grid + self.ht, side="left")
        else:
            self.tab1 = self.tab2 = self.tab4 = np.zeros((0, 0))
        self.prm = model.param_values

    # --- sizes and kernels ------------------------------------------------------------------
    @property
    def n(self) -> int:
        return self.model.n

    @property
    def m(self) -> int:
        return self.model.m

    @property
    def p(self) -> int:
        return self.model.p

    @property
    def r(self) -> int:
        return self.model.r

    @cached_property
    def kernels(self) -> ModuleType:
        """The compiled kernel module of the model, specialised on the basis size (generated
        and cached on first use)."""
        return load_kernels(self.model, self.b)

    @property
    def grid(self) -> NDArray[np.float64]:
        """The RK4 time grid ``t_k = k T / steps``, shape (steps+1,) (one point if n = 0)."""
        return np.linspace(0.0, self.T, self.steps + 1) if self.n else np.zeros(1)

    def config(self, c: Any, name: str = "c") -> NDArray[np.float64]:
        """``c`` checked: a finite vector of length s."""
        return v.vector(name, c, self.s)

    def task(self, y: Any, name: str = "target") -> NDArray[np.float64]:
        """A task-space point checked: a finite vector of length r."""
        return v.vector(name, y, self.r)

    def split(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lambda, x)`` from ``c``."""
        c = self.config(c)
        mb = self.m * self.b
        return c[:mb], c[mb:]

    def _args(self) -> tuple[Any, ...]:
        return (self.q0, self.prm, self.tab1, self.tab2, self.tab4, self.ht, self.m, self.b,
                self.r)

    # --- eqs. (2), (5), (8), (9) ------------------------------------------------------------
    def kinematics(self, c: Any) -> NDArray[np.float64]:
        """Kinematics ``K(c) = k(q(T), x)``, eq. (2), shape (r,)."""
        c = self.config(c)
        y = np.empty(self.r)
        self.kernels.forward(c, *self._args(), False, y, np.empty((self.r, self.s)))
        return y

    def kinematics_and_jacobian(self, c: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``K(c)`` (r,) and the Jacobian (5), (r, s), from one sensitivity integration."""
        c = self.config(c)
        y = np.empty(self.r)
        J = np.empty((self.r, self.s))
        self.kernels.forward(c, *self._args(), True, y, J)
        return y, J

    def jacobian(self, c: Any) -> NDArray[np.float64]:
        """Jacobian ``J(c) = [C(T) S(T), D(T)]``, eq. (5), shape (r, s); exact for the RK4 map."""
        return self.kinematics_and_jacobian(c)[1]

    def adjoint(self, c: Any) -> NDArray[np.float64]:
        """Adjoint Jacobian ``J*(c) = M^-1 J(c)'``, eq. (8) in coefficients, shape (s, r)."""
        return self.Minv @ self.jacobian(c).T

    def dexterity(self, c: Any) -> NDArray[np.float64]:
        """Dexterity matrix ``D(c) = J M^-1 J'``, eq. (9), shape (r, r)."""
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
        """Task-space error ``e = K(c) - y_d``, eq. (10)."""
        return self.kinematics(c) - self.task(target)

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
        N = self.steps if self.n else 0
        qs = np.zeros((N + 1, self.n))
        ys = np.zeros((N + 1, self.r))
        self.kernels.trajectory(c, self.q0, self.prm, self.tab1, self.tab2, self.tab4, self.ht,
                                self.m, self.b, self.r, qs, ys)
        t = self.grid
        return Trajectory(t=t, q=qs, y=ys, u=self.controls(c, t), x=self.split(c)[1].copy())

    def default_start(self) -> NDArray[np.float64]:
        """The documented default start: every coefficient and joint 0.1 (the paper's lambda0).

        It is non-singular for the catalogue models: the platform moves, and no arm is
        stretched or folded.
        """
        return np.full(self.s, 0.1)

    def describe(self) -> dict[str, Any]:
        """Settings as a JSON-ready dictionary."""
        return {
            "model": self.model.name, "n": self.n, "m": self.m, "p": self.p, "r": self.r,
            "s": self.s, "basis": self.basis.describe() if self.basis else None,
            "T": self.T, "steps": self.steps, "q0": self.q0.tolist(), "metric": self.metric,
            "params": {str(k): val for k, val in self.model.params.items()},
        }

    def __repr__(self) -> str:
        return (f"Problem({self.model.name!r}, s={self.s}, T={self.T:g}, steps={self.steps}, "
                f"metric={self.metric!r})")
