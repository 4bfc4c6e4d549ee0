"""Faults of the solver, the online learner and the controller (issue 22): user exceptions and
Ctrl-C reach the caller, a huge sample cannot poison the window, a failed step can be retried
with a new measurement, concurrent use is an error, and callbacks' errors say where they came
from."""

import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pytest
from fixtures import UNICYCLE, PythonUnicycle

import etmpc

X0, R = [4, 7, 3], [5, 8, np.pi]


# --- 1. what user code raises ends the solve ------------------------------------------------------


class RaisesAtCall(PythonUnicycle):
    """f raises at its k-th call (counted over f and f's rows in a horizon evaluation)."""

    def __init__(self, k):
        self.k, self.calls = k, 0

    def f(self, x, u):
        self.calls += 1
        if self.calls == self.k:
            raise LookupError(f"injected at call {self.k}")
        return super().f(x, u)


def test_an_exception_at_any_f_call_of_a_solve_reaches_the_caller_unchanged():
    calls = RaisesAtCall(0)
    etmpc.MPC(calls, **UNICYCLE).solve(X0, R)
    total = calls.calls
    assert total > 40  # the rollout, the line-search trials and the final rollout
    # Every call of the solve, the line search's trial points among them (which used to swallow it).
    for k in range(1, total + 1):
        mpc = etmpc.MPC(RaisesAtCall(k), **UNICYCLE)
        with pytest.raises(LookupError) as info:
            mpc.solve(X0, R)
        assert info.value.args == (f"injected at call {k}",)


def test_a_nan_trial_point_is_still_only_rejected():
    """The negative control of the test above: NaN (not an exception) from a trial point is a
    rejected step, as before."""

    class NanTrial(PythonUnicycle):
        calls = 0

        def f(self, x, u):
            NanTrial.calls += 1
            out = super().f(x, u)
            return out * np.nan if 25 <= NanTrial.calls < 45 else out

    sol = etmpc.MPC(NanTrial(), **UNICYCLE).solve(X0, R)
    ref = etmpc.MPC(PythonUnicycle(), **UNICYCLE).solve(X0, R)
    assert sol.success and sol.cost == pytest.approx(ref.cost, rel=1e-8)


SLOW_SOLVES = textwrap.dedent(
    """
    import sys, time, numpy as np, etmpc
    kind = sys.argv[1]
    if kind == "builtin":
        # a long horizon from far away: one solve takes about a second (0.3 s at N = 1500 was
        # too short for the negative control below on an idle machine)
        system, N = etmpc.Unicycle(dt=0.05), 5000
    else:
        class Slow:
            nx, nu, dt = 3, 2, 0.2
            def f(self, x, u):
                time.sleep(0.02)
                return x + self.dt * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])
            def jacobians(self, x, u):
                t, s, c = self.dt, np.sin(x[2]), np.cos(x[2])
                return (np.array([[1, 0, -t * u[0] * s], [0, 1, t * u[0] * c], [0, 0, 1]]),
                        np.array([[t * c, 0], [t * s, 0], [0, t]]))
        system, N = Slow(), 40
    mpc = etmpc.MPC(system, horizon=N, Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3),
                    u_min=[-2, -2], u_max=[2, 2])
    print("ready", flush=True)
    start = time.perf_counter()
    try:
        while True:
            mpc.solve([0, 0, 0], [5, 8, np.pi])
            print("solved", time.perf_counter() - start, flush=True)
    except KeyboardInterrupt:
        print("interrupted", time.perf_counter() - start, flush=True)
    """
)


@pytest.mark.parametrize("kind", ["builtin", "python"])
def test_ctrl_c_interrupts_a_solve_at_once(kind, tmp_path):
    script = tmp_path / "slow.py"
    script.write_text(SLOW_SOLVES)
    proc = subprocess.Popen([sys.executable, str(script), kind], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        sent = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=60)
        waited = time.perf_counter() - sent
    finally:
        proc.kill()
    lines = out.split()
    # No solve finished before the interrupt (the negative control: a solve lasts longer than
    # the 0.5 s wait), and the interrupt came within a fraction of a second, not at the solve's end.
    assert "solved" not in lines and "interrupted" in lines, out
    assert waited < 1.0, waited


# --- the per-call mode does not leak (issue 21) --------------------------------------------------


def test_a_solve_that_raises_with_another_mode_leaves_the_mpc_s_mode_alone():
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **UNICYCLE)
    with pytest.raises(etmpc.NotFittedError):
        mpc.solve(X0, R, mode="rti", compensator=etmpc.OnlineLSSVR(window=50))
    assert mpc.solve(X0, R).status is etmpc.Status.CONVERGED
    assert mpc.solve(X0, R, mode="rti").status is etmpc.Status.RTI


@pytest.mark.parametrize("mode", [3, None.__class__, b"sqp"])
def test_a_mode_that_is_not_a_string_is_named(mode):
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **UNICYCLE)
    with pytest.raises(etmpc.InvalidTypeError, match="^mode:"):
        mpc.solve(X0, R, mode=mode)
    with pytest.raises(etmpc.InvalidTypeError, match="^mode:"):
        etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, "mode": mode})


def test_a_horizon_beyond_any_integer_type_is_named():
    with pytest.raises(etmpc.InvalidArgumentError, match="^horizon: .* too large"):
        etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, "horizon": 2**64})


# --- 2. a huge sample cannot poison the window ---------------------------------------------------


def test_an_update_that_would_overflow_the_window_is_refused_and_changes_nothing():
    rng = np.random.default_rng(0)
    Z, D = rng.normal(size=(80, 3)), rng.normal(size=(80, 2))
    w = etmpc.OnlineLSSVR(window=50)
    w.extend(Z[:30], D[:30])
    before = w.predict(Z[:5])
    with pytest.raises(etmpc.InvalidArgumentError, match=r"^y: .*too large"):
        w.update([0.0, 0.0, 0.0], [1e308, 1e308])
    # the window as before the update (restored by a refactor of the same samples)
    assert w.n_samples_ == 30
    np.testing.assert_allclose(w.predict(Z[:5]), before, rtol=1e-12, atol=1e-13)
    # and it goes on as a window that never saw it: equal to a fresh fit on its last 50 rows
    w.extend(Z[30:], D[30:])
    fresh = etmpc.LSSVR(standardize=False, gamma=w.gamma, c=w.c).fit(Z[-50:], D[-50:])
    np.testing.assert_allclose(w.predict(Z[:5]), fresh.predict(Z[:5]), rtol=1e-8, atol=1e-10)


def test_a_huge_but_harmless_sample_leaves_the_window_finite_once_it_has_left():
    """1e150 is not refused (its α stays finite); 60 updates later the window is finite again."""
    rng = np.random.default_rng(1)
    Z, D = rng.normal(size=(70, 3)), rng.normal(size=(70, 2))
    w = etmpc.OnlineLSSVR(window=50)
    w.update(Z[0], [1e150, 1e150])
    w.extend(Z[1:61], D[1:61])
    assert np.all(np.isfinite(w.predict(Z[:5])))
    fresh = etmpc.LSSVR(standardize=False, gamma=w.gamma, c=w.c).fit(Z[11:61], D[11:61])
    np.testing.assert_allclose(w.predict(Z[:5]), fresh.predict(Z[:5]), rtol=1e-6, atol=1e-9)


# --- 4. a failed step, then a new measurement ----------------------------------------------------


def _unicycle_controller(system, learner=None):
    mpc = etmpc.MPC(system, **UNICYCLE)
    return etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=3), learner=learner)


def test_after_a_step_whose_solve_raised_the_next_step_takes_a_new_measurement():
    class FailsOnce(PythonUnicycle):
        armed = False

        def f(self, x, u):
            if FailsOnce.armed:
                FailsOnce.armed = False
                raise ConnectionError("sensor bus")
            return super().f(x, u)

    plant = etmpc.Unicycle(dt=0.2)
    ctrl = _unicycle_controller(FailsOnce())
    ctrl.reset(R)
    x = np.array([0.0, 0.0, 0.0])
    for _ in range(3):
        x = plant.f(x, ctrl.step(x))
    FailsOnce.armed = True  # the step at k = 3 solves (every third step) and its solve raises
    with pytest.raises(ConnectionError):
        ctrl.step(x)
    x_new = plant.f(x, [0.5, 0.0])  # the plant moved on meanwhile
    u = ctrl.step(x_new)
    x_next = plant.f(x_new, u)
    ctrl.observe(x_next)
    res = ctrl.result()
    assert u.shape == (2,) and res.states.shape == (5, 3) and res.inputs.shape == (4, 2)
    np.testing.assert_array_equal(res.states[-2], x_new)
    # the retried step solved (the failed step's decision), from the new measurement
    assert res.triggered.tolist() == [True, False, False, True]
    # every record of the run is as long as an undisturbed run's of the same length
    plain = _unicycle_controller(etmpc.Unicycle(dt=0.2))
    same = etmpc.simulate(plant, plain, [0, 0, 0], 4, R)
    for name, value in vars(same).items():
        if isinstance(value, np.ndarray) and value.ndim >= 1 and name not in ("reference", "u_min", "u_max"):
            assert getattr(res, name).shape == value.shape, name
    # a state other than the newest is still refused when nothing failed
    with pytest.raises(etmpc.InvalidArgumentError, match="^x: differs from the state observed last"):
        ctrl.step(x_next + 1)


# --- 8. one controller, two threads ---------------------------------------------------------------


def test_a_controller_used_from_two_threads_at_once_is_an_error_not_a_mixed_run():
    started, release = threading.Event(), threading.Event()

    def plant(x, u):
        started.set()
        release.wait(10)
        return etmpc.Unicycle(dt=0.2).f(x, u)

    ctrl = _unicycle_controller(etmpc.Unicycle(dt=0.2))
    out = {}
    worker = threading.Thread(target=lambda: out.setdefault("res", etmpc.simulate(plant, ctrl, [0, 0, 0], 3, R)))
    worker.start()
    assert started.wait(10)
    try:
        for call in (lambda: ctrl.reset([1, 1, 0]), lambda: ctrl.step([0, 0, 0]), ctrl.result):
            with pytest.raises(etmpc.ConcurrentUseError, match="another thread"):
                call()
        with pytest.raises(etmpc.ConcurrentUseError):
            etmpc.simulate(etmpc.Unicycle(dt=0.2), ctrl, [0, 0, 0], 3, R)
    finally:
        release.set()
        worker.join(30)
    alone = etmpc.simulate(etmpc.Unicycle(dt=0.2), _unicycle_controller(etmpc.Unicycle(dt=0.2)), [0, 0, 0], 3, R)
    np.testing.assert_array_equal(out["res"].states, alone.states)
    # once the run is over, the controller is free again (from any thread)
    assert etmpc.simulate(etmpc.Unicycle(dt=0.2), ctrl, [0, 0, 0], 2, R).states.shape == (3, 3)


# --- 10. errors with their context -----------------------------------------------------------------


@pytest.mark.parametrize("bad", [lambda x: np.array([np.nan, 0.0]), lambda x: np.zeros(3)])
def test_a_bad_terminal_controller_is_named_with_its_step_and_the_partial_run(bad):
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, "horizon": 3})
    ctrl = etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=10), terminal_controller=bad)
    with pytest.raises(etmpc.SimulationError, match=r"^step 3: .*terminal_controller: h\(x\) returned") as info:
        etmpc.simulate(etmpc.Unicycle(dt=0.2), ctrl, [0, 0, 0], 6, R)
    assert info.value.result is not None and info.value.result.inputs.shape == (3, 2)


class ScalarInputSystem:
    """x⁺ = A x + B u with one input; `b` sets what jacobians returns as B."""

    nx, nu = 2, 1

    def __init__(self, b=None, only_a=False):
        self.b, self.only_a = b, only_a

    def f(self, x, u):
        return np.array([x[0] + 0.1 * x[1], x[1] + 0.1 * u[0]])

    def jacobians(self, x, u):
        A = np.array([[1.0, 0.1], [0.0, 1.0]])
        return A if self.only_a else (A, np.array([[0.0], [0.1]]) if self.b is None else self.b)


def _scalar_mpc(system):
    return etmpc.MPC(system, horizon=5, Q=np.eye(2), R=[[1.0]], P=np.eye(2), u_min=[-1], u_max=[1])


def test_a_b_of_the_wrong_shape_is_told_the_shapes_that_work():
    with pytest.raises(etmpc.InvalidArgumentError, match=r"returned shape \(1, 2\), expected \(2,\) or \(2, 1\)"):
        _scalar_mpc(ScalarInputSystem(b=np.array([[0.0, 0.1]]))).solve([1, 0], [0, 0])


def test_jacobians_returning_only_a_is_told_a_tuple_is_wanted():
    with pytest.raises(etmpc.InvalidArgumentError, match=r"system\.jacobians must return a tuple of 2 arrays, got"):
        _scalar_mpc(ScalarInputSystem(only_a=True)).solve([1, 0], [0, 0])
    assert _scalar_mpc(ScalarInputSystem()).solve([1, 0], [0, 0]).success  # the control


def test_a_plant_returning_a_column_or_a_list_is_taken_as_the_mpc_takes_it():
    system = ScalarInputSystem()
    ctrl = etmpc.EventTriggeredMPC(_scalar_mpc(system), etmpc.PeriodicTrigger(every=2))
    plain = etmpc.simulate(system, ctrl, [1, 0], 4, [0, 0])
    for wrap in (lambda v: v.reshape(-1, 1), lambda v: v.tolist()):
        res = etmpc.simulate(lambda x, u, w=wrap: w(system.f(x, u)), ctrl, [1, 0], 4, [0, 0])
        np.testing.assert_array_equal(res.states, plain.states)


# --- 11. lenient inputs ----------------------------------------------------------------------------


@pytest.mark.parametrize("nx", [2.7, "2", True])
def test_a_python_system_s_dimensions_must_be_integers(nx):
    system = ScalarInputSystem()
    system.nx = nx
    with pytest.raises(etmpc.InvalidTypeError, match="^system: nx must be an integer"):
        _scalar_mpc(system)


def test_an_is_affine_property_that_raises_is_reported():
    class Broken(ScalarInputSystem):
        @property
        def is_affine(self):
            raise RuntimeError("not today")

    with pytest.raises(etmpc.InvalidArgumentError, match="^system: reading is_affine raised") as info:
        _scalar_mpc(Broken())
    assert isinstance(info.value.__cause__, RuntimeError)


@pytest.mark.parametrize("eps_window", [2.5, "x", True, 0])
def test_eps_window_must_be_a_positive_integer(eps_window):
    mpc = _scalar_mpc(ScalarInputSystem())
    with pytest.raises(etmpc.InvalidArgumentError, match="^eps_window: must be an integer in 1"):
        etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=2), eps_window=eps_window)


@pytest.mark.parametrize("steps", [0, -1, 2.5])
def test_calibrate_kappa_names_bad_steps(steps):
    with pytest.raises(etmpc.InvalidArgumentError, match="^steps: must be an integer >= 1"):
        etmpc.calibrate_kappa(lambda k: None, None, [0, 0], steps, [0, 0], target=1)


@pytest.mark.parametrize("value", ["no", 1, None])
def test_is_affine_must_be_a_bool(value):
    system = ScalarInputSystem()
    system.is_affine = value
    with pytest.raises(etmpc.InvalidTypeError, match="^system: is_affine must be True or False"):
        _scalar_mpc(system)
    system.is_affine = np.bool_(False)
    assert _scalar_mpc(system).solve([1, 0], [0, 0]).success


def test_an_rti_controller_s_first_plan_is_a_full_solve_and_its_later_ones_real_time_iterations():
    rti = etmpc.MPC(etmpc.Unicycle(dt=0.2), **{**UNICYCLE, "mode": "rti"})
    sqp = etmpc.MPC(etmpc.Unicycle(dt=0.2), **UNICYCLE)
    ctrl = etmpc.EventTriggeredMPC(rti, etmpc.PeriodicTrigger(every=2))
    res = etmpc.simulate(etmpc.Unicycle(dt=0.2, delta=0.4), ctrl, X0, 6, R)
    assert res.solve_status[0] == "converged" and set(res.solve_status[2::2]) == {"rti"}
    # the first plan is the SQP's (a cold RTI plan is one QP from the guess, far from it)
    full, one_qp = sqp.solve(X0, R), rti.solve(X0, R)
    np.testing.assert_allclose(res.inputs[:2], full.inputs[:2], rtol=1e-9, atol=1e-8)
    assert np.abs(one_qp.inputs[:2] - full.inputs[:2]).max() > 1e-2


def test_objects_of_the_wrong_kind_are_refused_when_the_controller_is_made():
    mpc = _scalar_mpc(ScalarInputSystem())
    trig = etmpc.PeriodicTrigger(every=2)
    for kwargs, match in [
        ({"mpc": None}, "^mpc: must be an etmpc.MPC"),
        ({"constants": {}}, "^constants: must be an etmpc.Constants"),
        ({"terminal_controller": 5}, "^terminal_controller: must be a function"),
        ({"terminal_radius": -1.0}, "^terminal_radius: must be a radius >= 0 or 'auto'"),
        ({"terminal_radius": float("nan")}, "^terminal_radius: must be a radius"),
        ({"terminal_radius": "big"}, "^terminal_radius: must be a radius"),
        ({"terminal_radius": np.array([1.0, 2.0])}, "^terminal_radius: must be a radius"),
        ({"eps_window": 2**64}, "^eps_window: must be an integer in"),
        ({"eps_safety": "x"}, "^eps_safety:"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=match):
            etmpc.EventTriggeredMPC(**{"mpc": mpc, "trigger": trig, **kwargs})
    with pytest.raises(etmpc.InvalidArgumentError, match="^controller: must be an etmpc.EventTriggeredMPC"):
        etmpc.simulate(ScalarInputSystem(), mpc, [1, 0], 3, [0, 0])
    with pytest.raises(etmpc.InvalidArgumentError, match="^make_controller: must be callable"):
        etmpc.calibrate_kappa(None, ScalarInputSystem(), [1, 0], 3, [0, 0], target=1)
    broken = ScalarInputSystem()
    broken.f = 3
    with pytest.raises(etmpc.InvalidTypeError, match="^system: f must be a method"):
        _scalar_mpc(broken)


def test_a_trigger_that_breaks_its_contract_is_named_at_the_step():
    class NeverFirst:
        def reset(self):
            pass

        def solved(self, x_err):
            pass

        def check(self, x_err, e):
            from types import SimpleNamespace

            return SimpleNamespace(solve=False, rule="mine", j=0, lhs=0.0, rhs=0.0)

    ctrl = etmpc.EventTriggeredMPC(_scalar_mpc(ScalarInputSystem()), NeverFirst())
    ctrl.reset([0, 0])
    with pytest.raises(etmpc.InvalidArgumentError, match="^trigger: "):
        ctrl.step([1, 0])


def test_save_names_paths_it_cannot_write_and_takes_long_names(tmp_path):
    import os

    m = etmpc.LSSVR().fit(np.random.default_rng(0).normal(size=(10, 2)), np.arange(10.0))
    os.mkfifo(tmp_path / "fifo")
    (tmp_path / "file").write_text("x")
    for path, match in [
        ("", "^path: is empty"),
        (tmp_path, "is a folder"),
        (tmp_path / "no" / "m.json", "does not exist"),
        (tmp_path / "file" / "m.json", "does not exist"),
        (tmp_path / "fifo", "not a regular file"),
    ]:
        with pytest.raises(etmpc.InvalidArgumentError, match=match):
            m.save(path)
    assert (tmp_path / "fifo").exists() and not (tmp_path / "fifo").is_file()  # left alone
    long = tmp_path / ("m" * 250)
    m.save(long)
    np.testing.assert_array_equal(etmpc.LSSVR.load(long).predict([[0.5, 0.5]]), m.predict([[0.5, 0.5]]))


# --- parallel work in a forked child ---------------------------------------------------------------


def _parallel_solves():
    """A parallel multistart (the core's threads during a solve) and a compensated solve."""
    rng = np.random.default_rng(0)
    Z = rng.uniform(-1, 1, size=(400, 5))
    g = etmpc.LSSVR(gamma=0.5, c=1e3).fit(Z, 0.01 * np.sin(Z[:, :3]))
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **UNICYCLE)
    return mpc.solve(X0, R, compensator=g).cost, mpc.solve_multistart(X0, R).cost


def test_a_forked_child_solves_in_parallel_after_its_parent_did():
    """A child made by fork inherits no threads; work sent to the global pool it inherits would
    never run (a sweep's workers hung). The core's own pool is built anew in the child."""
    import multiprocessing

    parent = _parallel_solves()
    with multiprocessing.get_context("fork").Pool(1) as pool:
        child = pool.apply_async(_parallel_solves).get(timeout=120)
    assert child == parent
