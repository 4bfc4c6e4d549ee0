//! g(z) = Σᵢ αᵢ k(s(z), cᵢ) + b over scaled inputs s(z) = (z − shift) / scale:
//! evaluation, Jacobian and a global Lipschitz bound, shared by the batch and online models.

use serde::{Deserialize, Serialize};

use super::data::{check_finite, Rows};
use super::kernel::Kernel;
use super::simd::{self, Centers};
use crate::error::{LssvrError, Result};

/// Affine input map s(z) = (z − shift) / scale, scale > 0 per feature.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputScaling {
    pub shift: Vec<f64>,
    pub scale: Vec<f64>,
}

impl InputScaling {
    pub fn identity(dim: usize) -> Self {
        Self { shift: vec![0.0; dim], scale: vec![1.0; dim] }
    }

    /// One shift per scale, every scale finite and > 0 (what a loaded document must hold).
    pub(crate) fn is_consistent(&self) -> bool {
        self.shift.len() == self.scale.len() && self.scale.iter().all(|v| v.is_finite() && *v > 0.0)
    }

    /// Column means and standard deviations of `x`; a constant column keeps scale 1.
    pub fn standardizing(x: Rows<'_>) -> Self {
        let (n, d) = (x.nrows(), x.ncols());
        let mut mean = vec![0.0; d];
        for i in 0..n {
            for (m, v) in mean.iter_mut().zip(x.row(i)) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n as f64);
        let mut var = vec![0.0; d];
        for i in 0..n {
            for ((s, v), m) in var.iter_mut().zip(x.row(i)).zip(&mean) {
                *s += (v - m) * (v - m);
            }
        }
        let scale = var
            .iter()
            .zip(&mean)
            .map(|(s, m)| {
                let sd = (s / n as f64).sqrt();
                // A constant column (up to rounding) carries no information: leave it unscaled.
                if sd > 1e-12 * m.abs().max(1.0) {
                    sd
                } else {
                    1.0
                }
            })
            .collect();
        Self { shift: mean, scale }
    }

    #[inline]
    pub fn apply(&self, z: &[f64], out: &mut [f64]) {
        for k in 0..z.len() {
            out[k] = (z[k] - self.shift[k]) / self.scale[k];
        }
    }

    /// Scaled rows of `x`, feature-major (`d × n`: feature k of sample i at `k * n + i`).
    pub fn apply_rows_feature_major(&self, x: Rows<'_>) -> Vec<f64> {
        let (n, d) = (x.nrows(), x.ncols());
        let mut out = vec![0.0; n * d];
        for i in 0..n {
            for (k, v) in x.row(i).iter().enumerate() {
                out[k * n + i] = (v - self.shift[k]) / self.scale[k];
            }
        }
        out
    }

    pub(crate) fn min_scale(&self) -> f64 {
        self.scale.iter().copied().fold(f64::INFINITY, f64::min)
    }
}

/// A borrowed view of a fitted kernel expansion.
#[derive(Clone, Copy)]
pub struct Expansion<'a> {
    pub kernel: Kernel,
    pub scaling: &'a InputScaling,
    /// Scaled centers.
    pub centers: Centers<'a>,
    /// Dual coefficients, output-major `m × l`.
    pub alpha_t: &'a [f64],
    pub bias: &'a [f64],
}

impl<'a> Expansion<'a> {
    pub fn dim(&self) -> usize {
        self.scaling.scale.len()
    }
    pub fn n_outputs(&self) -> usize {
        self.bias.len()
    }
    pub fn n_centers(&self) -> usize {
        self.centers.len
    }

    fn check_point(&self, arg: &'static str, z: &[f64]) -> Result<()> {
        if z.len() != self.dim() {
            return Err(LssvrError::invalid(arg, format!("expected {} features, got {}", self.dim(), z.len())));
        }
        check_finite(arg, z, z.len())
    }

    /// Kernel values k(s(z), cᵢ) into `k` (length l); `zs` receives s(z).
    #[inline]
    fn kernel_row(&self, z: &[f64], zs: &mut [f64], k: &mut [f64]) {
        self.scaling.apply(z, zs);
        simd::sq_dists(zs, self.centers, k);
        simd::kernel_in_place(self.kernel, k);
    }

    /// g(z) into `out` (length m). No validation: the hot path.
    #[inline]
    fn eval_unchecked(&self, z: &[f64], zs: &mut [f64], k: &mut [f64], out: &mut [f64]) {
        self.kernel_row(z, zs, k);
        for ((o, b), a) in out.iter_mut().zip(self.bias).zip(self.alpha_t.chunks_exact(k.len().max(1))) {
            *o = b + simd::dot(a, k);
        }
    }

    /// g at one point (length m).
    pub fn predict_one(&self, z: &[f64]) -> Result<Vec<f64>> {
        let mut out = vec![0.0; self.n_outputs()];
        self.predict_into(z, &mut out)?;
        Ok(out)
    }

    /// g at one point into `out` (length m).
    pub fn predict_into(&self, z: &[f64], out: &mut [f64]) -> Result<()> {
        self.check_point("x", z)?;
        let mut zs = vec![0.0; self.dim()];
        let mut k = vec![0.0; self.n_centers()];
        self.eval_unchecked(z, &mut zs, &mut k, out);
        Ok(())
    }

    /// g at every row of `x`, row-major `n × m`.
    pub fn predict(&self, x: Rows<'_>) -> Result<Vec<f64>> {
        if x.ncols() != self.dim() {
            return Err(LssvrError::invalid("X", format!("expected {} features (columns), got {}", self.dim(), x.ncols())));
        }
        check_finite("X", x.as_slice(), x.ncols())?;
        let m = self.n_outputs();
        let mut out = vec![0.0; x.nrows() * m];
        let mut zs = vec![0.0; self.dim()];
        let mut k = vec![0.0; self.n_centers()];
        for (i, o) in out.chunks_mut(m.max(1)).enumerate() {
            self.eval_unchecked(x.row(i), &mut zs, &mut k, o);
        }
        Ok(out)
    }

    /// ∂g/∂z at one point, row-major `m × d` (chain rule through the input scaling).
    pub fn jacobian(&self, z: &[f64]) -> Result<Vec<f64>> {
        Ok(self.derivatives(z, None)?.0)
    }

    /// Σⱼ yⱼ ∇²gⱼ(z), row-major d × d: the curvature of yᵀg for a second-order model.
    pub fn weighted_hessian(&self, z: &[f64], y: &[f64]) -> Result<Vec<f64>> {
        let (_, h) = self.derivatives(z, Some(y))?;
        Ok(h.expect("weights were given"))
    }

    /// The Jacobian and, given weights y, Σⱼ yⱼ ∇²gⱼ at one point from one pass over the centres
    /// (what a second-order model needs per stage; as [`Self::jacobian`] and
    /// [`Self::weighted_hessian`]). In scaled coordinates a = s(z), with vᵢ = a − cᵢ,
    /// ∂gⱼ/∂aₖ = Σᵢ gᵢ αᵢⱼ vᵢₖ and ∇² yᵀg = Σᵢ wᵢ (oᵢ vᵢvᵢᵀ + sᵢ I), wᵢ = Σⱼ yⱼ αᵢⱼ
    /// (`simd::derivative_sums`); the scaling divides entry (a, b) by scaleₐ·scale_b.
    pub fn derivatives(&self, z: &[f64], y: Option<&[f64]>) -> Result<(Vec<f64>, Option<Vec<f64>>)> {
        self.check_point("x", z)?;
        if let Some(y) = y {
            self.check_weights(y)?;
        }
        let (d, m) = (self.dim(), self.n_outputs());
        let mut zs = vec![0.0; d];
        self.scaling.apply(z, &mut zs);
        let (mut jac, mut h) = (vec![0.0; m * d], vec![0.0; if y.is_some() { d * d } else { 0 }]);
        let diag = simd::derivative_sums(self.kernel, &zs, self.centers, self.alpha_t, y, &mut jac, &mut h);
        let scale = &self.scaling.scale;
        for row in jac.chunks_exact_mut(d.max(1)) {
            row.iter_mut().zip(scale).for_each(|(v, s)| *v /= s);
        }
        if y.is_none() {
            return Ok((jac, None));
        }
        for a in 0..d {
            h[a * d + a] += diag;
            for b in 0..=a {
                let val = h[a * d + b] / (scale[a] * scale[b]);
                h[a * d + b] = val;
                h[b * d + a] = val;
            }
        }
        Ok((jac, Some(h)))
    }

    fn check_weights(&self, y: &[f64]) -> Result<()> {
        let m = self.n_outputs();
        if y.len() != m {
            return Err(LssvrError::invalid("y", format!("expected {m} weights, one per output, got {}", y.len())));
        }
        Ok(())
    }

    /// An upper bound on ‖g(a) − g(b)‖₂ / ‖a − b‖₂ over all a ≠ b:
    /// |gⱼ(a) − gⱼ(b)| ≤ Σᵢ|αᵢⱼ| L_k ‖s(a) − s(b)‖ and ‖s(a) − s(b)‖ ≤ ‖a − b‖ / minₖ scaleₖ.
    pub fn lipschitz_bound(&self) -> f64 {
        let l = self.n_centers().max(1);
        let norm = self.alpha_t.chunks_exact(l).map(|a| a.iter().map(|v| v.abs()).sum::<f64>().powi(2)).sum::<f64>().sqrt();
        self.kernel.lipschitz() * norm / self.scaling.min_scale()
    }
}
