"""The compensator demo: learn the paper's disturbance d = δ·v·T·cos θ from samples.

Section VI of the paper perturbs the unicycle's x-velocity by (1 + δ); the unknown part of
x⁺ = f(x, u) + d(x, u) is then d = [δ v T cos θ, 0, 0]. The demo samples (x, u) over the
paper's boxes, fits :class:`~etmpc.LSSVR` (tuned by leave-one-out) and a sliding-window
:class:`~etmpc.OnlineLSSVR`, and reports how well g matches d on fresh points.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..lssvr import LSSVR, OnlineLSSVR

DT = 0.2
"""The sample time T of the paper's unicycle (seconds)."""
DELTA = 0.4
"""The paper's δ."""
POS_MAX, V_MAX, W_MAX = 10.0, 2.0, 2.0
"""The boxes: |r^x|, |r^y| ≤ POS_MAX (m), |v| ≤ V_MAX (m/s), |ω| ≤ W_MAX (rad/s)."""


def disturbance(Z: np.ndarray, delta: float = DELTA, dt: float = DT) -> np.ndarray:
    """The paper's disturbance d_x(x, u) = δ v T cos θ (the other components are 0).

    Parameters
    ----------
    Z : array_like, shape (k, 5)
        z = (r^x, r^y, θ, v, ω) rows (or one row).
    delta : float, default 0.4
        δ.
    dt : float, default 0.2
        T (seconds).

    Returns
    -------
    numpy.ndarray, shape (k,)
        d_x (m).

    Examples
    --------
    >>> import numpy as np
    >>> from etmpc.experiments import demo
    >>> demo.disturbance(np.array([[0, 0, 0, 2.0, 0], [0, 0, np.pi / 2, 2.0, 0]])).round(6)
    array([0.16, 0.  ])
    """
    Z = np.atleast_2d(Z)
    return delta * Z[:, 3] * dt * np.cos(Z[:, 2])


def sample_boxes(rng: np.random.Generator, n: int) -> np.ndarray:
    """Uniform samples of z = (r^x, r^y, θ, v, ω) over |r| ≤ 10, θ ∈ [−π, π], |v|, |ω| ≤ 2.

    Parameters
    ----------
    rng : numpy.random.Generator
        The generator.
    n : int
        The number of samples.

    Returns
    -------
    numpy.ndarray, shape (n, 5)
    """
    lo = np.array([-POS_MAX, -POS_MAX, -np.pi, -V_MAX, -W_MAX])
    return rng.uniform(lo, -lo, size=(n, 5))


@dataclass
class DemoSummary:
    """What :func:`run` measured (``summary.json`` of ``etmpc demo``); errors are in metres."""

    samples: int
    """Training samples."""
    seed: int
    """The seed."""
    delta: float
    """δ."""
    dt: float
    """T (seconds)."""
    gamma: float
    """The tuned kernel width β (the ``gamma`` argument)."""
    c: float
    """The tuned weight c."""
    fit_seconds: float
    """The time of :meth:`LSSVR.tune` over the grid (seconds)."""
    test_rmse: float
    """The root-mean-square error of g on 2000 fresh samples."""
    test_max_abs_error: float
    """The largest |g − d| on them."""
    loo_rmse: float
    """The root-mean-square leave-one-out residual."""
    disturbance_max_abs: float
    """max |d| on the fresh samples (the scale of the errors)."""
    lipschitz_bound: float
    """:meth:`LSSVR.lipschitz_bound`."""
    sampled_max_jacobian_norm: float
    """The largest ‖∂g/∂z‖ on 200 fresh samples."""
    predict_one_microseconds: float
    """The mean time of one :meth:`LSSVR.predict_one` from Python (µs)."""
    online_window: int
    """The OnlineLSSVR's window W."""
    online_test_rmse: float
    """The OnlineLSSVR's error on the fresh samples, after seeing the training stream."""
    online_refactors: int
    """Its refactorisations."""
    tune_grid: dict = field(default_factory=dict)
    """The grid and its leave-one-out errors (``tune_results_``)."""


def run(samples: int = 400, seed: int = 0, window: int = 200, out: str | Path | None = None) -> DemoSummary:
    """The compensator demo (``etmpc demo``): fit g to the paper's disturbance and measure it.

    Parameters
    ----------
    samples : int, default 400
        Training samples over the boxes.
    seed : int, default 0
        The seed of the samples.
    window : int, default 200
        The OnlineLSSVR's window.
    out : str or os.PathLike, optional
        A folder for ``compensator.png`` and ``summary.json``.

    Returns
    -------
    DemoSummary
    """
    rng = np.random.default_rng(seed)
    Z = sample_boxes(rng, samples)
    d = disturbance(Z)
    Zt = sample_boxes(rng, 2000)
    dt_true = disturbance(Zt)

    t0 = time.perf_counter()
    model = LSSVR.tune(Z, d, gammas=[0.02, 0.05, 0.1, 0.2, 0.5], cs=[1e2, 1e4, 1e6, 1e8, 1e10])
    fit_s = time.perf_counter() - t0
    pred = model.predict(Zt)
    err = pred - dt_true
    jac_norm = max(np.linalg.norm(model.jacobian(z), 2) for z in Zt[:200])
    x0 = Zt[0]
    reps = 2000
    t0 = time.perf_counter()
    for _ in range(reps):
        model.predict_one(x0)
    p1_us = (time.perf_counter() - t0) / reps * 1e6

    # The online model sees the same stream, scaled by the batch fit's standard deviations
    # (fixed), so that the tuned gamma means the same thing; RBF distances ignore the mean.
    online = OnlineLSSVR(window=window, gamma=model.gamma, c=model.c, input_scale=model.input_scale_)
    online.extend(Z, d)
    online_err = online.predict(Zt) - dt_true

    summary = DemoSummary(
        samples=samples,
        seed=seed,
        delta=DELTA,
        dt=DT,
        gamma=model.gamma,
        c=model.c,
        fit_seconds=fit_s,
        test_rmse=float(np.sqrt(np.mean(err**2))),
        test_max_abs_error=float(np.max(np.abs(err))),
        loo_rmse=float(np.sqrt(np.mean(model.loo_residuals() ** 2))),
        disturbance_max_abs=float(np.max(np.abs(dt_true))),
        lipschitz_bound=model.lipschitz_bound(),
        sampled_max_jacobian_norm=float(jac_norm),
        predict_one_microseconds=p1_us,
        online_window=window,
        online_test_rmse=float(np.sqrt(np.mean(online_err**2))),
        online_refactors=online.n_refactors_,
        tune_grid={k: np.asarray(v).tolist() for k, v in model.tune_results_.items()},
    )
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(asdict(summary), indent=2) + "\n")
        _figure(model, online, Zt, dt_true, pred, out / "compensator.png")
    return summary


def _figure(model, online, Zt, d_true, pred, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
    theta = np.linspace(-np.pi, np.pi, 300)
    for v, color in ((1.5, "C0"), (-1.0, "C1")):
        Zl = np.column_stack(
            [np.full_like(theta, 2.0), np.full_like(theta, -3.0), theta, np.full_like(theta, v), np.zeros_like(theta)]
        )
        ax[0].plot(theta, disturbance(Zl), color=color, lw=2, label=f"true d, v = {v}")
        ax[0].plot(theta, model.predict(Zl), "--", color="k", lw=1)
        ax[0].plot(theta, online.predict(Zl), ":", color="r", lw=1)
    ax[0].plot([], [], "--", color="k", label="LSSVR (batch)")
    ax[0].plot([], [], ":", color="r", label="OnlineLSSVR")
    ax[0].set(xlabel="θ [rad]", ylabel="d_x [m]", title="disturbance along θ (r = (2, −3), ω = 0)")
    ax[0].legend(fontsize=8)
    ax[1].scatter(d_true, pred, s=3, alpha=0.5)
    lim = np.max(np.abs(d_true)) * 1.05
    ax[1].plot([-lim, lim], [-lim, lim], "k-", lw=0.8)
    ax[1].set(xlabel="true d_x", ylabel="predicted g_x", title="2000 fresh samples", aspect="equal")
    ax[2].hist(model.loo_residuals(), bins=40)
    ax[2].set(xlabel="leave-one-out residual", ylabel="count", title="closed-form LOO residuals")
    fig.savefig(path, dpi=120)
    plt.close(fig)
