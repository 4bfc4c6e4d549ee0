"""Any regressor as the MPC's compensator (etmpc.compensator.Compensator), on the paper's problem.

Oracles: the native LSSVR path (a wrapper that delegates to the same LSSVR must give the same
plan and iteration count), IPOPT on the same compensated NLP, finite differences of the user's
own model, and the rollout of f + g."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from fixtures import UNICYCLE, paper_lssvr

import etmpc
from etmpc.experiments import paper

SETTING = paper.Setting()
T, N, REF = SETTING.dt, SETTING.horizon, [5.0, 8.0, np.pi]
STARTS = [[0.0, 0.0, 0.0], [-3.0, 2.0, 1.0], [4.0, -5.0, -2.0]]


@pytest.fixture(scope="module")
def lssvr():
    return paper_lssvr()


class Delegate:
    """Not an etmpc model: predict and jacobian delegated to one, and counted."""

    def __init__(self, model):
        self.model = model
        self.calls: dict[str, int] = {}

    def _count(self, name):
        self.calls[name] = self.calls.get(name, 0) + 1

    def predict(self, Z):
        self._count("predict")
        return self.model.predict(Z)

    def jacobian(self, z):
        self._count("jacobian")
        return self.model.jacobian(z)


class DelegateWithHessian(Delegate):
    def hessian(self, z, y):
        self._count("hessian")
        return self.model.hessian(z, y)


class DelegateBatched(DelegateWithHessian):
    """The horizon-at-once forms, built from the per-point ones."""

    def predict_batch(self, Z):
        self._count("predict_batch")
        return self.model.predict(Z)

    def jacobian_batch(self, Z):
        self._count("jacobian_batch")
        return np.array([self.model.jacobian(z) for z in Z])

    def hessian_batch(self, Z, Y):
        self._count("hessian_batch")
        return np.array([self.model.hessian(z, y) for z, y in zip(Z, Y)])


def same_solve(a, b, atol=1e-8):
    assert a.status == b.status == etmpc.Status.CONVERGED
    np.testing.assert_allclose(a.inputs, b.inputs, rtol=0, atol=atol)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=atol)


# --- the native path as the oracle -------------------------------------------------------------


@pytest.mark.parametrize("wrapper", [DelegateWithHessian, DelegateBatched])
def test_a_wrapper_of_an_lssvr_gives_the_native_plan_and_iteration_count(lssvr, wrapper):
    mpc = paper.mpc()
    for x0 in STARTS:
        native = mpc.solve(x0, REF, compensator=lssvr)
        g = wrapper(lssvr)
        mine = mpc.solve(x0, REF, compensator=g)
        same_solve(native, mine)
        np.testing.assert_allclose(mine.multipliers, native.multipliers, rtol=0, atol=1e-8)
        assert mine.iterations == native.iterations
        assert native.iterations >= 5  # a curved problem: one QP would prove nothing
        assert g.calls.get("hessian", 0) + g.calls.get("hessian_batch", 0) > 0
    # the horizon-at-once forms replace the per-stage calls: one call per SQP iteration
    if wrapper is DelegateBatched:
        # (one jacobian(z): the check of the Jacobian against predict at the first solve)
        assert g.calls.get("jacobian", 0) <= 1 and "hessian" not in g.calls
        assert g.calls["jacobian_batch"] <= mine.iterations + 1
    # the constructor's compensator and MPC.predict take it too
    by_default = paper.mpc(compensator=wrapper(lssvr)).solve(STARTS[0], REF)
    same_solve(mpc.solve(STARTS[0], REF, compensator=lssvr), by_default)
    np.testing.assert_allclose(
        mpc.predict(STARTS[0], by_default.inputs, compensator=wrapper(lssvr)), by_default.states, rtol=0, atol=1e-12
    )


def test_without_a_hessian_the_plan_is_the_same_and_a_given_hessian_is_used(lssvr):
    mpc = paper.mpc()
    for x0 in STARTS:
        native = mpc.solve(x0, REF, compensator=lssvr)
        g = Delegate(lssvr)
        differenced = mpc.solve(x0, REF, compensator=g)
        same_solve(native, differenced, atol=1e-6)
        assert differenced.iterations <= native.iterations + 3
        # the core's curvature came from differenced Jacobians: 2(n+m) more per stage
        assert g.calls["jacobian"] > 2 * 5 * N * (differenced.iterations - 1)

    # Negative control: a hessian that claims g is flat is used as given, and the SQP, without
    # g's curvature, no longer converges (from every start tried).
    class FlatHessian(Delegate):
        def hessian(self, z, y):
            return np.zeros((5, 5))

    for x0 in STARTS:
        flat = mpc.solve(x0, REF, compensator=FlatHessian(lssvr))
        assert flat.iterations > 3 * mpc.solve(x0, REF, compensator=lssvr).iterations


def test_a_fixed_size_lssvr_behind_a_wrapper_converges_like_the_native_one():
    # compensated() (no Hessian of g) ran 100 iterations without converging on this kind of fit
    Z, D = paper.pretraining_data(SETTING)
    g = etmpc.FixedSizeLSSVR(prototypes=120, gamma=0.2, c=1e4).fit(Z, D)
    mpc = paper.mpc()
    native = mpc.solve(STARTS[1], REF, compensator=g)
    wrapped = mpc.solve(STARTS[1], REF, compensator=Delegate(g))
    same_solve(native, wrapped, atol=1e-6)
    assert wrapped.iterations <= native.iterations + 3


# --- a user model with analytic derivatives ----------------------------------------------------


class CubicDrag:
    """A speed loss growing with v³ along the heading: g = −k T v³ (cos θ, sin θ, 0)."""

    def __init__(self, k=0.05, dt=T):
        self.kt = k * dt

    def predict(self, Z):
        Z = np.atleast_2d(Z)
        th, v = Z[:, 2], Z[:, 3]
        return -self.kt * v[:, None] ** 3 * np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)])

    def jacobian(self, z):
        th, v, kt = z[2], z[3], self.kt
        J = np.zeros((3, 5))
        J[0, 2], J[0, 3] = kt * v**3 * np.sin(th), -3 * kt * v**2 * np.cos(th)
        J[1, 2], J[1, 3] = -kt * v**3 * np.cos(th), -3 * kt * v**2 * np.sin(th)
        return J

    def hessian(self, z, y):
        th, v, kt = z[2], z[3], self.kt
        c, s = np.cos(th), np.sin(th)
        H = np.zeros((5, 5))
        H[2, 2] = kt * v**3 * (y[0] * c + y[1] * s)
        H[2, 3] = H[3, 2] = 3 * kt * v**2 * (y[0] * s - y[1] * c)
        H[3, 3] = -6 * kt * v * (y[0] * c + y[1] * s)
        return H

    def casadi(self, x, u):
        import casadi as ca

        return -self.kt * u[0] ** 3 * ca.vertcat(ca.cos(x[2]), ca.sin(x[2]), 0)


def test_the_analytic_models_derivatives_are_its_finite_differences():
    g, rng = CubicDrag(), np.random.default_rng(1)
    h = 1e-6
    for z in rng.uniform([-10, -10, -np.pi, -2, -2], [10, 10, np.pi, 2, 2], size=(5, 5)):
        E = np.eye(5) * h
        fd_jac = np.column_stack([(g.predict(z + e)[0] - g.predict(z - e)[0]) / (2 * h) for e in E])
        np.testing.assert_allclose(g.jacobian(z), fd_jac, atol=1e-8)
        y = rng.normal(size=3)
        fd_hess = np.column_stack([(g.jacobian(z + e).T @ y - g.jacobian(z - e).T @ y) / (2 * h) for e in E])
        np.testing.assert_allclose(g.hessian(z, y), fd_hess, atol=1e-7)


def test_an_analytic_model_gives_ipopts_plan_on_the_same_compensated_nlp():
    pytest.importorskip("casadi")
    from fixtures import Peer, PythonUnicycle

    g, sys = CubicDrag(), PythonUnicycle()
    opts = {k: UNICYCLE[k] for k in ("Q", "R", "P", "u_min", "u_max", "x_min", "x_max")}
    f = lambda x, u: x + T * _unicycle_rates(x, u) + g.casadi(x, u)  # noqa: E731
    ipopt = Peer("ipopt", f, 3, 2, N, **opts)
    mpc = paper.mpc()
    for x0 in STARTS[:2]:
        sol = mpc.solve(x0, REF, compensator=g)
        assert sol.status == etmpc.Status.CONVERGED
        # the plan is a rollout of f + g
        xs = [np.asarray(x0)]
        for u in sol.inputs:
            xs.append(sys.f(xs[-1], u) + g.predict(np.concatenate([xs[-1], u]))[0])
        np.testing.assert_allclose(sol.states, xs, rtol=0, atol=1e-12)
        # IPOPT from etmpc's plan stays there: the same KKT point of the same NLP
        cost, X, U, ok = ipopt.solve(x0, sol.states, sol.inputs, REF)
        assert ok
        np.testing.assert_allclose(U, sol.inputs, atol=1e-5)
        assert cost == pytest.approx(sol.cost, rel=1e-8)
        # and the drag matters: the nominal plan is a different one
        assert np.abs(mpc.solve(x0, REF, compensator=None).inputs - sol.inputs).max() > 1e-2


def _unicycle_rates(x, u):
    import casadi as ca

    return ca.vertcat(u[0] * ca.cos(x[2]), u[0] * ca.sin(x[2]), u[1])


# --- scikit-learn's Gaussian process -----------------------------------------------------------


class GaussianProcessCompensator:
    """A fitted GaussianProcessRegressor with a kernel C · RBF (normalize_y=False) as g: its
    posterior mean, and the mean's Jacobian from the kernel's derivative
    ∂k(z, xᵢ)/∂z = −k(z, xᵢ)(z − xᵢ)/ℓ² (for a whole horizon in one call: the MPC differences
    the Jacobians for the curvature, 2(n + m) points per stage)."""

    def __init__(self, gp):
        self.gp = gp
        self.X = gp.X_train_
        self.length = np.broadcast_to(gp.kernel_.k2.length_scale, (self.X.shape[1],))
        self.alpha = gp.alpha_.reshape(len(self.X), -1)

    def predict(self, Z):
        return self.gp.predict(np.asarray(Z)).reshape(len(Z), -1)

    def jacobian_batch(self, Z):
        Z = np.asarray(Z)
        diff = (Z[:, None, :] - self.X[None]) / self.length**2  # (N, l, d)
        K = self.gp.kernel_(Z, self.X)  # (N, l)
        return -np.einsum("il,lr,ild->ird", K, self.alpha, diff)  # (N, n, d)

    def jacobian(self, z):
        return self.jacobian_batch(np.asarray(z)[None, :])[0]

    def eps(self, Z, sigmas=3.0):
        """An error bound from the posterior: sigmas × the largest standard deviation over Z."""
        return sigmas * float(np.max(self.gp.predict(np.asarray(Z), return_std=True)[1]))


def test_a_gaussian_process_recipe_is_a_compensator():
    pytest.importorskip("sklearn")
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel

    Z, D = paper.pretraining_data(paper.Setting(pretrain_samples=150))
    kernel = ConstantKernel(0.01) * RBF(length_scale=[20, 20, 2, 4, 4])
    gp = GaussianProcessRegressor(kernel, alpha=1e-8, optimizer=None).fit(Z, D)
    g = GaussianProcessCompensator(gp)
    assert isinstance(g, etmpc.compensator.Compensator)
    # its Jacobian is the mean's finite differences
    h = 1e-6
    for z in Z[:3]:
        fd = np.column_stack([(g.predict([z + e])[0] - g.predict([z - e])[0]) / (2 * h) for e in np.eye(5) * h])
        np.testing.assert_allclose(g.jacobian(z), fd, atol=1e-7)
    mpc = paper.mpc()
    sol = mpc.solve(STARTS[0], REF, compensator=g)
    assert sol.status == etmpc.Status.CONVERGED
    np.testing.assert_allclose(mpc.predict(STARTS[0], sol.inputs, compensator=g), sol.states, rtol=0, atol=1e-12)
    # it learned the disturbance: its plan predicts the perturbed plant better than the nominal one
    plant = etmpc.Unicycle(dt=T, delta=SETTING.delta)
    nominal = mpc.solve(STARTS[0], REF, compensator=None)

    def plant_error(s):
        return np.abs(_plant_rollout(plant, s) - s.states).max()

    assert plant_error(sol) < 0.3 * plant_error(nominal)
    # the posterior's ε bounds the mean's error on held-out points
    Zh, Dh = paper.pretraining_data(paper.Setting(pretrain_samples=100, seed=1))
    held_out = np.abs(g.predict(Zh) - Dh).max()
    assert held_out <= g.eps(Zh) < 0.1


def _plant_rollout(plant, sol):
    xs = [sol.states[0]]
    for u in sol.inputs:
        xs.append(plant.f(xs[-1], u))
    return np.array(xs)


# --- the controller ----------------------------------------------------------------------------


def test_the_controller_takes_a_protocol_object_as_its_fixed_compensator(lssvr):
    plant = etmpc.Unicycle(dt=T, delta=SETTING.delta)
    runs = []
    for g in (lssvr, DelegateWithHessian(lssvr)):
        ctrl = etmpc.EventTriggeredMPC(paper.mpc(compensator=g), etmpc.PeriodicTrigger())
        runs.append(etmpc.simulate(plant, ctrl, [0, 0, 0], 8, REF))
    native, wrapped = runs
    np.testing.assert_allclose(wrapped.inputs, native.inputs, rtol=0, atol=1e-8)
    # its one-step errors are those of f + g (read by the controller through predict)
    np.testing.assert_allclose(wrapped.prediction_errors, native.prediction_errors, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(wrapped.solve_iterations, native.solve_iterations)


# --- bad input ---------------------------------------------------------------------------------


class WrongPredict(DelegateWithHessian):
    def predict(self, Z):
        return self.model.predict(Z)[:, :2]


class WrongJacobian(DelegateWithHessian):
    def jacobian(self, z):
        return self.model.jacobian(z)[:, :3]


class WrongHessian(DelegateWithHessian):
    def hessian(self, z, y):
        return np.zeros((5, 4))


class WrongJacobianBatch(DelegateBatched):
    def jacobian_batch(self, Z):
        return np.zeros((len(Z), 5, 3))


class NaNPredict(DelegateWithHessian):
    def predict(self, Z):
        return np.full((len(Z), 3), np.nan)


class NaNJacobian(DelegateWithHessian):
    def jacobian(self, z):
        J = self.model.jacobian(z)
        J[1, 1] = np.nan
        return J


class Raises(DelegateWithHessian):
    def jacobian(self, z):
        raise KeyError("user bug")


class NoJacobian:
    def predict(self, Z):
        return np.zeros((len(Z), 3))


BadShape = etmpc.InvalidArgumentError


@pytest.mark.parametrize(
    "bad, error, message",
    [
        (WrongPredict, BadShape, r"compensator\.predict returned shape \(20, 2\), expected \(20, 3\)"),
        (WrongJacobian, BadShape, r"compensator\.jacobian returned shape \(3, 3\), expected \(3, 5\)"),
        (WrongHessian, BadShape, r"compensator\.hessian returned shape \(5, 4\), expected \(5, 5\)"),
        (
            WrongJacobianBatch,
            BadShape,
            r"compensator\.jacobian_batch returned shape \(20, 5, 3\), expected \(20, 3, 5\)",
        ),
        (NaNPredict, etmpc.NumericalError, r"compensator\.predict returned NaN or infinite values"),
        (NaNJacobian, etmpc.NumericalError, r"compensator\.jacobian returned NaN or infinite values"),
        (Raises, KeyError, "user bug"),
    ],
)
def test_a_bad_compensator_is_named_and_leaves_the_mpc_as_it_was(lssvr, bad, error, message):
    mpc = paper.mpc()
    before = mpc.solve(STARTS[1], REF, compensator=lssvr)
    with pytest.raises(error, match=message) as info:
        mpc.solve(STARTS[1], REF, compensator=bad(lssvr))
    if error is KeyError:  # the user's exception as it was, with a note naming the method
        assert any("compensator.jacobian" in note for note in getattr(info.value, "__notes__", []))
    after = mpc.solve(STARTS[1], REF, compensator=lssvr)
    same_solve(before, after, atol=0)
    assert after.iterations == before.iterations


def test_an_object_without_the_protocol_is_refused_where_it_is_given(lssvr):
    with pytest.raises(etmpc.InvalidArgumentError, match=r"^compensator: .*NoJacobian has no jacobian"):
        paper.mpc(compensator=NoJacobian())
    mpc = paper.mpc()
    for call in (
        lambda: mpc.solve(STARTS[0], REF, compensator=NoJacobian()),
        lambda: mpc.predict(STARTS[0], np.zeros((3, 2)), compensator=object()),
    ):
        with pytest.raises(etmpc.InvalidArgumentError, match=r"^compensator: .*has no"):
            call()
    # the core refuses it too, whoever calls it
    with pytest.raises(etmpc.InvalidArgumentError, match=r"^compensator: .*has no jacobian"):
        mpc._core.solve([0.0] * 3, REF, compensator=NoJacobian())
    same_solve(mpc.solve(STARTS[0], REF, compensator=lssvr), paper.mpc().solve(STARTS[0], REF, compensator=lssvr), 0)


def test_lssvr_hessian_is_the_finite_differences_of_its_jacobian(lssvr):
    rng, h = np.random.default_rng(2), 1e-5
    for z in paper.pretraining_data(SETTING)[0][:4]:
        y = rng.normal(size=3)
        fd = np.column_stack(
            [(lssvr.jacobian(z + e).T @ y - lssvr.jacobian(z - e).T @ y) / (2 * h) for e in np.eye(5) * h]
        )
        H = lssvr.hessian(z, y)
        np.testing.assert_allclose(H, fd, atol=1e-6 * max(1.0, np.abs(H).max()))
        np.testing.assert_array_equal(H, H.T)
    with pytest.raises(etmpc.InvalidArgumentError, match="^y: needs 3 finite weights"):
        lssvr.hessian(z, [1.0, 2.0])


def test_the_equilibrium_input_takes_a_protocol_object(lssvr):
    system = etmpc.Unicycle(dt=T)
    native = etmpc.equilibrium_input(system, REF, lssvr, u_min=UNICYCLE["u_min"], u_max=UNICYCLE["u_max"])
    wrapped = etmpc.equilibrium_input(system, REF, Delegate(lssvr), u_min=UNICYCLE["u_min"], u_max=UNICYCLE["u_max"])
    np.testing.assert_allclose(wrapped, native, rtol=0, atol=1e-12)
    nominal = etmpc.equilibrium_input(system, REF, u_min=UNICYCLE["u_min"], u_max=UNICYCLE["u_max"])
    assert np.abs(native - nominal).max() > 1e-3  # g moves it


def test_a_single_output_regressors_1d_outputs_are_taken():
    # LSSVR fit on 1-D y predicts (k,): the 1-D forms are accepted for one output
    rng = np.random.default_rng(4)
    Z = rng.uniform([-2, -1], [2, 1], size=(80, 2))
    g = etmpc.LSSVR(gamma=0.5, c=1e4).fit(Z, 0.2 * np.sin(Z[:, 0]) * Z[:, 1])
    assert g.predict(Z[:3]).shape == (3,)
    mpc = etmpc.MPC(
        etmpc.LinearSystem([[1.0]], [[0.2]]), horizon=10, Q=[[1.0]], R=[[0.1]], P=[[1.0]], u_min=[-1], u_max=[1]
    )
    native = mpc.solve([1.5], [0.0], compensator=g)
    wrapped = mpc.solve([1.5], [0.0], compensator=DelegateWithHessian(g))
    same_solve(native, wrapped)
    assert wrapped.iterations == native.iterations > 1  # curved: an SQP, not one QP


# --- a learner of your own in the loop ----------------------------------------------------------


class LearningDelegate(Delegate):
    """A learner that is not an etmpc model: an OnlineLSSVR behind the protocol (no hessian:
    the core differences its Jacobians), learning through update/extend/clear."""

    def __init__(self, model, learn=True):
        super().__init__(model)
        self.learn = learn

    @property
    def n_samples_(self):
        return self.model.n_samples_

    def update(self, z, d):
        self._count("update")
        if self.learn:
            self.model.update(z, d)

    def extend(self, Z, D):
        self.model.extend(Z, D)

    def clear(self):
        self.model.clear()


def _learned_run(learner, steps=10):
    Z, D = paper.pretraining_data(SETTING)
    plant = etmpc.Unicycle(dt=T, delta=SETTING.delta)
    ctrl = etmpc.EventTriggeredMPC(paper.mpc(), etmpc.PeriodicTrigger(), learner=learner, pretrain=(Z[:60], D[:60]))
    return etmpc.simulate(plant, ctrl, [0, 0, 0], steps, REF)


def test_a_learner_behind_the_protocol_learns_in_the_loop_like_the_native_one():
    native = _learned_run(etmpc.OnlineLSSVR(window=80, gamma=0.2, c=1e4))
    wrapper = LearningDelegate(etmpc.OnlineLSSVR(window=80, gamma=0.2, c=1e4))
    wrapped = _learned_run(wrapper)
    assert wrapper.calls["update"] == 10 and wrapper.model.n_samples_ == 70  # 60 pre-trained + 10 steps
    # the same plans (to the differenced Hessian's accuracy: 2e-14 measured), so the same one-step errors
    np.testing.assert_allclose(wrapped.inputs, native.inputs, rtol=0, atol=1e-8)
    np.testing.assert_allclose(wrapped.disturbance_predicted, native.disturbance_predicted, rtol=0, atol=1e-8)
    # Negative control: a learner that drops its updates predicts the plant worse than one that learns.
    frozen = _learned_run(LearningDelegate(etmpc.OnlineLSSVR(window=80, gamma=0.2, c=1e4), learn=False))
    err = lambda r: np.linalg.norm(r.disturbance - r.disturbance_predicted, axis=1)[3:].mean()  # noqa: E731
    assert err(frozen) > 5 * err(wrapped)  # 17x measured


def test_a_learner_without_the_learning_methods_is_named():
    class PredictOnly(Delegate):
        n_samples_ = 0

    mpc = paper.mpc()
    with pytest.raises(etmpc.InvalidArgumentError, match="^learner: .*PredictOnly has no update, extend, clear"):
        etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), learner=PredictOnly(None))
    with pytest.raises(etmpc.InvalidArgumentError, match="^learner: .* has no predict, jacobian, update"):
        etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), learner=object())


class FlippedDrag(CubicDrag):
    """CubicDrag with its Jacobian's sign wrong: a researcher's such model converged silently."""

    def jacobian(self, z):
        return -super().jacobian(z)


def test_a_jacobian_that_is_not_its_predictions_derivative_warns_once():
    mpc = paper.mpc()
    wrong = FlippedDrag()
    with pytest.warns(etmpc.errors.EtmpcWarning, match=r"FlippedDrag.jacobian\(z\) differs from central differences"):
        mpc.solve(STARTS[0], REF, compensator=wrong)
    with warnings.catch_warnings():
        warnings.simplefilter("error", etmpc.errors.EtmpcWarning)
        mpc.solve(STARTS[1], REF, compensator=wrong)  # once per object
        mpc.solve(STARTS[0], REF, compensator=CubicDrag())  # the negative control: a right one
        mpc.solve_multistart(STARTS[0], REF, compensator=CubicDrag())
    with pytest.warns(etmpc.errors.EtmpcWarning, match="differs from central differences"):
        mpc.solve_multistart(STARTS[0], REF, compensator=FlippedDrag())
