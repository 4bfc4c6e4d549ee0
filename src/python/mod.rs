//! pyo3 bindings: convert arrays, release the GIL, map errors. No numerical logic here.

mod bounds;
mod compensator;
mod lssvr;
mod mpc;
mod systems;

use std::borrow::Cow;

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyArrayDyn, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::error::{BoundsError, LssvrError};

pyo3::import_exception!(etmpc.errors, InvalidArgumentError);
pyo3::import_exception!(etmpc.errors, NotFittedError);
pyo3::import_exception!(etmpc.errors, ModelFormatError);
pyo3::import_exception!(etmpc.errors, NumericalError);
pyo3::import_exception!(etmpc.errors, InvalidTypeError);
pyo3::import_exception!(etmpc.errors, ReentrantSolveError);

/// A count (horizon, step index, window): a Python or numpy integer ≥ 0. A float, even 3.0, is
/// refused rather than truncated; the error names the argument.
pub(crate) fn count(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<usize> {
    if obj.is_instance_of::<pyo3::types::PyBool>() || !obj.hasattr("__index__")? {
        return Err(InvalidTypeError::new_err(format!("{arg}: must be an integer, got {}", describe(obj))));
    }
    let value: i128 = obj
        .call_method0("__index__")?
        .extract()
        .map_err(|_| InvalidArgumentError::new_err(format!("{arg}: {} is too large", describe(obj))))?;
    if value < 0 {
        return Err(InvalidArgumentError::new_err(format!("{arg}: must be >= 0, got {value}")));
    }
    usize::try_from(value).map_err(|_| InvalidArgumentError::new_err(format!("{arg}: {value} is too large")))
}

/// A real number (Python or numpy int or float); the error names the argument.
pub(crate) fn real(arg: &str, obj: &Bound<'_, PyAny>) -> PyResult<f64> {
    if obj.is_instance_of::<pyo3::types::PyBool>() || obj.is_instance_of::<pyo3::types::PyComplex>() {
        return Err(InvalidTypeError::new_err(format!("{arg}: must be a real number, got {}", describe(obj))));
    }
    obj.extract::<f64>().map_err(|_| InvalidTypeError::new_err(format!("{arg}: must be a real number, got {}", describe(obj))))
}

pub(crate) fn describe(obj: &Bound<'_, PyAny>) -> String {
    let kind = obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
    match obj.repr() {
        Ok(r) => {
            let r = r.to_string();
            let short: String = r.chars().take(40).collect();
            format!("{kind} {short}")
        }
        Err(_) => kind,
    }
}

pub(crate) fn to_py(e: LssvrError) -> PyErr {
    let msg = e.to_string();
    match e {
        LssvrError::InvalidArgument { .. } => InvalidArgumentError::new_err(msg),
        LssvrError::NotFitted => NotFittedError::new_err(msg),
        LssvrError::Format(_) => ModelFormatError::new_err(msg),
        LssvrError::Numerical(_) => NumericalError::new_err(msg),
        LssvrError::OutOfMemory(_) => pyo3::exceptions::PyMemoryError::new_err(msg),
    }
}

/// The array's values in row-major order, borrowed when already C-contiguous. (`as_slice`
/// alone also borrows Fortran-ordered memory, which would read the transpose.)
pub(crate) fn values2<'a>(a: &'a PyReadonlyArray2<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) if a.is_c_contiguous() => Cow::Borrowed(s),
        _ => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

/// Work of at least this many kernel entries (n²) runs on a thread of its own so that Ctrl-C
/// reaches Python during it (`interruptible`); below, the thread would cost more than the work.
pub(crate) const INTERRUPTIBLE_ENTRIES: usize = 1 << 20;

/// `work` on a thread of its own, waited for without the GIL and with a check for signals every
/// 50 ms: Ctrl-C raises `KeyboardInterrupt` at once, the work finishes in the background and its
/// result is dropped (so nothing the caller owns changes).
pub(crate) fn interruptible<T: Send + 'static>(py: Python<'_>, work: impl FnOnce() -> T + Send + 'static) -> PyResult<T> {
    use std::sync::mpsc::{channel, RecvTimeoutError};
    let (done, mut result) = channel();
    std::thread::spawn(move || {
        // The receiver is gone after an interrupt: the result is not wanted.
        let _ = done.send(work());
    });
    loop {
        // A Receiver is Send but not Sync: it goes into the GIL-free wait and comes back.
        let (got, back) = py.detach(move || (result.recv_timeout(std::time::Duration::from_millis(50)), result));
        result = back;
        match got {
            Ok(value) => return Ok(value),
            Err(RecvTimeoutError::Timeout) => py.check_signals()?,
            Err(RecvTimeoutError::Disconnected) => {
                return Err(pyo3::exceptions::PyRuntimeError::new_err("the worker thread ended without a result (a bug)"))
            }
        }
    }
}

/// `obj` converted by `numpy.asarray(obj, float64)`, with its shape and its values in row-major
/// order; an error message names `what` when it cannot be converted.
pub(crate) fn float_values(obj: &Bound<'_, PyAny>, what: &str) -> Result<(Vec<usize>, Vec<f64>), String> {
    // A float64 array (what CasADi and numpy code return) is read directly: this runs on every
    // evaluation of a Python system, where the generic path cost more than CasADi's own work.
    if let Ok(arr) = obj.cast::<PyArrayDyn<f64>>() {
        let ro = arr.readonly();
        let shape = ro.shape().to_vec();
        let values = match ro.as_slice() {
            Ok(s) if ro.is_c_contiguous() => s.to_vec(),
            _ => ro.as_array().iter().copied().collect(),
        };
        return Ok((shape, values));
    }
    let py = obj.py();
    let np = py.import("numpy").map_err(|e| e.to_string())?;
    if np.call_method1("iscomplexobj", (obj,)).and_then(|v| v.extract::<bool>()).unwrap_or(false) {
        return Err(format!("{what}: complex values are not supported"));
    }
    let arr = np.call_method1("asarray", (obj, "float64")).map_err(|e| format!("{what}: cannot be converted to a float array ({e})"))?;
    let arr = arr.cast::<PyArrayDyn<f64>>().map_err(|e| format!("{what}: {e}"))?;
    let ro = arr.readonly();
    let view = ro.as_array();
    Ok((view.shape().to_vec(), view.iter().copied().collect()))
}

pub(crate) fn values1<'a>(a: &'a PyReadonlyArray1<'_, f64>) -> Cow<'a, [f64]> {
    match a.as_slice() {
        Ok(s) => Cow::Borrowed(s),
        Err(_) => Cow::Owned(a.as_array().iter().copied().collect()),
    }
}

pub(crate) fn matrix<'py>(py: Python<'py>, v: Vec<f64>, nrows: usize, ncols: usize) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_vec((nrows, ncols), v).expect("core returns nrows × ncols values").into_pyarray(py)
}

pub(crate) fn shape2(a: &PyReadonlyArray2<'_, f64>) -> (usize, usize) {
    let s = a.shape();
    (s[0], s[1])
}

pub(crate) fn bounds_err(e: BoundsError) -> PyErr {
    InvalidArgumentError::new_err(e.to_string())
}

/// The defaults of every setting the core has, by owner: {"lssvr": {...}, "online_lssvr": {...},
/// "fixed_size_lssvr": {...}, "mpc": {...}}. The Python layer's signatures read them from here.
#[pyfunction]
fn defaults(py: Python<'_>) -> PyResult<Bound<'_, pyo3::types::PyDict>> {
    use crate::lssvr::{LssvrParams, OnlineParams};
    use crate::mpc::{Mode, MpcSettings};
    use pyo3::types::PyDict;
    let (batch, online, mpc) = (LssvrParams::default(), OnlineParams::default(), MpcSettings::default());
    let lssvr = PyDict::new(py);
    lssvr.set_item("kernel", batch.kernel.name())?;
    lssvr.set_item("gamma", batch.kernel.gamma())?;
    lssvr.set_item("c", batch.c)?;
    lssvr.set_item("standardize", batch.standardize)?;
    let window = PyDict::new(py);
    window.set_item("kernel", online.kernel.name())?;
    window.set_item("gamma", online.kernel.gamma())?;
    window.set_item("c", online.c)?;
    window.set_item("window", online.window)?;
    window.set_item("drift_tol", online.drift_tol)?;
    let fixed = crate::lssvr::FixedSizeParams::default();
    let fs = PyDict::new(py);
    fs.set_item("prototypes", fixed.prototypes)?;
    fs.set_item("kernel", fixed.kernel.name())?;
    fs.set_item("gamma", fixed.kernel.gamma())?;
    fs.set_item("c", fixed.c)?;
    fs.set_item("tol", fixed.tol)?;
    fs.set_item("standardize", fixed.standardize)?;
    fs.set_item("candidates_per_prototype", crate::lssvr::CANDIDATES_PER_PROTOTYPE)?;
    fs.set_item("chunk", crate::lssvr::CHUNK)?;
    let solver = PyDict::new(py);
    solver.set_item("mode", if mpc.mode == Mode::Rti { "rti" } else { "sqp" })?;
    solver.set_item("max_iter", mpc.max_iter)?;
    solver.set_item("tol", mpc.tol)?;
    solver.set_item("line_search", mpc.line_search)?;
    let all = PyDict::new(py);
    all.set_item("lssvr", lssvr)?;
    all.set_item("online_lssvr", window)?;
    all.set_item("fixed_size_lssvr", fs)?;
    all.set_item("mpc", solver)?;
    Ok(all)
}

/// Every solve status as (code, success), in the core's order.
#[pyfunction]
fn status_codes() -> Vec<(&'static str, bool)> {
    crate::mpc::Status::each().iter().map(|s| (s.code(), s.is_success())).collect()
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    m.add_function(wrap_pyfunction!(status_codes, m)?)?;
    lssvr::register(m)?;
    bounds::register(m)?;
    systems::register(m)?;
    mpc::register(m)?;
    Ok(())
}
