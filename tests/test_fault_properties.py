"""Hostile input, generated: every public entry point either works or raises an etmpc error (a
ValueError or RuntimeError subclass, or MemoryError), never a panic or another exception, and a
failed call leaves the object exactly as it was."""

import numpy as np
import pytest
from hypothesis import Phase, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import etmpc
from etmpc import bounds

#: Floats a careless caller produces: NaN, ±inf, huge, tiny, subnormal, negative zero.
WILD = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-310, 1e308, -1e308, 5e-324, 1.0]),
)
ALLOWED = (etmpc.EtmpcError, MemoryError)


def wild_arrays(max_rows=6, max_cols=4):
    shapes = hnp.array_shapes(min_dims=1, max_dims=2, min_side=0, max_side=max(max_rows, max_cols))
    return hnp.arrays(np.float64, shapes, elements=WILD)


def call(f, *args, **kwargs):
    """f(...) or the etmpc error it raised; any other exception fails the test."""
    try:
        return f(*args, **kwargs)
    except ALLOWED as exc:
        assert isinstance(exc, (ValueError, RuntimeError, MemoryError)), type(exc)
        return exc


def _fitted():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(20, 2))
    return etmpc.LSSVR(gamma=0.5, c=100.0).fit(X, np.sin(X[:, 0])), X


@settings(max_examples=60)
@given(X=wild_arrays(), y=wild_arrays(), gamma=WILD, c=WILD)
def test_a_failed_fit_keeps_the_previous_one(X, y, gamma, c):
    m, X0 = _fitted()
    before = m.predict(X0)
    m.gamma, m.c = gamma, c
    out = call(m.fit, X, y)
    if isinstance(out, Exception):
        np.testing.assert_array_equal(m.predict(X0), before)
    else:
        pred = m.predict(np.nan_to_num(X, posinf=0, neginf=0) if X.ndim == 2 else X.reshape(-1, 1))
        assert np.all(np.isfinite(pred))


@settings(max_examples=60)
@given(x=wild_arrays(), Xq=wild_arrays())
def test_predictions_on_wild_points_are_finite_or_named(x, Xq):
    m, _ = _fitted()
    for f, arg in ((m.predict_one, x), (m.jacobian, x), (m.predict, Xq)):
        out = call(f, arg)
        if not isinstance(out, Exception):
            assert np.all(np.isfinite(out))


@settings(max_examples=60)
@given(x=wild_arrays(), y=wild_arrays(), c=st.sampled_from([1e-310, 1e-3, 1.0, 1e16, 1e300]))
def test_a_failed_window_update_changes_nothing(x, y, c):
    w = etmpc.OnlineLSSVR(window=5, gamma=0.5, c=c)
    for t in (0.0, 0.5, 1.0):
        call(w.update, [t, -t], np.sin(t))
    state = (w.n_samples_, w.window_X_.copy() if w.n_samples_ else None)
    pred = call(w.predict_one, [0.2, -0.2]) if w.n_samples_ else None
    out = call(w.update, x, y)
    if isinstance(out, Exception):
        assert w.n_samples_ == state[0]
        if state[1] is not None:
            np.testing.assert_array_equal(w.window_X_, state[1])
            assert call(w.predict_one, [0.2, -0.2]) == pred


PAPER = dict(
    horizon=8,
    Q=2 * np.eye(3),
    R=0.5 * np.eye(2),
    P=np.eye(3),
    u_min=[-2, -2],
    u_max=[2, 2],
    x_min=[-10, -10, -np.inf],
    x_max=[10, 10, np.inf],
)


@settings(max_examples=40)
@given(x0=wild_arrays(), reference=wild_arrays(), warm=st.one_of(st.none(), wild_arrays()))
def test_a_solve_from_wild_data_is_named_and_leaves_the_mpc_as_it_was(x0, reference, warm):
    mpc = etmpc.MPC(etmpc.Unicycle(dt=0.2), **PAPER)
    good = mpc.solve([1.0, 2.0, 0.5], [5.0, 8.0, np.pi])
    call(mpc.solve, x0, reference, warm_start=warm)
    again = mpc.solve([1.0, 2.0, 0.5], [5.0, 8.0, np.pi])
    np.testing.assert_array_equal(again.inputs, good.inputs)


@settings(max_examples=60)
@given(Q=wild_arrays(), R=wild_arrays(), horizon=st.one_of(st.integers(-3, 10**13), st.floats(-3, 30)))
def test_wild_problem_data_is_rejected_by_name(Q, R, horizon):
    out = call(etmpc.MPC, etmpc.Unicycle(dt=0.2), horizon=horizon, Q=Q, R=R, P=np.eye(3))
    if isinstance(out, Exception):
        assert str(out).split(":")[0] in {"Q", "R", "P", "horizon", "system"}, str(out)


@settings(max_examples=80)
@given(l=WILD, j=st.one_of(st.integers(-3, 2**64), WILD), eps=WILD, lv=WILD)
def test_bound_functions_return_finite_numbers_or_name_the_argument(l, j, eps, lv):
    for f, args in (
        (bounds.growth, (l, j)),
        (bounds.lz, (l, lv, 1.0, j)),
        (bounds.tightening_radii, (l, eps, j)),
        (bounds.feasibility_eps_bound, (1.0, 1.0, lv, l, j)),
    ):
        out = call(f, *args)
        if not isinstance(out, Exception):
            assert np.all(np.isfinite(out)), (f.__name__, args, out)


# --- the controller: hostile step/observe/reset/result sequences ------------------------------------

_A2, _B2 = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([0.005, 0.1])
_MODEL, _PLANT = etmpc.LinearSystem(_A2, _B2), etmpc.LinearSystem(_A2, 1.2 * _B2)
_BOX = dict(x_min=[-5, -5], x_max=[5, 5], u_min=[-1], u_max=[1])
_N, _X0, _REF = 6, [1.0, 0.0], [0.0, 0.0]
_CONSTANTS = etmpc.Constants.compute(
    _MODEL, Q=np.eye(2), R=[[0.1]], P=np.eye(2), reference=_REF, horizon=_N, **_BOX
).with_kappa(1e-3)
#: the controllers under test: the three triggers, with and without a learner
_KINDS = ["periodic", "paper", "measured", "paper+learner", "measured+learner", "periodic+learner"]


def _controller(kind, terminal_controller=None):
    trigger = {
        "periodic": lambda: etmpc.PeriodicTrigger(every=3),
        "paper": lambda: _CONSTANTS.paper_trigger(sigma=0.5, bound=0.01),
        "measured": lambda: _CONSTANTS.measured_error_trigger(sigma=0.5, bound=0.01),
    }[kind.split("+")[0]]()
    extra = {}
    if kind.endswith("+learner"):
        rng = np.random.default_rng(0)
        Z = rng.uniform(-1, 1, size=(10, 3))
        D = np.array([_PLANT.f(z[:2], z[2:]) - _MODEL.f(z[:2], z[2:]) for z in Z])
        extra = dict(learner=etmpc.OnlineLSSVR(window=30, gamma=0.5, c=1e3), pretrain=(Z, D))
    mpc = etmpc.MPC(_MODEL, horizon=_N, Q=np.eye(2), R=[[0.1]], P=np.eye(2), **_BOX)
    constants = None if kind.startswith("periodic") else _CONSTANTS
    return etmpc.EventTriggeredMPC(mpc, trigger, constants=constants, terminal_controller=terminal_controller, **extra)


def _run(ctrl, steps=10):
    return etmpc.simulate(_PLANT, ctrl, _X0, steps, _REF)


_BASELINES: dict = {}


def _assert_same_run(res, kind, steps=10):
    if (kind, steps) not in _BASELINES:
        _BASELINES[kind, steps] = _run(_controller(kind), steps)
    base = _BASELINES[kind, steps]
    np.testing.assert_array_equal(res.states, base.states)
    np.testing.assert_array_equal(res.inputs, base.inputs)
    np.testing.assert_array_equal(res.trigger_rules, base.trigger_rules)


def named(exc, *names):
    """An etmpc error (ValueError/RuntimeError) whose message starts with one of ``names``."""
    assert isinstance(exc, etmpc.EtmpcError) and isinstance(exc, (ValueError, RuntimeError)), repr(exc)
    assert str(exc).split(":")[0] in names, str(exc)


#: measurements a careless or glitching caller passes: wrong shapes, NaN, inf, moderate glitches
#: (|x| ≤ 1e150; larger ones are the known fault below), booleans, None
_MEASUREMENTS = st.one_of(
    hnp.arrays(
        np.float64,
        st.sampled_from([(), (0,), (1,), (2,), (3,), (2, 1), (1, 2)]),
        elements=st.one_of(
            st.floats(-1e150, 1e150),
            st.sampled_from([np.nan, np.inf, -np.inf, 0.0, -0.0, 5e-324, 1e150, -1e150, 0.5]),
        ),
    ),
    st.just(None),
    st.lists(st.booleans(), min_size=2, max_size=2),
)
_OPS = st.lists(
    st.tuples(st.sampled_from(["advance", "step", "observe", "reset", "reset_u_ref", "result"]), _MEASUREMENTS),
    min_size=1,
    max_size=8,
)


@settings(max_examples=40, deadline=None)
@given(kind=st.sampled_from(_KINDS), ops=_OPS)
def test_hostile_controller_calls_work_or_are_named_and_a_reset_restores_the_run(kind, ops):
    """Mid-run (``advance`` steps the plant with the true state), any sequence of hostile
    step/observe/reset/result calls works or raises an etmpc error naming its argument, and a
    reset gives the run of a controller that was never abused."""
    ctrl = _controller(kind)
    ctrl.reset(_REF)
    x = np.array(_X0)
    for op, value in ops:
        arg = x if op == "advance" else value
        if op in ("advance", "step", "observe"):
            out = call(getattr(ctrl, "step" if op == "advance" else op), arg)
        elif op == "result":
            out = call(ctrl.result)
        else:
            out = call(ctrl.reset, *((value,) if op == "reset" else (_REF, value)))
        if isinstance(out, Exception):
            named(out, "x", "reference", "u_ref", "reset", "result")
            continue
        if op in ("advance", "step", "observe"):  # taken: it was a measurement, and the plant goes on from it
            taken = np.asarray(arg, dtype=float).reshape(-1)
            assert taken.shape == (2,) and np.all(np.isfinite(taken)), (op, arg)
            x = taken
        if op in ("advance", "step"):
            assert out.shape == (1,) and np.all(np.isfinite(out)) and np.all(np.abs(out) <= 1.0), out
            x = _PLANT.f(x, out)
        elif op.startswith("reset"):
            x = np.array(_X0)
    _assert_same_run(_run(ctrl), kind)


@settings(max_examples=20, deadline=None)
@given(
    kind=st.sampled_from(["periodic", "periodic+learner"]),
    out=st.one_of(
        hnp.arrays(np.float64, st.sampled_from([(), (0,), (1,), (2,), (1, 1)]), elements=WILD),
        st.just(None),
    ),
)
def test_a_terminal_controller_returning_anything_is_named_with_its_step(kind, out):
    calls = []

    def h(x):
        calls.append(x)
        return out

    # a plan of N = 6 steps, the next solve at step 10: steps 6 … 9 use h(x)
    ctrl = _controller(kind, terminal_controller=h)
    ctrl.trigger = etmpc.PeriodicTrigger(every=10)
    try:
        res = _run(ctrl)
    except etmpc.SimulationError as exc:
        assert str(exc).startswith("step 6: InvalidArgumentError: terminal_controller: "), str(exc)
        assert isinstance(exc.__cause__, etmpc.InvalidArgumentError)
        assert len(exc.result.inputs) == 6
    else:
        # at the states of steps 6 … 9, and at the predictions f̂ run on with h extends the
        # spent plan by (x̂ 7 … 10, from x̂ 6 … 9)
        assert len(calls) == 8
        assert np.all(np.isfinite(res.inputs)) and np.all(np.abs(res.inputs) <= 1.0)
    assert calls, "h was never called"
    # the controller is as good as new afterwards
    ctrl.terminal_controller, ctrl.trigger = None, etmpc.PeriodicTrigger(every=3)
    _assert_same_run(_run(ctrl), kind)


class _GatedPlant:
    """A plant that stops at step ``at`` until the test has made its call from another thread."""

    def __init__(self, at):
        import threading

        self.at, self.k = at, 0
        self.inside, self.go = threading.Event(), threading.Event()

    def f(self, x, u):
        if self.k == self.at:
            self.inside.set()
            assert self.go.wait(10)
        self.k += 1
        return _PLANT.f(x, u)


@settings(max_examples=12, deadline=None)
@given(
    kind=st.sampled_from(["paper", "periodic+learner"]),
    op=st.sampled_from(["reset", "step", "observe", "result", "simulate"]),
    at=st.integers(0, 8),
)
def test_a_second_thread_is_refused_by_name_and_leaves_the_run_alone(kind, op, at):
    import threading

    ctrl, plant, out = _controller(kind), _GatedPlant(at), {}
    worker = threading.Thread(target=lambda: out.setdefault("res", _run_with(plant, ctrl)))
    worker.start()
    try:
        assert plant.inside.wait(10)
        with pytest.raises(etmpc.ConcurrentUseError) as info:
            {
                "reset": lambda: ctrl.reset([0.5, 0.0]),
                "step": lambda: ctrl.step([0.3, 0.0]),
                "observe": lambda: ctrl.observe([0.3, 0.0]),
                "result": ctrl.result,
                "simulate": lambda: _run(ctrl, 3),
            }[op]()
        assert str(info.value).startswith(f"{op}: this controller is in use by another thread")
    finally:
        plant.go.set()
        worker.join(10)
    _assert_same_run(out["res"], kind)


def _run_with(plant, ctrl):
    return etmpc.simulate(plant, ctrl, _X0, 10, _REF)


# Faults found by the probe of the closing note of issue 22, each a strict xfail that turns into
# a failure (XPASS) once fixed: drop the marker then.


@settings(max_examples=10, deadline=None, phases=[Phase.explicit, Phase.generate])
@example(kind="paper", glitch=1e200, at=3)
@example(kind="paper+learner", glitch=1.7e308, at=3)
@given(kind=st.sampled_from(_KINDS[1:5]), glitch=st.floats(1e155, 1.7e308), at=st.integers(1, 5))
def test_after_a_refused_glitch_the_next_measurement_is_taken(kind, glitch, at):
    ctrl = _controller(kind)
    ctrl.reset(_REF)
    x = np.array(_X0)
    for _ in range(at):
        x = _PLANT.f(x, ctrl.step(x))
    refused = call(ctrl.step, [glitch, 0.0])
    for _ in range(3):  # the plant moved on; its new measurement is acted on
        x = _PLANT.f(x, ctrl.step(x))
    eps = ctrl.result().eps
    assert not np.any(np.isinf(eps)), eps
    if isinstance(refused, Exception):
        named(refused, "x")


@settings(max_examples=10, deadline=None, phases=[Phase.explicit, Phase.generate])
@example(op="step", value=["a", "b"])
@given(
    op=st.sampled_from(["step", "observe", "reset"]),
    value=st.one_of(
        st.lists(st.text(min_size=1, max_size=3), min_size=2, max_size=2),
        st.just([10**400, 0]),
        st.just({"x": 1.0}),
    ),
)
def test_measurements_of_the_wrong_kind_are_named(op, value):
    ctrl = _controller("paper")
    if op != "reset":
        ctrl.reset(_REF)
    with pytest.raises(etmpc.InvalidArgumentError) as info:
        getattr(ctrl, op)(value)
    named(info.value, "x", "reference")


@pytest.mark.parametrize("decision", ["never solves", "None"])
def test_a_trigger_that_breaks_its_contract_is_named(decision):
    from types import SimpleNamespace

    class Rule:
        def reset(self):
            pass

        def solved(self, x_err):
            pass

        def check(self, x_err, e):
            return None if decision == "None" else SimpleNamespace(solve=False, rule="r", lhs=0.0, rhs=0.0, j=0)

    ctrl = etmpc.EventTriggeredMPC(etmpc.MPC(_MODEL, horizon=_N, Q=np.eye(2), R=[[0.1]], P=np.eye(2)), Rule())
    ctrl.reset(_REF)
    with pytest.raises(etmpc.InvalidArgumentError, match="^trigger"):
        ctrl.step(_X0)


@pytest.mark.parametrize("huge", [1e16, 1e200])
def test_a_huge_target_leaves_no_trace_once_it_left_the_window(huge):
    w = etmpc.OnlineLSSVR(window=6, gamma=0.5, c=100.0)
    for t in np.linspace(0, 1, 4):
        w.update([t, -t], [np.sin(t), np.cos(t)])
    w.update([0.1, 0.1], [huge, 0.0])
    for t in np.linspace(-1, 1, 6):  # the sixth of these drops the huge sample
        w.update([t, 2 * t], [np.sin(t), t])
    fresh = etmpc.OnlineLSSVR(window=6, gamma=0.5, c=100.0)
    fresh.extend(w.window_X_, w.window_y_)
    Q = np.array([[0.2, -0.2], [0.7, 0.1]])
    np.testing.assert_allclose(w.predict(Q), fresh.predict(Q), rtol=1e-8, atol=1e-10)


# --- the command line: bad flag values are one-line usage errors ------------------------------------

_FAST = {
    "paper": ["paper", "--steps", "2", "--kappa", "1e-4"],
    "sweep": ["sweep", "--deltas", "0", "--trials", "1", "--steps", "2", "--kappa", "5.7e-5"],
    "tradeoff": ["tradeoff", "--kappas", "1e-3", "--sigmas", "0.5", "--steps", "2"],
    "demo": ["demo", "--samples", "40", "--window", "10"],
}
_COUNTS = st.one_of(
    st.integers(max_value=0).map(str),
    st.integers(min_value=1_000_001, max_value=10**40).map(str),
    st.floats(allow_nan=True).filter(lambda v: not float(v).is_integer()).map(repr),
    st.text(alphabet="abcxyz-+_.e", min_size=1, max_size=6).filter(lambda s: not s.lstrip("+-").isdigit()),
    st.just(""),
)
_FRACTIONS = st.one_of(  # σ: outside (0, 1)
    st.floats(max_value=0.0).map(repr),
    st.floats(min_value=1.0).map(repr),
    st.sampled_from(["nan", "x", ""]),
)
_SCALES = st.one_of(  # κ: not finite and > 0
    st.floats(max_value=0.0).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "x", ""]),
)
_LISTS = st.one_of(  # comma-separated values with a bad one among good ones
    st.lists(st.sampled_from(["nan", "inf", "x", "-5", "0.1,0.1"]), min_size=1, max_size=3).map(
        lambda v: ",".join(["0.3", *v])
    ),
    st.sampled_from(["", ",", " "]),
)
_BAD_FLAGS = {
    "paper": {"--steps": _COUNTS, "--sigma": _FRACTIONS, "--kappa": _SCALES},
    "sweep": {
        "--steps": _COUNTS,
        "--trials": _COUNTS,
        "--jobs": _COUNTS,
        "--sigma": _FRACTIONS,
        "--kappa": _SCALES,
        "--seed": st.one_of(st.integers(max_value=-1), st.integers(min_value=2**63, max_value=2**80)).map(str),
        "--deltas": _LISTS,
    },
    "tradeoff": {"--steps": _COUNTS, "--jobs": _COUNTS, "--kappas": _LISTS, "--sigmas": _LISTS},
    "demo": {
        "--samples": _COUNTS,
        "--seed": st.integers(max_value=-1).map(str),
        "--window": st.one_of(st.integers(max_value=1).map(str), st.sampled_from(["x", "2.5", ""])),
    },
}


def _main(argv):
    """main(argv) in-process: (exit status, stderr)."""
    import contextlib
    import io

    from etmpc.cli import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:
            code = exc.code
    return code, err.getvalue()


def _assert_usage_error(code, err, flag):
    assert "Traceback" not in err, err
    assert code == 2, (code, err)
    lines = [line for line in err.strip().splitlines() if "error:" in line]
    assert len(lines) == 1, err
    assert flag.lstrip("-") in lines[0], lines[0]


def _with(argv, flag, value):
    """argv with ``flag=value`` in place of the flag's default (the = form takes values like -5)."""
    argv = list(argv)
    if flag in argv:
        del argv[argv.index(flag) : argv.index(flag) + 2]
    return [*argv, f"{flag}={value}"]


@settings(max_examples=60, deadline=None)
@given(data=st.data(), command=st.sampled_from(sorted(_BAD_FLAGS)))
def test_a_bad_flag_value_is_a_one_line_usage_error_naming_the_flag(tmp_path_factory, data, command):
    flag = data.draw(st.sampled_from(sorted(_BAD_FLAGS[command])), label="flag")
    value = data.draw(_BAD_FLAGS[command][flag], label="value")
    out = tmp_path_factory.mktemp("out")
    code, err = _main([*_with(_FAST[command], flag, value), f"--out={out}"])
    _assert_usage_error(code, err, flag)


def test_a_window_beyond_int64_is_a_usage_error(tmp_path):
    code, err = _main([*_with(_FAST["demo"], "--window", str(2**64)), f"--out={tmp_path}"])
    _assert_usage_error(code, err, "--window")


@settings(max_examples=8, deadline=None)
@given(reply=st.one_of(st.none(), st.binary(min_size=1, max_size=64)))
def test_whatever_answers_at_a_scheduler_address_is_a_bounded_usage_error(tmp_path_factory, reply):
    import socket
    import threading
    import time

    pytest.importorskip("distributed")
    from etmpc import cli

    server, conns = socket.create_server(("127.0.0.1", 0)), []

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            conns.append(conn)
            if reply is not None:
                try:
                    conn.recv(65536)
                    conn.sendall(reply)
                except OSError:
                    pass

    threading.Thread(target=serve, daemon=True).start()
    address = f"tcp://127.0.0.1:{server.getsockname()[1]}"
    saved, cli.CONNECT_TIMEOUT = cli.CONNECT_TIMEOUT, 0.5
    start = time.monotonic()
    try:
        code, err = _main([*_FAST["sweep"], f"--scheduler={address}", f"--out={tmp_path_factory.mktemp('out')}"])
    finally:
        cli.CONNECT_TIMEOUT = saved
        server.close()
        for conn in conns:
            conn.close()
    _assert_usage_error(code, err, "--scheduler")
    assert f"cannot connect to a Dask scheduler at '{address}'" in err
    assert time.monotonic() - start < 3.0


_SWEEP: dict = {}


def _finished_sweep(tmp_path_factory):
    """The sweep.csv of a finished run of _FAST["sweep"] (made once)."""
    if "csv" not in _SWEEP:
        out = tmp_path_factory.mktemp("finished")
        assert _main([*_FAST["sweep"], f"--out={out}"])[0] == 0
        _SWEEP["csv"] = (out / "sweep.csv").read_text()
    return _SWEEP["csv"]


#: columns a finished row's damage may hit without making its task run again (status) or
#: naming a controller of another version (the xfail below)
_DAMAGEABLE = ["delta", "trial", "triggers", "tracking_cost", "final_error", "x0", "reference", "closed_loop_cost"]


@settings(max_examples=12, deadline=None)
@given(
    row=st.integers(1, 4),
    column=st.sampled_from(_DAMAGEABLE),
    text=st.one_of(st.text(max_size=8), st.sampled_from(["nan", "inf", "-1", "1e999", "[", "[1, 2", "0x10"])),
)
def test_resume_on_a_damaged_cell_resumes_or_is_named_and_leaves_the_file(tmp_path_factory, row, column, text):
    import csv
    import io

    rows = list(csv.reader(io.StringIO(_finished_sweep(tmp_path_factory), newline="")))
    rows[row][rows[0].index(column)] = text
    buf = io.StringIO(newline="")
    csv.writer(buf).writerows(rows)
    out = tmp_path_factory.mktemp("resume")
    (out / "sweep.csv").write_text(buf.getvalue(), newline="")
    before = (out / "sweep.csv").read_bytes()
    code, err = _main([*_FAST["sweep"], f"--out={out}", "--resume"])
    assert "Traceback" not in err, err
    assert code in (0, 2), (code, err)
    if code == 2:
        _assert_usage_error(code, err, "resume")
        assert (out / "sweep.csv").read_bytes() == before


def test_resume_names_a_row_of_an_unknown_controller(tmp_path_factory):
    out = tmp_path_factory.mktemp("resume")
    (out / "sweep.csv").write_text(_finished_sweep(tmp_path_factory).replace("standard_etmpc", "bogus_etmpc", 1))
    code, err = _main([*_FAST["sweep"], f"--out={out}", "--resume"])
    _assert_usage_error(code, err, "resume")
