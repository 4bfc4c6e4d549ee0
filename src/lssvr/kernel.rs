//! Radial kernels k(a, b) = φ(‖a − b‖) and the constants the bounds need.

use serde::{Deserialize, Serialize};

use super::data::check_positive;
use crate::error::{LssvrError, Result};

/// A radial basis function kernel.
///
/// * `Rbf`: Gaussian, k = exp(−γ‖a − b‖²).
/// * `Laplacian`: k = exp(−γ‖a − b‖), the paper's form exp(c₁‖a − b‖/c₂) with γ = −c₁/c₂ > 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "name", rename_all = "lowercase")]
pub enum Kernel {
    Rbf { gamma: f64 },
    Laplacian { gamma: f64 },
}

impl Kernel {
    /// Builds a kernel from its name (`"rbf"` or `"laplacian"`) and width γ > 0.
    pub fn new(name: &str, gamma: f64) -> Result<Self> {
        check_positive("gamma", gamma)?;
        match name {
            "rbf" | "gaussian" => Ok(Self::Rbf { gamma }),
            "laplacian" => Ok(Self::Laplacian { gamma }),
            other => Err(LssvrError::invalid("kernel", format!("unknown kernel {other:?}; expected \"rbf\" or \"laplacian\""))),
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            Self::Rbf { .. } => "rbf",
            Self::Laplacian { .. } => "laplacian",
        }
    }

    pub fn gamma(&self) -> f64 {
        match *self {
            Self::Rbf { gamma } | Self::Laplacian { gamma } => gamma,
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        check_positive("gamma", self.gamma())
    }

    /// k as a function of the squared distance.
    #[inline(always)]
    pub fn eval_sq(&self, sq: f64) -> f64 {
        match *self {
            Self::Rbf { gamma } => (-gamma * sq).exp(),
            Self::Laplacian { gamma } => (-gamma * sq.sqrt()).exp(),
        }
    }

    /// The scalar s with ∇_a k(a, b) = s · (a − b), given ‖a − b‖² and k.
    /// For the Laplacian kernel at a = b (where it has a kink) the zero subgradient is used.
    #[inline(always)]
    pub fn grad_coef(&self, sq: f64, k: f64) -> f64 {
        self.coefs_of(sq, k).0
    }

    /// The scalars (o, s) with ∇²_a k(a, b) = o · (a − b)(a − b)ᵀ + s · I, given ‖a − b‖² and k.
    #[inline(always)]
    pub fn hess_coefs(&self, sq: f64, k: f64) -> (f64, f64) {
        let (_, o, s) = self.coefs_of(sq, k);
        (o, s)
    }

    #[inline(always)]
    fn coefs_of(&self, sq: f64, k: f64) -> (f64, f64, f64) {
        match *self {
            Self::Rbf { gamma } => Self::coefs::<false>(gamma, sq, k),
            Self::Laplacian { gamma } => Self::coefs::<true>(gamma, sq, k),
        }
    }

    /// The derivative coefficients (gradient s, Hessian o and s) of the Gaussian kernel
    /// (`LAPLACIAN` false) or the Laplacian of width γ, given ‖a − b‖² and k, written branch-free
    /// so that loops over centres vectorise. Gaussian: ∇k = −2γk v, ∇²k = k (4γ² vvᵀ − 2γ I);
    /// Laplacian: ∇k = −(γk/r) v, ∇²k = k ((γ²/r² + γ/r³) vvᵀ − (γ/r) I), all 0 at r = 0.
    #[inline(always)]
    pub(crate) fn coefs<const LAPLACIAN: bool>(gamma: f64, sq: f64, k: f64) -> (f64, f64, f64) {
        if LAPLACIAN {
            let r = sq.sqrt();
            let inv_r = if sq > 0.0 { 1.0 / r } else { 0.0 };
            let grad = -gamma * k * inv_r;
            (grad, k * gamma * inv_r * inv_r * (gamma + inv_r), grad)
        } else {
            let grad = -2.0 * gamma * k;
            (grad, 4.0 * gamma * gamma * k, grad)
        }
    }

    /// Global Lipschitz constant of a ↦ k(a, b): max_r |φ'(r)|.
    /// Gaussian: max 2γ r e^{−γr²} = √(2γ/e) at r = 1/√(2γ); Laplacian: γ at r = 0.
    pub fn lipschitz(&self) -> f64 {
        match *self {
            Self::Rbf { gamma } => (2.0 * gamma / std::f64::consts::E).sqrt(),
            Self::Laplacian { gamma } => gamma,
        }
    }
}
