"""The compensator protocol's first part: any regressor with predict/jacobian enters the MPC as
f + g through etmpc.compensator.compensated, checked against the native LSSVR path and a system
written by hand."""

import numpy as np
import pytest

import etmpc
from etmpc.compensator import Compensator, compensated

A = np.array([[1.0, 0.1], [0.0, 1.0]])
B = np.array([[0.05], [1.0]])
BASE = etmpc.LinearSystem(A, B)
SETUP = dict(horizon=10, Q=np.eye(2), R=0.1 * np.eye(1), P=np.eye(2), u_min=[-1], u_max=[1])


def d(x):
    return 0.05 * np.array([np.sin(2 * x[0]), 1 - np.cos(2 * x[0])])


class Analytic:
    """A user model with an analytic Jacobian (the plant's disturbance itself)."""

    def predict(self, Z):
        return np.array([d(z[:2]) for z in np.atleast_2d(Z)])

    def jacobian(self, z):
        c = 0.1 * np.array([np.cos(2 * z[0]), np.sin(2 * z[0])])
        return np.column_stack([c, np.zeros(2), np.zeros(2)])


class ByHand:
    nx, nu = 2, 1

    def f(self, x, u):
        return A @ x + B @ u + d(x)

    def jacobians(self, x, u):
        return A + Analytic().jacobian(np.concatenate([x, u]))[:, :2], B


class Foreign:
    """An object that is not an etmpc model: it only delegates predict and jacobian."""

    def __init__(self, model):
        self.model = model

    def predict(self, Z):
        return self.model.predict(Z)

    def jacobian(self, z):
        return self.model.jacobian(z)


def test_a_user_model_equals_the_same_model_written_as_a_system():
    assert isinstance(Analytic(), Compensator)
    a = etmpc.MPC(compensated(BASE, Analytic()), **SETUP).solve([3.0, 0.0], [0.0, 0.0])
    b = etmpc.MPC(ByHand(), **SETUP).solve([3.0, 0.0], [0.0, 0.0])
    assert a.success and b.success
    np.testing.assert_allclose(a.inputs, b.inputs, atol=1e-7)


def test_a_foreign_regressor_gives_the_native_prediction_model(rng):
    # The model f + g and its Jacobians equal the native path's; the solves are not compared: without
    # g's Hessian the SQP on this fit ran 100 iterations without converging (6-11 natively).
    Z = rng.uniform([-4, -2, -1], [4, 2, 1], size=(80, 3))
    D = np.array([d(z[:2]) for z in Z])
    g = etmpc.FixedSizeLSSVR(prototypes=80, gamma=0.5, c=1e3).fit(Z, D)
    native = etmpc.MPC(BASE, **SETUP, compensator=g)
    sys = compensated(BASE, Foreign(g))
    X, U = Z[:6, :2], Z[:6, 2:]
    np.testing.assert_allclose(sys.f_batch(X, U), [sys.f(x, u) for x, u in zip(X, U)], atol=1e-12)
    np.testing.assert_allclose(native.predict(X[0], U[:1]), [X[0], sys.f(X[0], U[0])], atol=1e-12)
    for x, u in zip(X, U):
        Af, Bf = sys.jacobians(x, u)
        J = g.jacobian(np.concatenate([x, u]))
        np.testing.assert_allclose(Af, A + J[:, :2], atol=1e-14)
        np.testing.assert_allclose(Bf, B + J[:, 2:], atol=1e-14)


def test_a_compensator_without_the_protocol_or_with_wrong_shapes_is_named():
    class NoJacobian:
        def predict(self, Z):
            return np.zeros((len(Z), 2))

    with pytest.raises(etmpc.InvalidArgumentError, match="^compensator:.*jacobian"):
        compensated(BASE, NoJacobian())

    class WrongShape(Analytic):
        def jacobian(self, z):
            return np.zeros((3, 3))

    with pytest.raises(etmpc.InvalidArgumentError, match="^compensator: jacobian returned shape"):
        compensated(BASE, WrongShape()).jacobians(np.zeros(2), np.zeros(1))
