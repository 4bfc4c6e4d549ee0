//! Bindings of the bounds of Sections III–IV and the trigger rules.

use numpy::{IntoPyArray, PyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use super::{bounds_err, count, real, shape2, values2};
use crate::bounds::{self, Decision, TriggerParams};

pub(super) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(growth, m)?)?;
    m.add_function(wrap_pyfunction!(lz, m)?)?;
    m.add_function(wrap_pyfunction!(tightening_radii, m)?)?;
    m.add_function(wrap_pyfunction!(tighten_box, m)?)?;
    m.add_function(wrap_pyfunction!(feasibility_eps_bound, m)?)?;
    m.add_function(wrap_pyfunction!(cost_decrease_bound_0, m)?)?;
    m.add_function(wrap_pyfunction!(cost_decrease_bound_j, m)?)?;
    m.add_function(wrap_pyfunction!(unicycle_state_lipschitz, m)?)?;
    m.add_function(wrap_pyfunction!(quadratic_lipschitz, m)?)?;
    m.add_class::<PyDecision>()?;
    m.add_class::<PyPaperTrigger>()?;
    m.add_class::<PyMeasuredErrorTrigger>()?;
    m.add_class::<PyPeriodicTrigger>()
}

// Scalars arrive as Python objects so that a wrong type or a negative count is named (`count`,
// `real`) instead of pyo3's unnamed TypeError / OverflowError.

#[pyfunction]
fn growth(l: &Bound<'_, PyAny>, j: &Bound<'_, PyAny>) -> PyResult<f64> {
    bounds::checked_growth(real("l", l)?, count("j", j)?).map_err(bounds_err)
}

#[pyfunction]
fn lz<'py>(
    py: Python<'py>,
    lfhat: &Bound<'py, PyAny>,
    lv: &Bound<'py, PyAny>,
    lc: &Bound<'py, PyAny>,
    horizon: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (lfhat, lv, lc, horizon) = (real("lfhat", lfhat)?, real("lv", lv)?, real("lc", lc)?, count("horizon", horizon)?);
    Ok(bounds::lz(lfhat, lv, lc, horizon).map_err(bounds_err)?.into_pyarray(py))
}

#[pyfunction]
fn tightening_radii<'py>(
    py: Python<'py>,
    lfhat: &Bound<'py, PyAny>,
    eps: &Bound<'py, PyAny>,
    horizon: &Bound<'py, PyAny>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (lfhat, eps, horizon) = (real("lfhat", lfhat)?, real("eps", eps)?, count("horizon", horizon)?);
    Ok(bounds::tightening_radii(lfhat, eps, horizon).map_err(bounds_err)?.into_pyarray(py))
}

#[pyfunction]
fn tighten_box(x_min: Vec<f64>, x_max: Vec<f64>, radius: &Bound<'_, PyAny>, j: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<f64>)> {
    bounds::tighten_box(&x_min, &x_max, real("radius", radius)?, count("j", j)?).map_err(bounds_err)
}

#[pyfunction]
fn feasibility_eps_bound(
    alpha_phi: &Bound<'_, PyAny>,
    alpha_v: &Bound<'_, PyAny>,
    lv: &Bound<'_, PyAny>,
    lfhat: &Bound<'_, PyAny>,
    horizon: &Bound<'_, PyAny>,
) -> PyResult<f64> {
    let (alpha_phi, alpha_v) = (real("alpha_phi", alpha_phi)?, real("alpha_v", alpha_v)?);
    let (lv, lfhat, horizon) = (real("lv", lv)?, real("lfhat", lfhat)?, count("horizon", horizon)?);
    bounds::feasibility_eps_bound(alpha_phi, alpha_v, lv, lfhat, horizon).map_err(bounds_err)
}

#[pyfunction]
fn cost_decrease_bound_0(lz0: f64, e: f64, alpha: f64, w: f64, x_prev_norm: f64) -> PyResult<f64> {
    bounds::cost_decrease_bound_0(lz0, e, alpha, w, x_prev_norm).map_err(bounds_err)
}

#[pyfunction]
fn cost_decrease_bound_j(lzj: f64, lfhat: f64, eps: f64, alpha: f64, w: f64, norms: Vec<f64>) -> PyResult<f64> {
    bounds::cost_decrease_bound_j(lzj, lfhat, eps, alpha, w, &norms).map_err(bounds_err)
}

#[pyfunction]
#[pyo3(signature = (dt, v_max, delta=0.0))]
fn unicycle_state_lipschitz(dt: f64, v_max: f64, delta: f64) -> PyResult<f64> {
    bounds::unicycle_state_lipschitz(dt, v_max, delta).map_err(bounds_err)
}

#[pyfunction]
fn quadratic_lipschitz(p: PyReadonlyArray2<'_, f64>, x_min: Vec<f64>, x_max: Vec<f64>, reference: Vec<f64>) -> PyResult<f64> {
    let (r, c) = shape2(&p);
    if r != c {
        return Err(bounds_err(crate::error::BoundsError::InvalidArgument { arg: "P", reason: format!("must be square, got {r}×{c}") }));
    }
    bounds::quadratic_lipschitz(&values2(&p), &x_min, &x_max, &reference).map_err(bounds_err)
}

/// A trigger's verdict, with the two sides of the inequality that decided it.
#[pyclass(module = "etmpc._core", name = "Decision", frozen)]
pub(crate) struct PyDecision {
    inner: Decision,
}

#[pymethods]
impl PyDecision {
    /// Whether to solve the optimal control problem at this step.
    #[getter]
    fn solve(&self) -> bool {
        self.inner.solve
    }
    /// The inequality that decided: "eq19", "eq20", "eq21", "measured_error", "horizon_lapse",
    /// "periodic" or "initial".
    #[getter]
    fn rule(&self) -> &'static str {
        self.inner.rule.name()
    }
    /// Steps since the last solve, minus one.
    #[getter]
    fn j(&self) -> usize {
        self.inner.j
    }
    /// Left-hand side of the inequality (NaN where none applies).
    #[getter]
    fn lhs(&self) -> f64 {
        self.inner.lhs
    }
    /// Right-hand side of the inequality (NaN where none applies).
    #[getter]
    fn rhs(&self) -> f64 {
        self.inner.rhs
    }
    fn __repr__(&self) -> String {
        let d = &self.inner;
        format!(
            "Decision(solve={}, rule={:?}, j={}, lhs={:.6e}, rhs={:.6e})",
            if d.solve { "True" } else { "False" },
            d.rule.name(),
            d.j,
            d.lhs,
            d.rhs
        )
    }
}

fn params(lz: Vec<f64>, lfhat: f64, alpha: f64, w: f64, sigma: f64, bound: f64) -> TriggerParams {
    TriggerParams { lz, lfhat, alpha, w, sigma, bound }
}

macro_rules! bound_trigger {
    ($py:ident, $rust:ty, $name:literal) => {
        #[pyclass(module = "etmpc._core", name = $name)]
        pub(crate) struct $py {
            inner: $rust,
        }

        #[pymethods]
        impl $py {
            #[new]
            #[pyo3(signature = (lz, lfhat, alpha, w, sigma, bound))]
            fn new(lz: Vec<f64>, lfhat: f64, alpha: f64, w: f64, sigma: f64, bound: f64) -> PyResult<Self> {
                Ok(Self { inner: <$rust>::new(params(lz, lfhat, alpha, w, sigma, bound)).map_err(bounds_err)? })
            }
            /// Forgets every solve and restores the initial bound: the state of a new run.
            fn reset(&mut self) {
                self.inner.reset();
            }
            /// Records a solve at this step; `x_err` = x − r*.
            fn solved(&mut self, x_err: Vec<f64>) -> PyResult<()> {
                self.inner.solved(&x_err).map_err(bounds_err)
            }
            /// Decides at this step from `x_err` = x − r* and the measured prediction error `e`.
            fn check(&mut self, x_err: Vec<f64>, e: f64) -> PyResult<PyDecision> {
                Ok(PyDecision { inner: self.inner.check(&x_err, e).map_err(bounds_err)? })
            }
            #[getter]
            fn horizon(&self) -> usize {
                self.inner.params().horizon()
            }
            #[getter]
            fn lz(&self) -> Vec<f64> {
                self.inner.params().lz.clone()
            }
            #[getter]
            fn lfhat(&self) -> f64 {
                self.inner.params().lfhat
            }
            #[getter]
            fn alpha(&self) -> f64 {
                self.inner.params().alpha
            }
            #[getter]
            fn w(&self) -> f64 {
                self.inner.params().w
            }
            #[getter]
            fn sigma(&self) -> f64 {
                self.inner.params().sigma
            }
            /// The disturbance bound (ε or γ); settable, e.g. as ε is re-estimated.
            #[getter]
            fn bound(&self) -> f64 {
                self.inner.params().bound
            }
            #[setter]
            fn set_bound(&mut self, bound: f64) -> PyResult<()> {
                self.inner.set_bound(bound).map_err(bounds_err)
            }
        }
    };
}

bound_trigger!(PyPaperTrigger, bounds::PaperTrigger, "PaperTrigger");
bound_trigger!(PyMeasuredErrorTrigger, bounds::MeasuredErrorTrigger, "MeasuredErrorTrigger");

/// Time-triggered MPC: solve every `every` steps.
#[pyclass(module = "etmpc._core", name = "PeriodicTrigger")]
pub(crate) struct PyPeriodicTrigger {
    inner: bounds::PeriodicTrigger,
}

#[pymethods]
impl PyPeriodicTrigger {
    #[new]
    #[pyo3(signature = (every=None))]
    fn new(every: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let every = every.map(|e| count("every", e)).transpose()?.unwrap_or(1);
        Ok(Self { inner: bounds::PeriodicTrigger::new(every).map_err(bounds_err)? })
    }
    /// Forgets every solve: the state of a new run.
    fn reset(&mut self) {
        self.inner.reset();
    }
    /// Records a solve at this step (the arguments are accepted for a common interface).
    #[pyo3(signature = (x_err=None))]
    fn solved(&mut self, x_err: Option<Vec<f64>>) {
        let _ = x_err;
        self.inner.solved();
    }
    #[pyo3(signature = (x_err=None, e=None))]
    fn check(&mut self, x_err: Option<Vec<f64>>, e: Option<f64>) -> PyDecision {
        let _ = (x_err, e);
        PyDecision { inner: self.inner.check() }
    }
    #[getter]
    fn every(&self) -> usize {
        self.inner.every()
    }
}
