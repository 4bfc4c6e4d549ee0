//! The prediction model f̂(x, u) = f(x, u) + g(x, u) and its derivatives, evaluated a whole
//! horizon at a time (one call into a Python or CasADi system per quantity and SQP iteration).

use super::tuning::DIFFERENCE_STEP;
use crate::lssvr::Expansion;
use crate::systems::{default_rollout, Dynamics, ModelResult};

/// What the SQP needs of a compensator g: z = (x, u) ∈ R^dim → R^n_outputs, at the points `zs`
/// (row-major N × dim, one per stage). Errors are messages (from user code, or the model's
/// own checks) for the caller to report; implementations write every entry of their outputs.
pub trait Compensator: Send + Sync {
    fn dim(&self) -> usize;
    fn n_outputs(&self) -> usize;
    /// g at every row of `zs` into `out` (N × n_outputs).
    fn eval_stages(&self, zs: &[f64], out: &mut [f64]) -> ModelResult;
    /// ∂g/∂z at every row into `jac` (N × n_outputs × dim) and, with weights `ys`
    /// (N × n_outputs), Σᵣ yᵣ ∇²gᵣ into `h` (N × dim²); the weights come only where
    /// [`Compensator::has_second_derivatives`].
    fn derivatives_stages(&self, zs: &[f64], jac: &mut [f64], hessian: Option<(&[f64], &mut [f64])>) -> ModelResult;
    /// Whether [`Compensator::derivatives_stages`] can give the weighted Hessian.
    fn has_second_derivatives(&self) -> bool;
}

/// The LSSVR family's kernel expansion, evaluated natively (one kernel row per stage for the
/// Jacobian and the curvature together), on one thread: split across two by rayon, the stages'
/// derivatives ran 1.5× faster back to back (benches/lssvr.rs `compensator_stages`), but inside
/// a solve, between QPs, waking the threads cost more than that (docs/performance.md, "The
/// compensated solve").
impl Compensator for Expansion<'_> {
    fn dim(&self) -> usize {
        Expansion::dim(self)
    }
    fn n_outputs(&self) -> usize {
        Expansion::n_outputs(self)
    }
    fn eval_stages(&self, zs: &[f64], out: &mut [f64]) -> ModelResult {
        let (d, m) = (Expansion::dim(self), Expansion::n_outputs(self));
        for (z, o) in zs.chunks_exact(d).zip(out.chunks_exact_mut(m)) {
            self.predict_into(z, o).map_err(|e| format!("compensator: {e}"))?;
        }
        Ok(())
    }
    fn derivatives_stages(&self, zs: &[f64], jac: &mut [f64], hessian: Option<(&[f64], &mut [f64])>) -> ModelResult {
        let (d, m) = (Expansion::dim(self), Expansion::n_outputs(self));
        let mut hessian = hessian;
        for (i, (z, j)) in zs.chunks_exact(d).zip(jac.chunks_exact_mut(m * d)).enumerate() {
            let y = hessian.as_ref().map(|(ys, _)| &ys[i * m..(i + 1) * m]);
            let (gj, gh) = self.derivatives(z, y).map_err(|e| format!("compensator: {e}"))?;
            j.copy_from_slice(&gj);
            if let (Some(gh), Some((_, h))) = (gh, hessian.as_mut()) {
                h[i * d * d..(i + 1) * d * d].copy_from_slice(&gh);
            }
        }
        Ok(())
    }
    fn has_second_derivatives(&self) -> bool {
        true
    }
}

/// f + g, with g any [`Compensator`] over z = (x, u) with nx outputs.
pub struct Compensated<'a> {
    pub system: &'a (dyn Dynamics + Sync),
    pub compensator: Option<&'a dyn Compensator>,
}

impl<'a> Compensated<'a> {
    /// Checks that g maps (x, u) ∈ R^{nx+nu} to R^{nx}.
    pub fn new(system: &'a (dyn Dynamics + Sync), compensator: Option<&'a dyn Compensator>) -> Result<Self, String> {
        if let Some(g) = compensator {
            let (nx, nu) = (system.nx(), system.nu());
            if g.dim() != nx + nu || g.n_outputs() != nx {
                return Err(format!(
                    "compensator: maps {} inputs to {} outputs, but the system needs (x, u) ∈ R^{} → R^{}",
                    g.dim(),
                    g.n_outputs(),
                    nx + nu,
                    nx
                ));
            }
        }
        Ok(Self { system, compensator })
    }

    /// The stages' points z = (x, u), row-major N × (nx + nu).
    fn points(&self, xs: &[f64], us: &[f64]) -> Vec<f64> {
        let (nx, nu) = (self.nx(), self.nu());
        xs.chunks_exact(nx).zip(us.chunks_exact(nu)).flat_map(|(x, u)| x.iter().chain(u).copied()).collect()
    }

    /// `out` holds f at the stages (N × nx): checked, then g added and checked.
    fn compensate(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        check(out, "f(x, u)")?;
        let Some(g) = self.compensator else { return Ok(()) };
        let mut gz = vec![0.0; out.len()];
        g.eval_stages(&self.points(xs, us), &mut gz)?;
        out.iter_mut().zip(gz).for_each(|(o, v)| *o += v);
        check(out, "f(x, u) + g(x, u)")
    }
}

/// The per-point methods are one stage of the batched ones (the SQP asks for those alone), except
/// `step`, which the rollout calls: f + g at one point, checked as `step_stages` checks.
impl Dynamics for Compensated<'_> {
    fn nx(&self) -> usize {
        self.system.nx()
    }
    fn nu(&self) -> usize {
        self.system.nu()
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult {
        self.system.step(x, u, out)?;
        self.compensate(x, u, out)
    }
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
        self.derivatives_stages(x, u, a, b, None)
    }
    fn weighted_hessian(&self, x: &[f64], u: &[f64], y: &[f64], out: &mut [f64]) -> ModelResult {
        let (nx, nu) = (self.nx(), self.nu());
        let (mut a, mut b) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
        self.derivatives_stages(x, u, &mut a, &mut b, Some((y, out)))
    }
    fn step_stages(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        self.system.step_stages(xs, us, out)?;
        self.compensate(xs, us, out)
    }
    /// The system's curvature plus the compensator's, Σᵣ yᵣ ∇²gᵣ (without g's, the SQP on f + g
    /// fell back to linear convergence: 12–20 QPs per closed-loop step instead of 2–3).
    fn derivatives_stages(
        &self,
        xs: &[f64],
        us: &[f64],
        a: &mut [f64],
        b: &mut [f64],
        hessian: Option<(&[f64], &mut [f64])>,
    ) -> ModelResult {
        let (nx, nu) = (self.nx(), self.nu());
        let mut hessian = hessian;
        match &mut hessian {
            Some((ys, h)) => self.system.derivatives_stages(xs, us, a, b, Some((ys, &mut **h)))?,
            None => self.system.derivatives_stages(xs, us, a, b, None)?,
        }
        if let Some(g) = self.compensator {
            let (n, d) = (xs.len() / nx, nx + nu);
            let mut jac = vec![0.0; n * nx * d];
            let mut gh = vec![0.0; if hessian.is_some() { n * d * d } else { 0 }];
            let points = self.points(xs, us);
            match hessian.as_ref().map(|(ys, _)| *ys) {
                Some(ys) if g.has_second_derivatives() => g.derivatives_stages(&points, &mut jac, Some((ys, gh.as_mut_slice())))?,
                Some(ys) => {
                    g.derivatives_stages(&points, &mut jac, None)?;
                    differenced_hessian(g, &points, ys, &mut gh)?;
                }
                None => g.derivatives_stages(&points, &mut jac, None)?,
            }
            for i in 0..n {
                let (ai, bi) = (&mut a[i * nx * nx..(i + 1) * nx * nx], &mut b[i * nx * nu..(i + 1) * nx * nu]);
                let ji = &jac[i * nx * d..(i + 1) * nx * d];
                for r in 0..nx {
                    for k in 0..nx {
                        ai[r * nx + k] += ji[r * d + k];
                    }
                    for k in 0..nu {
                        bi[r * nu + k] += ji[r * d + nx + k];
                    }
                }
            }
            if let Some((_, h)) = hessian.as_mut() {
                h.iter_mut().zip(&gh).for_each(|(o, v)| *o += v);
            }
        }
        if let Some((_, h)) = &hessian {
            check(h, "the weighted Hessian")?;
        }
        check(a, "∂f/∂x")?;
        check(b, "∂f/∂u")
    }
    fn has_second_derivatives(&self) -> bool {
        self.system.has_second_derivatives()
    }
    fn is_affine(&self) -> bool {
        self.system.is_affine() && self.compensator.is_none()
    }
    fn rollout(&self, x0: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        if self.compensator.is_some() {
            return default_rollout(self, x0, us, out);
        }
        self.system.rollout(x0, us, out)?;
        check(out, "f(x, u)")
    }
}

/// Σᵣ yᵣ ∇²gᵣ at every row of `zs` into `h` (N × dim²), by central differences of g's Jacobians
/// (all N · 2 dim points in one call) and symmetrised: the curvature of a compensator that gives
/// none. Without g's curvature the SQP on the paper's problem with an LSSVR behind a Python
/// wrapper stopped at max_iter from every start tried, with f's curvature alone as with
/// Gauss–Newton; with it, it converges as on the native path.
fn differenced_hessian(g: &dyn Compensator, zs: &[f64], ys: &[f64], h: &mut [f64]) -> ModelResult {
    let (d, m) = (g.dim(), g.n_outputs());
    let n = zs.len() / d;
    // Rows (i, k, ±): stage i's point moved along coordinate k; `widths` the exact z⁺ − z⁻.
    let mut points = Vec::with_capacity(n * 2 * d * d);
    let mut widths = Vec::with_capacity(n * d);
    for z in zs.chunks_exact(d) {
        for k in 0..d {
            let step = DIFFERENCE_STEP * z[k].abs().max(1.0);
            let (plus, minus) = (z[k] + step, z[k] - step);
            for v in [plus, minus] {
                points.extend(z.iter().enumerate().map(|(c, &zc)| if c == k { v } else { zc }));
            }
            widths.push(plus - minus);
        }
    }
    let mut jac = vec![0.0; n * 2 * d * m * d];
    g.derivatives_stages(&points, &mut jac, None)?;
    let block = m * d;
    for i in 0..n {
        let (y, hi) = (&ys[i * m..(i + 1) * m], &mut h[i * d * d..(i + 1) * d * d]);
        for k in 0..d {
            let row = (i * d + k) * 2;
            let (plus, minus) = (&jac[row * block..(row + 1) * block], &jac[(row + 1) * block..(row + 2) * block]);
            for a in 0..d {
                // ∂/∂z_k of (Jᵀy)_a = Σᵣ yᵣ ∂gᵣ/∂z_a
                let change: f64 = (0..m).map(|r| y[r] * (plus[r * d + a] - minus[r * d + a])).sum();
                hi[a * d + k] = change / widths[i * d + k];
            }
        }
        for a in 0..d {
            for b in 0..a {
                let mean = 0.5 * (hi[a * d + b] + hi[b * d + a]);
                hi[a * d + b] = mean;
                hi[b * d + a] = mean;
            }
        }
    }
    Ok(())
}

fn check(v: &[f64], what: &str) -> ModelResult {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(format!("{what} returned NaN or infinite values").into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lssvr::{Kernel, Lssvr, LssvrParams, Rows};
    use crate::mpc::test_cases::Lcg;
    use crate::systems::Unicycle;

    /// An LSSVR of z ∈ R⁵ with 3 outputs, fit to smooth targets.
    fn fitted() -> Lssvr {
        let mut rng = Lcg::new(7);
        let z: Vec<f64> = (0..60 * 5).map(|_| 2.0 * rng.next()).collect();
        let y: Vec<f64> = z.chunks_exact(5).flat_map(|p| [p[3] * p[2].cos(), p[0] * p[4], (p[1] - p[3]).sin()]).collect();
        let params = LssvrParams::new(Kernel::new("rbf", 0.3).unwrap(), 1e3, true).unwrap();
        Lssvr::fit(params, Rows::new("X", &z, 60, 5).unwrap(), Rows::new("Y", &y, 60, 3).unwrap()).unwrap()
    }

    /// The expansion with its second derivatives hidden.
    struct FirstOrder<'a>(Expansion<'a>);

    impl Compensator for FirstOrder<'_> {
        fn dim(&self) -> usize {
            Compensator::dim(&self.0)
        }
        fn n_outputs(&self) -> usize {
            Compensator::n_outputs(&self.0)
        }
        fn eval_stages(&self, zs: &[f64], out: &mut [f64]) -> ModelResult {
            self.0.eval_stages(zs, out)
        }
        fn derivatives_stages(&self, zs: &[f64], jac: &mut [f64], _: Option<(&[f64], &mut [f64])>) -> ModelResult {
            self.0.derivatives_stages(zs, jac, None)
        }
        fn has_second_derivatives(&self) -> bool {
            false
        }
    }

    #[test]
    fn differenced_jacobians_give_the_expansions_weighted_hessian() {
        let model = fitted();
        let (exact, first) = (model.expansion(), FirstOrder(model.expansion()));
        let sys = Unicycle::new(0.2, 0.0).unwrap();
        let (n, mut rng) = (4, Lcg::new(3));
        let xs: Vec<f64> = (0..n * 3).map(|_| rng.next()).collect();
        let us: Vec<f64> = (0..n * 2).map(|_| rng.next()).collect();
        let ys: Vec<f64> = (0..n * 3).map(|_| 3.0 * rng.next()).collect();
        let run = |g: &dyn Compensator| {
            let model = Compensated::new(&sys, Some(g)).unwrap();
            let (mut a, mut b, mut h) = (vec![0.0; n * 9], vec![0.0; n * 6], vec![0.0; n * 25]);
            model.derivatives_stages(&xs, &us, &mut a, &mut b, Some((&ys, &mut h))).unwrap();
            (a, b, h)
        };
        let ((a1, b1, h1), (a2, b2, h2)) = (run(&exact), run(&first));
        assert_eq!((a1, b1), (a2, b2));
        let scale = h1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let worst = h1.iter().zip(&h2).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(scale > 0.1 && worst < 1e-7 * scale, "differenced Hessian off by {worst:e} (scale {scale:e})");
        // Negative control: the system's curvature alone (g's left out) is far from it.
        let mut f_only = vec![0.0; n * 25];
        let (mut a, mut b) = (vec![0.0; n * 9], vec![0.0; n * 6]);
        sys.derivatives_stages(&xs, &us, &mut a, &mut b, Some((&ys, &mut f_only))).unwrap();
        let gap = h1.iter().zip(&f_only).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(gap > 1e-2 * scale);
    }

    #[test]
    fn the_per_point_methods_of_f_plus_g_are_one_stage_of_the_batched_ones() {
        let g = fitted();
        let e = g.expansion();
        let sys = Unicycle::new(0.2, 0.0).unwrap();
        let model = Compensated::new(&sys, Some(&e)).unwrap();
        let (n, mut rng) = (3, Lcg::new(5));
        let xs: Vec<f64> = (0..n * 3).map(|_| rng.next()).collect();
        let us: Vec<f64> = (0..n * 2).map(|_| rng.next()).collect();
        let ys: Vec<f64> = (0..n * 3).map(|_| rng.next()).collect();
        let mut f = vec![0.0; n * 3];
        model.step_stages(&xs, &us, &mut f).unwrap();
        let (mut a, mut b, mut h) = (vec![0.0; n * 9], vec![0.0; n * 6], vec![0.0; n * 25]);
        model.derivatives_stages(&xs, &us, &mut a, &mut b, Some((&ys, &mut h))).unwrap();
        for i in 0..n {
            let (x, u, y) = (&xs[i * 3..(i + 1) * 3], &us[i * 2..(i + 1) * 2], &ys[i * 3..(i + 1) * 3]);
            let (mut fi, mut ai, mut bi, mut hi) = (vec![0.0; 3], vec![0.0; 9], vec![0.0; 6], vec![0.0; 25]);
            model.step(x, u, &mut fi).unwrap();
            model.jacobians(x, u, &mut ai, &mut bi).unwrap();
            model.weighted_hessian(x, u, y, &mut hi).unwrap();
            assert_eq!(fi, f[i * 3..(i + 1) * 3]);
            assert_eq!((ai, bi), (a[i * 9..(i + 1) * 9].to_vec(), b[i * 6..(i + 1) * 6].to_vec()));
            assert_eq!(hi, h[i * 25..(i + 1) * 25]);
        }
        // g is in them: f alone differs.
        let mut f_only = vec![0.0; 3];
        sys.step(&xs[..3], &us[..2], &mut f_only).unwrap();
        assert_ne!(f_only, f[..3]);
    }

    #[test]
    fn a_compensator_of_the_wrong_shape_is_refused() {
        let model = fitted();
        let e = model.expansion();
        let planar = crate::systems::LinearSystem::new(vec![1.0, 0.0, 0.0, 1.0], 2, vec![1.0, 1.0], 1).unwrap();
        let err = Compensated::new(&planar, Some(&e)).err().unwrap();
        assert!(err.starts_with("compensator: maps 5 inputs to 3 outputs"), "{err}");
    }
}
