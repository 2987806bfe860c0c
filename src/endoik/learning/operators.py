"""Learning operators ``L`` of the scheme (11): how a measured error becomes the next trial.

The paper's Theorem 3.1 gives the optimal operator for the model, ``L = J^SRI(c_k)`` (eq. 13),
which :class:`ModelJacobian` applies to the error measured on the plant. Two operators go
beyond (13), the paper's "most challenging perspective":

- :class:`Broyden` corrects the model Jacobian by a secant (Broyden) estimate of the
  plant-model discrepancy, learned from the trials' own ``(dc, de)`` pairs; a safeguard drops
  the correction (back to the model Jacobian) whenever a trial's error grew.
- :class:`Replan` solves the model again for the shifted target ``y_d - (y_k - K(c_k))``: the
  plant's offset from the model is taken as constant and the model plans around it.

Each operator is a small frozen object with :meth:`describe`; the :class:`~endoik.Learner`
keeps the state (the Broyden correction) so that a saved history resumes bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from endoik.errors import ChoiceError, InvalidTypeError

__all__ = ["OPERATORS", "Broyden", "ModelJacobian", "Operator", "Replan", "broyden_update",
           "resolve_operator"]

Array = NDArray[np.float64]


class Operator:
    """A learning operator of the scheme (11) (base class)."""

    if TYPE_CHECKING:
        #: The operator's name in :data:`OPERATORS` (each subclass sets it).
        name: ClassVar[str]

    def describe(self) -> dict[str, Any]:
        """A JSON-ready description."""
        return {"name": self.name}


@dataclass(frozen=True)
class ModelJacobian(Operator):
    """``c_{k+1} = c_k - h J^SRI(c_k) e_k``, eq. (13), with ``J`` the model's and ``e_k``
    measured on the plant: the paper's learning operator, the default."""

    name = "model"


@dataclass(frozen=True)
class Broyden(Operator):
    """The SRI step (13) with ``J`` the model Jacobian plus a secant estimate ``E`` of the
    plant-model discrepancy (Broyden's "good" update in the metric ``M``).

    After trial ``k`` with ``dc = c_k - c_{k-1}`` and ``de = e_k - e_{k-1}`` (both measured),
    ``E <- E + (de - (J(c_k) + E) dc) (M dc)' / (dc' M dc)``. The safeguard: when
    ``||e_k|| > ||e_{k-1}||`` the correction is dropped (``E = 0``) and the step is the model
    Jacobian's; a secant estimated from noise is how the correction goes wrong.

    Parameters
    ----------
    min_move : float
        Pairs with ``||dc||_M`` below this are not used (their ``de`` is mostly noise).
    """

    min_move: float = 0.0
    name = "broyden"

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "min_move": self.min_move}


@dataclass(frozen=True)
class Replan(Operator):
    """Solve the model for the shifted target ``y_d - (y_k - K(c_k))`` from ``c_k``: the
    plant's offset at ``c_k`` is taken as constant and the model plans around it.

    Parameters
    ----------
    tol : float
        The model solve's tolerance.
    max_iter : int
        The model solve's iteration limit.
    """

    tol: float = 1e-9
    max_iter: int = 2000
    name = "replan"

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "tol": self.tol, "max_iter": self.max_iter}


OPERATORS: dict[str, type[Operator]] = {"model": ModelJacobian, "broyden": Broyden,
                                        "replan": Replan}


def resolve_operator(operator: Any) -> Operator:
    """An :class:`Operator` from an instance, a name of :data:`OPERATORS` or None (model).

    Parameters
    ----------
    operator : Operator, str, dict or None
        An operator, its name, its description (:meth:`Operator.describe`) or None.

    Returns
    -------
    Operator
        The operator.

    Raises
    ------
    ChoiceError
        An unknown name.
    InvalidTypeError
        Anything else.
    """
    if operator is None:
        return ModelJacobian()
    if isinstance(operator, Operator):
        return operator
    if isinstance(operator, str):
        if operator not in OPERATORS:
            raise ChoiceError("operator", operator, list(OPERATORS))
        return OPERATORS[operator]()
    if isinstance(operator, dict) and operator.get("name") in OPERATORS:
        spec = dict(operator)
        return OPERATORS[spec.pop("name")](**spec)
    raise InvalidTypeError("operator", operator, "ModelJacobian(), Broyden(), Replan() or "
                           f"one of the names {list(OPERATORS)}")


def broyden_update(E: Array, J: Array, M: Array, dc: Array, de: Array) -> Array:
    """Broyden's secant update of the discrepancy ``E`` (dim, s) so that
    ``(J + E_new) dc = de`` with the least change of ``E`` in the metric ``M``.

    Parameters
    ----------
    E : ndarray, shape (dim, s)
        The discrepancy so far.
    J : ndarray, shape (dim, s)
        The model Jacobian at the trial.
    M : ndarray, shape (s, s)
        The metric of the configuration space.
    dc : ndarray, shape (s,)
        The change of the configuration between the trials.
    de : ndarray, shape (dim,)
        The change of the measured error between them.

    Returns
    -------
    ndarray, shape (dim, s)
        The updated discrepancy (``E`` itself when ``dc' M dc`` is not positive).
    """
    Mdc = M @ dc
    den = float(dc @ Mdc)
    if not den > 0.0:
        return E
    return E + np.outer(de - (J + E) @ dc, Mdc) / den
