//! The dual solve shared by the batch and online models: Gram matrix, Cholesky factor of
//! H = K + I/c, the bias trick and closed-form leave-one-out residuals.
//!
//! Matrices are column-major slices with an explicit column stride so that the online model
//! can keep its factor inside a larger buffer.

use crate::parallel::process_pool;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::linalg::triangular_solve::{solve_lower_triangular_in_place, solve_upper_triangular_in_place};

use faer::{Mat, MatMut, MatRef, Par};

use super::kernel::Kernel;
use super::simd::{self, Centers};
use crate::error::{LssvrError, Result};

/// Factorisations smaller than this run single-threaded (threads cost more than they save).
const PAR_MIN_DIM: usize = 384;

/// Runs `f` with threads for an O(n³) step of size n (everything else is O(n²) or less and runs
/// faster on one thread than it gains from two), on the process's own pool (see
/// [`crate::parallel`]).
pub(crate) fn with_threads<R: Send>(n: usize, f: impl FnOnce(Par) -> R + Send) -> R {
    match (n >= PAR_MIN_DIM).then(process_pool).flatten() {
        Some(pool) => pool.install(|| f(Par::rayon(0))),
        None => f(Par::Seq),
    }
}

/// Length of the slice that holds an `n × n` column-major view with column stride `cs`.
fn view_len(n: usize, cs: usize) -> usize {
    if n == 0 {
        0
    } else {
        (n - 1) * cs + n
    }
}

pub(crate) fn view(buf: &[f64], n: usize, cs: usize) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice_with_stride(&buf[..view_len(n, cs)], n, n, cs)
}

pub(crate) fn view_mut(buf: &mut [f64], n: usize, cs: usize) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_with_stride_mut(&mut buf[..view_len(n, cs)], n, n, cs)
}

/// Writes the lower triangle of H = K + I/c for `centers` into `buf` (column stride `cs`).
pub(crate) fn fill_gram(kernel: Kernel, centers: Centers<'_>, c: f64, buf: &mut [f64], cs: usize) {
    let n = centers.len;
    // Sequential on purpose: faer's worker threads keep spinning after a parallel factor and
    // slow a rayon loop here down tenfold, while one thread already fills 2000² in ~10 ms.
    for j in 0..n {
        let col = &mut buf[j * cs + j..j * cs + n];
        let cj = centers.point(j);
        simd::sq_dists(&cj, centers.tail(j), col);
        simd::kernel_in_place(kernel, col);
        col[0] += 1.0 / c;
    }
}

/// Overwrites the lower triangle of H with its Cholesky factor L.
pub(crate) fn factor_in_place(h: MatMut<'_, f64>) -> Result<()> {
    let n = h.nrows();
    with_threads(n, |par| {
        let params = Default::default();
        let mut mem = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(n, par, params));
        llt::factor::cholesky_in_place(h, Default::default(), par, MemStack::new(&mut mem), params)
            .map(|_| ())
            .map_err(|e| LssvrError::Numerical(format!("Cholesky factor of K + I/c failed: {e}")))
    })
}

/// The dual solution for targets `y` (row-major `n × m`) given the factor L of H.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Dual {
    /// Row-major `n × m`.
    pub alpha: Vec<f64>,
    /// The same coefficients output-major (`m × n`), for the prediction loops.
    pub alpha_t: Vec<f64>,
    pub bias: Vec<f64>,
    /// η = H⁻¹ 1, kept for the leave-one-out residuals.
    pub eta: Vec<f64>,
}

impl Dual {
    /// Whether every prediction is finite: Σᵢ|αᵢⱼ| + |bⱼ| bounds output j, as the kernel is ≤ 1.
    pub(crate) fn predicts_finite(&self) -> bool {
        let m = self.bias.len();
        (0..m).all(|j| {
            let total: f64 = self.alpha.iter().skip(j).step_by(m.max(1)).map(|a| a.abs()).sum::<f64>() + self.bias[j].abs();
            total.is_finite()
        })
    }
}

pub(crate) fn solve_dual(l: MatRef<'_, f64>, y: &[f64], m: usize) -> Dual {
    let n = l.nrows();
    let mut rhs = Mat::<f64>::from_fn(n, m + 1, |i, j| if j == 0 { 1.0 } else { y[i * m + j - 1] });
    solve_lower_triangular_in_place(l, rhs.as_mut(), Par::Seq);
    finish_dual(l, rhs)
}

/// Completes the dual solve from the forward solutions Z = L⁻¹ [1 Y] (`n × (m+1)`, overwritten).
pub(crate) fn finish_dual(l: MatRef<'_, f64>, mut z: Mat<f64>) -> Dual {
    solve_upper_triangular_in_place(l.transpose(), z.as_mut(), Par::Seq);
    bias_trick(z)
}

/// α, b from the columns [η ν] = H⁻¹ [1 Y]: b = 1ᵀν / 1ᵀη, α = ν − η bᵀ.
pub(crate) fn bias_trick(z: Mat<f64>) -> Dual {
    let (n, m) = (z.nrows(), z.ncols() - 1);
    let eta: Vec<f64> = z.col_as_slice(0).to_vec();
    let s: f64 = eta.iter().sum();
    let bias: Vec<f64> = (0..m).map(|j| z.col_as_slice(j + 1).iter().sum::<f64>() / s).collect();
    let mut alpha_t = vec![0.0; n * m];
    for j in 0..m {
        for (i, v) in z.col_as_slice(j + 1).iter().enumerate() {
            alpha_t[j * n + i] = v - eta[i] * bias[j];
        }
    }
    Dual { alpha: transpose(&alpha_t, m, n), alpha_t, bias, eta }
}

/// Leave-one-out residuals yᵢ − ŷᵢ⁽⁻ⁱ⁾ = αᵢ / [M⁻¹]ᵢᵢ of the bordered system M
/// (Cawley & Talbot, 2004), with [M⁻¹]ᵢᵢ = [H⁻¹]ᵢᵢ − ηᵢ² / 1ᵀη.
pub(crate) fn loo_residuals(l: MatRef<'_, f64>, dual: &Dual) -> Result<Vec<f64>> {
    let n = l.nrows();
    if n < 2 {
        return Err(LssvrError::invalid("X", "leave-one-out needs at least 2 samples"));
    }
    let m = dual.bias.len();
    let mut linv = Mat::<f64>::identity(n, n);
    with_threads(n, |par| solve_lower_triangular_in_place(l, linv.as_mut(), par));
    let s: f64 = dual.eta.iter().sum();
    let mut out = vec![0.0; n * m];
    for i in 0..n {
        let hinv_ii: f64 = (i..n).map(|k| linv[(k, i)] * linv[(k, i)]).sum();
        let mii = hinv_ii - dual.eta[i] * dual.eta[i] / s;
        for j in 0..m {
            out[i * m + j] = dual.alpha[i * m + j] / mii;
        }
    }
    Ok(out)
}

/// Transposes a row-major `rows × cols` matrix.
pub(crate) fn transpose(v: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut out = vec![0.0; v.len()];
    for i in 0..rows {
        for j in 0..cols {
            out[j * rows + i] = v[i * cols + j];
        }
    }
    out
}
