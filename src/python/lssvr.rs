//! Bindings of the LSSVR models.

use std::borrow::Cow;
use std::sync::{RwLock, RwLockReadGuard, RwLockWriteGuard};

use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::{interruptible, matrix, shape2, to_py, values1, values2, INTERRUPTIBLE_ENTRIES};
use crate::lssvr::Rows;
use crate::{FixedSizeLssvr, FixedSizeParams, Kernel, Lssvr, LssvrParams, OnlineLssvr, OnlineParams};

/// A 2-D numpy array as the core reads it: its shape and row-major values (borrowed where the
/// array is C-contiguous), turned into [`Rows`] where the work runs so that a shape error is the
/// core's own.
struct Samples<'a> {
    nrows: usize,
    ncols: usize,
    values: Cow<'a, [f64]>,
}

impl<'a> Samples<'a> {
    fn new(a: &'a PyReadonlyArray2<'_, f64>) -> Self {
        let (nrows, ncols) = shape2(a);
        Self { nrows, ncols, values: values2(a) }
    }
    /// A copy that outlives the array, for work on a thread of its own.
    fn into_owned(self) -> Samples<'static> {
        Samples { nrows: self.nrows, ncols: self.ncols, values: Cow::Owned(self.values.into_owned()) }
    }
    /// `arg` names the array in errors.
    fn rows(&self, arg: &'static str) -> crate::error::Result<Rows<'_>> {
        Rows::new(arg, &self.values, self.nrows, self.ncols)
    }
}

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyLssvr>()?;
    m.add_class::<PyOnline>()?;
    m.add_class::<PyFixedSize>()
}

/// A fitted batch LSSVR (the Python class `etmpc.LSSVR` wraps it).
#[pyclass(module = "etmpc._core", name = "LssvrModel", frozen)]
pub(crate) struct PyLssvr {
    pub(crate) inner: Lssvr,
}

#[pymethods]
impl PyLssvr {
    #[staticmethod]
    #[pyo3(signature = (x, y, kernel, gamma, c, standardize))]
    fn fit(
        py: Python<'_>,
        x: PyReadonlyArray2<'_, f64>,
        y: PyReadonlyArray2<'_, f64>,
        kernel: &str,
        gamma: f64,
        c: f64,
        standardize: bool,
    ) -> PyResult<Self> {
        let params = LssvrParams::new(Kernel::new(kernel, gamma).map_err(to_py)?, c, standardize).map_err(to_py)?;
        let (x, y) = (Samples::new(&x), Samples::new(&y));
        let fit = move |x: &Samples<'_>, y: &Samples<'_>| Lssvr::fit(params, x.rows("X")?, y.rows("Y")?);
        let inner = if x.nrows.saturating_mul(x.nrows) >= INTERRUPTIBLE_ENTRIES {
            let (x, y) = (x.into_owned(), y.into_owned());
            interruptible(py, move || fit(&x, &y))?
        } else {
            py.detach(|| fit(&x, &y))
        }
        .map_err(to_py)?;
        Ok(Self { inner })
    }

    fn predict<'py>(&self, py: Python<'py>, x: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = Samples::new(&x);
        let out = py.detach(|| self.inner.predict(x.rows("X")?)).map_err(to_py)?;
        Ok(matrix(py, out, x.nrows, self.inner.n_outputs()))
    }

    fn predict_one<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(self.inner.predict_one(&values1(&x)).map_err(to_py)?.into_pyarray(py))
    }

    fn jacobian<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let jac = self.inner.jacobian(&values1(&x)).map_err(to_py)?;
        Ok(matrix(py, jac, self.inner.n_outputs(), self.inner.n_features()))
    }

    fn weighted_hessian<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let h = self.inner.weighted_hessian(&values1(&x), &values1(&y)).map_err(to_py)?;
        let d = self.inner.n_features();
        Ok(matrix(py, h, d, d))
    }

    fn loo_residuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let r = py.detach(|| self.inner.loo_residuals()).map_err(to_py)?;
        Ok(matrix(py, r, self.inner.n_samples(), self.inner.n_outputs()))
    }

    fn lipschitz_bound(&self) -> f64 {
        self.inner.lipschitz_bound()
    }

    #[getter]
    fn alpha<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix(py, self.inner.alpha().to_vec(), self.inner.n_samples(), self.inner.n_outputs())
    }
    #[getter]
    fn bias<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.bias().to_vec().into_pyarray(py)
    }
    #[getter]
    fn n_samples(&self) -> usize {
        self.inner.n_samples()
    }
    #[getter]
    fn n_features(&self) -> usize {
        self.inner.n_features()
    }
    #[getter]
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }
    #[getter]
    fn input_shift<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.scaling().shift.clone().into_pyarray(py)
    }
    #[getter]
    fn input_scale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.inner.scaling().scale.clone().into_pyarray(py)
    }
    #[getter]
    fn kernel(&self) -> &'static str {
        self.inner.params().kernel.name()
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.inner.params().kernel.gamma()
    }
    #[getter]
    fn c(&self) -> f64 {
        self.inner.params().c
    }
    #[getter]
    fn standardize(&self) -> bool {
        self.inner.params().standardize
    }

    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
        let inner = py.detach(|| Lssvr::from_json(text)).map_err(to_py)?;
        Ok(Self { inner })
    }
}

/// The sliding-window LSSVR (the Python class `etmpc.OnlineLSSVR` wraps it). Behind a
/// read–write lock: predictions from several threads run together, an update waits its turn
/// (without the GIL) instead of failing with "Already borrowed".
#[pyclass(module = "etmpc._core", name = "OnlineLssvrModel", frozen)]
pub(crate) struct PyOnline {
    inner: RwLock<OnlineLssvr>,
}

impl PyOnline {
    /// The model for reading (a panicked writer leaves it as it was: updates are atomic).
    pub(crate) fn read(&self) -> RwLockReadGuard<'_, OnlineLssvr> {
        self.inner.read().unwrap_or_else(|p| p.into_inner())
    }
    fn write(&self) -> RwLockWriteGuard<'_, OnlineLssvr> {
        self.inner.write().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyOnline {
    #[new]
    #[pyo3(signature = (window, kernel, gamma, c, input_scale, drift_tol))]
    fn new(window: usize, kernel: &str, gamma: f64, c: f64, input_scale: Option<Vec<f64>>, drift_tol: f64) -> PyResult<Self> {
        let kernel = Kernel::new(kernel, gamma).map_err(to_py)?;
        let inner = OnlineLssvr::new(OnlineParams { kernel, c, window, input_scale, drift_tol }).map_err(to_py)?;
        Ok(Self { inner: RwLock::new(inner) })
    }

    fn update(&self, py: Python<'_>, x: PyReadonlyArray1<'_, f64>, y: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let (xv, yv) = (values1(&x), values1(&y));
        py.detach(|| self.write().update(&xv, &yv)).map_err(to_py)
    }

    /// All rows or none.
    fn extend(&self, py: Python<'_>, x: PyReadonlyArray2<'_, f64>, y: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let (n, _) = shape2(&x);
        let (xv, yv) = (values2(&x), values2(&y));
        py.detach(|| self.write().extend(&xv, &yv, n)).map_err(to_py)
    }

    fn refit(&self, py: Python<'_>) -> PyResult<()> {
        py.detach(|| self.write().refit()).map_err(to_py)
    }

    fn predict<'py>(&self, py: Python<'py>, x: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = Samples::new(&x);
        let (out, m) = py
            .detach(|| {
                let model = self.read();
                let e = model.expansion()?;
                Ok((e.predict(x.rows("X")?)?, model.n_outputs()))
            })
            .map_err(to_py)?;
        Ok(matrix(py, out, x.nrows, m))
    }

    fn predict_one<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let model = self.read();
        Ok(model.expansion().map_err(to_py)?.predict_one(&values1(&x)).map_err(to_py)?.into_pyarray(py))
    }

    fn jacobian<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let model = self.read();
        let e = model.expansion().map_err(to_py)?;
        let jac = e.jacobian(&values1(&x)).map_err(to_py)?;
        Ok(matrix(py, jac, e.n_outputs(), e.dim()))
    }

    fn weighted_hessian<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let model = self.read();
        let e = model.expansion().map_err(to_py)?;
        let h = e.weighted_hessian(&values1(&x), &values1(&y)).map_err(to_py)?;
        Ok(matrix(py, h, e.dim(), e.dim()))
    }

    fn loo_residuals<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let (r, n, m) = py
            .detach(|| {
                let model = self.read();
                model.loo_residuals().map(|r| (r, model.n_samples(), model.n_outputs()))
            })
            .map_err(to_py)?;
        Ok(matrix(py, r, n, m))
    }

    fn lipschitz_bound(&self) -> PyResult<f64> {
        Ok(self.read().expansion().map_err(to_py)?.lipschitz_bound())
    }

    fn window_inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let model = self.read();
        let d = model.n_features().unwrap_or(0);
        matrix(py, model.window_inputs(), model.n_samples(), d)
    }
    fn window_targets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let model = self.read();
        matrix(py, model.window_targets().to_vec(), model.n_samples(), model.n_outputs())
    }

    #[getter]
    fn alpha<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let model = self.read();
        matrix(py, model.alpha().to_vec(), model.n_samples(), model.n_outputs())
    }
    #[getter]
    fn bias<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.read().bias().to_vec().into_pyarray(py)
    }
    #[getter]
    fn n_samples(&self) -> usize {
        self.read().n_samples()
    }
    #[getter]
    fn n_features(&self) -> Option<usize> {
        self.read().n_features()
    }
    #[getter]
    fn n_outputs(&self) -> usize {
        self.read().n_outputs()
    }
    #[getter]
    fn n_updates(&self) -> u64 {
        self.read().n_updates()
    }
    #[getter]
    fn n_refactors(&self) -> u64 {
        self.read().n_refactors()
    }
}

/// The fixed-size LSSVR (the Python class `etmpc.FixedSizeLSSVR` wraps it). Behind a read–write
/// lock as [`PyOnline`]: `partial_fit` waits for readers (without the GIL).
#[pyclass(module = "etmpc._core", name = "FixedSizeLssvrModel", frozen)]
pub(crate) struct PyFixedSize {
    inner: RwLock<FixedSizeLssvr>,
}

impl PyFixedSize {
    pub(crate) fn read(&self) -> RwLockReadGuard<'_, FixedSizeLssvr> {
        self.inner.read().unwrap_or_else(|p| p.into_inner())
    }
    fn write(&self) -> RwLockWriteGuard<'_, FixedSizeLssvr> {
        self.inner.write().unwrap_or_else(|p| p.into_inner())
    }
}

#[pymethods]
impl PyFixedSize {
    #[staticmethod]
    #[pyo3(signature = (x, y, prototypes, given, kernel, gamma, c, candidates, tol, standardize, input_scale))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        x: PyReadonlyArray2<'_, f64>,
        y: PyReadonlyArray2<'_, f64>,
        prototypes: usize,
        given: Option<PyReadonlyArray2<'_, f64>>,
        kernel: &str,
        gamma: f64,
        c: f64,
        candidates: usize,
        tol: f64,
        standardize: bool,
        input_scale: Option<Vec<f64>>,
    ) -> PyResult<Self> {
        let kernel = Kernel::new(kernel, gamma).map_err(to_py)?;
        let params = FixedSizeParams { kernel, c, prototypes, candidates, tol, standardize, input_scale };
        let (n, _) = shape2(&x);
        let (x, y) = (Samples::new(&x).into_owned(), Samples::new(&y).into_owned());
        let given = given.as_ref().map(|g| Samples::new(g).into_owned());
        let work = move || {
            let g = given.as_ref().map(|g| g.rows("prototypes")).transpose()?;
            FixedSizeLssvr::fit(params, x.rows("X")?, y.rows("Y")?, g)
        };
        let inner = if n.saturating_mul(prototypes) >= INTERRUPTIBLE_ENTRIES { interruptible(py, work)? } else { py.detach(work) }
            .map_err(to_py)?;
        Ok(Self { inner: RwLock::new(inner) })
    }

    /// All rows or none: on an error the model is as before.
    fn partial_fit(&self, py: Python<'_>, x: PyReadonlyArray2<'_, f64>, y: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let (x, y) = (Samples::new(&x), Samples::new(&y));
        py.detach(|| self.write().partial_fit(x.rows("X")?, y.rows("Y")?)).map_err(to_py)
    }

    fn predict<'py>(&self, py: Python<'py>, x: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let x = Samples::new(&x);
        let (out, m) = py
            .detach(|| {
                let model = self.read();
                Ok((model.predict(x.rows("X")?)?, model.n_outputs()))
            })
            .map_err(to_py)?;
        Ok(matrix(py, out, x.nrows, m))
    }

    fn predict_one<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        Ok(self.read().predict_one(&values1(&x)).map_err(to_py)?.into_pyarray(py))
    }

    fn jacobian<'py>(&self, py: Python<'py>, x: PyReadonlyArray1<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let model = self.read();
        let jac = model.jacobian(&values1(&x)).map_err(to_py)?;
        Ok(matrix(py, jac, model.n_outputs(), model.n_features()))
    }

    fn weighted_hessian<'py>(
        &self,
        py: Python<'py>,
        x: PyReadonlyArray1<'py, f64>,
        y: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let model = self.read();
        let h = model.expansion().weighted_hessian(&values1(&x), &values1(&y)).map_err(to_py)?;
        let d = model.n_features();
        Ok(matrix(py, h, d, d))
    }

    fn lipschitz_bound(&self) -> f64 {
        self.read().lipschitz_bound()
    }

    fn to_json(&self) -> String {
        self.read().to_json()
    }

    #[staticmethod]
    fn from_json(py: Python<'_>, text: &str) -> PyResult<Self> {
        let inner = py.detach(|| FixedSizeLssvr::from_json(text)).map_err(to_py)?;
        Ok(Self { inner: RwLock::new(inner) })
    }

    #[getter]
    fn prototypes<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let model = self.read();
        matrix(py, model.prototypes(), model.n_prototypes(), model.n_features())
    }
    #[getter]
    fn beta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let model = self.read();
        matrix(py, model.beta(), model.n_prototypes(), model.n_outputs())
    }
    #[getter]
    fn weights<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let model = self.read();
        matrix(py, model.weights().to_vec(), model.n_prototypes(), model.n_outputs())
    }
    #[getter]
    fn bias<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.read().bias().to_vec().into_pyarray(py)
    }
    #[getter]
    fn n_prototypes(&self) -> usize {
        self.read().n_prototypes()
    }
    #[getter]
    fn n_samples(&self) -> u64 {
        self.read().n_samples()
    }
    #[getter]
    fn n_features(&self) -> usize {
        self.read().n_features()
    }
    #[getter]
    fn n_outputs(&self) -> usize {
        self.read().n_outputs()
    }
    #[getter]
    fn input_shift<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.read().scaling().shift.clone().into_pyarray(py)
    }
    #[getter]
    fn input_scale<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        self.read().scaling().scale.clone().into_pyarray(py)
    }
    #[getter]
    fn kernel(&self) -> &'static str {
        self.read().params().kernel.name()
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.read().params().kernel.gamma()
    }
    #[getter]
    fn c(&self) -> f64 {
        self.read().params().c
    }
    #[getter]
    fn max_prototypes(&self) -> usize {
        self.read().params().prototypes
    }
    #[getter]
    fn candidates(&self) -> usize {
        self.read().params().candidates
    }
    #[getter]
    fn tol(&self) -> f64 {
        self.read().params().tol
    }
    #[getter]
    fn standardize(&self) -> bool {
        self.read().params().standardize
    }
    #[getter]
    fn fixed_input_scale(&self) -> Option<Vec<f64>> {
        self.read().params().input_scale.clone()
    }
}
