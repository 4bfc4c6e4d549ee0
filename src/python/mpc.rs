//! Bindings of the MPC: problem set-up, solves with the built-in or a Python system, and the
//! compensator taken from an LSSVR / OnlineLSSVR / FixedSizeLSSVR core object or a Python object
//! following the compensator protocol.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard, TryLockError};

use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::compensator::PyCompensator;
use super::lssvr::{PyFixedSize, PyLssvr, PyOnline};
use super::systems::{PyLinearSystem, PySystem, PyUnicycle};
use super::{shape2, values2, InvalidArgumentError, NumericalError, ReentrantSolveError};
use crate::error::MpcError;
use crate::lssvr::Expansion;
use crate::mpc::{
    Compensated, Compensator, EarlyDrop, Mode, Mpc, MpcProblem, MpcSettings, MultistartOptions, Reference, Solution, SolveOptions,
    WarmStart,
};
use crate::systems::{Dynamics, LinearSystem, Unicycle};

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyMpc>()
}

fn mpc_err(e: MpcError) -> PyErr {
    match e {
        MpcError::InvalidArgument { .. } | MpcError::InvalidModel(_) => InvalidArgumentError::new_err(e.to_string()),
        MpcError::Model(_) => NumericalError::new_err(e.to_string()),
        MpcError::Interrupted => pyo3::exceptions::PyKeyboardInterrupt::new_err(e.to_string()),
    }
}

enum System {
    Unicycle(Unicycle),
    Linear(LinearSystem),
    Python(PySystem),
}

impl System {
    fn dynamics(&self) -> &(dyn Dynamics + Sync) {
        match self {
            System::Unicycle(s) => s,
            System::Linear(s) => s,
            System::Python(s) => s,
        }
    }
}

/// The linearised MPC (the Python class `etmpc.MPC` wraps it). The solver (its Clarabel
/// workspaces) sits behind a mutex (`Solver`): a solve from a second thread waits its turn,
/// without the GIL, instead of failing with "Already borrowed"; one re-entered from inside a solve
/// raises `ReentrantSolveError`.
#[pyclass(module = "etmpc._core", name = "MpcCore", frozen)]
pub(crate) struct PyMpc {
    inner: Solver,
    problem: MpcProblem,
    system: System,
}

/// The solver behind a mutex that knows which thread holds it: a solve from a second thread
/// waits its turn without the GIL, one re-entered from the holding thread (a Python system's
/// method calling `solve` on the MPC it is being solved by) is an error instead of a deadlock.
struct Solver {
    mpc: Mutex<Mpc>,
    holder: AtomicU64,
}

/// The holder's mark, released when the guard drops.
struct Held<'a> {
    guard: MutexGuard<'a, Mpc>,
    holder: &'a AtomicU64,
}

impl Drop for Held<'_> {
    fn drop(&mut self) {
        self.holder.store(0, Ordering::Release);
    }
}

impl std::ops::Deref for Held<'_> {
    type Target = Mpc;
    fn deref(&self) -> &Mpc {
        &self.guard
    }
}

impl std::ops::DerefMut for Held<'_> {
    fn deref_mut(&mut self) -> &mut Mpc {
        &mut self.guard
    }
}

/// A number per thread, never 0 (0 marks a free solver).
fn thread_mark() -> u64 {
    static NEXT: AtomicU64 = AtomicU64::new(1);
    thread_local!(static MARK: u64 = NEXT.fetch_add(1, Ordering::Relaxed));
    MARK.with(|m| *m)
}

impl Solver {
    fn new(mpc: Mpc) -> Self {
        Self { mpc: Mutex::new(mpc), holder: AtomicU64::new(0) }
    }

    /// The solver, waited for without the GIL (a guard cannot leave `detach`, so wait there and
    /// retry).
    fn lock(&self, py: Python<'_>) -> PyResult<Held<'_>> {
        let me = thread_mark();
        loop {
            let guard = match self.mpc.try_lock() {
                Ok(g) => g,
                // A panic inside a solve is a bug, and the solver's state is rebuilt by every solve.
                Err(TryLockError::Poisoned(p)) => p.into_inner(),
                Err(TryLockError::WouldBlock) if self.holder.load(Ordering::Acquire) == me => {
                    return Err(ReentrantSolveError::new_err(
                        "solve: called from inside a solve of the same MPC (e.g. from the system's methods); use a second MPC",
                    ));
                }
                Err(TryLockError::WouldBlock) => {
                    py.detach(|| drop(self.mpc.lock()));
                    continue;
                }
            };
            self.holder.store(me, Ordering::Release);
            return Ok(Held { guard, holder: &self.holder });
        }
    }
}

/// Whether a signal handler raised (Ctrl-C's `KeyboardInterrupt`); the exception is kept in
/// `raised` for the caller.
fn pending_signal(py: Python<'_>, raised: &Mutex<Option<PyErr>>) -> bool {
    match py.check_signals() {
        Ok(()) => false,
        Err(e) => {
            *raised.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
            true
        }
    }
}

fn parse_mode(mode: &Bound<'_, PyAny>) -> PyResult<Mode> {
    match mode.extract::<String>().as_deref() {
        Ok("sqp") => Ok(Mode::Sqp),
        Ok("rti") => Ok(Mode::Rti),
        Ok(other) => Err(InvalidArgumentError::new_err(format!("mode: unknown mode {other:?}; expected 'sqp' or 'rti'"))),
        Err(_) => Err(super::InvalidTypeError::new_err(format!("mode: must be 'sqp' or 'rti', got {}", super::describe(mode)))),
    }
}

fn square(arg: &'static str, m: &PyReadonlyArray2<'_, f64>) -> PyResult<(Vec<f64>, usize)> {
    let (r, c) = shape2(m);
    if r != c {
        return Err(InvalidArgumentError::new_err(format!("{arg}: must be square, got {r}×{c}")));
    }
    Ok((values2(m).into_owned(), r))
}

/// `early_drop=`: None (the core's rule), False (none), or (after, slope_factor, margin,
/// settled_contraction, settled_margin).
fn parse_early_drop(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<EarlyDrop>> {
    let Some(obj) = obj.filter(|o| !o.is_none()) else { return Ok(Some(EarlyDrop::default())) };
    if let Ok(on) = obj.cast::<pyo3::types::PyBool>() {
        return Ok(on.is_true().then(EarlyDrop::default));
    }
    let (after, slope_factor, margin, settled_contraction, settled_margin): (usize, f64, f64, f64, f64) = obj.extract().map_err(|_| {
        super::InvalidTypeError::new_err(format!(
            "early_drop: must be True, False or (after, slope_factor, margin, settled_contraction, settled_margin), got {}",
            super::describe(obj)
        ))
    })?;
    Ok(Some(EarlyDrop { after, slope_factor, margin, settled_contraction, settled_margin }))
}

impl PyMpc {
    /// Runs `f` with the prediction model f + g, g from `compensator` (an LSSVR family core
    /// object, evaluated natively, or a Python object), and whether the model needs the GIL;
    /// then raises what the user's system or compensator raised during the solve, unchanged.
    fn with_model<'py, T>(
        &self,
        compensator: Option<&Bound<'py, PyAny>>,
        f: impl FnOnce(&Compensated<'_>, bool) -> PyResult<Result<T, MpcError>>,
    ) -> PyResult<T> {
        let lssvr_ref;
        let online_ref;
        let fixed_ref;
        let expansion: Option<Expansion<'_>>;
        let python: Option<PyCompensator>;
        (expansion, python) = match compensator {
            None => (None, None),
            Some(c) => {
                if let Ok(m) = c.cast::<PyLssvr>() {
                    lssvr_ref = m.get();
                    (Some(lssvr_ref.inner.expansion()), None)
                } else if let Ok(m) = c.cast::<PyOnline>() {
                    online_ref = m.get().read();
                    (Some(online_ref.expansion().map_err(super::to_py)?), None)
                } else if let Ok(m) = c.cast::<PyFixedSize>() {
                    fixed_ref = m.get().read();
                    (Some(fixed_ref.expansion()), None)
                } else {
                    (None, Some(PyCompensator::new(c, self.problem.nx, self.problem.nu)?))
                }
            }
        };
        let g: Option<&dyn Compensator> = match (&expansion, &python) {
            (Some(e), _) => Some(e),
            (None, Some(p)) => Some(p),
            (None, None) => None,
        };
        let model = Compensated::new(self.system.dynamics(), g).map_err(InvalidArgumentError::new_err)?;
        if let System::Python(s) = &self.system {
            s.take_error();
        }
        // A Python system or compensator needs the GIL for every call; the built-ins run without it.
        let needs_gil = matches!(self.system, System::Python(_)) || python.is_some();
        let result = f(&model, needs_gil)?;
        // An exception from the user's system or compensator is raised as it was (with a note
        // saying where).
        let raised = match &self.system {
            System::Python(s) => s.take_error(),
            _ => None,
        }
        .or_else(|| python.as_ref().and_then(PyCompensator::take_error));
        match (result, raised) {
            (Err(MpcError::Model(_)), Some(e)) => Err(e),
            (result, _) => result.map_err(mpc_err),
        }
    }

    /// `solve` on the locked solver: under the GIL where the model needs it, else without it;
    /// Ctrl-C (Python only notes the signal; the solve asks between SQP iterations) is raised as
    /// the signal handler raised it.
    fn run<T: Send>(
        &self,
        py: Python<'_>,
        needs_gil: bool,
        mode: Option<Mode>,
        solve: impl FnOnce(&mut Mpc, &SolveOptions<'_>) -> Result<T, MpcError> + Send,
        inner: &mut Held<'_>,
    ) -> PyResult<Result<T, MpcError>> {
        let interrupt: Mutex<Option<PyErr>> = Mutex::new(None);
        let solver = &mut **inner;
        let result = if needs_gil {
            let cancel = || Python::attach(|py| pending_signal(py, &interrupt));
            solve(solver, &SolveOptions { mode, cancel: Some(&cancel) })
        } else {
            let interrupt = &interrupt;
            py.detach(|| {
                let cancel = || Python::attach(|py| pending_signal(py, interrupt));
                solve(solver, &SolveOptions { mode, cancel: Some(&cancel) })
            })
        };
        match interrupt.into_inner().unwrap_or_else(|p| p.into_inner()) {
            Some(e) => Err(e),
            None => Ok(result),
        }
    }

    fn solution_dict<'py>(&self, py: Python<'py>, sol: Solution) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let pb = &self.problem;
        d.set_item("inputs", super::matrix(py, sol.inputs, pb.horizon, pb.nu))?;
        d.set_item("states", super::matrix(py, sol.states, pb.horizon + 1, pb.nx))?;
        let rows = if sol.multipliers.is_empty() { 0 } else { pb.horizon };
        d.set_item("multipliers", super::matrix(py, sol.multipliers, rows, pb.nx))?;
        d.set_item("cost", sol.cost)?;
        d.set_item("constraint_violation", sol.constraint_violation)?;
        d.set_item("iterations", sol.iterations)?;
        d.set_item("qp_iterations", sol.qp_iterations)?;
        d.set_item("riccati_steps", sol.riccati_steps)?;
        d.set_item("status", sol.status.code())?;
        d.set_item("message", sol.status.message())?;
        d.set_item("success", sol.status.is_success())?;
        d.set_item("solve_time", sol.solve_time)?;
        d.set_item("qp_time", sol.qp_time)?;
        d.set_item("model_time", sol.model_time)?;
        Ok(d)
    }
}

#[pymethods]
impl PyMpc {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (system, horizon, q, r, p, u_min, u_max, x_min, x_max, terminal_alpha, mode, max_iter, tol, line_search))]
    fn new(
        system: &Bound<'_, PyAny>,
        horizon: &Bound<'_, PyAny>,
        q: PyReadonlyArray2<'_, f64>,
        r: PyReadonlyArray2<'_, f64>,
        p: PyReadonlyArray2<'_, f64>,
        u_min: Vec<f64>,
        u_max: Vec<f64>,
        x_min: Vec<f64>,
        x_max: Vec<f64>,
        terminal_alpha: Option<f64>,
        mode: &Bound<'_, PyAny>,
        max_iter: &Bound<'_, PyAny>,
        tol: f64,
        line_search: bool,
    ) -> PyResult<Self> {
        let (horizon, max_iter) = (super::count("horizon", horizon)?, super::count("max_iter", max_iter)?);
        let (q, nx) = square("Q", &q)?;
        let (r, nu) = square("R", &r)?;
        let (p, np) = square("P", &p)?;
        if np != nx {
            return Err(InvalidArgumentError::new_err(format!("P: is {np}×{np} but Q is {nx}×{nx}")));
        }
        let sys = if let Ok(u) = system.cast::<PyUnicycle>() {
            System::Unicycle(u.get().inner)
        } else if let Ok(l) = system.cast::<PyLinearSystem>() {
            System::Linear(l.get().inner.clone())
        } else {
            System::Python(PySystem::new(system, nx, nu)?)
        };
        let d = sys.dynamics();
        if d.nx() != nx || d.nu() != nu {
            return Err(InvalidArgumentError::new_err(format!(
                "Q: is {nx}×{nx} and R {nu}×{nu}, but the system has {} states and {} inputs",
                d.nx(),
                d.nu()
            )));
        }
        let mode = parse_mode(mode)?;
        let problem = MpcProblem { nx, nu, horizon, q, r, p, u_min, u_max, x_min, x_max, terminal_alpha };
        let settings = MpcSettings { mode, max_iter, tol, line_search, ..Default::default() };
        let inner = Mpc::new(problem.clone(), settings).map_err(mpc_err)?;
        Ok(Self { inner: Solver::new(inner), problem, system: sys })
    }

    /// Solves from x0; returns a dict of the plan (the Python layer makes it a Solution).
    /// `reference`: nx or (N+1)·nx values; `u_ref`: nu or N·nu; the warm start's parts flat.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (x0, reference, u_ref=None, warm_inputs=None, warm_states=None, warm_multipliers=None, tightening=None, compensator=None, mode=None))]
    fn solve<'py>(
        &self,
        py: Python<'py>,
        x0: Vec<f64>,
        reference: Vec<f64>,
        u_ref: Option<Vec<f64>>,
        warm_inputs: Option<Vec<f64>>,
        warm_states: Option<Vec<f64>>,
        warm_multipliers: Option<Vec<f64>>,
        tightening: Option<Vec<f64>>,
        compensator: Option<&Bound<'py, PyAny>>,
        mode: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mode = mode.map(parse_mode).transpose()?;
        let reference = Reference::new(&self.problem, &reference, u_ref.as_deref()).map_err(mpc_err)?;
        let warm = WarmStart { inputs: warm_inputs.as_deref(), states: warm_states.as_deref(), multipliers: warm_multipliers.as_deref() };
        let tightening = tightening.as_deref();
        let sol = self.with_model(compensator, |model, needs_gil| {
            let mut inner = self.inner.lock(py)?;
            self.run(
                py,
                needs_gil,
                mode,
                |solver, options| solver.solve_with(options, model, &x0, &reference, &warm, tightening),
                &mut inner,
            )
        })?;
        self.solution_dict(py, sol)
    }

    /// The best plan from each of `starts` ((inputs, states, multipliers), flat or None each):
    /// the core's multistart, in parallel where the model needs no GIL, else one start after the
    /// other; `early_drop` None: the core's default rule, False: none, or the rule's five
    /// constants (see `EarlyDrop`). Returns the plan's dict with `start` (its index), `dropped` and
    /// `total_iterations`.
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    #[pyo3(signature = (x0, reference, starts, u_ref=None, tightening=None, compensator=None, mode=None, early_drop=None, parallel=true))]
    fn solve_multistart<'py>(
        &self,
        py: Python<'py>,
        x0: Vec<f64>,
        reference: Vec<f64>,
        starts: Vec<(Option<Vec<f64>>, Option<Vec<f64>>, Option<Vec<f64>>)>,
        u_ref: Option<Vec<f64>>,
        tightening: Option<Vec<f64>>,
        compensator: Option<&Bound<'py, PyAny>>,
        mode: Option<&Bound<'py, PyAny>>,
        early_drop: Option<&Bound<'py, PyAny>>,
        parallel: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let mode = mode.map(parse_mode).transpose()?;
        let early_drop = parse_early_drop(early_drop)?;
        let reference = Reference::new(&self.problem, &reference, u_ref.as_deref()).map_err(mpc_err)?;
        let warm: Vec<WarmStart<'_>> =
            starts.iter().map(|(u, x, y)| WarmStart { inputs: u.as_deref(), states: x.as_deref(), multipliers: y.as_deref() }).collect();
        let tightening = tightening.as_deref();
        let found = self.with_model(compensator, |model, needs_gil| {
            let multistart = MultistartOptions { parallel: parallel && !needs_gil, early_drop };
            let mut inner = self.inner.lock(py)?;
            self.run(
                py,
                needs_gil,
                mode,
                |solver, options| solver.solve_multistart(options, &multistart, model, &x0, &reference, &warm, tightening),
                &mut inner,
            )
        })?;
        let d = self.solution_dict(py, found.solution)?;
        d.set_item("start", found.start)?;
        d.set_item("dropped", found.dropped)?;
        d.set_item("total_iterations", found.iterations)?;
        Ok(d)
    }
    #[getter]
    fn horizon(&self) -> usize {
        self.problem.horizon
    }
    #[getter]
    fn nx(&self) -> usize {
        self.problem.nx
    }
    #[getter]
    fn nu(&self) -> usize {
        self.problem.nu
    }
}
