"""What the kernel-expansion estimators share: the fitted core, its use, and its files.

:class:`~etmpc.LSSVR` and :class:`~etmpc.FixedSizeLSSVR` both predict as a kernel expansion
g(z) = Σⱼ βⱼ k(z, pⱼ) + b held by a Rust core object; :class:`FittedExpansion` owns what they do
alike with it (predictions, the Jacobian, the Lipschitz bound, the bias, saving and loading), and
each estimator adds how it fits. The parameter and file helpers are shared with
:class:`~etmpc.OnlineLSSVR`.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
from typing import Any, Self

import numpy as np

from ._arrays import as_matrix, as_point, finite_vector
from ._estimator import RegressorBase
from .errors import InvalidArgumentError, InvalidTypeError, ModelFormatError, NotFittedError


def squeeze(arr: np.ndarray, single: bool):
    """The outputs' axis dropped for a model fitted with 1-D targets."""
    return arr[..., 0] if single else arr


def flag(name: str, value) -> bool:
    """A yes/no parameter: a bool (or numpy bool), not a string or a number that looks like one."""
    if not isinstance(value, (bool, np.bool_)):
        raise InvalidTypeError(f"{name}: must be True or False, got {value!r}")
    return bool(value)


def real(name: str, value) -> float:
    """A real-number parameter: an int or float (not a bool, a string or an array)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidTypeError(f"{name}: must be a real number, got {value!r}")
    return float(value)


def input_divisors(input_scale) -> list[float] | None:
    """A fixed ``input_scale`` as the core takes it: a list of floats, or None for none."""
    return None if input_scale is None else [float(v) for v in np.atleast_1d(input_scale)]


def check_path(path) -> str | os.PathLike:
    """A file path (str or os.PathLike); an int would be taken by open() as a file descriptor."""
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidTypeError(f"path: must be a str or os.PathLike, got {type(path).__name__}")
    return path


def write_json(path, doc: dict) -> None:
    """Writes ``doc`` to ``path`` through a temporary file in the same folder that then replaces
    it (``os.replace``), so that a failed write leaves a file already there as it was."""
    if os.fspath(check_path(path)) == "":
        raise InvalidArgumentError("path: is empty")
    # a link is written through (its target replaced), as open(path, "w") would
    target = os.path.realpath(check_path(path))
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


def read_json(path, kind: str = "model"):
    """The JSON document at ``path``; errors name ``path`` and what it should have held."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ModelFormatError(f"path: {os.fspath(path)!r} is not a saved etmpc {kind} ({exc})") from None
    except OSError as exc:
        raise InvalidArgumentError(f"path: cannot read {os.fspath(path)!r} ({exc.strerror or exc})") from None


def saved_as(doc) -> str:
    """Where a file holds another etmpc model, what to load it with (else "")."""
    kind = doc.get("format") if isinstance(doc, dict) else None
    if isinstance(kind, str) and kind.startswith("etmpc.") and kind[6:].isidentifier():
        return f" (it holds an {kind}: load it with {kind}.load)"
    return ""


def check_features(X, model, owner: str) -> np.ndarray:
    """X as a float matrix with the fitted model's number of features (sklearn's message)."""
    X = as_matrix("X", X)
    if X.shape[1] != model.n_features:
        raise InvalidArgumentError(
            f"X has {X.shape[1]} features, but {owner} is expecting {model.n_features} features as input"
        )
    return X


class ExpansionPredictor:
    """The use of a fitted kernel expansion: ``_fitted_pair()`` gives (the core model, whether
    it was fitted with 1-D y), read together so that a refit in another thread is seen whole."""

    def _fitted_pair(self) -> tuple:
        raise NotImplementedError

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
            Before the first fit.
        InvalidArgumentError
            X has the wrong number of features.
        """
        model, single = self._fitted_pair()
        return squeeze(model.predict(check_features(X, model, type(self).__name__)), single)

    def predict_one(self, x):
        """g at one point: the low-latency path used inside control loops (about 1–4 µs; an
        expansion on M prototypes costs what an exact LSSVR on l = M samples does).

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
        if np.ndim(y) != 1:
            raise InvalidArgumentError(f"y: needs {model.n_outputs} weights (a 1-D array), got shape {np.shape(y)}")
        w = finite_vector("y", y, model.n_outputs, "weights, one per output")
        return model.weighted_hessian(as_point("x", x), np.ascontiguousarray(w))

    def lipschitz_bound(self) -> float:
        """A global upper bound L_g on ‖g(a) − g(b)‖ / ‖a − b‖ over all a ≠ b.

        For an expansion it is L_k ‖(Σⱼ |βⱼᵣ|)ᵣ‖ / minₖ sₖ, with L_k the kernel's Lipschitz
        constant and sₖ the input scales (so in the original units); a fixed-size model takes the
        smaller of that and its RKHS bound ‖W‖_F √(2β_k) / minₖ sₖ (Gaussian kernel). Valid
        everywhere, and usually 10²–10³× larger than the slopes g has on its data:
        :func:`etmpc.bounds.sampled_lipschitz` estimates those.

        Returns
        -------
        float
            L_g ≥ 0.
        """
        return self._fitted().lipschitz_bound()

    @property
    def bias_(self):
        """The bias b: a float, or (n_outputs,) for 2-D targets."""
        model, single = self._fitted_pair()
        return float(model.bias[0]) if single else model.bias


class FittedExpansion(ExpansionPredictor, RegressorBase):
    """A fitted kernel expansion held as ``self._fit = (core model, fitted with 1-D y)``, with
    its files. Subclasses set ``_FILE_FORMAT`` and ``_CORE`` (the core class that reads a saved
    model) and build themselves from a loaded core in ``_from_file``.
    """

    _FILE_FORMAT: str
    _CORE: Any  # the core class with from_json
    _fit: tuple

    def _fitted_pair(self) -> tuple:
        try:
            return self._fit
        except AttributeError:
            raise NotFittedError(f"This {type(self).__name__} instance is not fitted yet: call fit() first") from None

    def _file_fields(self) -> dict:
        """What the estimator saves beside the core model (none by default)."""
        return {}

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
        doc = {"format": self._FILE_FORMAT, "single_output": single, **self._file_fields()}
        write_json(path, {**doc, "model": json.loads(model.to_json())})

    @classmethod
    def _from_file(cls, model, doc: dict) -> Self:
        raise NotImplementedError

    @classmethod
    def load(cls, path: str | os.PathLike) -> Self:
        """Reads a model written by :meth:`save`.

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        LSSVR or FixedSizeLSSVR
            The model (of the class ``load`` was called on), fitted, with the parameters it was
            saved with.

        Raises
        ------
        ModelFormatError
            The file is not a saved model of this class (not JSON, nested too deeply, wrong fields).
        InvalidArgumentError
            ``path`` is not a path, names a folder or a file that does not exist or cannot be read.
        """
        path = check_path(path)
        doc = read_json(path)
        kind = cls._FILE_FORMAT.removeprefix("etmpc.")
        if not isinstance(doc, dict) or doc.get("format") != cls._FILE_FORMAT or "model" not in doc:
            raise ModelFormatError(f"path: {os.fspath(path)!r} is not a saved etmpc {kind} model{saved_as(doc)}")
        single = doc.get("single_output", False)
        if not isinstance(single, bool):
            raise ModelFormatError(f"path: {os.fspath(path)!r}: single_output must be true or false, got {single!r}")
        try:
            model = cls._CORE.from_json(json.dumps(doc["model"]))
        except ModelFormatError as exc:
            raise ModelFormatError(f"path: {os.fspath(path)!r}: {exc}") from None
        if single and model.n_outputs != 1:
            raise ModelFormatError(
                f"path: {os.fspath(path)!r}: single_output is true but the model has {model.n_outputs} outputs"
            )
        est = cls._from_file(model, doc)
        est._set_model(model, single)
        return est

    def _set_model(self, model, single: bool) -> None:
        raise NotImplementedError
