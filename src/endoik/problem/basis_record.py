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
import math
from collections.abc import Iterator
from typing import Any

import numpy as np

from endoik._lazy import LazySequence
from endoik.errors import ModelError
from endoik.problem.basis import Basis, Lambdified

__all__ = ["Printed", "float_text", "printed", "recalled", "remembered", "unrecorded"]

#: Version of the record's layout; part of its key.
_FORMAT = 1
#: Points of ``[0, T]`` a record's values are checked at before it is written.
PROBE = 1025
#: Whether the basis being built is built the usual way (the record not consulted).
_USUAL: contextvars.ContextVar[bool] = contextvars.ContextVar("usual", default=False)
#: Whether it is built from SymPy (its text not written here either, see :func:`printed`).
_SYMBOLIC: contextvars.ContextVar[bool] = contextvars.ContextVar("symbolic", default=False)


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
    token, symbolic = _USUAL.set(True), _SYMBOLIC.set(True)
    try:
        if kind == "fourier":
            return Basis.fourier(order, T=T)
        if kind == "legendre":
            return Basis.legendre(order, T=T)
        return Basis.at_rest(order, T=T, smooth=kind == "rest-smooth")
    finally:
        _SYMBOLIC.reset(symbolic)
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
    return _printed_basis(kind, order, T, source, texts, "the kernel cache's record of it")


def _printed_basis(kind: str, order: int, T: float, source: str, texts: tuple[str, ...],
                   origin: str, recorded: bool = True) -> Basis | None:
    """The basis of ``kind``, ``order`` and ``T`` evaluated by the printed ``source``, its
    functions' ``texts`` known, its SymPy expressions built the usual way on first read (and
    checked against ``texts`` then: ``origin`` says where they came from, ``recorded``
    whether from the cache), or None when ``source`` does not run."""
    def functions() -> tuple[Any, ...]:
        built = _usual(kind, order, T)
        if built.function_texts != texts:
            from endoik.kernels.cache import cache_dir

            fix = f"remove the cache folder {cache_dir()}" if recorded else \
                "please report it, with the horizon"
            raise ModelError(f"basis {kind} of order {order} on T = {T!r}: {origin} does not "
                             f"match the basis built afresh; {fix}")
        return tuple(built.functions)

    try:
        lazy: Any = LazySequence(len(texts), functions)  # a sequence read as the expressions
        basis = Basis(kind, T, len(texts), lazy, order, Printed(source))
    except (SyntaxError, KeyError, ValueError, TypeError):
        return None
    object.__setattr__(basis, "function_texts", texts)
    return basis


def float_text(c: float) -> str:
    """The finite ``c`` as SymPy prints a Float of 53 bits inside an expression: mpmath's
    ``to_str(from_float(c), 15)``, written out so that a process whose models come from the
    kernel cache imports neither SymPy nor mpmath: 18 decimal digits of the exact binary
    value, rounded toward zero, then to 15 by the 16th (half up), fixed point for decimal
    exponents in ``(-5, 15)``, trailing zeros stripped.

    Parameters
    ----------
    c : float
        A finite number.

    Returns
    -------
    str

    Examples
    --------
    >>> float_text(2 / 1.7320508), float_text(20.0), float_text(1.5e-7)
    ('1.15470054342517', '20.0', '1.5e-7')
    """
    if c == 0.0:
        return "0.0"
    sign = "-" if c < 0 else ""
    frac, e2 = math.frexp(abs(c))
    man, exp = int(frac * 2.0 ** 53), e2 - 53
    zeros = (man & -man).bit_length() - 1  # mpmath keeps the mantissa odd
    man, exp = man >> zeros, exp + zeros
    dps = 15
    fixprec = max(int((dps + 3) * math.log(10, 2)) + 10 - exp - man.bit_length(), 0)
    fixdps = int(fixprec / math.log(10, 2) + 0.5)
    offset = exp + fixprec
    fixed = man << offset if offset >= 0 else man >> -offset
    digits = str(fixed * 10 ** fixdps >> fixprec)
    exponent = len(digits) - fixdps - 1
    if len(digits) > dps and digits[dps] in "56789":
        digits = digits[:dps]
        i = dps - 1
        while i >= 0 and digits[i] == "9":
            i -= 1
        if i >= 0:
            digits = digits[:i] + str(int(digits[i]) + 1) + "0" * (dps - i - 1)
        else:
            digits, exponent = "1" + "0" * (dps - 1), exponent + 1
    else:
        digits = digits[:dps]
    split = 1
    if -5 < exponent < dps:
        if exponent < 0:
            digits = "0" * -exponent + digits
        else:
            split = exponent + 1
        exponent = 0
    text = (digits[:split] + "." + digits[split:]).rstrip("0")
    if text.endswith("."):
        text += "0"
    if exponent == 0:
        return sign + text
    return sign + text + ("e+" if exponent > 0 else "e") + str(exponent)


def _argument(c: float) -> str | None:
    """The text SymPy prints for ``c pi t`` inside ``sin`` or ``cos`` (``c`` the Float
    coefficient), or None where SymPy makes ``c`` a binary fraction's Rational (left to
    SymPy): a whole ``c`` becomes an Integer (``"pi*t"``, ``"2*pi*t"``), any other is
    printed as a Float (:func:`float_text`)."""
    from endoik.problem.basis import symbolic_coefficient

    if c % 1.0 == 0.0:
        return "pi*t" if c == 1.0 else f"{int(c)}*pi*t"
    if symbolic_coefficient(c):
        return None
    return f"{float_text(c)}*pi*t"


def printed(kind: str, order: int, T: float) -> Basis | None:
    """:meth:`~endoik.Basis.fourier` or :meth:`~endoik.Basis.at_rest` of ``order`` on
    ``[0, T]`` without SymPy, where no record holds it (a new size or horizon, a retimed
    motion's): the text SymPy prints for it written here; None for another kind, where the
    basis is being built the usual way, or where a coefficient is a binary fraction that
    SymPy turns into a Rational (then it is built the usual way).

    SymPy makes ``2 pi k t / T`` (Fourier) the product of the Float ``k * (2 * (1 / T))``,
    ``pi`` and ``t``, and ``k pi t / T`` (rest to rest; ``2 k pi t / T`` smooth) that of
    ``k * (1 / T)`` (``2 k * (1 / T)``), each Float rounded to 53 bits as IEEE arithmetic
    rounds; the functions' texts and the function lambdify prints follow from the
    coefficients' texts (:func:`_argument`). The SymPy expressions, when read, are built the
    usual way and checked against these texts.

    Parameters
    ----------
    kind : str
        ``"fourier"``, ``"rest"`` or ``"rest-smooth"`` (another: None).
    order : int
        The order, checked by the caller.
    T : float
        The horizon, checked by the caller.

    Returns
    -------
    Basis or None
    """
    if _SYMBOLIC.get() or kind not in ("fourier", "rest", "rest-smooth"):
        return None
    inv = 1.0 / T
    texts = ["1"] if kind == "fourier" else []
    for k in range(1, order + 1):
        if kind == "fourier":
            c = k * (2.0 * inv)
        else:
            c = (2 * k if kind == "rest-smooth" else k) * inv
        arg = _argument(c)
        if arg is None:
            return None
        if kind == "fourier":
            texts += [f"sin({arg})", f"cos({arg})"]
        else:
            texts.append(f"1 - cos({arg})" if kind == "rest-smooth" else f"sin({arg})")
    source = "def _lambdifygenerated(t):\n    return [" + ", ".join(texts) + "]\n"
    return _printed_basis(kind, order, T, source, tuple(texts), "the text written for it",
                          recorded=False)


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
