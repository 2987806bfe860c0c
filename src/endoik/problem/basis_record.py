"""A basis of a constructor (Fourier, Legendre, rest to rest) recalled from the kernel cache.

:meth:`~endoik.Basis.fourier`, :meth:`~endoik.Basis.legendre` and
:meth:`~endoik.Basis.at_rest` build SymPy expressions and the NumPy function
:func:`sympy.lambdify` prints for them; a solve evaluates only that function. After a basis
was built the usual way, :func:`remembered` keeps its size, the functions' texts and the
function's text in a signed record of the kernel cache
(:func:`endoik.kernels.cache.write_record`), keyed by the constructor, its order and horizon,
this package's files and the versions of Python, NumPy and SymPy, once the basis rebuilt from
the record (read back as JSON) gives the same values, bit for bit. :func:`recalled` rebuilds
it from such a record: it evaluates the very function SymPy printed (:class:`Printed`), and
its SymPy expressions are those of the basis built the usual way, on first read (checked
against the record's texts then). The trust model is the kernel cache's: the text is run as
the kernel modules of the same folder are.
"""

from __future__ import annotations

import contextlib
import contextvars
import json
from collections.abc import Iterator
from typing import Any

import numpy as np

from endoik._lazy import LazySequence
from endoik.errors import ModelError
from endoik.problem.basis import Basis, Lambdified

__all__ = ["Printed", "recalled", "remembered", "unrecorded"]

#: Version of the record's layout; part of its key.
_FORMAT = 1
#: Points of ``[0, T]`` a record's values are checked at before it is written.
PROBE = 1025
#: Whether the basis being built is built the usual way (the record not consulted).
_USUAL: contextvars.ContextVar[bool] = contextvars.ContextVar("usual", default=False)


class Printed(Lambdified):
    """The basis functions evaluated by the NumPy function SymPy printed for them
    (:attr:`Lambdified.source`), run again from its text in NumPy's namespace, as
    :func:`sympy.lambdify` runs it: the same function, without SymPy (for a basis or problem
    rebuilt from the kernel cache, see :mod:`endoik.io.warm`).

    Parameters
    ----------
    source : str
        The text of the NumPy function SymPy printed.
    """

    def __init__(self, source: str) -> None:
        namespace = dict(vars(np))
        exec(compile(source, "<endoik basis>", "exec"), namespace)
        self.lam = namespace["_lambdifygenerated"]
        self._source = source

    @property
    def source(self) -> str:
        return self._source

    def __reduce__(self) -> tuple[Any, ...]:
        return (Printed, (self._source,))


def _key(kind: str, order: int, T: float) -> dict[str, Any]:
    from endoik.kernels.cache import package_digest
    from endoik.kernels.codegen import record_versions

    return {"format": _FORMAT, "kind": kind, "order": order, "T": T,
            "sources": package_digest(), "versions": record_versions()}


def _usual(kind: str, order: int, T: float) -> Basis:
    """The basis built the usual way (from SymPy), the record not consulted."""
    token = _USUAL.set(True)
    try:
        if kind == "fourier":
            return Basis.fourier(order, T=T)
        if kind == "legendre":
            return Basis.legendre(order, T=T)
        return Basis.at_rest(order, T=T, smooth=kind == "rest-smooth")
    finally:
        _USUAL.reset(token)


def _rebuilt(data: Any, kind: str, order: int, T: float) -> Basis | None:
    """The basis of a record's ``data``, or None when it is not well formed."""
    try:
        size, source = int(data["size"]), str(data["source"])
        texts = tuple(str(t) for t in data["texts"])
    except (KeyError, TypeError, ValueError):
        return None
    if len(texts) != size:
        return None

    def functions() -> tuple[Any, ...]:
        built = _usual(kind, order, T)
        if built.function_texts != texts:
            from endoik.kernels.cache import cache_dir

            raise ModelError(f"basis {kind} of order {order}: the kernel cache's record of it "
                             "does not match the basis built afresh; remove the cache folder "
                             f"{cache_dir()}")
        return tuple(built.functions)

    try:
        lazy: Any = LazySequence(size, functions)  # a sequence read as the expressions
        basis = Basis(kind, T, size, lazy, order, Printed(source))
    except (SyntaxError, KeyError, ValueError, TypeError):
        return None
    object.__setattr__(basis, "function_texts", texts)
    return basis


def recalled(kind: str, order: int, T: float) -> Basis | None:
    """The basis of the constructor ``kind`` (``"fourier"``, ``"legendre"``, ``"rest"``,
    ``"rest-smooth"``) of ``order`` on ``[0, T]`` rebuilt from its record, or None when there
    is none that verifies (or the basis is being built the usual way).

    Parameters
    ----------
    kind : str
        The constructor's kind.
    order : int
        Its order (checked).
    T : float
        The horizon (checked).

    Returns
    -------
    Basis or None
    """
    if _USUAL.get():
        return None
    from endoik.kernels.cache import read_record, record_stem

    key = _key(kind, order, T)
    data = read_record(record_stem("basis", key))
    if not isinstance(data, dict) or data.get("key") != key:
        return None
    return _rebuilt(data, kind, order, T)


def remembered(basis: Basis) -> Basis:
    """``basis``, built the usual way by its constructor, recorded for :func:`recalled`
    when the basis rebuilt from the record gives the same values, bit for bit.

    Parameters
    ----------
    basis : Basis
        A basis of :meth:`~endoik.Basis.fourier`, :meth:`~endoik.Basis.legendre` or
        :meth:`~endoik.Basis.at_rest`.

    Returns
    -------
    Basis
        ``basis`` itself.
    """
    if _USUAL.get() or type(basis._numeric) is not Lambdified:
        return basis
    from endoik.kernels.cache import record_stem, write_record

    kind, order, T = basis.kind, basis.order, basis.T
    key = _key(kind, order, T)
    data = json.loads(json.dumps({"key": key, "size": basis.size,
                                  "texts": list(basis.function_texts),
                                  "source": basis._numeric.source}))
    again = _rebuilt(data, kind, order, T)
    ts = np.concatenate([np.linspace(0.0, T, PROBE), basis.quadrature()[0]])
    if again is not None and again.function_texts == basis.function_texts and \
            np.array_equal(again.values(ts), basis.values(ts)):
        write_record(record_stem("basis", key), data)
    return basis


@contextlib.contextmanager
def unrecorded() -> Iterator[None]:
    """Bases built within are built the usual way, neither recalled nor recorded: a retimed
    basis (:meth:`~endoik.Basis.rescaled`) has a horizon of its own at every solve.

    Returns
    -------
    contextlib.AbstractContextManager
        The context (a generator's, by :func:`contextlib.contextmanager`).
    """
    token = _USUAL.set(True)
    try:
        yield
    finally:
        _USUAL.reset(token)
