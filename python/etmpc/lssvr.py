"""The LSSVR disturbance compensator g(x, u) of Section V, batch and sliding-window.

The compensator learns the unknown part d of x⁺ = f(x, u) + d(x, u) from samples
z = (x, u) ∈ R^(n+m) and targets d ∈ R^n, so that the prediction model f̂ = f + g is closer to
the plant (ε, the bound on ‖d − g‖, is smaller than γ, the bound on ‖d‖).

* :class:`LSSVR` fits a batch of samples once (and :meth:`LSSVR.tune` picks the kernel width β and
  the weight c by leave-one-out); use it for a compensator trained offline.
* :class:`OnlineLSSVR` keeps the last W samples and updates its fit in O(W²) per sample; use it
  inside the closed loop (``EventTriggeredMPC(learner=...)``).

Both are thin Python fronts over the Rust core (``etmpc._core``): the fit, the predictions,
the Jacobian, the leave-one-out residuals and the window updates all run there. Both can be
the MPC's ``compensator``; the MPC then uses their Jacobians to linearise f + g.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Sequence

import numpy as np

from . import _core
from ._arrays import as_matrix, as_point, as_targets, real_vector, to_float
from ._expansion import (
    ExpansionPredictor,
    FittedExpansion,
    check_path,
    flag,
    input_divisors,
    read_json,
    real,
    saved_as,
    squeeze,
    write_json,
)
from ._warn import user_stacklevel
from .errors import EtmpcError, EtmpcWarning, InvalidArgumentError, ModelFormatError, NotFittedError
from .fixed_size import FixedSizeLSSVR

__all__ = ["LSSVR", "OnlineLSSVR", "FixedSizeLSSVR"]  # FixedSizeLSSVR: its home is etmpc.fixed_size
# The defaults are the core's (one owner); the signatures below read them.
_BATCH, _WINDOW = _core.defaults()["lssvr"], _core.defaults()["online_lssvr"]


def _is_number(value) -> bool:
    """A JSON number (not a boolean, a string or null)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _warn_at_grid_edge(caller: str, results: dict, gamma: float, c: float) -> None:
    """An :class:`~etmpc.errors.EtmpcWarning` for each of gamma and c that the grid's least
    leave-one-out error put at the smallest or largest value of its axis (an axis of one value
    is not searched and not warned about): the best may lie beyond the grid. It says how much the
    last step along that axis gained, and for c at the top that noise-free data gain with c until
    rounding stops them (a new user extended cs to 1e12 and was still warned)."""
    scores = np.asarray(results["loo_mse"], dtype=float)
    best_at = np.unravel_index(np.argmin(scores), scores.shape)
    for axis_index, (name, axis, value) in enumerate((("gamma", "gammas", gamma), ("c", "cs", c))):
        grid = np.asarray(results[axis], dtype=float)
        lo, hi = float(np.min(grid)), float(np.max(grid))
        if lo == hi or value not in (lo, hi):
            continue
        side, beyond = ("largest", "above") if value == hi else ("smallest", "below")
        # the same row or column of the grid, at the axis' value next to the edge
        along = scores[:, best_at[1]] if axis_index == 0 else scores[best_at[0], :]
        order = np.argsort(grid)
        inner = order[-2] if value == hi else order[1]
        best = float(along[best_at[axis_index]])
        ratio = float(along[inner]) / best if best > 0 else math.inf
        hint = (
            "; on noise-free data it falls with c until rounding stops it: stop extending where a held-out "
            "error no longer improves"
            if name == "c" and value == hi
            else ""
        )
        warnings.warn(
            f"{caller}: the best {name} = {value:g} is the {side} value of {axis}, the grid's edge; "
            f"the leave-one-out error may be lower beyond it: extend {axis} {beyond} {value:g} (at {name} = "
            f"{value:g} it is {ratio:.3g}× lower than at {grid[inner]:g}){hint}",
            EtmpcWarning,
            stacklevel=user_stacklevel(),
        )


class LSSVR(FittedExpansion):
    """Least-squares support vector regression with a radial kernel and a bias.

    Solves the dual of min ½‖w‖² + c/2 Σ ξᵢ² s.t. yᵢ = ⟨w, φ(xᵢ)⟩ + b + ξᵢ with one Cholesky
    factor of K + I/c shared by all outputs; g(x) = Σᵢ aᵢ k(x, xᵢ) + b. The bordered KKT system of
    Section V is solved without an LU: with H = K + I/c, solve Hη = 1 and Hν = Y, then
    b = 1ᵀν / 1ᵀη and a = ν − η bᵀ. A fit costs O(l³/3) for l samples, a prediction O(l·d).

    The estimator follows scikit-learn's conventions (keyword-only constructor,
    ``get_params``/``set_params``, ``fit`` returns self, fitted attributes end in ``_``, ``score``
    is R²), so ``sklearn.base.clone``, pipelines and ``GridSearchCV`` work with it.

    Parameters
    ----------
    kernel : {"rbf", "laplacian"}, default "rbf"
        ``"rbf"``: k(z, z') = exp(−β‖z − z'‖²). ``"laplacian"``: k = exp(−β‖z − z'‖), the paper's
        form exp(c₁‖z − z'‖/c₂) with β = −c₁/c₂.
    gamma : float > 0, default 0.5
        The kernel width β, in 1/(input unit)² for "rbf" (1/(input unit) for "laplacian"), measured
        in standardised units when ``standardize``.
    c : float > 0, default 1e3
        Weight of the squared errors; large c interpolates the data, small c smooths.
    standardize : bool, default True
        Scale each input to zero mean and unit variance before the kernel (stored with the model).

    Attributes
    ----------
    alpha_ : numpy.ndarray, shape (l,) or (l, n_outputs)
        The dual coefficients aᵢ (1-D when fit with 1-D y).
    bias_ : float or numpy.ndarray of shape (n_outputs,)
        The bias b.
    n_samples_ : int
        l, the number of training samples.
    n_features_in_ : int
        d, the number of input features.
    input_mean_, input_scale_ : numpy.ndarray, shape (d,)
        The standardisation (mean and standard deviation per feature; 0 and 1 without it).
    tune_results_ : dict
        Set by :meth:`tune` only.

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-2, 2, size=(200, 2))
    >>> y = np.sin(X[:, 0]) * X[:, 1]
    >>> m = etmpc.LSSVR(gamma=0.5, c=1e4).fit(X, y)
    >>> bool(abs(m.predict_one([0.5, 1.0]) - np.sin(0.5)) < 1e-2)
    True
    """

    _FILE_FORMAT = "etmpc.LSSVR"
    _CORE = _core.LssvrModel

    tune_results_: dict
    """Set by :meth:`tune`: the grid ("gammas", "cs") and its leave-one-out MSE ("loo_mse")."""

    def __init__(
        self,
        *,
        kernel: str = _BATCH["kernel"],
        gamma: float = _BATCH["gamma"],
        c: float = _BATCH["c"],
        standardize: bool = _BATCH["standardize"],
    ):
        self.kernel = kernel
        """The kernel, "rbf" or "laplacian" (a constructor parameter: refit after changing it)."""
        self.gamma = gamma
        """The kernel width β."""
        self.c = c
        """The weight c of the squared errors."""
        self.standardize = standardize
        """Whether the inputs are standardised."""

    # -- fitting ---------------------------------------------------------------------------
    def fit(self, X, y) -> LSSVR:
        """Fits the model to samples.

        Parameters
        ----------
        X : array_like, shape (l, d)
            The inputs, one sample per row (for a compensator, z = (x, u) rows).
        y : array_like, shape (l,) or (l, n_outputs)
            The targets (for a compensator, d = x⁺ − f(x, u) rows). All outputs share one factor.

        Returns
        -------
        LSSVR
            self, fitted.

        Raises
        ------
        InvalidArgumentError
            Bad shapes, NaN or infinite values, a bad parameter (named), or inputs whose
            standardisation overflows.
        NumericalError
            The Cholesky factorisation failed.
        MemoryError
            The l × l kernel matrix cannot be allocated.

        Notes
        -----
        A failed fit leaves a previous fit in place. A long fit (l ≥ 1024) can be interrupted:
        Ctrl-C raises ``KeyboardInterrupt`` within 50 ms, the model keeps its previous fit,
        and the abandoned factorisation finishes on a background thread and is dropped (its
        memory is freed then).
        """
        X = as_matrix("X", X)
        Y, single = as_targets("y", y, X.shape[0])
        model = _core.LssvrModel.fit(
            X, Y, str(self.kernel), float(self.gamma), float(self.c), flag("standardize", self.standardize)
        )
        self._set_model(model, single)
        return self

    def _set_model(self, model, single: bool) -> None:
        # One attribute for the core and its output shape: a predict in another thread during a
        # refit sees the old pair or the new one, never a mix.
        self._fit = (model, single)
        self.model_ = model
        self.single_output_ = single
        self.n_features_in_ = model.n_features
        self.n_samples_ = model.n_samples
        self.alpha_ = squeeze(model.alpha, single)
        self.input_mean_ = model.input_shift
        self.input_scale_ = model.input_scale

    @classmethod
    def tune(
        cls,
        X,
        y,
        gammas: Sequence[float],
        cs: Sequence[float],
        kernel: str = "rbf",
        standardize: bool = True,
    ) -> LSSVR:
        """Fits every (gamma, c) of a grid and returns the model with the least leave-one-out error.

        The leave-one-out residuals come in closed form from each fit's factor, so the grid
        costs one fit per point (no refits).

        Parameters
        ----------
        X : array_like, shape (l, d)
            The inputs.
        y : array_like, shape (l,) or (l, n_outputs)
            The targets.
        gammas : sequence of float
            The kernel widths β to try (> 0).
        cs : sequence of float
            The weights c to try (> 0).
        kernel : {"rbf", "laplacian"}, default "rbf"
            The kernel.
        standardize : bool, default True
            Standardise the inputs.

        Returns
        -------
        LSSVR
            A new model with the best (gamma, c), fitted. Its ``tune_results_`` has ``"gammas"``
            (G,), ``"cs"`` (C,) and ``"loo_mse"`` (G, C), the leave-one-out mean squared error of
            each pair.

        Warns
        -----
        etmpc.errors.EtmpcWarning
            The best gamma or c is the smallest or largest value of its grid (the optimum may lie
            beyond it: extend the grid); not for a grid of one value.

        Examples
        --------
        >>> import numpy as np, etmpc
        >>> rng = np.random.default_rng(0)
        >>> X = rng.uniform(-2, 2, size=(100, 1))
        >>> g = etmpc.LSSVR.tune(X, np.sin(X[:, 0]), gammas=[0.1, 1.0], cs=[1e2, 1e4])
        >>> g.tune_results_["loo_mse"].shape, g.gamma in (0.1, 1.0)
        ((2, 2), True)
        """
        est = cls._tune(X, y, gammas, cs, kernel, standardize)
        _warn_at_grid_edge(f"{cls.__name__}.tune", est.tune_results_, est.gamma, est.c)
        return est

    @classmethod
    def _tune(cls, X, y, gammas, cs, kernel, standardize) -> LSSVR:
        """:meth:`tune` without the warning at the grid's edge."""
        gammas = [float(g) for g in np.atleast_1d(gammas)]
        cs = [float(c) for c in np.atleast_1d(cs)]
        if not gammas:
            raise InvalidArgumentError("gammas: is empty")
        if not cs:
            raise InvalidArgumentError("cs: is empty")
        X = as_matrix("X", X)
        Y, single = as_targets("y", y, X.shape[0])
        scores = np.empty((len(gammas), len(cs)))
        best = None
        standardize = flag("standardize", standardize)
        for i, g in enumerate(gammas):
            for j, c in enumerate(cs):
                model = _core.LssvrModel.fit(X, Y, str(kernel), g, c, standardize)
                scores[i, j] = float(np.mean(model.loo_residuals() ** 2))
                if best is None or scores[i, j] < best[0]:
                    best = (scores[i, j], g, c, model)
        assert best is not None  # the grid is not empty
        _, g, c, model = best
        est = cls(kernel=kernel, gamma=g, c=c, standardize=standardize)
        est._set_model(model, single)
        est.tune_results_ = {"gammas": np.array(gammas), "cs": np.array(cs), "loo_mse": scores}
        return est

    # -- using the fit (predictions, the Jacobian and the Lipschitz bound: FittedExpansion) -
    def _fitted_pair(self):
        if "_fit" not in self.__dict__ and "model_" in self.__dict__:  # unpickled from before `_fit`
            return self.model_, self.single_output_
        return super()._fitted_pair()

    def loo_residuals(self) -> np.ndarray:
        """The leave-one-out residuals yᵢ − ĝ₋ᵢ(xᵢ), in closed form from the fit's factor.

        ĝ₋ᵢ is the model fit without sample i; the residuals are exact (Cawley & Talbot 2004),
        without refits. ``EventTriggeredMPC`` takes its first ε from them.

        Returns
        -------
        numpy.ndarray, shape (l,) or (l, n_outputs)
            In the targets' units.
        """
        model, single = self._fitted_pair()
        return squeeze(model.loo_residuals(), single)

    # -- persistence (save and load: FittedExpansion) --------------------------------------
    @classmethod
    def _from_file(cls, model, doc: dict) -> LSSVR:
        return cls(kernel=model.kernel, gamma=model.gamma, c=model.c, standardize=model.standardize)

    def __getstate__(self):
        state = self.__dict__.copy()
        state.pop("_fit", None)
        if "model_" in state:
            state["model_"] = state["model_"].to_json()
        return state

    def __setstate__(self, state):
        if isinstance(state.get("model_"), str):
            state["model_"] = _core.LssvrModel.from_json(state["model_"])
        self.__dict__.update(state)
        if "model_" in state:
            self._fit = (self.model_, self.single_output_)


class OnlineLSSVR(ExpansionPredictor):
    """Sliding-window LSSVR: each :meth:`update` adds a sample and drops the oldest once the
    window is full, in O(W²) by updating the Cholesky factor (refactoring only when drift is
    detected, or on :meth:`refit`).

    Inputs are divided by a fixed ``input_scale`` (per feature; default: none) rather than
    standardised, because a moving standardisation would change every kernel entry at every
    step. With the default it equals ``LSSVR(standardize=False)`` fit on the current window
    (tested to 1e-9 after thousands of updates). One model may be read from several threads while
    another updates it; a failed update changes nothing.

    Parameters
    ----------
    window : int, default 200
        W ≥ 2, the number of samples kept (the oldest is dropped once full).
    kernel : {"rbf", "laplacian"}, default "rbf"
        The kernel, as in :class:`LSSVR`.
    gamma : float > 0, default 0.5
        The kernel width β, in the scaled units z / ``input_scale``.
    c : float > 0, default 1e3
        Weight of the squared errors.
    input_scale : array_like of shape (d,), optional
        Fixed per-feature divisors (e.g. the box half-widths, or a batch fit's
        ``input_scale_``); None divides by 1.
    drift_tol : float, default 1e-9
        Relative residual of one row of Hη = 1, checked at every update; above it the factor is
        rebuilt (counted in :attr:`n_refactors_`).

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> w = etmpc.OnlineLSSVR(window=50, gamma=0.5, c=1e4)
    >>> for t in np.linspace(0, 6, 120):
    ...     w.update([t], np.sin(t))
    >>> w.n_samples_
    50
    >>> bool(abs(w.predict_one([5.0]) - np.sin(5.0)) < 1e-3)
    True
    """

    #: Set by :meth:`tune`: the grid ("gammas", "cs") and its leave-one-out MSE ("loo_mse").
    tune_results_: dict

    def __init__(
        self,
        *,
        window: int = _WINDOW["window"],
        kernel: str = _WINDOW["kernel"],
        gamma: float = _WINDOW["gamma"],
        c: float = _WINDOW["c"],
        input_scale=None,
        drift_tol: float = _WINDOW["drift_tol"],
    ):
        if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
            raise InvalidArgumentError(f"window: must be an integer >= 2, got {window!r}")
        if window < 2:
            raise InvalidArgumentError(f"window: must be at least 2, got {window}")
        self.window, self.kernel, self.gamma, self.c = int(window), kernel, gamma, c
        self.input_scale, self.drift_tol = input_scale, drift_tol
        self._single: bool | None = None  # scalar targets; None while empty
        self.clear()

    @classmethod
    def tune(
        cls,
        X,
        Y,
        gammas: Sequence[float],
        cs: Sequence[float],
        *,
        window: int = 200,
        kernel: str = "rbf",
        input_scale=None,
        drift_tol: float = 1e-9,
    ) -> OnlineLSSVR:
        """A window tuned on data: the (gamma, c) of the grid with the least leave-one-out error
        in the window's own units (inputs divided by ``input_scale``, not standardised), filled
        with the last ``window`` rows of the data.

        :meth:`LSSVR.tune` standardises by default, so its β is not the window's; this picks the
        pair by :meth:`LSSVR.tune` on ``X / input_scale`` without standardising (the window and
        that batch fit agree on the same samples to rounding).

        Parameters
        ----------
        X : array_like, shape (l, d)
            The inputs z = (x, u).
        Y : array_like, shape (l,) or (l, n_outputs)
            The targets (the disturbance d).
        gammas, cs : sequence of float
            The grid, as in :meth:`LSSVR.tune`.
        window, kernel, input_scale, drift_tol
            As in the constructor.

        Returns
        -------
        OnlineLSSVR
            The tuned window with its samples; ``tune_results_`` as in :meth:`LSSVR.tune`.

        Warns
        -----
        etmpc.errors.EtmpcWarning
            At the grid's edge, as :meth:`LSSVR.tune`.

        Examples
        --------
        >>> import numpy as np, etmpc
        >>> rng = np.random.default_rng(0)
        >>> Z = rng.uniform(-2, 2, size=(80, 2))
        >>> w = etmpc.OnlineLSSVR.tune(Z, np.sin(Z[:, 0]), [0.3, 1.0], [1e2, 1e4], window=50, input_scale=[2, 2])
        >>> w.n_samples_, w.gamma in (0.3, 1.0)
        (50, True)
        """
        X = as_matrix("X", X)
        scale = np.ones(X.shape[1]) if input_scale is None else np.asarray(input_scale, dtype=float).reshape(-1)
        if scale.shape != (X.shape[1],) or not np.all(np.isfinite(scale)) or np.any(scale <= 0):
            raise InvalidArgumentError(f"input_scale: need {X.shape[1]} finite values > 0, got {input_scale!r}")
        best = LSSVR._tune(X / scale, Y, gammas, cs, kernel, False)
        _warn_at_grid_edge(f"{cls.__name__}.tune", best.tune_results_, best.gamma, best.c)
        est = cls(
            window=window, kernel=kernel, gamma=best.gamma, c=best.c, input_scale=input_scale, drift_tol=drift_tol
        )
        Y_arr = to_float("Y", Y)
        est.extend(X[-window:], Y_arr[-window:])
        est.tune_results_ = best.tune_results_
        return est

    def __repr__(self) -> str:
        return (
            f"OnlineLSSVR(window={self.window}, kernel={self.kernel!r}, gamma={self.gamma!r}, c={self.c!r}, "
            f"n_samples_={self.n_samples_})"
        )

    def update(self, x, y) -> None:
        """Adds one sample, dropping the oldest once the window is full.

        Parameters
        ----------
        x : array_like, shape (d,)
            The input.
        y : float or array_like of shape (n_outputs,)
            The target; scalars and vectors cannot be mixed in one model.

        Raises
        ------
        InvalidArgumentError
            A wrong shape, a NaN or infinite value, or a target kind other than the first one's.
            A failed update changes nothing.
        """
        y_arr = to_float("y", y)
        single = self._target_kind("y", y_arr.ndim == 0)
        self._core.update(as_point("x", x), np.ascontiguousarray(y_arr.reshape(-1)))
        self._single = single

    def extend(self, X, Y) -> None:
        """Adds several samples in order, all or none.

        Parameters
        ----------
        X : array_like, shape (k, d)
            The inputs.
        Y : array_like, shape (k,) or (k, n_outputs)
            The targets.

        Raises
        ------
        InvalidArgumentError
            A bad row (the error names it); the model is then exactly as before.

        Warns
        -----
        etmpc.errors.EtmpcWarning
            More rows than the window holds: the first ones are dropped at once (a new user's
            400 samples into the default window of 200 halved what it learned from).
        """
        X = as_matrix("X", X)
        Y_arr = to_float("Y", Y)
        if Y_arr.shape[:1] != (X.shape[0],) or Y_arr.ndim > 2:
            raise InvalidArgumentError(f"Y: has shape {Y_arr.shape} but X has {X.shape[0]} rows")
        single = self._target_kind("Y", Y_arr.ndim == 1)
        self._core.extend(X, np.ascontiguousarray(Y_arr.reshape(X.shape[0], -1)))
        self._single = single
        if X.shape[0] > self.window:
            warnings.warn(
                f"OnlineLSSVR.extend: {X.shape[0]} rows into a window of {self.window}: it keeps the last "
                f"{self.window} (pass window={X.shape[0]} to learn from all, or an LSSVR or FixedSizeLSSVR fit)",
                EtmpcWarning,
                stacklevel=user_stacklevel(),
            )

    def _target_kind(self, name: str, single: bool) -> bool:
        """``single`` (scalar targets), refused if it is not the kind this model started with."""
        if self._single is not None and single != self._single:
            raise InvalidArgumentError(
                f"{name}: this model was started with {'scalar' if self._single else 'vector'} targets"
            )
        return single

    def clear(self) -> None:
        """Empties the window: the model as constructed, with its parameters.

        ``EventTriggeredMPC.reset`` calls it before giving the learner its pre-training again.
        """
        scale = None if self.input_scale is None else real_vector("input_scale", self.input_scale).tolist()
        self._core = _core.OnlineLssvrModel(
            self.window, str(self.kernel), real("gamma", self.gamma), real("c", self.c), scale,
            real("drift_tol", self.drift_tol),
        )  # fmt: skip
        self._single = None

    def refit(self) -> None:
        """Refactors K + I/c of the current window from scratch (counted in :attr:`n_refactors_`)."""
        self._core.refit()

    def __getstate__(self) -> dict:
        # The compiled window does not pickle: its parameters and samples do (for Dask and
        # multiprocessing). Unpickled, the window is refitted from them, which equals the original
        # to rounding; the update and refactor counters start again.
        state = {k: v for k, v in self.__dict__.items() if k != "_core"}
        if self._single is not None:
            state["_window"] = (self._core.window_inputs(), self._core.window_targets())
        return state

    def __setstate__(self, state: dict) -> None:
        window = state.pop("_window", None)
        self.__dict__.update(state)
        single = self._single
        self.clear()
        if window is not None:
            X, Y = window
            self._core.extend(np.ascontiguousarray(X), np.ascontiguousarray(Y))
            self._single = single

    _FILE_FORMAT = "etmpc.OnlineLSSVR"

    def save(self, path) -> None:
        """Writes the window (its parameters and samples) to a portable JSON file.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write, through a temporary file in the same folder (as
            :meth:`LSSVR.save`). :meth:`load` refits the window from its samples: its predictions
            equal the saved model's to rounding (about 1e-12 relative) and its update and
            refactor counters start again, as after unpickling.

        Examples
        --------
        >>> import numpy as np, etmpc, os, tempfile
        >>> w = etmpc.OnlineLSSVR(window=20, c=1e4)
        >>> w.extend(np.linspace(0, 3, 30)[:, None], np.sin(np.linspace(0, 3, 30)))
        >>> path = os.path.join(tempfile.mkdtemp(), "window.json")
        >>> w.save(path)
        >>> back = etmpc.OnlineLSSVR.load(path)
        >>> back.n_samples_, bool(np.allclose(back.predict([[1.5]]), w.predict([[1.5]]), rtol=1e-10))
        (20, True)
        """
        params = {
            "window": self.window,
            "kernel": str(self.kernel),
            "gamma": float(self.gamma),
            "c": float(self.c),
            "input_scale": input_divisors(self.input_scale),
            "drift_tol": float(self.drift_tol),
        }
        empty = self._single is None
        doc = {
            "format": self._FILE_FORMAT,
            "params": params,
            "single_output": self._single,
            "X": [] if empty else self._core.window_inputs().tolist(),
            "Y": [] if empty else self._core.window_targets().tolist(),
        }
        write_json(path, doc)

    @classmethod
    def load(cls, path) -> OnlineLSSVR:
        """Reads a window written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        OnlineLSSVR
            The window with the saved parameters, refitted from its samples.

        Raises
        ------
        ModelFormatError
            The file is not a saved OnlineLSSVR (not JSON, wrong or missing fields, parameters or
            samples the constructor or :meth:`extend` refuses: the message names the field).
        InvalidArgumentError
            ``path`` is not a path, names a folder or a file that cannot be read.
        """
        path = check_path(path)
        where = f"path: {os.fspath(path)!r}"
        doc = read_json(path, "OnlineLSSVR")
        if not isinstance(doc, dict) or doc.get("format") != cls._FILE_FORMAT:
            raise ModelFormatError(f"{where} is not a saved etmpc OnlineLSSVR{saved_as(doc)}")
        params, single = doc.get("params"), doc.get("single_output")
        names = ("window", "kernel", "gamma", "c", "input_scale", "drift_tol")
        if not isinstance(params, dict) or set(params) != set(names):
            raise ModelFormatError(f"{where}: params must hold exactly {', '.join(names)}")
        if single is not None and not isinstance(single, bool):
            raise ModelFormatError(f"{where}: single_output must be true, false or null, got {single!r}")
        try:
            est = cls(**params)
        except EtmpcError as exc:
            raise ModelFormatError(f"{where}: params: {exc}") from None
        X, Y = doc.get("X"), doc.get("Y")
        if single is None:
            if X != [] or Y != []:
                raise ModelFormatError(f"{where}: an empty window (single_output null) must have X = Y = []")
            return est
        if not isinstance(X, list) or not isinstance(Y, list) or not 1 <= len(X) <= est.window:
            raise ModelFormatError(f"{where}: X and Y must be lists of 1 … {est.window} rows (the window)")
        for name, rows in (("X", X), ("Y", Y)):
            if not all(isinstance(r, list) and all(_is_number(v) for v in r) for r in rows):
                raise ModelFormatError(f"{where}: {name} must be rows (lists) of numbers")
        if single and any(len(r) != 1 for r in Y):
            raise ModelFormatError(f"{where}: single_output is true, so each row of Y must hold one target")
        try:
            est.extend(X, np.asarray(Y, dtype=float)[:, 0] if single else Y)
        except (EtmpcError, ValueError, TypeError, IndexError) as exc:
            raise ModelFormatError(f"{where}: samples: {exc}") from None
        return est

    def _check_fitted(self):
        if self._single is None:
            raise NotFittedError("This OnlineLSSVR has no samples yet: call update() first")
        return self._core

    def _fitted_pair(self) -> tuple:
        # predict, predict_one, jacobian, lipschitz_bound and bias_: ExpansionPredictor
        return self._check_fitted(), bool(self._single)

    def loo_residuals(self) -> np.ndarray:
        """The closed-form leave-one-out residuals of the current window.

        Returns
        -------
        numpy.ndarray, shape (n_samples_,) or (n_samples_, n_outputs)
            yᵢ − ĝ₋ᵢ(xᵢ), oldest sample first.
        """
        return squeeze(self._check_fitted().loo_residuals(), bool(self._single))

    @property
    def alpha_(self) -> np.ndarray:
        """The dual coefficients aᵢ, shape (n_samples_,) or (n_samples_, n_outputs), oldest first."""
        return squeeze(self._check_fitted().alpha, bool(self._single))

    @property
    def n_samples_(self) -> int:
        """The number of samples in the window (0 … ``window``)."""
        return self._core.n_samples

    @property
    def n_updates_(self) -> int:
        """The number of samples added since construction or :meth:`clear`."""
        return self._core.n_updates

    @property
    def n_refactors_(self) -> int:
        """Full refactorisations so far (drift detected, or :meth:`refit`)."""
        return self._core.n_refactors

    @property
    def window_X_(self) -> np.ndarray:
        """The inputs in the window, oldest first, shape (n_samples_, d)."""
        return self._core.window_inputs()

    @property
    def window_y_(self) -> np.ndarray:
        """The targets in the window, oldest first, shape (n_samples_,) or (n_samples_, n_outputs)."""
        return squeeze(self._core.window_targets(), bool(self._single))
