//! The multiple-shooting QP of one linearisation, in Clarabel's form
//! min ½ zᵀPz + qᵀz s.t. Az + s = b, s ∈ {0}^{N·nx} × R₊^{boxes} × SOC(nx + 1).
//!
//! Variables z = (u₀ … u_{N−1}, x₁ … x_N); x₀ is data. Rows: the linearised dynamics
//! x_{i+1} − Aᵢxᵢ − Bᵢuᵢ = f̂(x̄ᵢ, ūᵢ) − Aᵢx̄ᵢ − Bᵢūᵢ, then one row per finite bound, then the
//! terminal cone ‖S(x_N − r)‖ ≤ √α_v with S = P^{1/2}. The sparsity pattern depends on the
//! problem's shape only, so one solver is built and then updated in place (`update_A/b/q`).
//!
//! The terminal cone is elastic: ‖S(x_N − r)‖ ≤ √α_v + s with s ≥ 0 a variable after x_N priced
//! per unit by the caller. An *elastic* QP (built when a hard one is infeasible) softens every
//! state bound the same way, xᵢ ≤ x_max + sᵢ, sᵢ ≥ 0, each slack priced per unit (an exact ℓ₁
//! penalty: with the price above the bounds' multipliers the slacks vanish wherever the hard QP
//! is feasible). Bounds beyond ±`LOOSE_BOUND` are left out of the QPs (see `tuning`). From a poor linearisation (at v = 0 the unicycle cannot turn its position)
//! the hard cone is often infeasible although X_f is reachable; with the price above the cone's
//! multiplier, s = 0 whenever the hard QP is feasible (an exact penalty).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use faer::{Mat, Side};

use super::problem::{MpcProblem, Reference};
use super::tuning::{ACTIVE_DUAL, AT_BOUND, LOOSE_BOUND};

/// The data of one QP: the linearisation (Jacobians `a[i]`, `b[i]` row-major and offsets
/// f̂(x̄ᵢ, ūᵢ) − Aᵢx̄ᵢ − Bᵢūᵢ), the references, the state-box radii, the curvature blocks (per
/// stage, from [`super::convexify`]) and the linear correction that goes with them, the
/// linearisation point z̄ = (ū, x̄₁ … x̄_N), and how accurately to solve.
pub(crate) struct QpData<'a> {
    pub a: &'a [Vec<f64>],
    pub b: &'a [Vec<f64>],
    pub offsets: &'a [Vec<f64>],
    pub reference: &'a Reference,
    pub radii: Option<&'a [f64]>,
    /// Added as ½(z − z̄)ᵀD(z − z̄) to the cost.
    pub curvature: Option<&'a [Vec<f64>]>,
    /// Added as x_linearᵀ(x − x̄) (laid out like x₁ … x_N).
    pub x_linear: Option<&'a [f64]>,
    pub zbar: &'a [f64],
    pub accuracy: f64,
    /// Price per unit of the elastic slacks (terminal set, and state bounds of an elastic QP).
    pub violation_price: f64,
    /// Solve with a fresh solver that equilibrates the data (a fallback for badly scaled QPs;
    /// the solver is not kept, so later QPs do not inherit this QP's scaling).
    pub equilibrate: bool,
}

/// One finite bound of a variable: row = n_eq + index in `bounds`.
#[derive(Clone, Copy, Debug)]
struct BoundRow {
    var: usize,
    upper: bool,
}

pub(crate) struct QpOutcome {
    pub z: Vec<f64>,
    /// Largest multiplier of the bound and cone rows, not the elastic slack's own (with the
    /// dynamics multipliers it sizes the merit function's penalty).
    pub max_bound_dual: f64,
    /// Multipliers of the dynamics rows (stage i at i·nx …).
    pub dyn_duals: Vec<f64>,
    /// Per input variable (stage i at i·nu …): the bound the QP holds it at with a clearly
    /// positive multiplier, if any.
    pub input_active: Vec<Option<f64>>,
    /// The terminal cone's multiplier (its first entry; 0 without a terminal set).
    pub cone_dual: f64,
    pub status: SolverStatus,
    pub iterations: u32,
    pub solve_time: f64,
}

pub(crate) struct Qp {
    pb: MpcProblem,
    nx: usize,
    nu: usize,
    n: usize,
    /// Inputs and states; with a terminal set the elastic slack follows as variable `nvar`,
    /// then (elastic QPs) one slack per state bound.
    nvar: usize,
    /// One slack per state bound (rows from `first_state_bound` on).
    elastic: bool,
    first_state_bound: usize,
    n_eq: usize,
    bounds: Vec<BoundRow>,
    /// Bound rows of each variable, in row order.
    bounds_of: Vec<Vec<usize>>,
    /// P^{1/2}, row-major, when a terminal set is imposed.
    sqrt_p: Option<Vec<f64>>,
    terminal_alpha: Option<f64>,
    qp_max_iter: u32,
    /// The cost Hessian without curvature (values in the shared pattern).
    base_hessian: CscMatrix<f64>,
    solver: Option<DefaultSolver<f64>>,
}

impl Qp {
    /// The QP of `pb`; `elastic` softens its state bounds.
    pub fn new(pb: &MpcProblem, qp_max_iter: u32, elastic: bool) -> Self {
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let nvar = n * (nu + nx);
        let n_eq = n * nx;
        let mut bounds = Vec::new();
        let mut bounds_of = vec![Vec::new(); nvar];
        for v in 0..nvar {
            let (lo, hi) =
                if v < n * nu { (pb.u_min[v % nu], pb.u_max[v % nu]) } else { (pb.x_min[(v - n * nu) % nx], pb.x_max[(v - n * nu) % nx]) };
            for (finite, upper) in [(hi.abs() < LOOSE_BOUND, true), (lo.abs() < LOOSE_BOUND, false)] {
                if finite {
                    bounds_of[v].push(n_eq + bounds.len());
                    bounds.push(BoundRow { var: v, upper });
                }
            }
        }
        let first_state_bound = bounds.iter().position(|b: &BoundRow| b.var >= n * nu).unwrap_or(bounds.len());
        let sqrt_p = pb.terminal_alpha.map(|_| matrix_sqrt(&pb.p, nx));
        let n_extra = usize::from(sqrt_p.is_some()) + if elastic { bounds.len() - first_state_bound } else { 0 };
        let base_hessian = hessian(pb, None, n_extra);
        Self {
            pb: pb.clone(),
            nx,
            nu,
            n,
            nvar,
            elastic,
            first_state_bound,
            n_eq,
            bounds,
            bounds_of,
            sqrt_p,
            terminal_alpha: pb.terminal_alpha,
            qp_max_iter,
            base_hessian,
            solver: None,
        }
    }

    fn u_var(&self, i: usize, c: usize) -> usize {
        i * self.nu + c
    }
    fn x_var(&self, i: usize, c: usize) -> usize {
        self.n * self.nu + (i - 1) * self.nx + c
    }
    /// 1 with a terminal set (its elastic slack), else 0.
    fn n_slack(&self) -> usize {
        usize::from(self.sqrt_p.is_some())
    }
    /// The state bounds' slacks of an elastic QP (0 for a hard one).
    fn n_state_slacks(&self) -> usize {
        if self.elastic {
            self.bounds.len() - self.first_state_bound
        } else {
            0
        }
    }
    /// Whether the problem has a terminal set (its QP cone has an elastic slack).
    pub fn has_terminal_set(&self) -> bool {
        self.sqrt_p.is_some()
    }
    /// Whether the problem has state bounds (an elastic QP differs from the hard one).
    pub fn has_state_bounds(&self) -> bool {
        self.first_state_bound < self.bounds.len()
    }
    /// Variables: inputs and states, the terminal slack, the state slacks.
    fn n_vars(&self) -> usize {
        self.nvar + self.n_slack() + self.n_state_slacks()
    }
    /// Rows: dynamics, bounds, s ≥ 0 for the terminal slack and the state slacks, the cone.
    fn n_rows(&self) -> usize {
        self.soc0() + self.sqrt_p.as_ref().map_or(0, |_| self.nx + 1)
    }
    fn soc0(&self) -> usize {
        self.n_eq + self.bounds.len() + self.n_slack() + self.n_state_slacks()
    }

    /// How far x_N lies outside the terminal set around r_N, in the cone's terms:
    /// max(0, ‖S(x_N − r_N)‖ − √α_v) (0 inside, and without a terminal set).
    pub fn terminal_violation(&self, x_n: &[f64], reference: &[f64]) -> f64 {
        let (Some(s), Some(alpha)) = (&self.sqrt_p, self.terminal_alpha) else { return 0.0 };
        let nx = self.nx;
        let norm = (0..nx).map(|r| (0..nx).map(|c| s[r * nx + c] * (x_n[c] - reference[c])).sum::<f64>().powi(2)).sum::<f64>().sqrt();
        (norm - alpha.sqrt()).max(0.0)
    }

    /// Whether x_N lies inside the terminal set and clear of its boundary (or there is none), so
    /// that the cone's multiplier vanishes.
    pub fn terminal_inactive(&self, x_n: &[f64], reference: &[f64]) -> bool {
        let (Some(s), Some(alpha)) = (&self.sqrt_p, self.terminal_alpha) else { return true };
        let nx = self.nx;
        let norm = (0..nx).map(|r| (0..nx).map(|c| s[r * nx + c] * (x_n[c] - reference[c])).sum::<f64>().powi(2)).sum::<f64>().sqrt();
        norm < (1.0 - AT_BOUND) * alpha.sqrt()
    }

    /// The constraint matrix for Jacobians `a[i]`, `b[i]` (row-major), as CSC.
    fn constraint_matrix(&self, a: &[Vec<f64>], b: &[Vec<f64>]) -> CscMatrix<f64> {
        let (nx, nu, n) = (self.nx, self.nu, self.n);
        let slack_row = self.n_eq + self.bounds.len();
        let soc0 = self.soc0();
        let mut colptr = Vec::with_capacity(self.n_vars() + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        let push_bounds = |v: usize, rowval: &mut Vec<usize>, nzval: &mut Vec<f64>| {
            for &row in &self.bounds_of[v] {
                rowval.push(row);
                nzval.push(if self.bounds[row - self.n_eq].upper { 1.0 } else { -1.0 });
            }
        };
        for i in 0..n {
            for c in 0..nu {
                for r in 0..nx {
                    rowval.push(i * nx + r);
                    nzval.push(-b[i][r * nu + c]);
                }
                push_bounds(self.u_var(i, c), &mut rowval, &mut nzval);
                colptr.push(rowval.len());
            }
        }
        for i in 1..=n {
            for c in 0..nx {
                rowval.push((i - 1) * nx + c);
                nzval.push(1.0);
                if i < n {
                    for r in 0..nx {
                        rowval.push(i * nx + r);
                        nzval.push(-a[i][r * nx + c]);
                    }
                }
                push_bounds(self.x_var(i, c), &mut rowval, &mut nzval);
                if i == n {
                    if let Some(s) = &self.sqrt_p {
                        for r in 0..nx {
                            rowval.push(soc0 + 1 + r);
                            nzval.push(-s[r * nx + c]);
                        }
                    }
                }
                colptr.push(rowval.len());
            }
        }
        if self.n_slack() == 1 {
            // s ≥ 0, and the cone's first entry √α_v + s.
            rowval.extend([slack_row, soc0]);
            nzval.extend([-1.0, -1.0]);
            colptr.push(rowval.len());
        }
        // A state slack relaxes its bound row (±x − s ≤ b) and is non-negative.
        for k in 0..self.n_state_slacks() {
            rowval.extend([self.n_eq + self.first_state_bound + k, slack_row + self.n_slack() + k]);
            nzval.extend([-1.0, -1.0]);
            colptr.push(rowval.len());
        }
        CscMatrix::new(self.n_rows(), self.n_vars(), colptr, rowval, nzval)
    }

    /// The right-hand side: dynamics offsets `offsets[i]` (length nx each), the bounds with the
    /// state bounds of step j tightened by `radii[j]`, the terminal cone around `reference`.
    fn rhs(&self, offsets: &[Vec<f64>], radii: Option<&[f64]>, reference: &Reference) -> Vec<f64> {
        let pb = &self.pb;
        let r_n = reference.state(self.n, self.nx);
        let mut b = Vec::with_capacity(self.n_rows());
        for off in offsets {
            b.extend_from_slice(off);
        }
        let nunu = self.n * self.nu;
        for br in &self.bounds {
            let v = br.var;
            let val = if v < nunu {
                if br.upper {
                    pb.u_max[v % self.nu]
                } else {
                    -pb.u_min[v % self.nu]
                }
            } else {
                let (step, c) = ((v - nunu) / self.nx + 1, (v - nunu) % self.nx);
                let r = radii.map_or(0.0, |r| r[step]);
                if br.upper {
                    pb.x_max[c] - r
                } else {
                    -(pb.x_min[c] + r)
                }
            };
            b.push(val);
        }
        b.resize(self.soc0(), 0.0);
        if let (Some(s), Some(alpha)) = (&self.sqrt_p, self.terminal_alpha) {
            b.push(alpha.sqrt());
            for r in 0..self.nx {
                b.push(-(0..self.nx).map(|k| s[r * self.nx + k] * r_n[k]).sum::<f64>());
            }
        }
        b
    }

    /// −2Qrᵢ on the states, −2R u_refᵢ on the inputs, the price on the elastic slack.
    fn linear_cost(&self, reference: &Reference, price: f64) -> Vec<f64> {
        let (pb, nx, nu, n) = (&self.pb, self.nx, self.nu, self.n);
        let mut q = vec![0.0; self.n_vars()];
        for i in 0..n {
            let ur = reference.input(i, nu);
            for r in 0..nu {
                q[self.u_var(i, r)] = -2.0 * (0..nu).map(|k| pb.r[r * nu + k] * ur[k]).sum::<f64>();
            }
        }
        for i in 1..=n {
            let w = if i == n { &pb.p } else { &pb.q };
            let xr = reference.state(i, nx);
            for r in 0..nx {
                q[self.x_var(i, r)] = -2.0 * (0..nx).map(|k| w[r * nx + k] * xr[k]).sum::<f64>();
            }
        }
        if self.n_slack() == 1 {
            q[self.nvar] = price;
        }
        q[self.nvar + self.n_slack()..].fill(price);
        q
    }

    fn cones(&self) -> Vec<SupportedConeT<f64>> {
        let mut cones = vec![SupportedConeT::ZeroConeT(self.n_eq)];
        let nonneg = self.bounds.len() + self.n_slack() + self.n_state_slacks();
        if nonneg > 0 {
            cones.push(SupportedConeT::NonnegativeConeT(nonneg));
        }
        if self.sqrt_p.is_some() {
            cones.push(SupportedConeT::SecondOrderConeT(self.nx + 1));
        }
        cones
    }

    /// Solves one QP, building the solver on first use and updating it in place after.
    pub fn solve(&mut self, data: &QpData<'_>) -> QpOutcome {
        let (zbar, accuracy) = (data.zbar, data.accuracy);
        let amat = self.constraint_matrix(data.a, data.b);
        let mut rhs = self.rhs(data.offsets, data.radii, data.reference);
        let mut q = self.linear_cost(data.reference, data.violation_price);
        let hess = hessian(&self.pb, data.curvature, self.n_slack() + self.n_state_slacks());
        if data.curvature.is_some() {
            // −D z̄ from expanding ½(z − z̄)ᵀD(z − z̄); D = hess − base, stage by stage.
            let base = &self.base_hessian;
            for col in 0..self.nvar {
                for k in hess.colptr[col]..hess.colptr[col + 1] {
                    let row = hess.rowval[k];
                    let dv = hess.nzval[k] - base.nzval[k];
                    if dv != 0.0 {
                        q[row] -= dv * zbar[col];
                        if row != col {
                            q[col] -= dv * zbar[row];
                        }
                    }
                }
            }
        }
        if let Some(lin) = data.x_linear {
            let first = self.n * self.nu;
            q[first..].iter_mut().zip(lin).for_each(|(qv, l)| *qv += l);
        }
        // Solved for the step d = z − z̄: near a solution its objective and the dynamics rows
        // vanish, so Clarabel's relative tolerances give an accurate step. Posed in z itself
        // they are relative to a cost of ~10³, and the steps stall at ~1e-5 of noise.
        let mut zfull = zbar.to_vec();
        zfull.resize(self.n_vars(), 0.0);
        sym_upper_mul_add(&hess, &zfull, &mut q);
        csc_mul_sub(&amat, &zfull, &mut rhs);
        // Clarabel's time: its data updates (or its setup) and the solve.
        let started = std::time::Instant::now();
        if data.equilibrate {
            self.solver = None;
        }
        let updated = match &mut self.solver {
            Some(s) => {
                s.update_P(&hess.nzval).is_ok() && s.update_A(&amat.nzval).is_ok() && s.update_b(&rhs).is_ok() && s.update_q(&q).is_ok()
            }
            None => false,
        };
        if !updated {
            let settings = DefaultSettingsBuilder::default()
                .verbose(false)
                .presolve_enable(false)
                .input_sparse_dropzeros(false)
                .max_iter(self.qp_max_iter)
                // Measured on the N = 20 unicycle QP: iterative refinement took 40% of each
                // solve (384 → 234 µs without it) and changed no cost in its first 7 digits.
                .iterative_refinement_enable(false)
                .tol_gap_rel(accuracy)
                .tol_feas(accuracy)
                // Clarabel scales the data once, at setup, and keeps that scaling through
                // every update: later QPs were solved with the first one's scaling, so the cost
                // of a solve depended on what had been solved before. Without it, measured on
                // the unicycle: 59–89 instead of 82–114 interior-point iterations per cold start.
                .equilibrate_enable(data.equilibrate)
                .build()
                .expect("static settings are valid");
            self.solver = DefaultSolver::new(&hess, &q, &amat, &rhs, &self.cones(), settings).ok();
        }
        // Early SQP iterations need no 1e-8 QPs (fewer interior-point iterations).
        if let Some(s) = self.solver.as_mut() {
            if s.settings().tol_gap_rel != accuracy {
                let mut settings = s.settings().clone();
                (settings.tol_gap_rel, settings.tol_feas) = (accuracy, accuracy);
                if s.update_settings(settings).is_err() {
                    self.solver = None;
                }
            }
        }
        let slack_slot = self.n_slack() == 1;
        let soc0 = self.soc0();
        let Some(solver) = self.solver.as_mut() else {
            return QpOutcome {
                z: vec![],
                max_bound_dual: 0.0,
                dyn_duals: vec![],
                input_active: vec![],
                cone_dual: 0.0,
                status: SolverStatus::NumericalError,
                iterations: 0,
                solve_time: 0.0,
            };
        };
        solver.solve();
        let solve_time = started.elapsed().as_secs_f64();
        let sol = &solver.solution;
        let out = QpOutcome {
            z: sol.x.iter().zip(zbar).map(|(d, z)| d + z).collect(),
            max_bound_dual: {
                // Not the slacks' own rows: their multipliers are the prices minus the bounds'.
                let bound_rows = self.n_eq..self.n_eq + self.bounds.len();
                sol.z[bound_rows].iter().chain(&sol.z[soc0..]).fold(0.0f64, |m, v| m.max(v.abs()))
            },
            dyn_duals: sol.z[..self.n_eq].to_vec(),
            cone_dual: if slack_slot { sol.z[soc0] } else { 0.0 },
            input_active: {
                let scale = sol.z.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                (0..self.n * self.nu)
                    .map(|v| {
                        let row = *self.bounds_of[v].iter().find(|&&row| sol.z[row] > ACTIVE_DUAL * scale)?;
                        let c = v % self.nu;
                        Some(if self.bounds[row - self.n_eq].upper { self.pb.u_max[c] } else { self.pb.u_min[c] })
                    })
                    .collect()
            },
            status: sol.status,
            iterations: sol.iterations,
            solve_time,
        };
        if data.equilibrate || !matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            // Start the next call from a fresh solver rather than a failed interior point (or
            // one that keeps an equilibrated QP's scaling).
            self.solver = None;
        }
        out
    }
}

/// Upper triangle of the QP Hessian: blockdiag(2R, …, 2Q, …, 2P) plus, when given, the
/// (convexified) curvature blocks `extra[i]` over (xᵢ, uᵢ) of each stage ((nx+nu)², row-major;
/// stage 0 uses its u–u part only, stage N, when given, its x–x part). The pattern always holds the stage couplings, so that the
/// solver can be updated in place whether or not curvature is used.
fn hessian(pb: &MpcProblem, extra: Option<&[Vec<f64>]>, n_slacks: usize) -> CscMatrix<f64> {
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let d = nx + nu;
    let ex = |i: usize, r: usize, c: usize| extra.map_or(0.0, |e| e[i][r * d + c]);
    let terminal = extra.is_some_and(|e| e.len() > n);
    let mut colptr = vec![0];
    let (mut rowval, mut nzval) = (Vec::new(), Vec::new());
    for i in 0..n {
        for c in 0..nu {
            for r in 0..=c {
                rowval.push(i * nu + r);
                nzval.push(2.0 * pb.r[r * nu + c] + ex(i, nx + r, nx + c));
            }
            colptr.push(rowval.len());
        }
    }
    for i in 1..=n {
        let w = if i == n { &pb.p } else { &pb.q };
        for c in 0..nx {
            if i < n {
                for r in 0..nu {
                    rowval.push(i * nu + r);
                    nzval.push(ex(i, nx + r, c));
                }
            }
            for r in 0..=c {
                rowval.push(n * nu + (i - 1) * nx + r);
                nzval.push(2.0 * w[r * nx + c] + if i < n || terminal { ex(i, r, c) } else { 0.0 });
            }
            colptr.push(rowval.len());
        }
    }
    // The slacks' columns are empty (their cost is linear).
    let nvar = n * d + n_slacks;
    colptr.resize(nvar + 1, rowval.len());
    CscMatrix::new(nvar, nvar, colptr, rowval, nzval)
}

/// out += M v for M symmetric, stored as its upper triangle in CSC.
fn sym_upper_mul_add(m: &CscMatrix<f64>, v: &[f64], out: &mut [f64]) {
    for col in 0..m.n {
        for k in m.colptr[col]..m.colptr[col + 1] {
            let (row, val) = (m.rowval[k], m.nzval[k]);
            out[row] += val * v[col];
            if row != col {
                out[col] += val * v[row];
            }
        }
    }
}

/// out −= M v for M in CSC.
fn csc_mul_sub(m: &CscMatrix<f64>, v: &[f64], out: &mut [f64]) {
    for col in 0..m.n {
        for k in m.colptr[col]..m.colptr[col + 1] {
            out[m.rowval[k]] -= m.nzval[k] * v[col];
        }
    }
}

/// Symmetric square root of a PSD matrix (row-major).
fn matrix_sqrt(p: &[f64], n: usize) -> Vec<f64> {
    let m = Mat::<f64>::from_fn(n, n, |i, j| p[i * n + j]);
    let eig = m.self_adjoint_eigen(Side::Lower).expect("validated symmetric matrix");
    let (u, s) = (eig.U(), eig.S());
    let mut out = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            out[i * n + j] = (0..n).map(|k| u[(i, k)] * s[k].max(0.0).sqrt() * u[(j, k)]).sum();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mpc::test_cases::{unicycle_problem, unicycle_stages, Lcg};
    use faer::linalg::solvers::Solve;

    /// The QP by condensing: x = F u + g from the dynamics rows, then the normal equations of
    /// Σ‖xᵢ − rᵢ‖²_W + Σ‖uᵢ‖²_R (a dense, independent solve; bounds inactive).
    fn condensed(pb: &MpcProblem, a: &[Vec<f64>], b: &[Vec<f64>], c: &[Vec<f64>], r: &[f64]) -> Vec<f64> {
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let (m, rows) = (n * nu, n * nx);
        let (mut f, mut g) = (Mat::<f64>::zeros(rows, m), vec![0.0; rows]);
        for i in 0..n {
            // x_{i+1} = A_i x_i + B_i u_i + c_i (x_0's part is in c_0)
            for row in 0..nx {
                let out = i * nx + row;
                g[out] = c[i][row];
                if i > 0 {
                    for k in 0..nx {
                        g[out] += a[i][row * nx + k] * g[(i - 1) * nx + k];
                        for col in 0..m {
                            f[(out, col)] += a[i][row * nx + k] * f[((i - 1) * nx + k, col)];
                        }
                    }
                }
                for k in 0..nu {
                    f[(out, i * nu + k)] += b[i][row * nu + k];
                }
            }
        }
        let weight = |i: usize| if i == n { &pb.p } else { &pb.q };
        let mut h = Mat::<f64>::zeros(m, m);
        let mut rhs = Mat::<f64>::zeros(m, 1);
        for i in 0..n {
            for k in 0..nu {
                for l in 0..nu {
                    h[(i * nu + k, i * nu + l)] += pb.r[k * nu + l];
                }
            }
        }
        for i in 1..=n {
            let w = weight(i);
            for p in 0..nx {
                for q in 0..nx {
                    let wpq = w[p * nx + q];
                    let (rp, rq) = ((i - 1) * nx + p, (i - 1) * nx + q);
                    for col in 0..m {
                        rhs[(col, 0)] -= f[(rp, col)] * wpq * (g[rq] - r[i * nx + q]);
                        for col2 in 0..m {
                            h[(col, col2)] += f[(rp, col)] * wpq * f[(rq, col2)];
                        }
                    }
                }
            }
        }
        let u = h.llt(Side::Lower).expect("R > 0").solve(&rhs);
        (0..m).map(|i| u[(i, 0)]).collect()
    }

    fn data<'a>(a: &'a [Vec<f64>], b: &'a [Vec<f64>], c: &'a [Vec<f64>], reference: &'a Reference, zbar: &'a [f64]) -> QpData<'a> {
        QpData {
            a,
            b,
            offsets: c,
            reference,
            radii: None,
            curvature: None,
            x_linear: None,
            zbar,
            accuracy: 1e-10,
            violation_price: 1e3,
            equilibrate: false,
        }
    }

    #[test]
    fn an_unconstrained_qp_equals_the_condensed_normal_equations() {
        let pb = unicycle_problem();
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        for seed in 0..5 {
            let mut rnd = Lcg::new(seed);
            let (a, b, _) = unicycle_stages(&pb, &mut rnd, 0.0);
            let c: Vec<Vec<f64>> = (0..n).map(|_| (0..nx).map(|_| rnd.next()).collect()).collect();
            let r: Vec<f64> = (0..(n + 1) * nx).map(|_| 2.0 * rnd.next()).collect();
            let reference = Reference::new(&pb, &r, None).unwrap();
            let zbar = vec![0.0; n * (nx + nu)];
            let out = Qp::new(&pb, 200, false).solve(&data(&a, &b, &c, &reference, &zbar));
            assert!(matches!(out.status, SolverStatus::Solved));
            let u = condensed(&pb, &a, &b, &c, &r);
            let scale = 1.0 + u.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            for (got, want) in out.z[..n * nu].iter().zip(&u) {
                assert!((got - want).abs() <= 1e-7 * scale, "seed {seed}: {got} vs {want}");
            }
            // the states are the dynamics' rollout of those inputs
            let mut x = c[0].clone();
            for (k, v) in x.iter_mut().enumerate() {
                *v += (0..nu).map(|l| b[0][k * nu + l] * out.z[l]).sum::<f64>();
            }
            for (k, v) in x.iter().enumerate() {
                assert!((out.z[n * nu + k] - v).abs() <= 1e-8 * scale);
            }
        }
    }

    #[test]
    fn an_input_bound_holds_and_is_reported_active() {
        let mut pb = unicycle_problem();
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let mut rnd = Lcg::new(7);
        let (a, b, _) = unicycle_stages(&pb, &mut rnd, 0.0);
        let c: Vec<Vec<f64>> = (0..n).map(|_| vec![0.0; nx]).collect();
        let r: Vec<f64> = (0..=n).flat_map(|_| [3.0, 3.0, 1.0]).collect();
        let reference = Reference::new(&pb, &r, None).unwrap();
        let zbar = vec![0.0; n * (nx + nu)];
        let free = Qp::new(&pb, 200, false).solve(&data(&a, &b, &c, &reference, &zbar));
        let peak = free.z[..n * nu].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // a box that cuts the unconstrained optimum: every input inside it, some at it
        let cap = 0.5 * peak;
        pb.u_min = vec![-cap; nu];
        pb.u_max = vec![cap; nu];
        let out = Qp::new(&pb, 200, false).solve(&data(&a, &b, &c, &reference, &zbar));
        assert!(matches!(out.status, SolverStatus::Solved));
        let u = &out.z[..n * nu];
        assert!(u.iter().all(|v| v.abs() <= cap * (1.0 + 1e-8)));
        let at_bound: Vec<bool> = u.iter().map(|v| (v.abs() - cap).abs() <= 1e-6 * cap).collect();
        assert!(at_bound.iter().any(|&b| b));
        for (i, active) in out.input_active.iter().enumerate() {
            if let Some(bound) = active {
                assert!(at_bound[i] && (u[i] - bound).abs() <= 1e-6 * cap, "input {i}");
            }
        }
        // the negative control: without the box the optimum leaves it
        assert!(peak > cap * 1.5);
    }

    /// One state, one input, N = 1: min u² + (x₁ − 2)² s.t. x₁ = u + c (x₀'s part is in c).
    fn scalar_problem() -> MpcProblem {
        MpcProblem {
            nx: 1,
            nu: 1,
            horizon: 1,
            q: vec![1.0],
            r: vec![1.0],
            p: vec![1.0],
            u_min: vec![f64::NEG_INFINITY],
            u_max: vec![f64::INFINITY],
            x_min: vec![f64::NEG_INFINITY],
            x_max: vec![f64::INFINITY],
            terminal_alpha: None,
        }
    }

    /// The scalar QP's (u, x₁) and outcome, with offset c, curvature D on u about z̄ and the
    /// linear term l x₁.
    fn solve_scalar(pb: &MpcProblem, elastic: bool, c: f64, curvature: Option<f64>, x_linear: Option<f64>) -> QpOutcome {
        let reference = Reference::new(pb, &[2.0], None).unwrap();
        let (a, b, offsets) = (vec![vec![1.0]], vec![vec![1.0]], vec![vec![c]]);
        let extra = curvature.map(|d| vec![vec![0.0, 0.0, 0.0, d]]);
        let lin = x_linear.map(|l| vec![l]);
        let zbar = [0.4, 0.9];
        let mut qp_data = data(&a, &b, &offsets, &reference, &zbar);
        qp_data.curvature = extra.as_deref();
        qp_data.x_linear = lin.as_deref();
        Qp::new(pb, 200, elastic).solve(&qp_data)
    }

    fn assert_plan(out: &QpOutcome, u: f64, x: f64) {
        assert!(matches!(out.status, SolverStatus::Solved), "{:?}", out.status);
        assert!(
            (out.z[0] - u).abs() <= 1e-7 && (out.z[1] - x).abs() <= 1e-7,
            "(u, x₁) = ({}, {}), expected ({u}, {x})",
            out.z[0],
            out.z[1]
        );
    }

    #[test]
    fn a_scalar_qp_has_its_hand_computed_solution() {
        let pb = scalar_problem();
        // u² + (u − 2)²: u = 1; its dynamics multiplier y = −2(x₁ − 2) = 2 (Hz + q + Aᵀy = 0).
        let out = solve_scalar(&pb, false, 0.0, None, None);
        assert_plan(&out, 1.0, 1.0);
        assert!((out.dyn_duals[0] - 2.0).abs() <= 1e-7, "{}", out.dyn_duals[0]);
        // + (u − 0.4)² (D = 2 about ū = 0.4): 6u = 4.8, u = 0.8.
        assert_plan(&solve_scalar(&pb, false, 0.0, Some(2.0), None), 0.8, 0.8);
        // + 0.6 (x₁ − x̄₁): 6u = 4.2, u = 0.7.
        assert_plan(&solve_scalar(&pb, false, 0.0, Some(2.0), Some(0.6)), 0.7, 0.7);
        // An offset c = 1: u² + (u − 1)², u = 0.5, x₁ = 1.5.
        assert_plan(&solve_scalar(&pb, false, 1.0, None, None), 0.5, 1.5);
        // Negative control: the curvature's centre matters (about 0 instead of 0.4 it is 4/6).
        let out = solve_scalar(&pb, false, 0.0, Some(2.0), None);
        assert!((out.z[0] - 4.0 / 6.0).abs() > 0.1);
    }

    #[test]
    fn a_scalar_qp_meets_its_input_box_and_terminal_set() {
        // u ≤ 0.5 cuts u = 1: the cost's slope there is 2u + 2(u − 2) = −2, the bound's multiplier 2.
        let mut pb = scalar_problem();
        pb.u_max = vec![0.5];
        let out = solve_scalar(&pb, false, 0.0, None, None);
        assert_plan(&out, 0.5, 0.5);
        assert_eq!(out.input_active, vec![Some(0.5)]);
        assert!((out.max_bound_dual - 2.0).abs() <= 1e-6, "{}", out.max_bound_dual);
        // (x₁ − 2)² ≤ 0.25, i.e. x₁ ≥ 1.5: u = x₁ = 1.5 (an elastic slack would let x₁ below),
        // the cone active.
        let mut pb = scalar_problem();
        pb.terminal_alpha = Some(0.25);
        let out = solve_scalar(&pb, false, 0.0, None, None);
        assert_plan(&out, 1.5, 1.5);
        assert!(out.cone_dual > 1e-3, "cone multiplier {}", out.cone_dual);
        // Negative control: a set that holds the unconstrained x₁ = 1 leaves it alone.
        pb.terminal_alpha = Some(1.5);
        let out = solve_scalar(&pb, false, 0.0, None, None);
        assert_plan(&out, 1.0, 1.0);
        assert!(out.cone_dual.abs() <= 1e-6);
    }

    #[test]
    fn an_infeasible_qp_is_reported_and_its_elastic_form_solves() {
        // x₁ = u + 5 with |u| ≤ 0.5 cannot meet x₁ ≤ 0.
        let mut pb = scalar_problem();
        (pb.u_min, pb.u_max, pb.x_max) = (vec![-0.5], vec![0.5], vec![0.0]);
        let out = solve_scalar(&pb, false, 5.0, None, None);
        assert!(matches!(out.status, SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible), "{:?}", out.status);
        // The elastic QP prices the violation x₁ − 0 at 10³ per unit: the least one, u = −0.5.
        let out = solve_scalar(&pb, true, 5.0, None, None);
        assert_plan(&out, -0.5, 4.5);
        // Negative control: with room (x₁ ≤ 10) the hard QP solves (u² + (u + 3)² wants u = −1.5,
        // the box holds it at −0.5).
        pb.x_max = vec![10.0];
        assert_plan(&solve_scalar(&pb, false, 5.0, None, None), -0.5, 4.5);
    }
}
