//! Constants of the analysis, as functions of the Lipschitz constants and the costs.

use super::{check_horizon, check_lipschitz, check_nonnegative, Result};
use crate::error::BoundsError;

/// The error-growth factor (Lʲ − 1)/(L − 1) = Σᵢ₌₀^{j−1} Lⁱ: j at L = 1, and near L = 1 through
/// ln_1p and exp_m1 so that nothing is lost to cancellation.
pub fn growth(l: f64, j: usize) -> f64 {
    if j == 0 {
        return 0.0;
    }
    let d = l - 1.0;
    if d == 0.0 {
        return j as f64;
    }
    // (L^j − 1)/(L − 1) in closed form, accurate near L = 1 (no O(j) loop: j may be huge).
    (j as f64 * d.ln_1p()).exp_m1() / d
}

/// [`growth`] for user input: L finite and ≥ 0, and a finite result (else L^j overflowed).
pub fn checked_growth(l: f64, j: usize) -> Result<f64> {
    check_nonnegative("l", l)?;
    finite_or("l", growth(l, j), j)
}

/// `v`, or an error naming `arg` when L^j overflowed.
fn finite_or(arg: &'static str, v: f64, j: usize) -> Result<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(BoundsError::invalid(arg, format!("L^{j} overflows: the bound is not finite (use a smaller horizon or constant)")))
    }
}

/// L_Z_j = L_V L_f̂^{N−1−j} + L_c (L_f̂^{N−1−j} − 1)/(L_f̂ − 1) of (17), for j = 0 … N−1.
pub fn lz(lfhat: f64, lv: f64, lc: f64, horizon: usize) -> Result<Vec<f64>> {
    check_lipschitz("lfhat", lfhat)?;
    check_nonnegative("lv", lv)?;
    check_nonnegative("lc", lc)?;
    check_horizon(horizon)?;
    (0..horizon)
        .map(|j| {
            let p = horizon - 1 - j;
            finite_or("lfhat", lv * lfhat.powf(p as f64) + lc * growth(lfhat, p), p)
        })
        .collect()
}

/// Radii of the balls B_j(ε) of (12): rⱼ = ε (L_f̂ʲ − 1)/(L_f̂ − 1), j = 0 … N. By Lemma 1,
/// rⱼ bounds the error of the j-step prediction x̂(k+j|k).
pub fn tightening_radii(lfhat: f64, eps: f64, horizon: usize) -> Result<Vec<f64>> {
    check_lipschitz("lfhat", lfhat)?;
    check_nonnegative("eps", eps)?;
    check_horizon(horizon)?;
    (0..=horizon).map(|j| finite_or("lfhat", eps * growth(lfhat, j), j)).collect()
}

/// Checks a box given by its bounds (lower ≤ upper, no NaN; ±∞ allowed).
pub fn check_box(lo_arg: &'static str, lo: &[f64], hi_arg: &'static str, hi: &[f64]) -> Result<()> {
    if lo.len() != hi.len() {
        return Err(BoundsError::invalid(hi_arg, format!("has {} entries but {lo_arg} has {}", hi.len(), lo.len())));
    }
    if lo.is_empty() {
        return Err(BoundsError::invalid(lo_arg, "is empty"));
    }
    for (i, (a, b)) in lo.iter().zip(hi).enumerate() {
        if a.is_nan() || b.is_nan() {
            return Err(BoundsError::invalid(if a.is_nan() { lo_arg } else { hi_arg }, format!("entry {i} is NaN")));
        }
        if a > b {
            return Err(BoundsError::invalid(lo_arg, format!("entry {i} is {a}, above {hi_arg}[{i}] = {b}")));
        }
    }
    Ok(())
}

/// X ∼ B(r) for a box X and a Euclidean ball of radius r: the box shrunk by r on every side.
/// An empty result is an error naming the prediction step `j`.
pub fn tighten_box(lo: &[f64], hi: &[f64], radius: f64, j: usize) -> Result<(Vec<f64>, Vec<f64>)> {
    check_box("x_min", lo, "x_max", hi)?;
    check_nonnegative("radius", radius)?;
    let (nlo, nhi): (Vec<f64>, Vec<f64>) = lo.iter().zip(hi).map(|(a, b)| (a + radius, b - radius)).unzip();
    if let Some(i) = nlo.iter().zip(&nhi).position(|(a, b)| a > b) {
        return Err(BoundsError::invalid(
            "j",
            format!(
                "the tightened set X_{j} is empty: radius {radius:.6} exceeds the half-width {:.6} of dimension {i}",
                (hi[i] - lo[i]) / 2.0
            ),
        ));
    }
    Ok((nlo, nhi))
}

/// Lemma 3 (14): the FHOCP stays feasible if ε ≤ (α_Φ − α_v) / (L_V L_f̂^{N−1}).
pub fn feasibility_eps_bound(alpha_phi: f64, alpha_v: f64, lv: f64, lfhat: f64, horizon: usize) -> Result<f64> {
    check_lipschitz("lfhat", lfhat)?;
    check_lipschitz("lv", lv)?;
    check_horizon(horizon)?;
    check_nonnegative("alpha_v", alpha_v)?;
    if !(alpha_phi.is_finite() && alpha_phi > alpha_v) {
        return Err(BoundsError::invalid("alpha_phi", format!("must be finite and > alpha_v = {alpha_v}, got {alpha_phi}")));
    }
    let denominator = finite_or("lfhat", lv * lfhat.powf(horizon as f64 - 1.0), horizon - 1)?;
    Ok((alpha_phi - alpha_v) / denominator)
}

/// Theorem 1 (15): ΔJ₀ ≤ L_Z₀ e(k|k−1) − α‖x_{k−1}‖^w.
pub fn cost_decrease_bound_0(lz0: f64, e: f64, alpha: f64, w: f64, x_prev_norm: f64) -> Result<f64> {
    check_nonnegative("lz0", lz0)?;
    check_nonnegative("e", e)?;
    check_nonnegative("x_prev_norm", x_prev_norm)?;
    check_alpha_w(alpha, w)?;
    Ok(lz0 * e - alpha * x_prev_norm.powf(w))
}

/// Theorem 1 (16): ΔJⱼ ≤ L_Zⱼ (L_f̂ʲ − 1)/(L_f̂ − 1) ε − α Σᵢ₌₀ʲ ‖x_{k+j−i}‖^w, given the
/// state norms ‖x_k‖ … ‖x_{k+j}‖ (j + 1 of them).
pub fn cost_decrease_bound_j(lzj: f64, lfhat: f64, eps: f64, alpha: f64, w: f64, norms: &[f64]) -> Result<f64> {
    check_nonnegative("lzj", lzj)?;
    check_lipschitz("lfhat", lfhat)?;
    check_nonnegative("eps", eps)?;
    check_alpha_w(alpha, w)?;
    if norms.is_empty() {
        return Err(BoundsError::invalid("norms", "needs the j + 1 state norms ‖x_k‖ … ‖x_{k+j}‖"));
    }
    for &v in norms {
        check_nonnegative("norms", v)?;
    }
    let j = norms.len() - 1;
    Ok(lzj * growth(lfhat, j) * eps - alpha * norms.iter().map(|v| v.powf(w)).sum::<f64>())
}

pub(crate) fn check_alpha_w(alpha: f64, w: f64) -> Result<()> {
    if !(alpha.is_finite() && alpha > 0.0) {
        return Err(BoundsError::invalid("alpha", format!("must be finite and > 0, got {alpha}")));
    }
    if !(w.is_finite() && w >= 1.0) {
        return Err(BoundsError::invalid("w", format!("must be finite and >= 1, got {w}")));
    }
    Ok(())
}

/// Lipschitz constant of V(x) = ‖x − r‖²_P over a box: max ‖2P(x − r)‖ over the box, which a
/// convex function attains at a vertex. `p` is row-major n × n (symmetric).
pub fn quadratic_lipschitz(p: &[f64], lo: &[f64], hi: &[f64], r: &[f64]) -> Result<f64> {
    check_box("x_min", lo, "x_max", hi)?;
    let n = lo.len();
    if p.len() != n * n {
        return Err(BoundsError::invalid("P", format!("expected {n}×{n} = {} entries, got {}", n * n, p.len())));
    }
    if r.len() != n {
        return Err(BoundsError::invalid("reference", format!("expected {n} entries, got {}", r.len())));
    }
    if p.iter().chain(r).any(|v| !v.is_finite()) {
        return Err(BoundsError::invalid("P", "P and the reference must be finite"));
    }
    if let Some(i) = lo.iter().chain(hi).position(|v| !v.is_finite()) {
        return Err(BoundsError::invalid(
            if i < n { "x_min" } else { "x_max" },
            format!("entry {} is infinite: the Lipschitz constant of a quadratic cost needs a bounded box", i % n),
        ));
    }
    if n > 24 {
        return Err(BoundsError::invalid("x_min", "more than 24 dimensions: too many vertices to enumerate"));
    }
    let mut best = 0.0f64;
    let mut e = vec![0.0; n];
    for mask in 0u64..(1u64 << n) {
        for i in 0..n {
            e[i] = if mask >> i & 1 == 1 { hi[i] } else { lo[i] } - r[i];
        }
        let norm2: f64 = (0..n)
            .map(|i| {
                let v: f64 = (0..n).map(|k| p[i * n + k] * e[k]).sum();
                v * v
            })
            .sum();
        best = best.max(2.0 * norm2.sqrt());
    }
    Ok(best)
}
