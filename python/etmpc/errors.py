"""Exceptions raised by etmpc.

Bad input raises a :class:`ValueError` subclass whose message starts with the name of the
argument at fault; a numerical failure on valid input raises a :class:`RuntimeError` subclass.
A size that cannot fit in memory (a kernel matrix, a window) raises :class:`MemoryError` naming
the argument, before anything is allocated. An exception raised inside your own system's methods
reaches you unchanged (with a note naming the method). A solve that ends without a plan meeting
its constraints is not an exception: it returns a :class:`~etmpc.Solution` with
``success=False`` (or raises :class:`~etmpc.SolveError` with ``raise_on_failure=True``).

Examples
--------
>>> import etmpc
>>> try:
...     etmpc.LSSVR(gamma=-1).fit([[0.0], [1.0]], [0.0, 1.0])
... except ValueError as exc:
...     print(type(exc).__name__, exc)
InvalidArgumentError gamma: must be a finite number > 0, got -1
>>> issubclass(etmpc.NotFittedError, AttributeError), issubclass(etmpc.SolveError, RuntimeError)
(True, True)
"""

from __future__ import annotations


class EtmpcError(Exception):
    """Base class of every error raised by etmpc (catch it to catch them all)."""


class InvalidArgumentError(EtmpcError, ValueError):
    """An argument has the wrong shape, sign or value (NaN, inf, mismatched lengths, ...).

    The message starts with the argument's name, e.g. ``"gamma: must be a finite number > 0"``.
    """


class InvalidTypeError(InvalidArgumentError, TypeError):
    """An argument is of a kind that cannot be used at all (sparse, complex, non-numeric).

    Also a :class:`TypeError`.
    """


class NoEquilibriumError(InvalidArgumentError):
    """No input in the box holds the model at the reference (from
    :func:`~etmpc.equilibrium_input`); the message starts with ``reference:``.

    Attributes
    ----------
    closest_input : numpy.ndarray, shape (m,)
        The input that comes closest (least ‖f̂(r*, u) − r*‖), e.g. to pass as a fixed ``u_ref``.
    residual : float
        ‖f̂(r*, u) − r*‖ at that input.
    """

    def __init__(self, message: str, closest_input, residual: float):
        super().__init__(message)
        self.closest_input = closest_input
        self.residual = residual

    def __reduce__(self):
        # rebuilt from all three (the default passes only the message): a worker process's error
        # reaches its caller whole
        return type(self), (str(self), self.closest_input, self.residual)


class NotFittedError(EtmpcError, ValueError, AttributeError):
    """A model was used before it was fitted (or before its first update).

    Also a :class:`ValueError` and an :class:`AttributeError` (scikit-learn's own class is not
    used, so that ``import etmpc`` does not import scikit-learn).
    """


class ModelFormatError(EtmpcError, ValueError):
    """A file or document is not a model saved by etmpc (:meth:`etmpc.LSSVR.load`)."""


class NumericalError(EtmpcError, RuntimeError):
    """The linear algebra failed although the input was valid (e.g. a Cholesky factorisation of a
    kernel matrix that is not numerically positive definite)."""


class ReentrantSolveError(EtmpcError, RuntimeError):
    """:meth:`etmpc.MPC.solve` was called from inside a solve of the same MPC (e.g. from a
    Python system's method): that solve holds the MPC's solver until it ends. Use a second
    :class:`~etmpc.MPC` for nested solves. (Only the calling thread is recognised: a system
    method that starts a solve of the same MPC on another thread and waits for it waits
    forever.)"""


class ConcurrentUseError(EtmpcError, RuntimeError):
    """An :class:`~etmpc.EventTriggeredMPC` was called from a second thread while another thread
    was inside one of its methods or ran :func:`~etmpc.simulation.simulate` with it: a run is one sequence
    of reset/step calls, so interleaving two would mix their states. Give each thread its own
    controller."""


class EtmpcWarning(UserWarning):
    """Base class of etmpc's own warnings (filter it to silence or raise them all)."""


class CalibrationWarning(EtmpcWarning):
    """:func:`~etmpc.calibrate_kappa` could not meet its target to ±20 %: the message gives the
    closest count, the counts on both sides of the jump and what changed between them (the
    rules that fired, a quiet region that turned void), or that the count is not monotone in κ."""


class AssumptionWarning(EtmpcWarning):
    """An assumption of the analysis failed at run time in :class:`~etmpc.EventTriggeredMPC`
    (once per run and assumption): the state left the box the constants were computed over,
    the plant's one-step error exceeded the bound the trigger assumes (γ or ε), or the cost
    decrease Theorem 1 promises while the rules hold did not happen (a stale plan: (1 − σ) α
    Σ‖x − r*‖^w since the solve passed the plan's cost). The message names
    the assumption, the step and the numbers; the triggers' guarantees do not hold from there on."""


__all__ = [
    "EtmpcError",
    "EtmpcWarning",
    "CalibrationWarning",
    "AssumptionWarning",
    "InvalidArgumentError",
    "InvalidTypeError",
    "NoEquilibriumError",
    "NotFittedError",
    "ModelFormatError",
    "NumericalError",
    "ReentrantSolveError",
    "ConcurrentUseError",
]
