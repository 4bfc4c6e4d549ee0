"""Any regressor with a Jacobian as the compensator g(x, u): the protocol and a system wrapper.

The MPC's ``compensator=`` (of :class:`~etmpc.MPC`, :meth:`~etmpc.MPC.solve`,
:meth:`~etmpc.MPC.predict`, and through the MPC the fixed compensator of
:class:`~etmpc.EventTriggeredMPC`) takes the LSSVR family (:class:`~etmpc.LSSVR`,
:class:`~etmpc.OnlineLSSVR`, :class:`~etmpc.FixedSizeLSSVR`), whose kernel expansion the Rust
core evaluates itself, or any other regressor that follows :class:`Compensator`: a Gaussian
process, a network, a physics-informed fit. The core calls such an object's methods with float64
arrays (under the GIL) and checks every output's shape and finiteness; with ``hessian`` the QPs
carry g's curvature and the SQP converges as fast as on the native path (the same plan and
iteration count for a wrapper that delegates to an LSSVR); without it they carry f's only and
the SQP converges linearly (more iterations, the same plan).

:func:`compensated` is the older route, f̂ = f + g as a Python system; it never asks for g's
Hessian (a FixedSizeLSSVR fit wrapped this way ran 100 SQP iterations without converging where the
native path took 6–11). Prefer ``compensator=obj``.

Examples
--------
A user model with an analytic Jacobian and Hessian (a drag on the velocity):

>>> import numpy as np, etmpc
>>> class Drag:
...     def predict(self, Z):
...         v = np.asarray(Z)[:, 1]
...         return np.column_stack([np.zeros_like(v), -0.01 * v * np.abs(v)])
...     def jacobian(self, z):
...         return np.array([[0.0, 0.0, 0.0], [0.0, -0.02 * abs(z[1]), 0.0]])
...     def hessian(self, z, y):
...         H = np.zeros((3, 3))
...         H[1, 1] = -0.02 * np.sign(z[1]) * y[1]
...         return H
>>> base = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [[0.005], [0.1]])
>>> mpc = etmpc.MPC(base, horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1],
...                 compensator=Drag())
>>> mpc.solve([1.0, 0.0], reference=[0.0, 0.0]).success
True
"""

from __future__ import annotations

import warnings
import weakref
from typing import Protocol, runtime_checkable

import numpy as np

from ._warn import user_stacklevel
from .errors import EtmpcWarning, InvalidArgumentError

__all__ = ["Compensator", "CompensatedSystem", "compensated", "check_protocol", "check_learner", "predict_one"]


REQUIRED = ("predict", "jacobian")
"""The methods every compensator has."""
OPTIONAL = ("predict_batch", "jacobian_batch", "hessian", "hessian_batch")
"""The methods the MPC uses where a compensator has them."""
LEARNER = ("update", "extend", "clear")
"""What a compensator learned in the loop (``EventTriggeredMPC(learner=...)``) has besides
:data:`REQUIRED`: ``update(z, d)`` one transition, ``extend(Z, D)`` several (the pre-training),
``clear()`` back to no data, and the attribute ``n_samples_`` (0 while it has no data, when the
controller predicts with the nominal model)."""


@runtime_checkable
class Compensator(Protocol):
    """What a compensator g over z = (x, u) ∈ R^(n+m) with n outputs provides.

    The MPC calls the methods positionally with float64 numpy arrays and converts what they
    return with ``numpy.asarray``; a wrong shape raises :class:`~etmpc.InvalidArgumentError`
    naming the method and the shape expected, NaN or infinite values a
    :class:`~etmpc.NumericalError` (or, at a trial point of the line search, a shorter step), and
    an exception raised by the method propagates as it was (with a note naming the method).

    Required:

    * ``predict(Z)``: Z of shape (k, n + m) → (k, n), g at each row. The MPC gives it all N stages
      at once (k = N) and, for a rollout, one row at a time.
    * ``jacobian(z)``: z of shape (n + m,) → (n, n + m), ∂g/∂z (∂g/∂x in the first n columns).

    Optional (looked up by name):

    * ``predict_batch(Z)``: (N, n + m) → (N, n), used instead of ``predict`` for a whole horizon.
    * ``jacobian_batch(Z)``: (N, n + m) → (N, n, n + m), all stages' Jacobians in one call.
    * ``hessian(z, y)``: z (n + m,), weights y (n,) → (n + m, n + m), Σᵣ yᵣ ∇²gᵣ(z); and
      ``hessian_batch(Z, Y)``: (N, n + m), (N, n) → (N, n + m, n + m). With either, the QPs carry
      g's curvature (exact Newton steps); without, f's only (linear convergence).
    * ``lipschitz_bound()`` for :class:`~etmpc.Constants`, ``eps`` (an error bound) for your
      trigger's ``bound``: read by your own code, not by the MPC.

    For one output (n = 1) the 1-D forms (k,) and (n + m,) are accepted too. The
    LSSVR family follows the protocol (``LSSVR`` with ``hessian`` as well) but goes to the native
    path instead.
    """

    def predict(self, Z) -> np.ndarray:
        """g at each row of Z, shape (k, n)."""
        ...

    def jacobian(self, z) -> np.ndarray:
        """∂g/∂z at one point, shape (n, n + m)."""
        ...


def missing_methods(obj) -> list[str]:
    """The required methods of :class:`Compensator` that ``obj`` lacks (or has but cannot call)."""
    return [name for name in REQUIRED if not callable(getattr(obj, name, None))]


def check_protocol(obj) -> None:
    """Raises :class:`~etmpc.InvalidArgumentError` naming what ``obj`` lacks of :class:`Compensator`."""
    missing = missing_methods(obj)
    if missing:
        raise InvalidArgumentError(
            f"compensator: must be an etmpc.LSSVR, OnlineLSSVR, FixedSizeLSSVR or an object with predict(Z) and "
            f"jacobian(z) (etmpc.compensator.Compensator); {type(obj).__name__} has no {' or '.join(missing)}"
        )


def check_learner(obj) -> None:
    """Raises :class:`~etmpc.InvalidArgumentError` naming what ``obj`` lacks of a learner: the
    :class:`Compensator` methods, :data:`LEARNER` and ``n_samples_``."""
    missing = missing_methods(obj) + [name for name in LEARNER if not callable(getattr(obj, name, None))]
    if not hasattr(obj, "n_samples_"):
        missing.append("n_samples_")
    if missing:
        raise InvalidArgumentError(
            f"learner: must be an etmpc.OnlineLSSVR, FixedSizeLSSVR or an object with predict(Z), jacobian(z), "
            f"update(z, d), extend(Z, D), clear() and n_samples_; {type(obj).__name__} has no {', '.join(missing)}"
        )


JACOBIAN_CHECK_TOLERANCE = 1e-2
"""A compensator object's ``jacobian`` that differs from central differences of its ``predict``
by more than this, relative to the larger of the two, warns at its first solve: a wrong
Jacobian (a sign, a scale such as a Gaussian process's ``normalize_y``) makes the SQP converge
to a wrong plan or stop at max_iter without another sign. Differences with a step of 1e-6
(relative) are accurate to ~1e-8 on smooth models; the margin leaves room for stiff ones."""

_JACOBIANS_CHECKED: weakref.WeakSet = weakref.WeakSet()


def check_jacobian_once(g, z) -> None:
    """Warns (:class:`~etmpc.errors.EtmpcWarning`) where a compensator object's Jacobian at z
    does not match central differences of its predictions, once per object (and not while it
    has no data: it then predicts zeros). Its own errors are left to the solve to report."""
    try:
        if g in _JACOBIANS_CHECKED or getattr(g, "n_samples_", 1) == 0:
            return
        _JACOBIANS_CHECKED.add(g)
    except TypeError:  # not weak-referenceable or not hashable: not checked
        return
    z = np.asarray(z, dtype=float).reshape(-1)
    d = z.size
    steps = 1e-6 * np.maximum(1.0, np.abs(z))
    try:
        J = np.asarray(g.jacobian(z), dtype=float)
        G = np.asarray(g.predict(np.concatenate([z + np.diag(steps), z - np.diag(steps)])), dtype=float)
        differences = ((G[:d] - G[d:]).reshape(d, -1) / (2 * steps)[:, None]).T
    except Exception:
        return
    if differences.shape != J.shape or not (np.all(np.isfinite(J)) and np.all(np.isfinite(differences))):
        return
    # the floor: entries below 1e-6 are within the differences' rounding of a g of order 1
    scale = max(float(np.abs(differences).max()), float(np.abs(J).max()), 1e-6)
    error = float(np.abs(J - differences).max()) / scale
    if error > JACOBIAN_CHECK_TOLERANCE:
        warnings.warn(
            f"compensator: {type(g).__name__}.jacobian(z) differs from central differences of its predict by "
            f"{error:.3g} (relative to the larger) at z = {np.round(z, 6).tolist()}; a wrong Jacobian makes the "
            "SQP converge to a wrong plan or stop at max_iter (a sign, or a scale such as a GaussianProcessRegressor's "
            "normalize_y=True)",
            EtmpcWarning,
            stacklevel=user_stacklevel(),
        )


def predict_one(g, z) -> np.ndarray:
    """g at one point z, shape (n,): ``g.predict_one`` where it has one (the LSSVR family's
    low-latency path), else ``g.predict`` on one row; neither raises
    :class:`~etmpc.InvalidArgumentError`."""
    one = getattr(g, "predict_one", None)
    if callable(one):
        return np.asarray(one(z), dtype=float).reshape(-1)
    if not callable(getattr(g, "predict", None)):
        check_protocol(g)
    return np.asarray(g.predict(np.asarray(z, dtype=float)[None, :]), dtype=float).reshape(-1)


class CompensatedSystem:
    """The prediction model f̂(x, u) = f(x, u) + g(x, u) as a Python system.

    ``MPC(system, compensator=g)`` is the faster route (g's Hessian is used where it has one);
    this one stays for code that needs f + g as one system (e.g. a plant model for
    :func:`~etmpc.simulate`).

    Parameters
    ----------
    system : etmpc system
        f, with ``f``, ``jacobians``, ``nx`` and ``nu``.
    compensator : Compensator
        g.

    Raises
    ------
    InvalidArgumentError
        ``compensator`` lacks ``predict`` or ``jacobian``, or ``system`` lacks ``nx``/``nu``.
    """

    is_affine = False
    """Never affine (g is not assumed to be)."""

    def __init__(self, system, compensator):
        check_protocol(compensator)
        try:
            self.nx, self.nu = int(system.nx), int(system.nu)
        except (AttributeError, TypeError, ValueError):
            raise InvalidArgumentError("system: must have integer nx and nu") from None
        self.system = system
        """f, as given."""
        self.compensator = compensator
        """g, as given."""

    def _g(self, Z: np.ndarray) -> np.ndarray:
        g = self.compensator
        fn = getattr(g, "predict_batch", None) if Z.shape[0] > 1 else None
        out = np.asarray((fn or g.predict)(Z), dtype=float)
        if out.size != Z.shape[0] * self.nx:
            raise InvalidArgumentError(
                f"compensator: predict returned shape {out.shape} for {Z.shape[0]} points; expected "
                f"({Z.shape[0]}, {self.nx})"
            )
        return out.reshape(Z.shape[0], self.nx)

    def _jac(self, z: np.ndarray) -> np.ndarray:
        J = np.asarray(self.compensator.jacobian(z), dtype=float)
        if J.shape != (self.nx, self.nx + self.nu):
            raise InvalidArgumentError(
                f"compensator: jacobian returned shape {J.shape}; expected ({self.nx}, {self.nx + self.nu})"
            )
        return J

    def f(self, x, u) -> np.ndarray:
        """f(x, u) + g(x, u), shape (n,)."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        z = np.concatenate([x, u])[None, :]
        return np.asarray(self.system.f(x, u), dtype=float).reshape(-1) + self._g(z)[0]

    def jacobians(self, x, u) -> tuple[np.ndarray, np.ndarray]:
        """(∂f̂/∂x (n, n), ∂f̂/∂u (n, m))."""
        x, u = np.asarray(x, dtype=float), np.asarray(u, dtype=float)
        A, B = self.system.jacobians(x, u)
        J = self._jac(np.concatenate([x, u]))
        return np.asarray(A, dtype=float) + J[:, : self.nx], np.asarray(B, dtype=float) + J[:, self.nx :]

    def f_batch(self, X, U) -> np.ndarray:
        """f̂ at every stage, shape (N, n), with one call of g over the horizon."""
        X, U = np.asarray(X, dtype=float), np.asarray(U, dtype=float)
        fb = getattr(self.system, "f_batch", None)
        F = np.asarray(fb(X, U), dtype=float) if callable(fb) else np.array([self.system.f(x, u) for x, u in zip(X, U)])
        return F.reshape(X.shape[0], self.nx) + self._g(np.hstack([X, U]))


def compensated(system, compensator) -> CompensatedSystem:
    """f + g for any compensator that follows :class:`Compensator` (see :class:`CompensatedSystem`).

    Parameters
    ----------
    system : etmpc system
        The nominal model f.
    compensator : Compensator
        The learned g.

    Returns
    -------
    CompensatedSystem
        A Python system for :class:`~etmpc.MPC`.
    """
    return CompensatedSystem(system, compensator)
