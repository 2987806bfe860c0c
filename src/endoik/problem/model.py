"""Kinematics of a mobile manipulator as a driftless control system with outputs, eq. (1)."""

from __future__ import annotations

import hashlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from endoik import _validate
from endoik.errors import ModelError
from endoik.expressions import parse_expression

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["Model", "SymbolNames"]


class SymbolNames(NamedTuple):
    """The names of a model's postures ``q``, controls ``u`` and arm joints ``x``, in order.

    Parameters
    ----------
    q, u, x : tuple of str
        The names of ``Model.q``, ``Model.u`` and ``Model.x``.
    """

    q: tuple[str, ...]
    u: tuple[str, ...]
    x: tuple[str, ...]


def _unevaluated() -> tuple[type, ...]:
    """SymPy's unevaluated operations, which a model's entries may not hold."""
    return (sp.Derivative, sp.Integral, sp.Sum, sp.Product, sp.Limit)


def _entries(name: str, value: Any, names: Mapping[str, sp.Symbol]) -> Any:
    """``value`` with every string parsed by the restricted grammar (never by ``sympify``) and
    every other leaf converted strictly, so that no text is ever evaluated as Python."""
    if isinstance(value, str):
        return parse_expression(value, names)
    if isinstance(value, (sp.MatrixBase, sp.Basic, np.ndarray)) or value is None:
        return value
    if isinstance(value, (list, tuple)):
        return [_entries(name, item, names) for item in value]
    try:
        return sp.sympify(value, strict=True)
    except (sp.SympifyError, TypeError, ValueError) as exc:
        raise ModelError(f"{name}: expected SymPy expressions, numbers or expression text, "
                         f"got {value!r} of type {type(value).__name__}") from exc


def _symbols(name: str, value: Any) -> tuple[sp.Symbol, ...]:
    if value is None:
        return ()
    if isinstance(value, sp.Symbol):
        value = [value]
    if isinstance(value, sp.MatrixBase):
        value = list(value)
    try:
        items = tuple(value)
    except TypeError as exc:
        raise ModelError(f"{name}: expected a sequence of SymPy symbols, got {value!r}") from exc
    for s in items:
        if not isinstance(s, sp.Symbol):
            raise ModelError(f"{name}: expected SymPy symbols, got {s!r} "
                             f"of type {type(s).__name__}")
    if len(set(items)) != len(items):
        raise ModelError(f"{name}: symbols must be distinct, got {items}")
    return items


def _matrix(name: str, value: Any, rows: int | None, cols: int | None,
            names: Mapping[str, sp.Symbol] | None = None) -> sp.Matrix:
    value = _entries(name, value, names or {})
    if isinstance(value, sp.Basic) and not isinstance(value, sp.MatrixBase):
        value = [value]
    try:
        mat = sp.Matrix(value) if value is not None else sp.zeros(rows or 0, cols or 0)
    except (TypeError, ValueError, sp.SympifyError) as exc:
        raise ModelError(f"{name}: expected a SymPy matrix, got {value!r}") from exc
    for e in mat:
        if not isinstance(e, sp.Expr):
            raise ModelError(f"{name}: entries must be scalar expressions, got {e!r}")
        undef = sorted(str(f.func) for f in e.atoms(sp.core.function.AppliedUndef))
        if undef:
            raise ModelError(f"{name}: uses undefined functions {undef}; write them out "
                             "with the model's symbols")
        if e.has(*_unevaluated()):
            raise ModelError(f"{name}: {e} holds an unevaluated derivative, integral, sum, "
                             "product or limit; call .doit() first")
        if e.has(sp.I):
            raise ModelError(f"{name}: {e} is complex; entries must be real expressions")
    if mat.shape == (0, 0) and rows is not None and cols is not None:
        mat = sp.zeros(rows, cols)
    if cols == 1 and mat.shape[0] == 1 and mat.shape[1] != 1 and rows != 1:
        mat = mat.T
    if (rows is not None and mat.shape[0] != rows) or (cols is not None and mat.shape[1] != cols):
        raise ModelError(
            f"{name}: expected shape ({rows if rows is not None else 'r'}, "
            f"{cols if cols is not None else '?'}), got {mat.shape}"
        )
    return mat


@dataclass(frozen=True, eq=False)
class Model:
    """Mobile manipulator kinematics ``q' = G(q) u``, ``y = k(q, x)``, eq. (1).

    ``q`` (n platform posture symbols), ``u`` (m controls), ``x`` (p arm joints), ``G`` an
    (n, m) SymPy matrix in ``q``, ``k`` an (r, 1) SymPy matrix in ``(q, x)``; ``params`` gives
    numeric values of any other symbols (link lengths). n = 0 is a stationary arm, p = 0 a bare
    platform. The linearisation matrices A, B, C, D of eq. (6) are derived by SymPy.

    Optional, for drawing and constraints (none of them changes the kernels or
    :attr:`structure_hash`): ``points``, an ordered mapping name -> SymPy (d, 1) matrix (d = 2
    planar or 3 spatial) of named points of the chain in world coordinates as functions of
    ``(q, x, params)``, from the platform's reference point to the end effector; ``limits``, a
    mapping joint-symbol name -> ``(lower, upper)`` for arm joints (static ``x``, or driven
    joints that are postures ``q``); ``task``, the :class:`~endoik.problem.tasks.Task` that compares
    the raw output ``k`` with a target (None: ``e = k - y_d``); ``platform``, the
    :class:`~endoik.models.platforms.Platform` that says which postures are the platform's
    planar pose (None: undeclared; exports then look for the usual names); ``units``, a mapping
    symbol name -> unit text (``"m"``, ``"rad"``, ``"m/s"``) of postures, controls and joints,
    for the exported tables; ``robot``, a
    :class:`~endoik.problem.robot.Robot` (speed limits) for a model of a real robot, whose problems
    then take the robot's defaults (limits on, rest to rest, timed; see
    :mod:`endoik.problem.robot`),
    or None (the paper's formulation).

    ``kinematics`` (with ``k=None``) holds the output of a serial chain as numbers (a
    :class:`~endoik.models.kinematics.ChainKinematics`, made by
    :func:`~endoik.models.mounting.mount_chain`): the compiled kernels then read the chain's
    numbers at run time (they follow the parameter values in :attr:`param_values`), and ``k``
    and ``points`` are built from it when first read.

    Parameters
    ----------
    q, u, x : sequence of sympy.Symbol
        Platform postures (n), controls (m) and arm joints (p).
    G : matrix or sequence
        (n, m) in ``q`` (SymPy expressions, numbers or expression text).
    k : matrix or sequence
        (r, 1) in ``(q, x)``.
    params : mapping
        Symbol or name -> value of every other symbol.
    name, description : str
        The model's name and a line about it.
    points, limits, task, platform, units, robot, kinematics
        Optional, as described above.

    Raises
    ------
    ModelError
        Symbols that are not distinct, undeclared symbols in ``G`` or ``k``, shapes that do not
        match, or an optional entry of the wrong kind.

    Examples
    --------
    >>> import sympy as sp
    >>> import endoik as ek
    >>> a, b = sp.symbols("a b", real=True)
    >>> arm = ek.Model(q=[], u=[], x=[a, b], G=None, k=[sp.cos(a) + sp.cos(a + b),
    ...                                                 sp.sin(a) + sp.sin(a + b)], name="2r")
    >>> (arm.n, arm.p, arm.r)
    (0, 2, 2)
    """

    q: Sequence[sp.Symbol]
    u: Sequence[sp.Symbol]
    x: Sequence[sp.Symbol]
    G: Any
    k: Any
    params: Mapping[Any, float] = field(default_factory=dict)
    name: str = "model"
    description: str = ""
    points: Mapping[str, Any] = field(default_factory=dict)
    limits: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    task: Any = None
    platform: Any = None
    units: Mapping[str, str] = field(default_factory=dict)
    robot: Any = None
    kinematics: Any = None

    def __post_init__(self) -> None:
        q = _symbols("q", self.q)
        u = _symbols("u", self.u)
        x = _symbols("x", self.x)
        set_ = object.__setattr__
        set_(self, "q", q)
        set_(self, "u", u)
        set_(self, "x", x)
        if not isinstance(self.name, str) or not self.name:
            raise ModelError(f"name: expected a non-empty string, got {self.name!r}")
        declared = set(q) | set(u) | set(x)
        if len(declared) != len(q) + len(u) + len(x):
            raise ModelError("q, u, x: a symbol appears in more than one of them")
        params = self._params(declared)
        set_(self, "params", params)
        names = {str(s): s for s in (*q, *u, *x, *params)}
        G, k = self._system(names)
        set_(self, "G", G)
        allowed = set(q) | set(params)
        if self.kinematics is None:
            set_(self, "k", k)
            set_(self, "points", self._points(names, allowed | set(x)))
        else:
            self._check_kinematics()
        if self.robot is not None:
            from endoik.problem.robot import Robot

            if not isinstance(self.robot, Robot):
                raise ModelError(f"robot: expected an endoik.problem.robot.Robot or None, got "
                                 f"{self.robot!r}")
        set_(self, "limits", self._limits(q, x))
        set_(self, "units", self._units(q, u, x))
        self._check_platform(q)
        self._check_task()

    def _check_kinematics(self) -> None:
        """Refuse ``k`` or ``points`` beside ``kinematics``; leave both to be built from it
        when first read (see :meth:`__getattr__`)."""
        if self.k is not None or self.points:
            raise ModelError("k, points: a model whose output is given by kinematics takes "
                             "k=None and no points")
        object.__delattr__(self, "k")
        object.__delattr__(self, "points")

    def __getattr__(self, name: str) -> Any:
        # ``k`` and ``points`` of a model given by kinematics, built when first read
        if name not in ("k", "points") or "kinematics" not in self.__dict__:
            raise AttributeError(name)
        k, pts = self.kinematics.outputs()
        names = {str(s): s for s in (*self.q, *self.u, *self.x, *self.params)}
        allowed = set(self.q) | set(self.params) | set(self.x)
        object.__setattr__(self, "k", _matrix("k", k, self.r, 1, names))
        object.__setattr__(self, "points", self._points(names, allowed, pts))
        return self.__dict__[name]

    def _params(self, declared: set[sp.Symbol]) -> dict[sp.Symbol, float]:
        """The parameter values checked, keyed by symbol (a name is matched with the symbol
        of that name in ``G`` or ``k``)."""
        params: dict[sp.Symbol, float] = {}
        if not isinstance(self.params, Mapping):
            raise ModelError(f"params: expected a mapping of names to numbers, got "
                             f"{self.params!r}")
        declared_names = {str(s) for s in declared}
        by_name = {}
        for mat in (self.G, self.k):
            if isinstance(mat, sp.MatrixBase | sp.Expr):
                by_name.update({str(s): s for s in mat.free_symbols})
        for key, val in dict(self.params).items():
            sym = by_name.get(key, sp.Symbol(key)) if isinstance(key, str) else key
            if not isinstance(sym, sp.Symbol):
                raise ModelError(f"params: keys must be symbols or names, got {key!r}")
            if sym in declared or str(sym) in declared_names:
                raise ModelError(f"params: {sym} is already a posture, control or joint symbol")
            if isinstance(val, (str, bytes, bool)):
                raise ModelError(f"params[{sym}]: expected a real number, got {val!r}")
            try:
                v = float(val)
            except (TypeError, ValueError) as exc:
                raise ModelError(f"params[{sym}]: expected a real number, got {val!r}") from exc
            if not np.isfinite(v):
                raise ModelError(f"params[{sym}]: expected a finite number, got {val!r}")
            _validate.assumed(sym, v)
            params[sym] = v
        return params

    def _system(self, names: Mapping[str, sp.Symbol]) -> tuple[sp.Matrix, sp.Matrix]:
        """``G`` (n, m) and ``k`` (r, 1) of eq. (1) as SymPy matrices, checked against the
        declared symbols (``self.q``, ``self.u``, ``self.x``, ``self.params`` already set)."""
        q, x, params = self.q, self.x, self.params
        n, m = len(q), len(self.u)
        if n == 0 and m != 0:
            raise ModelError("u: a stationary arm (no q) has no controls; pass u=[]")
        if n > 0 and m == 0:
            raise ModelError("u: a platform (q given) needs at least one control")
        G = _matrix("G", self.G if n else None, n, m, names)
        if self.kinematics is not None and not all(
                hasattr(self.kinematics, a) for a in ("outputs", "numbers", "r", "layout")):
            raise ModelError(f"kinematics: expected an endoik.models.kinematics."
                             f"ChainKinematics or None, got {self.kinematics!r}")
        k = _matrix("k", self.k, None, 1, names) if self.kinematics is None else \
            sp.zeros(self.kinematics.r, 1)
        if k.shape[0] == 0:
            raise ModelError("k: expected at least one task coordinate, got an empty matrix")
        if n + len(x) == 0:
            raise ModelError("q, x: a model needs a platform posture or arm joints")
        allowed = set(q) | set(params)
        extra = G.free_symbols - allowed
        if extra:
            raise ModelError(
                f"G: uses undeclared symbols {sorted(map(str, extra))}; "
                f"G may depend on q {list(map(str, q))} and params {sorted(map(str, params))}"
            )
        extra = k.free_symbols - (allowed | set(x))
        if extra:
            raise ModelError(
                f"k: uses undeclared symbols {sorted(map(str, extra))}; k may depend on q, x "
                f"{list(map(str, x))} and params {sorted(map(str, params))}"
            )
        for label, mat in (("G", G), ("k", k)):
            if any(e.has(sp.zoo, sp.oo, -sp.oo, sp.nan) for e in mat):
                raise ModelError(f"{label}: contains infinity or NaN")
        return G, k

    def _check_platform(self, q: tuple[sp.Symbol, ...]) -> None:
        """Refuse a platform descriptor that is not one, or names poses that are not postures."""
        if self.platform is None:
            return
        from endoik.problem.platform import Platform

        if not isinstance(self.platform, Platform):
            raise ModelError(f"platform: expected an endoik.models.platforms.Platform or "
                             f"None, got {self.platform!r}")
        missing = [nm for nm in self.platform.pose if nm not in {str(s) for s in q}]
        if missing:
            raise ModelError(f"platform: pose coordinates {missing} are not posture "
                             f"symbols; choose from {[str(s) for s in q]}")

    def _check_task(self) -> None:
        """Refuse a task that is not one, or reads another number of raw outputs than ``k``."""
        if self.task is None:
            return
        from endoik.problem.tasks import Task

        if not isinstance(self.task, Task):
            raise ModelError(f"task: expected an endoik.problem.tasks.Task or None, got "
                             f"{self.task!r}")
        if self.task.r != self.r:
            raise ModelError(f"task: reads {self.task.r} raw outputs, but k has "
                             f"{self.r} rows")

    def _points(self, names: Mapping[str, sp.Symbol], allowed: set[sp.Symbol],
                points: Any = None) -> dict[str, sp.Matrix]:
        points = self.points if points is None else points
        if not isinstance(points, Mapping):
            raise ModelError(f"points: expected a mapping of names to (d, 1) matrices, got "
                             f"{points!r}")
        out: dict[str, sp.Matrix] = {}
        dims = set()
        for key, val in points.items():
            if not isinstance(key, str) or not key:
                raise ModelError(f"points: names must be non-empty strings, got {key!r}")
            mat = _matrix(f"points[{key!r}]", val, None, 1, names)
            if mat.shape[0] not in (2, 3):
                raise ModelError(f"points[{key!r}]: expected 2 (planar) or 3 (spatial) rows, "
                                 f"got {mat.shape[0]}")
            extra = mat.free_symbols - allowed
            if extra:
                raise ModelError(f"points[{key!r}]: uses undeclared symbols "
                                 f"{sorted(map(str, extra))}")
            dims.add(mat.shape[0])
            out[key] = mat
        if len(dims) > 1:
            raise ModelError("points: all points must have the same dimension (2 or 3)")
        return out

    def _limits(self, q: tuple[sp.Symbol, ...], x: tuple[sp.Symbol, ...]
                ) -> dict[str, tuple[float, float]]:
        if not isinstance(self.limits, Mapping):
            raise ModelError(f"limits: expected a mapping of joint names to (lower, upper), "
                             f"got {self.limits!r}")
        joints = {str(s) for s in (*q, *x)}
        out: dict[str, tuple[float, float]] = {}
        for key, val in self.limits.items():
            name = str(key)
            if name not in joints:
                raise ModelError(f"limits: {name!r} is not a joint or posture symbol; choose "
                                 f"from {sorted(joints)}")
            try:
                lo, hi = (float(b) for b in val)
            except (TypeError, ValueError) as exc:
                raise ModelError(f"limits[{name!r}]: expected (lower, upper), got "
                                 f"{val!r}") from exc
            if np.isnan(lo) or np.isnan(hi) or not lo <= hi:
                raise ModelError(f"limits[{name!r}]: expected lower <= upper, got {val!r}")
            out[name] = (lo, hi)
        return out

    def _units(self, q: tuple[sp.Symbol, ...], u: tuple[sp.Symbol, ...],
               x: tuple[sp.Symbol, ...]) -> dict[str, str]:
        if not isinstance(self.units, Mapping):
            raise ModelError(f"units: expected a mapping of symbol names to unit texts, got "
                             f"{self.units!r}")
        names = {str(s) for s in (*q, *u, *x)}
        out: dict[str, str] = {}
        for key, val in self.units.items():
            if str(key) not in names:
                raise ModelError(f"units: {str(key)!r} is not a posture, control or joint "
                                 f"symbol; choose from {sorted(names)}")
            if not isinstance(val, str):
                raise ModelError(f"units[{str(key)!r}]: expected a unit text such as 'm', got "
                                 f"{val!r}")
            out[str(key)] = val
        return out

    @property
    def n(self) -> int:
        """Platform posture dimension."""
        return len(self.q)

    @property
    def m(self) -> int:
        """Number of platform controls."""
        return len(self.u)

    @property
    def p(self) -> int:
        """Number of arm joints."""
        return len(self.x)

    @property
    def r(self) -> int:
        """Task-space dimension."""
        if self.kinematics is not None:
            return int(self.kinematics.r)
        return int(self.k.shape[0])

    @cached_property
    def f(self) -> sp.Matrix:
        """Drift-free vector field ``G(q) u``, shape (n, 1)."""
        return self.G * sp.Matrix(self.u) if self.n else sp.zeros(0, 1)

    @cached_property
    def A(self) -> sp.Matrix:
        """``d(G(q) u)/dq``, eq. (6), shape (n, n)."""
        return self.f.jacobian(self.q) if self.n else sp.zeros(0, 0)

    @property
    def B(self) -> sp.Matrix:
        """``G(q)``, eq. (6), shape (n, m)."""
        return self.G

    @cached_property
    def C(self) -> sp.Matrix:
        """``dk/dq``, eq. (6), shape (r, n)."""
        return self.k.jacobian(self.q) if self.n else sp.zeros(self.r, 0)

    @cached_property
    def D(self) -> sp.Matrix:
        """``dk/dx``, eq. (6), shape (r, p)."""
        return self.k.jacobian(self.x) if self.p else sp.zeros(self.r, 0)

    @cached_property
    def names(self) -> SymbolNames:
        """The names of ``q``, ``u`` and ``x`` (what reads only names needs no symbols)."""
        return SymbolNames(tuple(map(str, self.q)), tuple(map(str, self.u)),
                           tuple(map(str, self.x)))

    @property
    def param_symbols(self) -> tuple[sp.Symbol, ...]:
        """Parameter symbols in a fixed (sorted by name) order."""
        return tuple(sorted(self.params, key=str))

    @property
    def param_values(self) -> np.ndarray:
        """Parameter values in the order of :attr:`param_symbols`, followed by the numbers of
        :attr:`kinematics` when it is given (the compiled kernels' run-time inputs)."""
        values = np.array([self.params[s] for s in self.param_symbols], dtype=np.float64)
        if self.kinematics is not None:
            values = np.concatenate([values, self.kinematics.numbers])
        return values

    @property
    def named_params(self) -> dict[str, float]:
        """The parameter values by name, in the order of :attr:`params`."""
        return {str(s): v for s, v in self.params.items()}

    @cached_property
    def structure_digest(self) -> str:
        """SHA-256 (64 hex digits) of the symbolic structure, not the parameter values: the
        symbols ``q, u, x`` and the parameter symbols (names, assumptions, order) and the
        expressions ``G`` and ``k``, everything the generated kernels are made of (``A``,
        ``C``, ``D`` and ``f`` are derived from them); for a model given by
        :attr:`kinematics`, its layout (sizes only) in place of ``k``, and the symbols
        renamed by their place, so that every chain of the same sizes on the same platform
        shares one digest."""
        if self.kinematics is not None:
            return self._chain_digest(f"chain n={self.n} m={self.m}", self.G, self.q, self.u)
        text = "|".join([
            ",".join(map(sp.srepr, self.q)), ",".join(map(sp.srepr, self.u)),
            ",".join(map(sp.srepr, self.x)), ",".join(map(sp.srepr, self.param_symbols)),
            sp.srepr(self.G), sp.srepr(self.k),
        ])
        return hashlib.sha256(text.encode()).hexdigest()

    def _chain_digest(self, sizes: str, G: Any, q: Sequence[Any], u: Sequence[Any]) -> str:
        """The digest of a model given by :attr:`kinematics` (:attr:`structure_digest`,
        :attr:`driven_digest`): ``sizes``, the parameter symbols, ``G`` with the postures
        ``q`` and controls ``u`` renamed by their place, and the kinematics' layout."""
        places = {s: sp.Symbol(f"_{kind}{i}", real=True)
                  for kind, syms in (("q", q), ("u", u)) for i, s in enumerate(syms)}
        text = "|".join([
            sizes, ",".join(map(sp.srepr, self.param_symbols)),
            sp.srepr(G.xreplace(places)), str(self.kinematics.layout),
        ])
        return hashlib.sha256(text.encode()).hexdigest()

    @cached_property
    def driven_digest(self) -> str:
        """:attr:`structure_digest` less the number of driven joints, for a model given by
        :attr:`kinematics` with driven joints (whose kernels count them at run time, see
        :mod:`endoik.kernels.driven_source`): the platform's part of ``G`` (its ``n0`` rows
        and ``m0`` columns) with the postures and controls renamed by their place, the
        parameter symbols, the platform's sizes and the kinematics' layout; for any other
        model, :attr:`structure_digest` itself."""
        kin = self.kinematics
        if kin is None or kin.arm != "driven":
            return self.structure_digest
        n0, m0 = kin.n0, self.m - kin.p
        return self._chain_digest(f"chain driven n0={n0} m0={m0}", self.G[:n0, :m0],
                                  self.q[:n0], self.u[:m0])

    @property
    def structure_hash(self) -> str:
        """Short hash of the symbolic structure (the first 20 digits of
        :attr:`structure_digest`), for display."""
        return self.structure_digest[:20]

    @cached_property
    def _points_function(self) -> Any:
        args = [*self.q, *self.x, *self.param_symbols]
        mats = list(self.points.values())
        return sp.lambdify(args, sp.Matrix.hstack(*mats).T if mats else sp.zeros(0, 0),
                           "numpy", cse=True)

    @cached_property
    def _pose_function(self) -> Any:
        """The platform's planar pose of :attr:`kinematics` as a NumPy function of ``(q,
        params)``."""
        return sp.lambdify([*self.q, *self.param_symbols], list(self.kinematics.pose),
                           "numpy")

    def __getstate__(self) -> dict[str, Any]:
        # the lambdified functions are made again on first use after unpickling
        state = dict(self.__dict__)
        state.pop("_points_function", None)
        state.pop("_pose_function", None)
        return state

    def points_at(self, q: Any, x: Any) -> np.ndarray:
        """The named :attr:`points` at posture ``q`` (n,) and joints ``x`` (p,), in their
        order: an array (number of points, d); (0, 0) when the model declares none."""
        q = np.asarray(q, dtype=np.float64).reshape(self.n)
        x = np.asarray(x, dtype=np.float64).reshape(self.p)
        kin = self.kinematics
        if kin is not None:
            pose = self._pose_function(*q, *self.param_values[:len(self.params)]) \
                if kin.n0 else ()
            joints = q[kin.n0:] if kin.arm == "driven" else x
            return np.asarray(kin.points_at(np.ravel(pose), joints), dtype=np.float64)
        if not self.points:
            return np.zeros((0, 0))
        out = self._points_function(*q, *x, *self.param_values)
        return np.asarray(out, dtype=np.float64).reshape(len(self.points), -1)

    def with_params(self, **values: float) -> Model:
        """A copy with some parameter values changed (same compiled kernels)."""
        new = {str(s): v for s, v in self.params.items()}
        for key, val in values.items():
            if key not in new:
                raise ModelError(f"params: {key!r} is not a parameter; choose from {sorted(new)}")
            new[key] = val
        chain = self.kinematics is not None
        return Model(self.q, self.u, self.x, self.G, None if chain else self.k, params=new,
                     name=self.name, description=self.description,
                     points={} if chain else self.points, limits=self.limits,
                     task=self.task, platform=self.platform, units=self.units,
                     robot=self.robot, kinematics=self.kinematics)

    def __repr__(self) -> str:
        return (f"Model({self.name!r}, n={self.n}, m={self.m}, p={self.p}, r={self.r}, "
                f"params={ {str(s): v for s, v in self.params.items()} })")
