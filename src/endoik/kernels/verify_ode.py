"""The error-controlled integration of a problem's motion: its modules, its arguments, its call.

The compiled integrator is :mod:`endoik.kernels.dopri` (Dormand and Prince's pair 8(5,3),
SciPy's DOP853 tableau), one module for every model, compiled once (:func:`integrator`). A
model's part is a small module of its own, printed by :func:`model_source` and loaded by
:func:`endoik.kernels.codegen.load_generated`: one per model, and per basis made from SymPy
expressions (whose functions are printed into it). The integrator calls its three functions
as first-class functions, so that a new model compiles only them.
"""

from __future__ import annotations

import functools
import hashlib
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import NDArray

from endoik._lazy import deferred
from endoik.errors import ModelError
from endoik.kernels.adapter import compiled
from endoik.kernels.cache import read_record, record_stem, write_record
from endoik.kernels.codegen import load_generated, sympy_version
from endoik.kernels.driven_source import driven_chain, platform_part
from endoik.kernels.inline import expand
from endoik.kernels.printing import code_printer, emit_function
from endoik.kernels.source import output_functions, stage_functions, template_digest

if TYPE_CHECKING:
    import sympy as sp

    from endoik.problem.model import Model
    from endoik.problem.problem import Problem
else:
    sp = deferred("sympy")

__all__ = ["Integrated", "integrate", "integrator", "model_source", "verify_module"]

Array = NDArray[np.float64]

#: The basis kinds by the codes of :mod:`endoik.kernels.dopri`.
_KIND_CODES = {"fourier": 0, "legendre": 1, "rest": 2, "rest-smooth": 3, "piecewise": 4,
               "functions": 5}
_MODULES: dict[tuple[Any, ...], ModuleType] = {}
_LOCK = threading.Lock()
_TEMPLATE = Path(__file__).with_name("dopri.py")
_CHAIN = Path(__file__).with_name("chain.py")
_DIGEST: str | None = None

#: The model module's entry points, of the types of :mod:`endoik.kernels.dopri` (``STAGE``,
#: ``OUTPUT``, ``BASIS``), calling the printed ``model_stage``, ``model_out`` and
#: ``basis_functions``.
_ENTRIES = '''
from numba import types

_V = types.float64[::1]
_M = types.float64[:, ::1]
_I = types.int64


@njit(signature_or_function=types.void(_V, _V, _M, _M, _I, _V, _M, _I, _V), cache=True)
def dopri_stage(q, u, eye, tab, b, prm, dk, n, f):
    """f = G(q) u (n,) and dk = A = df/dq (n, n): the stage with dq = eye and tab = 0."""
    _vec_store(model_stage(q, eye, u, tab, 0, b, prm, dk, 0, n), f)


@njit(signature_or_function=types.void(_V, _V, _M, _V, _I, _V, _M), cache=True)
def dopri_output(q, x, S, prm, mb, y, J):
    """y = k(q, x) (r,) and J = [C S, D] (r, mb + p)."""
    model_out(q, x, S, prm, mb, y, J)


@njit(signature_or_function=types.void(types.float64, _V), cache=True)
def dopri_basis(t, phi):
    """The printed basis functions phi_j(t) into phi (b,)."""
    basis_functions(t, phi)
'''


#: ``dopri_stage`` of a chain's driven joints counted at run time: ``model_stage`` of the
#: platform's part, then the joints' rates and their rows of ``A`` (zero), as the printed
#: stage of the whole model writes them.
_DRIVEN_STAGE = ("    _vec_store(model_stage(q, eye, u, tab, 0, b, prm, dk, 0, n), f)\n",
                 "    _vec_store(model_stage(q, eye, u, tab, 0, b, prm, dk, 0, n), f)\n"
                 "    for j in range(n - {n0}):\n"
                 "        f[{n0} + j] = u[{m0} + j]\n"
                 "        for c in range(n):\n"
                 "            dk[{n0} + j, c] = 0.0\n")


#: The names under which the integrator's text holds DOP853's coefficients.
_TABLEAU = ("TABLEAU_A", "TABLEAU_B", "TABLEAU_C", "TABLEAU_E5")


@functools.cache
def _tableau() -> tuple[Array, ...]:
    """DOP853's coefficients as SciPy holds them: ``A`` (12, 12), ``B`` (12,), ``C`` (12,),
    ``E5`` (13,), the difference of the embedded fifth-order solution (read from the
    integrator's module, which holds them as written by :func:`_integrator_text`)."""
    module = integrator()
    return tuple(np.ascontiguousarray(getattr(module, name), dtype=np.float64)
                 for name in _TABLEAU)


def _integrator_text() -> str:
    """The text of :mod:`endoik.kernels.dopri` with SciPy's DOP853 coefficients appended as
    exact literals, so that a process that finds the module in the cache needs no SciPy."""
    from scipy.integrate._ivp import dop853_coefficients as d

    s = d.N_STAGES
    lines = [_TEMPLATE.read_text(), "", "# DOP853's coefficients, written from SciPy's "
             "scipy.integrate._ivp.dop853_coefficients"]
    for name, a in zip(_TABLEAU, (d.A[:s, :s], d.B, d.C[:s], d.E5), strict=True):
        lines.append(f"{name} = np.array({np.asarray(a, dtype=np.float64).tolist()!r})")
    return "\n".join(lines) + "\n"


def _digest() -> str:
    """SHA-256 of the integrator's module and of this one, which prints the model's part (the
    rest of the text is in :func:`endoik.kernels.source.template_digest`)."""
    global _DIGEST
    if _DIGEST is None:
        _DIGEST = hashlib.sha256(_TEMPLATE.read_bytes()
                                 + Path(__file__).read_bytes()).hexdigest()
    return _DIGEST


@functools.cache
def integrator() -> ModuleType:
    """The compiled integrator of :mod:`endoik.kernels.dopri`, the same for every model:
    loaded from its text as a generated module (Numba's cache of it signed as a model's).

    Returns
    -------
    ModuleType
        The module holding ``dopri_motion``.
    """
    import scipy

    key = {"kind": "dopri", "dopri": hashlib.sha256(_TEMPLATE.read_bytes()).hexdigest(),
           "scipy": scipy.__version__, "numba": numba.__version__, "python": sys.version}
    return load_generated(key, _integrator_text)


def model_source(model: Model, functions: tuple[sp.Expr, ...] = ()) -> str:
    """Source of ``model``'s part of the error-controlled integration: ``model_stage`` and
    ``model_out`` printed with ``b`` known at run time, the basis functions
    ``basis_functions(t, phi)`` (``phi[j] = functions[j]``, printed by the model's printer;
    empty for a basis of closed form) and the entry points ``dopri_stage``, ``dopri_output``
    and ``dopri_basis`` that :func:`integrator`'s ``dopri_motion`` calls. For a chain's
    driven joints, the platform's part is printed and ``dopri_stage`` writes the joints' rates
    and rows of ``A`` by a loop over their number (as the kernels do, see
    :mod:`endoik.kernels.driven_source`): one module serves every number of them.

    Parameters
    ----------
    model : Model
        The model whose ``f``, ``A``, ``k`` and ``C`` are printed.
    functions : tuple of sympy.Expr
        The basis functions of ``t`` (a real symbol named ``t``), or none.

    Returns
    -------
    str
        The module's text, its small helpers written into their callers.

    Raises
    ------
    ModelError
        When the entry points' text does not print ``model_stage``'s result once.
    """
    printer = code_printer()
    phis = [f"phi[{j}] = {printer.doprint(sp.sympify(f))}" for j, f in enumerate(functions)]
    # a chain's driven joints are counted at run time, as by its kernels
    printed, entries, sizes = model, _ENTRIES, f"n={model.n} m={model.m}"
    if driven_chain(model):
        if _ENTRIES.count(_DRIVEN_STAGE[0]) != 1:
            raise ModelError("verify_ode: dopri_stage must print model_stage's result once")
        printed = platform_part(model)
        entries = _ENTRIES.replace(_DRIVEN_STAGE[0], _DRIVEN_STAGE[1].format(
            n0=printed.n, m0=printed.m))
        sizes = f"n={printed.n}+any m={printed.m}+any"
    helpers = (emit_function("_max", "a, b", "max(a, b) as Numba computes it.",
                             ["return b if b > a else a"])
               + "\n" + emit_function("_min", "a, b", "min(a, b) as Numba computes it.",
                                      ["return b if b < a else a"]))
    parts = [f"# endoik error-controlled integration for model {model.name!r}: {sizes} "
             f"p={model.p} r={model.r}, {len(functions)} printed basis functions",
             "import math", "", "import numpy as np", "from numba import njit", "", helpers,
             stage_functions(printed, None),
             _CHAIN.read_text() if getattr(model, "kinematics", None) is not None else "",
             output_functions(model, None),
             emit_function("basis_functions", "t, phi",
                           "The basis functions phi_j(t) into phi (b,).", phis), entries]
    return expand("\n".join(parts))


def _versions() -> dict[str, Any]:
    return {"templates": template_digest(), "dopri": _digest(), "sympy": sympy_version(),
            "numba": numba.__version__, "python": sys.version}


class _Entry(numba.core.types.WrapperAddressProtocol):
    """A compiled function of a model's part as the integrator's first-class argument, its
    address looked up once: passed as the dispatcher, Numba looks up the compiled signature
    and two addresses for each such argument at every call of the integrator."""

    def __init__(self, dispatcher: Any) -> None:
        (_sig, result), = dispatcher.overloads.items()
        self._dispatcher = dispatcher  # keeps the compiled code alive
        self._signature = dispatcher.nopython_signatures[0]
        self._address = int(result.library.get_pointer_to_function(
            result.fndesc.llvm_cfunc_wrapper_name))

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self) -> Any:
        return self._signature


def entries(part: ModuleType) -> tuple[Any, ...]:
    """``dopri_stage``, ``dopri_output`` and ``dopri_basis`` of the module ``part`` (of
    :func:`verify_module`) as the integrator's arguments: each by its compiled address where
    it has exactly one compiled signature (the same code, called through its C wrapper),
    else the dispatcher itself; kept with the module once all three have their address.

    Parameters
    ----------
    part : ModuleType
        The model's integration module.

    Returns
    -------
    tuple
        The three functions.
    """
    found: tuple[Any, ...] | None = getattr(part, "_entries", None)
    if found is None:
        found = tuple(_Entry(f) if len(getattr(f, "overloads", ())) == 1 else f
                      for f in (part.dopri_stage, part.dopri_output, part.dopri_basis))
        if all(isinstance(f, _Entry) for f in found):
            part._entries = found  # type: ignore[attr-defined]
    return found


def verify_module(problem: Problem) -> ModuleType:
    """The integration module of ``problem``'s model and basis (generated on first use; a
    warm process finds it by its index record, without SymPy).

    Parameters
    ----------
    problem : Problem
        The problem.

    Returns
    -------
    ModuleType
        The compiled module holding ``dopri_stage``, ``dopri_output`` and ``dopri_basis``.
    """
    basis = problem.basis
    texts = tuple(basis.function_texts) if basis is not None and basis.kind == "functions" \
        else ()
    model = problem.model
    # a chain's integration serves every chain of its sizes, as its kernels do
    name = "chain" if getattr(model, "kinematics", None) is not None else model.name
    structure = model.driven_digest if driven_chain(model) else model.structure_digest
    memo = (structure, name, texts)
    with _LOCK:
        module = _MODULES.get(memo)
    if module is None:
        key = {"kind": "verify", "structure": structure, "name": name,
               "functions": list(texts), **_versions()}

        def generate() -> str:
            functions = tuple(basis.functions) if texts and basis is not None else ()
            return model_source(model, functions)

        module = load_generated(key, generate)
        with _LOCK:
            _MODULES[memo] = module
    return module


def _edges(basis: Any) -> Array:
    """``basis.edges``; for a basis of expressions kept in a signed record of the kernel
    cache, so that a warm process finds its kinks without SymPy."""
    if basis.kind != "functions" or "edges" in vars(basis):
        return np.ascontiguousarray(basis.edges, dtype=np.float64)
    key = {"functions": list(basis.function_texts), "T": float(basis.T), **_versions()}
    stem = record_stem("kinks", key)
    record = read_record(stem)
    if isinstance(record, dict) and record.get("key") == key:
        try:
            edges = np.array(record["edges"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            edges = None
        if edges is not None and edges.ndim == 1 and edges.size >= 2 \
                and edges[0] == 0.0 and edges[-1] == basis.T and np.all(np.diff(edges) > 0):
            vars(basis)["edges"] = edges
            return edges
    edges = np.ascontiguousarray(basis.edges, dtype=np.float64)
    write_record(stem, {"key": key, "edges": edges.tolist()})
    return edges


@dataclass(frozen=True)
class Integrated:
    """The motions of a batch of configurations integrated with error control.

    Parameters
    ----------
    q : ndarray, shape (P, n)
        The postures ``q(T)``.
    y : ndarray, shape (P, r)
        The outputs ``k(q(T), x)``.
    dkdq : ndarray, shape (P, r, n)
        ``C = dk/dq`` at ``q(T)``.
    phi : ndarray, shape (P, n, n)
        The propagator of the linearised motion from 0 to T, ``dq(T)/dq(0)``.
    carried : ndarray, shape (P, n)
        The local error estimates carried back to ``t = 0`` (``sum |Phi(t_k)^-1| |l_k|``):
        the error of ``q(T)`` is at most ``|Phi| carried`` componentwise, to first order.
    steps : ndarray, shape (P,)
        The accepted steps.
    code : ndarray, shape (P,)
        0 reached T, 1 a value not finite, 2 the step size or the step count ran out.
    """

    q: Array
    y: Array
    dkdq: Array
    phi: Array
    carried: Array
    steps: NDArray[np.int64]
    code: NDArray[np.int64]

    @property
    def bound(self) -> Array:
        """The bound of the error of ``q(T)`` in the max norm, ``max |Phi| carried``, (P,)
        (infinity where the integration did not reach T)."""
        with np.errstate(invalid="ignore", over="ignore"):
            b = np.max(np.einsum("kij,kj->ki", np.abs(self.phi), self.carried), axis=1,
                       initial=0.0)
        return np.where((self.code == 0) & np.isfinite(b), b, np.inf)


@functools.cache
def _motion() -> Any:
    """The integrator's entry point: its one compiled signature (no matching of the
    arguments' types at each call), else the dispatcher."""
    kernel = integrator().dopri_motion
    return compiled(kernel) if getattr(kernel, "overloads", None) else kernel


def integrate(problem: Problem, C: Array, tol: float) -> Integrated:
    """Every row of ``C`` (P, s) integrated over ``[0, T]`` with the local error controlled
    to ``rtol = atol = tol`` per unit of time (see :mod:`endoik.kernels.dopri`).

    Parameters
    ----------
    problem : Problem
        The problem (its model, basis, ``q0`` and parameters; its RK4 grid is not read).
    C : ndarray, shape (P, s)
        The configurations.
    tol : float
        The integration's relative and absolute tolerance.

    Returns
    -------
    Integrated
        The motions' ends and their error bounds.

    Raises
    ------
    ModelError
        The problem has no basis.
    """
    basis = problem.basis
    if basis is None:
        raise ModelError("integrate: the problem has no basis (no motion to integrate)")
    n, r, m, b = problem.n, problem.r, problem.m, problem.b
    kind = _KIND_CODES[basis.kind]
    spec = np.array([kind, basis.order if kind != 5 else basis.size, basis.T])
    out = np.empty((C.shape[0], n + r + r * n + n + n * n + 2))
    part = verify_module(problem)
    kernel = _motion()
    args = (*entries(part),
            np.ascontiguousarray(C, dtype=np.float64),
            np.ascontiguousarray(problem.q0, dtype=np.float64),
            np.ascontiguousarray(problem.prm, dtype=np.float64), m, b, spec,
            _edges(basis), *_tableau(),
            np.array([tol, tol, float(basis.T)]), out)
    kernel(*args)
    o = n + r + r * n
    psi = out[:, o + n:o + n + n * n].reshape(-1, n, n)
    code = out[:, -1].astype(np.int64)
    phi = np.full_like(psi, np.nan)
    good = (code == 0) & np.all(np.isfinite(psi), axis=(1, 2))
    if np.any(good):
        phi[good] = np.linalg.inv(psi[good])
    return Integrated(q=out[:, :n], y=out[:, n:n + r], dkdq=out[:, n + r:o].reshape(-1, r, n),
                      phi=phi, carried=out[:, o:o + n].copy(),
                      steps=out[:, -2].astype(np.int64), code=code)
