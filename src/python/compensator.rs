//! A compensator written in Python (any regressor following `etmpc.compensator.Compensator`),
//! adapted to the core's `Compensator` trait: its methods are called under the GIL with float64
//! arrays, and what they return is checked for shape and finiteness.

use std::sync::Mutex;

use numpy::PyArray1;
use pyo3::prelude::*;

use super::systems::{call_method, shape_text};
use super::{matrix, InvalidArgumentError};
use crate::error::ModelError;
use crate::mpc::Compensator;
use crate::systems::ModelResult;

/// A Python compensator g over z = (x, u) ∈ R^(n+m) with n outputs: required `predict(Z)`
/// ((k, n+m) → (k, n)) and `jacobian(z)` ((n+m,) → (n, n+m)); optional `predict_batch(Z)`,
/// `jacobian_batch(Z)` ((N, n+m) → (N, n, n+m)), `hessian(z, y)` ((n+m, n+m), Σᵣ yᵣ∇²gᵣ(z)) and
/// `hessian_batch(Z, Y)` ((N, n+m, n+m)), looked up by name.
pub(crate) struct PyCompensator {
    obj: Py<PyAny>,
    /// The exception a method raised, handed back to the caller unchanged by `take_error`.
    error: Mutex<Option<PyErr>>,
    nx: usize,
    nu: usize,
    batch: Batch,
    hessian: bool,
}

/// Which optional methods the Python object has.
#[derive(Clone, Copy)]
struct Batch {
    predict: bool,
    jacobian: bool,
    hessian: bool,
}

impl PyCompensator {
    /// For a system with `nx` states and `nu` inputs; the object must have `predict` and `jacobian`.
    pub(crate) fn new(obj: &Bound<'_, PyAny>, nx: usize, nu: usize) -> PyResult<Self> {
        let callable = |name: &str| -> PyResult<bool> { Ok(obj.hasattr(name)? && obj.getattr(name)?.is_callable()) };
        let missing: Vec<&str> = ["predict", "jacobian"].into_iter().filter(|n| !callable(n).unwrap_or(false)).collect();
        if !missing.is_empty() {
            return Err(InvalidArgumentError::new_err(format!(
                "compensator: must be an etmpc.LSSVR, OnlineLSSVR, FixedSizeLSSVR or an object with predict(Z) and jacobian(z) \
                 (etmpc.compensator.Compensator); {} has no {}",
                super::describe(obj),
                missing.join(" or ")
            )));
        }
        let batch =
            Batch { predict: callable("predict_batch")?, jacobian: callable("jacobian_batch")?, hessian: callable("hessian_batch")? };
        Ok(Self { obj: obj.clone().unbind(), error: Mutex::new(None), nx, nu, batch, hessian: callable("hessian")? || batch.hessian })
    }

    /// The exception a method raised during the last solve, if any (taken, so reported once).
    pub(crate) fn take_error(&self) -> Option<PyErr> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).take()
    }

    fn dim(&self) -> usize {
        self.nx + self.nu
    }

    /// `name(*args)`, its one output of one of the `shapes`, with finite values only.
    fn call(
        &self,
        name: &str,
        args: impl FnOnce(Python<'_>) -> Vec<Bound<'_, PyAny>>,
        shapes: &[Vec<usize>],
    ) -> Result<Vec<f64>, ModelError> {
        let v = call_method(&self.obj, "compensator", &self.error, name, args, &[shapes])?.swap_remove(0);
        if v.iter().any(|x| !x.is_finite()) {
            let shape = shape_text(&shapes[0]);
            return Err(ModelError::Failed(format!("compensator.{name} returned NaN or infinite values (in its output of shape {shape})")));
        }
        Ok(v)
    }

    /// `full`, and for one output also `full` without its outputs' axis (the 1-D output of a
    /// single-output regressor such as `LSSVR` fit on 1-D y).
    fn shapes(&self, full: Vec<usize>, output_axis: usize) -> Vec<Vec<usize>> {
        let mut squeezed = full.clone();
        squeezed.remove(output_axis);
        if self.nx == 1 {
            vec![full, squeezed]
        } else {
            vec![full]
        }
    }
}

fn array1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyAny> {
    PyArray1::from_slice(py, v).into_any()
}

fn array2<'py>(py: Python<'py>, v: &[f64], cols: usize) -> Bound<'py, PyAny> {
    matrix(py, v.to_vec(), v.len() / cols, cols).into_any()
}

impl Compensator for PyCompensator {
    fn dim(&self) -> usize {
        PyCompensator::dim(self)
    }
    fn n_outputs(&self) -> usize {
        self.nx
    }
    fn eval_stages(&self, zs: &[f64], out: &mut [f64]) -> ModelResult {
        let (d, n) = (self.dim(), zs.len() / self.dim());
        let name = if self.batch.predict && n > 1 { "predict_batch" } else { "predict" };
        out.copy_from_slice(&self.call(name, |py| vec![array2(py, zs, d)], &self.shapes(vec![n, self.nx], 1))?);
        Ok(())
    }
    fn derivatives_stages(&self, zs: &[f64], jac: &mut [f64], hessian: Option<(&[f64], &mut [f64])>) -> ModelResult {
        let (d, nx) = (self.dim(), self.nx);
        let n = zs.len() / d;
        if self.batch.jacobian {
            jac.copy_from_slice(&self.call("jacobian_batch", |py| vec![array2(py, zs, d)], &self.shapes(vec![n, nx, d], 1))?);
        } else {
            for (z, j) in zs.chunks_exact(d).zip(jac.chunks_exact_mut(nx * d)) {
                j.copy_from_slice(&self.call("jacobian", |py| vec![array1(py, z)], &self.shapes(vec![nx, d], 0))?);
            }
        }
        let Some((ys, h)) = hessian else { return Ok(()) };
        if self.batch.hessian {
            h.copy_from_slice(&self.call("hessian_batch", |py| vec![array2(py, zs, d), array2(py, ys, nx)], &[vec![n, d, d]])?);
        } else {
            for ((z, y), hi) in zs.chunks_exact(d).zip(ys.chunks_exact(nx)).zip(h.chunks_exact_mut(d * d)) {
                hi.copy_from_slice(&self.call("hessian", |py| vec![array1(py, z), array1(py, y)], &[vec![d, d]])?);
            }
        }
        Ok(())
    }
    fn has_second_derivatives(&self) -> bool {
        self.hessian
    }
}
