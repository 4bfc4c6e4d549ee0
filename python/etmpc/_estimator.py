"""scikit-learn estimator conventions without importing scikit-learn at import time.

`get_params` / `set_params` / `score` / tags follow sklearn's protocol, so `sklearn.base.clone`,
pipelines and `GridSearchCV` accept etmpc estimators; sklearn itself is imported only when one of
its tools asks for the tags.
"""

from __future__ import annotations

import inspect

import numpy as np

from .errors import InvalidArgumentError


class RegressorBase:
    """Keyword-only constructor parameters, sklearn-style."""

    _estimator_type = "regressor"

    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p.name for p in sig.parameters.values() if p.name != "self" and p.kind != p.VAR_KEYWORD]

    def get_params(self, deep: bool = True) -> dict:
        """The constructor's parameters (scikit-learn's protocol).

        Parameters
        ----------
        deep : bool, default True
            Accepted for scikit-learn; there are no nested estimators.

        Returns
        -------
        dict
            Parameter name → value.
        """
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params):
        """Sets constructor parameters (scikit-learn's protocol); refit to use them.

        Parameters
        ----------
        **params
            Parameter name → new value.

        Returns
        -------
        object
            self.

        Raises
        ------
        InvalidArgumentError
            An unknown parameter name.
        """
        valid = self._param_names()
        for name, value in params.items():
            if name not in valid:
                raise InvalidArgumentError(
                    f"{name}: invalid parameter for {type(self).__name__}; valid parameters are {valid}"
                )
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        sig = inspect.signature(type(self).__init__)
        shown = []
        for name in self._param_names():
            value, default = getattr(self, name), sig.parameters[name].default
            if not (value is default or (np.isscalar(value) and np.isscalar(default) and value == default)):
                shown.append(f"{name}={value!r}")
        return f"{type(self).__name__}({', '.join(shown)})"

    def predict(self, X) -> np.ndarray:
        """The prediction at each row of X (implemented by the estimator)."""
        raise NotImplementedError

    def score(self, X, y, sample_weight=None) -> float:
        """The coefficient of determination R² of the prediction, averaged uniformly over outputs.

        Parameters
        ----------
        X : array_like, shape (k, d)
            The points.
        y : array_like, shape (k,) or (k, n_outputs)
            The true targets.
        sample_weight : array_like of shape (k,), optional
            Weights of the samples.

        Returns
        -------
        float
            R² (1 is a perfect fit; 0 is the mean's).
        """
        y = np.asarray(y, dtype=np.float64)
        pred = np.asarray(self.predict(X), dtype=np.float64).reshape(y.shape)
        w = None if sample_weight is None else np.asarray(sample_weight, dtype=np.float64)
        y2, p2 = y.reshape(len(y), -1), pred.reshape(len(y), -1)
        mean = np.average(y2, axis=0, weights=w)
        ss_res = np.average((y2 - p2) ** 2, axis=0, weights=w)
        ss_tot = np.average((y2 - mean) ** 2, axis=0, weights=w)
        with np.errstate(divide="ignore", invalid="ignore"):
            r2 = np.where(ss_tot > 0, 1.0 - ss_res / ss_tot, np.where(ss_res > 0, 0.0, 1.0))
        return float(np.mean(r2))

    def __sklearn_tags__(self):
        from sklearn.utils import InputTags, RegressorTags, Tags, TargetTags

        return Tags(
            estimator_type="regressor",
            target_tags=TargetTags(required=True, multi_output=True, single_output=True),
            transformer_tags=None,
            classifier_tags=None,
            regressor_tags=RegressorTags(),
            input_tags=InputTags(allow_nan=False),
        )
