//! The SQP / RTI iterations around the QP. One SQP iteration is: linearise the model at the
//! iterate, choose the QP's curvature, solve the QP, take a step (line search on the ℓ₁ merit),
//! update the penalties and accuracies, test for convergence.

use std::cell::Cell;
use std::time::Instant;

use clarabel::solver::SolverStatus;

use super::convexify::{clip_stages, convexify, Convexified};
use super::newton::{newton_step, NewtonStep, NextQp};
use super::problem::{Mode, MpcProblem, MpcSettings, Reference, SolveOptions, WarmStart};
use super::qp::{Qp, QpData, QpOutcome};
use super::tuning::*;
use crate::error::{ModelError, MpcError};
use crate::systems::{Dynamics, ModelResult};

type Result<T> = std::result::Result<T, MpcError>;

/// How a solve ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    /// The SQP reached `tol` (for affine dynamics: the QP's optimum).
    Converged,
    /// The SQP stopped at `max_iter` (the plan is the last iterate, usable but not converged).
    MaxIterations,
    /// One real-time iteration was taken.
    RealTimeIteration,
    /// A QP failed (numerical trouble; Clarabel's status in the message): the inputs are the last
    /// iterate's (the initial guess if the first QP failed).
    QpFailed(String),
    /// The linearised state boxes were infeasible, so the QPs softened them (an exact ℓ₁ penalty),
    /// and the plan still leaves them, by this much in total: the boxes may not be reachable.
    StateBoxViolated(f64),
    /// The SQP ended with x̂_N outside the terminal set, by this much in the cone's terms
    /// (‖P^{1/2}(x̂_N − r_N)‖ − √α_v): X_f may not be reachable in N steps from x₀. The inputs are
    /// the plan, closest to X_f at the ℓ₁ merit's price.
    TerminalSetNotReached(f64),
}

impl Status {
    /// One of each status (details zero): the list the bindings publish, so that Python's
    /// `Status` is checked against this one.
    pub fn each() -> [Status; 6] {
        [
            Status::Converged,
            Status::MaxIterations,
            Status::RealTimeIteration,
            Status::QpFailed(String::new()),
            Status::StateBoxViolated(0.0),
            Status::TerminalSetNotReached(0.0),
        ]
    }
    /// The status without its details: "converged", "max_iterations", "rti", "qp_failed",
    /// "terminal_set_not_reached".
    pub fn code(&self) -> &'static str {
        match self {
            Status::Converged => "converged",
            Status::MaxIterations => "max_iterations",
            Status::RealTimeIteration => "rti",
            Status::QpFailed(_) => "qp_failed",
            Status::StateBoxViolated(_) => "state_box_violated",
            Status::TerminalSetNotReached(_) => "terminal_set_not_reached",
        }
    }
    /// A sentence on how the solve ended, with its details.
    pub fn message(&self) -> String {
        match self {
            Status::Converged => "converged to tol".into(),
            Status::MaxIterations => "stopped at max_iter before reaching tol; the plan is the last iterate".into(),
            Status::RealTimeIteration => "one real-time iteration (one QP)".into(),
            Status::QpFailed(s) => format!("a QP failed ({s}); the plan is the last iterate's (the initial guess if the first QP failed)"),
            Status::StateBoxViolated(v) => {
                format!("the plan leaves the state boxes by {v:.3e} in total (they were softened after an infeasible QP)")
            }
            Status::TerminalSetNotReached(v) => format!("the plan ends outside the terminal set by {v:.3e} (‖P^½(x_N − r_N)‖ − √α)"),
        }
    }
    pub fn is_success(&self) -> bool {
        !matches!(self, Status::QpFailed(_) | Status::TerminalSetNotReached(_) | Status::StateBoxViolated(_))
    }
}

/// A plan: inputs u₀ … u_{N−1} and the states x̂₀ … x̂_N the prediction model gives for them.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Row-major N × nu.
    pub inputs: Vec<f64>,
    /// Row-major (N + 1) × nx, a rollout of the prediction model from x₀ with `inputs`.
    pub states: Vec<f64>,
    /// The dynamics multipliers of the last QP (N × nx; empty when no QP succeeded): with the
    /// plan, a primal–dual warm start for the next solve.
    pub multipliers: Vec<f64>,
    /// J of (11) along `states` and `inputs`.
    pub cost: f64,
    /// Σ of how far `states` leave their (tightened) boxes, plus the terminal-set violation.
    pub constraint_violation: f64,
    /// SQP iterations (QPs solved).
    pub iterations: usize,
    pub qp_iterations: u32,
    /// The QPs of `iterations` solved by the Riccati recursion (see `newton`), not Clarabel.
    pub riccati_steps: usize,
    pub status: Status,
    /// Wall time of the whole solve and the part spent inside Clarabel (its data updates and
    /// solves; seconds).
    pub solve_time: f64,
    pub qp_time: f64,
    /// The part spent evaluating the prediction model and its derivatives (seconds).
    pub model_time: f64,
}

/// How [`Mpc::run`] ended: a solve to its end, or one stopped by its `drop` check (the plan is
/// then the rollout of the last iterate's inputs, status `MaxIterations`).
pub(crate) enum Ended {
    Solved(Solution),
    Dropped(Solution),
}

/// Where an SQP iteration stands after its QP, before its line search, in the units of the
/// problem as given: what a start's early drop is decided on (see `multistart`).
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// QPs solved so far, this one included (1 at the first).
    pub iteration: usize,
    /// J at the iterate (its states are variables: they may not be a rollout yet).
    pub cost: f64,
    /// θ at the iterate: the dynamics' defects, the state boxes' and the terminal set's violation.
    pub violation: f64,
    /// The ℓ₁ merit's penalty μ on θ (above twice the QP's largest multiplier).
    pub penalty: f64,
    /// J's slope along the QP's full step, ∇J·(Δx, Δu) (J is convex: a full step lowers J by at
    /// most −slope).
    pub cost_slope: f64,
    /// This QP's step over the last one's (∞-norms; +∞ at the first QP): below
    /// `QUADRATIC_CONTRACTION` the SQP is in its Newton phase, near its local minimum.
    pub contraction: f64,
}

/// The ℓ₁ merit's penalty μ after a QP: kept above `PENALTY_FACTOR` × the QP's largest
/// multiplier (+1), never lowered.
fn raised_penalty(mu: f64, out: &QpOutcome) -> f64 {
    let max_dual = out.dyn_duals.iter().fold(out.max_bound_dual, |m, v| m.max(v.abs()));
    mu.max(PENALTY_FACTOR * max_dual + 1.0)
}

/// A prediction model whose evaluations are timed.
struct Timed<'a> {
    model: &'a dyn Dynamics,
    seconds: Cell<f64>,
}

impl Timed<'_> {
    fn time<T>(&self, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let out = f();
        self.seconds.set(self.seconds.get() + start.elapsed().as_secs_f64());
        out
    }
}

impl Dynamics for Timed<'_> {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn step(&self, x: &[f64], u: &[f64], out: &mut [f64]) -> ModelResult {
        self.time(|| self.model.step(x, u, out))
    }
    fn jacobians(&self, x: &[f64], u: &[f64], a: &mut [f64], b: &mut [f64]) -> ModelResult {
        self.time(|| self.model.jacobians(x, u, a, b))
    }
    fn has_second_derivatives(&self) -> bool {
        self.model.has_second_derivatives()
    }
    fn is_affine(&self) -> bool {
        self.model.is_affine()
    }
    fn weighted_hessian(&self, x: &[f64], u: &[f64], y: &[f64], out: &mut [f64]) -> ModelResult {
        self.time(|| self.model.weighted_hessian(x, u, y, out))
    }
    fn step_stages(&self, xs: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        self.time(|| self.model.step_stages(xs, us, out))
    }
    fn derivatives_stages(
        &self,
        xs: &[f64],
        us: &[f64],
        a: &mut [f64],
        b: &mut [f64],
        hessian: Option<(&[f64], &mut [f64])>,
    ) -> ModelResult {
        self.time(|| self.model.derivatives_stages(xs, us, a, b, hessian))
    }
    fn rollout(&self, x0: &[f64], us: &[f64], out: &mut [f64]) -> ModelResult {
        self.time(|| self.model.rollout(x0, us, out))
    }
}

/// A linearised MPC for one problem shape; the Clarabel solver is kept between calls.
pub struct Mpc {
    /// The problem as given.
    given: MpcProblem,
    /// The problem the SQP works on: Q, R, P divided by `cost_scale` (the same minimisers; weights
    /// of any units then meet the QPs' and the merit's tolerances at the scale they were tuned
    /// for, see `COST_SCALE_RANGE`).
    problem: MpcProblem,
    cost_scale: f64,
    settings: MpcSettings,
    qp: Qp,
    /// The QP with softened state bounds, built when a hard QP is first infeasible.
    elastic: Option<Qp>,
    /// The QP without state bounds (built at first use), solved first while the plan keeps
    /// clear of them: a convex QP whose relaxed solution satisfies the dropped bounds is solved
    /// by it, and a QP without those rows takes fewer and cheaper interior-point iterations.
    relaxed: Option<Qp>,
    /// Solvers of the same problem for the other threads of a parallel multistart (made at
    /// first use, kept between calls).
    helpers: Vec<Mpc>,
}

/// The SQP's iterate: states x₀ … x_N and inputs (multiple shooting: both are variables), f̂ at
/// its stages once evaluated, and the last QP's dynamics multipliers.
struct Iterate {
    x: Vec<f64>,
    u: Vec<f64>,
    f: Option<Vec<f64>>,
    duals: Option<Vec<f64>>,
}

impl Iterate {
    /// A trial point becomes the iterate.
    fn take(&mut self, tr: Trial) {
        (self.x, self.u, self.f) = (tr.x, tr.u, Some(tr.f));
    }

    /// 1 + its largest entry: the tolerance's scale.
    fn scale(&self) -> f64 {
        1.0 + self.u.iter().chain(&self.x).fold(0.0f64, |m, v| m.max(v.abs()))
    }
}

/// The linearised dynamics at an iterate: f̂ᵢ, Aᵢ, Bᵢ per stage, and the Lagrangian's curvature
/// −Σᵣ yᵢᵣ ∇²f̂ᵣ per stage where the model has second derivatives and multipliers are known.
struct Linearisation {
    f: Vec<Vec<f64>>,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    curvature: Option<Vec<Vec<f64>>>,
}

/// The QP's curvature: the exact Newton blocks (shifted along the dynamics) where the reduced
/// Hessian is positive definite, else stage-wise clipped blocks; None for Gauss–Newton.
enum Curvature {
    GaussNewton,
    Exact(Convexified),
    Clipped(Vec<Vec<f64>>),
}

/// What changes from one SQP iteration to the next besides the iterate.
struct Adaptive {
    /// The merit's penalty on the constraint violation.
    mu: f64,
    violation_price: f64,
    /// The highest price allowed: lowered where a QP failed at the price it had.
    price_cap: f64,
    /// Restarts from the rollout of the inputs (see `MAX_ROLLOUT_RESTARTS`).
    restarts: usize,
    /// SQP iterations so far (the curvature's fallback changes after `MIRROR_AFTER`).
    iteration: usize,
    qp_accuracy: f64,
    /// The QPs soften the state bounds (after an infeasible one, for the rest of the solve).
    elastic: bool,
    /// Try the QP without state bounds first (until its plan leaves them, for the rest of the
    /// solve).
    relax_boxes: bool,
    /// Inputs held at a bound by the last QP, and still there.
    pinned: Vec<bool>,
    /// Inputs held at a bound by the last QP and nearer it than the other bound, wherever the
    /// line search left them: the Riccati recursion fixes them on it (an exact step of a fixed
    /// variable), so the next QP's solution is certified with that active set even when a
    /// shortened step or the QP's accuracy left them off it.
    held: Vec<bool>,
    /// The line search's filter (made at the first line search, from its violation).
    filter: Option<Filter>,
    /// The last line search shortened the step (the next one relaxes the filter's merit bound).
    shortened: bool,
    /// The next QP is solved with equilibrated data (the last fallback of `solve_qp_or_recover`).
    equilibrate: bool,
}

/// How the filter accepted a trial point: by a sufficient decrease of the cost (an Armijo step
/// on J where the step is a descent direction for J and the violation is small), or of the
/// violation (the current point then enters the filter).
#[derive(Clone, Copy, Debug, PartialEq)]
enum FilterStep {
    Cost,
    Violation,
}

/// The filter of Wächter & Biegler (2006, §2.3): pairs (θ, J) that later iterates must not be
/// dominated by, and the largest violation allowed.
struct Filter {
    entries: Vec<(f64, f64)>,
    theta_max: f64,
    theta_min: f64,
}

impl Filter {
    fn new(theta0: f64) -> Self {
        Self { entries: Vec::new(), theta_max: FILTER_THETA_MAX * theta0.max(1.0), theta_min: FILTER_THETA_MIN * theta0.max(1.0) }
    }

    /// Whether (θ, J) at step length t is acceptable from (θ₀, J₀) with the cost's slope along
    /// the step.
    fn accepts(&self, theta0: f64, j0: f64, theta: f64, j: f64, t: f64, cost_slope: f64) -> Option<FilterStep> {
        if !(theta.is_finite() && j.is_finite()) || theta > self.theta_max {
            return None;
        }
        if self.entries.iter().any(|&(th, jf)| theta >= (1.0 - FILTER_GAMMA_THETA) * th && j >= jf - FILTER_GAMMA_COST * th) {
            return None;
        }
        let switching = cost_slope < 0.0 && t * (-cost_slope).powf(FILTER_S_COST) > theta0.powf(FILTER_S_THETA);
        if switching && theta0 <= self.theta_min {
            return (j <= j0 + ARMIJO * t * cost_slope).then_some(FilterStep::Cost);
        }
        (theta <= (1.0 - FILTER_GAMMA_THETA) * theta0 || j <= j0 - FILTER_GAMMA_COST * theta0).then_some(FilterStep::Violation)
    }

    fn add(&mut self, theta: f64, j: f64) {
        let entry = ((1.0 - FILTER_GAMMA_THETA) * theta, j - FILTER_GAMMA_COST * theta);
        self.entries.retain(|&(th, jf)| !(th >= entry.0 && jf >= entry.1));
        self.entries.push(entry);
    }
}

/// What the line search measures its trial points from: the base iterate, the QP's step, θ and
/// J at the base, J's slope along the step, and the merit's penalty.
struct Direction {
    x: Vec<f64>,
    u: Vec<f64>,
    dx: Vec<f64>,
    du: Vec<f64>,
    step: f64,
    theta0: f64,
    j0: f64,
    cost_slope: f64,
    mu: f64,
    /// How far the filter may raise the merit (see `dir_accepts`).
    merit_slack: f64,
}

impl Direction {
    #[allow(clippy::too_many_arguments)]
    fn new(
        mpc: &Mpc,
        it: &Iterate,
        lin: &Linearisation,
        out: &QpOutcome,
        reference: &Reference,
        radii: Option<&[f64]>,
        mu: f64,
        step: f64,
    ) -> Self {
        let pb = &mpc.problem;
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let (u_qp, x_qp) = out.z.split_at(n * nu);
        let du: Vec<f64> = u_qp.iter().zip(&it.u).map(|(a, b)| a - b).collect();
        let dx: Vec<f64> = x_qp.iter().zip(&it.x[nx..]).map(|(a, b)| a - b).collect();
        let theta0 = mpc.violation(&lin.f.concat(), &it.x, reference, radii);
        let j0 = cost(pb, &it.x, &it.u, reference);
        let cost_slope = cost_slope(pb, &it.x, &it.u, &dx, &du, reference);
        Self { x: it.x.clone(), u: it.u.clone(), dx, du, step, theta0, j0, cost_slope, mu, merit_slack: FILTER_MERIT_SLACK }
    }
}

/// A trial point of the line search: its inputs, states, f̂ at its stages, θ and J.
struct Trial {
    x: Vec<f64>,
    u: Vec<f64>,
    f: Vec<f64>,
    theta: f64,
    j: f64,
}

/// Whether a trial point at step length t is acceptable from a direction's base point, and how:
/// an Armijo decrease of the ℓ₁ merit (reported as a cost step), or the filter's acceptance
/// with the merit raised by at most the direction's `merit_slack`.
fn dir_accepts(dir: &Direction, filter: &Filter, tr: &Trial, t: f64) -> Option<FilterStep> {
    let slope = dir.cost_slope - dir.mu * dir.theta0;
    let (merit0, merit) = (dir.j0 + dir.mu * dir.theta0, tr.j + dir.mu * tr.theta);
    if merit <= merit0 + ARMIJO * t * slope.min(0.0) {
        return Some(FilterStep::Cost);
    }
    // The filter may not raise the merit far: unbounded, it let the unicycle's start at the
    // origin detour (40 instead of 9 iterations) and boxed starts crawl (see `tuning`).
    filter.accepts(dir.theta0, dir.j0, tr.theta, tr.j, t, dir.cost_slope).filter(|_| merit <= merit0 * (1.0 + dir.merit_slack))
}

/// Running totals of a solve.
#[derive(Default)]
struct Counters {
    iterations: usize,
    qp_iterations: u32,
    riccati_steps: usize,
    qp_time: f64,
}

impl Counters {
    /// A QP's interior-point iterations and time (an infeasible hard QP and its elastic
    /// re-solve are one SQP iteration).
    fn add(&mut self, qp: &QpOutcome) {
        self.qp_time += qp.solve_time;
        self.qp_iterations += qp.iterations;
    }
}

/// A QP solved by the Riccati recursion, in the terms of one solved by Clarabel (no interior-point
/// iterations; its time is the SQP's own).
fn riccati_outcome(step: NewtonStep) -> QpOutcome {
    QpOutcome {
        z: step.z,
        max_bound_dual: step.max_bound_dual,
        dyn_duals: step.dyn_duals,
        input_active: step.input_active,
        cone_dual: 0.0,
        status: SolverStatus::Solved,
        iterations: 0,
        solve_time: 0.0,
    }
}

fn solved(qp: &QpOutcome) -> bool {
    matches!(qp.status, SolverStatus::Solved | SolverStatus::AlmostSolved)
}

impl Mpc {
    pub fn new(given: MpcProblem, settings: MpcSettings) -> Result<Self> {
        given.validate()?;
        settings.validate()?;
        let largest = given.q.iter().chain(&given.r).chain(&given.p).fold(0.0f64, |m, v| m.max(v.abs()));
        let cost_scale = if (COST_SCALE_RANGE.0..=COST_SCALE_RANGE.1).contains(&largest) { 1.0 } else { largest };
        let unit = |m: &[f64]| m.iter().map(|v| v / cost_scale).collect();
        // The terminal set (x − r)ᵀP(x − r) ≤ α is the same set with P/s and α/s.
        let terminal_alpha = given.terminal_alpha.map(|a| a / cost_scale);
        let problem = MpcProblem { q: unit(&given.q), r: unit(&given.r), p: unit(&given.p), terminal_alpha, ..given.clone() };
        let qp = Qp::new(&problem, settings.qp_max_iter, false);
        Ok(Self { given, problem, cost_scale, settings, qp, elastic: None, relaxed: None, helpers: Vec::new() })
    }

    /// The problem as given (the SQP works on a copy with its weights normalised).
    #[allow(clippy::misnamed_getters)]
    pub fn problem(&self) -> &MpcProblem {
        &self.given
    }
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }
    pub fn set_settings(&mut self, settings: MpcSettings) -> Result<()> {
        settings.validate()?;
        if settings.qp_max_iter != self.settings.qp_max_iter {
            self.qp = Qp::new(&self.problem, settings.qp_max_iter, false);
            self.elastic = None;
            self.relaxed = None;
        }
        self.settings = settings;
        self.helpers.clear();
        Ok(())
    }

    /// `k` solvers of this problem and settings for a multistart's other threads (see
    /// `multistart`); given back by [`Mpc::return_helpers`].
    pub(crate) fn take_helpers(&mut self, k: usize) -> Result<Vec<Mpc>> {
        let mut helpers = std::mem::take(&mut self.helpers);
        helpers.truncate(k);
        while helpers.len() < k {
            helpers.push(Mpc::new(self.given.clone(), self.settings)?);
        }
        Ok(helpers)
    }

    pub(crate) fn return_helpers(&mut self, helpers: Vec<Mpc>) {
        if self.helpers.len() < helpers.len() {
            self.helpers = helpers;
        }
    }

    pub(crate) fn check_inputs(
        &self,
        model: &dyn Dynamics,
        x0: &[f64],
        reference: &Reference,
        warm: &WarmStart<'_>,
        radii: Option<&[f64]>,
    ) -> Result<()> {
        let pb = &self.problem;
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        if model.nx() != nx || model.nu() != nu {
            return Err(MpcError::invalid("system", format!("has {}/{} states/inputs, the problem {nx}/{nu}", model.nx(), model.nu())));
        }
        finite_of_len("x0", x0, nx)?;
        finite_of_len("reference", &reference.states, (n + 1) * nx)?;
        finite_of_len("u_ref", &reference.inputs, n * nu)?;
        if let Some(w) = warm.inputs {
            finite_of_len("warm_start", w, n * nu)?;
        }
        if let Some(w) = warm.states {
            finite_of_len("warm_start.states", w, (n + 1) * nx)?;
        }
        if let Some(w) = warm.multipliers {
            finite_of_len("warm_start.multipliers", w, n * nx)?;
        }
        if let Some(r) = radii {
            if r.len() != n + 1 {
                return Err(MpcError::invalid("tightening", format!("expected {} radii (steps 0 … N), got {}", n + 1, r.len())));
            }
            if r.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(MpcError::invalid("tightening", "radii must be finite and >= 0"));
            }
            for (j, &rj) in r.iter().enumerate().skip(1) {
                for c in 0..nx {
                    if pb.x_min[c] + rj > pb.x_max[c] - rj {
                        return Err(MpcError::invalid(
                            "tightening",
                            format!("the tightened state box X_{j} is empty in dimension {c} (radius {rj:.4})"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Solves (11) from x₀ towards `reference`, starting from `warm` (see
    /// `Mpc::initial_iterate`), with state boxes tightened by
    /// `radii[j]` at step j when given.
    pub fn solve(
        &mut self,
        model: &dyn Dynamics,
        x0: &[f64],
        reference: &Reference,
        warm: &WarmStart<'_>,
        radii: Option<&[f64]>,
    ) -> Result<Solution> {
        self.solve_with(&SolveOptions::default(), model, x0, reference, warm, radii)
    }

    /// [`Mpc::solve`] with per-solve options: another mode for this solve only (the solver's
    /// settings stay as they are), and a cancellation check.
    pub fn solve_with(
        &mut self,
        options: &SolveOptions<'_>,
        model: &dyn Dynamics,
        x0: &[f64],
        reference: &Reference,
        warm: &WarmStart<'_>,
        radii: Option<&[f64]>,
    ) -> Result<Solution> {
        match self.run(options, None, model, x0, reference, warm, radii)? {
            Ended::Solved(sol) | Ended::Dropped(sol) => Ok(sol),
        }
    }

    /// The SQP of [`Mpc::solve_with`], asking `drop` after every QP of an SQP iteration with a
    /// line search (not in RTI mode, nor for affine dynamics or with `line_search` off) whether
    /// to stop there: see `multistart`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn run(
        &mut self,
        options: &SolveOptions<'_>,
        drop: Option<&dyn Fn(&Progress) -> bool>,
        model: &dyn Dynamics,
        x0: &[f64],
        reference: &Reference,
        warm: &WarmStart<'_>,
        radii: Option<&[f64]>,
    ) -> Result<Ended> {
        let settings = MpcSettings { mode: options.mode.unwrap_or(self.settings.mode), ..self.settings };
        self.check_inputs(model, x0, reference, warm, radii)?;
        let start = Instant::now();
        let timed = Timed { model, seconds: Cell::new(0.0) };
        let model: &dyn Dynamics = &timed;
        let (nx, nu, n) = (self.problem.nx, self.problem.nu, self.problem.horizon);
        let mut it = self.initial_iterate(model, x0, warm)?;
        let affine = model.is_affine();
        let finest = settings.tol.clamp(QP_ACCURACY_FINEST.0, QP_ACCURACY_FINEST.1);
        let first_accuracy = if affine {
            QP_ACCURACY_AFFINE
        } else if settings.mode == Mode::Rti {
            finest
        } else {
            QP_ACCURACY_START
        };
        let mut adapt = Adaptive {
            mu: 0.0,
            violation_price: VIOLATION_PRICE_START,
            price_cap: VIOLATION_PRICE_RANGE.1,
            restarts: 0,
            iteration: 0,
            qp_accuracy: first_accuracy,
            elastic: false,
            // Decided by the initial iterate alone, so that a solve does not depend on the ones
            // before it.
            relax_boxes: self.qp.has_state_bounds() && within_boxes(&self.problem, &it.x[nx..], radii, RELAX_MARGIN),
            pinned: vec![false; n * nu],
            held: vec![false; n * nu],
            filter: None,
            shortened: false,
            equilibrate: false,
        };
        let mut counters = Counters::default();
        let mut status = Status::MaxIterations;
        let mut multipliers = Vec::new();
        let mut last_step: Option<f64> = None;
        for _ in 0..settings.max_iter {
            options.check()?;
            let lin = linearise(model, &mut it, n)?;
            let tol = settings.tol * it.scale();
            let may_certify = last_step.is_some_and(|s| s <= CERTIFY_BELOW * tol.sqrt());
            adapt.iteration = counters.iterations;
            let mut curvature = self.curvature(&lin, &adapt);
            // The recursion's step is this QP's solution only where the QP has the exact (or
            // Gauss–Newton) curvature.
            let exact = matches!(&curvature, Curvature::GaussNewton) || matches!(&curvature, Curvature::Exact(c) if !c.modified);
            let newton =
                if may_certify || (settings.riccati && exact) { self.newton_step(&it, &lin, reference, radii, &adapt) } else { None };
            if may_certify && newton.as_ref().is_some_and(|s| s.size <= tol) {
                status = Status::Converged;
                break;
            }
            counters.iterations += 1;
            let by_riccati = settings.riccati && exact && newton.is_some();
            counters.riccati_steps += usize::from(by_riccati);
            let out = match newton.filter(|_| by_riccati) {
                Some(step) => riccati_outcome(step),
                None => {
                    let mut out = self.solve_qp_or_recover(&it, &lin, &mut curvature, reference, radii, &mut adapt, &mut counters);
                    if !solved(&out) {
                        let mut sol = self.failure(model, x0, it.u, reference, radii, counters, start, format!("{:?}", out.status))?;
                        sol.model_time = timed.seconds.get();
                        return Ok(Ended::Solved(sol));
                    }
                    if let Curvature::Exact(c) = &curvature {
                        c.unshift_duals(&mut out.dyn_duals, &lin.f, &out.z[n * nu..], nx);
                    }
                    out
                }
            };
            multipliers.clone_from(&out.dyn_duals);
            let step = self.step_size(&it, &out);
            let scale = it.scale();
            let searched = !affine && settings.mode == Mode::Sqp && settings.line_search;
            if let Some(drop) = drop.filter(|_| searched) {
                let contraction = last_step.map_or(f64::INFINITY, |last| step / last);
                if drop(&self.progress(&it, &lin, &out, reference, radii, &adapt, counters.iterations, contraction)) {
                    let mut sol = self.finish(model, x0, it.u, multipliers, reference, radii, status, counters, start, adapt.elastic)?;
                    sol.model_time = timed.seconds.get();
                    return Ok(Ended::Dropped(sol));
                }
            }
            if affine || settings.mode == Mode::Rti || !settings.line_search {
                self.take_full_step(&mut it, &out);
                if settings.mode == Mode::Rti {
                    status = Status::RealTimeIteration;
                    break;
                }
                if affine {
                    status = Status::Converged;
                    break;
                }
            }
            let previous_duals = it.duals.take();
            let (at_accuracy_floor, length) = if settings.line_search && settings.mode == Mode::Sqp {
                self.line_search(model, &mut it, &lin, &out, reference, radii, &mut adapt, step, scale)?
            } else {
                (false, 1.0)
            };
            // Not with softened boxes: there short steps trade the violation by design, and
            // damped multipliers stalled the QPs of an infeasible, badly scaled reactor (tests).
            let dual_length = if adapt.elastic { 1.0 } else { length };
            it.duals = Some(dual_step(previous_duals.as_deref(), &out.dyn_duals, dual_length));
            if length < MIN_STEP_LENGTH && adapt.elastic && adapt.restarts < MAX_ROLLOUT_RESTARTS {
                restart_from_rollout(model, x0, &mut it, &mut adapt, n)?;
            }
            // A recursion's step is exact, but the quadratic stop keeps its condition: the accuracy
            // is at its finest only after steps that contracted.
            let accuracy_used = adapt.qp_accuracy;
            self.update(&mut adapt, &it, &out, step, scale, finest);
            // A full exact Newton step that contracted (or the first from a primal–dual warm
            // start, if small): the next QP may be the last, so it is solved to the finest
            // accuracy (bound-held inputs approach their bounds only as fast as the QP accuracy).
            let newton = matches!(&curvature, Curvature::Exact(c) if !c.modified) && length == 1.0;
            let contracting = match last_step {
                Some(last) => step <= QUADRATIC_CONTRACTION * last,
                None => warm.multipliers.is_some() && step <= QUADRATIC_CONTRACTION * scale,
            };
            if newton && contracting {
                adapt.qp_accuracy = finest;
            }
            let quadratic = newton && accuracy_used <= finest && self.quadratic_stop(step, last_step, scale);
            if step <= settings.tol * scale || at_accuracy_floor || quadratic {
                status = Status::Converged;
                break;
            }
            last_step = Some(step);
        }
        let mut sol = self.finish(model, x0, it.u, multipliers, reference, radii, status, counters, start, adapt.elastic)?;
        sol.model_time = timed.seconds.get();
        Ok(Ended::Solved(sol))
    }

    /// Where an SQP iteration stands once its QP is solved, in the given problem's units.
    #[allow(clippy::too_many_arguments)]
    fn progress(
        &self,
        it: &Iterate,
        lin: &Linearisation,
        out: &QpOutcome,
        reference: &Reference,
        radii: Option<&[f64]>,
        adapt: &Adaptive,
        iteration: usize,
        contraction: f64,
    ) -> Progress {
        let pb = &self.problem;
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let (u_qp, x_qp) = out.z.split_at(n * nu);
        let du: Vec<f64> = u_qp.iter().zip(&it.u).map(|(a, b)| a - b).collect();
        let dx: Vec<f64> = x_qp.iter().zip(&it.x[nx..]).map(|(a, b)| a - b).collect();
        // The merit's penalty as the line search is about to raise it.
        let mu = raised_penalty(adapt.mu, out);
        let s = self.cost_scale;
        Progress {
            iteration,
            cost: cost(pb, &it.x, &it.u, reference) * s,
            violation: self.violation(&lin.f.concat(), &it.x, reference, radii),
            penalty: mu * s,
            cost_slope: cost_slope(pb, &it.x, &it.u, &dx, &du, reference) * s,
            contraction,
        }
    }

    /// Whether a full exact Newton step of this size ends within `tol`: where the steps contract
    /// quadratically (sₖ ≈ C·sₖ₋₁², at least `QUADRATIC_CONTRACTION`-fold), the next step would be
    /// about C·sₖ² = sₖ³/sₖ₋₁²; when that is below tol no further QP is needed to confirm it.
    fn quadratic_stop(&self, step: f64, last_step: Option<f64>, scale: f64) -> bool {
        last_step.is_some_and(|last| step <= QUADRATIC_CONTRACTION * last && step.powi(3) <= self.settings.tol * scale * last * last)
    }

    /// The next QP's solution where the Riccati recursion (see `newton`) certifies it: not with
    /// softened boxes.
    fn newton_step(
        &self,
        it: &Iterate,
        lin: &Linearisation,
        reference: &Reference,
        radii: Option<&[f64]>,
        adapt: &Adaptive,
    ) -> Option<NewtonStep> {
        if adapt.elastic {
            return None;
        }
        let pb = &self.problem;
        let (nx, n) = (pb.nx, pb.horizon);
        let next = NextQp { x: &it.x, u: &it.u, a: &lin.a, b: &lin.b, f: &lin.f, curvature: lin.curvature.as_deref(), pinned: &adapt.held };
        let state_bounds = |k: usize, c: usize| {
            let r = radii.map_or(0.0, |r| r[k]);
            (pb.x_min[c] + r, pb.x_max[c] - r)
        };
        let inside_terminal = |x_n: &[f64]| self.qp.terminal_inactive(x_n, reference.state(n, nx));
        newton_step(pb, &next, reference, state_bounds, inside_terminal)
    }

    /// Inputs from the warm start (zeros by default), clipped to the box; states from the warm
    /// start (first row x₀), else from a rollout of warm-start inputs, else all at x₀ (for an
    /// unstable system the rollout of zero inputs runs away, and a cold start from it ends in
    /// poor local minima); duals from the warm start.
    fn initial_iterate(&self, model: &dyn Dynamics, x0: &[f64], warm: &WarmStart<'_>) -> Result<Iterate> {
        let (nx, nu, n) = (self.problem.nx, self.problem.nu, self.problem.horizon);
        let mut u = warm.inputs.map_or_else(|| vec![0.0; n * nu], <[f64]>::to_vec);
        clamp(&mut u, &self.problem);
        let (x, f) = match (warm.states, warm.inputs) {
            (Some(s), _) => {
                let mut x = s.to_vec();
                x[..nx].copy_from_slice(x0);
                (x, None)
            }
            (None, None) => (x0.repeat(n + 1), None),
            (None, Some(_)) => {
                let x = rollout(model, x0, &u, n)?;
                // Along a rollout, f̂(xᵢ, uᵢ) = xᵢ₊₁: no evaluation needed.
                let f = x[nx..].to_vec();
                (x, Some(f))
            }
        };
        let duals = warm.multipliers.map(|y| y.iter().map(|v| v / self.cost_scale).collect());
        Ok(Iterate { x, u, f, duals })
    }

    /// The QP's curvature at the iterate: Gauss–Newton without the Lagrangian's curvature, else
    /// the exact Newton blocks where the reduced Hessian is positive definite. Where it is not:
    /// in the first `MIRROR_AFTER` iterations each stage block clipped on its own (far from a
    /// solution this finds the better minimum more often), later the Riccati sweep with every
    /// indefinite R̃ₖ mirrored (a regularised Newton step that keeps the curvature's coupling
    /// along the dynamics; with clipping alone the tail crawled linearly, up to 100 iterations).
    /// Measurements in README.
    fn curvature(&self, lin: &Linearisation, adapt: &Adaptive) -> Curvature {
        let Some(curv) = &lin.curvature else { return Curvature::GaussNewton };
        // Not with softened boxes: there the mirrored steps stalled an infeasible pendulum.
        let mirror = (adapt.iteration >= MIRROR_AFTER && !adapt.elastic).then_some(MIRROR_FLOOR);
        match convexify(&self.problem, &lin.a, &lin.b, curv, &adapt.pinned, mirror) {
            Some(c) => Curvature::Exact(c),
            None => Curvature::Clipped(clip_stages(&self.problem, curv)),
        }
    }

    fn solve_qp(
        &mut self,
        it: &Iterate,
        lin: &Linearisation,
        curvature: &Curvature,
        reference: &Reference,
        radii: Option<&[f64]>,
        adapt: &mut Adaptive,
    ) -> QpOutcome {
        let nx = self.problem.nx;
        let offsets = offsets(lin, &it.x, &it.u, nx, self.problem.nu);
        let (extra, x_linear) = match curvature {
            Curvature::GaussNewton => (None, None),
            Curvature::Exact(c) => (Some(c.extra.as_slice()), Some(c.linear_correction(&lin.f, &it.x, nx))),
            Curvature::Clipped(blocks) => (Some(blocks.as_slice()), None),
        };
        let zbar: Vec<f64> = it.u.iter().chain(&it.x[nx..]).copied().collect();
        let data = QpData {
            a: &lin.a,
            b: &lin.b,
            offsets: &offsets,
            reference,
            radii,
            curvature: extra,
            x_linear: x_linear.as_deref(),
            zbar: &zbar,
            accuracy: adapt.qp_accuracy,
            violation_price: adapt.violation_price,
            equilibrate: adapt.equilibrate,
        };
        let (pb, max_iter) = (&self.problem, self.settings.qp_max_iter);
        if adapt.elastic {
            return self.elastic.get_or_insert_with(|| Qp::new(pb, max_iter, true)).solve(&data);
        }
        let mut tried = None;
        if adapt.relax_boxes {
            let unboxed = || MpcProblem { x_min: vec![f64::NEG_INFINITY; nx], x_max: vec![f64::INFINITY; nx], ..pb.clone() };
            let out = self.relaxed.get_or_insert_with(|| Qp::new(&unboxed(), max_iter, false)).solve(&data);
            if solved(&out) && within_boxes(pb, &out.z[pb.horizon * pb.nu..], radii, 0.0) {
                return out;
            }
            adapt.relax_boxes = false;
            tried = Some(out);
        }
        let mut out = self.qp.solve(&data);
        if let Some(first) = tried {
            out.iterations += first.iterations;
            out.solve_time += first.solve_time;
        }
        out
    }

    /// The QP of an iteration, and where it fails the fallbacks in turn: clipped blocks instead of
    /// a mirrored R̃ (mirrored along a long horizon, R̃ₖ and Pₖ can grow past what Clarabel solves,
    /// DualInfeasible at 1e12); softened state boxes when the linearised ones are infeasible
    /// (for the rest of the solve); a lower slack price when Clarabel stalls on the slacks of an
    /// infeasible problem (InsufficientProgress at 1e6 on a pendulum that must leave its box),
    /// which then caps the price; last, the same QP with equilibrated data. Every QP solved is
    /// counted.
    #[allow(clippy::too_many_arguments)]
    fn solve_qp_or_recover(
        &mut self,
        it: &Iterate,
        lin: &Linearisation,
        curvature: &mut Curvature,
        reference: &Reference,
        radii: Option<&[f64]>,
        adapt: &mut Adaptive,
        counters: &mut Counters,
    ) -> QpOutcome {
        let mut out = self.solve_qp(it, lin, curvature, reference, radii, adapt);
        counters.add(&out);
        if !solved(&out) && matches!(&*curvature, Curvature::Exact(c) if c.modified) {
            *curvature = Curvature::Clipped(clip_stages(&self.problem, lin.curvature.as_deref().unwrap_or_default()));
            out = self.solve_qp(it, lin, curvature, reference, radii, adapt);
            counters.add(&out);
        }
        if !solved(&out) && !adapt.elastic && self.qp.has_state_bounds() {
            adapt.elastic = true;
            out = self.solve_qp(it, lin, curvature, reference, radii, adapt);
            counters.add(&out);
        }
        while !solved(&out) && (adapt.elastic || self.qp.has_terminal_set()) && adapt.violation_price > VIOLATION_PRICE_RANGE.0 {
            adapt.price_cap = (adapt.violation_price / PRICE_BACKOFF).max(VIOLATION_PRICE_RANGE.0);
            adapt.violation_price = adapt.price_cap;
            out = self.solve_qp(it, lin, curvature, reference, radii, adapt);
            counters.add(&out);
        }
        if !solved(&out) {
            // Badly scaled data (a temperature of 350 K next to a concentration of 0.5 mol/L,
            // Jacobian entries of 10³) can stall Clarabel's unequilibrated interior point.
            adapt.equilibrate = true;
            out = self.solve_qp(it, lin, curvature, reference, radii, adapt);
            adapt.equilibrate = false;
            counters.add(&out);
        }
        out
    }

    /// ∞-norm of the QP's step from the iterate.
    fn step_size(&self, it: &Iterate, out: &QpOutcome) -> f64 {
        let (nx, nu, n) = (self.problem.nx, self.problem.nu, self.problem.horizon);
        let (u_qp, x_qp) = out.z.split_at(n * nu);
        let du = u_qp.iter().zip(&it.u).map(|(a, b)| (a - b).abs());
        let dx = x_qp.iter().zip(&it.x[nx..]).map(|(a, b)| (a - b).abs());
        du.chain(dx).fold(0.0f64, f64::max)
    }

    fn take_full_step(&self, it: &mut Iterate, out: &QpOutcome) {
        let (nx, nu, n) = (self.problem.nx, self.problem.nu, self.problem.horizon);
        let (u_qp, x_qp) = out.z.split_at(n * nu);
        it.u.copy_from_slice(u_qp);
        clamp(&mut it.u, &self.problem);
        it.x[nx..].copy_from_slice(x_qp);
        it.f = None;
    }

    /// The step from the iterate along the QP's direction. A trial point is accepted when the ℓ₁
    /// merit J + μ·θ (θ: the dynamics defect, state-box and terminal-set violation) decreases
    /// enough, or when the filter accepts it (IPOPT's rule: J or θ decreases enough against the
    /// current point and no filter entry dominates it) and the merit rises by at most
    /// `FILTER_MERIT_SLACK` (`FILTER_MERIT_SLACK_AFTER_SHORTENED` right after a line search that
    /// shortened the step); else the step is halved. The merit alone, with μ above the
    /// large multipliers of these problems, cut most steps to a quarter where the full step
    /// lowered both J and θ a little less than the linear model promised. Returns whether the SQP
    /// sits at the QPs' accuracy floor (no decrease along a step this small; the iterate is then
    /// left as it is) and the step length taken.
    #[allow(clippy::too_many_arguments)]
    fn line_search(
        &self,
        model: &dyn Dynamics,
        it: &mut Iterate,
        lin: &Linearisation,
        out: &QpOutcome,
        reference: &Reference,
        radii: Option<&[f64]>,
        adapt: &mut Adaptive,
        step: f64,
        scale: f64,
    ) -> Result<(bool, f64)> {
        adapt.mu = raised_penalty(adapt.mu, out);
        let mut dir = Direction::new(self, it, lin, out, reference, radii, adapt.mu, step);
        if adapt.shortened {
            dir.merit_slack = FILTER_MERIT_SLACK_AFTER_SHORTENED;
        }
        let mut filter = adapt.filter.take().unwrap_or_else(|| Filter::new(dir.theta0));
        let full = self.trial(model, &dir, 1.0, reference, radii)?;
        let mut taken = None;
        if let Some(tr) = full {
            if let Some(how) = dir_accepts(&dir, &filter, &tr, 1.0) {
                if how == FilterStep::Violation {
                    filter.add(dir.theta0, dir.j0);
                }
                it.take(tr);
                taken = Some((false, 1.0));
            }
        }
        adapt.shortened = taken.is_none();
        let result = match taken {
            Some(t) => Ok(t),
            None => self.backtrack(model, it, &dir, BACKTRACK, &mut filter, reference, radii, scale),
        };
        adapt.filter = Some(filter);
        result
    }

    /// The point at step length t along a direction, or None where the model cannot evaluate it
    /// (a compensator failure; what user code raised is the caller's).
    fn trial(&self, model: &dyn Dynamics, dir: &Direction, t: f64, reference: &Reference, radii: Option<&[f64]>) -> Result<Option<Trial>> {
        let pb = &self.problem;
        let (nx, n) = (pb.nx, pb.horizon);
        let mut u: Vec<f64> = dir.u.iter().zip(&dir.du).map(|(a, d)| a + t * d).collect();
        clamp(&mut u, pb);
        let mut x = dir.x.clone();
        x[nx..].iter_mut().zip(&dir.dx).for_each(|(a, d)| *a += t * d);
        let mut f = vec![0.0; n * nx];
        match model.step_stages(&x[..n * nx], &u, &mut f) {
            Ok(()) => {}
            Err(e) if matches!(e, ModelError::Raised(_)) || t < MIN_STEP_LENGTH => return Err(e.into()),
            Err(_) => return Ok(None),
        }
        let theta = self.violation(&f, &x, reference, radii);
        let j = cost(pb, &x, &u, reference);
        Ok(Some(Trial { x, u, f, theta, j }))
    }

    /// θ: the dynamics defect, the state boxes' and the terminal set's violation.
    fn violation(&self, f: &[f64], x: &[f64], reference: &Reference, radii: Option<&[f64]>) -> f64 {
        let (nx, n) = (self.problem.nx, self.problem.horizon);
        defect(f, x, nx) + box_violation(&self.problem, x, radii) + self.qp.terminal_violation(&x[n * nx..], reference.state(n, nx))
    }

    /// Backtracking from step length `t` along a direction from its base point: the first
    /// acceptable trial becomes the iterate. Returns whether the SQP sits at the QPs' accuracy
    /// floor and the length taken.
    #[allow(clippy::too_many_arguments)]
    fn backtrack(
        &self,
        model: &dyn Dynamics,
        it: &mut Iterate,
        dir: &Direction,
        mut t: f64,
        filter: &mut Filter,
        reference: &Reference,
        radii: Option<&[f64]>,
        scale: f64,
    ) -> Result<(bool, f64)> {
        loop {
            let Some(tr) = self.trial(model, dir, t, reference, radii)? else {
                t *= BACKTRACK;
                continue;
            };
            let how = dir_accepts(dir, filter, &tr, t);
            if how.is_some() || t < MIN_STEP_LENGTH {
                if how == Some(FilterStep::Violation) {
                    filter.add(dir.theta0, dir.j0);
                }
                let at_floor = how.is_none() && dir.step <= self.settings.tol.sqrt() * scale;
                if !at_floor {
                    it.take(tr);
                }
                return Ok((at_floor, t));
            }
            t *= BACKTRACK;
        }
    }

    /// Pinned inputs, the terminal price and the next QP's accuracy after an iteration.
    fn update(&self, adapt: &mut Adaptive, it: &Iterate, out: &QpOutcome, step: f64, scale: f64, finest: f64) {
        let nu = self.problem.nu;
        for (i, active) in out.input_active.iter().enumerate() {
            adapt.pinned[i] = active.is_some_and(|b| (it.u[i] - b).abs() <= AT_BOUND * (1.0 + b.abs()));
            let (lo, hi) = (self.problem.u_min[i % nu], self.problem.u_max[i % nu]);
            adapt.held[i] = active.is_some_and(|b| (it.u[i] - b).abs() <= (it.u[i] - if b == hi { lo } else { hi }).abs());
        }
        let largest = out.dyn_duals.iter().fold(out.max_bound_dual.max(out.cone_dual.abs()), |m, v| m.max(v.abs()));
        adapt.violation_price = (VIOLATION_PRICE_FACTOR * (1.0 + largest)).clamp(VIOLATION_PRICE_RANGE.0, adapt.price_cap);
        adapt.qp_accuracy = (QP_ACCURACY_PER_STEP * step / scale).clamp(finest, QP_ACCURACY_START);
    }

    /// The plan for the final inputs: their rollout, its cost and constraint violation, and the
    /// terminal-set status.
    #[allow(clippy::too_many_arguments)]
    /// (`elastic`: the QPs softened the state boxes; a real-time iteration then reports a
    /// violation too.)
    fn finish(
        &self,
        model: &dyn Dynamics,
        x0: &[f64],
        u: Vec<f64>,
        multipliers: Vec<f64>,
        reference: &Reference,
        radii: Option<&[f64]>,
        mut status: Status,
        counters: Counters,
        start: Instant,
        elastic: bool,
    ) -> Result<Solution> {
        let pb = &self.problem;
        let (nx, n) = (pb.nx, pb.horizon);
        let x = rollout(model, x0, &u, n)?;
        let cost = cost(&self.given, &x, &u, reference);
        let multipliers: Vec<f64> = multipliers.iter().map(|v| v * self.cost_scale).collect();
        // The terminal cone is elastic in the QPs: say so when the plan ends outside X_f (in the
        // given P's terms: the scaled cone's violation times √s).
        let terminal = self.qp.terminal_violation(&x[n * nx..], reference.state(n, nx)) * self.cost_scale.sqrt();
        let boxes = box_violation(pb, &x, radii);
        let box_scale = pb.x_min.iter().chain(&pb.x_max).filter(|v| v.abs() < LOOSE_BOUND).fold(1.0f64, |m, v| m.max(1.0 + v.abs()));
        let checked = matches!(status, Status::Converged | Status::MaxIterations) || (status == Status::RealTimeIteration && elastic);
        if checked {
            if boxes > VIOLATION_TOLERANCE * box_scale {
                status = Status::StateBoxViolated(boxes);
            } else if terminal > VIOLATION_TOLERANCE * (1.0 + self.given.terminal_alpha.unwrap_or(0.0).sqrt()) {
                status = Status::TerminalSetNotReached(terminal);
            }
        }
        let constraint_violation = boxes + terminal;
        Ok(Solution {
            inputs: u,
            states: x,
            multipliers,
            cost,
            constraint_violation,
            iterations: counters.iterations,
            qp_iterations: counters.qp_iterations,
            riccati_steps: counters.riccati_steps,
            status,
            solve_time: start.elapsed().as_secs_f64(),
            qp_time: counters.qp_time,
            model_time: 0.0,
        })
    }

    /// A failed QP: the last iterate's plan (the initial guess if it was the first QP), with the
    /// failure in the status.
    #[allow(clippy::too_many_arguments)]
    fn failure(
        &self,
        model: &dyn Dynamics,
        x0: &[f64],
        guess_u: Vec<f64>,
        reference: &Reference,
        radii: Option<&[f64]>,
        counters: Counters,
        start: Instant,
        why: String,
    ) -> Result<Solution> {
        self.finish(model, x0, guess_u, Vec::new(), reference, radii, Status::QpFailed(why), counters, start, false)
    }
}

fn finite_of_len(arg: &'static str, v: &[f64], len: usize) -> Result<()> {
    if v.len() != len {
        return Err(MpcError::invalid(arg, format!("expected {len} entries, got {}", v.len())));
    }
    if v.iter().any(|x| !x.is_finite()) {
        return Err(MpcError::invalid(arg, "contains NaN or infinite values"));
    }
    Ok(())
}

/// x̂₀ = x₀, x̂_{i+1} = f̂(x̂ᵢ, uᵢ); row-major (N+1) × nx.
pub(crate) fn rollout(model: &dyn Dynamics, x0: &[f64], u: &[f64], n: usize) -> Result<Vec<f64>> {
    let mut x = vec![0.0; (n + 1) * model.nx()];
    model.rollout(x0, u, &mut x)?;
    Ok(x)
}

/// f̂ (reused when the iterate already has it), Aᵢ, Bᵢ and, with multipliers, the Lagrangian's
/// curvature at every stage of the iterate.
fn linearise(model: &dyn Dynamics, it: &mut Iterate, n: usize) -> Result<Linearisation> {
    let (nx, nu) = (model.nx(), model.nu());
    let d = nx + nu;
    let xs = &it.x[..n * nx];
    let f = match it.f.take() {
        Some(f) => f,
        None => {
            let mut f = vec![0.0; n * nx];
            model.step_stages(xs, &it.u, &mut f)?;
            f
        }
    };
    let (mut a, mut b) = (vec![0.0; n * nx * nx], vec![0.0; n * nx * nu]);
    // Clarabel's sign convention: the Lagrangian is J + Σ yᵢᵀ(x_{i+1} − f̂(xᵢ, uᵢ)).
    let neg_duals: Option<Vec<f64>> =
        it.duals.as_ref().filter(|_| model.has_second_derivatives() && !model.is_affine()).map(|y| y.iter().map(|v| -v).collect());
    let mut h = vec![0.0; if neg_duals.is_some() { n * d * d } else { 0 }];
    model.derivatives_stages(xs, &it.u, &mut a, &mut b, neg_duals.as_deref().map(|y| (y, h.as_mut_slice())))?;
    let lin = Linearisation {
        f: f.chunks_exact(nx).map(<[f64]>::to_vec).collect(),
        a: a.chunks_exact(nx * nx).map(<[f64]>::to_vec).collect(),
        b: b.chunks_exact(nx * nu).map(<[f64]>::to_vec).collect(),
        curvature: neg_duals.map(|_| h.chunks_exact(d * d).map(<[f64]>::to_vec).collect()),
    };
    it.f = Some(f);
    Ok(lin)
}

/// The multipliers after a step of length t: y + t·(y_QP − y) (y = 0 before the first), as
/// IPOPT steps its multipliers with the primal step. A shortened step is taken where the QP's
/// model is poor, and so are its multipliers: from a cold start on an unstable linearisation
/// (Van der Pol, states all at x₀) the first QP's reached 5·10⁵, and taken whole, their
/// curvature Σ yᵣ∇²f̂ᵣ grew with them tenfold an iteration until no QP could be solved.
fn dual_step(previous: Option<&[f64]>, qp: &[f64], t: f64) -> Vec<f64> {
    match previous {
        Some(y) if t < 1.0 => y.iter().zip(qp).map(|(a, b)| a + t * (b - a)).collect(),
        None if t < 1.0 => qp.iter().map(|b| t * b).collect(),
        _ => qp.to_vec(),
    }
}

/// Where no step along the softened QP's direction lowers the merit (linearised at states far
/// from a trajectory, its plan leaves the boxes more than it closes the defects): the states
/// become the rollout of the inputs (no defects), so that the QPs trade cost against the boxes'
/// violation alone, and the filter starts afresh.
fn restart_from_rollout(model: &dyn Dynamics, x0: &[f64], it: &mut Iterate, adapt: &mut Adaptive, n: usize) -> Result<()> {
    let nx = model.nx();
    it.x = rollout(model, x0, &it.u, n)?;
    it.f = Some(it.x[nx..].to_vec());
    adapt.filter = None;
    adapt.shortened = false;
    adapt.restarts += 1;
    Ok(())
}

/// fᵢ − Aᵢx̄ᵢ − Bᵢūᵢ, with the x₀ term kept on the right (x₀ is data, not a variable).
fn offsets(lin: &Linearisation, x: &[f64], u: &[f64], nx: usize, nu: usize) -> Vec<Vec<f64>> {
    (0..lin.f.len())
        .map(|i| {
            (0..nx)
                .map(|r| {
                    let bu: f64 = (0..nu).map(|c| lin.b[i][r * nu + c] * u[i * nu + c]).sum();
                    // For i = 0, A₀(x₀ − x̄₀) vanishes: x₀ is data and equals x̄₀.
                    let ax: f64 = if i == 0 { 0.0 } else { (0..nx).map(|c| lin.a[i][r * nx + c] * x[i * nx + c]).sum() };
                    lin.f[i][r] - ax - bu
                })
                .collect()
        })
        .collect()
}

fn clamp(u: &mut [f64], pb: &MpcProblem) {
    for (i, v) in u.iter_mut().enumerate() {
        *v = v.clamp(pb.u_min[i % pb.nu], pb.u_max[i % pb.nu]);
    }
}

/// ‖x_{i+1} − f̂ᵢ‖₁ summed over the stages.
fn defect(f: &[f64], x: &[f64], nx: usize) -> f64 {
    f.iter().zip(&x[nx..]).map(|(a, b)| (a - b).abs()).sum()
}

/// Whether states x₁ … x_N (row-major) lie within the bounds the QPs impose (finite, below
/// `LOOSE_BOUND`, tightened by the radii) and `margin` of the box's size (its width, or 1 + |b|
/// for a one-sided bound) away from them.
fn within_boxes(pb: &MpcProblem, x: &[f64], radii: Option<&[f64]>, margin: f64) -> bool {
    let nx = pb.nx;
    let (lo_ok, hi_ok) = (|b: f64| b.abs() < LOOSE_BOUND, |b: f64| b.abs() < LOOSE_BOUND);
    let size: Vec<f64> = (0..nx)
        .map(|c| {
            let (lo, hi) = (pb.x_min[c], pb.x_max[c]);
            if lo_ok(lo) && hi_ok(hi) {
                hi - lo
            } else {
                1.0 + if lo_ok(lo) { lo.abs() } else { hi.abs() }
            }
        })
        .collect();
    x.chunks_exact(nx).enumerate().all(|(k, xs)| {
        let r = radii.map_or(0.0, |r| r[k + 1]);
        xs.iter().enumerate().all(|(c, &v)| {
            let (lo, hi, m) = (pb.x_min[c], pb.x_max[c], margin * size[c]);
            (!lo_ok(lo) || v >= lo + r + m) && (!hi_ok(hi) || v <= hi - r - m)
        })
    })
}

/// Σ over steps 1 … N of how far the states leave their (tightened) boxes.
fn box_violation(pb: &MpcProblem, x: &[f64], radii: Option<&[f64]>) -> f64 {
    let nx = pb.nx;
    (1..=pb.horizon)
        .map(|i| {
            let r = radii.map_or(0.0, |r| r[i]);
            (0..nx)
                .map(|c| {
                    let v = x[i * nx + c];
                    (pb.x_min[c] + r - v).max(0.0) + (v - pb.x_max[c] + r).max(0.0)
                })
                .sum::<f64>()
        })
        .sum()
}

/// ‖v − w‖²_M.
fn quad(m: &[f64], v: &[f64], w: &[f64]) -> f64 {
    let n = v.len();
    (0..n).map(|i| (v[i] - w[i]) * (0..n).map(|k| m[i * n + k] * (v[k] - w[k])).sum::<f64>()).sum()
}

/// J of (11): Σᵢ₌₀^{N−1} ‖xᵢ − rᵢ‖²_Q + ‖uᵢ − u_refᵢ‖²_R + ‖x_N − r_N‖²_P.
pub(crate) fn cost(pb: &MpcProblem, x: &[f64], u: &[f64], r: &Reference) -> f64 {
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let stage = |i: usize| quad(&pb.q, &x[i * nx..(i + 1) * nx], r.state(i, nx)) + quad(&pb.r, &u[i * nu..(i + 1) * nu], r.input(i, nu));
    (0..n).map(stage).sum::<f64>() + quad(&pb.p, &x[n * nx..], r.state(n, nx))
}

/// ∇J · (Δx, Δu) (x₀ is fixed).
fn cost_slope(pb: &MpcProblem, x: &[f64], u: &[f64], dx: &[f64], du: &[f64], r: &Reference) -> f64 {
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let mut s = 0.0;
    for i in 0..n {
        let (ui, ur) = (&u[i * nu..(i + 1) * nu], r.input(i, nu));
        for a in 0..nu {
            s += 2.0 * (0..nu).map(|k| pb.r[a * nu + k] * (ui[k] - ur[k])).sum::<f64>() * du[i * nu + a];
        }
    }
    for i in 1..=n {
        let (w, xr) = (if i == n { &pb.p } else { &pb.q }, r.state(i, nx));
        for a in 0..nx {
            let g: f64 = 2.0 * (0..nx).map(|k| w[a * nx + k] * (x[i * nx + k] - xr[k])).sum::<f64>();
            s += g * dx[(i - 1) * nx + a];
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_filter_takes_a_sufficient_decrease_of_either_measure_and_nothing_else() {
        let f = Filter::new(1.0);
        // violation down by more than γ_θ θ₀: accepted for the violation
        assert_eq!(f.accepts(1.0, 5.0, 0.5, 6.0, 1.0, 1.0), Some(FilterStep::Violation));
        // cost down by more than γ_J θ₀ at the same violation: accepted as well
        assert_eq!(f.accepts(1.0, 5.0, 1.0, 4.0, 1.0, 1.0), Some(FilterStep::Violation));
        // neither decreases enough: rejected
        assert_eq!(f.accepts(1.0, 5.0, 1.0, 5.0, 1.0, 1.0), None);
        // NaN, and a violation above θ_max = 10⁴ θ₀
        assert_eq!(f.accepts(1.0, 5.0, f64::NAN, 0.0, 1.0, 1.0), None);
        assert_eq!(f.accepts(1.0, 5.0, 2e4, 0.0, 1.0, 1.0), None);
    }

    #[test]
    fn a_filter_entry_rejects_the_points_it_dominates() {
        let mut f = Filter::new(1.0);
        f.add(1.0, 5.0);
        // dominated by (θ, J) = (1, 5) (up to the margins): rejected although better than θ₀ = 2
        assert_eq!(f.accepts(2.0, 9.0, 1.0, 5.0, 1.0, 1.0), None);
        // better in the violation than the entry: accepted
        assert_eq!(f.accepts(2.0, 9.0, 0.5, 6.0, 1.0, 1.0), Some(FilterStep::Violation));
        // a new entry that dominates the old one replaces it
        f.add(0.5, 4.0);
        assert_eq!(f.entries.len(), 1);
    }

    #[test]
    fn near_feasibility_a_descent_step_needs_armijo_on_the_cost() {
        let f = Filter::new(1.0);
        let (theta0, j0, slope) = (1e-6, 5.0, -1.0);
        // switching condition holds (tiny θ₀, descent): Armijo on J decides
        assert_eq!(f.accepts(theta0, j0, 0.0, j0 - 1e-3, 1.0, slope), Some(FilterStep::Cost));
        assert_eq!(f.accepts(theta0, j0, 0.0, j0 - 1e-6 * ARMIJO, 1.0, slope), None);
    }

    #[test]
    fn away_from_feasibility_a_descent_step_is_judged_on_the_violation() {
        // θ₀ = 1e-3 is above θ_min = 1e-4: the switching condition holds (descent, t·1 > θ₀^1.1)
        // but the step is a violation step, not an Armijo step on J.
        let f = Filter::new(1.0);
        assert_eq!(f.accepts(1e-3, 5.0, 0.0, 5.0 - 1e-3, 1.0, -1.0), Some(FilterStep::Violation));
        // At θ₀ = 1e-6 the same trial is a cost step (the control).
        assert_eq!(f.accepts(1e-6, 5.0, 0.0, 5.0 - 1e-3, 1.0, -1.0), Some(FilterStep::Cost));
    }

    fn direction(theta0: f64, j0: f64, cost_slope: f64, mu: f64) -> Direction {
        let none = Vec::new;
        Direction { x: none(), u: none(), dx: none(), du: none(), step: 1.0, theta0, j0, cost_slope, mu, merit_slack: FILTER_MERIT_SLACK }
    }

    fn trial(theta: f64, j: f64) -> Trial {
        Trial { x: Vec::new(), u: Vec::new(), f: Vec::new(), theta, j }
    }

    #[test]
    fn a_trial_point_needs_an_armijo_merit_decrease_or_the_filter_within_the_merit_slack() {
        // θ₀ = 1, J₀ = 5, μ = 10: merit₀ = 15, the merit's slope −1 − 10 = −11, so at t = 1 the
        // Armijo bound is 15 − 1.1e-3 and the filter's merit cap 15 · 1.1 = 16.5.
        let (dir, filter) = (direction(1.0, 5.0, -1.0, 10.0), Filter::new(1.0));
        // merit 10.5: an Armijo decrease
        assert_eq!(dir_accepts(&dir, &filter, &trial(0.5, 5.5), 1.0), Some(FilterStep::Cost));
        // merit 15.4: no Armijo decrease, but θ falls enough for the filter and 15.4 ≤ 16.5
        assert_eq!(dir_accepts(&dir, &filter, &trial(0.9, 6.4), 1.0), Some(FilterStep::Violation));
        // merit 17 > 16.5: rejected although the filter alone takes it
        assert_eq!(filter.accepts(1.0, 5.0, 0.9, 8.0, 1.0, -1.0), Some(FilterStep::Violation));
        assert_eq!(dir_accepts(&dir, &filter, &trial(0.9, 8.0), 1.0), None);
        // merit 15 − 1e-3 passes the Armijo bound at t = 0.5 (15 − 5.5e-4) but not at t = 1,
        // where the filter takes it for its cost decrease
        let (theta, j) = (1.0, 5.0 - 1e-3);
        assert_eq!(dir_accepts(&dir, &filter, &trial(theta, j), 0.5), Some(FilterStep::Cost));
        assert_eq!(dir_accepts(&dir, &filter, &trial(theta, j), 1.0), Some(FilterStep::Violation));
    }
}
