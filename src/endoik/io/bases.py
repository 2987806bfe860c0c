"""Control bases by name: the kinds of :data:`BASIS_KINDS`, their sizes and default horizons.

Every size is the number of basis functions per control, ``b``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from endoik import _validate as v
from endoik.errors import ChoiceError, InvalidInputError, InvalidTypeError
from endoik.models import CATALOGUE, CatalogueEntry
from endoik.problem.basis import Basis
from endoik.problem.model import Model

if TYPE_CHECKING:
    import sympy as sp
else:
    from endoik._lazy import deferred

    sp = deferred("sympy")

__all__ = ["BASIS_KINDS", "DEFAULT_BASIS", "basis_name", "basis_size", "choose_basis",
           "default_basis", "make_basis", "platform_basis"]


#: Basis kinds by name, the names of :attr:`endoik.Basis.kind` (``paper`` is the paper's
#: ``{1, sin t}`` of Section 5.2, a :meth:`~endoik.Basis.from_functions` basis of 2 functions).
#: Every size is the number of functions per control ``b``: ``fourier`` takes an odd size
#: ``2K+1`` (order K), ``legendre`` size ``degree+1``, ``piecewise`` one per piece.
BASIS_KINDS = ("paper", "fourier", "legendre", "piecewise", "rest", "rest-smooth")


#: The basis of a platform whose catalogue entry names none: ``(kind, size, T)``, a
#: first-order Fourier basis ``{1, sin wt, cos wt}`` on ``T = 1``.
DEFAULT_BASIS: tuple[str, int, float] = ("fourier", 3, 1.0)


#: Size of each kind when a kind is given without one.
_DEFAULT_SIZE = {"paper": 2, "fourier": 3, "legendre": 2, "piecewise": 4, "rest": 4,
                 "rest-smooth": 4}


_T_PAPER = 2 * math.pi


def default_basis(entry: CatalogueEntry | str | None) -> tuple[str, int, float]:
    """``(kind, size, T)`` used when none is given: the catalogue entry's own basis (the
    paper's ``{1, sin t}`` on ``T = 2 pi`` for ``chained-form``), else
    :data:`DEFAULT_BASIS` (also for every model that is not from the catalogue, whatever its
    name). ``entry`` is a catalogue entry, a catalogue name, or None.

    Parameters
    ----------
    entry : CatalogueEntry, str or None
        A catalogue entry, a catalogue name, or None.

    Returns
    -------
    tuple
        ``(kind, size, T)``: a kind of :data:`BASIS_KINDS`, functions per control, horizon.
    """
    if isinstance(entry, str):
        entry = CATALOGUE.get(entry)
    if isinstance(entry, CatalogueEntry) and entry.basis is not None:
        return entry.basis
    return DEFAULT_BASIS


def basis_size(size: Any, kind: str) -> int:
    """The number of functions per control ``b`` of a basis of ``kind``, checked against
    what the kind takes: 2 for ``paper``, an odd ``2K+1`` for ``fourier``.

    Parameters
    ----------
    size : int
        Functions per control, as given.
    kind : str
        A kind of :data:`BASIS_KINDS`.

    Returns
    -------
    int
        ``size``, checked.

    Raises
    ------
    InvalidTypeError
        ``size`` is not an integer.
    InvalidInputError
        ``size`` is out of range for ``kind``.
    """
    if isinstance(size, bool) or not isinstance(size, int):
        raise InvalidTypeError("basis_size", size, "an integer: basis functions per control")
    if kind == "paper":
        if size != 2:
            raise InvalidInputError("basis_size", size, "2 with basis 'paper' ({1, sin t}) or "
                                    "no size")
        return 2
    if kind == "fourier" and (size < 1 or size % 2 == 0):
        raise InvalidInputError("basis_size", size, "an odd number of functions 2K+1 >= 1 "
                                "with basis 'fourier' ({1, sin wt, cos wt, ...})")
    return v.integer("basis_size", size, low=1, high=v.MAX_BASIS)


def make_basis(kind: str, size: int | None, T: float) -> Basis:
    """A control basis by kind name (one of :data:`BASIS_KINDS`), size (functions per
    control; None for the kind's default) and horizon ``T``.

    Parameters
    ----------
    kind : str
        A kind of :data:`BASIS_KINDS`.
    size : int or None
        Functions per control; None for the kind's default.
    T : float
        The horizon, positive.

    Returns
    -------
    Basis
        The control basis.

    Raises
    ------
    ChoiceError
        ``kind`` is not a kind of :data:`BASIS_KINDS`.
    InvalidInputError
        ``size`` or ``T`` out of range.
    """
    if not isinstance(kind, str) or kind not in BASIS_KINDS:
        raise ChoiceError("basis", kind, BASIS_KINDS)
    b = _DEFAULT_SIZE[kind] if size is None else basis_size(size, kind)
    T = v.real("T", T, low=0.0, low_open=True)
    if kind == "paper":
        t = sp.Symbol("t", real=True)
        return Basis.from_functions([sp.Integer(1), sp.sin(t)], t=t, T=T)
    if kind == "fourier":
        return Basis.fourier((b - 1) // 2, T=T)
    if kind == "legendre":
        return Basis.legendre(b - 1, T=T)
    if kind in ("rest", "rest-smooth"):  # controls zero at 0 and T (and their rates: smooth)
        return Basis.at_rest(b, T=T, smooth=kind == "rest-smooth")
    return Basis.piecewise_constant(b, T=T)


def basis_name(basis: Basis | None) -> str | None:
    """The :data:`BASIS_KINDS` name of ``basis`` (``paper`` for the paper's functions), or
    None when it has none (other functions, or no basis).

    Parameters
    ----------
    basis : Basis or None
        A control basis.

    Returns
    -------
    str or None
        Its kind's name, or None.
    """
    if basis is None:
        return None
    if basis.kind == "functions":
        return "paper" if basis.function_texts == ("1", "sin(t)") else None
    return basis.kind if basis.kind in BASIS_KINDS else None


def choose_basis(model: Model, entry: CatalogueEntry | None, kind: Any, size: Any, T: Any
            ) -> tuple[str, int, float]:
    """``(kind, b, T)``: the default basis of ``model`` with the given values overriding it.

    Parameters
    ----------
    model : Model
        The problem's model.
    entry : CatalogueEntry or None
        Its catalogue entry, whose basis is the default.
    kind, size, T : optional
        The kind, functions per control and horizon given (None: the default's).

    Returns
    -------
    tuple
        ``(kind, b, T)``, checked.

    Raises
    ------
    ChoiceError
        ``kind`` is not a kind of :data:`BASIS_KINDS`.
    InvalidInputError
        ``size`` or ``T`` out of range.
    """
    kind0, size0, T0 = default_basis(entry)
    if kind is not None:
        if not isinstance(kind, str) or kind not in BASIS_KINDS:
            raise ChoiceError("basis", kind, BASIS_KINDS)
        if kind != kind0:
            kind0, size0 = kind, _DEFAULT_SIZE[kind]
    b = basis_size(size0 if size is None else size, kind0)
    T = T0 if T is None else v.real("T", T, low=0.0, low_open=True)
    return kind0, b, T


def platform_basis(model: Model, kind: str | None = None, size: int | None = None,
                   T: float | None = None, *, entry: CatalogueEntry | None = None
                   ) -> Basis | None:
    """The basis of a problem for ``model``: :func:`default_basis` with any of ``kind``,
    ``size`` (functions per control) and ``T`` overriding it (a new ``kind`` takes that
    kind's default size); None for a stationary arm.

    Parameters
    ----------
    model : Model
        The problem's model.
    kind : str, optional
        A kind of :data:`BASIS_KINDS`.
    size : int, optional
        Functions per control.
    T : float, optional
        The horizon.
    entry : CatalogueEntry, optional
        The model's catalogue entry, whose basis is the default.

    Returns
    -------
    Basis or None
        The basis, or None when ``model.n == 0``.
    """
    if model.n == 0:
        return None
    return make_basis(*choose_basis(model, entry, kind, size, T))
