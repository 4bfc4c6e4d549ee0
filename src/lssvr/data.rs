//! Borrowed row-major matrices from the caller and their validation.

use crate::error::{LssvrError, Result};

/// A borrowed row-major `nrows × ncols` matrix (one sample per row).
#[derive(Clone, Copy, Debug)]
pub struct Rows<'a> {
    data: &'a [f64],
    nrows: usize,
    ncols: usize,
}

impl<'a> Rows<'a> {
    /// Wraps `data`; `arg` names the argument in errors.
    pub fn new(arg: &'static str, data: &'a [f64], nrows: usize, ncols: usize) -> Result<Self> {
        if nrows.checked_mul(ncols) != Some(data.len()) {
            return Err(LssvrError::invalid(arg, format!("expected {nrows}×{ncols} = {} values, got {}", nrows * ncols, data.len())));
        }
        Ok(Self { data, nrows, ncols })
    }

    pub fn nrows(&self) -> usize {
        self.nrows
    }
    pub fn ncols(&self) -> usize {
        self.ncols
    }
    pub fn as_slice(&self) -> &'a [f64] {
        self.data
    }
    pub fn row(&self, i: usize) -> &'a [f64] {
        &self.data[i * self.ncols..(i + 1) * self.ncols]
    }
}

/// Rejects NaN and infinite entries, naming the first offending position.
pub(crate) fn check_finite(arg: &'static str, data: &[f64], ncols: usize) -> Result<()> {
    match data.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(p) => Err(LssvrError::invalid(
            arg,
            format!("contains a non-finite value ({}) at row {}, column {}", data[p], p / ncols.max(1), p % ncols.max(1)),
        )),
    }
}

/// A fixed per-feature input divisor: non-empty, every entry finite and > 0.
pub(crate) fn check_input_scale(input_scale: Option<&[f64]>) -> Result<()> {
    let Some(s) = input_scale else { return Ok(()) };
    if s.is_empty() {
        return Err(LssvrError::invalid("input_scale", "is empty"));
    }
    if let Some(v) = s.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
        return Err(LssvrError::invalid("input_scale", format!("entries must be finite and > 0, got {v}")));
    }
    Ok(())
}

/// The checks a saved model's document gets before its arrays: the format name and version it
/// was written with (against the reader's `expected` pair), then its parameters' validation.
pub(crate) fn check_saved_header(format: &str, version: u32, expected: (&str, u32), params: Result<()>) -> Result<()> {
    let (expected_format, expected_version) = expected;
    if format != expected_format {
        return Err(LssvrError::Format(format!("format is {format:?}, expected {expected_format:?}")));
    }
    if version != expected_version {
        return Err(LssvrError::Format(format!("version {version} is not supported (expected {expected_version})")));
    }
    params.map_err(|e| LssvrError::Format(format!("bad parameters ({e})")))
}

pub(crate) fn check_positive(arg: &'static str, value: f64) -> Result<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(LssvrError::invalid(arg, format!("must be a finite number > 0, got {value}")))
    }
}

/// `len` zeros, allocated fallibly: an error naming `what` instead of an aborted process when the
/// memory is not there.
pub(crate) fn zeros(len: usize, what: &str) -> crate::error::Result<Vec<f64>> {
    let mut v: Vec<f64> = Vec::new();
    v.try_reserve_exact(len).map_err(|_| {
        crate::error::LssvrError::OutOfMemory(format!("{what}: {len} numbers ({:.1} GB) do not fit in memory", len as f64 * 8e-9))
    })?;
    v.resize(len, 0.0);
    Ok(v)
}
