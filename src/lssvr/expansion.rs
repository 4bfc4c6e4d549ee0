//! g(z) = Σᵢ αᵢ k(s(z), cᵢ) + b over scaled inputs s(z) = (z − shift) / scale:
//! evaluation, Jacobian and a global Lipschitz bound, shared by the batch and online models.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::data::{check_finite, Rows};
use super::kernel::{sq_dist, Kernel};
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

    pub fn apply_rows(&self, x: Rows<'_>) -> Vec<f64> {
        let d = x.ncols();
        let mut out = vec![0.0; x.as_slice().len()];
        for i in 0..x.nrows() {
            self.apply(x.row(i), &mut out[i * d..(i + 1) * d]);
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
    /// Scaled centers, row-major `l × d`.
    pub centers: &'a [f64],
    /// Dual coefficients, row-major `l × m`.
    pub alpha: &'a [f64],
    pub bias: &'a [f64],
}

/// Below this many points a prediction runs on one thread.
const PAR_PREDICT_MIN_POINTS: usize = 64;

impl<'a> Expansion<'a> {
    pub fn dim(&self) -> usize {
        self.scaling.scale.len()
    }
    pub fn n_outputs(&self) -> usize {
        self.bias.len()
    }
    pub fn n_centers(&self) -> usize {
        self.centers.len() / self.dim().max(1)
    }

    fn check_point(&self, arg: &'static str, z: &[f64]) -> Result<()> {
        if z.len() != self.dim() {
            return Err(LssvrError::invalid(
                arg,
                format!("expected {} features, got {}", self.dim(), z.len()),
            ));
        }
        check_finite(arg, z, z.len())
    }

    /// g(z) into `out` (length m); `scratch` has length d. No validation: the hot path.
    #[inline]
    fn eval_unchecked(&self, z: &[f64], scratch: &mut [f64], out: &mut [f64]) {
        let (d, m) = (self.dim(), self.n_outputs());
        self.scaling.apply(z, scratch);
        out.copy_from_slice(self.bias);
        for (c, a) in self.centers.chunks_exact(d).zip(self.alpha.chunks_exact(m)) {
            let k = self.kernel.eval_sq(sq_dist(scratch, c));
            for (o, ai) in out.iter_mut().zip(a) {
                *o += ai * k;
            }
        }
    }

    /// g at one point (length m).
    pub fn predict_one(&self, z: &[f64]) -> Result<Vec<f64>> {
        self.check_point("x", z)?;
        let mut scratch = vec![0.0; self.dim()];
        let mut out = vec![0.0; self.n_outputs()];
        self.eval_unchecked(z, &mut scratch, &mut out);
        Ok(out)
    }

    /// g at every row of `x`, row-major `n × m`.
    pub fn predict(&self, x: Rows<'_>) -> Result<Vec<f64>> {
        if x.ncols() != self.dim() {
            return Err(LssvrError::invalid(
                "X",
                format!("expected {} features (columns), got {}", self.dim(), x.ncols()),
            ));
        }
        check_finite("X", x.as_slice(), x.ncols())?;
        let (d, m) = (self.dim(), self.n_outputs());
        let mut out = vec![0.0; x.nrows() * m];
        let work = |(i, o): (usize, &mut [f64]), scratch: &mut Vec<f64>| {
            self.eval_unchecked(x.row(i), scratch, o);
        };
        if x.nrows() >= PAR_PREDICT_MIN_POINTS && m > 0 {
            out.par_chunks_mut(m).enumerate().for_each_init(|| vec![0.0; d], |s, io| work(io, s));
        } else if m > 0 {
            let mut s = vec![0.0; d];
            out.chunks_mut(m).enumerate().for_each(|io| work(io, &mut s));
        }
        Ok(out)
    }

    /// ∂g/∂z at one point, row-major `m × d` (chain rule through the input scaling).
    pub fn jacobian(&self, z: &[f64]) -> Result<Vec<f64>> {
        self.check_point("x", z)?;
        let (d, m) = (self.dim(), self.n_outputs());
        let mut zs = vec![0.0; d];
        self.scaling.apply(z, &mut zs);
        let mut jac = vec![0.0; m * d];
        for (c, a) in self.centers.chunks_exact(d).zip(self.alpha.chunks_exact(m)) {
            let sq = sq_dist(&zs, c);
            let s = self.kernel.grad_coef(sq, self.kernel.eval_sq(sq));
            for (j, aj) in a.iter().enumerate() {
                let w = aj * s;
                for k in 0..d {
                    jac[j * d + k] += w * (zs[k] - c[k]);
                }
            }
        }
        for j in 0..m {
            for k in 0..d {
                jac[j * d + k] /= self.scaling.scale[k];
            }
        }
        Ok(jac)
    }

    /// An upper bound on ‖g(a) − g(b)‖₂ / ‖a − b‖₂ over all a ≠ b:
    /// |gⱼ(a) − gⱼ(b)| ≤ Σᵢ|αᵢⱼ| L_k ‖s(a) − s(b)‖ and ‖s(a) − s(b)‖ ≤ ‖a − b‖ / minₖ scaleₖ.
    pub fn lipschitz_bound(&self) -> f64 {
        let m = self.n_outputs();
        let mut abs_sums = vec![0.0; m];
        for a in self.alpha.chunks_exact(m.max(1)) {
            for (s, v) in abs_sums.iter_mut().zip(a) {
                *s += v.abs();
            }
        }
        let norm = abs_sums.iter().map(|s| s * s).sum::<f64>().sqrt();
        self.kernel.lipschitz() * norm / self.scaling.min_scale()
    }
}
