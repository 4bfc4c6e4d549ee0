//! The problem data of (11) and the iteration settings, validated on construction.

use faer::{Mat, Side};

use crate::error::MpcError;

type Result<T> = std::result::Result<T, MpcError>;

/// The largest weight entry: a cost ‖x‖²_W with entries of x up to 1e100 still fits in a double.
const MAX_WEIGHT: f64 = 1e100;

/// min Σᵢ₌₀^{N−1} ‖xᵢ − rᵢ‖²_Q + ‖uᵢ − u_refᵢ‖²_R + ‖x_N − r_N‖²_P over boxes on u and x, with an
/// optional terminal ellipsoid (x_N − r_N)ᵀP(x_N − r_N) ≤ α_v. Matrices are row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct MpcProblem {
    pub nx: usize,
    pub nu: usize,
    pub horizon: usize,
    pub q: Vec<f64>,
    pub r: Vec<f64>,
    pub p: Vec<f64>,
    pub u_min: Vec<f64>,
    pub u_max: Vec<f64>,
    pub x_min: Vec<f64>,
    pub x_max: Vec<f64>,
    pub terminal_alpha: Option<f64>,
}

/// The largest N·(n+m)² a problem may have (≈ 0.8 GB per stage array).
pub const MAX_STAGE_ENTRIES: f64 = 1e8;

fn sym_eigenvalues(arg: &'static str, m: &[f64], n: usize) -> Result<Vec<f64>> {
    if m.len() != n * n {
        return Err(MpcError::invalid(arg, format!("expected a {n}×{n} matrix, got {} entries", m.len())));
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(MpcError::invalid(arg, "contains NaN or infinite values"));
    }
    for i in 0..n {
        for j in 0..i {
            let (a, b) = (m[i * n + j], m[j * n + i]);
            if (a - b).abs() > 1e-10 * (1.0 + a.abs().max(b.abs())) {
                return Err(MpcError::invalid(arg, format!("must be symmetric: entry ({i}, {j}) is {a} but ({j}, {i}) is {b}")));
            }
        }
    }
    let mat = Mat::<f64>::from_fn(n, n, |i, j| m[i * n + j]);
    mat.self_adjoint_eigenvalues(Side::Lower).map_err(|e| MpcError::invalid(arg, format!("eigenvalues failed: {e:?}")))
}

fn check_bounds(lo_arg: &'static str, lo: &[f64], hi_arg: &'static str, hi: &[f64], n: usize) -> Result<()> {
    if lo.len() != n {
        return Err(MpcError::invalid(lo_arg, format!("expected {n} entries, got {}", lo.len())));
    }
    if hi.len() != n {
        return Err(MpcError::invalid(hi_arg, format!("expected {n} entries, got {}", hi.len())));
    }
    for i in 0..n {
        if lo[i].is_nan() || hi[i].is_nan() {
            return Err(MpcError::invalid(if lo[i].is_nan() { lo_arg } else { hi_arg }, format!("entry {i} is NaN")));
        }
        if lo[i] > hi[i] {
            return Err(MpcError::invalid(lo_arg, format!("entry {i} is {} > {hi_arg}[{i}] = {}", lo[i], hi[i])));
        }
        if lo[i] == f64::INFINITY || hi[i] == f64::NEG_INFINITY {
            return Err(MpcError::invalid(lo_arg, format!("entry {i} leaves an empty interval")));
        }
    }
    Ok(())
}

impl MpcProblem {
    pub fn validate(&self) -> Result<()> {
        let (nx, nu) = (self.nx, self.nu);
        if nx == 0 || nu == 0 {
            return Err(MpcError::invalid("system", "needs at least one state and one input"));
        }
        if self.horizon < 1 {
            return Err(MpcError::invalid("horizon", "must be at least 1"));
        }
        // The SQP keeps O(N (n+m)²) numbers per iteration; beyond this it cannot fit in memory
        // (and an allocation failure would abort the interpreter).
        let d = (nx + nu) as f64;
        if self.horizon as f64 * d * d > MAX_STAGE_ENTRIES {
            return Err(MpcError::invalid(
                "horizon",
                format!(
                    "{} stages of {} states and inputs need {:.1e} numbers per iteration, more than {MAX_STAGE_ENTRIES:.0e}",
                    self.horizon,
                    nx + nu,
                    self.horizon as f64 * d * d
                ),
            ));
        }
        for (arg, m, n, strict) in [("Q", &self.q, nx, false), ("R", &self.r, nu, true), ("P", &self.p, nx, false)] {
            // A cost ‖x‖²_W overflows for weights this large (and the eigenvalues come out inf).
            if let Some(w) = m.iter().find(|w| w.abs() > MAX_WEIGHT) {
                return Err(MpcError::invalid(
                    arg,
                    format!("entries must be at most {MAX_WEIGHT:e} in size (a cost of such weights overflows), got {w:e}"),
                ));
            }
            let ev = sym_eigenvalues(arg, m, n)?;
            let min = ev.iter().copied().fold(f64::INFINITY, f64::min);
            let max = ev.iter().copied().fold(0.0f64, |a, b| a.max(b.abs()));
            // Relative to the matrix's own scale: weights scaled by 1e-12 are as valid as by 1.
            let tol = 1e-12 * max;
            if (strict && min <= tol) || min < -tol {
                return Err(MpcError::invalid(
                    arg,
                    format!("must be positive {}definite, smallest eigenvalue {min:.3e}", if strict { "" } else { "semi-" }),
                ));
            }
        }
        check_bounds("u_min", &self.u_min, "u_max", &self.u_max, nu)?;
        check_bounds("x_min", &self.x_min, "x_max", &self.x_max, nx)?;
        if let Some(a) = self.terminal_alpha {
            if !(a.is_finite() && a > 0.0) {
                return Err(MpcError::invalid("terminal_alpha", format!("must be finite and > 0, got {a}")));
            }
        }
        Ok(())
    }
}

/// The references of (11) at every stage: states r₀ … r_N ((N+1) × nx, row-major) and inputs
/// u_ref₀ … u_ref_{N−1} (N × nu).
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    pub states: Vec<f64>,
    pub inputs: Vec<f64>,
}

impl Reference {
    /// From one state reference (nx values) or one per stage ((N+1)·nx), and an input reference
    /// (nu or N·nu values; zeros when absent, the paper's ‖u‖²_R).
    pub fn new(pb: &MpcProblem, states: &[f64], inputs: Option<&[f64]>) -> Result<Self> {
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let states = broadcast("reference", states, nx, n + 1)?;
        let inputs = match inputs {
            Some(v) => broadcast("u_ref", v, nu, n)?,
            None => vec![0.0; n * nu],
        };
        Ok(Self { states, inputs })
    }

    /// r at step i (0 … N).
    pub fn state(&self, i: usize, nx: usize) -> &[f64] {
        &self.states[i * nx..(i + 1) * nx]
    }
    /// u_ref at step i (0 … N−1).
    pub fn input(&self, i: usize, nu: usize) -> &[f64] {
        &self.inputs[i * nu..(i + 1) * nu]
    }
}

/// `v` given once (`width` values) or per stage (`stages` × `width`), as `stages` × `width`.
fn broadcast(arg: &'static str, v: &[f64], width: usize, stages: usize) -> Result<Vec<f64>> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(MpcError::invalid(arg, "contains NaN or infinite values"));
    }
    if v.len() == width {
        Ok(v.repeat(stages))
    } else if v.len() == width * stages {
        Ok(v.to_vec())
    } else {
        Err(MpcError::invalid(arg, format!("expected {width} values or {stages} × {width}, got {}", v.len())))
    }
}

/// Where an SQP starts: inputs (N × nu), and optionally states ((N+1) × nx; the first row is
/// replaced by x₀) and dynamics multipliers (N × nx, from a previous solution), so that the first
/// QP already carries the dynamics' curvature.
#[derive(Clone, Copy, Debug, Default)]
pub struct WarmStart<'a> {
    pub inputs: Option<&'a [f64]>,
    pub states: Option<&'a [f64]>,
    pub multipliers: Option<&'a [f64]>,
}

/// How the nonlinear problem is iterated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// SQP with a backtracking line search on an ℓ₁ merit function, to `tol`.
    Sqp,
    /// Real-time iteration: one QP from the given linearisation point (the shifted plan).
    Rti,
}

/// What one solve may take besides the solver's settings.
#[derive(Clone, Copy, Default)]
pub struct SolveOptions<'a> {
    /// The mode of this solve only (`None`: the settings' mode).
    pub mode: Option<Mode>,
    /// Asked before every SQP iteration; `true` ends the solve with
    /// [`MpcError::Interrupted`] (the bindings check for Ctrl-C here).
    pub cancel: Option<&'a (dyn Fn() -> bool + Sync)>,
}

impl SolveOptions<'_> {
    pub(crate) fn check(&self) -> Result<()> {
        match self.cancel {
            Some(cancelled) if cancelled() => Err(MpcError::Interrupted),
            _ => Ok(()),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MpcSettings {
    pub mode: Mode,
    pub max_iter: usize,
    /// Stop when the step is below tol (∞-norm, relative to the iterate's size), or when the
    /// line search cannot decrease the merit along a step below √tol (the QPs' accuracy floor).
    pub tol: f64,
    /// Backtracking line search; false gives the plain undamped iteration.
    pub line_search: bool,
    pub qp_max_iter: u32,
    /// A QP whose solution the Riccati recursion certifies (see `newton`) is solved by it
    /// instead of Clarabel; false solves every QP with Clarabel.
    pub riccati: bool,
}

impl Default for MpcSettings {
    fn default() -> Self {
        Self { mode: Mode::Sqp, max_iter: 100, tol: 1e-8, line_search: true, qp_max_iter: 200, riccati: true }
    }
}

impl MpcSettings {
    pub fn validate(&self) -> Result<()> {
        if self.max_iter == 0 {
            return Err(MpcError::invalid("max_iter", "must be at least 1"));
        }
        if !(self.tol.is_finite() && self.tol > 0.0) {
            return Err(MpcError::invalid("tol", format!("must be finite and > 0, got {}", self.tol)));
        }
        if self.qp_max_iter == 0 {
            return Err(MpcError::invalid("qp_max_iter", "must be at least 1"));
        }
        Ok(())
    }
}
