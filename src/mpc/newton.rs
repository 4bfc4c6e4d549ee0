//! The next QP's solution by a Riccati recursion, where it can be certified. Where every reduced
//! Hessian block is positive definite and the inputs the last QP held at a bound stay there with
//! the right multiplier sign, the QP's solution is the equality-constrained Newton step with
//! those inputs fixed, provided that step keeps every other variable strictly inside its bounds
//! (and x_N inside the terminal set): then the QP's KKT conditions hold at it, and a strictly
//! convex QP has no other solution. The SQP uses it twice: as the QP's solution (no interior
//! point needed), and as a stopping certificate, where that step is below the tolerance (IPOPT
//! and fatrop stop on their optimality conditions in the same way). Where any condition fails,
//! the recursion says nothing and the SQP solves the QP with Clarabel, which decides the active
//! set.

use super::problem::{MpcProblem, Reference};
use super::riccati::{cholesky, cholesky_solve, symmetrize, StageHessian};
use super::tuning::{AT_BOUND, LOOSE_BOUND, REDUCED_HESSIAN_FLOOR};

/// What the next QP would be built from: the iterate (x₀ … x_N, u), per stage the Jacobians
/// (row-major), f̂ at the iterate and the Lagrangian's curvature over (x_k, u_k) (None:
/// Gauss–Newton), and the pinned inputs (`pinned[k·nu + c]`: the last QP held input c of stage k
/// at a bound, the nearer of its two).
pub(crate) struct NextQp<'a> {
    pub x: &'a [f64],
    pub u: &'a [f64],
    pub a: &'a [Vec<f64>],
    pub b: &'a [Vec<f64>],
    pub f: &'a [Vec<f64>],
    pub curvature: Option<&'a [Vec<f64>]>,
    pub pinned: &'a [bool],
}

/// The next QP's solution: its plan z (inputs u₀ … u_{N−1}, then states x₁ … x_N, absolute
/// values), the dynamics multipliers (Clarabel's convention: the Lagrangian is
/// J + Σ yₖᵀ(x_{k+1} − f̂ₖ)), the inputs held at a bound, the largest bound multiplier, and the
/// step's ∞-norm from the iterate.
pub(crate) struct NewtonStep {
    pub z: Vec<f64>,
    pub dyn_duals: Vec<f64>,
    pub input_active: Vec<Option<f64>>,
    pub max_bound_dual: f64,
    pub size: f64,
}

/// ∞-norm of the next QP's step from the iterate, or None where the recursion cannot certify it
/// (see [`newton_step`]).
#[cfg(test)]
pub(crate) fn next_step_size(
    pb: &MpcProblem,
    qp: &NextQp<'_>,
    reference: &Reference,
    state_bounds: impl Fn(usize, usize) -> (f64, f64),
    inside_terminal: impl Fn(&[f64]) -> bool,
) -> Option<f64> {
    newton_step(pb, qp, reference, state_bounds, inside_terminal).map(|s| s.size)
}

/// The next QP's solution by the Riccati recursion, or None where the equality-constrained step
/// is not that QP's solution (an indefinite reduced Hessian, a bound that would be crossed or
/// left, x_N not clear inside the terminal set). `state_bounds(k, c)` is the box the QP imposes
/// on state c at step k (infinite where there is none); `inside_terminal(x_N)` whether x_N lies
/// inside the terminal set and off its boundary (true without one).
pub(crate) fn newton_step(
    pb: &MpcProblem,
    qp: &NextQp<'_>,
    reference: &Reference,
    state_bounds: impl Fn(usize, usize) -> (f64, f64),
    inside_terminal: impl Fn(&[f64]) -> bool,
) -> Option<NewtonStep> {
    let (x, u, pinned) = (qp.x, qp.u, qp.pinned);
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let d = nx + nu;
    // Backward sweep: cost-to-go ½dxᵀV dx + vᵀdx of step k+1, the feedback du = K dx + κ.
    let mut v_mat: Vec<f64> = pb.p.iter().map(|p| 2.0 * p).collect();
    let mut v_lin: Vec<f64> =
        (0..nx).map(|r| 2.0 * (0..nx).map(|c| pb.p[r * nx + c] * (x[n * nx + c] - reference.state(n, nx)[c])).sum::<f64>()).collect();
    // The cost-to-go of every step k = 1 … N, for the multipliers yₖ₋₁ = −(Vₖ dxₖ + vₖ).
    let mut cost_to_go = vec![(Vec::new(), Vec::new()); n + 1];
    let mut gains = vec![vec![0.0; nu * nx]; n];
    let mut feedforward = vec![vec![0.0; nu]; n];
    // The unpinned G_u· rows and gradient, for the sign test of pinned inputs.
    let mut g_u = vec![vec![0.0; nu * d]; n];
    let mut grad_u = vec![vec![0.0; nu]; n];
    let mut stage = StageHessian::new(nx, nu);
    let (mut w, mut c) = (vec![0.0; nx], vec![0.0; nx]);
    let (mut grad, mut quu, mut col) = (vec![0.0; d], vec![0.0; nu * nu], vec![0.0; nu]);
    for k in (0..n).rev() {
        cost_to_go[k + 1] = (v_mat.clone(), v_lin.clone());
        let (xk, uk) = (&x[k * nx..(k + 1) * nx], &u[k * nu..(k + 1) * nu]);
        (0..nx).for_each(|r| c[r] = qp.f[k][r] - x[(k + 1) * nx + r]);
        for r in 0..nx {
            w[r] = (0..nx).map(|t| v_mat[r * nx + t] * c[t]).sum::<f64>() + v_lin[r];
        }
        stage.assemble(pb, &qp.a[k], &qp.b[k], qp.curvature.map(|h| h[k].as_slice()), &v_mat);
        let (ab, g) = (&stage.ab, &stage.g);
        for r in 0..d {
            let aw: f64 = (0..nx).map(|s| ab[s * d + r] * w[s]).sum();
            grad[r] = aw
                + if r < nx {
                    2.0 * (0..nx).map(|t| pb.q[r * nx + t] * (xk[t] - reference.state(k, nx)[t])).sum::<f64>()
                } else {
                    let a = r - nx;
                    2.0 * (0..nu).map(|t| pb.r[a * nu + t] * (uk[t] - reference.input(k, nu)[t])).sum::<f64>()
                };
        }
        for a in 0..nu {
            g_u[k][a * d..(a + 1) * d].copy_from_slice(&g[(nx + a) * d..(nx + a + 1) * d]);
            grad_u[k][a] = grad[nx + a];
        }
        // Pinned inputs move onto their bound (the nearer one: the QP's), by a step fixed
        // in advance: its terms join the gradient, and their rows and columns drop out of the
        // solve.
        let is_pinned = |a: usize| pinned[k * nu + a];
        for a in (0..nu).filter(|&a| is_pinned(a)) {
            let delta = onto_bound(u[k * nu + a], pb.u_min[a], pb.u_max[a]) - u[k * nu + a];
            (0..d).for_each(|r| grad[r] += g[r * d + nx + a] * delta);
        }
        let scale = stage.uu_scale();
        for r in 0..nu {
            for cc in 0..nu {
                quu[r * nu + cc] = if is_pinned(r) || is_pinned(cc) { f64::from(u8::from(r == cc)) } else { stage.uu(r, cc) };
            }
        }
        if !cholesky(&mut quu, nu, REDUCED_HESSIAN_FLOOR * scale) {
            return None;
        }
        let kappa = &mut feedforward[k];
        (0..nu).for_each(|a| kappa[a] = if is_pinned(a) { 0.0 } else { -grad[nx + a] });
        cholesky_solve(&quu, nu, kappa);
        for cc in 0..nx {
            (0..nu).for_each(|a| col[a] = if is_pinned(a) { 0.0 } else { -g[(nx + a) * d + cc] });
            cholesky_solve(&quu, nu, &mut col);
            (0..nu).for_each(|a| gains[k][a * nx + cc] = col[a]);
        }
        if k == 0 {
            break;
        }
        // V_k = G_xx + G_xuK, v_k = g_x + G_xuκ (pinned columns of K and κ are zero).
        for r in 0..nx {
            for cc in 0..nx {
                v_mat[r * nx + cc] = g[r * d + cc] + (0..nu).map(|a| g[r * d + nx + a] * gains[k][a * nx + cc]).sum::<f64>();
            }
            v_lin[r] = grad[r] + (0..nu).map(|a| g[r * d + nx + a] * feedforward[k][a]).sum::<f64>();
        }
        symmetrize(&mut v_mat, nx);
    }
    // Forward: the step, and whether it keeps the QP's bounds and active set.
    let (mut dxu, mut next) = (vec![0.0; d], vec![0.0; nx]);
    let mut largest = 0.0f64;
    let mut z = vec![0.0; n * (nu + nx)];
    let mut dyn_duals = vec![0.0; n * nx];
    let mut input_active = vec![None; n * nu];
    let mut max_bound_dual = 0.0f64;
    for k in 0..n {
        // dxu = (dx_k, du_k); dx_0 = 0.
        for a in 0..nu {
            let v = u[k * nu + a];
            dxu[nx + a] = if pinned[k * nu + a] {
                onto_bound(v, pb.u_min[a], pb.u_max[a]) - v
            } else {
                (0..nx).map(|cc| gains[k][a * nx + cc] * dxu[cc]).sum::<f64>() + feedforward[k][a]
            };
        }
        for a in 0..nu {
            let v = u[k * nu + a];
            let (lo, hi) = (pb.u_min[a], pb.u_max[a]);
            if pinned[k * nu + a] {
                // Held at a bound: its multiplier −∂/∂u (upper) or ∂/∂u (lower) must be ≥ 0.
                let slope: f64 = grad_u[k][a] + (0..d).map(|t| g_u[k][a * d + t] * dxu[t]).sum::<f64>();
                let bound = onto_bound(v, lo, hi);
                let at_upper = bound == hi;
                if (at_upper && slope > 0.0) || (!at_upper && slope < 0.0) {
                    return None;
                }
                input_active[k * nu + a] = Some(bound);
                max_bound_dual = max_bound_dual.max(slope.abs());
                z[k * nu + a] = bound;
            } else if !within(v + dxu[nx + a], lo, hi) {
                return None;
            } else {
                z[k * nu + a] = v + dxu[nx + a];
            }
            largest = largest.max(dxu[nx + a].abs());
        }
        for r in 0..nx {
            next[r] = (0..nx).map(|cc| qp.a[k][r * nx + cc] * dxu[cc]).sum::<f64>()
                + (0..nu).map(|a| qp.b[k][r * nu + a] * dxu[nx + a]).sum::<f64>()
                + qp.f[k][r]
                - x[(k + 1) * nx + r];
        }
        for (r, &step) in next.iter().enumerate() {
            let (lo, hi) = state_bounds(k + 1, r);
            let (lo, hi) =
                (if lo.abs() < LOOSE_BOUND { lo } else { f64::NEG_INFINITY }, if hi.abs() < LOOSE_BOUND { hi } else { f64::INFINITY });
            if !within(x[(k + 1) * nx + r] + step, lo, hi) {
                return None;
            }
            largest = largest.max(step.abs());
            z[n * nu + k * nx + r] = x[(k + 1) * nx + r] + step;
        }
        let (vm, vl) = &cost_to_go[k + 1];
        for r in 0..nx {
            dyn_duals[k * nx + r] = -((0..nx).map(|t| vm[r * nx + t] * next[t]).sum::<f64>() + vl[r]);
        }
        dxu[..nx].copy_from_slice(&next);
    }
    let x_n: Vec<f64> = x[n * nx..].iter().zip(&next).map(|(a, b)| a + b).collect();
    (largest.is_finite() && inside_terminal(&x_n)).then_some(NewtonStep { z, dyn_duals, input_active, max_bound_dual, size: largest })
}

/// The bound nearer to v.
fn onto_bound(v: f64, lo: f64, hi: f64) -> f64 {
    if (v - hi).abs() <= (v - lo).abs() {
        hi
    } else {
        lo
    }
}

/// v inside [lo, hi] and clear of both (a variable on a bound is the QP's to decide).
fn within(v: f64, lo: f64, hi: f64) -> bool {
    (lo == f64::NEG_INFINITY || v > lo + AT_BOUND * (1.0 + lo.abs())) && (hi == f64::INFINITY || v < hi - AT_BOUND * (1.0 + hi.abs()))
}

#[cfg(test)]
mod tests {
    use faer::linalg::solvers::Solve;
    use faer::Mat;

    use super::*;
    use crate::mpc::test_cases::{unicycle_problem, unicycle_stages, Lcg};

    /// A unicycle-shaped iterate (nx = 3, nu = 2, N = 6) with defects: pseudo-random Jacobians,
    /// f̂ values, states, inputs and a (θ, v) curvature small enough for a convex reduced Hessian.
    #[derive(Clone)]
    struct Case {
        pb: MpcProblem,
        a: Vec<Vec<f64>>,
        b: Vec<Vec<f64>>,
        f: Vec<Vec<f64>>,
        curv: Vec<Vec<f64>>,
        x: Vec<f64>,
        u: Vec<f64>,
        reference: Reference,
    }

    fn case() -> Case {
        let pb = unicycle_problem();
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let mut rnd = Lcg::new(777);
        let (a, b, curv) = unicycle_stages(&pb, &mut rnd, 0.3);
        let x: Vec<f64> = (0..(n + 1) * nx).map(|_| rnd.next()).collect();
        let u: Vec<f64> = (0..n * nu).map(|_| rnd.next()).collect();
        // f̂ near x_{k+1}: small defects, as after a step.
        let f = (0..n).map(|k| (0..nx).map(|r| x[(k + 1) * nx + r] + 0.1 * rnd.next()).collect()).collect();
        let reference = Reference::new(&pb, &[1.0, 2.0, 0.5], None).unwrap();
        Case { pb, a, b, f, curv, x, u, reference }
    }

    fn certificate(k: &Case, pinned: &[bool]) -> Option<f64> {
        let qp = NextQp { x: &k.x, u: &k.u, a: &k.a, b: &k.b, f: &k.f, curvature: Some(&k.curv), pinned };
        let bounds = |_: usize, c: usize| (k.pb.x_min[c], k.pb.x_max[c]);
        next_step_size(&k.pb, &qp, &k.reference, bounds, |_: &[f64]| true)
    }

    /// The step of the QP in step coordinates by a dense KKT solve, the variables `fixed` (input
    /// indices k·nu + c) held at zero: the step (du, dx₁ … dx_N) and the fixed rows' multipliers
    /// (H d + g + Eᵀλ = 0).
    fn dense_step(k: &Case, fixed: &[usize]) -> (Vec<f64>, Vec<f64>) {
        let (step, _, fixed_multipliers) = dense_kkt(k, fixed);
        (step, fixed_multipliers)
    }

    /// The dense KKT solve of `dense_step`: the step, the dynamics rows' multipliers and the
    /// fixed rows'.
    fn dense_kkt(k: &Case, fixed: &[usize]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        dense_kkt_fixed(k, &fixed.iter().map(|&v| (v, 0.0)).collect::<Vec<_>>())
    }

    /// `dense_kkt` with each fixed variable's step given.
    fn dense_kkt_fixed(k: &Case, fixed_steps: &[(usize, f64)]) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let fixed: Vec<usize> = fixed_steps.iter().map(|&(v, _)| v).collect();
        let (nx, nu, n) = (k.pb.nx, k.pb.nu, k.pb.horizon);
        let (d, nvar, neq) = (nx + nu, n * (nx + nu), n * nx + fixed.len());
        let u_var = |i: usize, c: usize| i * nu + c;
        let x_var = |i: usize, c: usize| n * nu + (i - 1) * nx + c;
        let var = |i: usize, r: usize| if r < nx { (i > 0).then(|| x_var(i, r)) } else { Some(u_var(i, r - nx)) };
        let mut kkt = Mat::<f64>::zeros(nvar + neq, nvar + neq);
        let mut rhs = Mat::<f64>::zeros(nvar + neq, 1);
        for i in 0..n {
            for c in 0..nu {
                for c2 in 0..nu {
                    kkt[(u_var(i, c), u_var(i, c2))] += 2.0 * k.pb.r[c * nu + c2];
                }
                let ur = k.reference.input(i, nu);
                rhs[(u_var(i, c), 0)] -= 2.0 * (0..nu).map(|t| k.pb.r[c * nu + t] * (k.u[i * nu + t] - ur[t])).sum::<f64>();
            }
            for r in 0..d {
                for c in 0..d {
                    if let (Some(vr), Some(vc)) = (var(i, r), var(i, c)) {
                        kkt[(vr, vc)] += k.curv[i][r * d + c];
                    }
                }
            }
        }
        for i in 1..=n {
            let w = if i == n { &k.pb.p } else { &k.pb.q };
            let xr = k.reference.state(i, nx);
            for r in 0..nx {
                for c in 0..nx {
                    kkt[(x_var(i, r), x_var(i, c))] += 2.0 * w[r * nx + c];
                    rhs[(x_var(i, r), 0)] -= 2.0 * w[r * nx + c] * (k.x[i * nx + c] - xr[c]);
                }
            }
        }
        let mut put = |row: usize, col: usize, v: f64| {
            kkt[(nvar + row, col)] = v;
            kkt[(col, nvar + row)] = v;
        };
        for i in 0..n {
            for r in 0..nx {
                put(i * nx + r, x_var(i + 1, r), 1.0);
                (0..nu).for_each(|c| put(i * nx + r, u_var(i, c), -k.b[i][r * nu + c]));
                if i > 0 {
                    (0..nx).for_each(|c| put(i * nx + r, x_var(i, c), -k.a[i][r * nx + c]));
                }
            }
        }
        for (j, &v) in fixed.iter().enumerate() {
            put(n * nx + j, v, 1.0);
        }
        for i in 0..n {
            for r in 0..nx {
                rhs[(nvar + i * nx + r, 0)] = k.f[i][r] - k.x[(i + 1) * nx + r];
            }
        }
        for (j, &(_, step)) in fixed_steps.iter().enumerate() {
            rhs[(nvar + n * nx + j, 0)] = step;
        }
        let sol = kkt.partial_piv_lu().solve(&rhs);
        let column = |range: std::ops::Range<usize>| range.map(|i| sol[(i, 0)]).collect::<Vec<f64>>();
        (column(0..nvar), column(nvar..nvar + n * nx), column(nvar + n * nx..nvar + neq))
    }

    fn newton(k: &Case, pinned: &[bool]) -> Option<NewtonStep> {
        let qp = NextQp { x: &k.x, u: &k.u, a: &k.a, b: &k.b, f: &k.f, curvature: Some(&k.curv), pinned };
        let bounds = |_: usize, c: usize| (k.pb.x_min[c], k.pb.x_max[c]);
        newton_step(&k.pb, &qp, &k.reference, bounds, |_: &[f64]| true)
    }

    /// Largest difference relative to the larger vector's ∞-norm.
    fn relative_gap(a: &[f64], b: &[f64]) -> f64 {
        let diff = a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        diff / inf_norm(a).max(inf_norm(b)).max(1e-300)
    }

    #[test]
    fn the_recursions_plan_and_multipliers_are_those_of_a_dense_kkt_solve() {
        let k = case();
        let (nx, nu, n) = (3, 2, 6);
        let (step, duals, _) = dense_kkt(&k, &[]);
        let s = newton(&k, &[false; 12]).expect("a convex problem with inactive bounds");
        let plan: Vec<f64> = (0..n * nu).map(|i| k.u[i] + step[i]).chain((0..n * nx).map(|i| k.x[nx + i] + step[n * nu + i])).collect();
        assert!(relative_gap(&s.z, &plan) <= 1e-12, "{}", relative_gap(&s.z, &plan));
        assert!(relative_gap(&s.dyn_duals, &duals) <= 1e-10, "{}", relative_gap(&s.dyn_duals, &duals));
        assert!(s.input_active.iter().all(Option::is_none) && s.max_bound_dual == 0.0);
        // Negative control: multipliers of the other sign are far off.
        let flipped: Vec<f64> = duals.iter().map(|v| -v).collect();
        assert!(relative_gap(&s.dyn_duals, &flipped) > 0.5);
    }

    #[test]
    fn a_pinned_inputs_plan_sits_on_its_bound_with_its_multiplier() {
        let v = 2 * 2;
        let mut k = case();
        k.pb.r[0] = 50.0;
        for s in (0..6).filter(|s| 2 * s != v) {
            k.u[2 * s] = 0.0;
        }
        k.u[v] = 1.0;
        k.pb.u_max[0] = 1.0;
        let mut u_ref = vec![0.0; 12];
        u_ref[v] = 20.0;
        k.reference = Reference::new(&k.pb, &[1.0, 2.0, 0.5], Some(&u_ref)).unwrap();
        let (step, duals, fixed) = dense_kkt(&k, &[v]);
        let mut pinned = [false; 12];
        pinned[v] = true;
        let s = newton(&k, &pinned).expect("held at its upper bound with a positive multiplier");
        assert_eq!(s.z[v], 1.0);
        assert_eq!(s.input_active[v], Some(1.0));
        // Pinned within AT_BOUND of its bound, the input moves onto it and the states follow:
        // the dense solve with that input's step fixed at the gap.
        let mut off = k.clone();
        off.u[v] = 1.0 - 1e-7;
        let (step_off, duals_off, _) = dense_kkt_fixed(&off, &[(v, 1e-7)]);
        let s_off = newton(&off, &pinned).expect("still held at its bound");
        assert_eq!(s_off.z[v], 1.0);
        let plan: Vec<f64> = (0..18).map(|i| off.x[3 + i] + step_off[12 + i]).collect();
        assert!(relative_gap(&s_off.z[12..], &plan) <= 1e-12, "{}", relative_gap(&s_off.z[12..], &plan));
        assert!(relative_gap(&s_off.dyn_duals, &duals_off) <= 1e-10);
        // Held far off its bound (where a shortened line search left it), it moves onto it just
        // the same: the dense solve with the gap 0.3 fixed.
        let mut far = k.clone();
        far.u[v] = 0.7;
        let (step_far, duals_far, _) = dense_kkt_fixed(&far, &[(v, 0.3)]);
        let s_far = newton(&far, &pinned).expect("held at its bound from 0.3 below it");
        assert_eq!(s_far.z[v], 1.0);
        let plan_far: Vec<f64> = (0..18).map(|i| far.x[3 + i] + step_far[12 + i]).collect();
        assert!(relative_gap(&s_far.z[12..], &plan_far) <= 1e-12, "{}", relative_gap(&s_far.z[12..], &plan_far));
        assert!(relative_gap(&s_far.dyn_duals, &duals_far) <= 1e-10);
        // Negative control: the same step with the input left where it was misses the states.
        let (step_stay, _, _) = dense_kkt(&off, &[v]);
        let stay: Vec<f64> = (0..18).map(|i| off.x[3 + i] + step_stay[12 + i]).collect();
        assert!(relative_gap(&s_off.z[12..], &stay) > 1e-9);
        assert!((s.max_bound_dual - fixed[0].abs()).abs() <= 1e-9 * fixed[0].abs(), "{} vs {}", s.max_bound_dual, fixed[0]);
        assert!(relative_gap(&s.dyn_duals, &duals) <= 1e-10);
        assert!(relative_gap(&s.z[12..], &(0..18).map(|i| k.x[3 + i] + step[12 + i]).collect::<Vec<_>>()) <= 1e-12);
    }

    fn inf_norm(v: &[f64]) -> f64 {
        v.iter().fold(0.0, |m, x| m.max(x.abs()))
    }

    #[test]
    fn the_certificate_is_the_newton_step_of_a_dense_kkt_solve() {
        let k = case();
        let (step, _) = dense_step(&k, &[]);
        let cert = certificate(&k, &[false; 12]).expect("a convex problem with inactive bounds");
        assert!((cert - inf_norm(&step)).abs() <= 1e-10 * inf_norm(&step), "{cert} vs {}", inf_norm(&step));
        // Negative control: without the curvature the step differs.
        let gauss_newton = NextQp { x: &k.x, u: &k.u, a: &k.a, b: &k.b, f: &k.f, curvature: None, pinned: &[false; 12] };
        let bounds = |_: usize, c: usize| (k.pb.x_min[c], k.pb.x_max[c]);
        let other = next_step_size(&k.pb, &gauss_newton, &k.reference, bounds, |_: &[f64]| true).unwrap();
        assert!((other - cert).abs() > 1e-6 * cert);
    }

    #[test]
    fn a_pinned_input_counts_only_where_its_bound_multiplier_has_the_right_sign() {
        // Input 0 of stage 2 sits on a bound (the other stages' input 0 well inside it) and its
        // own reference pulls it upwards: held at an upper bound the certificate is the dense
        // step with it fixed; held at a lower bound its multiplier would be negative and the
        // certificate says nothing.
        let v = 2 * 2;
        for upper in [true, false] {
            let mut k = case();
            // A stiff input 0 (R₀₀ = 50) at its reference 0 elsewhere, so that it barely moves there.
            k.pb.r[0] = 50.0;
            for s in (0..6).filter(|s| 2 * s != v) {
                k.u[2 * s] = 0.0;
            }
            k.u[v] = if upper { 1.0 } else { -1.0 };
            if upper {
                k.pb.u_max[0] = 1.0;
            } else {
                k.pb.u_min[0] = -1.0;
            }
            let mut u_ref = vec![0.0; 12];
            u_ref[v] = 20.0;
            k.reference = Reference::new(&k.pb, &[1.0, 2.0, 0.5], Some(&u_ref)).unwrap();
            let (step, multiplier) = dense_step(&k, &[v]);
            let mut pinned = [false; 12];
            pinned[v] = true;
            let cert = certificate(&k, &pinned);
            if upper {
                assert!(multiplier[0] > 0.0);
                let c = cert.expect("the upper bound holds the input with a positive multiplier");
                assert!((c - inf_norm(&step)).abs() <= 1e-10 * c, "{c} vs {}", inf_norm(&step));
            } else {
                assert_eq!(cert, None);
            }
        }
    }

    #[test]
    fn a_step_that_would_cross_a_bound_is_not_certified() {
        let mut k = case();
        let (step, _) = dense_step(&k, &[]);
        let (i, _) = step[..12].iter().enumerate().max_by(|a, b| a.1.abs().total_cmp(&b.1.abs())).unwrap();
        let c = i % 2;
        // A bound halfway along the largest input move, on its side.
        let bound = k.u[i] + 0.5 * step[i];
        let room = (0..6).all(|s| if step[i] > 0.0 { k.u[2 * s + c] < bound } else { k.u[2 * s + c] > bound });
        assert!(room, "the test's bound must leave the current inputs inside");
        if step[i] > 0.0 {
            k.pb.u_max[c] = bound;
        } else {
            k.pb.u_min[c] = bound;
        }
        assert_eq!(certificate(&k, &[false; 12]), None);
        // States: a box the step leaves.
        let mut k = case();
        k.pb.x_max[0] = k.x.iter().step_by(3).fold(f64::NEG_INFINITY, |m, v| m.max(*v)) + 1e-3;
        let (step, _) = dense_step(&k, &[]);
        let leaves = (1..=6).any(|s| k.x[3 * s] + step[12 + 3 * (s - 1)] >= k.pb.x_max[0]);
        assert_eq!(certificate(&k, &[false; 12]).is_none(), leaves);
        assert!(leaves, "the test's box must be left by the step");
    }
}
