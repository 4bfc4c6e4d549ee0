"""Lipschitz constants and cost constants of the analysis, for any system.

Closed forms on a box (``quadratic_lipschitz``, ``running_cost_lipschitz``, ``cost_alpha_w``)
and estimates on samples (``sampled_state_lipschitz`` for f, ``sampled_lipschitz`` for the
compensator g, tight beside ``g.lipschitz_bound()``'s global bound). All are re-exported by
:mod:`etmpc.bounds`, where :class:`~etmpc.bounds.Constants` combines them.
"""

from __future__ import annotations

import math

import numpy as np

from . import _core
from ._arrays import check_box, float_list, square_matrix
from .errors import InvalidArgumentError

__all__ = [
    "quadratic_lipschitz",
    "running_cost_lipschitz",
    "cost_alpha_w",
    "sampled_state_lipschitz",
    "sampled_lipschitz",
]


def quadratic_lipschitz(P, x_min, x_max, reference) -> float:
    """The Lipschitz constant of V(x) = ‖x − r‖²_P over a box: max ‖2P(x − r)‖, at a vertex.

    L_V of Assumption 3 for the terminal cost (``Constants.compute`` calls it with P).

    Parameters
    ----------
    P : array_like, shape (n, n)
        The symmetric weight.
    x_min, x_max : array_like, shape (n,)
        The box; finite, n ≤ 24 (its 2ⁿ vertices are enumerated).
    reference : array_like, shape (n,)
        r.

    Returns
    -------
    float
        The constant (cost units per state unit).

    Examples
    --------
    >>> import numpy as np
    >>> from etmpc import bounds
    >>> bounds.quadratic_lipschitz(np.eye(2), [-1, -1], [1, 1], [0, 0])  # 2‖(1, 1)‖
    2.8284271247461903
    """
    P = np.ascontiguousarray(np.atleast_2d(np.asarray(P, dtype=np.float64)))
    lo, hi = float_list("x_min", x_min), float_list("x_max", x_max)
    return _core.quadratic_lipschitz(P, lo, hi, float_list("reference", reference))


def running_cost_lipschitz(Q, R, x_min, x_max, u_min, u_max, reference) -> float:
    """L_c of Assumption 2 for the running cost L(x, u) = ‖x − r‖²_Q + ‖u‖²_R over X × U.

    Parameters
    ----------
    Q : array_like, shape (n, n)
        The state weight.
    R : array_like, shape (m, m)
        The input weight.
    x_min, x_max : array_like, shape (n,)
        The state box (finite).
    u_min, u_max : array_like, shape (m,)
        The input box (finite).
    reference : array_like, shape (n,)
        r*.

    Returns
    -------
    float
        L_c: max ‖∇L‖ over the box, at a vertex.
    """
    Q, R = square_matrix("Q", Q), square_matrix("R", R)
    H = np.zeros((len(Q) + len(R),) * 2)
    H[: len(Q), : len(Q)], H[len(Q) :, len(Q) :] = Q, R
    lo = np.concatenate([float_list("x_min", x_min), float_list("u_min", u_min)])
    hi = np.concatenate([float_list("x_max", x_max), float_list("u_max", u_max)])
    r = np.concatenate([float_list("reference", reference), np.zeros(len(R))])
    return quadratic_lipschitz(H, lo, hi, r)


def cost_alpha_w(Q, R) -> tuple[float, float]:
    """α and w of Assumption 2 for L = ‖x − r‖²_Q + ‖u‖²_R: L ≥ α ‖(x − r, u)‖^w.

    Parameters
    ----------
    Q : array_like, shape (n, n)
        The state weight (symmetric).
    R : array_like, shape (m, m)
        The input weight (symmetric).

    Returns
    -------
    alpha : float
        λ_min(diag(Q, R)) > 0.
    w : float
        2.

    Raises
    ------
    InvalidArgumentError
        Q or R not symmetric, or diag(Q, R) not positive definite.

    Examples
    --------
    >>> import numpy as np
    >>> from etmpc import bounds
    >>> bounds.cost_alpha_w(2 * np.eye(3), 0.5 * np.eye(2))
    (0.5, 2.0)
    """
    Q, R = square_matrix("Q", Q), square_matrix("R", R)
    for name, M in (("Q", Q), ("R", R)):
        if not np.allclose(M, M.T):
            raise InvalidArgumentError(f"{name}: must be symmetric")
    lam = min(np.linalg.eigvalsh(Q).min(), np.linalg.eigvalsh(R).min())
    if lam <= 0:
        raise InvalidArgumentError(f"Q: diag(Q, R) must be positive definite for α > 0 (λ_min = {lam:g})")
    return float(lam), 2.0


def sampled_state_lipschitz(
    system, x_min, x_max, u_min, u_max, samples: int = 2000, safety: float = 1.0, seed: int = 0
) -> float:
    """An estimate of L_f: ``safety`` × the largest ‖∂f/∂x‖₂ over uniform samples of X × U.

    Works for any object with ``jacobians(x, u) -> (A, B)``; ``Constants.compute`` uses it for
    every system but the unicycle (whose L_f is exact).

    Parameters
    ----------
    system : object
        Has ``jacobians(x, u)`` returning A (n, n) first.
    x_min, x_max : array_like, shape (n,)
        The state box (finite).
    u_min, u_max : array_like, shape (m,)
        The input box (finite).
    samples : int, default 2000
        The number of uniform points.
    safety : float ≥ 1, default 1
        A factor on the largest norm found: a sample can only under-estimate the supremum.
    seed : int, default 0
        The sampling seed.

    Returns
    -------
    float
        The estimate of L_f.

    Raises
    ------
    InvalidArgumentError
        A bad box or option, or a Jacobian with NaN or infinite values at a sample (named).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> from etmpc import bounds
    >>> A = np.array([[1.0, 0.1], [0.0, 1.0]])
    >>> sys = etmpc.LinearSystem(A, [0.0, 0.1])
    >>> bool(np.isclose(bounds.sampled_state_lipschitz(sys, [-1, -1], [1, 1], [-1], [1], samples=10),
    ...                 np.linalg.norm(A, 2)))
    True
    """
    if int(samples) < 1:
        raise InvalidArgumentError(f"samples: must be at least 1, got {samples}")
    if not (math.isfinite(safety) and safety >= 1.0):
        raise InvalidArgumentError(f"safety: must be a finite factor >= 1, got {safety}")
    boxes = []
    for lo_name, lo, hi_name, hi in (("x_min", x_min, "x_max", x_max), ("u_min", u_min, "u_max", u_max)):
        lo, hi = float_list(lo_name, lo), float_list(hi_name, hi)
        check_box(lo_name, lo, hi_name, hi, finite=True)
        boxes.append((lo, hi))
    rng = np.random.default_rng(seed)
    xs = rng.uniform(*boxes[0], size=(int(samples), len(boxes[0][0])))
    us = rng.uniform(*boxes[1], size=(int(samples), len(boxes[1][0])))
    best = 0.0
    for x, u in zip(xs, us):
        A = np.asarray(system.jacobians(x, u)[0], dtype=float)
        if not np.all(np.isfinite(A)):
            raise InvalidArgumentError(
                f"system: jacobians(x, u) returned NaN or infinite values at x = {x.tolist()}, u = {u.tolist()} "
                "(inside the boxes the constant is sampled over)"
            )
        best = max(best, float(np.linalg.norm(A, 2)))
    return float(safety * best)


def sampled_lipschitz(
    compensator, samples, n_states: int | None = None, max_pairs: int = 20000, seed: int = 0
) -> float:
    """A sampled Lipschitz constant of the compensator in x, L_g ≈ sup ‖g(x, u) − g(x', u)‖ / ‖x − x'‖.

    The largest of ‖∂g/∂x‖₂ at every sample and of the slopes between the samples' states (each
    pair with one sample's input; at most ``max_pairs`` pairs, drawn with ``seed``).

    It is an estimate, not a bound: it holds on the samples and between them, and is far tighter
    than ``compensator.lipschitz_bound()`` (the global bound, which is valid everywhere but often
    10²–10³× larger and makes L_Z_j astronomical).

    Parameters
    ----------
    compensator : LSSVR or OnlineLSSVR
        A fitted model of z = (x, u) with n outputs.
    samples : array_like, shape (l, n + m)
        z = (x, u) rows, l ≥ 2 (e.g. the training data).
    n_states : int, optional
        n; defaults to the compensator's number of outputs.
    max_pairs : int, default 20000
        The most pairs whose slopes are measured.
    seed : int, default 0
        The seed of the pairs.

    Returns
    -------
    float
        The estimate of L_g (state units per state unit).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> from etmpc import bounds
    >>> rng = np.random.default_rng(0)
    >>> Z = rng.uniform(-1, 1, size=(200, 2))          # z = (x, u), n = m = 1
    >>> g = etmpc.LSSVR(gamma=1.0, c=1e6).fit(Z, 0.3 * np.sin(Z[:, 0]))
    >>> lg = bounds.sampled_lipschitz(g, Z, n_states=1)
    >>> bool(0.25 < lg < 0.35), bool(lg < g.lipschitz_bound())
    (True, True)
    """
    Z = np.atleast_2d(np.asarray(samples, dtype=float))
    if Z.ndim != 2 or Z.shape[0] < 2 or not np.all(np.isfinite(Z)):
        raise InvalidArgumentError(f"samples: need a finite (l, n + m) array with l >= 2, got shape {Z.shape}")
    jac0 = np.atleast_2d(compensator.jacobian(Z[0]))
    n = jac0.shape[0] if n_states is None else int(n_states)
    if not (1 <= n < Z.shape[1]):
        raise InvalidArgumentError(f"n_states: must lie in 1 … {Z.shape[1] - 1}, got {n}")
    lg = max(float(np.linalg.norm(np.atleast_2d(compensator.jacobian(z))[:, :n], 2)) for z in Z)
    rng = np.random.default_rng(seed)
    l = Z.shape[0]
    i = rng.integers(0, l, size=min(max_pairs, l * (l - 1)))
    j = rng.integers(0, l, size=i.size)
    keep = np.linalg.norm(Z[i, :n] - Z[j, :n], axis=1) > 0
    i, j = i[keep], j[keep]
    if i.size:
        swapped = np.hstack([Z[j, :n], Z[i, n:]])
        gi = np.asarray(compensator.predict(Z[i])).reshape(i.size, -1)
        gj = np.asarray(compensator.predict(swapped)).reshape(i.size, -1)
        slopes = np.linalg.norm(gi - gj, axis=1) / np.linalg.norm(Z[i, :n] - Z[j, :n], axis=1)
        lg = max(lg, float(slopes.max()))
    return lg
