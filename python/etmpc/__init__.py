"""etmpc: learning-aided event-triggered model predictive control.

The compensator g of x⁺ = f(x, u) + d(x, u): :class:`LSSVR` (batch) and :class:`OnlineLSSVR`
(sliding window), both computed by the Rust core.
"""

from . import errors
from ._core import __version__
from .errors import (
    EtmpcError,
    InvalidArgumentError,
    InvalidTypeError,
    ModelFormatError,
    NotFittedError,
    NumericalError,
)
from .lssvr import LSSVR, OnlineLSSVR

__all__ = [
    "__version__",
    "LSSVR",
    "OnlineLSSVR",
    "errors",
    "EtmpcError",
    "InvalidArgumentError",
    "InvalidTypeError",
    "ModelFormatError",
    "NotFittedError",
    "NumericalError",
]
