"""Input checks shared by the public functions; each raises an endoik error naming the parameter."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError, InvalidTypeError, NonFiniteError, ShapeError


def vector(name: str, value: Any, size: int | None = None) -> NDArray[np.float64]:
    """A finite float vector, optionally of a given size."""
    if value is None or isinstance(value, (str, bytes)):
        raise InvalidTypeError(name, value, "a sequence of real numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "a sequence of real numbers") from exc
    if arr.ndim == 0 and size == 1:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ShapeError(name, value, f"a 1-D array of length {size}" if size is not None
                         else "a 1-D array")
    if size is not None and arr.shape[0] != size:
        raise ShapeError(name, value, f"length {size}, not {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, value, "finite numbers (no NaN or infinity)")
    return np.ascontiguousarray(arr)


def times(name: str, value: Any) -> NDArray[np.float64]:
    """Finite times as a flat float array (a scalar is one time)."""
    if isinstance(value, (str, bytes)):
        raise InvalidTypeError(name, value, "real times")
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=np.float64)).ravel()
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "real times") from exc
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, value, "finite times (no NaN or infinity)")
    return arr


def matrix(name: str, value: Any, shape: tuple[int, int]) -> NDArray[np.float64]:
    """A finite float matrix of a given shape."""
    if isinstance(value, (str, bytes)):
        raise InvalidTypeError(name, value, "a matrix of real numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "a matrix of real numbers") from exc
    if arr.shape != shape:
        raise ShapeError(name, value, f"shape {shape}, not {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise NonFiniteError(name, value, "finite numbers (no NaN or infinity)")
    return np.ascontiguousarray(arr)


def spd(name: str, value: Any, size: int) -> NDArray[np.float64]:
    """A symmetric positive definite matrix (a scalar means that multiple of the identity)."""
    if np.isscalar(value) or value is None:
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
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(name, value, "a real number")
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
    if value is None or isinstance(value, (str, bytes, bool, np.bool_)):
        raise InvalidTypeError(name, value, "an array of real numbers")
    if isinstance(value, np.ma.MaskedArray):
        raise InvalidTypeError(name, value, "a plain array of real numbers (not a masked "
                                            "array: fill or drop the masked entries first)")
    try:
        raw = np.asarray(value) if not isinstance(value, np.ndarray) else value
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "a rectangular array of real numbers") from exc
    if raw.dtype.kind not in "iuf" and raw.dtype != object:
        raise InvalidTypeError(name, value, f"an array of real numbers, not dtype {raw.dtype}")
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidTypeError(name, value, "an array of real numbers") from exc
    return arr
