"""Fixed-size LSSVR: a compensator that learns from any number of samples in bounded memory.

M prototypes chosen by greedy pivoted Cholesky, the Nyström feature map on them, and a ridge
regression with bias solved in the primal from statistics accumulated chunk by chunk; it predicts
as a kernel expansion on the prototypes, so it is a compensator wherever :class:`~etmpc.LSSVR` is.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import _core
from ._arrays import as_matrix, as_point, as_targets, to_float
from ._expansion import FittedExpansion, check_features, flag, input_divisors, real, squeeze
from ._warn import user_stacklevel
from .errors import EtmpcWarning, InvalidArgumentError

__all__ = ["FixedSizeLSSVR"]

_FIXED = _core.defaults()["fixed_size_lssvr"]


class FixedSizeLSSVR(FittedExpansion):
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
      centers: ``predict_one`` costs what an exact LSSVR of l = M samples does, and the MPC,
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
        used in order; none is added later). Where :meth:`fit` chooses fewer than M (fewer
        samples than M, or the greedy stopped at ``tol``) it warns (an
        :class:`~etmpc.errors.EtmpcWarning`).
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
    >>> m = etmpc.FixedSizeLSSVR(prototypes=60, gamma=0.5, c=1e4).fit(X, y)
    >>> m.n_prototypes_, bool(abs(m.predict_one([0.5, 1.0]) - np.sin(0.5)) < 1e-2)
    (60, True)

    With ``prototypes=100`` the greedy stops at 73 (no residual exceeds ``tol``) and :meth:`fit`
    warns, naming the 100 asked, the 73 used and why.
    """

    _FILE_FORMAT = "etmpc.FixedSizeLSSVR"
    _CORE = _core.FixedSizeLssvrModel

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
        return count, given, int(cand), input_divisors(self.input_scale)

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

        Warns
        -----
        EtmpcWarning
            Fewer prototypes were chosen than ``prototypes`` asks for, with the number used and
            why: fewer samples than M (each becomes at most one prototype), or the greedy stopped
            at ``tol``. (The first :meth:`partial_fit` does not warn: later rows may add
            prototypes.)
        """
        self._fit_all(X, y)
        count = self.prototypes
        if isinstance(count, (int, np.integer)) and not isinstance(count, bool) and self.n_prototypes_ < count:
            warnings.warn(
                self._fewer_prototypes(int(count), self.n_samples_), EtmpcWarning, stacklevel=user_stacklevel()
            )
        return self

    def _fewer_prototypes(self, asked: int, samples: int) -> str:
        """Why the greedy chose fewer prototypes than asked, for :meth:`fit`'s warning."""
        used, tol = self.n_prototypes_, float(self.tol)
        head = f"prototypes: {asked} asked, {used} used: "
        if samples < asked:
            why = f"the fit had {samples} samples, and each becomes at most one prototype"
            if used < samples:
                close = "duplicates or too close"
                why += f" (the other {samples - used} within tol = {tol:g} of the span of those chosen: {close})"
            return head + why + "; partial_fit adds prototypes from new rows up to the number asked"
        return (
            head + f"the greedy pivoted Cholesky stopped as no candidate's Nyström residual exceeds tol = {tol:g} "
            f"(the {used} represent the candidate pool's kernel matrix to that accuracy); a smaller tol adds prototypes"
        )

    def _fit_all(self, X, y) -> None:
        """The fit itself (fit and the first partial_fit)."""
        X = as_matrix("X", X)
        Y, single = as_targets("y", y, X.shape[0])
        count, given, cand, scale = self._core_params()
        model = _core.FixedSizeLssvrModel.fit(
            X,
            Y,
            count,
            given,
            str(self.kernel),
            real("gamma", self.gamma),
            real("c", self.c),
            cand,
            real("tol", self.tol),
            flag("standardize", self.standardize),
            scale,
        )
        self._set_model(model, single)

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
            self._fit_all(X, y)
            return self
        model, single = pair
        X = check_features(X, model, type(self).__name__)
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

    # -- using the fit (predictions, the Jacobian and the Lipschitz bound: FittedExpansion) -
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
        return squeeze(model.beta, single)

    @property
    def weights_(self) -> np.ndarray:
        """The primal weights W, shape (n_prototypes_,) or (n_prototypes_, n_outputs)."""
        model, single = self._fitted_pair()
        return squeeze(model.weights, single)

    # -- persistence (save and load: FittedExpansion; the statistics are kept, so a loaded
    # model can partial_fit on) ---------------------------------------------------------------
    def _file_fields(self) -> dict:
        return {"prototypes": self.prototypes if isinstance(self.prototypes, (int, np.integer)) else None}

    @classmethod
    def _from_file(cls, model, doc: dict) -> FixedSizeLSSVR:
        return cls(
            prototypes=model.max_prototypes if doc.get("prototypes") is not None else model.prototypes,
            kernel=model.kernel,
            gamma=model.gamma,
            c=model.c,
            standardize=model.standardize,
            input_scale=model.fixed_input_scale,
            candidates=model.candidates or None,
            tol=model.tol,
        )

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
