//! Bindings of the built-in systems.

use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::{bounds_err, matrix, shape2, values1, values2, InvalidArgumentError};
use crate::systems::{Dynamics, LinearSystem, Unicycle};

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyUnicycle>()?;
    m.add_class::<PyLinearSystem>()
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

fn step<'py>(py: Python<'py>, sys: &dyn Dynamics, x: &[f64], u: &[f64]) -> PyResult<Bound<'py, PyArray1<f64>>> {
    check_point(sys, x, u)?;
    let mut out = vec![0.0; sys.nx()];
    sys.step(x, u, &mut out).map_err(InvalidArgumentError::new_err)?;
    Ok(out.into_pyarray(py))
}

type Jacobians<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn jacobians<'py>(py: Python<'py>, sys: &dyn Dynamics, x: &[f64], u: &[f64]) -> PyResult<Jacobians<'py>> {
    check_point(sys, x, u)?;
    let (nx, nu) = (sys.nx(), sys.nu());
    let (mut a, mut b) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
    sys.jacobians(x, u, &mut a, &mut b).map_err(InvalidArgumentError::new_err)?;
    Ok((matrix(py, a, nx, nx), matrix(py, b, nx, nu)))
}

/// The unicycle x⁺ = x + T [(1 + δ) v cos θ, v sin θ, ω]; δ = 0 is the nominal model.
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
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.dt
    }
    #[getter]
    fn delta(&self) -> f64 {
        self.inner.delta
    }
    #[getter]
    fn nx(&self) -> usize {
        3
    }
    #[getter]
    fn nu(&self) -> usize {
        2
    }
    /// x⁺ = f(x, u).
    fn f<'py>(&self, py: Python<'py>, x: PyArrayLike1<'py, f64, AllowTypeChange>, u: PyArrayLike1<'py, f64, AllowTypeChange>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        step(py, &self.inner, &values1(&x), &values1(&u))
    }
    /// (∂f/∂x, ∂f/∂u) at (x, u).
    fn jacobians<'py>(&self, py: Python<'py>, x: PyArrayLike1<'py, f64, AllowTypeChange>, u: PyArrayLike1<'py, f64, AllowTypeChange>) -> PyResult<Jacobians<'py>> {
        jacobians(py, &self.inner, &values1(&x), &values1(&u))
    }
    fn __repr__(&self) -> String {
        format!("Unicycle(dt={}, delta={})", self.inner.dt, self.inner.delta)
    }
}

/// x⁺ = A x + B u.
#[pyclass(module = "etmpc._core", name = "LinearSystem", frozen)]
pub(crate) struct PyLinearSystem {
    pub(crate) inner: LinearSystem,
    a: Vec<f64>,
    b: Vec<f64>,
}

#[pymethods]
impl PyLinearSystem {
    #[new]
    fn new(a: PyReadonlyArray2<'_, f64>, b: PyReadonlyArray2<'_, f64>) -> PyResult<Self> {
        let ((ra, ca), (rb, cb)) = (shape2(&a), shape2(&b));
        if ra != ca {
            return Err(InvalidArgumentError::new_err(format!("A: must be square, got {ra}×{ca}")));
        }
        if rb != ra {
            return Err(InvalidArgumentError::new_err(format!("B: has {rb} rows but A has {ra}")));
        }
        let (av, bv) = (values2(&a).into_owned(), values2(&b).into_owned());
        let inner = LinearSystem::new(av.clone(), ra, bv.clone(), cb).map_err(bounds_err)?;
        Ok(Self { inner, a: av, b: bv })
    }
    #[getter]
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    #[getter]
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    #[getter(A)]
    fn a_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, self.a.clone(), self.inner.nx(), self.inner.nx())
    }
    #[getter(B)]
    fn b_matrix<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, self.b.clone(), self.inner.nx(), self.inner.nu())
    }
    fn f<'py>(&self, py: Python<'py>, x: PyArrayLike1<'py, f64, AllowTypeChange>, u: PyArrayLike1<'py, f64, AllowTypeChange>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        step(py, &self.inner, &values1(&x), &values1(&u))
    }
    fn jacobians<'py>(&self, py: Python<'py>, x: PyArrayLike1<'py, f64, AllowTypeChange>, u: PyArrayLike1<'py, f64, AllowTypeChange>) -> PyResult<Jacobians<'py>> {
        jacobians(py, &self.inner, &values1(&x), &values1(&u))
    }
}
