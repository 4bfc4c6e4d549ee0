"""Exceptions raised by etmpc.

Bad input raises a :class:`ValueError` subclass whose message starts with the name of the
argument at fault; a numerical failure on valid input raises a :class:`RuntimeError` subclass.
"""

from __future__ import annotations


class EtmpcError(Exception):
    """Base class of every error raised by etmpc."""


class InvalidArgumentError(EtmpcError, ValueError):
    """An argument has the wrong shape, sign or value (NaN, inf, mismatched lengths, ...)."""


class InvalidTypeError(InvalidArgumentError, TypeError):
    """An argument is of a kind that cannot be used at all (sparse, complex, non-numeric)."""


class NotFittedError(EtmpcError, ValueError, AttributeError):
    """A model was used before it was fitted (or before its first update)."""


class ModelFormatError(EtmpcError, ValueError):
    """A file or document is not a model saved by etmpc."""


class NumericalError(EtmpcError, RuntimeError):
    """The linear algebra failed although the input was valid."""


__all__ = [
    "EtmpcError",
    "InvalidArgumentError",
    "InvalidTypeError",
    "NotFittedError",
    "ModelFormatError",
    "NumericalError",
]
