"""Input conversion shared by the Python layer: float64, C order, named errors."""

from __future__ import annotations

import numpy as np

from .errors import InvalidArgumentError


def as_float_array(name: str, value, ndim: int, what: str) -> np.ndarray:
    """`value` as a C-contiguous float64 array of exactly `ndim` dimensions."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name}: cannot be converted to a float array ({exc})") from None
    if arr.ndim != ndim:
        raise InvalidArgumentError(f"{name}: expected a {ndim}-D array {what}, got shape {arr.shape}")
    return np.ascontiguousarray(arr)


def as_matrix(name: str, value) -> np.ndarray:
    """A 2-D (n_samples, n_features) array."""
    arr = as_float_array(name, value, 2, "(n_samples, n_features)")
    return arr


def as_point(name: str, value, n_features: int | None = None) -> np.ndarray:
    """A 1-D point; a (1, d) row is accepted too."""
    arr = np.asarray(value, dtype=np.float64) if not isinstance(value, np.ndarray) else value
    if arr.ndim == 2 and arr.shape[0] == 1:
        arr = arr[0]
    arr = as_float_array(name, arr, 1, "(n_features,)")
    if n_features is not None and arr.shape[0] != n_features:
        raise InvalidArgumentError(f"{name}: expected {n_features} features, got {arr.shape[0]}")
    return arr


def as_targets(name: str, value, n_samples: int) -> tuple[np.ndarray, bool]:
    """Targets as a 2-D (n_samples, n_outputs) array, and whether they were given 1-D."""
    if value is None:
        raise InvalidArgumentError(f"{name}: requires y to be passed, but the target y is None")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name}: cannot be converted to a float array ({exc})") from None
    single = arr.ndim == 1
    if single:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise InvalidArgumentError(f"{name}: expected shape (n_samples,) or (n_samples, n_outputs), got {arr.shape}")
    if arr.shape[0] != n_samples:
        raise InvalidArgumentError(
            f"{name}: has {arr.shape[0]} samples but X has {n_samples}: one target per sample"
        )
    return np.ascontiguousarray(arr), single
