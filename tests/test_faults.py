"""Hostile sizes: an error that names the argument instead of an aborted interpreter."""

import numpy as np
import pytest

import etmpc
from etmpc.cli import main
from etmpc.experiments import paper


def test_a_kernel_matrix_too_large_for_memory_is_a_memory_error():
    X = np.zeros((100_000, 2))
    X[:, 0] = np.arange(100_000)
    with pytest.raises(MemoryError, match="^X: 100000 samples need"):
        etmpc.LSSVR(standardize=False).fit(X, np.zeros(100_000))


def test_a_window_too_large_for_memory_fails_at_its_first_update_and_stays_empty():
    w = etmpc.OnlineLSSVR(window=10**5)
    with pytest.raises(MemoryError, match="^window:"):
        w.update([0.0, 1.0], 1.0)
    assert w.n_samples_ == 0
    small = etmpc.OnlineLSSVR(window=10)
    small.update([0.0, 1.0], 1.0)
    assert small.n_samples_ == 1


def test_a_horizon_too_large_for_memory_is_named():
    for horizon in (10**7, 10**12):
        with pytest.raises(etmpc.InvalidArgumentError, match="^horizon:"):
            etmpc.MPC(etmpc.Unicycle(dt=0.2), horizon=horizon, Q=np.eye(3), R=np.eye(2), P=np.eye(3))


def test_the_cli_reports_a_memory_error_in_one_line(tmp_path, capsys):
    assert main(["demo", "--samples", "100000", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "do not fit in memory" in err[0]


def test_bounds_take_huge_horizons_in_closed_form_and_name_overflow():
    from etmpc import bounds

    assert bounds.growth(1.0, 10**11) == 10**11  # O(1), it looped 1e11 times before
    assert bounds.growth(1.0 + 1e-12, 10**6) == pytest.approx(10**6 * (1 + 0.5e-6), rel=1e-9)
    assert bounds.growth(1.5, 4) == pytest.approx(1 + 1.5 + 2.25 + 3.375, rel=1e-14)
    assert bounds.growth(0.0, 3) == 1.0 and bounds.growth(2.0, 0) == 0.0
    for call in (lambda: bounds.growth(float("nan"), 3), lambda: bounds.growth(-1.0, 3)):
        with pytest.raises(etmpc.InvalidArgumentError, match="^l:"):
            call()
    with pytest.raises(etmpc.InvalidArgumentError, match="^l: L\\^5000 overflows"):
        bounds.growth(2.0, 5000)
    with pytest.raises(etmpc.InvalidArgumentError, match="^lfhat: L\\^"):
        bounds.lz(1.5, 1.0, 1.0, 5000)
    with pytest.raises(etmpc.InvalidArgumentError, match="^lfhat: L\\^"):
        bounds.tightening_radii(1.5, 0.1, 5000)
    with pytest.raises(etmpc.InvalidArgumentError, match="^horizon: must be at most"):
        bounds.lz(1.1, 1.0, 1.0, 10**12)
    assert len(etmpc.Constants(lf=1.0, lg=0.0, lv=1.0, lc=1.0, alpha=0.5, w=2.0, horizon=10**6).lz) == 10**6


def test_definiteness_checks_are_relative_to_the_weights_scale():
    base = dict(horizon=10, u_min=[-2, -2], u_max=[2, 2], x_min=[-10, -10, -np.inf], x_max=[10, 10, np.inf])
    ref = etmpc.MPC(etmpc.Unicycle(dt=0.2), Q=2 * np.eye(3), R=0.5 * np.eye(2), P=np.eye(3), **base).solve(
        [4, 7, 3], [5, 8, 3]
    )
    tiny = etmpc.MPC(etmpc.Unicycle(dt=0.2), Q=2e-12 * np.eye(3), R=0.5e-12 * np.eye(2), P=1e-12 * np.eye(3), **base)
    sol = tiny.solve([4, 7, 3], [5, 8, 3])
    np.testing.assert_allclose(sol.inputs, ref.inputs, atol=1e-5)  # the optimum does not depend on the scale
    with pytest.raises(etmpc.InvalidArgumentError, match="^R:"):
        etmpc.MPC(etmpc.Unicycle(dt=0.2), Q=np.eye(3), R=np.zeros((2, 2)), P=np.eye(3), **base)


def test_linear_system_names_the_matrix_with_a_non_finite_entry():
    with pytest.raises(etmpc.InvalidArgumentError, match="^B: contains NaN or infinite"):
        etmpc.LinearSystem(np.eye(2), [[0.0], [np.inf]])
    with pytest.raises(etmpc.InvalidArgumentError, match="^A: contains NaN or infinite"):
        etmpc.LinearSystem([[1.0, np.nan], [0.0, 1.0]], [[0.0], [1.0]])


@pytest.mark.parametrize(
    "args, text",
    [(["--out", ""], "--out: is empty"), (["--seed", "-1"], "--seed"), (["--steps", str(10**32)], "--steps")],
)
def test_the_cli_rejects_silly_arguments_before_running(tmp_path, capsys, args, text):
    with pytest.raises(SystemExit) as info:
        if args[0] == "--out":
            raise SystemExit(main(["paper", *args]))
        main(["sweep", "--out", str(tmp_path), *args])
    assert info.value.code == 2
    assert text in capsys.readouterr().err


def test_overflowing_data_is_named_instead_of_silent_inf(tmp_path):
    import json

    rng = np.random.default_rng(0)
    X, y = rng.normal(size=(20, 2)), rng.normal(size=20)
    with pytest.raises(etmpc.InvalidArgumentError, match="^X: values are too large"):
        etmpc.LSSVR().fit(X * 1e200, y)
    with pytest.raises(etmpc.InvalidArgumentError, match="^Y: values are too large"):
        etmpc.LSSVR().fit(X, np.full(20, 5e307))
    g = etmpc.LSSVR().fit(X, y)
    g.save(tmp_path / "g.json")
    data = json.loads((tmp_path / "g.json").read_text())
    data["model"]["alpha"] = [1e308] * len(data["model"]["alpha"])
    (tmp_path / "big.json").write_text(json.dumps(data))
    with pytest.raises(etmpc.ModelFormatError, match="overflow"):
        etmpc.LSSVR.load(tmp_path / "big.json")
    np.testing.assert_allclose(etmpc.LSSVR.load(tmp_path / "g.json").predict(X), g.predict(X))


def _fit_in_child(queue):
    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 2))
    m = etmpc.LSSVR(gamma=0.5, c=10.0).fit(X, np.sin(X[:, 0]))
    queue.put(float(m.predict(X[:1])[0]))


def test_a_forked_child_fits_after_the_parent_used_threads():
    import multiprocessing

    rng = np.random.default_rng(1)
    X = rng.normal(size=(500, 2))  # ≥ 384 samples: the factor runs on the thread pool
    expected = float(etmpc.LSSVR(gamma=0.5, c=10.0).fit(X, np.sin(X[:, 0])).predict(X[:1])[0])
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    child = ctx.Process(target=_fit_in_child, args=(queue,))
    child.start()
    child.join(timeout=60)
    if child.is_alive():
        child.kill()
        pytest.fail("the forked child hung in its fit")
    assert child.exitcode == 0
    assert queue.get(timeout=5) == expected


def _paper_mpc(system=None):
    """The paper's MPC (etmpc.experiments.paper) with N = 10 and no state box."""
    options = {**paper.Setting(horizon=10).mpc_options(), "x_min": None, "x_max": None}
    return etmpc.MPC(etmpc.Unicycle(dt=0.2) if system is None else system, **options)


@pytest.mark.parametrize("python_system", [False, True])
def test_one_mpc_solved_from_several_threads_gives_the_serial_answers(python_system):
    import threading

    if python_system:
        from fixtures import PythonUnicycle

        mpc = _paper_mpc(PythonUnicycle())
    else:
        mpc = _paper_mpc()
    r = np.array([5.0, 8.0, np.pi])
    starts = [np.array([x, y, 0.5]) for x in (-3.0, 0.0, 3.0) for y in (-2.0, 2.0)]
    serial = [mpc.solve(x0, r).cost for x0 in starts]
    results, errors = {}, []

    def work(k):
        try:
            for _ in range(3):
                for i, x0 in enumerate(starts):
                    results.setdefault((k, i), []).append(mpc.solve(x0, r).cost)
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    assert not any(t.is_alive() for t in threads)
    for (k, i), costs in results.items():
        assert costs == [serial[i]] * 3, (k, i)


_INTERRUPTED_FIT = """
import os, signal, threading, time, numpy as np, etmpc
rng = np.random.default_rng(0)
X = rng.normal(size=(10000, 4)); y = np.sin(X[:, 0])
m = etmpc.LSSVR(gamma=0.5, c=10.0)
threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
t0 = time.perf_counter()
try:
    m.fit(X, y)
    print("finished", time.perf_counter() - t0)
    time.sleep(1)
except KeyboardInterrupt:
    print("interrupted", time.perf_counter() - t0, hasattr(m, "model_"))
m.fit(X[:500], y[:500])
print("refit", m.predict(X[:3]).shape)
"""


def test_ctrl_c_interrupts_a_long_fit_at_once_and_leaves_the_model_unfitted():
    # A 10 000-sample fit takes seconds (its Cholesky factor runs in Rust, without the GIL):
    # Ctrl-C raises KeyboardInterrupt within a poll interval instead of after the factor, the
    # model stays unfitted, and the next fit works.
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", _INTERRUPTED_FIT], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.split("\n")[:2]
    if first.startswith("finished"):
        pytest.skip(f"the fit finished before the interrupt ({first})")
    word, elapsed, fitted = first.split()
    assert word == "interrupted" and float(elapsed) < 1.0 and fitted == "False", first
    assert second == "refit (3,)"


def test_a_solve_re_entered_from_the_systems_method_is_an_error_not_a_deadlock():
    # A Python system whose jacobians call solve on the MPC being solved: the inner call finds
    # the solver held by its own thread (waiting would never end), raises, and the outer solve
    # reports that exception; a second MPC may be solved from inside, and the first stays usable.
    import threading

    class Nested:
        nx, nu = 1, 1

        def __init__(self):
            self.inner = None

        def f(self, x, u):
            return 0.9 * np.asarray(x) + np.asarray(u)

        def jacobians(self, x, u):
            if self.inner is not None:
                self.inner.solve([0.5], [0.0])
            return np.array([[0.9]]), np.array([[1.0]])

    system = Nested()
    mpc = etmpc.MPC(system, horizon=3, Q=[[1.0]], R=[[1.0]], P=[[1.0]])
    system.inner = mpc
    outcome = []
    worker = threading.Thread(target=lambda: outcome.append(_raised(lambda: mpc.solve([1.0], [0.0]))), daemon=True)
    worker.start()
    worker.join(timeout=60)
    assert not worker.is_alive(), "the re-entered solve deadlocked"
    assert isinstance(outcome[0], etmpc.ReentrantSolveError) and isinstance(outcome[0], RuntimeError)
    assert "same MPC" in str(outcome[0])
    system.inner = etmpc.MPC(etmpc.LinearSystem([[0.9]], [[1.0]]), horizon=3, Q=[[1.0]], R=[[1.0]], P=[[1.0]])
    nested = mpc.solve([1.0], [0.0])
    system.inner = None
    assert nested.success and nested.cost == mpc.solve([1.0], [0.0]).cost


def _raised(call):
    try:
        call()
    except Exception as exc:  # noqa: BLE001 - the test inspects it
        return exc
    return None


def test_predictions_during_refits_of_other_shapes_keep_their_shape():
    import threading

    rng = np.random.default_rng(3)
    X = rng.normal(size=(40, 2))
    y1, y2 = np.sin(X[:, 0]), np.stack([np.cos(X[:, 1]), np.sin(X[:, 0])], axis=1)
    m = etmpc.LSSVR()
    p1, p2 = m.fit(X, y1).predict(X[:3]), m.fit(X, y2).predict(X[:3])
    stop, bad, errors = threading.Event(), [], []

    def refit():
        for k in range(300):
            m.fit(X, y1 if k % 2 else y2)
        stop.set()

    def read():
        while not stop.is_set():
            try:
                out = m.predict(X[:3])
            except BaseException as exc:  # noqa: BLE001 - reported below
                errors.append(exc)
                return
            # Either fit's prediction, exactly; a core paired with the other fit's output flag
            # gives (3, 1), or the 2-output fit's first column as if it were the 1-D fit.
            if not (np.array_equal(out, p1) or np.array_equal(out, p2)):
                bad.append(out)

    threads = [threading.Thread(target=read) for _ in range(2)] + [threading.Thread(target=refit)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors, errors
    assert not bad, bad[:3]


def test_constructors_are_keyword_only_and_flags_must_be_bools():
    with pytest.raises(TypeError):
        etmpc.LSSVR(0.5)
    with pytest.raises(TypeError):
        etmpc.OnlineLSSVR(10)
    X, y = np.random.default_rng(0).normal(size=(10, 2)), np.zeros(10)
    for flag in ("no", 0, 1.0, None):
        with pytest.raises(etmpc.InvalidTypeError, match="^standardize: must be True or False"):
            etmpc.LSSVR(standardize=flag).fit(X, y)
        with pytest.raises(etmpc.InvalidTypeError, match="^standardize:"):
            etmpc.LSSVR.tune(X, y, [0.5], [10.0], standardize=flag)
    assert etmpc.LSSVR(standardize=np.bool_(False)).fit(X, y).input_scale_.tolist() == [1.0, 1.0]


def test_load_names_bad_paths_and_bad_documents(tmp_path):
    import json

    X, y = np.random.default_rng(0).normal(size=(10, 2)), np.random.default_rng(1).normal(size=(10, 2))
    with pytest.raises(etmpc.InvalidArgumentError, match="^path: cannot read .*Is a directory"):
        etmpc.LSSVR.load(tmp_path)
    with pytest.raises(etmpc.InvalidArgumentError, match="^path: cannot read .*No such file"):
        etmpc.LSSVR.load(tmp_path / "missing.json")
    with pytest.raises(etmpc.InvalidTypeError, match="^path: must be a str or os.PathLike, got int"):
        etmpc.LSSVR.load(0)
    with pytest.raises(etmpc.InvalidTypeError, match="^path:"):
        etmpc.LSSVR().fit(X, y).save(1)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(etmpc.ModelFormatError, match="^path: .* is not a saved etmpc model"):
        etmpc.LSSVR.load(deep)
    two = tmp_path / "two.json"
    etmpc.LSSVR().fit(X, y).save(two)
    doc = json.loads(two.read_text())
    for flag, text in ((True, "single_output is true but the model has 2 outputs"), ("yes", "single_output must be")):
        doc["single_output"] = flag
        two.write_text(json.dumps(doc))
        with pytest.raises(etmpc.ModelFormatError, match=text):
            etmpc.LSSVR.load(two)
    doc["single_output"] = False
    two.write_text(json.dumps(doc))
    assert etmpc.LSSVR.load(two).predict(X[:2]).shape == (2, 2)


@pytest.mark.parametrize(
    "call, error, text",
    [
        (lambda: etmpc.bounds.growth(1.1, 0.5), etmpc.InvalidTypeError, "^j: must be an integer, got float 0.5"),
        (lambda: etmpc.bounds.growth(1.1, -1), etmpc.InvalidArgumentError, "^j: must be >= 0, got -1"),
        (lambda: etmpc.bounds.growth(1.1, 2**70), etmpc.InvalidArgumentError, "^j: .* is too large"),
        (lambda: etmpc.bounds.growth("x", 2), etmpc.InvalidTypeError, "^l: must be a real number, got str"),
        (lambda: etmpc.bounds.lz(1.1, 1.0, 1.0, True), etmpc.InvalidTypeError, "^horizon: must be an integer"),
        (lambda: etmpc.bounds.tightening_radii(1.1, 1j, 3), etmpc.InvalidTypeError, "^eps: must be a real number"),
        (lambda: etmpc.PeriodicTrigger(every=2.0), etmpc.InvalidTypeError, "^every: must be an integer"),
    ],
)
def test_scalar_arguments_of_the_wrong_kind_are_named(call, error, text):
    with pytest.raises(error, match=text):
        call()
    assert etmpc.bounds.growth(1.1, np.int64(3)) == pytest.approx(1 + 1.1 + 1.21)


def test_linear_system_takes_its_matrices_by_their_names():
    sys = etmpc.LinearSystem(A=np.eye(2), B=[1.0, 0.0])
    np.testing.assert_array_equal(sys.B, [[1.0], [0.0]])
    with pytest.raises(TypeError):
        etmpc.LinearSystem(a=np.eye(2), b=[1.0, 0.0])


# --- issue 22 ------------------------------------------------------------------------------------


def test_a_failed_save_leaves_the_file_already_there_loadable(tmp_path, monkeypatch):
    import json
    import subprocess
    import sys

    rng = np.random.default_rng(0)
    X = rng.normal(size=(30, 2))
    old = etmpc.LSSVR(gamma=0.5).fit(X, np.sin(X[:, 0]))
    path = tmp_path / "g.json"
    old.save(path)
    saved = path.read_bytes()
    new = etmpc.LSSVR(gamma=0.5).fit(X, np.cos(X[:, 0]))

    def full_disk(doc, fh):  # half the document written, then the disk is full
        text = json.dumps(doc)
        fh.write(text[: len(text) // 2])
        fh.flush()
        raise OSError(28, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(json, "dump", full_disk)
        with pytest.raises(OSError, match="No space left"):
            new.save(path)
    assert path.read_bytes() == saved and sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]
    np.testing.assert_array_equal(etmpc.LSSVR.load(path).predict(X), old.predict(X))
    # a real file-size limit: the write fails with EFBIG (SIGXFSZ ignored, as a shell's ulimit -f would)
    child = f"""
import resource, signal, numpy as np, etmpc
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
X = np.random.default_rng(0).normal(size=(300, 2))
m = etmpc.LSSVR(gamma=0.5).fit(X, np.cos(X[:, 0]))
resource.setrlimit(resource.RLIMIT_FSIZE, ({len(saved) // 2}, resource.RLIM_INFINITY))
try:
    m.save({str(path)!r})
except OSError as exc:
    print("failed", exc.errno)
"""
    proc = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, timeout=120)
    assert proc.stdout.split() == ["failed", "27"], proc.stderr  # EFBIG
    assert path.read_bytes() == saved and sorted(p.name for p in tmp_path.iterdir()) == ["g.json"]
    new.save(path)  # and a save that succeeds replaces it
    np.testing.assert_array_equal(etmpc.LSSVR.load(path).predict(X), new.predict(X))


def test_plot_paths_that_would_write_somewhere_unexpected_are_named(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    A, B = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([0.005, 0.1])
    mpc = etmpc.MPC(etmpc.LinearSystem(A, B), horizon=5, Q=np.eye(2), R=[[0.1]], P=np.eye(2), u_min=[-1], u_max=[1])
    res = etmpc.simulate(
        etmpc.LinearSystem(A, B), etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(every=2)), [1.0, 0.0], 4, [0, 0]
    )
    monkeypatch.chdir(tmp_path)
    (tmp_path / "figs").mkdir()
    open_before = plt.get_fignums()
    for path, text in (
        ("", "^path: is empty"),  # wrote a hidden ./.png
        ("  ", "^path: is empty"),
        ("figs", "^path: 'figs' is a folder; give a file in it such as 'figs/run.png'"),  # wrote figs.png beside it
        (tmp_path / "figs", "^path: .* is a folder"),
        ("new/", "^path: 'new/' is a folder"),
        (".png", "^path: '.png' has no name before its suffix; give a file name such as 'run.png'"),  # .png.png
        ("figs/.pdf", "^path: 'figs/.pdf' has no name before its suffix"),
    ):
        for draw in (res.plot, lambda p: etmpc.plot.compare([res], p)):
            with pytest.raises(etmpc.InvalidArgumentError, match=text):
                draw(path)
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["figs"] and plt.get_fignums() == open_before
    res.plot("figs/run.png")
    res.plot(".hidden.png")  # a hidden file with a suffix is a name
    res.plot("nosuffix")  # matplotlib's default format, appended
    assert sorted(p.name for p in tmp_path.rglob("*")) == [".hidden.png", "figs", "nosuffix.png", "run.png"]


def _coulomb(kind):
    """A mass with Coulomb friction, x = (position, velocity): piecewise in v, its Jacobian free of it."""
    ca = pytest.importorskip("casadi")
    sym = getattr(ca, kind)
    x, u = sym.sym("x", 2), sym.sym("u", 1)
    friction = {"sign": ca.sign(x[1]), "if_else": ca.if_else(x[1] > 0, 1, -1)}
    return ca, x, u, friction


@pytest.mark.parametrize("kind", ["SX", "MX"])
def test_a_casadi_model_with_piecewise_terms_is_not_affine(kind):
    ca, x, u, friction = _coulomb(kind)
    for term in friction.values():
        xn = ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * (u[0] - term))
        assert not etmpc.CasadiSystem(x, u, xn).is_affine  # was True: jacobian(sign(v)) is 0
        assert not etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[1], u[0] - term), dt=0.1).is_affine
    for piecewise in (ca.fabs(x[1]), ca.fmin(x[1], 1), ca.fmax(x[0], 0), ca.floor(x[1]), x[0] + (x[1] == 0)):
        assert not etmpc.CasadiSystem(x, u, ca.vertcat(x[0] + piecewise, x[1] + u[0])).is_affine
    linear = ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * u[0] - 0.3)
    assert etmpc.CasadiSystem(x, u, linear).is_affine
    assert etmpc.CasadiSystem.from_ode(x, u, ca.vertcat(x[1], u[0]), dt=0.1).is_affine
    assert etmpc.CasadiSystem(x, u, ca.vertcat(x[0] + ca.sign(3.0), x[1] + u[0])).is_affine  # a constant


def test_the_mpc_of_a_model_with_coulomb_friction_reaches_the_ipopt_optimum():
    ca, x, u, friction = _coulomb("SX")
    xn = ca.vertcat(x[0] + 0.1 * x[1], x[1] + 0.1 * (u[0] - friction["sign"]))
    system = etmpc.CasadiSystem(x, u, xn)
    N, x0 = 20, np.array([2.0, 1.0])
    kw = dict(horizon=N, Q=np.eye(2), R=[[0.1]], P=10 * np.eye(2), u_min=[-3], u_max=[3])
    sol = etmpc.MPC(system, **kw).solve(x0, [0.0, 0.0])
    # the reference: IPOPT on the same problem
    opti = ca.Opti()
    X, U = opti.variable(2, N + 1), opti.variable(1, N)
    F = ca.Function("F", [x, u], [xn])
    opti.subject_to(X[:, 0] == x0)
    cost = 10 * ca.sumsqr(X[:, N])
    for k in range(N):
        opti.subject_to(X[:, k + 1] == F(X[:, k], U[:, k]))
        opti.subject_to(opti.bounded(-3, U[:, k], 3))
        cost += ca.sumsqr(X[:, k]) + 0.1 * ca.sumsqr(U[:, k])
    opti.minimize(cost)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    ref = opti.solve()
    assert sol.status == etmpc.Status.CONVERGED and sol.iterations > 1
    assert sol.cost == pytest.approx(ref.value(cost), rel=1e-6)  # the single QP's plan cost 2× as much
    np.testing.assert_allclose(sol.inputs.ravel(), ref.value(U), atol=1e-4)


def test_casadi_batch_methods_name_a_wrong_shape():
    ca = pytest.importorskip("casadi")
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    s = etmpc.CasadiSystem(x, u, ca.vertcat(x[0] + ca.sin(x[1]), x[1] + u[0]))
    X, U = np.ones((3, 2)), np.ones((3, 1))
    for call, text in (
        (lambda: s.f_batch(np.ones((3, 3)), U), r"^X: expected shape \(N, 2\) with N >= 1, got \(3, 3\)"),
        (lambda: s.f_batch(X, np.ones((4, 1))), r"^U: expected shape \(3, 1\) \(N = 3 stages, as X\), got \(4, 1\)"),
        (lambda: s.f_batch(np.ones((0, 2)), np.ones((0, 1))), r"^X: expected shape \(N, 2\) with N >= 1, got \(0, 2\)"),
        (lambda: s.f_batch(np.ones(2), np.ones(1)), r"^X: expected shape \(N, 2\)"),  # was taken as N = 2
        (lambda: s.jacobians_batch(X, np.ones((3, 2))), r"^U: expected shape \(3, 1\)"),
        (lambda: s.hessian_batch(X, U, np.ones((2, 2))), r"^LAM: expected shape \(3, 2\)"),
        (lambda: s.derivatives_batch(X, U, np.ones((3, 3))), r"^LAM: expected shape \(3, 2\)"),
        (lambda: s.rollout([0.0, 0.0, 0.0], U), r"^x0: expected 2 states, got 3"),
        (lambda: s.rollout([0.0, 0.0], np.ones((3, 2))), r"^U: expected shape \(N, 1\) with N >= 1, got \(3, 2\)"),
        (lambda: s.rollout([0.0, 0.0], np.ones((0, 1))), r"^U: expected shape \(N, 1\)"),
        (lambda: s.f_batch([["a", "b"]], [[1.0]]), "^X: cannot be converted to a float array"),
        (lambda: s.hessian([0.0, 0.0], [0.0], [1.0]), "^lam: expected 2 weights, got 1"),
    ):
        with pytest.raises(etmpc.InvalidArgumentError, match=text):
            call()
    # a single input's N steps as a vector, as elsewhere
    np.testing.assert_array_equal(s.rollout([0.0, 0.0], np.ones(3)), s.rollout([0.0, 0.0], U))
    np.testing.assert_array_equal(s.f_batch(X, np.ones(3)), s.f_batch(X, U))


def test_a_jit_casadi_system_leaves_no_folder_in_the_temp_folder(tmp_path, monkeypatch):
    import shutil
    import tempfile

    ca = pytest.importorskip("casadi")
    if shutil.which("gcc") is None:
        pytest.skip("no C compiler")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # what TMPDIR sets
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    xn = ca.vertcat(x[0] + 0.1 * ca.sin(x[1]), x[1] + 0.1 * u[0])
    compiled = etmpc.CasadiSystem(x, u, xn, jit=True)
    assert list(tmp_path.iterdir()) == []  # an empty etmpc-jit-* folder per system before
    plain = etmpc.CasadiSystem(x, u, xn)
    X, U, LAM = np.full((4, 2), 0.3), np.full((4, 1), -0.2), np.ones((4, 2))
    # the compiled functions work without their files
    np.testing.assert_allclose(compiled.f_batch(X, U), plain.f_batch(X, U), rtol=1e-10)
    for a, b in zip(compiled.derivatives_batch(X, U, LAM), plain.derivatives_batch(X, U, LAM)):
        np.testing.assert_allclose(a, b, rtol=1e-10)
    np.testing.assert_allclose(compiled.rollout([0.1, 0.2], U), plain.rollout([0.1, 0.2], U), rtol=1e-10)
    mpc = etmpc.MPC(compiled, horizon=5, Q=np.eye(2), R=[[1.0]], P=np.eye(2))
    assert mpc.solve([0.5, 0.0], [0.0, 0.0]).status == etmpc.Status.CONVERGED
    # a failed compile (no compiler on PATH) leaves nothing either
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    with pytest.raises(etmpc.InvalidArgumentError, match="^jit: compiling the model failed"):
        etmpc.CasadiSystem(x, u, xn, jit=True)
    assert list(tmp_path.iterdir()) == []
