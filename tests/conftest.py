import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("default", max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("default")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def rbf(A, B, gamma):
    sq = ((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)
    return np.exp(-gamma * sq)


def laplacian(A, B, gamma):
    return np.exp(-gamma * np.sqrt(((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)))


KERNELS = {"rbf": rbf, "laplacian": laplacian}


def dense_kkt(X, Y, kernel, gamma, c):
    """Solves the full bordered system [0 1ᵀ; 1 K + I/c][b; α] = [0; Y] with numpy."""
    n = X.shape[0]
    K = KERNELS[kernel](X, X, gamma)
    M = np.zeros((n + 1, n + 1))
    M[0, 1:] = M[1:, 0] = 1.0
    M[1:, 1:] = K + np.eye(n) / c
    rhs = np.vstack([np.zeros((1, Y.shape[1])), Y])
    sol = np.linalg.solve(M, rhs)
    return sol[1:], sol[0]


def standardize(X):
    mean = X.mean(0)
    sd = X.std(0)
    sd[sd <= 1e-12 * np.maximum(np.abs(mean), 1.0)] = 1.0
    return (X - mean) / sd, mean, sd
