//! A sparsity-preserving convexification of the SQP's QP (after Verschueren et al., SIAM J.
//! Optim. 2017). Clarabel needs a positive semidefinite Hessian, but the exact Lagrangian
//! Hessian of this problem has indefinite stage blocks even where the problem restricted to the
//! dynamics is strongly convex. Clipping each stage block then changes the step and the SQP
//! converges linearly.
//!
//! Instead the curvature is moved between stages along the dynamics: adding
//! ½dx_{k+1}ᵀΔ_{k+1}dx_{k+1} − ½(A_k dx_k + B_k du_k)ᵀΔ_{k+1}(A_k dx_k + B_k du_k) changes the QP
//! objective on its feasible set (dx_{k+1} = A_k dx_k + B_k du_k + c_k) by a term linear in
//! dx_{k+1} only, which is cancelled in q. With Δ_k = −P_k, P_k the Riccati cost-to-go Hessian,
//! every stage block becomes [S̃ R̃]ᵀR̃⁻¹[S̃ R̃], positive semidefinite exactly when R̃_k ≻ 0, i.e.
//! when the reduced Hessian is positive definite: the QP and its solution are then those of the
//! exact Newton step. Where some R̃_k is not positive definite there is no such QP, and the SQP
//! falls back to [`clip_stages`] in its first iterations and later to mirroring R̃_k inside the
//! sweep (a regularised Newton step). Inputs held at a bound do not move, so their curvature must not
//! count: they are pinned by a large ½ρ(u − ū)², which changes nothing while they stay there.
//! Without that, from far starts (inputs saturated) the fallback was in use to the end and the
//! tail converged linearly.

use faer::{Mat, Side};

use super::problem::MpcProblem;
use super::riccati::{cholesky, cholesky_solve, stage_cost_hessian, symmetrize, StageHessian};
use super::tuning::{CLIP_FLOOR, PIN_WEIGHT, REDUCED_HESSIAN_FLOOR};

pub(crate) struct Convexified {
    /// Per stage 0 … N, the block to add to the cost Hessian over (x_k, u_k) ((nx+nu)²,
    /// row-major; stage 0 uses its u–u part, stage N its x–x part).
    pub extra: Vec<Vec<f64>>,
    /// P_1 … P_N (nx², row-major): the shift Δ_k = −P_k, needed for q and the multipliers.
    pub cost_to_go: Vec<Vec<f64>>,
    /// Some R̃_k was not positive definite and was mirrored (the QP is a regularised step).
    pub modified: bool,
}

/// `a[k]`, `b[k]`: the Jacobians of stage k (row-major); `curv[k]`: the Lagrangian curvature of
/// stage k over (x_k, u_k) ((nx+nu)², row-major) for k = 0 … N−1. None when some R̃_k is not
/// positive definite: the reduced Hessian is then not positive definite and no exact convex QP
/// of this form exists. With `mirror` (a floor relative to R̃_k's largest diagonal), such an R̃_k
/// has its eigenvalues replaced by max(|λ|, floor) and the sweep goes on: the QP of a regularised
/// Newton step (`modified`), convex by construction.
///
/// `pinned[k·nu + c]`: input c of stage k sits at a bound that the last QP held active. While it
/// stays active, ½ρ(u − ū)² on it changes neither the QP's solution nor its multipliers, so ρ is
/// added there: the curvature along a pinned input does not count.
pub(crate) fn convexify(
    pb: &MpcProblem,
    a: &[Vec<f64>],
    b: &[Vec<f64>],
    curv: &[Vec<f64>],
    pinned: &[bool],
    mirror: Option<f64>,
) -> Option<Convexified> {
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let d = nx + nu;
    let mut extra = vec![vec![0.0; d * d]; n + 1];
    let mut cost_to_go = vec![vec![0.0; nx * nx]; n];
    // Stage N's block H_N = 2P is moved back whole: Ĥ_N = 0.
    let mut p_next: Vec<f64> = pb.p.iter().map(|v| 2.0 * v).collect();
    for r in 0..nx {
        for c in 0..nx {
            extra[n][r * d + c] = -p_next[r * nx + c];
        }
    }
    cost_to_go[n - 1] = p_next.clone();
    let mut stage = StageHessian::new(nx, nu);
    let (mut l, mut rs) = (vec![0.0; nu * nu], vec![0.0; nu * nx]);
    let mut modified = false;
    for k in (0..n).rev() {
        // G = H_k + [A B]ᵀ P_{k+1} [A B] over (x_k, u_k), H_k the cost plus the curvature.
        stage.assemble(pb, &a[k], &b[k], Some(curv[k].as_slice()), &p_next);
        let scale = stage.uu_scale();
        let g = &mut stage.g;
        // R̃ = G_uu must be positive definite; Ĥ_k's u–u block is R̃ itself.
        for t in 0..nu {
            if pinned[k * nu + t] {
                g[(nx + t) * d + nx + t] += PIN_WEIGHT * scale;
            }
        }
        for r in 0..nu {
            for c in 0..nu {
                l[r * nu + c] = g[(nx + r) * d + nx + c];
            }
        }
        let uu = l.clone();
        if !cholesky(&mut l, nu, REDUCED_HESSIAN_FLOOR * scale) {
            let floor = mirror?;
            mirror_block(&uu, nu, floor * scale, &mut l);
            for r in 0..nu {
                for c in 0..nu {
                    g[(nx + r) * d + nx + c] = l[r * nu + c];
                }
            }
            modified = true;
            if !cholesky(&mut l, nu, 0.0) {
                return None;
            }
        }
        for r in 0..nu {
            for c in 0..nu {
                extra[k][(nx + r) * d + nx + c] = g[(nx + r) * d + nx + c] - 2.0 * pb.r[r * nu + c];
            }
        }
        if k == 0 {
            break;
        }
        // Ĥ_k = [[S̃ᵀR̃⁻¹S̃, S̃ᵀ], [S̃, R̃]] with S̃ = G_ux; P_k = G_xx − S̃ᵀR̃⁻¹S̃.
        let mut col = vec![0.0; nu];
        for c in 0..nx {
            (0..nu).for_each(|t| col[t] = g[(nx + t) * d + c]);
            cholesky_solve(&l, nu, &mut col);
            (0..nu).for_each(|t| rs[t * nx + c] = col[t]);
        }
        let mut p_k = vec![0.0; nx * nx];
        for r in 0..nx {
            for c in 0..nx {
                let srs: f64 = (0..nu).map(|t| g[(nx + t) * d + r] * rs[t * nx + c]).sum();
                extra[k][r * d + c] = srs - 2.0 * pb.q[r * nx + c];
                p_k[r * nx + c] = g[r * d + c] - srs;
            }
            for c in 0..nu {
                let s_rc = g[(nx + c) * d + r];
                extra[k][r * d + nx + c] = s_rc;
                extra[k][(nx + c) * d + r] = s_rc;
            }
        }
        symmetrize(&mut p_k, nx);
        cost_to_go[k - 1] = p_k.clone();
        p_next = p_k;
    }
    Some(Convexified { extra, cost_to_go, modified })
}

impl Convexified {
    /// The term added to q at x_{k+1} (k = 0 … N−1): P_{k+1} c_k, with c_k = f̂(x̄_k, ū_k) − x̄_{k+1}
    /// the linearised dynamics' offset in step coordinates. Laid out like the QP's x variables.
    pub fn linear_correction(&self, f: &[Vec<f64>], xbar: &[f64], nx: usize) -> Vec<f64> {
        let mut out = vec![0.0; self.cost_to_go.len() * nx];
        for (k, p) in self.cost_to_go.iter().enumerate() {
            for r in 0..nx {
                out[k * nx + r] = (0..nx).map(|c| p[r * nx + c] * (f[k][c] - xbar[(k + 1) * nx + c])).sum();
            }
        }
        out
    }

    /// The dynamics multipliers of the unshifted QP from those of the shifted one:
    /// λ_k = λ̂_k − P_{k+1}(x_{k+1} − f̂(x̄_k, ū_k)), `x_qp` the QP's x₁ … x_N.
    pub fn unshift_duals(&self, duals: &mut [f64], f: &[Vec<f64>], x_qp: &[f64], nx: usize) {
        for (k, p) in self.cost_to_go.iter().enumerate() {
            for r in 0..nx {
                duals[k * nx + r] -= (0..nx).map(|c| p[r * nx + c] * (x_qp[k * nx + c] - f[k][c])).sum::<f64>();
            }
        }
    }
}

/// `uu` (n × n, symmetric) with its eigenvalues replaced by max(|λ|, floor), into `out`.
fn mirror_block(uu: &[f64], n: usize, floor: f64, out: &mut [f64]) {
    let m = Mat::<f64>::from_fn(n, n, |r, c| 0.5 * (uu[r * n + c] + uu[c * n + r]));
    let eig = m.self_adjoint_eigen(Side::Lower).expect("symmetric block");
    let (u, sv) = (eig.U(), eig.S());
    for r in 0..n {
        for c in 0..n {
            out[r * n + c] = (0..n).map(|t| u[(r, t)] * sv[t].abs().max(floor) * u[(c, t)]).sum();
        }
    }
}

/// The fallback where the reduced Hessian is indefinite: each stage block (cost plus curvature)
/// made positive definite on its own by clipping its eigenvalues at a small floor. Far from a
/// solution this gives better steps than the mirrored Riccati blocks. Stage 0 has no state
/// variable, so only its u–u block is used; stage N's block is left as it is.
pub(crate) fn clip_stages(pb: &MpcProblem, curv: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let (nx, nu) = (pb.nx, pb.nu);
    let d = nx + nu;
    curv.iter()
        .enumerate()
        .map(|(i, m)| {
            let first = if i == 0 { nx } else { 0 };
            let k = d - first;
            let base = |r: usize, c: usize| stage_cost_hessian(pb, r, c);
            let block = Mat::<f64>::from_fn(k, k, |r, c| {
                let (r, c) = (r + first, c + first);
                base(r, c) + 0.5 * (m[r * d + c] + m[c * d + r])
            });
            let mut out = vec![0.0; d * d];
            // Most blocks are positive definite already: a Cholesky says so without an eigensolve
            // (every pivot, the square of L's diagonal, above the floor).
            let diag = (0..k).map(|t| block[(t, t)].abs()).fold(1.0f64, f64::max);
            let definite = block.llt(Side::Lower).is_ok_and(|f| (0..k).all(|t| f.L()[(t, t)].powi(2) > CLIP_FLOOR * diag));
            if definite {
                for r in 0..k {
                    for c in 0..k {
                        out[(r + first) * d + c + first] = block[(r, c)] - base(r + first, c + first);
                    }
                }
                return out;
            }
            let eig = block.self_adjoint_eigen(Side::Lower).expect("symmetric block");
            let (u, sv) = (eig.U(), eig.S());
            let floor = CLIP_FLOOR * (0..k).map(|t| sv[t].abs()).fold(1.0f64, f64::max);
            for r in 0..k {
                for c in 0..k {
                    let v: f64 = (0..k).map(|t| u[(r, t)] * sv[t].max(floor) * u[(c, t)]).sum();
                    out[(r + first) * d + c + first] = v - base(r + first, c + first);
                }
            }
            out
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use faer::linalg::solvers::Solve;
    use faer::Mat;

    use super::*;
    use crate::mpc::problem::Reference;
    use crate::mpc::qp::{Qp, QpData};
    use crate::mpc::test_cases::{unicycle_problem, unicycle_stages, Lcg};

    /// A small unicycle-shaped problem (nx = 3, nu = 2, N = 6) with loose bounds (inactive) and
    /// deterministic pseudo-random Jacobians, offsets, linearisation point and curvature.
    struct Case {
        pb: MpcProblem,
        a: Vec<Vec<f64>>,
        b: Vec<Vec<f64>>,
        offsets: Vec<Vec<f64>>,
        curv: Vec<Vec<f64>>,
        zbar: Vec<f64>,
        reference: Vec<f64>,
    }

    fn case(curvature: f64) -> Case {
        let pb = unicycle_problem();
        let (nx, d, n) = (pb.nx, pb.nx + pb.nu, pb.horizon);
        let mut rnd = Lcg::new(12345);
        let (a, b, curv) = unicycle_stages(&pb, &mut rnd, curvature);
        let offsets = (0..n).map(|_| (0..nx).map(|_| rnd.next()).collect()).collect();
        let zbar = (0..n * d).map(|_| rnd.next()).collect();
        Case { pb, a, b, offsets, curv, zbar, reference: vec![1.0, 2.0, 0.5] }
    }

    /// The dense KKT solution of min ½zᵀHz + qᵀz s.t. Cz = c with the exact (unmodified, possibly
    /// indefinite) stage curvature: z and the multipliers in Clarabel's sign (Hz + q + Cᵀy = 0).
    fn dense_newton(k: &Case) -> (Vec<f64>, Vec<f64>) {
        let (nx, nu, n) = (k.pb.nx, k.pb.nu, k.pb.horizon);
        let (d, nvar, neq) = (nx + nu, n * (nx + nu), n * nx);
        let u_var = |i: usize, c: usize| i * nu + c;
        let x_var = |i: usize, c: usize| n * nu + (i - 1) * nx + c;
        // Stage-local index r (x then u) → variable, None for x₀.
        let var = |i: usize, r: usize| if r < nx { (i > 0).then(|| x_var(i, r)) } else { Some(u_var(i, r - nx)) };
        let mut h = Mat::<f64>::zeros(nvar, nvar);
        let mut q = vec![0.0; nvar];
        for i in 0..n {
            for c in 0..nu {
                for c2 in 0..nu {
                    h[(u_var(i, c), u_var(i, c2))] += 2.0 * k.pb.r[c * nu + c2];
                }
            }
        }
        for i in 1..=n {
            let w = if i == n { &k.pb.p } else { &k.pb.q };
            for r in 0..nx {
                for c in 0..nx {
                    h[(x_var(i, r), x_var(i, c))] += 2.0 * w[r * nx + c];
                    q[x_var(i, r)] -= 2.0 * w[r * nx + c] * k.reference[c];
                }
            }
        }
        for i in 0..n {
            for r in 0..d {
                for c in 0..d {
                    if let (Some(vr), Some(vc)) = (var(i, r), var(i, c)) {
                        let m = k.curv[i][r * d + c];
                        h[(vr, vc)] += m;
                        q[vr] -= m * k.zbar[vc];
                    }
                }
            }
        }
        let mut kkt = Mat::<f64>::zeros(nvar + neq, nvar + neq);
        let mut rhs = Mat::<f64>::zeros(nvar + neq, 1);
        for r in 0..nvar {
            for c in 0..nvar {
                kkt[(r, c)] = h[(r, c)];
            }
            rhs[(r, 0)] = -q[r];
        }
        let mut put = |row: usize, col: usize, v: f64| {
            kkt[(nvar + row, col)] = v;
            kkt[(col, nvar + row)] = v;
        };
        for i in 0..n {
            for r in 0..nx {
                put(i * nx + r, x_var(i + 1, r), 1.0);
                for c in 0..nu {
                    put(i * nx + r, u_var(i, c), -k.b[i][r * nu + c]);
                }
                if i > 0 {
                    for c in 0..nx {
                        put(i * nx + r, x_var(i, c), -k.a[i][r * nx + c]);
                    }
                }
            }
        }
        for i in 0..n {
            for r in 0..nx {
                rhs[(nvar + i * nx + r, 0)] = k.offsets[i][r];
            }
        }
        let sol = kkt.partial_piv_lu().solve(&rhs);
        ((0..nvar).map(|i| sol[(i, 0)]).collect(), (0..neq).map(|i| sol[(nvar + i, 0)]).collect())
    }

    fn solve_shifted(k: &Case) -> (Vec<f64>, Vec<f64>) {
        let (z, y, _) = solve_pinned(k, &[false; 12]);
        (z, y)
    }

    /// The shifted QP with `pinned` inputs: its solution, the unshifted dynamics multipliers and
    /// the inputs held at a bound.
    fn solve_pinned(k: &Case, pinned: &[bool]) -> (Vec<f64>, Vec<f64>, Vec<Option<f64>>) {
        solve_with(k, pinned, None)
    }
    /// The shifted QP of `k` solved by Clarabel (to 1e-8), with R̃ mirrored when `mirror` is given.
    fn solve_with(k: &Case, pinned: &[bool], mirror: Option<f64>) -> (Vec<f64>, Vec<f64>, Vec<Option<f64>>) {
        let (nx, nu, n) = (k.pb.nx, k.pb.nu, k.pb.horizon);
        let conv = convexify(&k.pb, &k.a, &k.b, &k.curv, pinned, mirror).expect("a convex shifted QP");
        let mut xbar = vec![0.0; nx];
        xbar.extend_from_slice(&k.zbar[n * nu..]);
        // f̂(x̄_k, ū_k) in the offsets' terms: offset_k = f_k − A_k x̄_k − B_k ū_k (x̄₀ term dropped).
        let f: Vec<Vec<f64>> = (0..n)
            .map(|i| {
                (0..nx)
                    .map(|r| {
                        let bu: f64 = (0..nu).map(|c| k.b[i][r * nu + c] * k.zbar[i * nu + c]).sum();
                        let ax: f64 = if i == 0 { 0.0 } else { (0..nx).map(|c| k.a[i][r * nx + c] * xbar[i * nx + c]).sum() };
                        k.offsets[i][r] + ax + bu
                    })
                    .collect()
            })
            .collect();
        let lin = conv.linear_correction(&f, &xbar, nx);
        let mut qp = Qp::new(&k.pb, 200, false);
        let reference = Reference::new(&k.pb, &k.reference, None).unwrap();
        let data = QpData {
            a: &k.a,
            b: &k.b,
            offsets: &k.offsets,
            reference: &reference,
            radii: None,
            curvature: Some(&conv.extra),
            x_linear: Some(&lin),
            zbar: &k.zbar,
            accuracy: 1e-8,
            violation_price: 1e3,
            equilibrate: false,
        };
        let mut out = qp.solve(&data);
        assert!(matches!(out.status, clarabel::solver::SolverStatus::Solved), "{:?}", out.status);
        conv.unshift_duals(&mut out.dyn_duals, &f, &out.z[n * nu..], nx);
        (out.z, out.dyn_duals, out.input_active)
    }

    #[test]
    fn pinning_inputs_held_at_their_bound_changes_nothing() {
        // Inputs boxed to ±0.3 and linearised at their upper bound: the QP holds several there.
        let mut k = case(6.0);
        let (nu, n) = (k.pb.nu, k.pb.horizon);
        k.pb.u_min = vec![-0.3; nu];
        k.pb.u_max = vec![0.3; nu];
        k.zbar[..n * nu].iter_mut().for_each(|v| *v = 0.3);
        let (z, y, active) = solve_pinned(&k, &[false; 12]);
        let pinned: Vec<bool> = active.iter().map(|a| *a == Some(0.3)).collect();
        assert!(pinned.iter().filter(|&&p| p).count() >= 2, "the case must hold inputs at the bound: {active:?}");
        let (zp, yp, _) = solve_pinned(&k, &pinned);
        assert_close(&zp, &z, 1e-6, "primal");
        assert_close(&yp, &y, 1e-5, "dynamics multipliers");
        // Pinning an input the QP moves off its bound does change the step (the test has teeth).
        let free = active.iter().position(|a| a.is_none()).expect("some input is free");
        let mut wrong = pinned.clone();
        wrong[free] = true;
        let (zw, _, _) = solve_pinned(&k, &wrong);
        assert!((zw[free] - z[free]).abs() > 1e-4, "pinning a free input should move it");
    }

    fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
        let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        let err = a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(err <= tol * scale, "{what}: max difference {err:.3e} (scale {scale:.3e})");
    }

    #[test]
    fn shifted_qp_is_the_exact_newton_step_where_stage_blocks_are_indefinite() {
        // Curvature of size 6 makes three stage blocks indefinite (2R = I on v) while the
        // reduced Hessian stays positive definite: clipping would change the step, the shift may not.
        let k = case(6.0);
        let (nx, nu) = (k.pb.nx, k.pb.nu);
        let indefinite = k.curv.iter().skip(1).any(|m| {
            let d = nx + nu;
            let (hth, hv, cross) = (4.0 + m[2 * d + 2], 1.0, m[2 * d + 3]);
            hth * hv - cross * cross < 0.0
        });
        assert!(indefinite, "the case must have an indefinite stage block");
        let (z, y) = solve_shifted(&k);
        let (z_ref, y_ref) = dense_newton(&k);
        assert_close(&z, &z_ref, 1e-6, "primal");
        assert_close(&y, &y_ref, 1e-5, "dynamics multipliers");
    }

    #[test]
    fn shifted_blocks_are_positive_semidefinite() {
        let k = case(6.0);
        let conv = convexify(&k.pb, &k.a, &k.b, &k.curv, &[false; 12], None).unwrap();
        assert_psd_blocks(&k, &conv);
    }

    fn assert_psd_blocks(k: &Case, conv: &Convexified) {
        let (nx, nu, n) = (k.pb.nx, k.pb.nu, k.pb.horizon);
        let d = nx + nu;
        for (i, e) in conv.extra.iter().enumerate() {
            let block = Mat::<f64>::from_fn(d, d, |r, c| {
                let base = match (r < nx, c < nx) {
                    (true, true) => 2.0 * if i == n { k.pb.p[r * nx + c] } else { k.pb.q[r * nx + c] },
                    (false, false) if i < n => 2.0 * k.pb.r[(r - nx) * nu + c - nx],
                    _ => 0.0,
                };
                base + e[r * d + c]
            });
            let ev = block.self_adjoint_eigenvalues(Side::Lower).unwrap();
            assert!(ev.iter().all(|&l| l >= -1e-9), "stage {i}: eigenvalues {ev:?}");
        }
    }

    #[test]
    fn a_non_convex_reduced_problem_is_reported() {
        // Scale 8 makes R̃ indefinite at some stage; scale 6 (above) does not.
        let k = case(8.0);
        assert!(convexify(&k.pb, &k.a, &k.b, &k.curv, &[false; 12], None).is_none());
    }

    #[test]
    fn mirroring_makes_an_indefinite_reduced_hessian_convex_and_leaves_a_definite_one_alone() {
        let k = case(8.0);
        let conv = convexify(&k.pb, &k.a, &k.b, &k.curv, &[false; 12], Some(1e-2)).expect("mirrored");
        assert!(conv.modified);
        assert_psd_blocks(&k, &conv);
        // Clarabel solves the mirrored QP (it asserts Solved).
        let (z, _, _) = solve_with(&k, &[false; 12], Some(1e-2));
        assert!(z.iter().all(|v| v.is_finite()));
        // Where R̃ is positive definite the mirror changes nothing (bit for bit).
        let k6 = case(6.0);
        let plain = convexify(&k6.pb, &k6.a, &k6.b, &k6.curv, &[false; 12], None).unwrap();
        let mirrored = convexify(&k6.pb, &k6.a, &k6.b, &k6.curv, &[false; 12], Some(1e-2)).unwrap();
        assert!(!mirrored.modified);
        assert_eq!(plain.extra, mirrored.extra);
        assert_eq!(plain.cost_to_go, mirrored.cost_to_go);
    }

    #[test]
    fn clipping_leaves_positive_definite_blocks_alone_and_fixes_the_others() {
        let k = case(8.0);
        let (nx, nu) = (k.pb.nx, k.pb.nu);
        let d = nx + nu;
        let clipped = clip_stages(&k.pb, &k.curv);
        let (mut kept, mut fixed_count) = (0, 0);
        for (i, (e, m)) in clipped.iter().zip(&k.curv).enumerate().skip(1) {
            let block = |extra: &[f64]| {
                Mat::<f64>::from_fn(d, d, |r, c| {
                    let base = match (r < nx, c < nx) {
                        (true, true) => 2.0 * k.pb.q[r * nx + c],
                        (false, false) => 2.0 * k.pb.r[(r - nx) * nu + c - nx],
                        _ => 0.0,
                    };
                    base + extra[r * d + c]
                })
            };
            let original = block(m).self_adjoint_eigenvalues(Side::Lower).unwrap();
            let fixed = block(e).self_adjoint_eigenvalues(Side::Lower).unwrap();
            assert!(fixed.iter().all(|&l| l > 0.0), "stage {i}: {fixed:?}");
            if original.iter().all(|&l| l > 1e-3) {
                assert!(e.iter().zip(m).all(|(a, b)| (a - b).abs() < 1e-12), "stage {i} was changed");
                kept += 1;
            } else {
                fixed_count += 1;
            }
        }
        assert!(kept > 0 && fixed_count > 0, "the case must have both kinds of stage ({kept} kept, {fixed_count} fixed)");
    }
}
