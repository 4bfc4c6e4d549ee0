//! Event-trigger rules, called once per step by a closed loop.
//!
//! Time indices: the last solve happened at step s (state x_s). At step t = s + 1 + j the rule
//! for index j is checked; j = 0 is the paper's "k" (the first step after the solve), so its
//! x_{k−1} is x_s. Reaching j = N (the plan's horizon) forces a solve.

use super::constants::{check_alpha_w, growth};
use super::{check_lipschitz, check_nonnegative, Result};
use crate::error::BoundsError;

/// Which inequality decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rule {
    /// No solve has happened yet.
    Initial,
    /// (19): L_Z₀ e(k|k−1) ≤ σ α ‖x_{k−1}‖^w.
    Eq19,
    /// (20): L_Zⱼ (L^j−1)/(L−1) ε ≤ σ α Σᵢ₌₀ʲ ‖x_{k+j−i}‖^w.
    Eq20,
    /// (21): (L_Zⱼ (L^j−1)/(L−1) − L_Zⱼ₋₁ (L^{j−1}−1)/(L−1)) ε ≤ σ α ‖x_k‖^w.
    Eq21,
    /// Measured-error rule (Eqtami et al.): L_Zⱼ ‖x_{k+j} − x̂(k+j|s)‖ ≤ σ α Σ ‖x‖^w.
    MeasuredError,
    /// The plan's horizon has lapsed.
    HorizonLapse,
    /// Time-triggered.
    Periodic,
}

impl Rule {
    pub fn name(&self) -> &'static str {
        match self {
            Rule::Initial => "initial",
            Rule::Eq19 => "eq19",
            Rule::Eq20 => "eq20",
            Rule::Eq21 => "eq21",
            Rule::MeasuredError => "measured_error",
            Rule::HorizonLapse => "horizon_lapse",
            Rule::Periodic => "periodic",
        }
    }
}

/// A trigger's verdict with the two sides of the inequality that decided it (NaN where no
/// inequality applies: the first solve, a lapse, a periodic solve).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    pub solve: bool,
    pub rule: Rule,
    /// Index j of the rule (steps since the solve, minus one).
    pub j: usize,
    pub lhs: f64,
    pub rhs: f64,
}

impl Decision {
    fn forced(rule: Rule, j: usize) -> Self {
        Self { solve: true, rule, j, lhs: f64::NAN, rhs: f64::NAN }
    }
    fn compare(rule: Rule, j: usize, lhs: f64, rhs: f64) -> Self {
        Self { solve: lhs > rhs, rule, j, lhs, rhs }
    }
}

/// The constants a trigger needs.
#[derive(Clone, Debug, PartialEq)]
pub struct TriggerParams {
    /// L_Z₀ … L_Z_{N−1} of (17); N is its length.
    pub lz: Vec<f64>,
    /// Lipschitz constant of the prediction model f̂ (L_f + L_g; L_f for the nominal model).
    pub lfhat: f64,
    pub alpha: f64,
    pub w: f64,
    /// σ ∈ (0, 1).
    pub sigma: f64,
    /// The disturbance bound: ε for the learned model, γ for the nominal one.
    pub bound: f64,
}

impl TriggerParams {
    pub fn validate(&self) -> Result<()> {
        if self.lz.is_empty() {
            return Err(BoundsError::invalid("lz", "is empty: one constant per horizon step is needed"));
        }
        for &v in &self.lz {
            check_nonnegative("lz", v)?;
        }
        check_lipschitz("lfhat", self.lfhat)?;
        check_alpha_w(self.alpha, self.w)?;
        if !(self.sigma > 0.0 && self.sigma < 1.0) {
            return Err(BoundsError::invalid("sigma", format!("must lie in (0, 1), got {}", self.sigma)));
        }
        check_nonnegative("bound", self.bound)
    }

    pub fn horizon(&self) -> usize {
        self.lz.len()
    }

    /// Replaces the disturbance bound (ε is re-estimated as the learner improves).
    pub fn set_bound(&mut self, bound: f64) -> Result<()> {
        check_nonnegative("bound", bound)?;
        self.bound = bound;
        Ok(())
    }

    fn weighted(&self, norm: f64) -> f64 {
        self.alpha * norm.powf(self.w)
    }
}

fn norm(arg: &'static str, x_err: &[f64]) -> Result<f64> {
    if x_err.iter().any(|v| !v.is_finite()) {
        return Err(BoundsError::invalid(arg, "contains NaN or infinite values"));
    }
    Ok(x_err.iter().map(|v| v * v).sum::<f64>().sqrt())
}

/// State since the last solve.
#[derive(Clone, Debug, Default)]
struct SinceSolve {
    solved: bool,
    /// ‖x_s − r*‖ at the solve.
    at_solve: f64,
    /// ‖x_t − r*‖ for t = s+1, s+2, …
    norms: Vec<f64>,
    /// Σ α‖x_t − r*‖^w over `norms`.
    weighted_sum: f64,
}

impl SinceSolve {
    fn solved(&mut self, n: f64) {
        *self = Self { solved: true, at_solve: n, ..Default::default() };
    }
    fn push(&mut self, p: &TriggerParams, n: f64) -> usize {
        self.norms.push(n);
        self.weighted_sum += p.weighted(n);
        self.norms.len() - 1
    }
}

/// The bookkeeping both bound-based rules share: validated constants and the state norms
/// since the last solve.
#[derive(Clone, Debug)]
struct Tracker {
    params: TriggerParams,
    since: SinceSolve,
    /// The bound given at construction (restored by `reset`).
    initial_bound: f64,
}

impl Tracker {
    fn new(params: TriggerParams) -> Result<Self> {
        params.validate()?;
        Ok(Self { initial_bound: params.bound, params, since: SinceSolve::default() })
    }

    /// Back to the state after construction: no solve yet, the initial bound.
    fn reset(&mut self) {
        self.since = SinceSolve::default();
        self.params.bound = self.initial_bound;
    }

    fn solved(&mut self, x_err: &[f64]) -> Result<()> {
        let n = norm("x_err", x_err)?;
        self.since.solved(n);
        Ok(())
    }

    /// Records this step's state; Err(decision) when the step is forced (no solve yet, or the
    /// horizon has lapsed), else Ok(j).
    fn advance(&mut self, x_err: &[f64], e: f64) -> Result<std::result::Result<usize, Decision>> {
        let n = norm("x_err", x_err)?;
        check_nonnegative("e", e)?;
        if !self.since.solved {
            return Ok(Err(Decision::forced(Rule::Initial, 0)));
        }
        let j = self.since.push(&self.params, n);
        if j >= self.params.horizon() {
            return Ok(Err(Decision::forced(Rule::HorizonLapse, j)));
        }
        Ok(Ok(j))
    }
}

/// The rule exactly as the paper states it: (19) at j = 0 on the measured one-step error,
/// (20)–(21) with the bound and the measured state norms at 1 ≤ j ≤ N − 1, a forced solve at
/// j = N.
#[derive(Clone, Debug)]
pub struct PaperTrigger {
    t: Tracker,
}

impl PaperTrigger {
    pub fn new(params: TriggerParams) -> Result<Self> {
        Ok(Self { t: Tracker::new(params)? })
    }
    pub fn params(&self) -> &TriggerParams {
        &self.t.params
    }
    pub fn set_bound(&mut self, bound: f64) -> Result<()> {
        self.t.params.set_bound(bound)
    }
    /// Forgets every solve and restores the initial bound (a new run).
    pub fn reset(&mut self) {
        self.t.reset();
    }

    /// Records a solve at the current step, with x_err = x_s − r*.
    pub fn solved(&mut self, x_err: &[f64]) -> Result<()> {
        self.t.solved(x_err)
    }

    /// Decides at the next step, given x_err = x_t − r* and the measured error
    /// e = ‖x_t − x̂(t|s)‖ (used by (19) only).
    pub fn check(&mut self, x_err: &[f64], e: f64) -> Result<Decision> {
        let j = match self.t.advance(x_err, e)? {
            Ok(j) => j,
            Err(forced) => return Ok(forced),
        };
        let (p, since) = (&self.t.params, &self.t.since);
        let s = p.sigma;
        if j == 0 {
            return Ok(Decision::compare(Rule::Eq19, 0, p.lz[0] * e, s * p.weighted(since.at_solve)));
        }
        let term = |j: usize| p.lz[j] * growth(p.lfhat, j) * p.bound;
        let d20 = Decision::compare(Rule::Eq20, j, term(j), s * since.weighted_sum);
        let d21 = Decision::compare(Rule::Eq21, j, term(j) - term(j - 1), s * p.weighted(since.norms[0]));
        Ok(match (d20.solve, d21.solve) {
            (true, _) => d20,
            (false, true) => d21,
            // Neither fired: report the tighter one.
            _ if d20.rhs - d20.lhs <= d21.rhs - d21.lhs => d20,
            _ => d21,
        })
    }
}

/// The measured-error variant (Eqtami et al.): L_Zⱼ ‖x_t − x̂(t|s)‖ ≤ σ α Σ_{i=s+1}^{t} ‖x_i − r*‖^w.
/// It uses no disturbance bound; `bound` is kept for reporting only.
#[derive(Clone, Debug)]
pub struct MeasuredErrorTrigger {
    t: Tracker,
}

impl MeasuredErrorTrigger {
    pub fn new(params: TriggerParams) -> Result<Self> {
        Ok(Self { t: Tracker::new(params)? })
    }
    pub fn params(&self) -> &TriggerParams {
        &self.t.params
    }
    pub fn set_bound(&mut self, bound: f64) -> Result<()> {
        self.t.params.set_bound(bound)
    }
    /// Forgets every solve and restores the initial bound (a new run).
    pub fn reset(&mut self) {
        self.t.reset();
    }
    pub fn solved(&mut self, x_err: &[f64]) -> Result<()> {
        self.t.solved(x_err)
    }
    pub fn check(&mut self, x_err: &[f64], e: f64) -> Result<Decision> {
        let j = match self.t.advance(x_err, e)? {
            Ok(j) => j,
            Err(forced) => return Ok(forced),
        };
        let p = &self.t.params;
        Ok(Decision::compare(Rule::MeasuredError, j, p.lz[j] * e, p.sigma * self.t.since.weighted_sum))
    }
}

/// Time-triggered MPC: a solve every `every` steps (every = 1: each step).
#[derive(Clone, Debug)]
pub struct PeriodicTrigger {
    every: usize,
    since: Option<usize>,
}

impl PeriodicTrigger {
    pub fn new(every: usize) -> Result<Self> {
        if every == 0 {
            return Err(BoundsError::invalid("every", "must be at least 1"));
        }
        Ok(Self { every, since: None })
    }
    pub fn every(&self) -> usize {
        self.every
    }
    pub fn solved(&mut self) {
        self.since = Some(0);
    }
    /// Forgets every solve (a new run).
    pub fn reset(&mut self) {
        self.since = None;
    }
    pub fn check(&mut self) -> Decision {
        match &mut self.since {
            None => Decision::forced(Rule::Initial, 0),
            Some(k) => {
                *k += 1;
                let j = *k - 1;
                Decision { solve: *k >= self.every, rule: Rule::Periodic, j, lhs: f64::NAN, rhs: f64::NAN }
            }
        }
    }
}
