"""What an :class:`~etmpc.EventTriggeredMPC` knows of its learner's data: the pre-training it
gives the learner, the learner's error on its data (the initial ε, the equilibrium threshold's
accuracy), where a point lies against that data, and whether a full window still covers the
points the loop reaches."""

from __future__ import annotations

import warnings

import numpy as np

from ._arrays import check_finite
from ._warn import user_stacklevel
from .errors import EtmpcWarning, InvalidArgumentError
from .terminal import EQUILIBRIUM_ACCURACY_REFRESH, compensator_accuracy

WINDOW_COVERAGE_FLOOR = 0.1
"""The fraction of the pre-training's range per feature below which a window's own range is not
taken as its extent (a window at rest holds nearly one point): z must leave it by more than that
for the controller to warn that the window extrapolates."""


class LearnerData:
    """The learner (or None) and its pre-training ``(Z, D)`` (or None), checked against z = (x, u)
    of ``nx + nu`` entries and d of ``nx``; the pre-training is given to an empty learner at once
    (a learner shared by the controllers of a schedule keeps what it holds: adding it again
    counted it twice)."""

    def __init__(self, learner, pretrain, nx: int, nu: int):
        if pretrain is not None:
            if learner is None:
                raise InvalidArgumentError("pretrain: needs a learner")
            Z, D = (np.asarray(a, dtype=float) for a in pretrain)
            if Z.ndim != 2 or Z.shape[1] != nx + nu or D.shape != (Z.shape[0], nx):
                raise InvalidArgumentError(
                    f"pretrain: needs Z of shape (l, {nx + nu}) = (x, u) rows and D of shape "
                    f"(l, {nx}), got {Z.shape} and {D.shape}"
                )
            check_finite("pretrain: Z", Z)
            check_finite("pretrain: D", D)
            if learner.n_samples_ == 0:
                learner.extend(Z, D)
            pretrain = (Z, D)
        self.learner, self.pretrain = learner, pretrain
        self.accuracy_cache: tuple | None = None
        """(g, its update count, its accuracy) of the last :meth:`equilibrium_accuracy`."""

    def start_run(self, keep_learned: bool) -> None:
        """The learner again from its pre-training, unless ``keep_learned`` and it holds data."""
        learner = self.learner
        if learner is not None and not (keep_learned and learner.n_samples_ > 0):
            learner.clear()
            if self.pretrain is not None:
                learner.extend(*self.pretrain)
        self.accuracy_cache = None

    def data_error(self, loo: bool) -> float | None:
        """The largest norm of the learner's residuals on its data: its leave-one-out ones
        (with ``loo``, where it has them), else those on its pre-training (a FixedSizeLSSVR keeps
        no samples); None without a learner or data."""
        learner = self.learner
        if learner is None or learner.n_samples_ < 2:
            return None
        if hasattr(learner, "loo_residuals"):
            if not loo:
                return None
            res = np.atleast_2d(learner.loo_residuals())
        elif self.pretrain is not None:
            Z, D = self.pretrain
            res = D - np.asarray(learner.predict(Z)).reshape(D.shape)
        else:
            return None
        return float(np.max(np.linalg.norm(res.reshape(res.shape[0], -1), axis=1)))

    def initial_eps(self, eps_safety: float, trigger) -> tuple[float, str]:
        """ε before any online data (``EventTriggeredMPC.initial_eps``) and where it came from, for
        the warning when the first measured error passes it (no error has been measured then, so
        the usual "estimated from the errors measured so far" would be wrong)."""
        error = self.data_error(loo=True)
        if error is None:
            return float(getattr(trigger, "bound", 0.0)), "the trigger's own bound (the learner had no data yet)"
        on = (
            f"leave-one-out residual of the learner on the {self.learner.n_samples_} samples it holds"
            if hasattr(self.learner, "loo_residuals")
            else "residual of the learner on its pre-training"
        )  # after a schedule (keep_learned) a window holds the loop's samples, not the pre-training
        source = f"eps_safety {eps_safety:g} × the largest {on} ({error:.4g}), which holds near those samples"
        return float(eps_safety * error), source

    def outside_pretraining(self, z) -> str:
        """Where z = (x, u) lies outside the range of the pre-training samples (the first entry
        that does), or "": an error there is not what their residuals estimate."""
        if self.pretrain is None:
            return ""
        Z = self.pretrain[0]
        lo, hi = Z.min(axis=0), Z.max(axis=0)
        outside = np.flatnonzero((z < lo) | (z > hi))
        if outside.size == 0:
            return ""
        i = int(outside[0])
        return f"; this z = (x, u) is outside them: z[{i}] = {z[i]:.4g}, the samples' range [{lo[i]:.4g}, {hi[i]:.4g}]"

    def equilibrium_accuracy(self, g) -> float | None:
        """g's error on its data for the equilibrium threshold: its leave-one-out residuals' largest
        norm (`terminal.compensator_accuracy`), else, for the learner, its residuals' on the
        pre-training; kept for EQUILIBRIUM_ACCURACY_REFRESH updates of g, since a window's
        leave-one-out residuals cost O(W³) and re-centring happens at every solve."""
        count = int(getattr(g, "n_updates_", getattr(g, "n_samples_", 0)))
        cached = self.accuracy_cache
        if cached is not None and cached[0] is g and 0 <= count - cached[1] < EQUILIBRIUM_ACCURACY_REFRESH:
            return cached[2]
        value = compensator_accuracy(g)
        if value is None and g is self.learner:
            value = self.data_error(loo=False)
        self.accuracy_cache = (g, count, value)
        return value

    def check_window_coverage(self, run, z) -> None:
        """Warns once per run where z = (x, u) lies far outside the range of a full window's
        samples (beyond it by more than that range, or than WINDOW_COVERAGE_FLOOR of the
        pre-training's): the window has forgotten what left it and g extrapolates there (a new
        user's CSTR: a window that had learned at 340 K predicted 10–100× worse than no
        compensator at 360 K, and its loop oscillated between the input limits)."""
        learner = self.learner
        if run.warned_window or getattr(learner, "window", None) is None or learner.n_samples_ < learner.window:
            return
        held = np.asarray(learner.window_X_, dtype=float)
        lo, hi = held.min(axis=0), held.max(axis=0)
        width = hi - lo
        if self.pretrain is not None:
            Z = self.pretrain[0]
            width = np.maximum(width, WINDOW_COVERAGE_FLOOR * (Z.max(axis=0) - Z.min(axis=0)))
        beyond = np.maximum(lo - z, z - hi) - width
        if not np.any(beyond > 0):
            return
        run.warned_window = True
        i = int(np.argmax(beyond))
        warnings.warn(
            f"step {len(run.states) - 1}: z[{i}] = {z[i]:.4g} lies far outside the range of the learner's window "
            f"[{lo[i]:.4g}, {hi[i]:.4g}] (its last {learner.window} samples; what left it is forgotten), so g "
            "extrapolates there and the prediction model may be worse than f alone; a FixedSizeLSSVR keeps what it "
            "learned, a larger window keeps more",
            EtmpcWarning,
            stacklevel=user_stacklevel(),
        )
