"""Constraints along the motion: joint limits, control bounds, state bounds and obstacles.

A constraint is a small frozen object a user puts in a list; :func:`bind` turns the list into
the rows ``g(c) <= 0`` that the constrained step of :mod:`endoik.solve.constrained` linearises at
the
points of a check grid, ``g(c + dc) ~ g(c) + dg/dc dc``, with the gradient of a state
``q(t_j)`` taken from the trajectory sensitivities ``S_j = dq_j/dlambda`` of eq. (6).

Where each kind is checked:

* :class:`JointLimits` on static arm joints ``x`` are rows in ``c`` itself (exact); on driven
  joints (postures ``q`` of the model) they are :class:`StateBounds`.
* :class:`ControlBounds` ``u(t) = P(t) lambda`` are linear in ``c``; they are imposed at the
  check times ``t_j`` with a margin that bounds how far ``u`` can rise between two samples
  (:func:`rise` with ``|u''| <= M2 = sum_j |lambda_ij| max|phi_j''|``, at most ``M2 dt^2 / 8``):
  the bound then holds for every ``t`` in ``[0, T]``, not only at the samples (exact for a
  piecewise-constant basis, whose pieces are checked once each).
* :class:`StateBounds` and :class:`Obstacle` act on the motion ``q(t)``; they are imposed on a
  grid ``factor`` times finer than the RK4 grid (a separate RK4 pass on that grid), with a
  margin that bounds how far the constrained function can rise between two samples: on an
  interval of length ``dt`` where ``|dphi/dt| <= L``, ``max phi <= (phi_a + phi_b + L dt)/2``,
  so imposing ``phi_j + L dt / 2 <= 0`` at both ends keeps ``phi <= 0`` on the whole interval
  (:class:`Speed`). ``L`` is ``||dphi/dq G(q)|| * max ||u||``: the control's part is a bound
  over the interval, from the coefficients' magnitudes times each basis function's maximum
  there (:func:`interval_maxima`); the model's part ``||dphi/dq G(q)||`` is the larger of its
  values at the interval's two ends, raised by :data:`GAIN_SLACK` (over one check interval it
  varies by ``O(dt)``; this is the one factor that is not a strict bound).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError, ShapeError

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = [
    "CONSTRAINT_KINDS",
    "POINTS",
    "BoundConstraints",
    "Constraint",
    "ControlBounds",
    "JointLimits",
    "Obstacle",
    "StateBounds",
    "bind",
    "constraint_from_text",
    "constraints_from_dict",
    "model_limits",
]

Array = NDArray[np.float64]

#: The points an :class:`Obstacle` may act on besides the names in ``Model.points``.
POINTS = ("platform", "end_effector")
#: How much the model's gain ``||dphi/dq G(q)||`` is raised over the larger of its values at
#: the ends of a check interval when it bounds the speed between them (see :class:`Speed`).
GAIN_SLACK = 1.1
#: Sub-samples per check interval at which :func:`interval_maxima` evaluates each basis
#: function before adding the derivative's bound over the half-spacing.
SUBSAMPLES = 8


def _bound(name: str, value: Any, *, default: float) -> float | tuple[float, ...]:
    """A bound: None (no bound), a real number (for every component) or a sequence of them;
    infinities are allowed (no bound on that component), NaN is not."""
    if value is None:
        return default
    if isinstance(value, (str, bytes)):
        raise InvalidTypeError(name, value, "a real number, a sequence of them, or None")
    if np.isscalar(value):
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                              np.floating)):
            raise InvalidTypeError(name, value, "a real number, a sequence of them, or None")
        if math.isnan(float(value)):
            raise InvalidInputError(name, value, "a number or +-inf, not NaN")
        return float(value)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "a real number, a sequence of them, or None") \
            from exc
    if arr.ndim != 1 or arr.size == 0:
        raise ShapeError(name, value, "a number or a non-empty 1-D sequence")
    if np.any(np.isnan(arr)):
        raise InvalidInputError(name, value, "numbers or +-inf, not NaN")
    return tuple(float(a) for a in arr)


def _sized(name: str, value: float | tuple[float, ...], size: int, what: str) -> Array:
    """A bound broadcast to ``size`` components, refusing another length."""
    if isinstance(value, tuple):
        if len(value) != size:
            raise ShapeError(name, list(value), f"{size} values, one per {what}")
        return np.array(value)
    return np.full(size, float(value))


def _ordered(label: str, lo: Array, hi: Array) -> None:
    bad = np.nonzero(~(lo <= hi))[0]
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(f"{label}.lower", lo.tolist(),
                                f"lower <= upper for every component (component {i}: "
                                f"{lo[i]} > {hi[i]})")


def _fmt(x: float) -> str:
    return f"{x:.6g}"


class Constraint:
    """Root of the constraint kinds; a constraint is bound to a problem by :func:`bind`."""

    kind: str = "constraint"

    def describe(self) -> dict[str, Any]:  # pragma: no cover - overridden
        raise NotImplementedError


@dataclass(frozen=True)
class JointLimits(Constraint):
    """Joint limits ``lower <= x <= upper`` on the arm joints.

    ``joints`` names the joints (symbols of ``Model.x``, or of ``Model.q`` for a driven arm whose
    joints are states, bounded along the whole motion); None means every static joint ``x`` in
    order. ``lower`` and ``upper`` are numbers (the same for each joint) or one per joint;
    None or an infinity leaves that side free.

    With neither ``lower`` nor ``upper`` the limits are the model's own (``Model.limits``,
    e.g. a URDF's): ``JointLimits()`` bounds every joint that has limits, ``JointLimits(
    joints=[...])`` the named ones. A JointLimits that bounds nothing (the model has no
    limits, or every bound is infinite) is refused when it is bound to a problem.

    Examples
    --------
    >>> JointLimits().uses_model_limits
    True
    >>> JointLimits(-1.0, 1.0, joints=["x1"]).uses_model_limits
    False
    """

    lower: Any = None
    upper: Any = None
    joints: Sequence[str] | None = None
    kind: str = field(default="joint_limits", init=False, repr=False)

    def __post_init__(self) -> None:
        if self.lower is None and self.upper is None:
            object.__setattr__(self, "lower", None)  # the model's own limits, when bound
        else:
            object.__setattr__(self, "lower", _bound("JointLimits.lower", self.lower,
                                                     default=-math.inf))
            object.__setattr__(self, "upper", _bound("JointLimits.upper", self.upper,
                                                     default=math.inf))
        if self.joints is not None:
            if isinstance(self.joints, str):
                object.__setattr__(self, "joints", (self.joints,))
            names = tuple(self.joints)  # type: ignore[arg-type]
            if not names or not all(isinstance(n, str) and n for n in names):
                raise InvalidInputError("JointLimits.joints", self.joints,
                                        "a non-empty sequence of joint names")
            if len(set(names)) != len(names):
                raise InvalidInputError("JointLimits.joints", names, "distinct joint names")
            object.__setattr__(self, "joints", names)

    @property
    def names(self) -> tuple[str, ...] | None:
        """The bounded joints' names (None: every static joint x, in order, or with the
        model's own limits every joint that has limits)."""
        return None if self.joints is None else tuple(self.joints)

    @property
    def uses_model_limits(self) -> bool:
        """Whether the bounds are the model's own (neither ``lower`` nor ``upper`` given)."""
        return self.lower is None and self.upper is None

    def of_model(self, model: Any) -> JointLimits:
        """This constraint with the model's own limits filled in (itself when it has bounds).

        Raises
        ------
        InvalidInputError
            The model carries no limits, or a named joint has none.
        """
        if not self.uses_model_limits:
            return self
        limits = dict(getattr(model, "limits", None) or {})
        name = getattr(model, "name", "model")
        if not limits:
            raise InvalidInputError("JointLimits", "no lower or upper bounds",
                                    f"bounds (lower=..., upper=...): model {name!r} carries "
                                    "no joint limits of its own, so JointLimits() would "
                                    "constrain nothing")
        names = list(self.joints) if self.joints is not None else list(limits)
        missing = [nm for nm in names if nm not in limits]
        if missing:
            raise InvalidInputError("JointLimits.joints", missing[0],
                                    f"a joint with limits in model {name!r} (those with "
                                    f"limits: {', '.join(limits)}), or bounds lower=..., "
                                    "upper=...")
        return JointLimits([float(limits[nm][0]) for nm in names],
                           [float(limits[nm][1]) for nm in names], joints=names)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "lower": self.lower, "upper": self.upper,
                "joints": None if self.joints is None else list(self.joints)}


@dataclass(frozen=True)
class ControlBounds(Constraint):
    """Bounds ``lower <= u_i(t) <= upper`` on every control for all ``t`` in ``[0, T]``.

    ``lower`` and ``upper`` are numbers (the same for each control) or one per control; None
    or an infinity leaves that side free.
    """

    lower: Any = None
    upper: Any = None
    kind: str = field(default="control_bounds", init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lower", _bound("ControlBounds.lower", self.lower,
                                                 default=-math.inf))
        object.__setattr__(self, "upper", _bound("ControlBounds.upper", self.upper,
                                                 default=math.inf))

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "lower": self.lower, "upper": self.upper}


@dataclass(frozen=True)
class StateBounds(Constraint):
    """Bounds ``lower <= q_i(t) <= upper`` on one posture component along the whole motion,
    for example the steering angle of the kinematic car, ``|phi| <= phi_max``.

    ``state`` is the component's index in ``Model.q`` or its symbol's name.
    """

    state: int | str = 0
    lower: float | None = None
    upper: float | None = None
    kind: str = field(default="state_bounds", init=False, repr=False)

    def __post_init__(self) -> None:
        if isinstance(self.state, bool) or not isinstance(self.state, (int, np.integer, str)):
            raise InvalidTypeError("StateBounds.state", self.state,
                                   "a posture index or a posture symbol's name")
        if not isinstance(self.state, str):
            object.__setattr__(self, "state", int(self.state))
        for side, default in (("lower", -math.inf), ("upper", math.inf)):
            val = _bound(f"StateBounds.{side}", getattr(self, side), default=default)
            if isinstance(val, tuple):
                raise ShapeError(f"StateBounds.{side}", list(val), "one number")
            object.__setattr__(self, side, val)
        if not self.lower <= self.upper:  # type: ignore[operator]
            raise InvalidInputError("StateBounds.lower", self.lower,
                                    f"at most upper = {self.upper}")

    @property
    def names(self) -> tuple[str, ...] | None:
        """The bounded posture's name (None when given by index)."""
        return (self.state,) if isinstance(self.state, str) else None

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "state": self.state, "lower": self.lower,
                "upper": self.upper}


@dataclass(frozen=True)
class Obstacle(Constraint):
    """A keep-out disc (2-D ``center``) or ball (3-D) of ``radius``: ``||p(t) - center|| >=
    radius`` along the whole motion for the point ``p`` named by ``on``: ``"platform"`` (its
    reference point), ``"end_effector"``, or a name of ``Model.points``.

    Without ``Model.points``, the platform's point is the first ``d`` posture components and
    the end effector the first ``d`` task coordinates (``d`` = 2 or 3, the length of ``center``).
    """

    center: Any = (0.0, 0.0)
    radius: float = 1.0
    on: str = "platform"
    kind: str = field(default="obstacle", init=False, repr=False)

    def __post_init__(self) -> None:
        center = v.vector("Obstacle.center", self.center)
        if center.size not in (2, 3):
            raise ShapeError("Obstacle.center", self.center, "2 (a disc) or 3 (a ball) numbers")
        object.__setattr__(self, "center", tuple(float(a) for a in center))
        object.__setattr__(self, "radius", v.real("Obstacle.radius", self.radius, low=0.0,
                                                  low_open=True))
        if not isinstance(self.on, str) or not self.on:
            raise InvalidTypeError("Obstacle.on", self.on,
                                   "'platform', 'end_effector' or a name of Model.points")

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind, "center": list(self.center), "radius": self.radius,
                "on": self.on}


CONSTRAINT_KINDS: dict[str, type[Constraint]] = {
    "joint_limits": JointLimits, "control_bounds": ControlBounds,
    "state_bounds": StateBounds, "obstacles": Obstacle,
}


def model_limits(model: Any) -> list[Constraint]:
    """The joint limits a model carries (``Model.limits``, e.g. from a URDF) as constraints:
    one :class:`JointLimits` over the named joints, or an empty list."""
    limits = dict(getattr(model, "limits", None) or {})
    if not limits:
        return []
    return [JointLimits().of_model(model)]


# --------------------------------------------------------------------------------------------
# Bound constraints: rows g <= 0 of one problem
# --------------------------------------------------------------------------------------------
@dataclass
class Rows:
    """Constraint rows at one configuration: ``g`` (R,) with ``g <= 0`` satisfied, gradients
    ``G`` (R, s), back-off ``margin`` (R,) (the step asks ``g + G dc <= -margin``), the
    component ``comp`` (R,) (index into :attr:`BoundConstraints.labels`) and the time ``t``
    (R,) of each row (NaN for a static row)."""

    g: Array
    G: Array
    margin: Array
    comp: NDArray[np.int64]
    t: Array


@dataclass
class Motion:
    """The motion at ``c`` on the check grid: times ``t`` (N+1,), postures ``q`` (N+1, n),
    sensitivities ``S`` (N+1, n, m b) (None when no state constraint needs them)."""

    c: Array
    lam: Array
    x: Array
    t: Array
    q: Array
    S: Array | None
    cache: dict[Any, Any] = field(default_factory=dict)


class _Family:
    """One group of rows of one constraint."""

    needs_motion = False
    labels: list[str]
    owner: int

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:  # pragma: no cover
        """The rows that a step of length at most ``radius`` could violate: ``g + margin >
        -radius ||dg/dc||`` (every row for an infinite radius)."""
        raise NotImplementedError

    def values(self, mo: Motion) -> tuple[Array, Array]:
        """Per component: the largest value of ``g`` along the motion (a certified bound for
        controls) and the time where it is attained."""
        raise NotImplementedError  # pragma: no cover


def _empty(s: int) -> Rows:
    return Rows(np.zeros(0), np.zeros((0, s)), np.zeros(0), np.zeros(0, np.int64), np.zeros(0))


class _StaticJoints(_Family):
    """Rows ``+-(x_j - bound) <= 0`` on static joints, exact (linear in c)."""

    def __init__(self, owner: int, s: int, cols: list[int], names: list[str], lo: Array,
                 hi: Array) -> None:
        self.owner = owner
        self.s = s
        self.items: list[tuple[int, float, float]] = []  # (column, sign, bound)
        self.labels = []
        for col, name, a, b in zip(cols, names, lo, hi, strict=True):
            if math.isfinite(b):
                self.items.append((col, 1.0, float(b)))
                self.labels.append(f"JointLimits: {name} <= {_fmt(b)}")
            if math.isfinite(a):
                self.items.append((col, -1.0, float(a)))
                self.labels.append(f"JointLimits: {name} >= {_fmt(a)}")

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        R = len(self.items)
        G = np.zeros((R, self.s))
        g = np.empty(R)
        for i, (col, sign, bound) in enumerate(self.items):
            G[i, col] = sign
            g[i] = sign * (mo.c[col] - bound)
        keep = np.nonzero(g > -radius - 1e-12)[0]
        return Rows(g[keep], G[keep], np.zeros(keep.size), comp0 + keep, np.full(keep.size,
                                                                                   np.nan))

    def values(self, mo: Motion) -> tuple[Array, Array]:
        g = np.array([sign * (mo.c[col] - bound) for col, sign, bound in self.items])
        return g, np.full(len(self.items), np.nan)


def _derivative_bounds(basis: Any, order: int, samples: int = 20001) -> Array:
    """``max_t |phi_j^(order)(t)|`` (order 1 or 2) for each basis function: exact for Fourier
    (``(k w)^order``) and Legendre (attained at the ends: ``n(n+1)/2 (2/T)`` and
    ``n(n-1)(n+1)(n+2)/8 (2/T)^2``); for other bases the largest of ``samples`` values,
    raised by 1 %."""
    b = basis.size
    if basis.kind == "fourier":
        w = 2 * math.pi / basis.T
        out = np.zeros(b)
        for kk in range(1, basis.order + 1):
            out[2 * kk - 1] = out[2 * kk] = (kk * w) ** order
        return out
    if basis.kind == "legendre":
        if order == 1:
            return np.array([n * (n + 1) / 2.0 * (2.0 / basis.T) for n in range(b)])
        return np.array([(n - 1) * n * (n + 1) * (n + 2) / 8.0 * (2.0 / basis.T) ** 2
                         for n in range(b)])
    t = sp.Symbol("t", real=True)
    out = np.zeros(b)
    ts = np.linspace(0.0, basis.T, samples)
    for j, f in enumerate(basis.functions):
        free = f.free_symbols
        tt = next(iter(free)) if free else t
        df = sp.diff(f, tt, order)
        if df == 0:
            continue
        vals = np.broadcast_to(np.asarray(sp.lambdify(tt, df, "numpy")(ts), dtype=float),
                               ts.shape)
        out[j] = 1.01 * float(np.max(np.abs(vals)))
    return out


def rise(g: Array, curvature: Array | float) -> Array:
    """Per sample, how far ``g`` can rise above its samples on the two neighbouring
    intervals, given ``|g''| dt^2 <= curvature`` on each interval (``curvature`` per interval,
    (N-1,), or one number): on ``[a, b]`` with the slope ``s = (g_b - g_a)/dt`` the excess of
    ``max g`` over ``max(g_a, g_b)`` is at most ``(max(0, c/2 - |g_b - g_a|))^2 / (2 c)``
    (``c = M2 dt^2``; ``c / 8`` for a flat interval, 0 once the slope is steep enough that the
    maximum sits at an end)."""
    N = g.size
    out = np.zeros(N)
    if N < 2:
        return out
    c = np.broadcast_to(np.asarray(curvature, dtype=np.float64), (N - 1,))
    slack = np.maximum(0.0, 0.5 * c - np.abs(np.diff(g)))
    per = np.where(c > 0, slack * slack / (2.0 * np.where(c > 0, c, 1.0)), 0.0)
    out[:-1] = per
    out[1:] = np.maximum(out[1:], per)
    return out


class _Controls(_Family):
    """Rows ``+-(u_i(t_j) - bound) <= 0`` at the check times, with the certified
    between-sample margin :func:`rise` for ``|u''| <= M2 = sum_j |lambda_ij| max|phi_j''|``; a
    piecewise-constant basis is checked once per piece, exactly."""

    def __init__(self, owner: int, problem: Any, lo: Array, hi: Array, factor: int) -> None:
        self.owner = owner
        basis = problem.basis
        self.m, self.b, self.s = problem.m, basis.size, problem.s
        if basis.kind == "piecewise":
            width = basis.T / basis.size
            self.t = (np.arange(basis.size) + 0.5) * width
            self.dt = 0.0
            self.d2 = np.zeros(basis.size)
        else:
            Nt = factor * problem.steps
            self.t = np.linspace(0.0, basis.T, Nt + 1)
            self.dt = basis.T / Nt
            self.d2 = _derivative_bounds(basis, 2)
        self.P = basis.values(self.t)
        self.Pn = np.linalg.norm(self.P, axis=1)
        names = [str(u) for u in problem.model.u]
        self.items: list[tuple[int, float, float]] = []  # (control, sign, bound)
        self.labels = []
        for i in range(self.m):
            if math.isfinite(hi[i]):
                self.items.append((i, 1.0, float(hi[i])))
                self.labels.append(f"ControlBounds: {names[i]}(t) <= {_fmt(hi[i])}")
            if math.isfinite(lo[i]):
                self.items.append((i, -1.0, float(lo[i])))
                self.labels.append(f"ControlBounds: {names[i]}(t) >= {_fmt(lo[i])}")

    def _margin(self, lam: Array, i: int, g: Array) -> Array:
        """The certified rise of ``g`` between samples, per sample (see :func:`rise`)."""
        coef = lam[i * self.b:(i + 1) * self.b]
        return rise(g, float(np.abs(coef) @ self.d2) * self.dt ** 2)

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        parts_g, parts_G, parts_m, parts_c, parts_t = [], [], [], [], []
        for k, (i, sign, bound) in enumerate(self.items):
            block = slice(i * self.b, (i + 1) * self.b)
            g = sign * (self.P @ mo.lam[block] - bound)
            margin = 1.05 * self._margin(mo.lam, i, g) + 1e-13
            keep = np.nonzero(g + margin > -radius * self.Pn - 1e-12)[0]
            G = np.zeros((keep.size, self.s))
            G[:, block] = sign * self.P[keep]
            parts_g.append(g[keep])
            parts_G.append(G)
            parts_m.append(margin[keep])
            parts_c.append(np.full(keep.size, comp0 + k))
            parts_t.append(self.t[keep])
        if not parts_g:
            return _empty(self.s)
        return Rows(np.concatenate(parts_g), np.vstack(parts_G), np.concatenate(parts_m),
                    np.concatenate(parts_c).astype(np.int64), np.concatenate(parts_t))

    def values(self, mo: Motion) -> tuple[Array, Array]:
        out = np.empty(len(self.items))
        at = np.empty(len(self.items))
        for k, (i, sign, bound) in enumerate(self.items):
            g = sign * (self.P @ mo.lam[i * self.b:(i + 1) * self.b] - bound)
            bound_g = g + self._margin(mo.lam, i, g)
            j = int(np.argmax(bound_g))
            out[k] = bound_g[j]
            at[k] = self.t[j]
        return out, at


_MAXIMA: dict[tuple[Any, ...], Array] = {}


def interval_maxima(basis: Any, t: Array) -> Array:
    """``max |phi_j(t)|`` over each interval ``[t_k, t_k+1]`` of the grid ``t`` (N+1,), shape
    (N, b): exact for a piecewise-constant basis (1 where the piece meets the interval); for
    the others the largest of :data:`SUBSAMPLES` + 1 equally spaced values on the interval plus
    ``max |phi_j'|`` times half their spacing, a bound. Kept per basis and grid."""
    key = (basis.kind, basis.size, float(basis.T), basis.function_texts, t.size,
           float(t[0]), float(t[-1]))
    hit = _MAXIMA.get(key)
    if hit is not None:
        return hit
    N = t.size - 1
    b = basis.size
    if basis.kind == "piecewise":
        width = basis.T / b
        lo = np.clip(np.floor(t[:-1] / width + 1e-9), 0, b - 1).astype(np.int64)
        hi = np.clip(np.ceil(t[1:] / width - 1e-9) - 1, 0, b - 1).astype(np.int64)
        out = np.zeros((N, b))
        for k in range(N):
            out[k, lo[k]:max(hi[k], lo[k]) + 1] = 1.0
    else:
        sub = SUBSAMPLES
        frac = np.linspace(0.0, 1.0, sub + 1)
        dt = np.diff(t)
        ts = (t[:-1, None] + dt[:, None] * frac[None, :]).ravel()
        vals = np.abs(basis.values(np.clip(ts, 0.0, basis.T))).reshape(N, sub + 1, b)
        out = vals.max(axis=1) + _derivative_bounds(basis, 1)[None, :] * \
            (dt[:, None] / sub) / 2.0
    if len(_MAXIMA) > 64:
        _MAXIMA.clear()
    _MAXIMA[key] = out
    return out


def _lambdified_stack(args: list[Any], exprs: list[Any]) -> Any:
    """``f(arrays...) -> (N, len(exprs))`` for SymPy ``exprs`` of ``args`` (constants
    broadcast)."""
    fn = sp.lambdify(args, exprs, "numpy")

    def call(N: int, *vals: Array) -> Array:
        res = fn(*vals)
        out = np.empty((N, len(exprs)))
        for i, val in enumerate(res):
            out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return out
    return call


class Speed:
    """How fast a function of the motion can change between two samples of the check grid.

    For ``phi(q(t), x)``, ``dphi/dt = w(t) . u(t)`` with ``w = dphi/dq G(q)`` (m,). On each
    interval ``[a, b]`` of the grid ``t`` (N+1,), :meth:`slopes` gives ``lo <= dphi/dt <= hi``:
    within ``+-||w|| max ||u||``, and within ``w_e . u_e +- (sum_i |w_e,i| max |u_i(t) -
    u_i(e)| + ||w_b - w_a|| max ||u||)`` from either end ``e``. The control's parts are bounds
    over the interval (:func:`interval_maxima` and ``max |phi_j'|``); the model's ``w`` is known
    at the ends, its variation taken as ``||w_b - w_a||``, and the variation terms are raised
    by :data:`GAIN_SLACK`. :meth:`peak` turns the slopes and the end values into a bound on
    ``max phi`` over the interval, :meth:`margin` into the back-off that the rows impose: zero
    where ``phi`` is monotone, second order in ``dt`` where it turns slowly (at a closest
    approach ``w . u`` vanishes), ``L dt / 2`` at worst.
    """

    def __init__(self, problem: Any, t: Array) -> None:
        model = problem.model
        basis = problem.basis
        self.t = t
        self.dt = np.diff(t)
        self.n, self.m, self.b = model.n, problem.m, problem.b
        ok = t.size > 1 and self.m > 0
        self.Phi = interval_maxima(basis, t) if ok else np.zeros((max(t.size - 1, 0), self.b))
        self.P = basis.values(t) if ok else np.zeros((t.size, self.b))
        if not ok:
            self.Dphi = np.zeros_like(self.Phi)
        elif basis.kind == "piecewise":
            # a jump may fall inside an interval: |u(t) - u(e)| <= |u(t)| + |u(e)|
            self.Dphi = 2.0 * self.Phi
        else:
            self.Dphi = _derivative_bounds(basis, 1)[None, :] * self.dt[:, None]
        G = sp.Matrix(model.G).subs(model.params) if self.n else sp.zeros(0, 0)
        self._G = _lambdified_stack(list(model.q), list(G)) if self.n else None

    def controls(self, lam: Array) -> Array:
        """``max ||u(t)||_2`` over each interval (a bound), shape (N,)."""
        if self.Phi.shape[0] == 0:
            return np.zeros(0)
        per = self.Phi @ np.abs(lam.reshape(self.m, self.b)).T  # (N, m): max |u_i| there
        return np.sqrt(np.einsum("ki,ki->k", per, per))

    def G(self, q: Array) -> Array:
        """``G(q_j)`` at the samples, shape (N+1, n, m)."""
        N = q.shape[0]
        assert self._G is not None
        return self._G(N, *[q[:, a] for a in range(self.n)]).reshape(N, self.n, self.m)

    def slopes(self, w: Array, lam: Array) -> tuple[Array, Array]:
        """Bounds ``lo_k <= dphi/dt <= hi_k`` (N,) on each interval, for ``w = dphi/dq G`` at
        the samples (N+1, m)."""
        if w.shape[0] < 2:
            return np.zeros(0), np.zeros(0)
        L = lam.reshape(self.m, self.b)
        U = self.controls(lam)
        u = self.P @ L.T  # (N+1, m)
        D = self.Dphi @ np.abs(L).T  # (N, m): max |u_i(t) - u_i(end)| on each interval
        wn = np.linalg.norm(w, axis=1)
        simple = GAIN_SLACK * np.maximum(wn[:-1], wn[1:]) * U
        drift = np.linalg.norm(w[1:] - w[:-1], axis=1) * U
        wu = np.einsum("jm,jm->j", w, u)
        Va = GAIN_SLACK * (np.einsum("km,km->k", np.abs(w[:-1]), D) + drift)
        Vb = GAIN_SLACK * (np.einsum("km,km->k", np.abs(w[1:]), D) + drift)
        lo = np.maximum(-simple, np.maximum(wu[:-1] - Va, wu[1:] - Vb))
        hi = np.minimum(simple, np.minimum(wu[:-1] + Va, wu[1:] + Vb))
        bad = lo > hi  # the ends disagree beyond the variation allowed: take the plain bound
        lo = np.where(bad, -simple, lo)
        hi = np.where(bad, simple, hi)
        return lo, hi

    def margin(self, lo: Array, hi: Array) -> Array:
        """Per sample the back-off ``M`` (N+1,) that keeps ``phi <= 0`` on both intervals
        beside it when ``phi <= -M`` at their ends: on an interval, ``hi (-lo) dt / (hi -
        lo)`` where ``phi`` may turn (``L dt / 2`` for ``-lo = hi = L``), 0 where it is
        monotone."""
        out = np.zeros(lo.size + 1)
        if lo.size == 0:
            return out
        width = hi - lo
        turn = (lo < 0) & (hi > 0)
        M = np.where(turn, hi * (-lo) * self.dt / np.where(width > 0, width, 1.0), 0.0)
        out[:-1] = M
        out[1:] = np.maximum(out[1:], M)
        return out

    def peak(self, phi: Array, lo: Array, hi: Array) -> tuple[Array, Array]:
        """Per interval a bound on ``max phi`` (N,) from its end values and slope bounds (the
        lowest point where ``phi_a + hi (t - a)`` meets ``phi_b - lo (b - t)``), and the time
        of its larger end."""
        if phi.size < 2:
            return phi.copy(), self.t[:phi.size].copy()
        pa, pb = phi[:-1], phi[1:]
        width = hi - lo
        sstar = np.clip((pb - pa - lo * self.dt) / np.where(width > 0, width, 1.0), 0.0,
                        self.dt)
        top = np.where(width > 0, pa + hi * sstar, np.maximum(pa, pb))
        top = np.maximum(top, np.maximum(pa, pb))
        at = np.where(pa >= pb, self.t[:-1], self.t[1:])
        return top, at


class _PointFunctions:
    """A SymPy point ``p(q, x)`` (d,) made numeric, with ``dp/dq`` (d, n) and ``dp/dx``
    (d, p), evaluated on many postures at once."""

    def __init__(self, model: Any, expr: sp.Matrix) -> None:
        expr = sp.Matrix(expr).subs(model.params)
        self.d = expr.shape[0]
        self.n, self.p = model.n, model.p
        args = [*model.q, *model.x]
        self._f = sp.lambdify(args, list(expr), "numpy")
        self._dq = sp.lambdify(args, list(expr.jacobian(model.q)) if model.n else [], "numpy")
        self._dx = sp.lambdify(args, list(expr.jacobian(model.x)) if model.p else [], "numpy")

    @staticmethod
    def _stack(vals: list[Any], N: int, shape: tuple[int, ...]) -> Array:
        out = np.empty((N, len(vals)))
        for i, val in enumerate(vals):
            out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return out.reshape((N, *shape))

    def __call__(self, q: Array, x: Array) -> tuple[Array, Array, Array]:
        N = q.shape[0]
        args = [q[:, a] for a in range(self.n)] + [np.full(N, xi) for xi in x]
        if not args:
            args = []
        P = self._stack(self._f(*args), N, (self.d,))
        Dq = self._stack(self._dq(*args), N, (self.d, self.n)) if self.n else \
            np.zeros((N, self.d, 0))
        Dx = self._stack(self._dx(*args), N, (self.d, self.p)) if self.p else \
            np.zeros((N, self.d, 0))
        return P, Dq, Dx


class _States(_Family):
    """Rows of functions of the motion ``phi(q(t_j), x) <= 0`` on the fine check grid, with
    gradients ``[dphi/dq S_j, dphi/dx]`` and the between-sample margin ``L dt / 2`` of
    :class:`Speed` (a bound on how far ``phi`` rises between two samples)."""

    needs_motion = True

    def __init__(self, owner: int, s: int, mb: int, items: list[tuple[str, Any]],
                 speed: Speed | None = None) -> None:
        # items: (label, evaluator(q (N, n), x) -> (phi (N,), dphi/dq (N, n), dphi/dx (N, p)))
        self.owner = owner
        self.s, self.mb = s, mb
        self.items = items
        self.labels = [label for label, _ in items]
        self.speed = speed

    def _eval(self, mo: Motion) -> list[tuple[Array, Array, Array, tuple[Array, Array]]]:
        """Per item ``(phi, dphi/dq, dphi/dx, (lo, hi))``, the bounds on ``dphi/dt`` per
        interval (:meth:`Speed.slopes`)."""
        key = ("eval", id(self))
        if key in mo.cache:
            return mo.cache[key]
        out = []
        Gq = None
        for _, fn in self.items:
            phi, dq, dx = fn(mo.q, mo.x)
            if self.speed is not None and phi.size > 1 and mo.q.shape[1]:
                if Gq is None:
                    Gq = mo.cache.get("G")
                    if Gq is None:
                        Gq = mo.cache["G"] = self.speed.G(mo.q)
                L = self.speed.slopes(np.einsum("ja,jam->jm", dq, Gq), mo.lam)
            else:
                L = (np.zeros(max(phi.size - 1, 0)), np.zeros(max(phi.size - 1, 0)))
            out.append((phi, dq, dx, L))
        mo.cache[key] = out
        return out

    def _full(self, mo: Motion) -> list[tuple[Array, Array, Array, Array]]:
        """Per item ``(phi, G, margin, ||G||)`` on the whole check grid, kept with ``mo``."""
        key = id(self)
        if key in mo.cache:
            return mo.cache[key]
        N = mo.t.size
        out = []
        for phi, dq, dx, L in self._eval(mo):
            G = np.empty((N, self.s))
            if mo.S is not None and self.mb:
                # only the postures phi depends on (one for a joint limit): the same sum
                cols = np.flatnonzero(np.any(dq != 0.0, axis=0))
                G[:, :self.mb] = np.einsum("ja,jac->jc", dq[:, cols], mo.S[:, cols, :])
            else:
                G[:, :self.mb] = 0.0
            G[:, self.mb:] = dx
            margin = self.speed.margin(*L) if self.speed is not None and L[0].size else \
                np.zeros(N)
            out.append((phi, G, margin, np.sqrt(np.einsum("jc,jc->j", G, G))))
        mo.cache[key] = out
        return out

    def rows(self, mo: Motion, comp0: int, radius: float) -> Rows:
        parts_g, parts_G, parts_m, parts_c, parts_t = [], [], [], [], []
        for k, (phi, G, margin, norm) in enumerate(self._full(mo)):
            keep = np.nonzero(phi + margin > -radius * norm - 1e-12)[0]
            parts_g.append(phi[keep])
            parts_G.append(G[keep])
            parts_m.append(margin[keep])
            parts_c.append(np.full(keep.size, comp0 + k))
            parts_t.append(mo.t[keep])
        return Rows(np.concatenate(parts_g), np.vstack(parts_G), np.concatenate(parts_m),
                    np.concatenate(parts_c).astype(np.int64), np.concatenate(parts_t))

    def values(self, mo: Motion) -> tuple[Array, Array]:
        """Per item the bound on ``max phi`` along the motion (between samples too) and the
        time of the worst interval's larger end."""
        out, at = [], []
        for phi, _, _, L in self._eval(mo):
            if self.speed is not None and phi.size > 1:
                top, when = self.speed.peak(phi, *L)
            else:
                top, when = phi, mo.t[:phi.size]
            j = int(np.argmax(top))
            out.append(top[j])
            at.append(when[j])
        return np.array(out), np.array(at)


def _state_item(index: int, sign: float, bound: float, n: int, p: int) -> Any:
    def fn(q: Array, x: Array) -> tuple[Array, Array, Array]:
        N = q.shape[0]
        dq = np.zeros((N, n))
        dq[:, index] = sign
        return sign * (q[:, index] - bound), dq, np.zeros((N, p))
    return fn


def _point_item(points: _PointFunctions, center: Array, radius: float) -> Any:
    def fn(q: Array, x: Array) -> tuple[Array, Array, Array]:
        P, Dq, Dx = points(q, x)
        diff = P - center
        dist = np.sqrt(np.sum(diff * diff, axis=1))
        unit = diff / np.maximum(dist, 1e-12)[:, None]
        return radius - dist, -np.einsum("jd,jda->ja", unit, Dq), \
            -np.einsum("jd,jda->ja", unit, Dx)
    return fn


def _point_expr(model: Any, on: str, d: int) -> sp.Matrix:
    """The SymPy point an obstacle acts on (see :class:`Obstacle`)."""
    points = dict(getattr(model, "points", None) or {})
    if on not in POINTS and on not in points:
        raise ChoiceError("Obstacle.on", on, [*POINTS, *points])
    if on in points:
        expr = sp.Matrix(points[on])
    elif points:
        expr = sp.Matrix(list(points.values())[0 if on == "platform" else -1])
    elif on == "platform":
        if model.n < d:
            raise InvalidInputError("Obstacle.on", on, f"a point of a model with at least {d} "
                                    f"posture components (this one has n = {model.n})")
        expr = sp.Matrix(model.q[:d])
    else:
        if model.r < d:
            raise InvalidInputError("Obstacle.center", d, f"at most r = {model.r} coordinates "
                                    "for the end effector")
        expr = sp.Matrix(model.k[:d, 0])
    expr = expr.reshape(expr.shape[0] * expr.shape[1], 1)
    if expr.shape[0] != d:
        raise ShapeError("Obstacle.center", d, f"{expr.shape[0]} coordinates, those of the "
                         f"point {on!r}")
    return expr


class BoundConstraints:
    """A list of constraints bound to one problem: the rows of :class:`Rows` at any ``c``
    and the check of every constraint along the motion.

    ``factor`` is how many times finer than the RK4 grid the motion is checked (>= 1).
    """

    def __init__(self, problem: Any, constraints: Sequence[Constraint], *,
                 factor: int = 10) -> None:
        self.problem = problem
        self.constraints = tuple(constraints)
        self.factor = v.integer("factor", factor, low=1, high=1000)
        self._speed_obj: Speed | None = None
        model = problem.model
        s, mb = problem.s, problem.m * problem.b
        qnames = [str(a) for a in model.q]
        xnames = [str(a) for a in model.x]
        self.families: list[_Family] = []
        for owner, con in enumerate(self.constraints):
            label = type(con).__name__
            if isinstance(con, JointLimits):
                con = con.of_model(model)
                names = list(con.joints) if con.joints is not None else xnames
                if not names:
                    raise InvalidInputError("JointLimits.joints", con.joints,
                                            f"joint names: model {model.name!r} has no static "
                                            "arm joints x; name its driven joints in q")
                lo = _sized(f"{label}.lower", con.lower, len(names), "joint")
                hi = _sized(f"{label}.upper", con.upper, len(names), "joint")
                _ordered(label, lo, hi)
                if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
                    raise InvalidInputError("JointLimits", con.describe(),
                                            "at least one finite bound (every bound given is "
                                            "infinite, so it would constrain nothing)")
                cols, stat_names, states = [], [], []
                for name, a, b in zip(names, lo, hi, strict=True):
                    if name in xnames:
                        cols.append(mb + xnames.index(name))
                        stat_names.append(name)
                    elif name in qnames:
                        states.append((name, a, b))
                    else:
                        raise ChoiceError("JointLimits.joints", name, xnames + qnames)
                if cols:
                    sel = [names.index(nm) for nm in stat_names]
                    self.families.append(_StaticJoints(owner, s, cols, stat_names, lo[sel],
                                                       hi[sel]))
                items = []
                for name, a, b in states:
                    i = qnames.index(name)
                    if math.isfinite(b):
                        items.append((f"JointLimits: {name}(t) <= {_fmt(b)}",
                                      _state_item(i, 1.0, b, model.n, model.p)))
                    if math.isfinite(a):
                        items.append((f"JointLimits: {name}(t) >= {_fmt(a)}",
                                      _state_item(i, -1.0, a, model.n, model.p)))
                if items:
                    self.families.append(_States(owner, s, mb, items, self._speed()))
            elif isinstance(con, ControlBounds):
                if problem.n == 0:
                    raise InvalidInputError("constraints", con, "no ControlBounds on a "
                                            "stationary arm (it has no controls)")
                lo = _sized(f"{label}.lower", con.lower, problem.m, "control")
                hi = _sized(f"{label}.upper", con.upper, problem.m, "control")
                _ordered(label, lo, hi)
                if not (np.isfinite(lo).any() or np.isfinite(hi).any()):
                    raise InvalidInputError("ControlBounds", con.describe(),
                                            "at least one finite bound (without one it would "
                                            "constrain nothing)")
                self.families.append(_Controls(owner, problem, lo, hi, self.factor))
            elif isinstance(con, StateBounds):
                if isinstance(con.state, str):
                    if con.state not in qnames:
                        raise ChoiceError("StateBounds.state", con.state, qnames)
                    i = qnames.index(con.state)
                else:
                    if not 0 <= con.state < model.n:
                        raise InvalidInputError("StateBounds.state", con.state,
                                                f"an index in [0, {model.n - 1}] or a name "
                                                f"among {qnames}")
                    i = con.state
                items = []
                up, lo_s = float(con.upper), float(con.lower)  # type: ignore[arg-type]
                if not (math.isfinite(up) or math.isfinite(lo_s)):
                    raise InvalidInputError("StateBounds", con.describe(),
                                            "a finite lower or upper bound (without one it "
                                            "would constrain nothing)")
                if math.isfinite(up):
                    items.append((f"StateBounds: {qnames[i]}(t) <= {_fmt(up)}",
                                  _state_item(i, 1.0, up, model.n, model.p)))
                if math.isfinite(lo_s):
                    items.append((f"StateBounds: {qnames[i]}(t) >= {_fmt(lo_s)}",
                                  _state_item(i, -1.0, lo_s, model.n, model.p)))
                if items:
                    self.families.append(_States(owner, s, mb, items, self._speed()))
            elif isinstance(con, Obstacle):
                center = np.array(con.center)
                pts = _PointFunctions(model, _point_expr(model, con.on, center.size))
                text = ", ".join(_fmt(a) for a in center)
                self.families.append(_States(owner, s, mb, [(
                    f"Obstacle: ||{con.on}(t) - ({text})|| >= {_fmt(con.radius)}",
                    _point_item(pts, center, con.radius))], self._speed()))
            elif hasattr(con, "family"):
                # a constraint that makes its own rows (endoik.geometry.Collision)
                self.families.append(con.family(owner, problem, self.factor))
            else:
                raise InvalidTypeError("constraints", con, "endoik constraints (JointLimits, "
                                       "ControlBounds, StateBounds, Obstacle)")
        self.labels: list[str] = []
        self.owner: list[int] = []
        self._offsets: list[int] = []
        for fam in self.families:
            self._offsets.append(len(self.labels))
            self.labels += fam.labels
            self.owner += [fam.owner] * len(fam.labels)
        self.needs_motion = any(f.needs_motion for f in self.families) and problem.n > 0
        self._static_motion = any(f.needs_motion for f in self.families) and problem.n == 0
        self._fine: Any = None
        self._last: tuple[bytes, Motion] | None = None

    def __len__(self) -> int:
        return len(self.labels)

    def _speed(self) -> Speed | None:
        """The speed bounds on the check grid (None for a model without postures)."""
        pr = self.problem
        if pr.n == 0:
            return None
        if self._speed_obj is None:
            N = self.factor * pr.steps
            self._speed_obj = Speed(pr, np.linspace(0.0, pr.T, N + 1))
        return self._speed_obj

    @property
    def fine(self) -> Any:
        """The problem on the check grid (``factor`` times the RK4 steps)."""
        if self._fine is None:
            pr = self.problem
            if self.factor == 1:
                self._fine = pr
            else:
                self._fine = pr.refined(self.factor * pr.steps)
        return self._fine

    def motion(self, c: Array, *, sensitivities: bool = True) -> Motion:
        """The motion at ``c`` on the check grid (with ``S`` when ``sensitivities``)."""
        pr = self.problem
        mb = pr.m * pr.b
        lam, x = c[:mb], c[mb:]
        if not (self.needs_motion or self._static_motion):
            return Motion(c, lam, x, np.zeros(0), np.zeros((0, pr.n)), None)
        if pr.n == 0:
            return Motion(c, lam, x, np.zeros(1), np.zeros((1, 0)), None)
        fine = self.fine
        N = fine.steps
        qs = np.empty((N + 1, pr.n))
        if sensitivities:
            Ss = np.empty((N + 1, pr.n, mb))
            _sensitivities(fine, c, qs, Ss)
        else:
            Ss = None
            qs = fine.trajectory(c).q
        return Motion(c, lam, x, np.linspace(0.0, fine.T, N + 1), qs, Ss)

    def rows(self, c: Array, radius: float = math.inf) -> Rows:
        """The rows at ``c`` that a step ``dc`` with ``||dc|| <= radius`` could violate (every
        row for an infinite radius); the motion at ``c`` is computed once and kept."""
        key = c.tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.motion(c))
        mo = self._last[1]
        parts = [fam.rows(mo, off, radius) for fam, off in zip(self.families, self._offsets,
                                                              strict=True)]
        if not parts:
            return _empty(self.problem.s)
        return Rows(np.concatenate([p.g for p in parts]), np.vstack([p.G for p in parts]),
                    np.concatenate([p.margin for p in parts]),
                    np.concatenate([p.comp for p in parts]),
                    np.concatenate([p.t for p in parts]))

    def check(self, c: Array) -> tuple[Array, Array]:
        """Per component (:attr:`labels`): the largest value of ``g`` along the motion on the
        check grid (> 0 means violated; for controls a bound that holds between samples) and
        the time where it occurs (NaN for static joints)."""
        mo = self.motion(c, sensitivities=False)
        vals, ats = [], []
        for fam in self.families:
            g, t = fam.values(mo)
            vals.append(g)
            ats.append(t)
        if not vals:
            return np.zeros(0), np.zeros(0)
        return np.concatenate(vals), np.concatenate(ats)

    def describe(self) -> list[dict[str, Any]]:
        return [con.describe() for con in self.constraints]


def _sensitivities(problem: Any, c: Array, qs: Array, Ss: Array) -> None:
    """``q_k`` and ``S_k = dq_k/dlambda`` at every grid point of ``problem``."""
    q, S = problem.engine.trajectory_sensitivities(c)
    qs[...] = q
    Ss[...] = S


def bind(problem: Any, constraints: Sequence[Constraint] | None, *,
         factor: int = 10) -> BoundConstraints:
    """``constraints`` (a list, or None for none) bound to ``problem``: validated against the
    model (names, lengths, dimensions), ready to give rows and checks."""
    if constraints is None:
        constraints = ()
    if isinstance(constraints, Constraint):
        constraints = [constraints]
    if isinstance(constraints, (str, bytes, Mapping)) or not isinstance(constraints, Sequence):
        raise InvalidTypeError("constraints", constraints,
                               "a list of endoik constraints (JointLimits, ControlBounds, "
                               "StateBounds, Obstacle)")
    for con in constraints:
        if not isinstance(con, Constraint):
            raise InvalidTypeError("constraints", con, "endoik constraints (JointLimits, "
                                   "ControlBounds, StateBounds, Obstacle)")
    return BoundConstraints(problem, constraints, factor=factor)


# --------------------------------------------------------------------------------------------
# Problem files and the command line
# --------------------------------------------------------------------------------------------
_FIELDS: dict[str, tuple[str, ...]] = {
    "joint_limits": ("lower", "upper", "joints"),
    "control_bounds": ("lower", "upper"),
    "state_bounds": ("state", "lower", "upper"),
    "obstacles": ("center", "radius", "on"),
}
_ALIASES = {"joint_limits": "joint_limits", "joint-limits": "joint_limits",
            "control_bounds": "control_bounds", "control-bounds": "control_bounds",
            "controls": "control_bounds", "state_bounds": "state_bounds",
            "state-bounds": "state_bounds", "state": "state_bounds",
            "obstacles": "obstacles", "obstacle": "obstacles"}


def _one(kind: str, entry: Any, where: str) -> Constraint:
    if not isinstance(entry, Mapping):
        raise InvalidTypeError(where, entry, "a table of " + ", ".join(_FIELDS[kind]))
    norm = {str(k).replace("-", "_"): val for k, val in entry.items()}
    unknown = sorted(set(norm) - set(_FIELDS[kind]))
    if unknown:
        raise InvalidInputError(where, f"key {unknown[0]!r}",
                                "keys among " + ", ".join(_FIELDS[kind]))
    if kind == "obstacles" and ("center" not in norm or "radius" not in norm):
        raise InvalidInputError(where, entry, "a table with center and radius")
    if kind == "state_bounds" and "state" not in norm:
        raise InvalidInputError(where, entry, "a table with state (index or name)")
    try:
        return CONSTRAINT_KINDS[kind](**norm)
    except TypeError as exc:  # a wrong type that the dataclass itself refused
        raise InvalidTypeError(where, entry, str(exc)) from exc


def constraints_from_dict(data: Mapping[str, Any] | None, *,
                          source: str = "constraints") -> list[Constraint]:
    """Constraints from a problem file's ``[constraints]`` table (or the same as a dict).

    Keys (dashes or underscores): ``control_bounds = {lower, upper}``,
    ``joint_limits = {lower, upper, joints}`` (``joint_limits = "model"`` takes the model's own
    limits, see :func:`model_limits`, resolved when bound), ``state_bounds = [{state, lower,
    upper}, ...]`` and ``obstacles = [{center, radius, on}, ...]``; each value a table or a list
    of tables. Unknown keys are refused naming the valid ones; ``source`` prefixes messages.
    """
    if data is None:
        return []
    if not isinstance(data, Mapping):
        raise InvalidTypeError(source, data, "a table of constraints")
    out: list[Constraint] = []
    for key, val in data.items():
        kind = _ALIASES.get(str(key))
        if kind is None:
            raise InvalidInputError(source, f"key {key!r}",
                                    "keys among " + ", ".join(sorted(_FIELDS)))
        where = f"{source}.{key}"
        if kind == "joint_limits" and val == "model":
            out.append(_ModelLimits())
            continue
        entries = val if isinstance(val, (list, tuple)) else [val]
        for i, entry in enumerate(entries):
            out.append(_one(kind, entry, where if len(entries) == 1 else f"{where}[{i}]"))
    return out


@dataclass(frozen=True)
class _ModelLimits(Constraint):
    """Placeholder of a problem file's ``joint_limits = "model"``: replaced by
    :func:`resolve` with the model's own limits."""

    kind: str = field(default="model_limits", init=False, repr=False)

    def describe(self) -> dict[str, Any]:
        return {"kind": self.kind}


def resolve(constraints: Sequence[Constraint], model: Any) -> list[Constraint]:
    """``constraints`` with any ``joint_limits = "model"`` entry replaced by the model's own
    limits (refused when the model carries none)."""
    out: list[Constraint] = []
    for con in constraints:
        if isinstance(con, _ModelLimits):
            lim = model_limits(model)
            if not lim:
                raise InvalidInputError("constraints.joint_limits", "model",
                                        f"limits carried by the model; {model.name!r} has none")
            out += lim
        else:
            out.append(con)
    return out


def _value(text: str) -> Any:
    """A command-line value: a number, a comma-separated list of numbers, or a word."""
    from endoik.expressions import parse_number

    parts = [p.strip() for p in text.split(",")]
    nums: list[float] = []
    for p in parts:
        if len(parts) == 1 and p[:1] not in tuple("+-.0123456789"):
            return p  # a word: a state, a joint or a part of the robot
        try:
            nums.append(parse_number("constraint", p))
        except InvalidInputError:
            raise InvalidInputError("constraint", text, "numbers separated by commas") from None
    return nums[0] if len(nums) == 1 and "," not in text else nums


def constraint_from_text(text: str) -> Constraint:
    """One constraint from its command-line form: a kind followed by ``key=value`` pairs,
    lists comma-separated, e.g. ``"control-bounds lower=-1 upper=1"``,
    ``"joint-limits lower=-1,-1 upper=1,1"``, ``"state-bounds state=phi lower=-0.5
    upper=0.5"``, ``"obstacle center=1,0 radius=0.3 on=platform"``."""
    if not isinstance(text, str) or not text.strip():
        raise InvalidInputError("constraint", text, "KIND key=value ... (kinds: "
                                "control-bounds, joint-limits, state-bounds, obstacle)")
    head, *pairs = text.split()
    kind = _ALIASES.get(head)
    if kind is None:
        raise ChoiceError("constraint", head, ["control-bounds", "joint-limits", "state-bounds",
                                               "obstacle"])
    entry: dict[str, Any] = {}
    for pair in pairs:
        key, sep, val = pair.partition("=")
        if not sep or not key or not val:
            raise InvalidInputError("constraint", pair, "key=value")
        if key in entry:
            raise InvalidInputError("constraint", text, f"each key once ({key!r} is given "
                                    "twice)")
        parsed = _value(val)
        if key == "joints" and isinstance(parsed, str):
            parsed = [p.strip() for p in val.split(",")]
        if kind in ("joint_limits", "control_bounds") and isinstance(parsed, float) and \
                "," in val:
            parsed = [parsed]
        if kind == "state_bounds" and key == "state" and isinstance(parsed, float):
            if not parsed.is_integer():
                raise InvalidInputError("constraint", pair, "state=INDEX or state=NAME")
            parsed = int(parsed)
        entry[key] = parsed
    return _one(kind, entry, "constraint")
