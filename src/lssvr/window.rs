//! The sliding-window model: each update appends one sample and, once the window is full,
//! drops the oldest, in O(W²) by updating the Cholesky factor instead of refactoring.
//!
//! * Drop the oldest: with L = [l₁₁ 0; l₂₁ L₂₂], the trailing block of H is
//!   L₂₂L₂₂ᵀ + l₂₁l₂₁ᵀ, a rank-one *update* of L₂₂ (numerically stable, no downdate).
//! * Append: the new row is L⁻¹h (one forward solve) and its diagonal the square root of the
//!   Schur complement, which is ≥ 1/c in exact arithmetic because K ⪰ 0.
//!
//! The forward solutions Z = L⁻¹[1 Y] are kept too: the rotations of the rank-one update act
//! on them as on extra rows of [L₂₂ l₂₁], and an append adds one row, so a step needs one
//! sweep that updates L and forward-substitutes the new kernel row, plus one backward solve.
//!
//! The factor lives in a `cap × cap` buffer (cap = W + slack) and the active block slides
//! down the diagonal, so dropping the oldest sample moves no memory; the block is moved back
//! to the origin once every `slack` steps. Drift is checked every step on one row of
//! H η = 1 (rotating through the window) and triggers a full refactor.

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, MatMut, Par};

use super::data::{check_finite, check_input_scale, check_positive, zeros};
use super::dual::{self, Dual};
use super::expansion::{Expansion, InputScaling};
use super::kernel::Kernel;
use super::simd::{self, Centers};
use crate::error::{LssvrError, Result};

/// How much larger than every target that stays a dropped one must be for the window to be
/// refactored (its rounding errors, ~1e-16 of it, would pass 1e-8 of the rest).
const OUTLIER_RATIO: f64 = 1e8;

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
        check_input_scale(self.input_scale.as_deref())
    }
}

/// What [`OnlineLssvr::restore`] needs to undo a failed update: whether the model was empty, the
/// sample a full window drops (scaled input, target), and the counters.
struct Saved {
    fresh: bool,
    dropped: Option<(Vec<f64>, Vec<f64>)>,
    n_updates: u64,
    n_refactors: u64,
}

impl Saved {
    fn of(w: &OnlineLssvr) -> Self {
        let full = w.len == w.params.window && w.len > 0;
        let dropped = full.then(|| {
            let (cs, d, m, i) = (w.cap, w.dim(), w.n_outputs, w.off);
            ((0..d).map(|k| w.centers[k * cs + i]).collect(), w.targets[i * m..(i + 1) * m].to_vec())
        });
        Self { fresh: w.scaling.is_none(), dropped, n_updates: w.n_updates, n_refactors: w.n_refactors }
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
    /// Scaled inputs, feature-major `d × cap`; entries `off..off+len` of each feature are live.
    centers: Vec<f64>,
    /// Targets, row-major `cap × m`.
    targets: Vec<f64>,
    /// Cholesky factor of H for the live rows, column-major `cap × cap`, block at (off, off).
    factor: Vec<f64>,
    /// Forward solutions L⁻¹[1 Y], column-major `cap × (m+1)`, rows `off..off+len` live.
    forward: Vec<f64>,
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
            forward: Vec::new(),
            dual: Dual { alpha: Vec::new(), alpha_t: Vec::new(), bias: Vec::new(), eta: Vec::new() },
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
        let (d, live) = (s.scale.len(), self.live());
        let mut out = vec![0.0; self.len * d];
        for k in 0..d {
            for (i, v) in live.feature(k).iter().enumerate() {
                out[i * d + k] = v * s.scale[k] + s.shift[k];
            }
        }
        out
    }
    /// The window's targets, row-major `len × m`, oldest first.
    pub fn window_targets(&self) -> &[f64] {
        &self.targets[self.off * self.n_outputs..(self.off + self.len) * self.n_outputs]
    }

    fn live(&self) -> Centers<'_> {
        Centers { data: &self.centers, stride: self.cap, start: self.off, len: self.len, dim: self.dim() }
    }

    pub fn expansion(&self) -> Result<Expansion<'_>> {
        let scaling = self.scaling.as_ref().filter(|_| self.len > 0).ok_or(LssvrError::NotFitted)?;
        Ok(Expansion { kernel: self.params.kernel, scaling, centers: self.live(), alpha_t: &self.dual.alpha_t, bias: &self.dual.bias })
    }

    /// Adds one sample (x of length d, y of length m), dropping the oldest when full.
    /// On an error nothing changes (the window, its counters and its predictions are restored;
    /// the factor is rebuilt, so α may differ from before in the last digits).
    pub fn update(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        self.check_sample(x, y)?;
        let saved = Saved::of(self);
        self.add(x, y).inspect_err(|_| self.restore(saved))
    }

    /// Adds the rows of `xs` (n × d) and `ys` (n × m) in order; all or nothing: on an error
    /// (naming the row) the model is exactly as before.
    pub fn extend(&mut self, xs: &[f64], ys: &[f64], n: usize) -> Result<()> {
        if n == 0 || !xs.len().is_multiple_of(n) || !ys.len().is_multiple_of(n) {
            return Err(LssvrError::invalid(
                "X",
                format!("expected {n} rows of inputs and targets, got {} and {} values", xs.len(), ys.len()),
            ));
        }
        let (d, m) = (xs.len() / n, ys.len() / n);
        // Checked on the whole batch so that the error names the batch's row, once.
        check_finite("X", xs, d)?;
        check_finite("Y", ys, m)?;
        let before = self.clone();
        for i in 0..n {
            if let Err(e) = self.update(&xs[i * d..(i + 1) * d], &ys[i * m..(i + 1) * m]) {
                *self = before;
                return Err(match e {
                    LssvrError::InvalidArgument { arg, reason } => LssvrError::invalid(arg, format!("row {i}: {reason}")),
                    other => other,
                });
            }
        }
        Ok(())
    }

    /// The update itself; on an error the caller restores from [`Saved`].
    fn add(&mut self, x: &[f64], y: &[f64]) -> Result<()> {
        if self.scaling.is_none() {
            self.allocate(x.len(), y.len())?;
        }
        let scaling = self.scaling.as_ref().expect("allocated above");
        let mut z = vec![0.0; x.len()];
        scaling.apply(x, &mut z);

        let full = self.len == self.params.window;
        // Kernel row of the new sample against the samples that stay.
        let stay = self.live().tail(usize::from(full));
        let mut h = vec![0.0; stay.len];
        simd::sq_dists(&z, stay, &mut h);
        simd::kernel_in_place(self.params.kernel, &mut h);

        // A dropped target far larger than every one that stays leaves rounding errors of its
        // size in the forward solutions (the rotations mix it into the other rows): refactor.
        let outlier_leaves = full && {
            let m = self.n_outputs;
            let largest = |rows: &[f64]| rows.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let t = self.window_targets();
            let (dropped, staying) = (largest(&t[..m]), largest(&t[m..]).max(largest(y)));
            dropped > OUTLIER_RATIO * staying
        };
        let mut factor_ok = if full {
            self.drop_oldest_and_substitute(&mut h)
        } else {
            if self.len > 0 {
                let l = dual::view(&self.factor[self.base()..], self.len, self.cap);
                solve_lower_triangular_in_place(l, MatMut::from_column_major_slice_mut(&mut h, self.len, 1), Par::Seq);
            }
            true
        };
        if self.off + self.len == self.cap {
            self.compact();
        }
        factor_ok &= self.append(&z, y, &h);
        self.n_updates += 1;
        if factor_ok {
            self.dual = self.finish();
        }
        if !factor_ok || outlier_leaves || self.drifted() || !self.dual.predicts_finite() {
            self.refactor()?;
        }
        if !self.dual.predicts_finite() {
            // Refused (the caller restores the window): kept, the sample would make every
            // prediction NaN for as long as it stays in the window, and its rotations would
            // carry the NaN into the forward solutions after it left.
            return Err(LssvrError::invalid("y", format!("{y:?} is too large for the window's fit (α or b overflows); rescale Y")));
        }
        Ok(())
    }

    /// Back to the state `saved` describes after a failed [`OnlineLssvr::add`], which fails only
    /// in `refactor` (after `compact`: live samples at 0 … len−1, the new one last).
    fn restore(&mut self, saved: Saved) {
        if saved.fresh {
            *self = Self::new(self.params.clone()).expect("parameters validated at construction");
            return;
        }
        let (cs, d, m) = (self.cap, self.dim(), self.n_outputs);
        self.len -= 1;
        if let Some((z, y)) = saved.dropped {
            let n = self.len;
            for (k, zk) in z.iter().enumerate().take(d) {
                self.centers.copy_within(k * cs..k * cs + n, k * cs + 1);
                self.centers[k * cs] = *zk;
            }
            self.targets.copy_within(0..n * m, m);
            self.targets[..m].copy_from_slice(&y);
            self.len += 1;
        }
        // The previous window was factorable, so this succeeds (the same matrix as before).
        let _ = self.refactor();
        self.n_updates = saved.n_updates;
        self.n_refactors = saved.n_refactors;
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
                // The first sample fixes the dimension: one of the two is wrong, most likely the scale.
                return Err(LssvrError::invalid(
                    "input_scale",
                    format!(
                        "has {} entries but the first sample x has {} features (one scale per feature of z = (x, u))",
                        s.len(),
                        x.len()
                    ),
                ));
            }
        }
        check_finite("x", x, x.len())?;
        check_finite("y", y, y.len())
    }

    /// The buffers for d features and m outputs, allocated fallibly (a window too large for
    /// memory is an error here, at the first update, not an aborted process).
    fn allocate(&mut self, d: usize, m: usize) -> Result<()> {
        let cap = self.cap;
        let what = format!("window: {} samples need a {cap}×{cap} factor, which", self.params.window);
        let factor = zeros(cap.checked_mul(cap).ok_or_else(|| LssvrError::OutOfMemory(format!("{what} is too large")))?, &what)?;
        let centers = zeros(cap * d, "window")?;
        let targets = zeros(cap * m, "window")?;
        let forward = zeros(cap * (m + 1), "window")?;
        let scale = self.params.input_scale.clone().unwrap_or_else(|| vec![1.0; d]);
        self.scaling = Some(InputScaling { shift: vec![0.0; d], scale });
        self.n_outputs = m;
        (self.centers, self.targets, self.factor, self.forward) = (centers, targets, factor, forward);
        Ok(())
    }

    fn dim(&self) -> usize {
        self.scaling.as_ref().map_or(0, |s| s.scale.len())
    }

    fn base(&self) -> usize {
        self.off * self.cap + self.off
    }

    /// Drops the oldest sample (rank-one update of L₂₂ by l₂₁, rotating the forward solutions
    /// alongside) fused with the forward substitution of `h` by the new factor. False when the
    /// update met a non-positive pivot (the caller then refactors).
    fn drop_oldest_and_substitute(&mut self, h: &mut [f64]) -> bool {
        let (n, cs, off, base) = (self.len - 1, self.cap, self.off, self.base());
        let mut fwd: Vec<&mut [f64]> = self.forward.chunks_mut(cs).map(|col| &mut col[off..off + n + 1]).collect();
        let ok = simd::drop_first_and_substitute(&mut self.factor[base..], cs, n, &mut fwd, h);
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
        for j in 0..=m {
            self.forward.copy_within(j * cs + off..j * cs + off + n, j * cs);
        }
        for k in 0..d {
            self.centers.copy_within(k * cs + off..k * cs + off + n, k * cs);
        }
        self.targets.copy_within(off * m..(off + n) * m, 0);
        self.off = 0;
    }

    /// Writes the sample, the factor's new row `l` (= L⁻¹h) and the new row of Z; false when the
    /// Schur complement (≥ 1/c in exact arithmetic) says the factor has drifted.
    fn append(&mut self, z: &[f64], y: &[f64], l: &[f64]) -> bool {
        let (n, cs, base, d, m) = (self.len, self.cap, self.base(), self.dim(), self.n_outputs);
        let row = self.off + n;
        let schur = self.params.kernel.eval_sq(0.0) + 1.0 / self.params.c - l.iter().map(|v| v * v).sum::<f64>();
        let ok = schur > 0.5 / self.params.c;
        let diag = schur.max(f64::MIN_POSITIVE).sqrt();
        let buf = &mut self.factor[base..];
        for (j, v) in l.iter().enumerate() {
            buf[j * cs + n] = *v;
        }
        buf[n * cs + n] = diag;
        for j in 0..=m {
            let rhs = if j == 0 { 1.0 } else { y[j - 1] };
            let dot = simd::dot(l, &self.forward[j * cs + self.off..j * cs + row]);
            self.forward[j * cs + row] = (rhs - dot) / diag;
        }
        for (k, v) in z.iter().enumerate().take(d) {
            self.centers[k * cs + row] = *v;
        }
        self.targets[row * m..(row + 1) * m].copy_from_slice(y);
        self.len += 1;
        ok
    }

    /// α, b and η from the kept forward solutions (one backward solve).
    fn finish(&self) -> Dual {
        let (n, cs, m1) = (self.len, self.cap, self.n_outputs + 1);
        let mut x = vec![0.0; n * m1];
        for j in 0..m1 {
            for (i, v) in self.forward[j * cs + self.off..j * cs + self.off + n].iter().enumerate() {
                x[i * m1 + j] = *v;
            }
        }
        simd::backward_interleaved(&self.factor[self.base()..], cs, n, &mut x, m1);
        dual::bias_trick(Mat::<f64>::from_fn(n, m1, |i, j| x[i * m1 + j]))
    }

    /// Checks one row r of H η = 1 and of H ν = Y (ν = α + η b), r rotating with the update
    /// count. The targets' part catches what η cannot: a sample far out of scale (say 1e150)
    /// leaves rounding errors of its size in the forward solutions after it has left.
    fn drifted(&self) -> bool {
        let (n, m) = (self.len, self.n_outputs);
        let r = (self.n_updates % n as u64) as usize;
        let live = self.live();
        let mut h = vec![0.0; n];
        simd::sq_dists(&live.point(r), live, &mut h);
        simd::kernel_in_place(self.params.kernel, &mut h);
        h[r] += 1.0 / self.params.c;
        let tol = self.params.drift_tol;
        let hr_eta = simd::dot(&h, &self.dual.eta);
        let scale: f64 = h.iter().zip(&self.dual.eta).map(|(a, b)| (a * b).abs()).sum();
        let y = &self.window_targets()[r * m..(r + 1) * m];
        let targets_hold = (0..m).all(|j| {
            let alpha = &self.dual.alpha_t[j * n..(j + 1) * n];
            let (hr_nu, bias) = (simd::dot(&h, alpha) + hr_eta * self.dual.bias[j], self.dual.bias[j]);
            let scale_j: f64 = h.iter().zip(alpha).map(|(a, b)| (a * b).abs()).sum::<f64>() + (hr_eta * bias).abs() + y[j].abs();
            (hr_nu - y[j]).abs() <= tol * scale_j
        });
        // Negated so that a NaN residual counts as drift.
        #[allow(clippy::neg_cmp_op_on_partial_ord)]
        let drifted = !((hr_eta - 1.0).abs() <= tol * scale) || !targets_hold;
        drifted
    }

    fn refactor(&mut self) -> Result<()> {
        self.compact();
        let (n, cs, m) = (self.len, self.cap, self.n_outputs);
        let live = Centers { data: &self.centers, stride: cs, start: 0, len: n, dim: self.dim() };
        dual::fill_gram(self.params.kernel, live, self.params.c, &mut self.factor, cs);
        dual::factor_in_place(dual::view_mut(&mut self.factor, n, cs))?;
        let mut z = Mat::<f64>::from_fn(n, m + 1, |i, j| if j == 0 { 1.0 } else { self.targets[i * m + j - 1] });
        let l = dual::view(&self.factor, n, cs);
        dual::with_threads(n, |par| solve_lower_triangular_in_place(l, z.as_mut(), par));
        for j in 0..=m {
            self.forward[j * cs..j * cs + n].copy_from_slice(z.col_as_slice(j));
        }
        self.dual = self.finish();
        self.n_refactors += 1;
        Ok(())
    }
}
