//! The prediction model f̂(x, u) = f(x, u) + g(x, u) and its Jacobians.

use crate::lssvr::Expansion;
use crate::systems::Dynamics;

/// What the MPC needs of a prediction model. Errors are messages from user code.
pub trait PredictionModel {
    fn nx(&self) -> usize;
    fn nu(&self) -> usize;
    fn eval(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> Result<(), String>;
    /// ∂f̂/∂x (row-major nx × nx) and ∂f̂/∂u (row-major nx × nu).
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> Result<(), String>;
    /// Σᵣ yᵣ ∇²f̂ᵣ over (x, u) into `out` ((nx+nu)², row-major); false if unavailable.
    fn weighted_hessian(&self, _x: &[f64], _u: &[f64], _y: &[f64], _out: &mut [f64]) -> bool {
        false
    }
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
}

impl PredictionModel for Compensated<'_> {
    fn nx(&self) -> usize {
        self.system.nx()
    }
    fn nu(&self) -> usize {
        self.system.nu()
    }
    fn eval(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> Result<(), String> {
        self.system.step(x, u, out)?;
        if let Some(g) = &self.compensator {
            let z: Vec<f64> = x.iter().chain(u).copied().collect();
            let gz = g.predict_one(&z).map_err(|e| format!("compensator: {e}"))?;
            out.iter_mut().zip(gz).for_each(|(o, v)| *o += v);
        }
        check(out, "f(x, u)")
    }
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> Result<(), String> {
        self.system.jacobians(x, u, a, b)?;
        if let Some(g) = &self.compensator {
            let (nx, nu) = (self.nx(), self.nu());
            let z: Vec<f64> = x.iter().chain(u).copied().collect();
            let jac = g.jacobian(&z).map_err(|e| format!("compensator: {e}"))?;
            for i in 0..nx {
                for k in 0..nx {
                    a[i * nx + k] += jac[i * (nx + nu) + k];
                }
                for k in 0..nu {
                    b[i * nu + k] += jac[i * (nx + nu) + nx + k];
                }
            }
        }
        check(a, "∂f/∂x")?;
        check(b, "∂f/∂u")
    }
    /// The system's curvature only: g is small and smooth, so its curvature is left to the
    /// Gauss–Newton part.
    fn weighted_hessian(&self, x: &[f64], u: &[f64], y: &[f64], out: &mut [f64]) -> bool {
        self.system.weighted_hessian(x, u, y, out) && out.iter().all(|v| v.is_finite())
    }
}

fn check(v: &[f64], what: &str) -> Result<(), String> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(format!("{what} returned NaN or infinite values"))
    }
}
