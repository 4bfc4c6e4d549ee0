//! The SQP / RTI iterations around the QP.

use std::time::Instant;

use clarabel::solver::SolverStatus;

use super::model::PredictionModel;
use super::problem::{Mode, MpcProblem, MpcSettings};
use super::convexify::{clip_stages, convexify};
use super::qp::Qp;
use crate::error::MpcError;

type Result<T> = std::result::Result<T, MpcError>;

/// How a solve ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Status {
    /// The SQP reached `tol`.
    Converged,
    /// The SQP stopped at `max_iter` (the plan is the last iterate, usable but not converged).
    MaxIterations,
    /// One real-time iteration was taken.
    RealTimeIteration,
    /// A QP failed (infeasible, numerical trouble): the inputs are the initial guess.
    QpFailed(String),
    /// The SQP ended with x̂_N outside the terminal set, by this much in the cone's terms
    /// (‖P^{1/2}(x̂_N − r)‖ − √α_v): X_f may not be reachable in N steps from x₀. The inputs are
    /// the plan, closest to X_f at the ℓ₁ merit's price.
    TerminalSetNotReached(f64),
}

impl Status {
    pub fn name(&self) -> String {
        match self {
            Status::Converged => "converged".into(),
            Status::MaxIterations => "max_iterations".into(),
            Status::RealTimeIteration => "rti".into(),
            Status::QpFailed(s) => format!("qp_failed: {s}"),
            Status::TerminalSetNotReached(v) => format!("terminal_set_not_reached: {v:.3e}"),
        }
    }
    pub fn is_success(&self) -> bool {
        !matches!(self, Status::QpFailed(_) | Status::TerminalSetNotReached(_))
    }
}

/// A plan: inputs u₀ … u_{N−1} and the states x̂₀ … x̂_N the prediction model gives for them.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Row-major N × nu.
    pub inputs: Vec<f64>,
    /// Row-major (N + 1) × nx, a rollout of the prediction model from x₀ with `inputs`.
    pub states: Vec<f64>,
    /// J of (11) along `states` and `inputs`.
    pub cost: f64,
    /// SQP iterations (QPs solved).
    pub iterations: usize,
    pub qp_iterations: u32,
    pub status: Status,
    /// Wall time of the whole solve and the part spent inside Clarabel (its data updates and
    /// solves; seconds).
    pub solve_time: f64,
    pub qp_time: f64,
}

/// A linearised MPC for one problem shape; the Clarabel solver is kept between calls.
pub struct Mpc {
    problem: MpcProblem,
    settings: MpcSettings,
    qp: Qp,
}

struct Linearisation {
    f: Vec<Vec<f64>>,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
}

impl Mpc {
    pub fn new(problem: MpcProblem, settings: MpcSettings) -> Result<Self> {
        problem.validate()?;
        settings.validate()?;
        let qp = Qp::new(&problem, settings.qp_max_iter);
        Ok(Self { problem, settings, qp })
    }

    pub fn problem(&self) -> &MpcProblem {
        &self.problem
    }
    pub fn settings(&self) -> &MpcSettings {
        &self.settings
    }
    pub fn set_settings(&mut self, settings: MpcSettings) -> Result<()> {
        settings.validate()?;
        if settings.qp_max_iter != self.settings.qp_max_iter {
            self.qp = Qp::new(&self.problem, settings.qp_max_iter);
        }
        self.settings = settings;
        Ok(())
    }

    fn check_inputs(&self, model: &dyn PredictionModel, x0: &[f64], reference: &[f64], warm: Option<&[f64]>, radii: Option<&[f64]>) -> Result<()> {
        let pb = &self.problem;
        if model.nx() != pb.nx || model.nu() != pb.nu {
            return Err(MpcError::invalid("system", format!("has {}/{} states/inputs, the problem {}/{}", model.nx(), model.nu(), pb.nx, pb.nu)));
        }
        for (arg, v, n) in [("x0", x0, pb.nx), ("reference", reference, pb.nx)] {
            if v.len() != n {
                return Err(MpcError::invalid(arg, format!("expected {n} entries, got {}", v.len())));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(MpcError::invalid(arg, "contains NaN or infinite values"));
            }
        }
        if let Some(w) = warm {
            if w.len() != pb.horizon * pb.nu {
                return Err(MpcError::invalid("warm_start", format!("expected {} × {} inputs, got {} values", pb.horizon, pb.nu, w.len())));
            }
            if w.iter().any(|x| !x.is_finite()) {
                return Err(MpcError::invalid("warm_start", "contains NaN or infinite values"));
            }
        }
        if let Some(r) = radii {
            if r.len() != pb.horizon + 1 {
                return Err(MpcError::invalid("tightening", format!("expected {} radii (steps 0 … N), got {}", pb.horizon + 1, r.len())));
            }
            if r.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(MpcError::invalid("tightening", "radii must be finite and >= 0"));
            }
            for (j, &rj) in r.iter().enumerate().skip(1) {
                for c in 0..pb.nx {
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

    /// Solves (11) from x₀ towards `reference`, starting from the inputs `warm` (N × nu,
    /// row-major; zeros clipped to the input box when absent), with state boxes tightened by
    /// `radii[j]` at step j when given.
    pub fn solve(&mut self, model: &dyn PredictionModel, x0: &[f64], reference: &[f64], warm: Option<&[f64]>, radii: Option<&[f64]>) -> Result<Solution> {
        self.check_inputs(model, x0, reference, warm, radii)?;
        let start = Instant::now();
        let pb = self.problem.clone();
        let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
        let mut u: Vec<f64> = match warm {
            Some(w) => w.to_vec(),
            None => vec![0.0; n * nu],
        };
        clamp(&mut u, &pb);
        let guess_u = u.clone();
        let mut x = rollout(model, x0, &u, n)?;
        let (mut qp_time, mut qp_iterations, mut iterations) = (0.0, 0u32, 0usize);
        let mut mu = 0.0f64;
        let mut status = Status::MaxIterations;
        let mut duals: Option<Vec<f64>> = None;
        let mut pinned = vec![false; n * nu];
        // The elastic terminal set's price: 10× the largest multiplier of the last QP (the cone's
        // included, so it climbs while the set is out of reach), within [1e2, 1e6]. A fixed 1e6
        // made Clarabel's relative tolerances loose for everything else: 69 instead of 15 SQP
        // iterations with a terminal set that never binds.
        let mut terminal_price = 1e3;
        // The QPs are solved to a relative accuracy of 1e-3 × the last step (at most 1e-4, at
        // least tol, within [1e-12, 1e-8]): enough for the outer iteration, and the final QPs
        // are exact to 1e-8. One real-time iteration gets a 1e-8 QP.
        let finest = self.settings.tol.clamp(1e-12, 1e-8);
        let mut qp_accuracy = if self.settings.mode == Mode::Rti { finest } else { 1e-4 };
        for _ in 0..self.settings.max_iter {
            // Multiple shooting: states and inputs are both iterated (the first iterate is a
            // rollout). The QP Hessian is the cost's plus the dynamics' curvature weighted by the
            // previous multipliers, where the model has second derivatives; without them the
            // large multipliers of this problem make the Gauss–Newton model poor.
            let lin = linearise(model, x0, &x, &u, n)?;
            let offsets = offsets(&lin, &x, &u, nx, nu);
            // With the dynamics' curvature: the exact Newton QP where the reduced Hessian is
            // positive definite, otherwise each stage block convexified on its own (tried: the
            // Riccati sweep with mirrored or shifted R̃ instead; far from a solution its steps
            // are much worse, 2–5× the iterations).
            let curv = duals.as_ref().and_then(|y| stage_curvature(model, &x, &u, y, n));
            let convex = curv.as_ref().and_then(|c| convexify(&pb, &lin.a, &lin.b, c, &pinned));
            let clipped = if convex.is_none() { curv.as_ref().map(|c| clip_stages(&pb, c)) } else { None };
            let extra = convex.as_ref().map(|c| c.extra.as_slice()).or(clipped.as_deref());
            let x_linear = convex.as_ref().map(|c| c.linear_correction(&lin.f, &x, nx));
            let zbar: Vec<f64> = u.iter().chain(&x[nx..]).copied().collect();
            let mut out = self.qp.solve(&pb, &lin.a, &lin.b, &offsets, radii, reference, extra, x_linear.as_deref(), &zbar, qp_accuracy, terminal_price);
            iterations += 1;
            qp_time += out.solve_time;
            qp_iterations += out.iterations;
            if !matches!(out.status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
                let states = rollout(model, x0, &guess_u, n)?;
                let cost = cost(&pb, &states, &guess_u, reference);
                return Ok(Solution {
                    inputs: guess_u,
                    states,
                    cost,
                    iterations,
                    qp_iterations,
                    status: Status::QpFailed(format!("{:?}", out.status)),
                    solve_time: start.elapsed().as_secs_f64(),
                    qp_time,
                });
            }
            if let Some(c) = &convex {
                c.unshift_duals(&mut out.dyn_duals, &lin.f, &out.z[n * nu..], nx);
            }
            duals = Some(out.dyn_duals.clone());
            let (u_qp, x_qp) = out.z.split_at(n * nu);
            let du: Vec<f64> = u_qp.iter().zip(&u).map(|(a, b)| a - b).collect();
            let dx: Vec<f64> = x_qp.iter().zip(&x[nx..]).map(|(a, b)| a - b).collect();
            let step = du.iter().chain(&dx).fold(0.0f64, |m, v| m.max(v.abs()));
            let scale = 1.0 + u.iter().chain(&x).fold(0.0f64, |m, v| m.max(v.abs()));
            // At the QPs' accuracy: the merit cannot be decreased along a step this small.
            let mut at_accuracy_floor = false;
            if self.settings.mode == Mode::Rti || !self.settings.line_search {
                u.copy_from_slice(u_qp);
                clamp(&mut u, &pb);
                x[nx..].copy_from_slice(x_qp);
                if self.settings.mode == Mode::Rti {
                    status = Status::RealTimeIteration;
                    break;
                }
            } else {
                // Backtracking on the ℓ₁ merit J + μ·(‖dynamics defect‖₁ + state-box violation +
                // terminal-set violation).
                let max_dual = out.dyn_duals.iter().fold(out.max_bound_dual, |m, v| m.max(v.abs()));
                mu = mu.max(2.0 * max_dual + 1.0);
                let defect = |f: &[Vec<f64>], x: &[f64]| -> f64 {
                    f.iter().enumerate().map(|(i, fi)| (0..nx).map(|c| (x[(i + 1) * nx + c] - fi[c]).abs()).sum::<f64>()).sum()
                };
                let terminal = |x: &[f64]| self.qp.terminal_violation(&x[n * nx..], reference);
                let pen0 = defect(&lin.f, &x) + box_violation(&pb, &x, radii) + terminal(&x);
                let phi0 = cost(&pb, &x, &u, reference) + mu * pen0;
                let slope = cost_slope(&pb, &x, &u, &dx, &du, reference) - mu * pen0;
                let mut t = 1.0;
                loop {
                    let mut ut: Vec<f64> = u.iter().zip(&du).map(|(a, d)| a + t * d).collect();
                    clamp(&mut ut, &pb);
                    let mut xt = x.clone();
                    xt[nx..].iter_mut().zip(&dx).for_each(|(a, d)| *a += t * d);
                    let ft = evaluate(model, &xt, &ut, n)?;
                    let phi = cost(&pb, &xt, &ut, reference) + mu * (defect(&ft, &xt) + box_violation(&pb, &xt, radii) + terminal(&xt));
                    let accepted = phi <= phi0 + 1e-4 * t * slope.min(0.0);
                    if accepted || t < 1e-6 {
                        at_accuracy_floor = !accepted && step <= self.settings.tol.sqrt() * scale;
                        if !at_accuracy_floor {
                            u = ut;
                            x = xt;
                        }
                        break;
                    }
                    t *= 0.5;
                }
            }
            // Inputs the QP held at a bound, and that still sit there, are pinned in the next
            // convexification (see `convexify`).
            for (i, active) in out.input_active.iter().enumerate() {
                pinned[i] = active.is_some_and(|b| (u[i] - b).abs() <= 1e-6 * (1.0 + b.abs()));
            }
            let largest = out.dyn_duals.iter().fold(out.max_bound_dual.max(out.cone_dual.abs()), |m, v| m.max(v.abs()));
            terminal_price = (10.0 * (1.0 + largest)).clamp(1e2, 1e6);
            qp_accuracy = (1e-3 * step / scale).clamp(finest, 1e-4);
            if step <= self.settings.tol * scale || at_accuracy_floor {
                status = Status::Converged;
                break;
            }
        }
        let x = rollout(model, x0, &u, n)?;
        let cost = cost(&pb, &x, &u, reference);
        // The terminal cone is elastic in the QPs: say so when the plan ends outside X_f.
        let violation = self.qp.terminal_violation(&x[n * nx..], reference);
        if violation > 1e-6 * (1.0 + pb.terminal_alpha.unwrap_or(0.0).sqrt()) && status != Status::RealTimeIteration {
            status = Status::TerminalSetNotReached(violation);
        }
        Ok(Solution { inputs: u, states: x, cost, iterations, qp_iterations, status, solve_time: start.elapsed().as_secs_f64(), qp_time })
    }
}

fn model_err(e: String) -> MpcError {
    MpcError::Model(e)
}

/// x̂₀ = x₀, x̂_{i+1} = f̂(x̂ᵢ, uᵢ); row-major (N+1) × nx.
pub(crate) fn rollout(model: &dyn PredictionModel, x0: &[f64], u: &[f64], n: usize) -> Result<Vec<f64>> {
    let (nx, nu) = (model.nx(), model.nu());
    let mut x = vec![0.0; (n + 1) * nx];
    x[..nx].copy_from_slice(x0);
    for i in 0..n {
        let (head, tail) = x.split_at_mut((i + 1) * nx);
        model.eval(&head[i * nx..], &u[i * nu..(i + 1) * nu], &mut tail[..nx]).map_err(model_err)?;
    }
    Ok(x)
}

/// f̂(xᵢ, uᵢ) for i = 0 … N−1 along an iterate.
fn evaluate(model: &dyn PredictionModel, x: &[f64], u: &[f64], n: usize) -> Result<Vec<Vec<f64>>> {
    let (nx, nu) = (model.nx(), model.nu());
    (0..n)
        .map(|i| {
            let mut out = vec![0.0; nx];
            model.eval(&x[i * nx..(i + 1) * nx], &u[i * nu..(i + 1) * nu], &mut out).map_err(model_err)?;
            Ok(out)
        })
        .collect()
}

fn linearise(model: &dyn PredictionModel, x0: &[f64], x: &[f64], u: &[f64], n: usize) -> Result<Linearisation> {
    let (nx, nu) = (model.nx(), model.nu());
    debug_assert_eq!(&x[..nx], x0);
    let f = evaluate(model, x, u, n)?;
    let mut a = Vec::with_capacity(n);
    let mut b = Vec::with_capacity(n);
    for i in 0..n {
        let (mut ai, mut bi) = (vec![0.0; nx * nx], vec![0.0; nx * nu]);
        model.jacobians(&x[i * nx..(i + 1) * nx], &u[i * nu..(i + 1) * nu], &mut ai, &mut bi).map_err(model_err)?;
        a.push(ai);
        b.push(bi);
    }
    Ok(Linearisation { f, a, b })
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

/// −Σᵣ yᵢᵣ ∇²f̂ᵣ(xᵢ, uᵢ) per stage: the curvature of the Lagrangian J + Σ yᵢᵀ(x_{i+1} − f̂(xᵢ, uᵢ))
/// (Clarabel's sign convention), or None when the model has no second derivatives.
fn stage_curvature(model: &dyn PredictionModel, x: &[f64], u: &[f64], y: &[f64], n: usize) -> Option<Vec<Vec<f64>>> {
    let (nx, nu) = (model.nx(), model.nu());
    let d = nx + nu;
    (0..n)
        .map(|i| {
            let neg: Vec<f64> = y[i * nx..(i + 1) * nx].iter().map(|v| -v).collect();
            let mut out = vec![0.0; d * d];
            model.weighted_hessian(&x[i * nx..(i + 1) * nx], &u[i * nu..(i + 1) * nu], &neg, &mut out).then_some(out)
        })
        .collect()
}

fn clamp(u: &mut [f64], pb: &MpcProblem) {
    for (i, v) in u.iter_mut().enumerate() {
        *v = v.clamp(pb.u_min[i % pb.nu], pb.u_max[i % pb.nu]);
    }
}

/// Σ over steps 1 … N of how far the states leave their (tightened) boxes.
fn box_violation(pb: &MpcProblem, x: &[f64], radii: Option<&[f64]>) -> f64 {
    let nx = pb.nx;
    (1..=pb.horizon)
        .map(|i| {
            let r = radii.map_or(0.0, |r| r[i]);
            (0..nx).map(|c| {
                let v = x[i * nx + c];
                (pb.x_min[c] + r - v).max(0.0) + (v - pb.x_max[c] + r).max(0.0)
            }).sum::<f64>()
        })
        .sum()
}

fn quad(m: &[f64], v: &[f64]) -> f64 {
    let n = v.len();
    (0..n).map(|i| v[i] * (0..n).map(|k| m[i * n + k] * v[k]).sum::<f64>()).sum()
}

/// J of (11): Σᵢ₌₀^{N−1} ‖xᵢ − r‖²_Q + ‖uᵢ‖²_R + ‖x_N − r‖²_P.
pub(crate) fn cost(pb: &MpcProblem, x: &[f64], u: &[f64], r: &[f64]) -> f64 {
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let err = |i: usize| -> Vec<f64> { (0..nx).map(|c| x[i * nx + c] - r[c]).collect() };
    let mut j: f64 = (0..n).map(|i| quad(&pb.q, &err(i)) + quad(&pb.r, &u[i * nu..(i + 1) * nu])).sum();
    j += quad(&pb.p, &err(n));
    j
}

/// ∇J · (Δx, Δu) (x₀ is fixed).
fn cost_slope(pb: &MpcProblem, x: &[f64], u: &[f64], dx: &[f64], du: &[f64], r: &[f64]) -> f64 {
    let (nx, nu, n) = (pb.nx, pb.nu, pb.horizon);
    let mut s = 0.0;
    for i in 0..n {
        let ui = &u[i * nu..(i + 1) * nu];
        for a in 0..nu {
            s += 2.0 * (0..nu).map(|k| pb.r[a * nu + k] * ui[k]).sum::<f64>() * du[i * nu + a];
        }
    }
    for i in 1..=n {
        let w = if i == n { &pb.p } else { &pb.q };
        for a in 0..nx {
            let g: f64 = 2.0 * (0..nx).map(|k| w[a * nx + k] * (x[i * nx + k] - r[k])).sum::<f64>();
            s += g * dx[(i - 1) * nx + a];
        }
    }
    s
}
