"""Any regressor with a Jacobian as the compensator g(x, u): the protocol and a system wrapper.

The MPC's ``compensator=`` takes the LSSVR family (:class:`~etmpc.LSSVR`,
:class:`~etmpc.OnlineLSSVR`, :class:`~etmpc.FixedSizeLSSVR`), whose kernel expansion the Rust
core evaluates itself. Any other regressor, a Gaussian process, a network, a physics-informed fit,
follows :class:`Compensator` and enters through :func:`compensated`: the prediction model
f̂ = f + g as a Python system, which the MPC solves like any Python system (one call per stage and
SQP iteration; ``predict_batch`` takes a whole horizon in one call). The SQP then uses the
system's curvature only (g's Hessian is not asked for yet): with a curved g it converges slowly
or not at all (a FixedSizeLSSVR fit wrapped this way ran 100 SQP iterations without converging
where the native path took 6–11), so prefer the native path for the LSSVR family.

Examples
--------
A user model with an analytic Jacobian:

>>> import numpy as np, etmpc
>>> from etmpc.compensator import compensated
>>> class Drag:
...     def predict(self, Z):
...         return -0.01 * np.asarray(Z)[:, 1:2] * np.array([[0.0, 1.0]])
...     def jacobian(self, z):
...         return np.array([[0.0, 0.0, 0.0], [0.0, -0.01, 0.0]])
>>> base = etmpc.LinearSystem([[1.0, 0.1], [0.0, 1.0]], [[0.005], [0.1]])
>>> mpc = etmpc.MPC(compensated(base, Drag()), horizon=10, Q=np.eye(2), R=[[0.1]], P=np.eye(2),
...                 u_min=[-1], u_max=[1])
>>> mpc.solve([1.0, 0.0], reference=[0.0, 0.0]).success
True
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from .errors import InvalidArgumentError

__all__ = ["Compensator", "CompensatedSystem", "compensated"]


@runtime_checkable
class Compensator(Protocol):
    """What a compensator g over z = (x, u) ∈ R^(n+m) with n outputs provides.

    Required: ``predict(Z)``, Z of shape (k, n + m) → (k, n), and ``jacobian(z)``, z of shape
    (n + m,) → (n, n + m). Optional: ``predict_batch`` ((N, n + m) → (N, n)) for a whole horizon in one
    call, and ``lipschitz_bound()`` for :class:`~etmpc.Constants`.
    """

    def predict(self, Z) -> np.ndarray:
        """g at each row of Z, shape (k, n)."""
        ...

    def jacobian(self, z) -> np.ndarray:
        """∂g/∂z at one point, shape (n, n + m)."""
        ...


class CompensatedSystem:
    """The prediction model f̂(x, u) = f(x, u) + g(x, u) as a Python system.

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
        missing = [name for name in ("predict", "jacobian") if not callable(getattr(compensator, name, None))]
        if missing:
            raise InvalidArgumentError(
                f"compensator: must provide predict(Z) and jacobian(z) (etmpc.compensator.Compensator); "
                f"missing {', '.join(missing)}"
            )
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
