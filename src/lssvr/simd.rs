//! The O(l) and O(l²) inner loops, compiled for several instruction sets and picked at run
//! time (`multiversion`), so a generic wheel still uses AVX2/AVX-512 where the CPU has them.

use multiversion::multiversion;
use multiversion::target::selected_target;

use super::kernel::Kernel;

/// Feature-major ("structure of arrays") centers: feature k of center i is
/// `data[k * stride + start + i]`, so distance loops run over contiguous memory.
#[derive(Clone, Copy, Debug)]
pub struct Centers<'a> {
    pub data: &'a [f64],
    pub stride: usize,
    pub start: usize,
    pub len: usize,
    pub dim: usize,
}

impl<'a> Centers<'a> {
    #[inline]
    pub fn feature(&self, k: usize) -> &'a [f64] {
        let s = k * self.stride + self.start;
        &self.data[s..s + self.len]
    }

    /// The centers `from..len` as a view of their own.
    pub fn tail(&self, from: usize) -> Self {
        Self { start: self.start + from, len: self.len - from, ..*self }
    }

    pub fn point(&self, i: usize) -> Vec<f64> {
        (0..self.dim).map(|k| self.data[k * self.stride + self.start + i]).collect()
    }
}

/// out[i] = ‖z − cᵢ‖² for every center.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma+avx", "x86_64+avx2+fma+avx", "aarch64+neon"))]
pub fn sq_dists<'a>(z: &[f64], centers: Centers<'a>, out: &mut [f64]) {
    let out = &mut out[..centers.len];
    out.fill(0.0);
    for (k, zk) in z.iter().enumerate() {
        for (o, c) in out.iter_mut().zip(centers.feature(k)) {
            let t = zk - c;
            *o += t * t;
        }
    }
}

/// Replaces squared distances by kernel values.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma+avx", "x86_64+avx2+fma+avx", "aarch64+neon"))]
pub fn kernel_in_place(kernel: Kernel, buf: &mut [f64]) {
    if selected_target!().supports_feature_str("fma") {
        kernel_loop::<true>(kernel, buf)
    } else {
        kernel_loop::<false>(kernel, buf)
    }
}

#[inline(always)]
fn kernel_loop<const FMA: bool>(kernel: Kernel, buf: &mut [f64]) {
    match kernel {
        Kernel::Rbf { gamma } => buf.iter_mut().for_each(|v| *v = exp_nonpositive::<FMA>(-gamma * *v)),
        Kernel::Laplacian { gamma } => buf.iter_mut().for_each(|v| *v = exp_nonpositive::<FMA>(-gamma * v.sqrt())),
    }
}

/// Centres per block of [`derivative_sums`]: the block's rows (d differences, m coefficients
/// and five scratch rows) stay in L1 for the d(d + 1)/2 + m·d dot products over them.
const BLOCK: usize = 64;

/// The sums behind an expansion's Jacobian and weighted Hessian at one scaled point `zs`, with
/// vᵢ = zs − cᵢ, kᵢ = k(zs, cᵢ) and gᵢ, (oᵢ, sᵢ) the kernel's [`Kernel::grad_coef`] and
/// [`Kernel::hess_coefs`]: `jac[j·d + a] = Σᵢ gᵢ αⱼᵢ vᵢₐ` (`alpha_t` output-major m × l) and,
/// given weights y (m) with wᵢ = Σⱼ yⱼ αⱼᵢ, `hess[a·d + b] = Σᵢ wᵢ oᵢ vᵢₐ vᵢ_b` for b ≤ a, returning
/// Σᵢ wᵢ sᵢ (0 without weights). One pass over the centres in blocks of [`BLOCK`], so that every
/// loop runs in this target's vector width; a centre whose kᵢ underflowed to 0 adds nothing,
/// even where its difference overflowed (0·∞ would be NaN).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma+avx", "x86_64+avx2+fma+avx", "aarch64+neon"))]
pub fn derivative_sums<'a>(
    kernel: Kernel,
    zs: &[f64],
    centers: Centers<'a>,
    alpha_t: &[f64],
    y: Option<&[f64]>,
    jac: &mut [f64],
    hess: &mut [f64],
) -> f64 {
    let fma = selected_target!().supports_feature_str("fma");
    match (kernel, fma) {
        (Kernel::Rbf { .. }, true) => derivative_blocks::<true, false>(kernel, zs, centers, alpha_t, y, jac, hess),
        (Kernel::Rbf { .. }, false) => derivative_blocks::<false, false>(kernel, zs, centers, alpha_t, y, jac, hess),
        (Kernel::Laplacian { .. }, true) => derivative_blocks::<true, true>(kernel, zs, centers, alpha_t, y, jac, hess),
        (Kernel::Laplacian { .. }, false) => derivative_blocks::<false, true>(kernel, zs, centers, alpha_t, y, jac, hess),
    }
}

/// Outputs up to which [`derivative_sums`] skips those without weight on a block (on the stack;
/// wider models sum every output).
const MAX_SKIPPED_OUTPUTS: usize = 16;

/// Eight partial sums of a dot product, reduced once after the last block.
type Lanes = [f64; 8];

#[inline(always)]
fn derivative_blocks<const FMA: bool, const LAPLACIAN: bool>(
    kernel: Kernel,
    zs: &[f64],
    centers: Centers<'_>,
    alpha_t: &[f64],
    y: Option<&[f64]>,
    jac: &mut [f64],
    hess: &mut [f64],
) -> f64 {
    let (d, l, gamma) = (zs.len(), centers.len, kernel.gamma());
    let m = jac.len() / d.max(1);
    // Padding past the last centre has v = 0 and α = 0: it adds nothing to any sum.
    let mut v = vec![0.0; d * BLOCK];
    let mut a = vec![0.0; m * BLOCK];
    let (mut jac_lanes, mut hess_lanes) = (vec![[0.0; 8]; m * d], vec![[0.0; 8]; d * d]);
    let (mut q, mut g, mut t) = ([0.0; BLOCK], [0.0; BLOCK], [0.0; BLOCK]);
    let (mut wo, mut ws) = ([0.0; BLOCK], [0.0; 8]);
    for start in (0..l).step_by(BLOCK) {
        let len = BLOCK.min(l - start);
        q.fill(0.0);
        for (f, vf) in v.chunks_exact_mut(BLOCK).enumerate() {
            for (o, c) in vf.iter_mut().zip(&centers.feature(f)[start..start + len]) {
                *o = zs[f] - c;
            }
            vf[len..].fill(0.0);
            for (qi, vi) in q.iter_mut().zip(vf.iter()) {
                *qi = madd::<FMA>(*vi, *vi, *qi);
            }
        }
        for (j, aj) in a.chunks_exact_mut(BLOCK).enumerate() {
            aj[..len].copy_from_slice(&alpha_t[j * l + start..j * l + start + len]);
            aj[len..].fill(0.0);
        }
        // t ← k; then the coefficients: g of the gradient, wo and s_coef (o, s) of the Hessian.
        t.copy_from_slice(&q);
        kernel_loop::<FMA>(kernel, &mut t);
        if t.contains(&0.0) {
            for vf in v.chunks_exact_mut(BLOCK) {
                vf.iter_mut().zip(&t).for_each(|(vi, kv)| *vi = if *kv == 0.0 { 0.0 } else { *vi });
            }
        }
        let mut s_coef = [0.0; BLOCK];
        for i in 0..BLOCK {
            let (gi, oi, si) = Kernel::coefs::<LAPLACIAN>(gamma, q[i], t[i]);
            g[i] = gi;
            wo[i] = oi;
            s_coef[i] = si;
        }
        // An output without weight on this block's centres adds nothing (a disturbance that acts
        // on some states only: the paper's g has two of its three outputs 0).
        let mut weighted = [true; MAX_SKIPPED_OUTPUTS];
        if m <= MAX_SKIPPED_OUTPUTS {
            for (w, aj) in weighted.iter_mut().zip(a.chunks_exact(BLOCK)) {
                *w = aj.iter().any(|v| *v != 0.0);
            }
        }
        let weighted = &weighted[..m.min(MAX_SKIPPED_OUTPUTS)];
        let weighted = |j: usize| weighted.get(j).copied().unwrap_or(true);
        for (j, aj) in a.chunks_exact(BLOCK).enumerate().filter(|(j, _)| weighted(*j)) {
            t.iter_mut().zip(&g).zip(aj).for_each(|((ti, gi), ai)| *ti = gi * ai);
            for (f, vf) in v.chunks_exact(BLOCK).enumerate() {
                dot_lanes::<FMA>(&t, vf, &mut jac_lanes[j * d + f]);
            }
        }
        let Some(y) = y else { continue };
        if !(0..m).any(weighted) {
            continue;
        }
        t.fill(0.0);
        for (_, (aj, yj)) in a.chunks_exact(BLOCK).zip(y).enumerate().filter(|(j, _)| weighted(*j)) {
            t.iter_mut().zip(aj).for_each(|(ti, ai)| *ti = madd::<FMA>(*yj, *ai, *ti));
        }
        dot_lanes::<FMA>(&t, &s_coef, &mut ws);
        wo.iter_mut().zip(&t).for_each(|(o, w)| *o *= w);
        for (ra, va) in v.chunks_exact(BLOCK).enumerate() {
            t.iter_mut().zip(&wo).zip(va).for_each(|((ti, w), x)| *ti = w * x);
            for (rb, vb) in v.chunks_exact(BLOCK).enumerate().take(ra + 1) {
                dot_lanes::<FMA>(&t, vb, &mut hess_lanes[ra * d + rb]);
            }
        }
    }
    jac.iter_mut().zip(&jac_lanes).for_each(|(o, s)| *o = s.iter().sum());
    hess.iter_mut().zip(&hess_lanes).for_each(|(o, s)| *o = s.iter().sum());
    if y.is_some() {
        ws.iter().sum()
    } else {
        0.0
    }
}

/// Adds aᵢbᵢ over one block into eight lanes (so that it vectorises).
#[inline(always)]
fn dot_lanes<const FMA: bool>(a: &[f64; BLOCK], b: &[f64], acc: &mut Lanes) {
    for (x, y) in a.chunks_exact(8).zip(b.chunks_exact(8)) {
        for u in 0..8 {
            acc[u] = madd::<FMA>(x[u], y[u], acc[u]);
        }
    }
}

/// a·b + c, fused where the target has FMA (a software fma would be far slower).
#[inline(always)]
fn madd<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// eˣ for x ≤ 0, written so that the loop above vectorises (libm's exp is a scalar call, and
/// `wide`'s picks its instruction set at compile time, which a generic wheel pins to SSE2).
/// Cody–Waite reduction x = n ln2 + r, |r| ≤ ln2/2, then the degree-13 Taylor polynomial of eʳ
/// (truncation error < 1e-17 relative), scaled by 2ⁿ through the exponent bits.
#[inline(always)]
fn exp_nonpositive<const FMA: bool>(x: f64) -> f64 {
    const LN2_HI: f64 = 0.693_145_751_953_125;
    #[allow(clippy::excessive_precision)] // the Cody–Waite constant as published
    const LN2_LO: f64 = 1.428_606_820_309_417_232_1e-6;
    // 1.5·2⁵²: adding it rounds to an integer held in the low mantissa bits.
    const SHIFT: f64 = 6_755_399_441_055_744.0;
    let xc = x.max(-708.0);
    let t = xc * std::f64::consts::LOG2_E + SHIFT;
    let n = t - SHIFT;
    let r = madd::<FMA>(n, -LN2_LO, madd::<FMA>(n, -LN2_HI, xc));
    let mut p: f64 = 1.0 / 6_227_020_800.0;
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = madd::<FMA>(p, r, c);
    }
    let bits = t.to_bits().wrapping_sub(SHIFT.to_bits()).wrapping_add(1023) << 52;
    let v = p * f64::from_bits(bits);
    if x < -708.0 {
        0.0
    } else {
        v
    }
}

/// Drops the first row and column of the Cholesky factor L (`n+1` square, column stride `cs`,
/// starting at `factor[0]`): L₂₂ ← chol(L₂₂L₂₂ᵀ + l₂₁l₂₁ᵀ) by Givens rotations, applied also to
/// the forward solutions (`fwd[j][0..=n]`, whose first entries are the dropped ones), fused with
/// the forward substitution h ← L₂₂⁻¹h by the new factor. False on a non-positive pivot.
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma+avx", "x86_64+avx2+fma+avx", "aarch64+neon"))]
pub fn drop_first_and_substitute(factor: &mut [f64], cs: usize, n: usize, fwd: &mut [&mut [f64]], h: &mut [f64]) -> bool {
    let mut w: Vec<f64> = factor[1..1 + n].to_vec();
    let mut w_fwd: Vec<f64> = fwd.iter().map(|f| f[0]).collect();
    let l22 = &mut factor[cs + 1..];
    for k in 0..n {
        let col = &mut l22[k * cs + k..k * cs + n];
        let (a, b) = (col[0], w[k]);
        let r = (a * a + b * b).sqrt();
        if !(a > 0.0 && r.is_finite()) {
            return false;
        }
        let (c, s) = (r / a, b / a);
        let inv_c = 1.0 / c;
        col[0] = r;
        let xk = h[k] / r;
        h[k] = xk;
        if selected_target!().supports_feature_str("fma") {
            for ((li, wi), hi) in col[1..].iter_mut().zip(&mut w[k + 1..]).zip(&mut h[k + 1..]) {
                let nl = s.mul_add(*wi, *li) * inv_c;
                *wi = c.mul_add(*wi, -s * nl);
                *li = nl;
                *hi = (-xk).mul_add(nl, *hi);
            }
        } else {
            for ((li, wi), hi) in col[1..].iter_mut().zip(&mut w[k + 1..]).zip(&mut h[k + 1..]) {
                let nl = (*li + s * *wi) * inv_c;
                *wi = c * *wi - s * nl;
                *li = nl;
                *hi -= xk * nl;
            }
        }
        for (f, we) in fwd.iter_mut().zip(w_fwd.iter_mut()) {
            let zk = &mut f[1 + k];
            let nz = (*zk + s * *we) * inv_c;
            *we = c * *we - s * nz;
            *zk = nz;
        }
    }
    true
}

/// Solves Lᵀ X = X in place for `M` right-hand sides stored interleaved (row-major `n × M`),
/// reading each column of L (`n` square, column stride `cs`) once.
#[inline(always)]
fn backward_m<const M: usize, const FMA: bool>(factor: &[f64], cs: usize, n: usize, x: &mut [f64]) {
    for k in (0..n).rev() {
        let col = &factor[k * cs + k..k * cs + n];
        let (head, tail) = x[k * M..].split_at_mut(M);
        let mut acc = [[0.0f64; M]; 4];
        let (cc, xc) = (col[1..].chunks_exact(4), tail.chunks_exact(4 * M));
        let (cr, xr) = (cc.remainder(), xc.remainder());
        for (l4, x4) in cc.zip(xc) {
            for u in 0..4 {
                for j in 0..M {
                    acc[u][j] = if FMA { l4[u].mul_add(x4[u * M + j], acc[u][j]) } else { acc[u][j] + l4[u] * x4[u * M + j] };
                }
            }
        }
        for (i, l) in cr.iter().enumerate() {
            for j in 0..M {
                acc[0][j] += l * xr[i * M + j];
            }
        }
        for j in 0..M {
            head[j] = (head[j] - (acc[0][j] + acc[1][j] + acc[2][j] + acc[3][j])) / col[0];
        }
    }
}

/// Lᵀ X = X for `m` interleaved right-hand sides (see [`backward_m`]).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma+avx", "x86_64+avx2+fma+avx", "aarch64+neon"))]
pub fn backward_interleaved(factor: &[f64], cs: usize, n: usize, x: &mut [f64], m: usize) {
    if selected_target!().supports_feature_str("fma") {
        backward_dispatch::<true>(factor, cs, n, x, m)
    } else {
        backward_dispatch::<false>(factor, cs, n, x, m)
    }
}

#[inline(always)]
fn backward_dispatch<const FMA: bool>(factor: &[f64], cs: usize, n: usize, x: &mut [f64], m: usize) {
    match m {
        1 => backward_m::<1, FMA>(factor, cs, n, x),
        2 => backward_m::<2, FMA>(factor, cs, n, x),
        3 => backward_m::<3, FMA>(factor, cs, n, x),
        4 => backward_m::<4, FMA>(factor, cs, n, x),
        5 => backward_m::<5, FMA>(factor, cs, n, x),
        _ => {
            // Wide outputs: one right-hand side at a time.
            for j in 0..m {
                let mut xj: Vec<f64> = (0..n).map(|i| x[i * m + j]).collect();
                backward_m::<1, FMA>(factor, cs, n, &mut xj);
                for (i, v) in xj.iter().enumerate() {
                    x[i * m + j] = *v;
                }
            }
        }
    }
}

/// Dot product with eight independent accumulators (so that it vectorises).
#[multiversion(targets("x86_64+avx512f+avx512vl+avx2+fma+avx", "x86_64+avx2+fma+avx", "aarch64+neon"))]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 8];
    let (ac, bc) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ac.remainder().iter().zip(bc.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ac.zip(bc) {
        for t in 0..8 {
            acc[t] += x[t] * y[t];
        }
    }
    acc.iter().sum::<f64>() + tail
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The derivative sums against their definition summed centre by centre (libm's exp, the
    /// kernels' derivatives written out), across block edges, for both kernels, with a centre at
    /// the point itself (the Laplacian's kink) and one so far away that its kernel value is 0.
    #[test]
    fn derivative_sums_match_the_sums_centre_by_centre() {
        let (d, m) = (3, 2);
        let y = [0.7, -1.3];
        for l in [1, 63, 64, 65, 130] {
            let mut data = vec![0.0; d * l];
            for (i, x) in data.iter_mut().enumerate() {
                *x = ((i * 7919) % 97) as f64 / 48.5 - 1.0;
            }
            let zs = [0.3, -0.2, 0.5];
            for (k, z) in zs.iter().enumerate() {
                data[k * l] = *z; // centre 0 at the point
            }
            if l > 1 {
                data[1] = 1e200; // centre 1 far out: k = 0, v would overflow
            }
            let centers = Centers { data: &data, stride: l, start: 0, len: l, dim: d };
            let mut alpha: Vec<f64> = (0..m * l).map(|i| ((i * 31) % 17) as f64 / 8.0 - 1.0).collect();
            if l == 130 {
                alpha[l..].fill(0.0); // an output without weight (skipped, and still exact)
                alpha[l + 100] = 0.5; // … but for one centre of the last full block
                alpha[128..130].fill(0.0); // and the last block without weight at all
            }
            for (kernel, lap) in [(Kernel::Rbf { gamma: 0.8 }, false), (Kernel::Laplacian { gamma: 0.6 }, true)] {
                let gamma = kernel.gamma();
                let (mut jac_ref, mut hess_ref, mut diag_ref) = (vec![0.0; m * d], vec![0.0; d * d], 0.0);
                for i in 0..l {
                    let v: Vec<f64> = (0..d).map(|k| zs[k] - data[k * l + i]).collect();
                    let q: f64 = v.iter().map(|x| x * x).sum();
                    let r = q.sqrt();
                    let kv = if lap { (-gamma * r).exp() } else { (-gamma * q).exp() };
                    if kv == 0.0 {
                        continue;
                    }
                    let (g, o, s) = match (lap, r > 0.0) {
                        (false, _) => (-2.0 * gamma * kv, 4.0 * gamma * gamma * kv, -2.0 * gamma * kv),
                        (true, true) => (-gamma * kv / r, kv * (gamma * gamma / q + gamma / (q * r)), -gamma * kv / r),
                        (true, false) => (0.0, 0.0, 0.0),
                    };
                    let w: f64 = (0..m).map(|j| y[j] * alpha[j * l + i]).sum();
                    for j in 0..m {
                        for k in 0..d {
                            jac_ref[j * d + k] += g * alpha[j * l + i] * v[k];
                        }
                    }
                    for a in 0..d {
                        for b in 0..=a {
                            hess_ref[a * d + b] += w * o * v[a] * v[b];
                        }
                    }
                    diag_ref += w * s;
                }
                let (mut jac, mut hess) = (vec![0.0; m * d], vec![0.0; d * d]);
                let diag = derivative_sums(kernel, &zs, centers, &alpha, Some(&y), &mut jac, &mut hess);
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * (1.0 + b.abs());
                assert!(close(diag, diag_ref), "{kernel:?} l = {l}: {diag} vs {diag_ref}");
                for (i, (a, b)) in jac.iter().zip(&jac_ref).enumerate() {
                    assert!(close(*a, *b), "{kernel:?} l = {l}, jac[{i}]: {a} vs {b}");
                }
                for a in 0..d {
                    for b in 0..=a {
                        let (h, r) = (hess[a * d + b], hess_ref[a * d + b]);
                        assert!(close(h, r), "{kernel:?} l = {l}, hess[{a}, {b}]: {h} vs {r}");
                    }
                }
                // Without weights: the same Jacobian, no curvature.
                let mut jac_only = vec![0.0; m * d];
                assert_eq!(derivative_sums(kernel, &zs, centers, &alpha, None, &mut jac_only, &mut []), 0.0);
                assert_eq!(jac_only, jac);
            }
        }
    }

    #[test]
    fn exp_matches_libm_to_a_few_ulp() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let x = -(i as f64) * 0.003_7 - 1e-9 * (i % 7) as f64;
            let (a, b) = (exp_nonpositive::<true>(x), x.exp());
            let c = exp_nonpositive::<false>(x);
            if b > f64::MIN_POSITIVE * 1e3 {
                worst = worst.max(((c - b) / b).abs());
            }
            if b > f64::MIN_POSITIVE * 1e3 {
                worst = worst.max(((a - b) / b).abs());
            }
        }
        assert!(worst < 4.0 * f64::EPSILON, "worst relative error {worst:e}");
        assert_eq!(exp_nonpositive::<true>(0.0), 1.0);
        assert_eq!(exp_nonpositive::<false>(-1e6), 0.0);
    }
}
