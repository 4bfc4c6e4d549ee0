//! Bindings of the built-in systems.

use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayMethods};
use pyo3::prelude::*;

use super::{bounds_err, float_values, matrix, InvalidArgumentError};
use crate::error::ModelError;
use crate::systems::{
    default_jacobians_stages, default_rollout, default_step_stages, default_weighted_hessian_stages, Dynamics, LinearSystem, ModelResult,
    Unicycle,
};

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyUnicycle>()?;
    m.add_class::<PyLinearSystem>()
}

/// A shape as numpy prints it: (2,), (2, 1).
pub(super) fn shape_text(shape: &[usize]) -> String {
    match shape {
        [n] => format!("({n},)"),
        _ => format!("({})", shape.iter().map(|n| n.to_string()).collect::<Vec<_>>().join(", ")),
    }
}

fn check_point(sys: &dyn Dynamics, x: &[f64], u: &[f64]) -> PyResult<()> {
    if x.len() != sys.nx() {
        return Err(InvalidArgumentError::new_err(format!("x: expected {} states, got {}", sys.nx(), x.len())));
    }
    if u.len() != sys.nu() {
        return Err(InvalidArgumentError::new_err(format!("u: expected {} inputs, got {}", sys.nu(), u.len())));
    }
    if x.iter().chain(u).any(|v| !v.is_finite()) {
        return Err(InvalidArgumentError::new_err(format!(
            "{}: contains NaN or infinite values",
            if x.iter().any(|v| !v.is_finite()) { "x" } else { "u" }
        )));
    }
    Ok(())
}

/// A point argument (array-like: (n,), a column (n, 1), or a scalar for n = 1) as its values.
fn point(arg: &str, v: &Bound<'_, PyAny>) -> PyResult<Vec<f64>> {
    let (shape, values) = float_values(v, arg).map_err(InvalidArgumentError::new_err)?;
    if shape.iter().filter(|&&s| s != 1).count() > 1 {
        return Err(InvalidArgumentError::new_err(format!("{arg}: expected a vector, got shape {shape:?}")));
    }
    Ok(values)
}

fn step<'py>(py: Python<'py>, sys: &dyn Dynamics, x: &[f64], u: &[f64]) -> PyResult<Bound<'py, PyArray1<f64>>> {
    check_point(sys, x, u)?;
    let mut out = vec![0.0; sys.nx()];
    sys.step(x, u, &mut out).map_err(|e| InvalidArgumentError::new_err(e.to_string()))?;
    Ok(out.into_pyarray(py))
}

type Jacobians<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn jacobians<'py>(py: Python<'py>, sys: &dyn Dynamics, x: &[f64], u: &[f64]) -> PyResult<Jacobians<'py>> {
    check_point(sys, x, u)?;
    let (nx, nu) = (sys.nx(), sys.nu());
    let (mut a, mut b) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
    sys.jacobians(x, u, &mut a, &mut b).map_err(|e| InvalidArgumentError::new_err(e.to_string()))?;
    Ok((matrix(py, a, nx, nx), matrix(py, b, nx, nu)))
}

/// The unicycle of Section VI, (24): x⁺ = x + T [(1 + δ) v cos θ, v sin θ, ω].
///
/// The state is x = (r^x, r^y, θ) (position in length units, heading in radians), the input
/// u = (v, ω) (speed, turn rate). δ = 0 is the nominal model f; `Unicycle(dt, delta=0.4)` is the
/// paper's plant, whose disturbance d = (δ v T cos θ, 0, 0) the compensator learns. Exact
/// Jacobians and Hessians are computed in Rust, so the MPC takes Newton steps on it.
///
/// Parameters
/// ----------
/// dt : float, default 0.2
///     The sample time T > 0 (seconds).
/// delta : float, default 0
///     The relative error δ of the x-velocity (finite).
///
/// Raises
/// ------
/// InvalidArgumentError
///     dt not finite and > 0, or delta not finite.
#[pyclass(module = "etmpc._core", name = "Unicycle", frozen)]
pub(crate) struct PyUnicycle {
    pub(crate) inner: Unicycle,
}

#[pymethods]
impl PyUnicycle {
    #[new]
    #[pyo3(signature = (dt=0.2, delta=0.0))]
    fn new(dt: f64, delta: f64) -> PyResult<Self> {
        Ok(Self { inner: Unicycle::new(dt, delta).map_err(bounds_err)? })
    }
    /// The sample time T (seconds).
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }
    /// The relative error δ of the x-velocity (0 for the nominal model).
    #[getter]
    fn delta(&self) -> f64 {
        self.inner.delta
    }
    /// The number of states, 3.
    #[getter]
    fn nx(&self) -> usize {
        3
    }
    /// The number of inputs, 2.
    #[getter]
    fn nu(&self) -> usize {
        2
    }
    /// The exact Lipschitz constant L_f of f in x over the input box (Assumption 1): with
    /// v_max = max(|u_min[0]|, |u_max[0]|), ‖∂f/∂x‖₂ ≤ (s + √(s² + 4))/2, s = T v_max max(|1+δ|, 1).
    /// `Constants.compute` takes it from here for any system that has this method.
    ///
    /// Parameters
    /// ----------
    /// u_min, u_max : sequence of float, length 2
    ///     The input box (finite speed bounds).
    ///
    /// Returns
    /// -------
    /// float
    ///     L_f ≥ 1.
    fn state_lipschitz(&self, u_min: Vec<f64>, u_max: Vec<f64>) -> PyResult<f64> {
        if u_min.len() != 2 || u_max.len() != 2 {
            return Err(InvalidArgumentError::new_err(format!(
                "u_min: the unicycle has 2 inputs, got {} and {} bounds",
                u_min.len(),
                u_max.len()
            )));
        }
        self.inner.state_lipschitz(u_min[0].abs().max(u_max[0].abs())).map_err(bounds_err)
    }
    /// The next state x⁺ = f(x, u).
    ///
    /// Parameters
    /// ----------
    /// x : array_like, shape (3,)
    ///     (r^x, r^y, θ).
    /// u : array_like, shape (2,)
    ///     (v, ω).
    ///
    /// Returns
    /// -------
    /// numpy.ndarray, shape (3,)
    ///     x⁺.
    fn f<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>, u: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        step(py, &self.inner, &point("x", x)?, &point("u", u)?)
    }
    /// The Jacobians of f at (x, u).
    ///
    /// Parameters
    /// ----------
    /// x : array_like, shape (3,)
    ///     (r^x, r^y, θ).
    /// u : array_like, shape (2,)
    ///     (v, ω).
    ///
    /// Returns
    /// -------
    /// A : numpy.ndarray, shape (3, 3)
    ///     ∂f/∂x.
    /// B : numpy.ndarray, shape (3, 2)
    ///     ∂f/∂u.
    fn jacobians<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>, u: &Bound<'py, PyAny>) -> PyResult<Jacobians<'py>> {
        jacobians(py, &self.inner, &point("x", x)?, &point("u", u)?)
    }
    fn __repr__(&self) -> String {
        format!("Unicycle(dt={}, delta={})", self.inner.dt, self.inner.delta)
    }
}

/// The linear system x⁺ = A x + B u.
///
/// With a `LinearSystem` and no compensator the MPC's problem is one convex QP, solved exactly
/// (to 1e-10). `LinearSystem(A, B)` is also the quickest way to put a linearised model of your
/// plant under the event-triggered controller.
///
/// Parameters
/// ----------
/// A : array_like, shape (n, n)
///     The state matrix, in any memory order.
/// B : array_like, shape (n, m) or (n,)
///     The input matrix; 1-D for one input.
///
/// Raises
/// ------
/// InvalidArgumentError
///     A not square, B's rows not A's, or an entry that is not a finite real number.
#[pyclass(module = "etmpc._core", name = "LinearSystem", frozen)]
pub(crate) struct PyLinearSystem {
    pub(crate) inner: LinearSystem,
    a: Vec<f64>,
    b: Vec<f64>,
}

#[pymethods]
impl PyLinearSystem {
    /// `A` (n, n) and `B` (n, m), or (n,) for one input: any array-like, in any memory order.
    #[new]
    #[pyo3(signature = (A, B))]
    #[allow(non_snake_case)] // the matrices' names in every formula and error message
    fn new(A: &Bound<'_, PyAny>, B: &Bound<'_, PyAny>) -> PyResult<Self> {
        let (a, b) = (A, B);
        let (sa, av) = float_values(a, "A").map_err(InvalidArgumentError::new_err)?;
        let (sb, bv) = float_values(b, "B").map_err(InvalidArgumentError::new_err)?;
        let (ra, ca) = match sa[..] {
            [r, c] if r == c => (r, c),
            _ => return Err(InvalidArgumentError::new_err(format!("A: must be a square matrix, got shape {sa:?}"))),
        };
        let (rb, cb) = match sb[..] {
            [r] => (r, 1),
            [r, c] => (r, c),
            _ => return Err(InvalidArgumentError::new_err(format!("B: must be a matrix (n, m) or a vector (n,), got shape {sb:?}"))),
        };
        if rb != ra {
            return Err(InvalidArgumentError::new_err(format!("B: has {rb} rows but A has {ra}")));
        }
        let _ = ca;
        let inner = LinearSystem::new(av.clone(), ra, bv.clone(), cb).map_err(bounds_err)?;
        Ok(Self { inner, a: av, b: bv })
    }
    /// The number of states n.
    #[getter]
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    /// The number of inputs m.
    #[getter]
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    /// A copy of A, shape (n, n).
    #[getter(A)]
    fn a_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, self.a.clone(), self.inner.nx(), self.inner.nx())
    }
    /// A copy of B, shape (n, m).
    #[getter(B)]
    fn b_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, self.b.clone(), self.inner.nx(), self.inner.nu())
    }
    /// The next state x⁺ = A x + B u.
    ///
    /// Parameters
    /// ----------
    /// x : array_like, shape (n,)
    ///     The state.
    /// u : array_like, shape (m,)
    ///     The input (a scalar for m = 1).
    ///
    /// Returns
    /// -------
    /// numpy.ndarray, shape (n,)
    ///     x⁺.
    fn f<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>, u: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        step(py, &self.inner, &point("x", x)?, &point("u", u)?)
    }
    /// The Jacobians (A, B), whatever (x, u).
    ///
    /// Parameters
    /// ----------
    /// x : array_like, shape (n,)
    ///     The state (its shape is checked).
    /// u : array_like, shape (m,)
    ///     The input.
    ///
    /// Returns
    /// -------
    /// A : numpy.ndarray, shape (n, n)
    ///     ∂f/∂x.
    /// B : numpy.ndarray, shape (n, m)
    ///     ∂f/∂u.
    fn jacobians<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>, u: &Bound<'py, PyAny>) -> PyResult<Jacobians<'py>> {
        jacobians(py, &self.inner, &point("x", x)?, &point("u", u)?)
    }
}

/// A system written in Python (or CasADi through `etmpc.CasadiSystem`): required `f(x, u)` and
/// `jacobians(x, u) -> (A, B)`; optional `hessian(x, u, lam)` (Σᵣ λᵣ∇²fᵣ over (x, u)) and the
/// horizon-at-once forms `f_batch(X, U)`, `jacobians_batch(X, U)`, `hessian_batch(X, U, LAM)`
/// `derivatives_batch(X, U, LAM) -> (A, B, H)` (Jacobians and Hessians in one call) and
/// `rollout(x0, U)`, which the MPC then calls once per SQP iteration instead of once per stage.
/// Every returned array's shape is checked.
pub(crate) struct PySystem {
    obj: Py<PyAny>,
    /// The exception a method raised, handed back to the caller unchanged by `take_error`.
    error: std::sync::Mutex<Option<PyErr>>,
    nx: usize,
    nu: usize,
    hessian: bool,
    affine: bool,
    batch: Batch,
}

/// The functions of `CasadiSystem._stage_evaluators`, in its order.
#[derive(Clone, Copy)]
enum Buffered {
    F = 0,
    Jacobians = 1,
    Derivatives = 2,
    Rollout = 3,
}

/// Which horizon-at-once methods the Python object has.
#[derive(Clone, Copy)]
struct Batch {
    f: bool,
    jacobians: bool,
    hessian: bool,
    derivatives: bool,
    rollout: bool,
    /// An `etmpc.CasadiSystem`: f and the derivatives are evaluated through its CasADi buffers
    /// (`_stage_evaluators`), without a Python call that checks and copies the arrays.
    buffers: bool,
}

impl PySystem {
    pub(crate) fn new(obj: &Bound<'_, PyAny>, nx: usize, nu: usize) -> PyResult<Self> {
        for name in ["f", "jacobians"] {
            if !obj.hasattr(name)? {
                return Err(InvalidArgumentError::new_err(format!(
                    "system: has no method {name}(x, u); give an etmpc system, an etmpc.CasadiSystem, or an object with f and jacobians"
                )));
            }
        }
        let has = |name: &str| obj.hasattr(name);
        let batch = Batch {
            f: has("f_batch")?,
            jacobians: has("jacobians_batch")?,
            hessian: has("hessian_batch")?,
            derivatives: has("derivatives_batch")?,
            rollout: has("rollout")?,
            buffers: has("_stage_evaluators")?,
        };
        // An object without the attribute is not affine; one whose property raises is a bug
        // in the system, reported as such.
        let affine = match obj.getattr("is_affine") {
            // A bool (Python's or numpy's) only: "no" would otherwise read as True.
            Ok(v) if v.is_instance_of::<pyo3::types::PyBool>() || v.get_type().name().is_ok_and(|n| n == "bool" || n == "bool_") => {
                v.is_truthy()?
            }
            Ok(v) => {
                return Err(super::InvalidTypeError::new_err(format!(
                    "system: is_affine must be True or False, got {}",
                    super::describe(&v)
                )));
            }
            Err(e) if e.is_instance_of::<pyo3::exceptions::PyAttributeError>(obj.py()) => false,
            Err(e) => {
                let err = InvalidArgumentError::new_err(format!("system: reading is_affine raised {e}"));
                err.set_cause(obj.py(), Some(e));
                return Err(err);
            }
        };
        Ok(Self {
            obj: obj.clone().unbind(),
            error: std::sync::Mutex::new(None),
            nx,
            nu,
            hessian: has("hessian")? || batch.hessian,
            affine,
            batch,
        })
    }

    /// Calls `name(*args)`, and returns its outputs checked against `shapes` (see [`call_method`]).
    fn call(
        &self,
        name: &str,
        args: impl FnOnce(Python<'_>) -> Vec<Bound<'_, PyAny>>,
        shapes: &[&[Vec<usize>]],
    ) -> Result<Vec<Vec<f64>>, ModelError> {
        call_method(&self.obj, "system", &self.error, name, args, shapes)
    }

    /// The exception a method raised during the last solve, if any (taken, so reported once).
    pub(crate) fn take_error(&self) -> Option<PyErr> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    /// Evaluates one of the CasADi system's functions over `n` stages (`which`: see [`Buffered`])
    /// in its own buffers: `inputs` (row-major (n × width) each, which is the layout of the
    /// column-major (width × n) arguments) are written into its arguments, and `read` gets its
    /// results, column-major. Errors are reported as `label` (the batch method this stands for)
    /// raising them.
    fn through_buffers(&self, which: Buffered, n: usize, label: &str, inputs: &[&[f64]], read: impl FnOnce(&[&[f64]])) -> ModelResult {
        let which = which as usize;
        Python::attach(|py| {
            let raised = |e: PyErr| {
                let message = format!("system.{label} raised {e}");
                *self.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                ModelError::Raised(message)
            };
            let evaluator = self
                .obj
                .bind(py)
                .call_method1(pyo3::intern!(py, "_stage_evaluators"), (n,))
                .and_then(|e| e.get_item(which))
                .map_err(raised)?;
            let lock = evaluator.getattr(pyo3::intern!(py, "lock")).map_err(raised)?;
            lock.call_method0(pyo3::intern!(py, "acquire")).map_err(raised)?;
            let evaluated = (|| -> PyResult<()> {
                let args = evaluator.getattr(pyo3::intern!(py, "args"))?;
                for (i, values) in inputs.iter().enumerate() {
                    let arg = args.get_item(i)?.cast_into::<numpy::PyArrayDyn<f64>>()?;
                    arg.try_readwrite()?.as_slice_mut()?.copy_from_slice(values);
                }
                evaluator.getattr(pyo3::intern!(py, "trigger"))?.call0()?;
                let results: Vec<_> = evaluator
                    .getattr(pyo3::intern!(py, "results"))?
                    .try_iter()?
                    .map(|r| Ok(r?.cast_into::<numpy::PyArrayDyn<f64>>()?.try_readonly()?))
                    .collect::<PyResult<_>>()?;
                let slices: Vec<&[f64]> = results.iter().map(|r| r.as_slice()).collect::<Result<_, _>>()?;
                read(&slices);
                Ok(())
            })();
            let released = lock.call_method0(pyo3::intern!(py, "release"));
            evaluated.and(released.map(drop)).map_err(raised)
        })
    }

    fn array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyAny> {
        PyArray1::from_slice(py, v).into_any()
    }
    fn array2<'py>(py: Python<'py>, v: &[f64], cols: usize) -> Bound<'py, PyAny> {
        matrix(py, v.to_vec(), v.len() / cols, cols).into_any()
    }
    /// (n,) or, for one column, (n, 1) too.
    fn vector_shapes(n: usize) -> Vec<Vec<usize>> {
        vec![vec![n], vec![n, 1]]
    }
    /// The Jacobians of every stage (`jacobians_batch`, else a loop over `jacobians`): what
    /// `derivatives_stages` calls where the system has no `derivatives_batch`.
    fn jacobians_stages(&self, xs: &[f64], us: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
        if !self.batch.jacobians {
            return default_jacobians_stages(self, xs, us, a, b);
        }
        let (nx, nu) = (self.nx, self.nu);
        let n = xs.len() / nx;
        if self.batch.buffers {
            return self.through_buffers(Buffered::Jacobians, n, "jacobians_batch", &[xs, us], |r| {
                transpose_blocks(r[0], n, nx, nx, a);
                transpose_blocks(r[1], n, nx, nu, b);
            });
        }
        let parts = self.call(
            "jacobians_batch",
            |py| vec![Self::array2(py, xs, nx), Self::array2(py, us, nu)],
            &[&[vec![n, nx, nx]], &[vec![n, nx, nu]]],
        )?;
        a.copy_from_slice(&parts[0]);
        b.copy_from_slice(&parts[1]);
        Ok(())
    }
    /// The weighted Hessians of every stage (`hessian_batch`, else a loop over `hessian`).
    fn weighted_hessian_stages(&self, xs: &[f64], us: &[f64], ys: &[f64], out: &mut [f64]) -> ModelResult {
        if !self.batch.hessian {
            return default_weighted_hessian_stages(self, xs, us, ys, out);
        }
        let (nx, nu) = (self.nx, self.nu);
        let (n, d) = (xs.len() / nx, nx + nu);
        let v = self.call(
            "hessian_batch",
            |py| vec![Self::array2(py, xs, nx), Self::array2(py, us, nu), Self::array2(py, ys, nx)],
            &[&[vec![n, d, d]]],
        )?;
        out.copy_from_slice(&v[0]);
        Ok(())
    }
}

impl Dynamics for PySystem {
    fn nx(&self) -> usize {
        self.nx
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult {
        let v = self.call("f", |py| vec![Self::array1(py, x), Self::array1(py, u)], &[&Self::vector_shapes(self.nx)])?;
        out.copy_from_slice(&v[0]);
        Ok(())
    }
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
        let (nx, nu) = (self.nx, self.nu);
        let b_shapes = if nu == 1 { Self::vector_shapes(nx) } else { vec![vec![nx, nu]] };
        let parts = self.call("jacobians", |py| vec![Self::array1(py, x), Self::array1(py, u)], &[&[vec![nx, nx]], &b_shapes])?;
        a.copy_from_slice(&parts[0]);
        b.copy_from_slice(&parts[1]);
        Ok(())
    }
    fn has_second_derivatives(&self) -> bool {
        self.hessian
    }
    fn is_affine(&self) -> bool {
        self.affine
    }
    fn weighted_hessian(&self, x: &[f64], u: &[f64], y: &[f64], out: &mut [f64]) -> ModelResult {
        let d = self.nx + self.nu;
        let v = self.call("hessian", |py| vec![Self::array1(py, x), Self::array1(py, u), Self::array1(py, y)], &[&[vec![d, d]]])?;
        out.copy_from_slice(&v[0]);
        Ok(())
    }
    fn step_stages(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        if !self.batch.f {
            return default_step_stages(self, xs, us, out);
        }
        if self.batch.buffers {
            return self.through_buffers(Buffered::F, xs.len() / self.nx, "f_batch", &[xs, us], |r| out.copy_from_slice(r[0]));
        }
        let n = xs.len() / self.nx;
        let v = self.call("f_batch", |py| vec![Self::array2(py, xs, self.nx), Self::array2(py, us, self.nu)], &[&[vec![n, self.nx]]])?;
        out.copy_from_slice(&v[0]);
        Ok(())
    }
    fn derivatives_stages(
        &self,
        xs: &[f64],
        us: &[f64],
        a: &mut [f64],
        b: &mut [f64],
        hessian: Option<(&[f64], &mut [f64])>,
    ) -> ModelResult {
        let (ys, h) = match hessian {
            Some(pair) if self.batch.derivatives => pair,
            Some((ys, h)) => {
                self.jacobians_stages(xs, us, a, b)?;
                return self.weighted_hessian_stages(xs, us, ys, h);
            }
            None => return self.jacobians_stages(xs, us, a, b),
        };
        let (nx, nu) = (self.nx, self.nu);
        let (n, d) = (xs.len() / nx, nx + nu);
        if self.batch.buffers {
            // Mapped results are the stages' column-major blocks side by side.
            return self.through_buffers(Buffered::Derivatives, n, "derivatives_batch", &[xs, us, ys], |r| {
                transpose_blocks(r[0], n, nx, nx, a);
                transpose_blocks(r[1], n, nx, nu, b);
                transpose_blocks(r[2], n, d, d, h);
            });
        }
        let parts = self.call(
            "derivatives_batch",
            |py| vec![Self::array2(py, xs, nx), Self::array2(py, us, nu), Self::array2(py, ys, nx)],
            &[&[vec![n, nx, nx]], &[vec![n, nx, nu]], &[vec![n, d, d]]],
        )?;
        a.copy_from_slice(&parts[0]);
        b.copy_from_slice(&parts[1]);
        h.copy_from_slice(&parts[2]);
        Ok(())
    }
    fn rollout(&self, x0: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        if !self.batch.rollout {
            return default_rollout(self, x0, us, out);
        }
        let n = us.len() / self.nu;
        if self.batch.buffers {
            // x₁ … x_N after x₀ (which the function does not return)
            out[..self.nx].copy_from_slice(x0);
            return self.through_buffers(Buffered::Rollout, n, "rollout", &[x0, us], |r| out[self.nx..].copy_from_slice(r[0]));
        }
        let v = self.call("rollout", |py| vec![Self::array1(py, x0), Self::array2(py, us, self.nu)], &[&[vec![n + 1, self.nx]]])?;
        if v[0][..self.nx] != *x0 {
            return Err(ModelError::Invalid(format!(
                "system.rollout must return x0 as its first row, got {:?} for x0 = {x0:?}",
                &v[0][..self.nx]
            )));
        }
        out.copy_from_slice(&v[0]);
        Ok(())
    }
}

/// `n` column-major (rows × cols) blocks one after the other, as row-major blocks into `out`.
fn transpose_blocks(blocks: &[f64], n: usize, rows: usize, cols: usize, out: &mut [f64]) {
    for k in 0..n {
        let (src, dst) = (&blocks[k * rows * cols..(k + 1) * rows * cols], &mut out[k * rows * cols..(k + 1) * rows * cols]);
        for r in 0..rows {
            for c in 0..cols {
                dst[r * cols + c] = src[c * rows + r];
            }
        }
    }
}

/// Calls `obj.name(*args)` under the GIL, and returns its outputs (one, or the `parts` entries of
/// a tuple) checked against `shapes` (alternatives per output, in row-major order). What the
/// method raised is kept in `error` for the caller (`ModelError::Raised`); errors and notes name
/// the method as `label.name`.
pub(super) fn call_method(
    obj: &Py<PyAny>,
    label: &str,
    error: &std::sync::Mutex<Option<PyErr>>,
    name: &str,
    args: impl FnOnce(Python<'_>) -> Vec<Bound<'_, PyAny>>,
    shapes: &[&[Vec<usize>]],
) -> Result<Vec<Vec<f64>>, ModelError> {
    Python::attach(|py| {
        let args = pyo3::types::PyTuple::new(py, args(py)).map_err(|e| ModelError::Failed(e.to_string()))?;
        let out = obj.bind(py).call_method1(name, args).map_err(|e| {
            let message = format!("{label}.{name} raised {e}");
            if let Ok(value) = e.value(py).getattr("add_note") {
                let _ = value.call1((format!("(raised in {label}.{name}, called by etmpc.MPC.solve)"),));
            }
            *error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
            ModelError::Raised(message)
        })?;
        let parts: Vec<Bound<'_, PyAny>> = if shapes.len() == 1 {
            vec![out]
        } else {
            // An array is iterable too (by rows): only a tuple or list holds the outputs.
            let tuple_like = out.is_instance_of::<pyo3::types::PyTuple>() || out.is_instance_of::<pyo3::types::PyList>();
            let items: Vec<Bound<'_, PyAny>> =
                out.try_iter().and_then(|i| i.collect::<PyResult<_>>()).ok().filter(|_| tuple_like).ok_or_else(|| {
                    ModelError::Invalid(format!(
                        "{label}.{name} must return a tuple of {} arrays, got {}",
                        shapes.len(),
                        super::describe(&out)
                    ))
                })?;
            if items.len() != shapes.len() {
                return Err(ModelError::Invalid(format!("{label}.{name} must return {} arrays, got {}", shapes.len(), items.len())));
            }
            items
        };
        parts
            .iter()
            .zip(shapes)
            .enumerate()
            .map(|(k, (p, expected))| {
                let what = if shapes.len() == 1 { format!("{label}.{name}") } else { format!("output {k} of {label}.{name}") };
                let (shape, values) = float_values(p, &what).map_err(ModelError::Invalid)?;
                if !expected.contains(&shape) {
                    let expected: Vec<String> = expected.iter().map(|s| shape_text(s)).collect();
                    return Err(ModelError::Invalid(format!(
                        "{what} returned shape {}, expected {}",
                        shape_text(&shape),
                        expected.join(" or ")
                    )));
                }
                Ok(values)
            })
            .collect()
    })
}
