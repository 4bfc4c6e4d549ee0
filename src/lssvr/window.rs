//! The sliding-window model: each update appends one sample and, once the window is full,
//! drops the oldest, in O(W²) by updating the Cholesky factor instead of refactoring.
//!
//! * Drop the oldest: with L = [l₁₁ 0; l₂₁ L₂₂], the trailing block of H is
//!   L₂₂L₂₂ᵀ + l₂₁l₂₁ᵀ, a rank-one *update* of L₂₂ (numerically stable, no downdate).
//! * Append: the new row is L⁻¹h (one forward solve) and its diagonal the square root of the
//!   Schur complement, which is ≥ 1/c in exact arithmetic because K ⪰ 0.
//!
//! The factor lives in a `cap × cap` buffer (cap = W + slack) and the active block slides
//! down the diagonal, so dropping the oldest sample moves no memory; the block is moved back
//! to the origin once every `slack` steps. Drift is checked every step on one row of
//! H η = 1 (rotating through the window) and triggers a full refactor.

use faer::linalg::cholesky::llt::update::rank_r_update_clobber;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Col, Mat, Par};

use super::data::{check_finite, check_positive};
use super::dual::{self, Dual};
use super::expansion::{Expansion, InputScaling};
use super::kernel::{sq_dist, Kernel};
use crate::error::{LssvrError, Result};

/// Hyper-parameters of the sliding-window model.
#[derive(Clone, Debug, PartialEq)]
pub struct OnlineParams {
    pub kernel: Kernel,
    pub c: f64,
    /// Number of most recent samples kept (≥ 2).
    pub window: usize,
    /// Fixed per-feature input divisor; `None` uses the raw inputs.
    pub input_scale: Option<Vec<f64>>,
    /// Relative residual of H η = 1 above which the factor is rebuilt.
    pub drift_tol: f64,
}

impl Default for OnlineParams {
    fn default() -> Self {
        Self { kernel: Kernel::Rbf { gamma: 0.5 }, c: 1e3, window: 200, input_scale: None, drift_tol: 1e-9 }
    }
}

impl OnlineParams {
    pub fn validate(&self) -> Result<()> {
        self.kernel.validate()?;
        check_positive("c", self.c)?;
        check_positive("drift_tol", self.drift_tol)?;
        if self.window < 2 {
            return Err(LssvrError::invalid("window", format!("must be at least 2, got {}", self.window)));
        }
        if let Some(s) = &self.input_scale {
            if s.is_empty() {
                return Err(LssvrError::invalid("input_scale", "is empty"));
            }
            if let Some(v) = s.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
                return Err(LssvrError::invalid("input_scale", format!("entries must be finite and > 0, got {v}")));
            }
        }
        Ok(())
    }
}

/// Online least-squares SVR over a sliding window of the most recent samples.
#[derive(Clone, Debug)]
pub struct OnlineLssvr {
    params: OnlineParams,
    /// Set by the first update, when the dimensions become known.
    scaling: Option<InputScaling>,
    n_outputs: usize,
    cap: usize,
    off: usize,
    len: usize,
    /// Scaled inputs, row-major `cap × d`; rows `off..off+len` are live.
    centers: Vec<f64>,
    /// Targets, row-major `cap × m`.
    targets: Vec<f64>,
    /// Cholesky factor of H for the live rows, column-major `cap × cap`, block at (off, off).
    factor: Vec<f64>,
    dual: Dual,
    n_updates: u64,
    n_refactors: u64,
}

impl OnlineLssvr {
    pub fn new(params: OnlineParams) -> Result<Self> {
        params.validate()?;
        let cap = params.window + (params.window / 4).max(8);
        Ok(Self {
            params,
            scaling: None,
            n_outputs: 0,
            cap,
            off: 0,
            len: 0,
            centers: Vec::new(),
            targets: Vec::new(),
            factor: Vec::new(),
            dual: Dual { alpha: Vec::new(), bias: Vec::new(), eta: Vec::new() },
            n_updates: 0,
            n_refactors: 0,
        })
    }

    pub fn params(&self) -> &OnlineParams {
        &self.params
    }
    /// Samples currently in the window.
    pub fn n_samples(&self) -> usize {
        self.len
    }
    pub fn n_features(&self) -> Option<usize> {
        self.scaling.as_ref().map(|s| s.scale.len())
    }
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }
    /// Updates accepted since construction.
    pub fn n_updates(&self) -> u64 {
        self.n_updates
    }
    /// Full refactorisations (drift detected, or `refit()`).
    pub fn n_refactors(&self) -> u64 {
        self.n_refactors
    }
    pub fn alpha(&self) -> &[f64] {
        &self.dual.alpha
    }
    pub fn bias(&self) -> &[f64] {
        &self.dual.bias
    }

    /// The window's inputs as given (unscaled), row-major `len × d`, oldest first.
    pub fn window_inputs(&self) -> Vec<f64> {
        let Some(s) = &self.scaling else { return Vec::new() };
        let d = s.scale.len();
        let mut out = self.centers[self.off * d..(self.off + self.len) * d].to_vec();
        for row in out.chunks_exact_mut(d) {
            for k in 0..d {
                row[k] = row[k] * s.scale[k] + s.shift[k];
            }
        }
        out
    }
    /// The window's targets, row-major `len × m`, oldest first.
    pub fn window_targets(&self) -> &[f64] {
        &self.targets[self.off * self.n_outputs..(self.off + self.len) * self.n_outputs]
    }

    pub fn expansion(&self) -> Result<Expansion<'_>> {
        let scaling = self.scaling.as_ref().filter(|_| self.len > 0).ok_or(LssvrError::NotFitted)?;
        let d = scaling.scale.len();
        Ok(Expansion {
            kernel: self.params.kernel,
            scaling,
            centers: &self.centers[self.off * d..(self.off + self.len) * d],
            alpha: &self.dual.alpha,
            bias: &self.dual.bias,
        })
    }

    /// Adds one sample (x of length d, y of length m), dropping the oldest when full.
    /// On an error nothing changes.
    pub fn update(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        self.check_sample(x, y)?;
        if self.scaling.is_none() {
            self.allocate(x.len(), y.len());
        }
        let scaling = self.scaling.as_ref().expect("allocated above");
        let mut z = vec![0.0; x.len()];
        scaling.apply(x, &mut z);

        let mut factor_ok = true;
        if self.len == self.params.window {
            factor_ok = self.drop_oldest();
        }
        if self.off + self.len == self.cap {
            self.compact();
        }
        factor_ok &= self.append(&z, y);
        self.n_updates += 1;
        if !factor_ok {
            return self.refactor();
        }
        self.dual = self.solve();
        if self.drifted() {
            self.refactor()?;
        }
        Ok(())
    }

    /// Rebuilds the factor from the window's samples.
    pub fn refit(&mut self) -> Result<()> {
        if self.len == 0 {
            return Err(LssvrError::NotFitted);
        }
        self.refactor()
    }

    pub fn loo_residuals(&self) -> Result<Vec<f64>> {
        if self.len == 0 {
            return Err(LssvrError::NotFitted);
        }
        dual::loo_residuals(dual::view(&self.factor[self.base()..], self.len, self.cap), &self.dual)
    }

    fn check_sample(&self, x: &[f64], y: &[f64]) -> Result<()> {
        if x.is_empty() {
            return Err(LssvrError::invalid("x", "is empty"));
        }
        if y.is_empty() {
            return Err(LssvrError::invalid("y", "is empty"));
        }
        if let Some(d) = self.n_features() {
            if x.len() != d {
                return Err(LssvrError::invalid("x", format!("expected {d} features, got {}", x.len())));
            }
            if y.len() != self.n_outputs {
                return Err(LssvrError::invalid("y", format!("expected {} outputs, got {}", self.n_outputs, y.len())));
            }
        } else if let Some(s) = &self.params.input_scale {
            if s.len() != x.len() {
                return Err(LssvrError::invalid(
                    "x",
                    format!("has {} features but input_scale has {} entries", x.len(), s.len()),
                ));
            }
        }
        check_finite("x", x, x.len())?;
        check_finite("y", y, y.len())
    }

    fn allocate(&mut self, d: usize, m: usize) {
        let scale = self.params.input_scale.clone().unwrap_or_else(|| vec![1.0; d]);
        self.scaling = Some(InputScaling { shift: vec![0.0; d], scale });
        self.n_outputs = m;
        self.centers = vec![0.0; self.cap * d];
        self.targets = vec![0.0; self.cap * m];
        self.factor = vec![0.0; self.cap * self.cap];
    }

    fn dim(&self) -> usize {
        self.scaling.as_ref().map_or(0, |s| s.scale.len())
    }

    fn base(&self) -> usize {
        self.off * self.cap + self.off
    }

    /// False when the update failed numerically (the caller then refactors).
    fn drop_oldest(&mut self) -> bool {
        let (n, cs, base) = (self.len, self.cap, self.base());
        let buf = &mut self.factor[base..];
        let mut w = Mat::<f64>::from_fn(n - 1, 1, |i, _| buf[1 + i]);
        let mut one = Col::<f64>::from_fn(1, |_| 1.0);
        let l22 = dual::view_mut(&mut buf[cs + 1..], n - 1, cs);
        let ok = rank_r_update_clobber(l22, w.as_mut(), one.as_diagonal_mut()).is_ok();
        self.off += 1;
        self.len -= 1;
        ok
    }

    fn compact(&mut self) {
        let (n, cs, off, d, m) = (self.len, self.cap, self.off, self.dim(), self.n_outputs);
        if off == 0 {
            return;
        }
        for j in 0..n {
            let src = (off + j) * cs + off + j;
            self.factor.copy_within(src..src + (n - j), j * cs + j);
        }
        self.centers.copy_within(off * d..(off + n) * d, 0);
        self.targets.copy_within(off * m..(off + n) * m, 0);
        self.off = 0;
    }

    /// Writes the sample and the factor's new row; false when the Schur complement says the
    /// factor has drifted (the sample is stored, and the caller refactors).
    fn append(&mut self, z: &[f64], y: &[f64]) -> bool {
        let (n, cs, base, d, m) = (self.len, self.cap, self.base(), self.dim(), self.n_outputs);
        let kernel = self.params.kernel;
        let row = self.off + n;
        let live = &self.centers[self.off * d..row * d];
        let mut l = Mat::<f64>::from_fn(n, 1, |i, _| kernel.eval_sq(sq_dist(z, &live[i * d..(i + 1) * d])));
        if n > 0 {
            solve_lower_triangular_in_place(dual::view(&self.factor[base..], n, cs), l.as_mut(), Par::Seq);
        }
        let schur = kernel.eval_sq(0.0) + 1.0 / self.params.c - (0..n).map(|i| l[(i, 0)] * l[(i, 0)]).sum::<f64>();
        let ok = schur > 0.5 / self.params.c;
        let buf = &mut self.factor[base..];
        for j in 0..n {
            buf[j * cs + n] = l[(j, 0)];
        }
        buf[n * cs + n] = schur.max(0.0).sqrt();
        self.centers[row * d..(row + 1) * d].copy_from_slice(z);
        self.targets[row * m..(row + 1) * m].copy_from_slice(y);
        self.len += 1;
        ok
    }

    fn solve(&self) -> Dual {
        dual::solve_dual(dual::view(&self.factor[self.base()..], self.len, self.cap), self.window_targets(), self.n_outputs)
    }

    /// Checks one row r of H η = 1, r rotating with the update count.
    fn drifted(&self) -> bool {
        let (n, d) = (self.len, self.dim());
        let r = (self.n_updates % n as u64) as usize;
        let live = &self.centers[self.off * d..(self.off + n) * d];
        let zr = &live[r * d..(r + 1) * d];
        let (mut hr_eta, mut scale) = (0.0, 0.0);
        for i in 0..n {
            let mut h = self.params.kernel.eval_sq(sq_dist(zr, &live[i * d..(i + 1) * d]));
            if i == r {
                h += 1.0 / self.params.c;
            }
            hr_eta += h * self.dual.eta[i];
            scale += (h * self.dual.eta[i]).abs();
        }
        !((hr_eta - 1.0).abs() <= self.params.drift_tol * scale)
    }

    fn refactor(&mut self) -> Result<()> {
        self.compact();
        let (n, cs, d) = (self.len, self.cap, self.dim());
        let centers = &self.centers[..n * d];
        dual::fill_gram(self.params.kernel, centers, d, self.params.c, &mut self.factor, cs);
        dual::factor_in_place(dual::view_mut(&mut self.factor, n, cs))?;
        self.dual = self.solve();
        self.n_refactors += 1;
        Ok(())
    }
}

