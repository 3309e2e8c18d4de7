"""Input checks at the Python boundary: every error names the argument and what it expects."""

from __future__ import annotations

from typing import Any

import numpy as np


def as_float_array(value: Any, name: str) -> np.ndarray:
    """`value` as a float64 array; TypeError if it is not real numbers (complex values,
    strings and ragged nests are refused rather than cast)."""
    try:
        arr = np.asarray(value)
        if arr.dtype.kind in "cUS":
            raise TypeError(f"dtype {arr.dtype} is not real")
        arr = arr.astype(np.float64, copy=False)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name}: expected an array of real numbers ({exc})") from None
    return arr


def finite(arr: np.ndarray, name: str) -> np.ndarray:
    """`arr` unchanged; ValueError if it has NaN or infinite entries."""
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: values must be finite (no NaN or inf)")
    return arr


def batch(value: Any, name: str, width: int) -> tuple[np.ndarray, bool]:
    """`value` as a C-contiguous `(K, width)` float array, and whether it was one vector."""
    arr = finite(as_float_array(value, name), name)
    if arr.ndim == 1 and arr.shape[0] == width:
        return np.ascontiguousarray(arr[None, :]), True
    if arr.ndim == 2 and arr.shape[1] == width:
        return np.ascontiguousarray(arr), False
    raise ValueError(f"{name}: expected shape ({width},) or (K, {width}), got {arr.shape}")


def vector(value: Any, name: str, length: int) -> np.ndarray:
    """`value` as a finite float vector of exactly `length` entries."""
    arr = finite(as_float_array(value, name), name)
    if arr.shape != (length,):
        raise ValueError(f"{name}: expected shape ({length},), got {arr.shape}")
    return arr


def choice(value: Any, name: str, allowed: tuple[str, ...] | list[str]) -> str:
    """`value` if it is one of `allowed`; ValueError naming the field and the allowed values."""
    if not isinstance(value, str) or value not in allowed:
        raise ValueError(f"{name}: unknown value {value!r}; allowed: {', '.join(allowed)}")
    return value
