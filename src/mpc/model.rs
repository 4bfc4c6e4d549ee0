//! The prediction model f̂(x, u) = f(x, u) + g(x, u) and its derivatives, evaluated a whole
//! horizon at a time (one call into a Python or CasADi system per quantity and SQP iteration).

use crate::lssvr::Expansion;
use crate::systems::{Dynamics, ModelResult};

/// What the MPC needs of a prediction model. Stage arrays are row-major: `xs` N × nx, `us` N × nu.
/// Errors are messages from user code.
pub trait PredictionModel {
    fn nx(&self) -> usize;
    fn nu(&self) -> usize;
    /// f̂ at every stage into `out` (N × nx).
    fn eval_stages(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult;
    /// ∂f̂/∂x (N × nx × nx) and ∂f̂/∂u (N × nx × nu) at every stage and, with multipliers `ys`
    /// (N × nx), Σᵣ yᵣ ∇²f̂ᵣ over (x, u) into `h` (N × (nx+nu)²); the Hessian only where
    /// [`PredictionModel::has_second_derivatives`].
    fn derivatives_stages(
        &self,
        xs: &[f64],
        us: &[f64],
        a: &mut [f64],
        b: &mut [f64],
        hessian: Option<(&[f64], &mut [f64])>,
    ) -> ModelResult;
    /// Whether the Hessian blocks of [`PredictionModel::derivatives_stages`] are available.
    fn has_second_derivatives(&self) -> bool;
    /// f̂ is affine: the problem is one QP.
    fn is_affine(&self) -> bool;
    /// x̂₀ = x₀, x̂ᵢ₊₁ = f̂(x̂ᵢ, uᵢ) into `out` ((N+1) × nx).
    fn rollout(&self, x0: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult;
}

/// f + g, with g an LSSVR expansion over z = (x, u) with nx outputs.
pub struct Compensated<'a> {
    pub system: &'a dyn Dynamics,
    pub compensator: Option<Expansion<'a>>,
}

impl<'a> Compensated<'a> {
    /// Checks that g maps (x, u) ∈ R^{nx+nu} to R^{nx}.
    pub fn new(system: &'a dyn Dynamics, compensator: Option<Expansion<'a>>) -> Result<Self, String> {
        if let Some(g) = &compensator {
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

    fn add_compensation(&self, g: &Expansion<'_>, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult {
        let z: Vec<f64> = x.iter().chain(u).copied().collect();
        let gz = g.predict_one(&z).map_err(|e| format!("compensator: {e}"))?;
        out.iter_mut().zip(gz).for_each(|(o, v)| *o += v);
        Ok(())
    }
}

impl PredictionModel for Compensated<'_> {
    fn nx(&self) -> usize {
        self.system.nx()
    }
    fn nu(&self) -> usize {
        self.system.nu()
    }
    fn eval_stages(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        self.system.step_stages(xs, us, out)?;
        check(out, "f(x, u)")?;
        if let Some(g) = &self.compensator {
            let (nx, nu) = (self.nx(), self.nu());
            for ((x, u), o) in xs.chunks_exact(nx).zip(us.chunks_exact(nu)).zip(out.chunks_exact_mut(nx)) {
                self.add_compensation(g, x, u, o)?;
            }
            check(out, "f(x, u) + g(x, u)")?;
        }
        Ok(())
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
        if let Some(g) = &self.compensator {
            // One kernel row per stage for g's Jacobian and, with multipliers, its curvature.
            let dd = (nx + nu) * (nx + nu);
            for i in 0..xs.len() / nx {
                let z: Vec<f64> = xs[i * nx..(i + 1) * nx].iter().chain(&us[i * nu..(i + 1) * nu]).copied().collect();
                let y = hessian.as_ref().map(|(ys, _)| &ys[i * nx..(i + 1) * nx]);
                let (jac, gh) = g.derivatives(&z, y).map_err(|e| format!("compensator: {e}"))?;
                let (ai, bi) = (&mut a[i * nx * nx..(i + 1) * nx * nx], &mut b[i * nx * nu..(i + 1) * nx * nu]);
                for r in 0..nx {
                    for k in 0..nx {
                        ai[r * nx + k] += jac[r * (nx + nu) + k];
                    }
                    for k in 0..nu {
                        bi[r * nu + k] += jac[r * (nx + nu) + nx + k];
                    }
                }
                if let (Some(gh), Some((_, h))) = (gh, hessian.as_mut()) {
                    h[i * dd..(i + 1) * dd].iter_mut().zip(gh).for_each(|(o, v)| *o += v);
                }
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
        let Some(g) = &self.compensator else {
            self.system.rollout(x0, us, out)?;
            return check(out, "f(x, u)");
        };
        let (nx, nu) = (self.nx(), self.nu());
        out[..nx].copy_from_slice(x0);
        for (i, u) in us.chunks_exact(nu).enumerate() {
            let (head, tail) = out.split_at_mut((i + 1) * nx);
            let x = &head[i * nx..];
            self.system.step(x, u, &mut tail[..nx])?;
            self.add_compensation(g, x, u, &mut tail[..nx])?;
        }
        check(out, "f(x, u) + g(x, u)")
    }
}

fn check(v: &[f64], what: &str) -> ModelResult {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(format!("{what} returned NaN or infinite values").into())
    }
}
