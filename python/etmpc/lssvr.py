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

import contextlib
import json
import os
import secrets
import shutil
from collections.abc import Sequence

import numpy as np

from . import _core
from ._arrays import as_matrix, as_point, as_targets, to_float
from ._estimator import RegressorBase
from .errors import InvalidArgumentError, InvalidTypeError, ModelFormatError, NotFittedError

_FILE_FORMAT = "etmpc.LSSVR"
# The defaults are the core's (one owner); the signatures below read them.
_BATCH, _WINDOW = _core.defaults()["lssvr"], _core.defaults()["online_lssvr"]


def _squeeze(arr: np.ndarray, single: bool):
    return arr[..., 0] if single else arr


def _flag(name: str, value) -> bool:
    """A yes/no parameter: a bool (or numpy bool), not a string or a number that looks like one."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidTypeError(f"{name}: must be True or False, got {value!r}")
    return bool(value)


def _real(name: str, value) -> float:
    """A real-number parameter: an int or float (not a bool, a string or an array)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(f"{name}: must be a real number, got {value!r}")
    return float(value)


def _path(path) -> str | os.PathLike:
    """A file path (str or os.PathLike); an int would be taken by open() as a file descriptor."""
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidTypeError(f"path: must be a str or os.PathLike, got {type(path).__name__}")
    return path


def _write_json(path, doc: dict) -> None:
    """Writes ``doc`` to ``path`` through a temporary file in the same folder that then replaces
    it (``os.replace``), so that a failed write leaves a file already there as it was."""
    if os.fspath(_path(path)) == "":
        raise InvalidArgumentError("path: is empty")
    # a link is written through (its target replaced), as open(path, "w") would
    target = os.path.realpath(_path(path))
    folder, name = os.path.split(target)
    if os.path.isdir(target):
        raise InvalidArgumentError(f"path: {os.fspath(path)!r} is a folder; give a file in it")
    if os.path.exists(target) and not os.path.isfile(target):
        raise InvalidArgumentError(f"path: {os.fspath(path)!r} is not a regular file (a device or a FIFO)")
    if not os.path.isdir(folder):
        raise InvalidArgumentError(f"path: the folder {folder!r} does not exist")
    # the temporary name is the target's, shortened where it would pass the name limit
    tmp = os.path.join(folder, f".{name[:200]}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as fh:  # "x": the umask's permissions, as open(path, "w")
            json.dump(doc, fh)
        if os.path.exists(target):
            shutil.copymode(target, tmp)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _read_json(path):
    """The JSON document at ``path``; errors name ``path``."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ModelFormatError(f"path: {os.fspath(path)!r} is not a saved etmpc model ({exc})") from None
    except OSError as exc:
        raise InvalidArgumentError(f"path: cannot read {os.fspath(path)!r} ({exc.strerror or exc})") from None


class LSSVR(RegressorBase):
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
            X, Y, str(self.kernel), float(self.gamma), float(self.c), _flag("standardize", self.standardize)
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
        self.alpha_ = _squeeze(model.alpha, single)
        self.bias_ = float(model.bias[0]) if single else model.bias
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

        Examples
        --------
        >>> import numpy as np, etmpc
        >>> rng = np.random.default_rng(0)
        >>> X = rng.uniform(-2, 2, size=(100, 1))
        >>> g = etmpc.LSSVR.tune(X, np.sin(X[:, 0]), gammas=[0.1, 1.0], cs=[1e2, 1e4])
        >>> g.tune_results_["loo_mse"].shape, g.gamma in (0.1, 1.0)
        ((2, 2), True)
        """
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
        standardize = _flag("standardize", standardize)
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

    # -- using the fit ---------------------------------------------------------------------
    def _fitted_pair(self):
        """The fitted core and whether it was fit with 1-D y, read together."""
        try:
            return self._fit
        except AttributeError:
            if "model_" in self.__dict__:  # a model unpickled from before `_fit` existed
                return self.model_, self.single_output_
            raise NotFittedError(f"This {type(self).__name__} instance is not fitted yet: call fit() first") from None

    def _fitted(self):
        return self._fitted_pair()[0]

    def predict(self, X) -> np.ndarray:
        """g at each row of X.

        Parameters
        ----------
        X : array_like, shape (k, d)
            The points.

        Returns
        -------
        numpy.ndarray, shape (k,) or (k, n_outputs)
            1-D when the model was fit with 1-D y.

        Raises
        ------
        NotFittedError
            Before :meth:`fit`.
        InvalidArgumentError
            X has the wrong number of features.
        """
        model, single = self._fitted_pair()
        X = as_matrix("X", X)
        if X.shape[1] != model.n_features:
            raise InvalidArgumentError(
                f"X has {X.shape[1]} features, but {type(self).__name__} is expecting "
                f"{model.n_features} features as input"
            )
        return _squeeze(model.predict(X), single)

    def predict_one(self, x):
        """g at one point: the low-latency path used inside control loops (about 1–4 µs).

        Parameters
        ----------
        x : array_like, shape (d,)
            The point; a float64 ndarray skips the conversion.

        Returns
        -------
        float or numpy.ndarray of shape (n_outputs,)
            A float when the model was fit with 1-D y.
        """
        model, single = self._fitted_pair()
        if type(x) is not np.ndarray or x.dtype != np.float64 or x.ndim != 1:
            x = as_point("x", x)
        out = model.predict_one(x)
        return float(out[0]) if single else out

    def jacobian(self, x) -> np.ndarray:
        """The analytic Jacobian ∂g/∂x at one point (what the MPC linearises g with).

        Parameters
        ----------
        x : array_like, shape (d,)
            The point (for a compensator, z = (x, u)).

        Returns
        -------
        numpy.ndarray, shape (n_outputs, d)
            Always 2-D, in the original (unstandardised) units.
        """
        return self._fitted().jacobian(as_point("x", x))

    def hessian(self, x, y) -> np.ndarray:
        """The curvature Σⱼ yⱼ ∇²gⱼ(x) at one point: what the MPC's Newton QPs take of g (the
        ``hessian`` of :class:`~etmpc.compensator.Compensator`).

        Parameters
        ----------
        x : array_like, shape (d,)
            The point (for a compensator, z = (x, u)).
        y : array_like, shape (n_outputs,)
            The weights, one per output (for the MPC, the dynamics multipliers).

        Returns
        -------
        numpy.ndarray, shape (d, d)
            Symmetric, in the original (unstandardised) units.

        Examples
        --------
        >>> import numpy as np, etmpc
        >>> g = etmpc.LSSVR(gamma=0.5).fit(np.linspace(-2, 2, 30)[:, None], np.sin(np.linspace(-2, 2, 30)))
        >>> g.hessian([0.3], [1.0]).shape
        (1, 1)
        """
        model = self._fitted()
        w = to_float("y", y).reshape(-1)
        return model.weighted_hessian(as_point("x", x), np.ascontiguousarray(w))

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
        return _squeeze(model.loo_residuals(), single)

    def lipschitz_bound(self) -> float:
        """A global upper bound L_g on ‖g(a) − g(b)‖ / ‖a − b‖ over all a ≠ b.

        It is L_k ‖(Σᵢ |aᵢⱼ|)ⱼ‖ / minₖ sₖ, with L_k the kernel's Lipschitz constant and sₖ the
        input scales (so in the original units). Valid everywhere, and usually 10²–10³× larger than the slopes g has
        on its data: :func:`etmpc.bounds.sampled_lipschitz` estimates those.

        Returns
        -------
        float
            L_g ≥ 0.
        """
        return self._fitted().lipschitz_bound()

    # -- persistence -----------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Writes the fitted model to a portable JSON file.

        Parameters
        ----------
        path : str or os.PathLike
            The file to write; :meth:`load` restores the model bit for bit. The model is written
            to a temporary file in the same folder that then replaces ``path`` (``os.replace``),
            so that a failed write (a full disk) leaves a file already there as it was.
        """
        model, single = self._fitted_pair()
        _write_json(path, {"format": _FILE_FORMAT, "single_output": single, "model": json.loads(model.to_json())})

    @classmethod
    def load(cls, path: str | os.PathLike) -> LSSVR:
        """Reads a model written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        LSSVR
            The model, fitted, with the parameters it was saved with.

        Raises
        ------
        ModelFormatError
            The file is not a saved etmpc LSSVR (not JSON, nested too deeply, wrong fields).
        InvalidArgumentError
            ``path`` is not a path, names a folder or a file that does not exist or cannot be read.
        """
        path = _path(path)
        doc = _read_json(path)
        if not isinstance(doc, dict) or doc.get("format") != _FILE_FORMAT or "model" not in doc:
            raise ModelFormatError(f"path: {os.fspath(path)!r} is not a saved etmpc LSSVR model")
        single = doc.get("single_output", False)
        if not isinstance(single, bool):
            raise ModelFormatError(f"path: {os.fspath(path)!r}: single_output must be true or false, got {single!r}")
        try:
            model = _core.LssvrModel.from_json(json.dumps(doc["model"]))
        except ModelFormatError as exc:
            raise ModelFormatError(f"path: {os.fspath(path)!r}: {exc}") from None
        if single and model.n_outputs != 1:
            raise ModelFormatError(
                f"path: {os.fspath(path)!r}: single_output is true but the model has {model.n_outputs} outputs"
            )
        est = cls(kernel=model.kernel, gamma=model.gamma, c=model.c, standardize=model.standardize)
        est._set_model(model, single)
        return est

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


class OnlineLSSVR:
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
        scale = None if input_scale is None else [float(v) for v in np.atleast_1d(input_scale)]
        self._core = _core.OnlineLssvrModel(int(window), str(kernel), float(gamma), float(c), scale, float(drift_tol))
        self.window, self.kernel, self.gamma, self.c = int(window), kernel, gamma, c
        self.input_scale, self.drift_tol = input_scale, drift_tol
        self._single: bool | None = None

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
        best = LSSVR.tune(X / scale, Y, gammas, cs, kernel=kernel, standardize=False)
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
        single = y_arr.ndim == 0
        if self._single is not None and single != self._single:
            raise InvalidArgumentError(
                f"y: this model was started with {'scalar' if self._single else 'vector'} targets"
            )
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
        """
        X = as_matrix("X", X)
        Y_arr = to_float("Y", Y)
        if Y_arr.shape[:1] != (X.shape[0],) or Y_arr.ndim > 2:
            raise InvalidArgumentError(f"Y: has shape {Y_arr.shape} but X has {X.shape[0]} rows")
        single = Y_arr.ndim == 1
        if self._single is not None and single != self._single:
            raise InvalidArgumentError(
                f"Y: this model was started with {'scalar' if self._single else 'vector'} targets"
            )
        self._core.extend(X, np.ascontiguousarray(Y_arr.reshape(X.shape[0], -1)))
        self._single = single

    def clear(self) -> None:
        """Empties the window: the model as constructed, with its parameters.

        ``EventTriggeredMPC.reset`` calls it before giving the learner its pre-training again.
        """
        scale = None if self.input_scale is None else [float(v) for v in np.atleast_1d(self.input_scale)]
        self._core = _core.OnlineLssvrModel(
            self.window, str(self.kernel), float(self.gamma), float(self.c), scale, float(self.drift_tol)
        )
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

    def _check_fitted(self):
        if self._single is None:
            raise NotFittedError("This OnlineLSSVR has no samples yet: call update() first")
        return self._core

    def predict(self, X) -> np.ndarray:
        """g at each row of X.

        Parameters
        ----------
        X : array_like, shape (k, d)
            The points.

        Returns
        -------
        numpy.ndarray, shape (k,) or (k, n_outputs)
            1-D when the model was fed scalar targets.

        Raises
        ------
        NotFittedError
            Before the first update.
        """
        core = self._check_fitted()
        X = as_matrix("X", X)
        return _squeeze(core.predict(X), bool(self._single))

    def predict_one(self, x):
        """g at one point (the low-latency path).

        Parameters
        ----------
        x : array_like, shape (d,)
            The point.

        Returns
        -------
        float or numpy.ndarray of shape (n_outputs,)
            A float when the model was fed scalar targets.
        """
        core = self._check_fitted()
        if type(x) is not np.ndarray or x.dtype != np.float64 or x.ndim != 1:
            x = as_point("x", x)
        out = core.predict_one(x)
        return float(out[0]) if self._single else out

    def jacobian(self, x) -> np.ndarray:
        """The analytic Jacobian ∂g/∂x at one point.

        Parameters
        ----------
        x : array_like, shape (d,)
            The point.

        Returns
        -------
        numpy.ndarray, shape (n_outputs, d)
            Always 2-D, in the original units.
        """
        return self._check_fitted().jacobian(as_point("x", x))

    def loo_residuals(self) -> np.ndarray:
        """The closed-form leave-one-out residuals of the current window.

        Returns
        -------
        numpy.ndarray, shape (n_samples_,) or (n_samples_, n_outputs)
            yᵢ − ĝ₋ᵢ(xᵢ), oldest sample first.
        """
        return _squeeze(self._check_fitted().loo_residuals(), bool(self._single))

    def lipschitz_bound(self) -> float:
        """The global Lipschitz bound of the current fit (see :meth:`LSSVR.lipschitz_bound`).

        Returns
        -------
        float
            L_g ≥ 0, in the original units.
        """
        return self._check_fitted().lipschitz_bound()

    @property
    def alpha_(self) -> np.ndarray:
        """The dual coefficients aᵢ, shape (n_samples_,) or (n_samples_, n_outputs), oldest first."""
        return _squeeze(self._check_fitted().alpha, bool(self._single))

    @property
    def bias_(self):
        """The bias b: a float, or (n_outputs,) for vector targets."""
        b = self._check_fitted().bias
        return float(b[0]) if self._single else b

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
        return _squeeze(self._core.window_targets(), bool(self._single))


_FIXED = _core.defaults()["fixed_size_lssvr"]
_FIXED_FILE_FORMAT = "etmpc.FixedSizeLSSVR"


class FixedSizeLSSVR(RegressorBase):
    """Fixed-size LSSVR: a ridge regression with bias on the Nyström features of M prototypes,
    for any number of samples in bounded memory (Suykens et al. 2002, ch. 6; LS-SVMlab's
    FS-LSSVM).

    * **Prototypes**: greedy pivoted Cholesky of the kernel matrix of a candidate pool (every
      ⌈l/C⌉-th sample): the next prototype is the candidate with the largest Nyström residual
      k(z, z) − ‖φ(z)‖², the one worst represented by those chosen so far. The greedy stops at M
      prototypes or when no residual exceeds ``tol``. Deterministic.
    * **Features**: φ(z) = L⁻¹ k_P(z), with K_PP = L Lᵀ the prototypes' kernel matrix.
    * **Fit**: min ½‖W‖² + c/2 Σᵢ ‖yᵢ − Wᵀφ(zᵢ) − b‖² solved in the primal from the statistics
      Σψψᵀ and ΣψYᵀ (ψ = [1; φ]) accumulated over chunks of the data: memory is O(M² + M·chunk),
      time O(l·M²). With M ≥ l (every sample a prototype) it is the exact :class:`LSSVR`.
    * **Prediction**: g(z) = Σⱼ βⱼ k(z, pⱼ) + b with β = L⁻ᵀW, the exact LSSVR's expansion on M
      centers: :meth:`predict_one` costs what an exact LSSVR of l = M samples does, and the MPC,
      :class:`~etmpc.bounds.Constants` and :func:`~etmpc.bounds.sampled_lipschitz` take it where
      they take an :class:`LSSVR`.

    :meth:`partial_fit` streams more samples (and :meth:`update` one), so the model can be the
    controller's ``learner``: unlike :class:`OnlineLSSVR`'s window it forgets nothing. While
    fewer than M prototypes are chosen, new rows may add prototypes; a new prototype's feature is
    zero for the samples seen before it (as in Engel et al.'s kernel RLS), so that model
    approximates a batch fit. Once M are chosen, streaming equals one fit on all the data with
    those prototypes (to rounding).

    Parameters
    ----------
    prototypes : int or array_like of shape (M, d), default 500
        M, the largest number of prototypes; or the prototypes themselves (in the units of X,
        used in order; none is added later).
    kernel : {"rbf", "laplacian"}, default "rbf"
        As in :class:`LSSVR`.
    gamma : float > 0, default 0.5
        The kernel width β, as in :class:`LSSVR` (in standardised units when ``standardize``).
    c : float > 0, default 1e3
        Weight of the squared errors.
    standardize : bool, default True
        Standardise the inputs with the first fit's mean and standard deviation (kept for later
        :meth:`partial_fit` calls).
    input_scale : array_like of shape (d,), optional
        Fixed per-feature divisors that replace the standardisation (as in :class:`OnlineLSSVR`;
        the choice for a learner that starts without data).
    candidates : int, optional
        C, the size of the candidate pool; default 8·M. Selection costs O(C·M²) time and C·M
        memory.
    tol : float in (0, 1), default 1e-6
        No sample whose Nyström residual is at most ``tol`` becomes a prototype (every pivot of L
        is ≥ √tol). For a learner fed one sample at a time, a larger value (say 1e-2) spreads
        the prototypes over the states visited instead of taking the first M samples.

    Attributes
    ----------
    prototypes_ : numpy.ndarray, shape (n_prototypes_, d)
        The prototypes in the order chosen, in the units of X.
    beta_ : numpy.ndarray, shape (n_prototypes_,) or (n_prototypes_, n_outputs)
        The expansion's coefficients βⱼ.
    weights_ : numpy.ndarray, shape (n_prototypes_,) or (n_prototypes_, n_outputs)
        The primal weights W on the Nyström features.
    bias_ : float or numpy.ndarray of shape (n_outputs,)
        The bias b.
    n_samples_ : int
        The number of samples fitted (0 before a fit).
    n_prototypes_ : int
        The number of prototypes chosen (≤ M).
    n_features_in_ : int
        d.
    input_mean_, input_scale_ : numpy.ndarray, shape (d,)
        The input scaling s(z) = (z − mean) / scale.

    Examples
    --------
    >>> import numpy as np, etmpc
    >>> rng = np.random.default_rng(0)
    >>> X = rng.uniform(-2, 2, size=(5000, 2))
    >>> y = np.sin(X[:, 0]) * X[:, 1]
    >>> m = etmpc.FixedSizeLSSVR(prototypes=100, gamma=0.5, c=1e4).fit(X, y)
    >>> m.n_prototypes_, bool(abs(m.predict_one([0.5, 1.0]) - np.sin(0.5)) < 1e-2)  # 73 < M: no residual > tol
    (73, True)
    """

    def __init__(
        self,
        *,
        prototypes=_FIXED["prototypes"],
        kernel: str = _FIXED["kernel"],
        gamma: float = _FIXED["gamma"],
        c: float = _FIXED["c"],
        standardize: bool = _FIXED["standardize"],
        input_scale=None,
        candidates: int | None = None,
        tol: float = _FIXED["tol"],
    ):
        self.prototypes = prototypes
        """M, or the prototypes themselves (a constructor parameter: refit after changing it)."""
        self.kernel = kernel
        """The kernel, "rbf" or "laplacian"."""
        self.gamma = gamma
        """The kernel width β."""
        self.c = c
        """The weight c of the squared errors."""
        self.standardize = standardize
        """Whether the inputs are standardised (when ``input_scale`` is None)."""
        self.input_scale = input_scale
        """Fixed input divisors, or None."""
        self.candidates = candidates
        """The candidate pool's size C, or None for 8·M."""
        self.tol = tol
        """The smallest Nyström residual of a new prototype."""

    # -- parameters ------------------------------------------------------------------------
    def _core_params(self):
        """(M, given prototypes or None, candidates, input_scale) checked, for the core."""
        p = self.prototypes
        given = None
        if isinstance(p, bool) or not isinstance(p, (int, np.integer)):
            if np.isscalar(p) or p is None:
                raise InvalidArgumentError(
                    f"prototypes: must be an integer >= 1 or an array of shape (M, d), got {p!r}"
                )
            given = as_matrix("prototypes", p)
            count = given.shape[0]
        else:
            if not 1 <= p <= 2**31:
                raise InvalidArgumentError(f"prototypes: must be an integer in 1 … 2³¹, got {p}")
            count = int(p)
        cand = self.candidates
        if cand is None:
            cand = 0
        elif isinstance(cand, bool) or not isinstance(cand, (int, np.integer)) or cand < 1:
            raise InvalidArgumentError(f"candidates: must be an integer >= 1 or None, got {cand!r}")
        scale = None if self.input_scale is None else [float(v) for v in np.atleast_1d(self.input_scale)]
        return count, given, int(cand), scale

    # -- fitting ---------------------------------------------------------------------------
    def fit(self, X, y) -> FixedSizeLSSVR:
        """Chooses the prototypes and fits on all of (X, y), streaming X in chunks.

        Parameters
        ----------
        X : array_like, shape (l, d)
            The inputs, one sample per row.
        y : array_like, shape (l,) or (l, n_outputs)
            The targets.

        Returns
        -------
        FixedSizeLSSVR
            self, fitted.

        Raises
        ------
        InvalidArgumentError
            Bad shapes, NaN or infinite values, a bad parameter (named), given prototypes that
            repeat one another (within ``tol``). A failed fit leaves a previous fit in place.
        """
        X = as_matrix("X", X)
        Y, single = as_targets("y", y, X.shape[0])
        count, given, cand, scale = self._core_params()
        model = _core.FixedSizeLssvrModel.fit(
            X,
            Y,
            count,
            given,
            str(self.kernel),
            _real("gamma", self.gamma),
            _real("c", self.c),
            cand,
            _real("tol", self.tol),
            _flag("standardize", self.standardize),
            scale,
        )
        self._set_model(model, single)
        return self

    def _set_model(self, model, single: bool) -> None:
        self._fit = (model, single)
        self.n_features_in_ = model.n_features
        self.input_mean_ = model.input_shift
        self.input_scale_ = model.input_scale

    def partial_fit(self, X, y) -> FixedSizeLSSVR:
        """Adds samples to the fit (the first call fits, choosing the prototypes from its rows).

        Parameters
        ----------
        X : array_like, shape (k, d)
            The inputs.
        y : array_like, shape (k,) or (k, n_outputs)
            The targets, of the same kind (1-D or 2-D) as the first fit's.

        Returns
        -------
        FixedSizeLSSVR
            self.

        Raises
        ------
        InvalidArgumentError
            Bad shapes or values; the model is then exactly as before.
        """
        pair = self.__dict__.get("_fit")
        if pair is None:
            return self.fit(X, y)
        model, single = pair
        X = as_matrix("X", X)
        if X.shape[1] != model.n_features:
            raise InvalidArgumentError(
                f"X has {X.shape[1]} features, but {type(self).__name__} is expecting "
                f"{model.n_features} features as input"
            )
        Y, single_now = as_targets("y", y, X.shape[0])
        if single_now != single:
            raise InvalidArgumentError(f"y: this model was fitted with {'1-D' if single else '2-D'} targets")
        model.partial_fit(X, Y)
        return self

    def update(self, x, y) -> None:
        """Adds one sample (the controller's learner protocol; see :meth:`partial_fit`).

        Parameters
        ----------
        x : array_like, shape (d,)
            The input.
        y : float or array_like of shape (n_outputs,)
            The target.
        """
        y_arr = to_float("y", y)
        X = as_point("x", x)[None, :]
        self.partial_fit(X, y_arr.reshape(1) if y_arr.ndim == 0 else y_arr.reshape(1, -1))

    def extend(self, X, Y) -> None:
        """Adds several samples, all or none (the learner protocol; as :meth:`partial_fit`).

        Parameters
        ----------
        X : array_like, shape (k, d)
            The inputs.
        Y : array_like, shape (k,) or (k, n_outputs)
            The targets.
        """
        self.partial_fit(X, Y)

    def clear(self) -> None:
        """Forgets the fit (the parameters stay); the next :meth:`partial_fit` fits again."""
        for name in ("_fit", "n_features_in_", "input_mean_", "input_scale_"):
            self.__dict__.pop(name, None)

    # -- using the fit ---------------------------------------------------------------------
    def _fitted_pair(self):
        try:
            return self._fit
        except AttributeError:
            raise NotFittedError(f"This {type(self).__name__} instance is not fitted yet: call fit() first") from None

    def _fitted(self):
        return self._fitted_pair()[0]

    def predict(self, X) -> np.ndarray:
        """g at each row of X.

        Parameters
        ----------
        X : array_like, shape (k, d)
            The points.

        Returns
        -------
        numpy.ndarray, shape (k,) or (k, n_outputs)
            1-D when the model was fit with 1-D y.
        """
        model, single = self._fitted_pair()
        X = as_matrix("X", X)
        if X.shape[1] != model.n_features:
            raise InvalidArgumentError(
                f"X has {X.shape[1]} features, but {type(self).__name__} is expecting "
                f"{model.n_features} features as input"
            )
        return _squeeze(model.predict(X), single)

    def predict_one(self, x):
        """g at one point (the low-latency path, as :meth:`LSSVR.predict_one` with l = M).

        Parameters
        ----------
        x : array_like, shape (d,)
            The point.

        Returns
        -------
        float or numpy.ndarray of shape (n_outputs,)
            A float when the model was fit with 1-D y.
        """
        model, single = self._fitted_pair()
        if type(x) is not np.ndarray or x.dtype != np.float64 or x.ndim != 1:
            x = as_point("x", x)
        out = model.predict_one(x)
        return float(out[0]) if single else out

    def jacobian(self, x) -> np.ndarray:
        """The analytic Jacobian ∂g/∂x at one point.

        Parameters
        ----------
        x : array_like, shape (d,)
            The point.

        Returns
        -------
        numpy.ndarray, shape (n_outputs, d)
            Always 2-D, in the original units.
        """
        return self._fitted().jacobian(as_point("x", x))

    def lipschitz_bound(self) -> float:
        """A global upper bound L_g on ‖g(a) − g(b)‖ / ‖a − b‖ over all a ≠ b.

        The smaller of :meth:`LSSVR.lipschitz_bound`'s bound on the expansion (with β) and, for
        the Gaussian kernel, the RKHS bound ‖W‖_F √(2β_k) / minₖ sₖ (β_k the kernel width,
        sₖ the input scales): |gⱼ(a) − gⱼ(b)| ≤ ‖wⱼ‖ ‖k(·, a) − k(·, b)‖ and
        ‖k(·, a) − k(·, b)‖² = 2 − 2k(a, b) ≤ 2β_k‖a − b‖².

        Returns
        -------
        float
            L_g ≥ 0.
        """
        return self._fitted().lipschitz_bound()

    @property
    def n_samples_(self) -> int:
        """The number of samples fitted (0 before a fit)."""
        pair = self.__dict__.get("_fit")
        return 0 if pair is None else int(pair[0].n_samples)

    @property
    def n_prototypes_(self) -> int:
        """The number of prototypes chosen."""
        return int(self._fitted().n_prototypes)

    @property
    def prototypes_(self) -> np.ndarray:
        """The prototypes in the order chosen, shape (n_prototypes_, d), in the units of X."""
        return self._fitted().prototypes

    @property
    def beta_(self) -> np.ndarray:
        """The expansion's coefficients β, shape (n_prototypes_,) or (n_prototypes_, n_outputs)."""
        model, single = self._fitted_pair()
        return _squeeze(model.beta, single)

    @property
    def weights_(self) -> np.ndarray:
        """The primal weights W, shape (n_prototypes_,) or (n_prototypes_, n_outputs)."""
        model, single = self._fitted_pair()
        return _squeeze(model.weights, single)

    @property
    def bias_(self):
        """The bias b: a float, or (n_outputs,) for 2-D targets."""
        model, single = self._fitted_pair()
        return float(model.bias[0]) if single else model.bias

    # -- persistence -----------------------------------------------------------------------
    def save(self, path: str | os.PathLike) -> None:
        """Writes the fitted model to a portable JSON file (:meth:`load` restores it bit for bit;
        the statistics are kept, so a loaded model can :meth:`partial_fit` on).

        Parameters
        ----------
        path : str or os.PathLike
            The file to write, through a temporary file, as :meth:`LSSVR.save`.
        """
        model, single = self._fitted_pair()
        _write_json(
            path,
            {
                "format": _FIXED_FILE_FORMAT,
                "single_output": single,
                "prototypes": self.prototypes if isinstance(self.prototypes, (int, np.integer)) else None,
                "model": json.loads(model.to_json()),
            },
        )

    @classmethod
    def load(cls, path: str | os.PathLike) -> FixedSizeLSSVR:
        """Reads a model written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        FixedSizeLSSVR
            The model, fitted.

        Raises
        ------
        ModelFormatError
            The file is not a saved etmpc FixedSizeLSSVR.
        InvalidArgumentError
            ``path`` is not a path, or names a folder or a file that cannot be read.
        """
        path = _path(path)
        doc = _read_json(path)
        if not isinstance(doc, dict) or doc.get("format") != _FIXED_FILE_FORMAT or "model" not in doc:
            raise ModelFormatError(f"path: {os.fspath(path)!r} is not a saved etmpc FixedSizeLSSVR model")
        single = doc.get("single_output", False)
        if not isinstance(single, bool):
            raise ModelFormatError(f"path: {os.fspath(path)!r}: single_output must be true or false, got {single!r}")
        try:
            model = _core.FixedSizeLssvrModel.from_json(json.dumps(doc["model"]))
        except ModelFormatError as exc:
            raise ModelFormatError(f"path: {os.fspath(path)!r}: {exc}") from None
        if single and model.n_outputs != 1:
            raise ModelFormatError(
                f"path: {os.fspath(path)!r}: single_output is true but the model has several outputs"
            )
        est = cls(
            prototypes=model.max_prototypes if doc.get("prototypes") is not None else model.prototypes,
            kernel=model.kernel,
            gamma=model.gamma,
            c=model.c,
            standardize=model.standardize,
            input_scale=model.fixed_input_scale,
            candidates=model.candidates or None,
            tol=model.tol,
        )
        est._set_model(model, single)
        return est

    def __getstate__(self):
        state = self.__dict__.copy()
        pair = state.pop("_fit", None)
        if pair is not None:
            state["_fit_json"] = (pair[0].to_json(), pair[1])
        return state

    def __setstate__(self, state):
        saved = state.pop("_fit_json", None)
        self.__dict__.update(state)
        if saved is not None:
            self._fit = (_core.FixedSizeLssvrModel.from_json(saved[0]), saved[1])
