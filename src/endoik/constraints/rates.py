"""A model's ``G(q)`` as the speed bounds read it (eq. (1)): its values at postures, its
interval enclosure over boxes of postures and its constant entries.

:class:`~endoik.constraints.speed.Speed` bounds how fast the motion's functions change from
``q' = G(q) u``; :func:`model_rates` gives it what it reads of ``G``, made once per model:
the NumPy function :func:`sympy.lambdify` prints for ``G``'s entries, an
:class:`~endoik.constraints.enclosure.Enclosure` of them and the values of those that do not
depend on the posture. :func:`rates_record` keeps these as text and numbers (JSON), checked
to give the same numbers bit for bit, so that a model recalled from the kernel cache
(:class:`~endoik.models.recorded.RecordedMount`) is bounded without SymPy.
"""

from __future__ import annotations

import inspect
import weakref
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from endoik.constraints.enclosure import Enclosure, UnsupportedError

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["ModelRates", "model_rates", "rates_record"]

Array = NDArray[np.float64]
#: Version of :func:`rates_record`'s layout.
FORMAT = 1
#: Postures a record's function and enclosure are checked at before it is kept.
PROBES = 64


def _stacked(fn: Callable[..., Any], n: int, constants: list[float | None]
             ) -> Callable[..., Array]:
    """``f(N, arrays...) -> (N, size)`` for a function of ``n`` arrays giving ``size`` values,
    those that ``constants`` marks constant taken once from the function itself (so the same
    numbers, without a broadcast of each at every call)."""
    size = len(constants)
    varying = [i for i, c in enumerate(constants) if c is None]

    def full(N: int, *vals: Array) -> Array:
        res = fn(*vals)
        out = np.empty((N, size))
        for i, val in enumerate(res):
            out[:, i] = np.broadcast_to(np.asarray(val, dtype=np.float64), (N,))
        return out

    try:
        with np.errstate(all="ignore"):
            base = full(1, *np.zeros((n, 1)))[0]
    except (ArithmeticError, ValueError, TypeError):  # not defined at 0: every entry per call
        base, varying = np.zeros(size), list(range(size))

    def call(N: int, *vals: Array) -> Array:
        res = fn(*vals)
        out = np.empty((N, size))
        out[:] = base
        for i in varying:
            out[:, i] = np.broadcast_to(np.asarray(res[i], dtype=np.float64), (N,))
        return out
    return call


def _printed(source: str) -> Callable[..., Any]:
    """The function of ``source`` (what :func:`sympy.lambdify` printed with
    ``modules="numpy"``), run again in NumPy's namespace."""
    namespace: dict[str, Any] = {**vars(np), "numpy": np}
    exec(compile(source, "<endoik rates>", "exec"), namespace)
    return namespace["_lambdifygenerated"]  # type: ignore[no-any-return]


class ModelRates:
    """What :class:`~endoik.constraints.speed.Speed` reads of a model's ``G(q)`` (n, m).

    Parameters
    ----------
    model : Model
        The model (kept by a weak reference: its SymPy ``G`` is read only when asked for).
    call : callable
        ``call(N, q_1, ..., q_n) -> (N, n m)``, ``G``'s entries row-major at N postures.
    enc : Enclosure or None
        Their enclosure (None: an entry has no interval form).
    constants : list of float or None
        Each entry's value where it does not depend on the posture, else None.
    """

    def __init__(self, model: Any, call: Callable[..., Array], enc: Enclosure | None,
                 constants: list[float | None]) -> None:
        self._model = weakref.ref(model)
        self.call, self.enc, self.constants = call, enc, constants
        self.norms: dict[tuple[int, ...], Enclosure] = {}
        self._G: Any = None

    @property
    def G(self) -> Any:
        """``G`` as a SymPy matrix, the parameters' values substituted (made on first read)."""
        if self._G is None:
            model = self._model()
            assert model is not None
            self._G = sp.Matrix(model.G).subs(model.params)
        return self._G


_RATES: weakref.WeakKeyDictionary[Any, ModelRates] = weakref.WeakKeyDictionary()


def model_rates(model: Any) -> ModelRates:
    """The :class:`ModelRates` of ``model`` (n >= 1; made once and kept while the model
    lives): from its record where it has one (``model.recorded_rates``), else from SymPy.

    Parameters
    ----------
    model : Model
        A model with at least one posture.

    Returns
    -------
    ModelRates
    """
    rates = _RATES.get(model)
    if rates is not None:
        return rates
    record = getattr(model, "recorded_rates", None)
    rates = _from_record(model, record) if record is not None else None
    if rates is None:
        rates = _from_sympy(model)[0]
    _RATES[model] = rates
    return rates


def _from_sympy(model: Any) -> tuple[ModelRates, str]:
    """The rates of ``model`` from its SymPy ``G``, and the text lambdify printed."""
    G = sp.Matrix(model.G).subs(model.params)
    entries = list(G)
    try:
        enc: Enclosure | None = Enclosure(list(model.q), entries)
    except UnsupportedError:
        enc = None
    fn = sp.lambdify(list(model.q), entries, "numpy")
    constants = [None if e.free_symbols else float(e) for e in entries]
    rates = ModelRates(model, _stacked(fn, model.n, constants), enc, constants)
    rates._G = G
    return rates, inspect.getsource(fn)


def _from_record(model: Any, record: Any) -> ModelRates | None:
    """The rates of a :func:`rates_record`, or None when it is not well formed."""
    try:
        if record["format"] != FORMAT:
            return None
        size = int(record["size"])
        fn = _printed(str(record["source"]))
        plan = record["plan"]
        enc = None if plan is None else Enclosure.from_plan(plan)
        constants = [None if c is None else float(c) for c in record["constants"]]
    except (KeyError, TypeError, ValueError, SyntaxError, UnsupportedError):
        return None
    if len(constants) != size or (enc is not None and enc.size != size):
        return None
    return ModelRates(model, _stacked(fn, model.n, constants), enc, constants)


def rates_record(model: Any) -> dict[str, Any] | None:
    """What a model's record keeps of its ``G`` (JSON): lambdify's text of its entries,
    their enclosure's plan and the constant entries' values; None when the record, read
    back, would not give the same numbers bit for bit at :data:`PROBES` postures and boxes
    (then the model is bounded from SymPy).

    Parameters
    ----------
    model : Model
        A model with at least one posture, built from SymPy.

    Returns
    -------
    dict or None
    """
    import json

    rates, source = _from_sympy(model)
    _RATES.setdefault(model, rates)  # the model's own bounds need not build them again
    record = {"format": FORMAT, "size": len(rates.constants), "source": source,
              "plan": None if rates.enc is None else rates.enc.plan,
              "constants": rates.constants}
    try:
        record = json.loads(json.dumps(record, allow_nan=False))
    except (TypeError, ValueError):
        return None
    again = _from_record(model, record)
    if again is None or again.constants != rates.constants or \
            (again.enc is None) != (rates.enc is None):
        return None
    rng = np.random.default_rng(0)
    n = model.n
    mid = rng.uniform(-4.0, 4.0, (PROBES, n))
    half = rng.uniform(0.0, 1.0, (PROBES, n)) * rng.integers(0, 2, (PROBES, 1))
    try:
        with np.errstate(all="ignore"):
            same = np.array_equal(again.call(PROBES, *mid.T), rates.call(PROBES, *mid.T),
                                  equal_nan=True)
            if same and rates.enc is not None and again.enc is not None:
                same = all(np.array_equal(a, b, equal_nan=True) for a, b in zip(
                    again.enc(mid - half, mid + half), rates.enc(mid - half, mid + half),
                    strict=True))
    except (NameError, TypeError, ValueError, ArithmeticError):
        return None  # the text does not run as printed here: bounded from SymPy
    return record if same else None
