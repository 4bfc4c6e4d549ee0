//! What the backward Riccati sweeps of [`convexify`](super::convexify) and
//! [`newton`](super::newton) share: a stage's Hessian over (x_k, u_k) with the cost-to-go of
//! step k+1 folded in, the Cholesky factor of its u–u block, and the symmetrisation of the
//! next cost-to-go.

use super::problem::MpcProblem;

/// Entry (r, c) of a stage's cost Hessian blockdiag(2Q, 2R) over (x_k, u_k), k < N.
pub(crate) fn stage_cost_hessian(pb: &MpcProblem, r: usize, c: usize) -> f64 {
    let (nx, nu) = (pb.nx, pb.nu);
    match (r < nx, c < nx) {
        (true, true) => 2.0 * pb.q[r * nx + c],
        (false, false) => 2.0 * pb.r[(r - nx) * nu + c - nx],
        _ => 0.0,
    }
}

/// One stage of a backward sweep, with its buffers kept between stages: `ab` = [A_k B_k]
/// (nx × d, d = nx + nu) and G = blockdiag(2Q, 2R) + ½(C + Cᵀ) + [A B]ᵀ V [A B] (d × d), C the
/// Lagrangian's curvature over (x_k, u_k) and V the cost-to-go Hessian of step k+1 (all
/// row-major).
pub(crate) struct StageHessian {
    nx: usize,
    nu: usize,
    pub ab: Vec<f64>,
    pub g: Vec<f64>,
    /// V [A B], nx × d.
    vab: Vec<f64>,
}

impl StageHessian {
    pub fn new(nx: usize, nu: usize) -> Self {
        let d = nx + nu;
        Self { nx, nu, ab: vec![0.0; nx * d], g: vec![0.0; d * d], vab: vec![0.0; nx * d] }
    }

    /// Fills `ab` and `g` for the stage with Jacobians `a` (nx × nx), `b` (nx × nu), curvature
    /// `curvature` (d × d; None: Gauss–Newton) and cost-to-go Hessian `v` (nx × nx).
    pub fn assemble(&mut self, pb: &MpcProblem, a: &[f64], b: &[f64], curvature: Option<&[f64]>, v: &[f64]) {
        let (nx, nu) = (self.nx, self.nu);
        let d = nx + nu;
        let (ab, vab, g) = (&mut self.ab, &mut self.vab, &mut self.g);
        for r in 0..nx {
            ab[r * d..r * d + nx].copy_from_slice(&a[r * nx..(r + 1) * nx]);
            ab[r * d + nx..(r + 1) * d].copy_from_slice(&b[r * nu..(r + 1) * nu]);
        }
        for s in 0..nx {
            for c in 0..d {
                vab[s * d + c] = (0..nx).map(|t| v[s * nx + t] * ab[t * d + c]).sum();
            }
        }
        for r in 0..d {
            for c in 0..d {
                let curv = curvature.map_or(0.0, |h| 0.5 * (h[r * d + c] + h[c * d + r]));
                let shift: f64 = (0..nx).map(|s| ab[s * d + r] * vab[s * d + c]).sum();
                g[r * d + c] = stage_cost_hessian(pb, r, c) + curv + shift;
            }
        }
    }

    /// Entry (r, c) of G's u–u block.
    pub fn uu(&self, r: usize, c: usize) -> f64 {
        let d = self.nx + self.nu;
        self.g[(self.nx + r) * d + self.nx + c]
    }

    /// The scale of the definiteness floors: the largest |diagonal entry| of G's u–u block, at
    /// least 1.
    pub fn uu_scale(&self) -> f64 {
        (0..self.nu).map(|t| self.uu(t, t).abs()).fold(1.0f64, f64::max)
    }
}

/// Makes the n × n row-major `m` exactly symmetric (the mean of it and its transpose), so that
/// rounding in a cost-to-go does not grow along the sweep.
pub(crate) fn symmetrize(m: &mut [f64], n: usize) {
    for r in 0..n {
        for c in 0..r {
            let mean = 0.5 * (m[r * n + c] + m[c * n + r]);
            m[r * n + c] = mean;
            m[c * n + r] = mean;
        }
    }
}

/// In-place Cholesky factor (lower, row-major, n × n) of a symmetric matrix; false when a pivot
/// is not above `floor` (the matrix is not safely positive definite).
/// Not faer's LLT: its kernel (FMAs, reciprocal scaling) changes the last bits of most of these factors, and so the plans.
pub(crate) fn cholesky(m: &mut [f64], n: usize, floor: f64) -> bool {
    for j in 0..n {
        let mut djj = m[j * n + j];
        for k in 0..j {
            djj -= m[j * n + k] * m[j * n + k];
        }
        if djj.is_nan() || djj <= floor {
            return false;
        }
        let ljj = djj.sqrt();
        m[j * n + j] = ljj;
        for i in j + 1..n {
            let mut v = m[i * n + j];
            for k in 0..j {
                v -= m[i * n + k] * m[j * n + k];
            }
            m[i * n + j] = v / ljj;
        }
    }
    true
}

/// Solves L Lᵀ x = rhs in place for a factor from [`cholesky`].
pub(crate) fn cholesky_solve(l: &[f64], n: usize, rhs: &mut [f64]) {
    for i in 0..n {
        let mut v = rhs[i];
        for k in 0..i {
            v -= l[i * n + k] * rhs[k];
        }
        rhs[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = rhs[i];
        for k in i + 1..n {
            v -= l[k * n + i] * rhs[k];
        }
        rhs[i] = v / l[i * n + i];
    }
}
