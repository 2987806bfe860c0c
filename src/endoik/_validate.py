"""Input checks shared by the public functions; each raises an endoik error naming the parameter.

Numbers are taken strictly: a string (``"2"``), a bool, a complex number or a masked array is
refused, never converted, so that every entry point (the Python API, problem files, sweeps)
accepts the same values. The size limits (:data:`MAX_DIM`, :data:`MAX_STEPS`,
:data:`MAX_BASIS`, :func:`memory_budget`) bound the work one request can ask for.
"""

from __future__ import annotations

import math
import numbers
import os
from functools import cache
from typing import Any

import numpy as np
from numpy.typing import NDArray

from endoik.errors import InvalidInputError, InvalidTypeError, NonFiniteError, ShapeError

#: Most symbols in each of q, u, x and most task coordinates r of one model.
MAX_DIM = 64
#: Most RK4 steps of a problem.
MAX_STEPS = 10_000_000
#: Most basis functions per control.
MAX_BASIS = 2001
#: Most rows of one sweep.
MAX_ROWS = 10_000_000
#: Most samples of one numeric estimate (omega, delta, lambda*).
MAX_SAMPLES = 1_000_000
#: Most constraints of one problem (each adds a term to every iteration).
MAX_CONSTRAINTS = 100
#: Largest magnitude of a region's size (``eps``, ``eta``, a ball's radius): its square
#: stays finite.
MAX_MAGNITUDE = 1e150


def real_array(name: str, value: Any, what: str) -> NDArray[np.float64]:
    """``value`` as a float64 array if it holds real numbers only (no text, bools, complex
    numbers or masks); the conversion NumPy would do silently is refused instead."""
    if value is None or isinstance(value, (str, bytes)):
        raise InvalidTypeError(name, value, what)
    if isinstance(value, np.ma.MaskedArray):
        raise InvalidTypeError(name, value, f"{what}, not a masked array (fill or drop the "
                               "masked entries first)")
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, what) from exc
    if isinstance(value, (list, tuple)) and raw.dtype.kind in "iuf":
        # NumPy turns [True, 2] into [1, 2] and drops masks: look at the items themselves
        stack: list[Any] = [value]
        while stack:
            item = stack.pop()
            if isinstance(item, (list, tuple)):
                stack.extend(item)
            elif isinstance(item, (bool, np.bool_)):
                raise InvalidTypeError(name, value, f"{what}, not booleans")
            elif isinstance(item, np.ma.MaskedArray):
                raise InvalidTypeError(name, value, f"{what}, not a masked array (fill or "
                                       "drop the masked entries first)")
    kind = raw.dtype.kind
    if kind in "US":
        raise InvalidTypeError(name, value, f"{what}, not text")
    if kind == "b":
        raise InvalidTypeError(name, value, f"{what}, not booleans")
    if kind == "c":
        raise InvalidTypeError(name, value, f"{what}, not complex numbers")
    if kind == "O":
        for item in raw.ravel():
            if isinstance(item, (bool, np.bool_, str, bytes)) or not isinstance(
                    item, numbers.Real):
                raise InvalidTypeError(name, value, f"{what}, got an entry {item!r}")
    elif kind not in "iuf":
        raise InvalidTypeError(name, value, what)
    try:
        return np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise InvalidTypeError(name, value, what) from exc


def vector(name: str, value: Any, size: int | None = None) -> NDArray[np.float64]:
    """A finite float vector, optionally of a given size."""
    arr = real_array(name, value, "a sequence of real numbers")
    if arr.ndim == 0 and size == 1:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ShapeError(name, value, f"a 1-D array of length {size}" if size is not None
                         else "a 1-D array")
    if size is not None and arr.shape[0] != size:
        raise ShapeError(name, value, f"length {size}, not {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, value, "finite numbers (no NaN or infinity)")
    return own(arr)


def own(arr: NDArray[np.float64]) -> NDArray[np.float64]:
    """``arr`` as a C-contiguous, writable array (copied only when it is not): the compiled
    kernels are specialised on exactly that type, so a read-only or strided view would make
    Numba compile them again."""
    return arr if owned(arr) else np.array(arr, order="C")


def owned(arr: NDArray[Any]) -> bool:
    """Whether ``arr`` is C-contiguous, aligned and writable (what :func:`own` returns as it
    is): the one array type the kernels are compiled for."""
    return bool(arr.flags.carray)


def times(name: str, value: Any) -> NDArray[np.float64]:
    """Finite times as a flat float array (a scalar is one time)."""
    arr = np.atleast_1d(real_array(name, value, "real times")).ravel()
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, value, "finite times (no NaN or infinity)")
    return arr


def matrix(name: str, value: Any, shape: tuple[int, int]) -> NDArray[np.float64]:
    """A finite float matrix of a given shape."""
    arr = real_array(name, value, "a matrix of real numbers")
    if arr.shape != shape:
        raise ShapeError(name, value, f"shape {shape}, not {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, value, "finite numbers (no NaN or infinity)")
    return own(arr)


def spd(name: str, value: Any, size: int) -> NDArray[np.float64]:
    """A symmetric positive definite matrix (a scalar means that multiple of the identity)."""
    if np.isscalar(value) or value is None or isinstance(value, bool):
        arr = float(real(name, value)) * np.eye(size)
    else:
        arr = matrix(name, value, (size, size))
    if not np.allclose(arr, arr.T, rtol=1e-12, atol=1e-12):
        raise InvalidInputError(name, value, "a symmetric matrix")
    if size and np.linalg.eigvalsh(arr).min() <= 0:
        raise InvalidInputError(name, value, "a positive definite matrix")
    return arr


def real(name: str, value: Any, *, low: float | None = None, high: float | None = None,
         low_open: bool = False, high_open: bool = False) -> float:
    """A finite real number in an interval; the message states the interval."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                      np.floating)):
        raise InvalidTypeError(name, value, "a real number")
    if isinstance(value, int) and value.bit_length() > 1024:
        raise NonFiniteError(name, value, "a finite number")
    v = float(value)
    if not math.isfinite(v):
        raise NonFiniteError(name, value, "a finite number")
    lo = "(" if low_open else "["
    hi = ")" if high_open else "]"
    interval = f"{lo}{'-inf' if low is None else low}, {'inf' if high is None else high}{hi}"
    bad_low = low is not None and (v < low or (low_open and v == low))
    bad_high = high is not None and (v > high or (high_open and v == high))
    if bad_low or bad_high:
        raise InvalidInputError(name, value, f"a number in {interval}")
    return v


def integer(name: str, value: Any, *, low: int | None = None, high: int | None = None) -> int:
    """An integer in a closed interval."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InvalidTypeError(name, value, "an integer")
    v = int(value)
    if (low is not None and v < low) or (high is not None and v > high):
        top = high if high is not None else "inf"
        raise InvalidInputError(name, value, f"an integer in [{low}, {top}]")
    return v


def array(name: str, value: Any) -> NDArray[np.float64]:
    """A real float array of any shape: strings, bools, complex numbers and masked arrays are
    refused rather than converted (a mask or an imaginary part would be lost silently)."""
    return real_array(name, value, "an array of real numbers")


# --- sizes ----------------------------------------------------------------------------------------
@cache
def memory_budget() -> int:
    """Bytes one request may ask for: ``$ENDOIK_MEMORY_LIMIT`` (bytes) if set, else half of
    this machine's physical memory (4 GiB where it cannot be read)."""
    env = os.environ.get("ENDOIK_MEMORY_LIMIT")
    if env:
        try:
            value = float(env) if env.isascii() and "_" not in env else math.nan
        except ValueError:
            value = math.nan
        if not 1 <= value <= 2.0**63:
            raise InvalidInputError("ENDOIK_MEMORY_LIMIT", env, "a number of bytes in "
                                    "[1, 9.2e18] (the memory one request may ask for)")
        return int(value)
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")) // 2
    except (ValueError, OSError, AttributeError):
        return 4 << 30


def check_memory(names: str, nbytes: float, what: str) -> None:
    """Refuse a request whose arrays would take more than :func:`memory_budget` bytes,
    naming the parameters (``names``) that set its size."""
    budget = memory_budget()
    if nbytes > budget:
        raise InvalidInputError(names, f"{what} needing about {_bytes(nbytes)}",
                                f"a size that fits in memory (at most {_bytes(budget)}, half "
                                "of this machine's; set ENDOIK_MEMORY_LIMIT to change it)")


def _bytes(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if n < 1024 or unit == "TiB":
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} TiB"  # pragma: no cover


def problem_bytes(*, steps: int, b: int, n: int, m: int, p: int, r: int) -> float:
    """Bytes of a Problem's tables and of one solve: three tabulated bases (steps x b), the
    metric and its inverse (s x s), the sensitivity (n x m b) and the Jacobian (r x s)."""
    s = m * b + p
    return 8.0 * (3 * steps * b + 2 * s * s + 4 * n * (n + m * b) + 2 * r * s)


def check_problem_memory(*, steps: int, b: int, model: Any, names: str) -> None:
    """:func:`check_memory` for a Problem of ``model`` with ``steps`` RK4 steps and ``b``
    basis functions per control."""
    nbytes = problem_bytes(steps=steps, b=b, n=model.n, m=model.m, p=model.p, r=model.r)
    check_memory(names, nbytes, f"a problem of {steps} steps x {b} basis functions")


def model_size(model: Any) -> None:
    """Refuse a model larger than :data:`MAX_DIM` in any dimension (its kernels would take
    many minutes to generate and compile)."""
    from endoik.errors import ModelError

    for label, value in (("n (posture, q)", model.n), ("m (controls, u)", model.m),
                         ("p (arm joints, x)", model.p), ("r (task coordinates, k)", model.r)):
        if value > MAX_DIM:
            raise ModelError(f"model {model.name!r}: {label} = {value}; at most {MAX_DIM} "
                             "(the generated kernels grow with n^2 + r (n + p) entries)")


def assumed(symbol: Any, value: float) -> None:
    """Refuse a parameter value that contradicts its SymPy symbol's assumptions (a symbol
    declared ``positive=True``, such as a link length, takes a positive value), so that
    ``with_params(l1=-1)`` is refused as the catalogue factory refuses ``l1=-1``."""
    from endoik.errors import ModelError

    if getattr(symbol, "is_positive", None) and not value > 0:
        raise ModelError(f"params[{symbol}]: expected a positive number (the symbol is declared "
                         f"positive), got {value!r}")
    if getattr(symbol, "is_nonnegative", None) and not value >= 0:
        raise ModelError(f"params[{symbol}]: expected a non-negative number (the symbol is "
                         f"declared nonnegative), got {value!r}")
