//! The batch model: fit once on (X, Y), predict, differentiate, leave-one-out, persist.

use serde::{Deserialize, Serialize};

use super::data::{check_finite, check_positive, check_saved_header, Rows};
use super::dual::{self, Dual};
use super::expansion::{Expansion, InputScaling};
use super::kernel::Kernel;
use super::simd::Centers;
use crate::error::{LssvrError, Result};

/// Hyper-parameters of a batch LSSVR.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LssvrParams {
    pub kernel: Kernel,
    /// Weight of the squared errors (the paper's c); larger fits the data more closely.
    pub c: f64,
    /// Standardise each input feature to zero mean and unit variance before the kernel.
    pub standardize: bool,
}

impl Default for LssvrParams {
    fn default() -> Self {
        Self { kernel: Kernel::Rbf { gamma: 0.5 }, c: 1e3, standardize: true }
    }
}

impl LssvrParams {
    pub fn new(kernel: Kernel, c: f64, standardize: bool) -> Result<Self> {
        let p = Self { kernel, c, standardize };
        p.validate()?;
        Ok(p)
    }

    pub fn validate(&self) -> Result<()> {
        self.kernel.validate()?;
        check_positive("c", self.c)
    }
}

/// Checks (X, Y) for a fit: non-empty, matching rows, finite.
pub(crate) fn check_training_data(x: Rows<'_>, y: Rows<'_>) -> Result<()> {
    if x.nrows() == 0 {
        return Err(LssvrError::invalid("X", "is empty: at least one sample is needed"));
    }
    if x.ncols() == 0 {
        return Err(LssvrError::invalid("X", "has no features (0 columns)"));
    }
    if y.ncols() == 0 {
        return Err(LssvrError::invalid("Y", "has no outputs (0 columns)"));
    }
    if y.nrows() != x.nrows() {
        return Err(LssvrError::invalid("Y", format!("has {} rows but X has {}: one target row per sample", y.nrows(), x.nrows())));
    }
    check_finite("X", x.as_slice(), x.ncols())?;
    check_finite("Y", y.as_slice(), y.ncols())
}

/// A fitted least-squares SVR with one shared Cholesky factor for all outputs.
#[derive(Clone, Debug)]
pub struct Lssvr {
    params: LssvrParams,
    scaling: InputScaling,
    n_outputs: usize,
    /// Scaled inputs, feature-major `d × l`.
    centers: Vec<f64>,
    /// Targets as given, row-major `l × m`.
    targets: Vec<f64>,
    /// Cholesky factor of K + I/c (lower triangle, column-major `l × l`).
    factor: Vec<f64>,
    dual: Dual,
}

impl Lssvr {
    /// Fits the model: X is `l × d` (one sample per row), Y is `l × m`.
    pub fn fit(params: LssvrParams, x: Rows<'_>, y: Rows<'_>) -> Result<Self> {
        params.validate()?;
        check_training_data(x, y)?;
        let scaling = if params.standardize { InputScaling::standardizing(x) } else { InputScaling::identity(x.ncols()) };
        if scaling.scale.iter().chain(&scaling.shift).any(|v| !v.is_finite()) {
            return Err(LssvrError::invalid("X", "values are too large to standardise (their variance overflows); rescale X"));
        }
        let centers = scaling.apply_rows_feature_major(x);
        let model = Self::from_parts(params, scaling, centers, y.as_slice().to_vec(), y.ncols())?;
        model.check_predictions_finite("Y", "values are too large for the fit (α or b overflows); rescale Y")?;
        Ok(model)
    }

    /// An error unless every prediction is finite: Σ|αᵢ| + |b| bounds |g| (k ≤ 1).
    fn check_predictions_finite(&self, arg: &'static str, why: &str) -> Result<()> {
        if self.dual.predicts_finite() {
            Ok(())
        } else {
            Err(LssvrError::invalid(arg, why))
        }
    }

    fn from_parts(params: LssvrParams, scaling: InputScaling, centers: Vec<f64>, targets: Vec<f64>, n_outputs: usize) -> Result<Self> {
        let (d, n) = (scaling.scale.len(), targets.len() / n_outputs);
        let size =
            n.checked_mul(n).ok_or_else(|| LssvrError::OutOfMemory(format!("X: {n} samples need an {n}×{n} kernel matrix, too large")))?;
        let mut factor = super::data::zeros(size, &format!("X: {n} samples need an {n}×{n} kernel matrix, which"))?;
        let view = Centers { data: &centers, stride: n, start: 0, len: n, dim: d };
        dual::fill_gram(params.kernel, view, params.c, &mut factor, n);
        dual::factor_in_place(dual::view_mut(&mut factor, n, n))?;
        let dual = dual::solve_dual(dual::view(&factor, n, n), &targets, n_outputs);
        Ok(Self { params, scaling, n_outputs, centers, targets, factor, dual })
    }

    fn centers(&self) -> Centers<'_> {
        let n = self.n_samples();
        Centers { data: &self.centers, stride: n, start: 0, len: n, dim: self.n_features() }
    }

    pub fn expansion(&self) -> Expansion<'_> {
        Expansion {
            kernel: self.params.kernel,
            scaling: &self.scaling,
            centers: self.centers(),
            alpha_t: &self.dual.alpha_t,
            bias: &self.dual.bias,
        }
    }

    pub fn params(&self) -> &LssvrParams {
        &self.params
    }
    pub fn scaling(&self) -> &InputScaling {
        &self.scaling
    }
    pub fn n_samples(&self) -> usize {
        self.targets.len() / self.n_outputs
    }
    pub fn n_features(&self) -> usize {
        self.scaling.scale.len()
    }
    pub fn n_outputs(&self) -> usize {
        self.n_outputs
    }
    /// Dual coefficients, row-major `l × m`.
    pub fn alpha(&self) -> &[f64] {
        &self.dual.alpha
    }
    pub fn bias(&self) -> &[f64] {
        &self.dual.bias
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
    /// Σⱼ yⱼ ∇²gⱼ(z), row-major d × d.
    pub fn weighted_hessian(&self, z: &[f64], y: &[f64]) -> Result<Vec<f64>> {
        self.expansion().weighted_hessian(z, y)
    }
    pub fn lipschitz_bound(&self) -> f64 {
        self.expansion().lipschitz_bound()
    }

    /// Closed-form leave-one-out residuals, row-major `l × m`.
    pub fn loo_residuals(&self) -> Result<Vec<f64>> {
        let n = self.n_samples();
        dual::loo_residuals(dual::view(&self.factor, n, n), &self.dual)
    }

    /// A portable JSON document; every float round-trips exactly.
    pub fn to_json(&self) -> String {
        let saved = SavedLssvr {
            format: FORMAT.into(),
            version: VERSION,
            params: self.params,
            scaling: self.scaling.clone(),
            n_outputs: self.n_outputs,
            centers: dual::transpose(&self.centers, self.n_features(), self.n_samples()),
            targets: self.targets.clone(),
            alpha: self.dual.alpha.clone(),
            bias: self.dual.bias.clone(),
        };
        serde_json::to_string(&saved).expect("serialising plain numbers cannot fail")
    }

    /// Reads a document written by [`Lssvr::to_json`], restoring α and b exactly.
    pub fn from_json(text: &str) -> Result<Self> {
        let s: SavedLssvr = serde_json::from_str(text).map_err(|e| LssvrError::Format(format!("unreadable ({e})")))?;
        check_saved_header(&s.format, s.version, (FORMAT, VERSION), s.params.validate())?;
        let d = s.scaling.scale.len();
        let m = s.n_outputs;
        let n = s.targets.len() / m.max(1);
        let consistent = d > 0
            && m > 0
            && n > 0
            && s.scaling.is_consistent()
            && s.targets.len() == n * m
            && s.centers.len() == n * d
            && s.alpha.len() == n * m
            && s.bias.len() == m;
        if !consistent {
            return Err(LssvrError::Format("array sizes do not agree with each other".into()));
        }
        let centers = dual::transpose(&s.centers, n, d);
        let mut model = Self::from_parts(s.params, s.scaling, centers, s.targets, m)?;
        model.dual.alpha_t = dual::transpose(&s.alpha, n, m);
        model.dual.alpha = s.alpha;
        model.dual.bias = s.bias;
        model
            .check_predictions_finite("alpha", "")
            .map_err(|_| LssvrError::Format("α and b are so large that predictions overflow".into()))?;
        Ok(model)
    }
}

const FORMAT: &str = "etmpc.lssvr";
const VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct SavedLssvr {
    format: String,
    version: u32,
    params: LssvrParams,
    scaling: InputScaling,
    n_outputs: usize,
    /// Scaled inputs, row-major `l × d`.
    centers: Vec<f64>,
    targets: Vec<f64>,
    alpha: Vec<f64>,
    bias: Vec<f64>,
}
