//! The fixed-size LSSVR (Suykens et al., *Least Squares Support Vector Machines*, 2002, ch. 6;
//! LS-SVMlab's FS-LSSVM): a ridge regression with bias on the Nyström features of M prototypes,
//! solved in the primal from statistics accumulated chunk by chunk, so that memory is
//! O(M² + M·chunk) whatever the number of samples l.
//!
//! * **Prototypes** (the criterion): greedy pivoted Cholesky of the kernel matrix of a candidate
//!   pool. The next prototype is the candidate worst represented by those chosen so far, the one
//!   with the largest Nyström residual r(z) = k(z, z) − ‖φ(z)‖² (ties: the earliest); the greedy
//!   stops at M prototypes or when the largest residual is ≤ `tol`. The pool is every
//!   ⌈l/C⌉-th sample of the data (C = `candidates`, default [`CANDIDATES_PER_PROTOTYPE`]·M), so
//!   the choice is deterministic and covers a long run from start to end.
//! * **Feature map**: with the prototypes' kernel matrix K_PP = L Lᵀ (the pivoted Cholesky's
//!   factor, in the order chosen), φ(z) = L⁻¹ k_P(z); φ(z)ᵀφ(z') is the Nyström approximation
//!   k_P(z)ᵀ K_PP⁻¹ k_P(z') of k(z, z') and ‖φ(z)‖² ≤ k(z, z).
//! * **Primal ridge with bias**: min ½‖w‖² + c/2 Σᵢ ‖yᵢ − Wᵀφ(zᵢ) − b‖². With ψ = [1; φ] the
//!   normal equations are S θ = T, S = Σ ψψᵀ + diag(0, I/c), T = Σ ψ yᵀ, θ = [bᵀ; W]. S is SPD
//!   once one sample is in, and a sample adds the rank-one term ψψᵀ, so a short
//!   `partial_fit` updates S's Cholesky factor (faer's rank-r update) instead of refactoring.
//! * **Prediction**: g(z) = Wᵀφ(z) + b = Σⱼ βⱼ k(s(z), pⱼ) + b with β = L⁻ᵀ W, a kernel expansion
//!   on the M prototypes ([`Expansion`]): predictions, Jacobians, Hessians and the MPC's
//!   compensator path are those of the exact LSSVR with l = M centers.
//! * **Growing the prototypes**: a `partial_fit` on a model with fewer than M prototypes first
//!   continues the greedy on the new rows. The new feature's column of S and T is zero for the
//!   samples seen before it (their kernel values against the new prototype are not kept), as in
//!   Engel et al.'s kernel RLS: such a model is an approximation of a batch fit; once M
//!   prototypes are chosen, streaming equals a batch fit with those prototypes to rounding.

use faer::linalg::cholesky::llt;
use faer::linalg::matmul::triangular::{matmul as tri_matmul, BlockStructure};
use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};

use super::batch::check_training_data;
use super::data::{check_finite, check_input_scale, check_positive, check_saved_header, zeros, Rows};
use super::dual::{self, with_threads};
use super::expansion::{Expansion, InputScaling};
use super::kernel::Kernel;
use super::simd::{self, Centers};
use crate::error::{LssvrError, Result};

/// Default number of prototypes M.
pub const DEFAULT_PROTOTYPES: usize = 500;
/// The candidate pool is this many samples per prototype (strided through the data) unless
/// `candidates` is given: selection costs O(C·M²) time and C·M memory.
pub const CANDIDATES_PER_PROTOTYPE: usize = 8;
/// Default `tol`: the greedy stops when no candidate's Nyström residual exceeds it. It also bounds
/// the conditioning: every pivot of L is ≥ √tol.
pub const DEFAULT_TOL: f64 = 1e-6;
/// Rows streamed at once: the kernel block of a chunk is M × `CHUNK` numbers (8 MB at M = 500).
pub const CHUNK: usize = 2048;
/// A `partial_fit` of fewer than (M + 1) / `RANK_UPDATE_FRACTION` rows updates the factor of S
/// (O(M²) per row); a longer one refactors S (O(M³/3)).
const RANK_UPDATE_FRACTION: usize = 4;

/// Hyper-parameters of a fixed-size LSSVR.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FixedSizeParams {
    pub kernel: Kernel,
    /// Weight of the squared errors (the paper's c).
    pub c: f64,
    /// M ≥ 1, the largest number of prototypes.
    pub prototypes: usize,
    /// Size C of the candidate pool; 0 for [`CANDIDATES_PER_PROTOTYPE`]·M.
    pub candidates: usize,
    /// Stop the greedy when no candidate's Nyström residual exceeds it (0 < tol < 1).
    pub tol: f64,
    /// Standardise the inputs with the first fit's mean and standard deviation (kept fixed after).
    pub standardize: bool,
    /// Fixed per-feature input divisors; when given, they replace the standardisation.
    pub input_scale: Option<Vec<f64>>,
}

impl Default for FixedSizeParams {
    fn default() -> Self {
        Self {
            kernel: Kernel::Rbf { gamma: 0.5 },
            c: 1e3,
            prototypes: DEFAULT_PROTOTYPES,
            candidates: 0,
            tol: DEFAULT_TOL,
            standardize: true,
            input_scale: None,
        }
    }
}

impl FixedSizeParams {
    pub fn validate(&self) -> Result<()> {
        self.kernel.validate()?;
        check_positive("c", self.c)?;
        if self.prototypes == 0 {
            return Err(LssvrError::invalid("prototypes", "must be at least 1"));
        }
        if !(self.tol > 0.0 && self.tol < 1.0) {
            return Err(LssvrError::invalid("tol", format!("must be a number in (0, 1), got {}", self.tol)));
        }
        check_input_scale(self.input_scale.as_deref())
    }

    fn pool_size(&self) -> usize {
        if self.candidates > 0 {
            self.candidates
        } else {
            self.prototypes.saturating_mul(CANDIDATES_PER_PROTOTYPE)
        }
    }
}

fn view_rect(buf: &[f64], nrows: usize, ncols: usize, cs: usize) -> MatRef<'_, f64> {
    let len = if nrows == 0 || ncols == 0 { 0 } else { (ncols - 1) * cs + nrows };
    MatRef::from_column_major_slice_with_stride(&buf[..len], nrows, ncols, cs)
}

fn view_rect_mut(buf: &mut [f64], nrows: usize, ncols: usize, cs: usize) -> MatMut<'_, f64> {
    let len = if nrows == 0 || ncols == 0 { 0 } else { (ncols - 1) * cs + nrows };
    MatMut::from_column_major_slice_with_stride_mut(&mut buf[..len], nrows, ncols, cs)
}

/// A fitted fixed-size LSSVR.
#[derive(Clone, Debug)]
pub struct FixedSizeLssvr {
    params: FixedSizeParams,
    scaling: InputScaling,
    n_outputs: usize,
    /// Prototypes chosen so far (≤ M).
    len: usize,
    /// Scaled prototypes, feature-major `d × M`; the first `len` of each feature are live.
    protos: Vec<f64>,
    /// L with K_PP = L Lᵀ, column-major `M × M` (lower).
    chol: Vec<f64>,
    /// S = Σ ψψᵀ + diag(0, I/c), column-major `(M+1) × (M+1)` (lower; index 0 is the bias).
    gram: Vec<f64>,
    /// T = Σ ψ yᵀ, column-major `(M+1) × m`.
    rhs: Vec<f64>,
    /// Cholesky factor of S's live block, column-major `(M+1) × (M+1)` (lower).
    factor: Vec<f64>,
    n_samples: u64,
    /// θ = S⁻¹ T = [bᵀ; W], row-major `(len+1) × m`.
    theta: Vec<f64>,
    /// β = L⁻ᵀ W, output-major `m × len` (the expansion's coefficients).
    beta_t: Vec<f64>,
    bias: Vec<f64>,
}

impl FixedSizeLssvr {
    /// Fits on (X, Y): X is `l × d`, Y is `l × m`. With `given` (rows of prototypes in the units
    /// of X) the prototypes are those, in order, instead of the greedy's choice.
    pub fn fit(params: FixedSizeParams, x: Rows<'_>, y: Rows<'_>, given: Option<Rows<'_>>) -> Result<Self> {
        params.validate()?;
        check_training_data(x, y)?;
        let d = x.ncols();
        let scaling = match &params.input_scale {
            Some(s) if s.len() != d => {
                return Err(LssvrError::invalid("input_scale", format!("has {} entries but X has {d} features", s.len())))
            }
            Some(s) => InputScaling { shift: vec![0.0; d], scale: s.clone() },
            None if params.standardize => InputScaling::standardizing(x),
            None => InputScaling::identity(d),
        };
        if scaling.scale.iter().chain(&scaling.shift).any(|v| !v.is_finite()) {
            return Err(LssvrError::invalid("X", "values are too large to standardise (their variance overflows); rescale X"));
        }
        let mut model = Self::empty(params, scaling, d, y.ncols())?;
        match given {
            Some(p) => model.add_given(p)?,
            None => model.select(x)?,
        }
        model.accumulate_all(x, y, false)?;
        model.refactor()?;
        Ok(model)
    }

    fn empty(params: FixedSizeParams, scaling: InputScaling, d: usize, m: usize) -> Result<Self> {
        let cap = params.prototypes;
        let n1 = cap.checked_add(1).ok_or_else(|| LssvrError::OutOfMemory(format!("prototypes: {cap} is too large")))?;
        let what = format!("prototypes: {cap} prototypes need {n1}×{n1} matrices, which");
        let sq = n1.checked_mul(n1).ok_or_else(|| LssvrError::OutOfMemory(format!("{what} are too large")))?;
        Ok(Self {
            protos: zeros(cap.checked_mul(d).ok_or_else(|| LssvrError::OutOfMemory(what.clone()))?, &what)?,
            chol: zeros(cap.checked_mul(cap).ok_or_else(|| LssvrError::OutOfMemory(what.clone()))?, &what)?,
            gram: zeros(sq, &what)?,
            factor: zeros(sq, &what)?,
            rhs: zeros(n1.checked_mul(m).ok_or_else(|| LssvrError::OutOfMemory(what.clone()))?, &what)?,
            params,
            scaling,
            n_outputs: m,
            len: 0,
            n_samples: 0,
            theta: Vec::new(),
            beta_t: Vec::new(),
            bias: vec![0.0; m],
        })
    }

    fn cap(&self) -> usize {
        self.params.prototypes
    }

    fn live(&self) -> Centers<'_> {
        Centers { data: &self.protos, stride: self.cap(), start: 0, len: self.len, dim: self.n_features() }
    }

    /// The kernel values of scaled point `z` against the live prototypes.
    fn kernel_col(&self, z: &[f64], out: &mut [f64]) {
        simd::sq_dists(z, self.live(), out);
        simd::kernel_in_place(self.params.kernel, &mut out[..self.len]);
    }

    /// Appends scaled prototype `z` with L's new row `phi` (= L⁻¹ k_P(z)) and pivot r = k − ‖φ‖².
    /// S and T gain a zero row (S's diagonal 1/c), and S's factor the matching 1/√c.
    fn push_prototype(&mut self, z: &[f64], phi: &[f64], resid: f64) {
        let (cap, j) = (self.cap(), self.len);
        for (k, v) in z.iter().enumerate() {
            self.protos[k * cap + j] = *v;
        }
        for (i, v) in phi.iter().enumerate() {
            self.chol[i * cap + j] = *v;
        }
        self.chol[j * cap + j] = resid.sqrt();
        let (n1, s) = (cap + 1, j + 1);
        for i in 0..=s {
            self.gram[i * n1 + s] = 0.0;
            self.factor[i * n1 + s] = 0.0;
        }
        self.gram[s * n1 + s] = 1.0 / self.params.c;
        self.factor[s * n1 + s] = (1.0 / self.params.c).sqrt();
        for k in 0..self.n_outputs {
            self.rhs[k * n1 + s] = 0.0;
        }
        self.len += 1;
    }

    /// φ(z) = L⁻¹ k_P(z) and the residual k(z, z) − ‖φ(z)‖² for scaled z.
    fn features(&self, z: &[f64]) -> (Vec<f64>, f64) {
        let mut phi = vec![0.0; self.len];
        self.kernel_col(z, &mut phi);
        if self.len > 0 {
            let l = dual::view(&self.chol, self.len, self.cap());
            solve_lower_triangular_in_place(l, MatMut::from_column_major_slice_mut(&mut phi, self.len, 1), Par::Seq);
        }
        let resid = self.params.kernel.eval_sq(0.0) - phi.iter().map(|v| v * v).sum::<f64>();
        (phi, resid)
    }

    fn add_given(&mut self, p: Rows<'_>) -> Result<()> {
        let d = self.n_features();
        if p.ncols() != d {
            return Err(LssvrError::invalid("prototypes", format!("has {} columns but X has {d} features", p.ncols())));
        }
        if p.nrows() == 0 {
            return Err(LssvrError::invalid("prototypes", "is empty"));
        }
        if p.nrows() > self.cap() {
            return Err(LssvrError::invalid("prototypes", format!("has {} rows, more than M = {}", p.nrows(), self.cap())));
        }
        check_finite("prototypes", p.as_slice(), d)?;
        let mut z = vec![0.0; d];
        for i in 0..p.nrows() {
            self.scaling.apply(p.row(i), &mut z);
            let (phi, resid) = self.features(&z);
            #[allow(clippy::neg_cmp_op_on_partial_ord)] // a NaN residual is refused too
            if !(resid > self.params.tol) {
                return Err(LssvrError::invalid(
                    "prototypes",
                    format!(
                        "row {i} is within tol = {} of the span of the rows before it (a duplicate or too close); \
                         its Nyström residual is {resid:.3e}",
                        self.params.tol
                    ),
                ));
            }
            self.push_prototype(&z, &phi, resid);
        }
        Ok(())
    }

    /// Continues the greedy pivoted Cholesky on a pool strided through the rows of `x`.
    fn select(&mut self, x: Rows<'_>) -> Result<()> {
        let (n, d, cap) = (x.nrows(), x.ncols(), self.cap());
        let want = cap - self.len;
        if want == 0 {
            return Ok(());
        }
        let c = n.min(self.params.pool_size().max(want));
        // Pool: rows ⌊i·n/c⌋, scaled, feature-major d × c.
        let mut pool = zeros(c * d, "candidates: the candidate pool")?;
        let mut z = vec![0.0; d];
        for i in 0..c {
            let r = ((i as u128 * n as u128) / c as u128) as usize;
            self.scaling.apply(x.row(r), &mut z);
            for k in 0..d {
                pool[k * c + i] = z[k];
            }
        }
        let pool_view = Centers { data: &pool, stride: c, start: 0, len: c, dim: d };
        // G (c × (len + want)), column j = φⱼ of every candidate.
        let width = self.len + want;
        let mut g = zeros(
            c.checked_mul(width).ok_or_else(|| LssvrError::OutOfMemory("candidates: too many".into()))?,
            &format!("candidates: a {c}×{width} selection matrix, which"),
        )?;
        let k0 = self.params.kernel.eval_sq(0.0);
        let mut resid = vec![k0; c];
        if self.len > 0 {
            // The candidates' features on the prototypes already chosen: G₀ᵀ = L⁻¹ K_P,pool.
            let len = self.len;
            let mut kp = Mat::<f64>::zeros(len, c);
            for i in 0..c {
                let zi = pool_view.point(i);
                let col = kp.col_mut(i).try_as_col_major_mut().expect("a column of an owned matrix is contiguous").as_slice_mut();
                self.kernel_col(&zi, col);
            }
            let l = dual::view(&self.chol, len, cap);
            with_threads(len, |par| solve_lower_triangular_in_place(l, kp.as_mut(), par));
            for j in 0..len {
                for i in 0..c {
                    let v = kp[(j, i)];
                    g[j * c + i] = v;
                    resid[i] -= v * v;
                }
            }
        }
        let mut col = vec![0.0; c];
        while self.len < cap {
            let (p, &rp) = resid.iter().enumerate().fold((0, &f64::NEG_INFINITY), |best, cur| if cur.1 > best.1 { cur } else { best });
            #[allow(clippy::neg_cmp_op_on_partial_ord)]
            if !(rp > self.params.tol) {
                break;
            }
            let t = self.len;
            let zp = pool_view.point(p);
            let gp: Vec<f64> = (0..t).map(|j| g[j * c + p]).collect();
            simd::sq_dists(&zp, pool_view, &mut col);
            simd::kernel_in_place(self.params.kernel, &mut col);
            if t > 0 {
                let gv = view_rect(&g, c, t, c);
                let mut out = MatMut::from_column_major_slice_mut(&mut col, c, 1);
                faer::linalg::matmul::matmul(out.as_mut(), Accum::Add, gv, MatRef::from_column_major_slice(&gp, t, 1), -1.0, Par::Seq);
            }
            let piv = rp.sqrt();
            for (i, v) in col.iter_mut().enumerate() {
                *v /= piv;
                resid[i] -= *v * *v;
            }
            resid[p] = f64::NEG_INFINITY; // chosen
            g[t * c..(t + 1) * c].copy_from_slice(&col);
            self.push_prototype(&zp, &gp, rp);
        }
        Ok(())
    }

    /// Streams (x, y) into S and T in chunks; with `update_factor` also into S's factor by
    /// rank-r updates.
    fn accumulate_all(&mut self, x: Rows<'_>, y: Rows<'_>, update_factor: bool) -> Result<()> {
        let (n, d, m) = (x.nrows(), x.ncols(), y.ncols());
        let (s, n1) = (self.len + 1, self.cap() + 1);
        let chunk = CHUNK.min(n);
        let mut psi = Mat::<f64>::zeros(s, chunk);
        let mut z = vec![0.0; d];
        let mut start = 0;
        while start < n {
            let k = chunk.min(n - start);
            let mut block = psi.as_mut().subcols_mut(0, k);
            for i in 0..k {
                self.scaling.apply(x.row(start + i), &mut z);
                let col = block.rb_mut().col_mut(i).try_as_col_major_mut().expect("contiguous").as_slice_mut();
                col[0] = 1.0;
                self.kernel_col(&z, &mut col[1..]);
            }
            {
                let l = dual::view(&self.chol, self.len, self.cap());
                let rows = block.rb_mut().subrows_mut(1, self.len);
                with_threads(self.len, |par| solve_lower_triangular_in_place(l, rows, par));
            }
            let yk = MatRef::from_row_major_slice(&y.as_slice()[start * m..(start + k) * m], k, m);
            let block = block.rb();
            with_threads(s, |par| {
                tri_matmul(
                    view_rect_mut(&mut self.gram, s, s, n1),
                    BlockStructure::TriangularLower,
                    Accum::Add,
                    block,
                    BlockStructure::Rectangular,
                    block.transpose(),
                    BlockStructure::Rectangular,
                    1.0,
                    par,
                );
                faer::linalg::matmul::matmul(view_rect_mut(&mut self.rhs, s, m, n1), Accum::Add, block, yk, 1.0, par);
            });
            if update_factor {
                let mut w = block.to_owned();
                let mut ones = vec![1.0; k];
                llt::update::rank_r_update_clobber(
                    view_rect_mut(&mut self.factor, s, s, n1),
                    w.as_mut(),
                    faer::diag::DiagMut::from_slice_mut(&mut ones),
                )
                .map_err(|e| LssvrError::Numerical(format!("rank update of S's factor failed: {e:?}")))?;
            }
            start += k;
        }
        self.n_samples += n as u64;
        if update_factor {
            self.solve()
        } else {
            Ok(())
        }
    }

    /// Refactors S and solves for θ and β.
    fn refactor(&mut self) -> Result<()> {
        let (s, n1) = (self.len + 1, self.cap() + 1);
        for j in 0..s {
            self.factor[j * n1 + j..j * n1 + s].copy_from_slice(&self.gram[j * n1 + j..j * n1 + s]);
        }
        dual::factor_in_place(dual::view_mut(&mut self.factor, s, n1))
            .map_err(|_| LssvrError::Numerical("Cholesky factor of the primal system S failed".into()))?;
        self.solve()
    }

    /// θ = S⁻¹ T from S's factor, then β.
    fn solve(&mut self) -> Result<()> {
        let (s, n1, m) = (self.len + 1, self.cap() + 1, self.n_outputs);
        let mut t = view_rect(&self.rhs, s, m, n1).to_owned();
        let f = dual::view(&self.factor, s, n1);
        solve_lower_triangular_in_place(f, t.as_mut(), Par::Seq);
        solve_upper_triangular_in_place(f.transpose(), t.as_mut(), Par::Seq);
        let theta: Vec<f64> = (0..s).flat_map(|i| (0..m).map(move |j| (i, j))).map(|(i, j)| t[(i, j)]).collect();
        self.set_theta(theta)
    }

    /// Sets θ (row-major `(len+1) × m`) and derives b and β = L⁻ᵀ W; an error (and nothing
    /// changed) when a prediction could overflow.
    fn set_theta(&mut self, theta: Vec<f64>) -> Result<()> {
        let (len, m) = (self.len, self.n_outputs);
        let mut w = Mat::<f64>::from_fn(len, m, |i, j| theta[(i + 1) * m + j]);
        if len > 0 {
            let l = dual::view(&self.chol, len, self.cap());
            solve_upper_triangular_in_place(l.transpose(), w.as_mut(), Par::Seq);
        }
        let beta_t: Vec<f64> = (0..m).flat_map(|j| (0..len).map(move |i| (i, j))).map(|(i, j)| w[(i, j)]).collect();
        let bias: Vec<f64> = theta[..m].to_vec();
        let finite = (0..m).all(|j| (beta_t[j * len..(j + 1) * len].iter().map(|v| v.abs()).sum::<f64>() + bias[j].abs()).is_finite())
            && theta.iter().all(|v| v.is_finite());
        if !finite {
            return Err(LssvrError::invalid("Y", "values are too large for the fit (W or b overflows); rescale Y"));
        }
        (self.theta, self.beta_t, self.bias) = (theta, beta_t, bias);
        Ok(())
    }

    /// Streams more samples; on an error the model is exactly as before.
    pub fn partial_fit(&mut self, x: Rows<'_>, y: Rows<'_>) -> Result<()> {
        check_training_data(x, y)?;
        if x.ncols() != self.n_features() {
            return Err(LssvrError::invalid(
                "X",
                format!("has {} features, but the model was fitted with {}", x.ncols(), self.n_features()),
            ));
        }
        if y.ncols() != self.n_outputs {
            return Err(LssvrError::invalid("Y", format!("has {} outputs, but the model was fitted with {}", y.ncols(), self.n_outputs)));
        }
        let mut next = self.clone();
        if next.len < next.cap() {
            next.select(x)?;
        }
        let short = x.nrows() * RANK_UPDATE_FRACTION < next.len + 1;
        if short {
            next.accumulate_all(x, y, true)?;
        } else {
            next.accumulate_all(x, y, false)?;
            next.refactor()?;
        }
        *self = next;
        Ok(())
    }

    pub fn expansion(&self) -> Expansion<'_> {
        Expansion { kernel: self.params.kernel, scaling: &self.scaling, centers: self.live(), alpha_t: &self.beta_t, bias: &self.bias }
    }

    pub fn params(&self) -> &FixedSizeParams {
        &self.params
    }
    pub fn scaling(&self) -> &InputScaling {
        &self.scaling
    }
    pub fn n_features(&self) -> usize {
        self.scaling.scale.len()
    }
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }
    pub fn n_samples(&self) -> u64 {
        self.n_samples
    }
    pub fn n_prototypes(&self) -> usize {
        self.len
    }
    /// The prototypes in the units of X, row-major `len × d`, in the order chosen.
    pub fn prototypes(&self) -> Vec<f64> {
        let (d, cap) = (self.n_features(), self.cap());
        let mut out = vec![0.0; self.len * d];
        for i in 0..self.len {
            for k in 0..d {
                out[i * d + k] = self.protos[k * cap + i] * self.scaling.scale[k] + self.scaling.shift[k];
            }
        }
        out
    }
    /// The expansion's coefficients β, row-major `len × m`.
    pub fn beta(&self) -> Vec<f64> {
        dual::transpose(&self.beta_t, self.n_outputs, self.len)
    }
    /// The primal weights W on the Nyström features, row-major `len × m`.
    pub fn weights(&self) -> &[f64] {
        &self.theta[self.n_outputs..]
    }
    pub fn bias(&self) -> &[f64] {
        &self.bias
    }

    pub fn predict(&self, x: Rows<'_>) -> Result<Vec<f64>> {
        self.expansion().predict(x)
    }
    pub fn predict_one(&self, z: &[f64]) -> Result<Vec<f64>> {
        self.expansion().predict_one(z)
    }
    pub fn jacobian(&self, z: &[f64]) -> Result<Vec<f64>> {
        self.expansion().jacobian(z)
    }

    /// An upper bound on ‖g(a) − g(b)‖₂ / ‖a − b‖₂: the smaller of the expansion's bound
    /// ([`Expansion::lipschitz_bound`]) and, for the Gaussian kernel, the RKHS bound
    /// |gⱼ(a) − gⱼ(b)| ≤ ‖wⱼ‖ ‖k(·, s(a)) − k(·, s(b))‖_H ≤ ‖wⱼ‖ √(2γ) ‖s(a) − s(b)‖ (‖gⱼ − bⱼ‖_H = ‖wⱼ‖
    /// as K_PP = L Lᵀ), summed in squares over the outputs: ‖W‖_F √(2γ) / minₖ scaleₖ.
    pub fn lipschitz_bound(&self) -> f64 {
        let expansion = self.expansion().lipschitz_bound();
        match self.params.kernel {
            Kernel::Rbf { gamma } => {
                let w = self.weights().iter().map(|v| v * v).sum::<f64>().sqrt();
                expansion.min(w * (2.0 * gamma).sqrt() / self.scaling.min_scale())
            }
            Kernel::Laplacian { .. } => expansion,
        }
    }

    /// A portable JSON document; every float round-trips exactly, so a loaded model predicts the
    /// same bits.
    pub fn to_json(&self) -> String {
        let (len, d, m, cap) = (self.len, self.n_features(), self.n_outputs, self.cap());
        let (s, n1) = (len + 1, cap + 1);
        let saved = SavedFixedSize {
            format: FORMAT.into(),
            version: VERSION,
            params: self.params.clone(),
            scaling: self.scaling.clone(),
            n_outputs: m,
            n_samples: self.n_samples,
            prototypes: (0..len).flat_map(|i| (0..d).map(move |k| self.protos[k * cap + i])).collect(),
            chol: (0..len).flat_map(|i| (0..=i).map(move |j| self.chol[j * cap + i])).collect(),
            gram: (0..s).flat_map(|i| (0..=i).map(move |j| self.gram[j * n1 + i])).collect(),
            rhs: (0..s).flat_map(|i| (0..m).map(move |j| self.rhs[j * n1 + i])).collect(),
            theta: self.theta.clone(),
        };
        serde_json::to_string(&saved).expect("serialising plain numbers cannot fail")
    }

    /// Reads a document written by [`FixedSizeLssvr::to_json`].
    pub fn from_json(text: &str) -> Result<Self> {
        let bad = |why: &str| LssvrError::Format(why.to_string());
        let s: SavedFixedSize = serde_json::from_str(text).map_err(|e| LssvrError::Format(format!("unreadable ({e})")))?;
        check_saved_header(&s.format, s.version, (FORMAT, VERSION), s.params.validate())?;
        let (d, m) = (s.scaling.scale.len(), s.n_outputs);
        let len = s.prototypes.len() / d.max(1);
        let tri = |n: usize| n * (n + 1) / 2;
        let consistent = d > 0
            && m > 0
            && len <= s.params.prototypes
            && s.n_samples > 0
            && s.scaling.is_consistent()
            && s.prototypes.len() == len * d
            && s.chol.len() == tri(len)
            && s.gram.len() == tri(len + 1)
            && s.rhs.len() == (len + 1) * m
            && s.theta.len() == (len + 1) * m;
        if !consistent {
            return Err(bad("array sizes do not agree with each other"));
        }
        if !(s.prototypes.iter().chain(&s.chol).chain(&s.gram).chain(&s.rhs).chain(&s.theta).chain(&s.scaling.shift).all(|v| v.is_finite()))
        {
            return Err(bad("contains a non-finite number"));
        }
        let mut model = Self::empty(s.params, s.scaling, d, m)?;
        let (cap, n1) = (model.cap(), model.cap() + 1);
        for i in 0..len {
            for k in 0..d {
                model.protos[k * cap + i] = s.prototypes[i * d + k];
            }
        }
        let mut at = 0;
        for i in 0..len {
            for j in 0..=i {
                model.chol[j * cap + i] = s.chol[at];
                at += 1;
            }
            if model.chol[i * cap + i] <= 0.0 {
                return Err(bad("the prototypes' factor has a non-positive pivot"));
            }
        }
        at = 0;
        for i in 0..=len {
            for j in 0..=i {
                model.gram[j * n1 + i] = s.gram[at];
                at += 1;
            }
            for j in 0..m {
                model.rhs[j * n1 + i] = s.rhs[i * m + j];
            }
        }
        model.len = len;
        model.n_samples = s.n_samples;
        let (sz, n1) = (len + 1, n1);
        for j in 0..sz {
            model.factor[j * n1 + j..j * n1 + sz].copy_from_slice(&model.gram[j * n1 + j..j * n1 + sz]);
        }
        dual::factor_in_place(dual::view_mut(&mut model.factor, sz, n1)).map_err(|_| bad("S is not positive definite"))?;
        model.set_theta(s.theta).map_err(|_| bad("W and b are so large that predictions overflow"))?;
        Ok(model)
    }
}

const FORMAT: &str = "etmpc.fixed_size_lssvr";
const VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct SavedFixedSize {
    format: String,
    version: u32,
    params: FixedSizeParams,
    scaling: InputScaling,
    n_outputs: usize,
    n_samples: u64,
    /// Scaled prototypes, row-major `len × d`.
    prototypes: Vec<f64>,
    /// L's lower triangle by rows.
    chol: Vec<f64>,
    /// S's lower triangle by rows.
    gram: Vec<f64>,
    /// T, row-major `(len+1) × m`.
    rhs: Vec<f64>,
    /// θ, row-major `(len+1) × m`.
    theta: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, d: usize) -> (Vec<f64>, Vec<f64>) {
        let x: Vec<f64> = (0..n * d).map(|i| ((i * 7919 % 1000) as f64 / 250.0) - 2.0).collect();
        let y: Vec<f64> = (0..n).map(|i| x[i * d].sin() + 0.5 * x[i * d + d - 1]).collect();
        (x, y)
    }

    fn fit(n: usize, m: usize) -> FixedSizeLssvr {
        let (x, y) = data(n, 2);
        let p = FixedSizeParams { prototypes: m, ..Default::default() };
        FixedSizeLssvr::fit(p, Rows::new("X", &x, n, 2).unwrap(), Rows::new("Y", &y, n, 1).unwrap(), None).unwrap()
    }

    #[test]
    fn rank_updates_equal_a_refactor() {
        let (x, y) = data(300, 2);
        let rows = |a: usize, b: usize| (Rows::new("X", &x[a * 2..b * 2], b - a, 2).unwrap(), Rows::new("Y", &y[a..b], b - a, 1).unwrap());
        let p = FixedSizeParams { prototypes: 30, input_scale: Some(vec![2.0, 2.0]), ..Default::default() };
        let (x0, y0) = rows(0, 200);
        let mut streamed = FixedSizeLssvr::fit(p.clone(), x0, y0, None).unwrap();
        for a in (200..300).step_by(5) {
            let (xa, ya) = rows(a, a + 5); // 5 · 4 < 31: rank updates
            streamed.partial_fit(xa, ya).unwrap();
        }
        let protos = streamed.prototypes();
        let (xa, ya) = rows(0, 300);
        let given = Rows::new("prototypes", &protos, streamed.n_prototypes(), 2).unwrap();
        let one = FixedSizeLssvr::fit(FixedSizeParams { prototypes: protos.len() / 2, ..p }, xa, ya, Some(given)).unwrap();
        let z = [0.3, -0.7];
        let (a, b) = (streamed.predict_one(&z).unwrap()[0], one.predict_one(&z).unwrap()[0]);
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }

    #[test]
    fn bad_input_is_an_error_and_changes_nothing() {
        let mut m = fit(100, 20);
        let before = m.predict_one(&[0.1, 0.2]).unwrap();
        let x = [0.0, f64::NAN];
        let err = m.partial_fit(Rows::new("X", &x, 1, 2).unwrap(), Rows::new("Y", &[1.0], 1, 1).unwrap()).unwrap_err();
        assert!(matches!(err, LssvrError::InvalidArgument { arg: "X", .. }));
        let err = m.partial_fit(Rows::new("X", &[0.0; 3], 1, 3).unwrap(), Rows::new("Y", &[1.0], 1, 1).unwrap()).unwrap_err();
        assert!(matches!(err, LssvrError::InvalidArgument { arg: "X", .. }));
        let err = m.partial_fit(Rows::new("X", &[0.0; 2], 1, 2).unwrap(), Rows::new("Y", &[f64::MAX], 1, 1).unwrap());
        assert!(err.is_ok() || matches!(err, Err(LssvrError::InvalidArgument { arg: "Y", .. })));
        let mut m = fit(100, 20);
        let huge = [f64::MAX; 8];
        assert!(m.partial_fit(Rows::new("X", &[0.0; 16], 8, 2).unwrap(), Rows::new("Y", &huge, 8, 1).unwrap()).is_err());
        assert_eq!(m.predict_one(&[0.1, 0.2]).unwrap(), before);
        assert_eq!(m.n_samples(), 100);
        let dup = [0.5, 0.5, 0.5, 0.5];
        let (x, y) = data(10, 2);
        let p = FixedSizeParams { prototypes: 2, ..Default::default() };
        let err = FixedSizeLssvr::fit(
            p,
            Rows::new("X", &x, 10, 2).unwrap(),
            Rows::new("Y", &y, 10, 1).unwrap(),
            Some(Rows::new("prototypes", &dup, 2, 2).unwrap()),
        );
        assert!(matches!(err, Err(LssvrError::InvalidArgument { arg: "prototypes", .. })));
        assert!(FixedSizeParams { tol: f64::NAN, ..Default::default() }.validate().is_err());
        assert!(FixedSizeParams { prototypes: 0, ..Default::default() }.validate().is_err());
    }

    #[test]
    fn json_round_trip_and_refusals() {
        let m = fit(200, 25);
        let back = FixedSizeLssvr::from_json(&m.to_json()).unwrap();
        let z = [0.4, 1.1];
        assert_eq!(back.predict_one(&z).unwrap(), m.predict_one(&z).unwrap());
        for text in ["", "{}", "[1, 2]", &m.to_json().replace("\"version\":1", "\"version\":9")] {
            assert!(matches!(FixedSizeLssvr::from_json(text), Err(LssvrError::Format(_))));
        }
        let huge = m.to_json().replace("\"prototypes\":25", "\"prototypes\":18446744073709551615");
        assert!(FixedSizeLssvr::from_json(&huge).is_err());
    }
}
