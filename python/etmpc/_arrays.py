"""Input conversion shared by the Python layer: float64, C order, named errors."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidArgumentError, InvalidTypeError


def to_float(name: str, value) -> np.ndarray:
    """`value` as a float64 array, or an error naming the argument."""
    if hasattr(value, "toarray") and hasattr(value, "nnz"):
        raise InvalidTypeError(f"{name}: sparse input is not supported; convert it with .toarray()")
    try:
        arr = np.asarray(value)
        if np.iscomplexobj(arr):
            raise InvalidTypeError(f"{name}: Complex data not supported")
        return arr.astype(np.float64, copy=False)
    except TypeError as exc:
        raise InvalidTypeError(f"{name}: cannot be converted to a float array ({exc})") from None
    except (ValueError, OverflowError) as exc:
        raise InvalidArgumentError(f"{name}: cannot be converted to a float array ({exc})") from None


def real_vector(name: str, value) -> np.ndarray:
    """A flat float vector; booleans and non-numbers are refused with an error naming ``name``."""
    arr = np.asarray(value)
    if arr.dtype == bool:
        raise InvalidArgumentError(f"{name}: must be numbers, got booleans")
    if arr.dtype.kind in "US":  # numpy would parse "2" as 2.0
        raise InvalidArgumentError(f"{name}: must be numbers, got strings {value!r}")
    return to_float(name, arr).reshape(-1)


def finite_vector(name: str, value, n: int, what: str = "entries") -> np.ndarray:
    """A flat float vector of ``n`` finite entries (:func:`real_vector`), refusing a wrong shape
    by its shape and a NaN or infinite entry by its index."""
    arr = real_vector(name, value)
    if arr.shape != (n,):
        raise InvalidArgumentError(f"{name}: needs {n} finite {what}, got shape {np.shape(value)}")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        i = int(bad[0])
        raise InvalidArgumentError(f"{name}: needs {n} finite {what}, entry {i} is {arr[i]}")
    return arr


def object_array(values) -> np.ndarray:
    """A 1-D object array of ``values`` as they are (np.array would unpack sequences among them)."""
    out = np.empty(len(values), dtype=object)
    out[:] = values
    return out


def as_float_array(name: str, value, ndim: int, what: str) -> np.ndarray:
    """`value` as a C-contiguous float64 array of exactly `ndim` dimensions."""
    arr = to_float(name, value)
    if arr.ndim != ndim:
        raise InvalidArgumentError(
            f"{name}: expected a {ndim}-D array {what}, got shape {arr.shape}. Reshape your data, "
            "e.g. with x.reshape(-1, 1) for one feature or x.reshape(1, -1) for one sample"
        )
    return np.ascontiguousarray(arr)


def check_finite(name: str, arr: np.ndarray) -> None:
    """Refuses NaN and infinite entries of a 2-D array, naming the first one's row and column
    (in the core's words)."""
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        row, col = (int(i) for i in bad[0])
        v = float(arr[row, col])
        text = "NaN" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        raise InvalidArgumentError(f"{name}: contains a non-finite value ({text}) at row {row}, column {col}")


def as_matrix(name: str, value) -> np.ndarray:
    """A 2-D (n_samples, n_features) array."""
    arr = as_float_array(name, value, 2, "(n_samples, n_features)")
    for axis, what in ((0, "sample"), (1, "feature")):
        if arr.shape[axis] == 0:
            raise InvalidArgumentError(
                f"{name}: found array with 0 {what}(s) (shape={arr.shape}) while a minimum of 1 is required."
            )
    return arr


def as_point(name: str, value, n_features: int | None = None) -> np.ndarray:
    """A 1-D point; a (1, d) row is accepted too."""
    arr = to_float(name, value)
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
    arr = to_float(name, value)
    single = arr.ndim == 1
    if single:
        arr = arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise InvalidArgumentError(f"{name}: expected shape (n_samples,) or (n_samples, n_outputs), got {arr.shape}")
    if arr.shape[0] != n_samples:
        raise InvalidArgumentError(f"{name}: has {arr.shape[0]} samples but X has {n_samples}: one target per sample")
    return np.ascontiguousarray(arr), single


def check_count(name: str, value, least: int = 1) -> None:
    """An integer ≥ ``least`` (a bool, a float or a string is refused); errors name it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise InvalidArgumentError(f"{name}: must be an integer >= {least}, got {value!r}")


def float_list(name: str, v) -> list[float]:
    """v flattened to a list of floats; errors name it."""
    try:
        arr = np.asarray(v, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise InvalidArgumentError(f"{name}: cannot be converted to floats ({exc})") from None
    return arr.tolist()


def square_matrix(name: str, M) -> np.ndarray:
    """A finite square matrix (a scalar is 1 × 1); errors name it."""
    M = np.atleast_2d(np.asarray(M, dtype=np.float64))
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise InvalidArgumentError(f"{name}: must be a square matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        raise InvalidArgumentError(f"{name}: contains NaN or infinite values")
    return M


def check_box(lo_name: str, lo, hi_name: str, hi, finite: bool = False) -> None:
    """Bounds of equal length, not NaN, lo ≤ hi (and finite where asked); errors name the bound."""
    if len(lo) != len(hi):
        raise InvalidArgumentError(f"{hi_name}: has {len(hi)} entries but {lo_name} has {len(lo)}")
    for i, (a, b) in enumerate(zip(lo, hi)):
        if math.isnan(a) or math.isnan(b):
            raise InvalidArgumentError(f"{lo_name if math.isnan(a) else hi_name}: entry {i} is NaN")
        if a > b:
            raise InvalidArgumentError(f"{lo_name}: entry {i} is {a}, above {hi_name}[{i}] = {b}")
        if finite and not (math.isfinite(a) and math.isfinite(b)):
            raise InvalidArgumentError(f"{lo_name}: entry {i} is infinite; sampling needs a bounded box")
