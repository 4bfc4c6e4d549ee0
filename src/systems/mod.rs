//! Discrete-time systems x⁺ = f(x, u) with their Jacobians: the `Dynamics` trait, the paper's
//! unicycle and linear systems. (Systems written in Python live in `src/python`.)

use crate::error::BoundsError;

type Result<T> = std::result::Result<T, BoundsError>;

/// A discrete-time system x⁺ = f(x, u) with its Jacobians.
pub trait Dynamics: Send + Sync {
    fn nx(&self) -> usize;
    fn nu(&self) -> usize;
    /// f(x, u) into `out` (length nx). Inputs have the right lengths (checked by callers);
    /// an error (a user-written system that failed) is a message for the caller to report.
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> std::result::Result<(), String>;
    /// ∂f/∂x (row-major nx × nx) into `a` and ∂f/∂u (row-major nx × nu) into `b`.
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> std::result::Result<(), String>;
    /// Σᵣ yᵣ ∇²fᵣ with respect to (x, u), row-major (nx+nu)², into `out`; false when the
    /// system has no second derivatives (the MPC then uses the Gauss–Newton model).
    fn weighted_hessian(&self, _x: &[f64], _u: &[f64], _y: &[f64], _out: &mut [f64]) -> bool {
        false
    }
}

/// The paper's unicycle (24): x = (r^x, r^y, θ), u = (v, ω),
/// x⁺ = x + T [(1 + δ) v cos θ, v sin θ, ω]. δ = 0 is the nominal model f.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Unicycle {
    pub dt: f64,
    pub delta: f64,
}

impl Unicycle {
    pub fn new(dt: f64, delta: f64) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(BoundsError::invalid("dt", format!("must be finite and > 0, got {dt}")));
        }
        if !delta.is_finite() {
            return Err(BoundsError::invalid("delta", format!("must be finite, got {delta}")));
        }
        Ok(Self { dt, delta })
    }
}

impl Dynamics for Unicycle {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> std::result::Result<(), String> {
        let (s, c) = x[2].sin_cos();
        out[0] = x[0] + self.dt * (1.0 + self.delta) * u[0] * c;
        out[1] = x[1] + self.dt * u[0] * s;
        out[2] = x[2] + self.dt * u[1];
        Ok(())
    }
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> std::result::Result<(), String> {
        let (s, c) = x[2].sin_cos();
        let (t, k) = (self.dt, 1.0 + self.delta);
        a.copy_from_slice(&[1.0, 0.0, -t * k * u[0] * s, 0.0, 1.0, t * u[0] * c, 0.0, 0.0, 1.0]);
        b.copy_from_slice(&[t * k * c, 0.0, t * s, 0.0, 0.0, t]);
        Ok(())
    }
    fn weighted_hessian(&self, x: &[f64], u: &[f64], y: &[f64], out: &mut [f64]) -> bool {
        // Only f₀ = … + T k v cos θ and f₁ = … + T v sin θ are curved, in (θ, v).
        let (s, c) = x[2].sin_cos();
        let (t, k, v) = (self.dt, 1.0 + self.delta, u[0]);
        out.fill(0.0);
        let (th, vv) = (2, 3);
        out[th * 5 + th] = -t * v * (y[0] * k * c + y[1] * s);
        let cross = t * (-y[0] * k * s + y[1] * c);
        out[th * 5 + vv] = cross;
        out[vv * 5 + th] = cross;
        true
    }
}

/// x⁺ = A x + B u.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearSystem {
    nx: usize,
    nu: usize,
    a: Vec<f64>,
    b: Vec<f64>,
}

impl LinearSystem {
    /// `a` row-major nx × nx, `b` row-major nx × nu.
    pub fn new(a: Vec<f64>, nx: usize, b: Vec<f64>, nu: usize) -> Result<Self> {
        if nx == 0 || a.len() != nx * nx {
            return Err(BoundsError::invalid("A", format!("must be square and non-empty, got {} entries for nx = {nx}", a.len())));
        }
        if b.len() != nx * nu || nu == 0 {
            return Err(BoundsError::invalid("B", format!("must be {nx}×m with m ≥ 1, got {} entries", b.len())));
        }
        if a.iter().chain(&b).any(|v| !v.is_finite()) {
            return Err(BoundsError::invalid("A", "A and B must be finite"));
        }
        Ok(Self { nx, nu, a, b })
    }
}

impl Dynamics for LinearSystem {
    fn nx(&self) -> usize {
        self.nx
    }
    fn nu(&self) -> usize {
        self.nu
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> std::result::Result<(), String> {
        for i in 0..self.nx {
            let ax: f64 = (0..self.nx).map(|k| self.a[i * self.nx + k] * x[k]).sum();
            let bu: f64 = (0..self.nu).map(|k| self.b[i * self.nu + k] * u[k]).sum();
            out[i] = ax + bu;
        }
        Ok(())
    }
    fn jacobians(&self, _x: &[f64], _u: &[f64], a: &mut [f64], b: &mut [f64]) -> std::result::Result<(), String> {
        a.copy_from_slice(&self.a);
        b.copy_from_slice(&self.b);
        Ok(())
    }
}
