"""scikit-learn conventions: clone, pipelines, grid search, the estimator checks."""

import numpy as np
import pytest

import etmpc

sklearn = pytest.importorskip("sklearn")
from sklearn.base import clone  # noqa: E402
from sklearn.kernel_ridge import KernelRidge  # noqa: E402
from sklearn.model_selection import GridSearchCV  # noqa: E402
from sklearn.pipeline import make_pipeline  # noqa: E402
from sklearn.preprocessing import StandardScaler  # noqa: E402


def test_clone_copies_parameters_not_fit(rng):
    m = etmpc.LSSVR(kernel="laplacian", gamma=0.2, c=5.0, standardize=False).fit(rng.normal(size=(10, 2)), np.ones(10))
    c = clone(m)
    assert c.get_params() == m.get_params()
    assert not hasattr(c, "alpha_")


def test_pipeline_and_grid_search(rng):
    X = rng.uniform(-2, 2, size=(120, 2))
    y = np.sin(X[:, 0]) * X[:, 1] + 0.01 * rng.normal(size=120)
    pipe = make_pipeline(StandardScaler(), etmpc.LSSVR(standardize=False))
    pipe.fit(X, y)
    assert pipe.score(X, y) > 0.99
    search = GridSearchCV(etmpc.LSSVR(), {"gamma": [0.01, 0.5], "c": [1.0, 1e3]}, cv=3)
    search.fit(X, y)
    assert search.best_params_ == {"gamma": 0.5, "c": 1e3}
    assert search.best_estimator_.score(X, y) > 0.99


def test_without_bias_large_c_matches_kernel_ridge_residual_shape(rng):
    # KernelRidge has no bias: on centred targets with a tiny bias the two agree closely.
    X = rng.uniform(-2, 2, size=(60, 2))
    y = np.sin(X[:, 0]) + X[:, 1]
    y = y - y.mean()
    ours = etmpc.LSSVR(gamma=0.5, c=100.0, standardize=False).fit(X, y)
    kr = KernelRidge(kernel="rbf", gamma=0.5, alpha=1 / 100.0).fit(X, y)
    Xt = rng.uniform(-2, 2, size=(30, 2))
    assert np.max(np.abs(ours.predict(Xt) - kr.predict(Xt))) < 0.05


def test_score_is_r2(rng):
    from sklearn.metrics import r2_score

    X = rng.normal(size=(40, 3))
    Y = rng.normal(size=(40, 2))
    m = etmpc.LSSVR(c=1.0).fit(X, Y)
    assert m.score(X, Y) == pytest.approx(r2_score(Y, m.predict(X)))


# Checks that do not apply, with the reason.
EXPECTED_FAILED_CHECKS = {
    "check_estimators_unfitted": (
        "raises etmpc.NotFittedError (a ValueError and AttributeError, as sklearn's is) rather "
        "than sklearn.exceptions.NotFittedError, so that importing etmpc does not import sklearn"
    ),
}


def test_check_estimator():
    from sklearn.utils.estimator_checks import check_estimator

    results = check_estimator(etmpc.LSSVR(), expected_failed_checks=EXPECTED_FAILED_CHECKS, on_fail=None)
    failed = {r["check_name"]: str(r["exception"]) for r in results if r["status"] == "failed"}
    assert failed == {}
    xfailed = {r["check_name"] for r in results if r["status"] == "xfail"}
    assert xfailed <= set(EXPECTED_FAILED_CHECKS)


@pytest.mark.filterwarnings("ignore:prototypes:etmpc.errors.EtmpcWarning")  # its data sets have fewer rows than M = 500
def test_check_estimator_fixed_size():
    from sklearn.utils.estimator_checks import check_estimator

    est = etmpc.FixedSizeLSSVR()
    results = check_estimator(est, expected_failed_checks=EXPECTED_FAILED_CHECKS, on_fail=None)
    failed = {r["check_name"]: str(r["exception"]) for r in results if r["status"] == "failed"}
    assert failed == {}
    xfailed = {r["check_name"] for r in results if r["status"] == "xfail"}
    assert xfailed <= set(EXPECTED_FAILED_CHECKS)


@pytest.mark.filterwarnings("ignore:prototypes:etmpc.errors.EtmpcWarning")  # gamma = 0.01 needs few prototypes
def test_fixed_size_clone_and_grid_search(rng):
    X = rng.uniform(-2, 2, size=(150, 2))
    y = np.sin(X[:, 0]) * X[:, 1]
    m = etmpc.FixedSizeLSSVR(prototypes=30, gamma=0.3).fit(X, y)
    c = clone(m)
    assert c.get_params() == m.get_params() and c.n_samples_ == 0
    search = GridSearchCV(etmpc.FixedSizeLSSVR(prototypes=40), {"gamma": [0.01, 0.5], "c": [1.0, 1e3]}, cv=3)
    search.fit(X, y)
    assert search.best_params_ == {"gamma": 0.5, "c": 1e3}
