//! Discrete-time systems x⁺ = f(x, u) with their Jacobians: the `Dynamics` trait (which the MPC
//! solves on), the paper's unicycle and linear systems. (Systems written in Python live in
//! `src/python`.)

use crate::error::{BoundsError, ModelError};

type Result<T> = std::result::Result<T, BoundsError>;
/// The outcome of a model evaluation.
pub type ModelResult = std::result::Result<(), ModelError>;

/// A discrete-time model x⁺ = f(x, u) with its Jacobians and, optionally, second derivatives:
/// a system, or the prediction model f̂ = f + g the MPC solves on ([`crate::mpc::Compensated`]).
///
/// The per-point `step` and `jacobians` are required; the `*_stages` methods evaluate all N
/// stages of a horizon at once (`xs` row-major N × nx, `us` N × nu) and, like `rollout`, default
/// to loops over the per-point ones. A model whose evaluations are expensive to start (a Python
/// or CasADi system) or that adds a batched g overrides them, so that an SQP iteration costs one
/// call per quantity instead of N. Errors are messages from user code for the caller to report.
/// Thread safety is not asked here: the multistart, which shares one model between threads,
/// asks for `dyn Dynamics + Sync`.
pub trait Dynamics {
    fn nx(&self) -> usize;
    fn nu(&self) -> usize;
    /// f(x, u) into `out` (length nx). Inputs have the right lengths (checked by callers).
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult;
    /// ∂f/∂x (row-major nx × nx) into `a` and ∂f/∂u (row-major nx × nu) into `b`.
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult;
    /// Whether [`Dynamics::weighted_hessian`] is available (else the MPC uses Gauss–Newton).
    fn has_second_derivatives(&self) -> bool {
        false
    }
    /// f is affine in (x, u) (no curvature at all): the MPC is then one QP.
    fn is_affine(&self) -> bool {
        false
    }
    /// Σᵣ yᵣ ∇²fᵣ with respect to (x, u), row-major (nx+nu)², into `out`.
    fn weighted_hessian(&self, _x: &[f64], _u: &[f64], _y: &[f64], _out: &mut [f64]) -> ModelResult {
        Err(ModelError::Invalid("this system has no second derivatives".into()))
    }
    /// f at every stage into `out` (N × nx).
    fn step_stages(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        default_step_stages(self, xs, us, out)
    }
    /// The Jacobians of every stage into `a` (N × nx × nx) and `b` (N × nx × nu) and, with
    /// multipliers `ys` (N × nx), the weighted Hessians into `h` (N × (nx+nu)²), asked for only
    /// where [`Dynamics::has_second_derivatives`]: what an SQP iteration needs, in one call where
    /// the model can share the work.
    fn derivatives_stages(
        &self,
        xs: &[f64],
        us: &[f64],
        a: &mut [f64],
        b: &mut [f64],
        hessian: Option<(&[f64], &mut [f64])>,
    ) -> ModelResult {
        default_jacobians_stages(self, xs, us, a, b)?;
        match hessian {
            Some((ys, h)) => default_weighted_hessian_stages(self, xs, us, ys, h),
            None => Ok(()),
        }
    }
    /// x₀, f(x₀, u₀), … for the inputs `us` (N × nu) into `out` ((N+1) × nx).
    fn rollout(&self, x0: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        default_rollout(self, x0, us, out)
    }
}

/// Whether stage i (≥ 1) is evaluated at the same point as stage i − 1 (as in a cold start with
/// every state at x₀): its outputs are then copied instead of computed again.
fn same_as_previous(parts: &[(&[f64], usize)], i: usize) -> bool {
    i > 0 && parts.iter().all(|(v, w)| v[i * w..(i + 1) * w] == v[(i - 1) * w..i * w])
}

/// [`Dynamics::step_stages`] as a loop over [`Dynamics::step`].
pub fn default_step_stages<D: Dynamics + ?Sized>(sys: &D, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
    let (nx, nu) = (sys.nx(), sys.nu());
    for i in 0..xs.len() / nx {
        if same_as_previous(&[(xs, nx), (us, nu)], i) {
            out.copy_within((i - 1) * nx..i * nx, i * nx);
        } else {
            sys.step(&xs[i * nx..(i + 1) * nx], &us[i * nu..(i + 1) * nu], &mut out[i * nx..(i + 1) * nx])?;
        }
    }
    Ok(())
}

/// The Jacobians of every stage as a loop over [`Dynamics::jacobians`].
pub fn default_jacobians_stages<D: Dynamics + ?Sized>(sys: &D, xs: &[f64], us: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
    let (nx, nu) = (sys.nx(), sys.nu());
    let (sa, sb) = (nx * nx, nx * nu);
    for i in 0..xs.len() / nx {
        if same_as_previous(&[(xs, nx), (us, nu)], i) {
            a.copy_within((i - 1) * sa..i * sa, i * sa);
            b.copy_within((i - 1) * sb..i * sb, i * sb);
        } else {
            sys.jacobians(
                &xs[i * nx..(i + 1) * nx],
                &us[i * nu..(i + 1) * nu],
                &mut a[i * sa..(i + 1) * sa],
                &mut b[i * sb..(i + 1) * sb],
            )?;
        }
    }
    Ok(())
}

/// The weighted Hessians of every stage (`ys` N × nx) as a loop over
/// [`Dynamics::weighted_hessian`].
pub fn default_weighted_hessian_stages<D: Dynamics + ?Sized>(sys: &D, xs: &[f64], us: &[f64], ys: &[f64], out: &mut [f64]) -> ModelResult {
    let (nx, nu) = (sys.nx(), sys.nu());
    let dd = (nx + nu) * (nx + nu);
    for i in 0..xs.len() / nx {
        if same_as_previous(&[(xs, nx), (us, nu), (ys, nx)], i) {
            out.copy_within((i - 1) * dd..i * dd, i * dd);
        } else {
            let (x, u, y) = (&xs[i * nx..(i + 1) * nx], &us[i * nu..(i + 1) * nu], &ys[i * nx..(i + 1) * nx]);
            sys.weighted_hessian(x, u, y, &mut out[i * dd..(i + 1) * dd])?;
        }
    }
    Ok(())
}

/// [`Dynamics::rollout`] as a loop over [`Dynamics::step`].
pub fn default_rollout<D: Dynamics + ?Sized>(sys: &D, x0: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
    let nx = sys.nx();
    out[..nx].copy_from_slice(x0);
    for (i, u) in us.chunks_exact(sys.nu()).enumerate() {
        let (head, tail) = out.split_at_mut((i + 1) * nx);
        sys.step(&head[i * nx..], u, &mut tail[..nx])?;
    }
    Ok(())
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

    /// The exact state-Lipschitz constant L_f over |v| ≤ v_max: ∂f/∂x = I + a e₃ᵀ with a ⊥ e₃,
    /// ‖a‖ ≤ s = T v_max max(|1+δ|, 1), and ‖I + a e₃ᵀ‖₂ = (s + √(s² + 4)) / 2, attained at the
    /// worst θ. (A system-specific constant: the system owns it, the bounds only read it.)
    pub fn state_lipschitz(&self, v_max: f64) -> Result<f64> {
        if !(v_max.is_finite() && v_max >= 0.0) {
            return Err(BoundsError::invalid("v_max", format!("must be finite and >= 0, got {v_max}")));
        }
        let s = self.dt * v_max * (1.0 + self.delta).abs().max(1.0);
        Ok((s + (s * s + 4.0).sqrt()) / 2.0)
    }
}

impl Dynamics for Unicycle {
    fn nx(&self) -> usize {
        3
    }
    fn nu(&self) -> usize {
        2
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult {
        let (s, c) = x[2].sin_cos();
        out[0] = x[0] + self.dt * (1.0 + self.delta) * u[0] * c;
        out[1] = x[1] + self.dt * u[0] * s;
        out[2] = x[2] + self.dt * u[1];
        Ok(())
    }
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
        let (s, c) = x[2].sin_cos();
        let (t, k) = (self.dt, 1.0 + self.delta);
        a.copy_from_slice(&[1.0, 0.0, -t * k * u[0] * s, 0.0, 1.0, t * u[0] * c, 0.0, 0.0, 1.0]);
        b.copy_from_slice(&[t * k * c, 0.0, t * s, 0.0, 0.0, t]);
        Ok(())
    }
    fn has_second_derivatives(&self) -> bool {
        true
    }
    fn weighted_hessian(&self, x: &[f64], u: &[f64], y: &[f64], out: &mut [f64]) -> ModelResult {
        // Only f₀ = … + T k v cos θ and f₁ = … + T v sin θ are curved, in (θ, v).
        let (s, c) = x[2].sin_cos();
        let (t, k, v) = (self.dt, 1.0 + self.delta, u[0]);
        out.fill(0.0);
        let (th, vv) = (2, 3);
        out[th * 5 + th] = -t * v * (y[0] * k * c + y[1] * s);
        let cross = t * (-y[0] * k * s + y[1] * c);
        out[th * 5 + vv] = cross;
        out[vv * 5 + th] = cross;
        Ok(())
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
        for (arg, m) in [("A", &a), ("B", &b)] {
            if let Some(i) = m.iter().position(|v| !v.is_finite()) {
                return Err(BoundsError::invalid(arg, format!("contains NaN or infinite values (entry {i}, row-major)")));
            }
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
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult {
        for i in 0..self.nx {
            let ax: f64 = (0..self.nx).map(|k| self.a[i * self.nx + k] * x[k]).sum();
            let bu: f64 = (0..self.nu).map(|k| self.b[i * self.nu + k] * u[k]).sum();
            out[i] = ax + bu;
        }
        Ok(())
    }
    fn jacobians(&self, _x: &[f64], _u: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
        a.copy_from_slice(&self.a);
        b.copy_from_slice(&self.b);
        Ok(())
    }
    fn is_affine(&self) -> bool {
        true
    }
    fn has_second_derivatives(&self) -> bool {
        true
    }
    fn weighted_hessian(&self, _x: &[f64], _u: &[f64], _y: &[f64], out: &mut [f64]) -> ModelResult {
        out.fill(0.0);
        Ok(())
    }
}
