//! Event-trigger rules, called once per step by a closed loop.
//!
//! Time indices: the last solve happened at step s (state x_s). At step t = s + 1 + j the rule
//! for index j is checked; j = 0 is the paper's "k" (the first step after the solve), so its
//! x_{k−1} is x_s. Reaching j = N (the plan's horizon) forces a solve.
//!
//! The quiet region. (19) cannot hold for any error the bound ε explains once
//! α‖x − r*‖^w < L_Z₀ ε / σ, and (15) guarantees no decrease of J* there, solve or not: inside
//! the ball ‖x − r*‖ ≤ ρ(ε) = (L_Z₀ ε / (σ α))^{1/w} the rules would fire at every step on
//! errors a re-solve cannot remove (the model's own). There the bound-based triggers stay
//! quiet (rule "quiet", the horizon lapse included: control law (13) goes on with h) while the
//! measured error stays within what Lemma 1 lets ε explain, (L_f̂^{j+1} − 1)/(L_f̂ − 1) ε.
//!
//! The quiet lapse. A horizon lapse forces a solve because the plan is spent, not because an
//! error was seen; control law (13) goes on with h. Over the N steps of a plan the prediction
//! error Lemma 1 allows grows to growth(N) ε, so the radius within which (19) could not certify a
//! decrease for that error is ρ_N = ρ(ε) growth(N)^{1/w}. At the lapse the trigger stays quiet
//! within min(ρ_N, quiet_limit, terminal_radius) of r*, where terminal_radius is the ball in which
//! h holds the state (for the default LQR h: where it does not saturate; 0 where unknown, and
//! then the lapse is forced outside ρ(ε) as before). Design note 21 has the argument.

use std::marker::PhantomData;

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
    /// Within the quiet region ‖x − r*‖ ≤ ρ(ε) with an error ε explains: no solve.
    Quiet,
    /// The safety rule: the state left the box the constants hold on.
    LeftBox,
    /// The safety rule: a measured error passed the bound or threshold the analysis assumes.
    BoundExceeded,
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
            Rule::Quiet => "quiet",
            Rule::LeftBox => "left_box",
            Rule::BoundExceeded => "bound_exceeded",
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
    /// Stay quiet within ρ(ε) of r* (see the module notes); false gives the rules as written.
    pub quiet: bool,
    /// The largest ρ(ε) for which the quiet region holds: the distance from r* to the boundary
    /// of the box the constants hold on (∞: unknown). A larger ρ means the neighbourhood of
    /// Theorem 1 does not fit in that box, the guarantee is void, and the rules decide.
    pub quiet_limit: f64,
    /// The radius around r* within which the terminal controller h holds the state: a horizon
    /// lapse is quiet inside it (capped by ρ_N and `quiet_limit`, see the module notes); 0 for
    /// none known.
    pub terminal_radius: f64,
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
        check_nonnegative("bound", self.bound)?;
        check_radius("quiet_limit", self.quiet_limit)?;
        check_radius("terminal_radius", self.terminal_radius)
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

    /// ρ(ε) = (L_Z₀ ε / (σ α))^{1/w}: the radius around r* within which (19) fails for every
    /// error of size ε (0 where the quiet region is off).
    pub fn quiet_radius(&self) -> f64 {
        if !self.quiet {
            return 0.0;
        }
        let rho = (self.lz[0] * self.bound / (self.sigma * self.alpha)).powf(1.0 / self.w);
        if rho <= self.quiet_limit {
            rho
        } else {
            0.0
        }
    }

    /// The radius within which a horizon lapse is quiet: min(ρ(ε) growth(N)^{1/w}, quiet_limit,
    /// terminal_radius), and never less than ρ(ε) (0 where the quiet region is off or void).
    pub fn lapse_radius(&self) -> f64 {
        let rho = self.quiet_radius();
        if rho == 0.0 {
            return 0.0;
        }
        let rho_n = rho * growth(self.lfhat, self.horizon()).powf(1.0 / self.w);
        rho_n.min(self.quiet_limit).min(self.terminal_radius).max(rho)
    }

    /// Sets the quiet region's limit (≥ 0; ∞ for none).
    pub fn set_quiet_limit(&mut self, limit: f64) -> Result<()> {
        check_radius("quiet_limit", limit)?;
        self.quiet_limit = limit;
        Ok(())
    }

    /// Sets the terminal controller's radius (≥ 0; 0 for none known).
    pub fn set_terminal_radius(&mut self, radius: f64) -> Result<()> {
        check_radius("terminal_radius", radius)?;
        self.terminal_radius = radius;
        Ok(())
    }
}

fn check_radius(arg: &'static str, r: f64) -> Result<()> {
    if r.is_nan() || r < 0.0 {
        return Err(BoundsError::invalid(arg, format!("must be >= 0 (inf for none), got {r}")));
    }
    Ok(())
}

fn norm(arg: &'static str, x_err: &[f64]) -> Result<f64> {
    if x_err.iter().any(|v| !v.is_finite()) {
        return Err(BoundsError::invalid(arg, "contains NaN or infinite values"));
    }
    Ok(x_err.iter().map(|v| v * v).sum::<f64>().sqrt())
}

/// The state norms since the last solve, which the rules compare against.
#[derive(Clone, Debug, Default)]
pub struct SinceSolve {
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
    /// ‖x_s − r*‖ at the last solve.
    pub fn at_solve(&self) -> f64 {
        self.at_solve
    }
    /// ‖x_t − r*‖ for t = s+1, s+2, … up to this step.
    pub fn norms(&self) -> &[f64] {
        &self.norms
    }
    /// Σ α‖x_t − r*‖^w over [`SinceSolve::norms`].
    pub fn weighted_sum(&self) -> f64 {
        self.weighted_sum
    }
}

/// The inequality of a bound-based trigger, checked at index j < N where no solve is forced
/// and the state is outside the quiet region ([`BoundTrigger::check`] decides those).
pub trait BoundRule {
    /// The decision at index j, given the constants, the state norms since the last solve (this
    /// step's included) and this step's measured error e = ‖x_t − x̂(t|s)‖.
    fn decide(params: &TriggerParams, since: &SinceSolve, j: usize, e: f64) -> Decision;
}

/// The rule exactly as the paper states it: (19) at j = 0 on the measured one-step error,
/// (20)–(21) with the bound and the measured state norms at 1 ≤ j ≤ N − 1.
#[derive(Clone, Copy, Debug)]
pub struct PaperRule;

impl BoundRule for PaperRule {
    fn decide(p: &TriggerParams, since: &SinceSolve, j: usize, e: f64) -> Decision {
        let s = p.sigma;
        if j == 0 {
            return Decision::compare(Rule::Eq19, 0, p.lz[0] * e, s * p.weighted(since.at_solve));
        }
        let term = |j: usize| p.lz[j] * growth(p.lfhat, j) * p.bound;
        let d20 = Decision::compare(Rule::Eq20, j, term(j), s * since.weighted_sum);
        let d21 = Decision::compare(Rule::Eq21, j, term(j) - term(j - 1), s * p.weighted(since.norms[0]));
        match (d20.solve, d21.solve) {
            (true, _) => d20,
            (false, true) => d21,
            // Neither fired: report the tighter one.
            _ if d20.rhs - d20.lhs <= d21.rhs - d21.lhs => d20,
            _ => d21,
        }
    }
}

/// The measured-error variant (Eqtami et al.): L_Zⱼ ‖x_t − x̂(t|s)‖ ≤ σ α Σ_{i=s+1}^{t} ‖x_i − r*‖^w.
/// It uses no disturbance bound; `bound` is kept for reporting only.
#[derive(Clone, Copy, Debug)]
pub struct MeasuredErrorRule;

impl BoundRule for MeasuredErrorRule {
    fn decide(p: &TriggerParams, since: &SinceSolve, j: usize, e: f64) -> Decision {
        Decision::compare(Rule::MeasuredError, j, p.lz[j] * e, p.sigma * since.weighted_sum)
    }
}

/// A bound-based trigger: validated constants, the state norms since the last solve, the quiet
/// region and the forced solves (the first step, the horizon lapse at j = N), with the rule `R`
/// deciding every other step.
#[derive(Clone, Debug)]
pub struct BoundTrigger<R> {
    params: TriggerParams,
    since: SinceSolve,
    /// The bound given at construction (restored by `reset`).
    initial_bound: f64,
    rule: PhantomData<R>,
}

/// The paper's rule, (19)–(21) (see [`PaperRule`]).
pub type PaperTrigger = BoundTrigger<PaperRule>;

/// The measured-error rule (see [`MeasuredErrorRule`]).
pub type MeasuredErrorTrigger = BoundTrigger<MeasuredErrorRule>;

impl<R: BoundRule> BoundTrigger<R> {
    pub fn new(params: TriggerParams) -> Result<Self> {
        params.validate()?;
        Ok(Self { initial_bound: params.bound, params, since: SinceSolve::default(), rule: PhantomData })
    }
    pub fn params(&self) -> &TriggerParams {
        &self.params
    }
    pub fn set_bound(&mut self, bound: f64) -> Result<()> {
        self.params.set_bound(bound)
    }
    pub fn set_quiet_limit(&mut self, limit: f64) -> Result<()> {
        self.params.set_quiet_limit(limit)
    }
    pub fn set_terminal_radius(&mut self, radius: f64) -> Result<()> {
        self.params.set_terminal_radius(radius)
    }
    /// Forgets every solve and restores the initial bound (a new run).
    pub fn reset(&mut self) {
        self.since = SinceSolve::default();
        self.params.bound = self.initial_bound;
    }

    /// Records a solve at the current step, with x_err = x_s − r*.
    pub fn solved(&mut self, x_err: &[f64]) -> Result<()> {
        let n = norm("x_err", x_err)?;
        self.since.solved(n);
        Ok(())
    }

    /// Decides at the next step, given x_err = x_t − r* and the measured error
    /// e = ‖x_t − x̂(t|s)‖.
    pub fn check(&mut self, x_err: &[f64], e: f64) -> Result<Decision> {
        let n = norm("x_err", x_err)?;
        check_nonnegative("e", e)?;
        if !self.since.solved {
            return Ok(Decision::forced(Rule::Initial, 0));
        }
        let j = self.since.push(&self.params, n);
        let p = &self.params;
        let lapsed = j >= p.horizon();
        let radius = if lapsed { p.lapse_radius() } else { p.quiet_radius() };
        if n <= radius && e <= growth(p.lfhat, j + 1) * p.bound {
            return Ok(Decision { solve: false, rule: Rule::Quiet, j, lhs: n, rhs: radius });
        }
        if lapsed {
            return Ok(Decision::forced(Rule::HorizonLapse, j));
        }
        Ok(R::decide(p, &self.since, j, e))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn params(bound: f64, quiet: bool) -> TriggerParams {
        TriggerParams {
            lz: vec![4.0, 3.0, 2.0],
            lfhat: 1.5,
            alpha: 2.0,
            w: 2.0,
            sigma: 0.5,
            bound,
            quiet,
            quiet_limit: f64::INFINITY,
            terminal_radius: 0.0,
        }
    }

    #[test]
    fn the_quiet_radius_is_where_19_fails_for_an_error_of_size_bound() {
        let p = params(0.01, true);
        let rho = p.quiet_radius();
        assert!((rho - (4.0f64 * 0.01 / (0.5 * 2.0)).sqrt()).abs() < 1e-15);
        // On the boundary, (19) with e = bound holds with equality; inside it fails.
        let mut t = PaperTrigger::new(params(0.01, false)).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[rho]).unwrap();
        let d = t.check(&[rho], 0.01).unwrap();
        assert_eq!(d.rule, Rule::Eq19);
        assert!((d.lhs - d.rhs).abs() <= 1e-15 * d.rhs);
        assert_eq!(params(0.01, false).quiet_radius(), 0.0);
    }

    #[test]
    fn inside_the_quiet_region_no_rule_fires_not_even_the_lapse() {
        let mut quiet = PaperTrigger::new(params(0.01, true)).unwrap();
        let mut written = PaperTrigger::new(params(0.01, false)).unwrap();
        let x = [0.05]; // ρ = 0.2
        for t in [&mut quiet, &mut written] {
            t.check(&x, 0.0).unwrap();
            t.solved(&x).unwrap();
        }
        for j in 0..10 {
            let d = quiet.check(&x, 0.01).unwrap();
            assert_eq!((d.rule, d.solve, d.j), (Rule::Quiet, false, j));
            assert!((d.lhs - 0.05).abs() < 1e-15 && (d.rhs - 0.2).abs() < 1e-15);
        }
        // The negative control: the rules as written fire at once (19), and lapse at j = N.
        assert!(written.check(&x, 0.01).unwrap().solve);
    }

    #[test]
    fn the_quiet_region_ends_where_the_state_leaves_it_or_the_error_outgrows_the_bound() {
        let mut t = PaperTrigger::new(params(0.01, true)).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[0.05]).unwrap();
        // an error beyond what ε explains after one step (growth(1) ε = ε)
        let d = t.check(&[0.05], 0.011).unwrap();
        assert_eq!(d.rule, Rule::Eq19);
        assert!(d.solve);
        t.solved(&[0.05]).unwrap();
        // outside ρ = 0.2: the rules decide again
        let d = t.check(&[0.3], 0.0).unwrap();
        assert_eq!((d.rule, d.solve), (Rule::Eq19, false));
        // after j steps ε explains (L^{j+1} − 1)/(L − 1) ε: 2.5 ε at j = 1
        let d = t.check(&[0.05], 0.0249).unwrap();
        assert_eq!(d.rule, Rule::Quiet);
        let d = t.check(&[0.05], 0.0476).unwrap();
        assert_ne!(d.rule, Rule::Quiet);
    }

    #[test]
    fn a_quiet_region_wider_than_the_constants_box_is_void() {
        let mut p = params(0.01, true);
        p.quiet_limit = 0.19; // ρ = 0.2 would reach outside the box
        assert_eq!(p.quiet_radius(), 0.0);
        let mut t = PaperTrigger::new(p).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[0.05]).unwrap();
        let d = t.check(&[0.05], 0.01).unwrap();
        assert_eq!((d.rule, d.solve), (Rule::Eq19, true));
        t.set_quiet_limit(0.2).unwrap();
        t.solved(&[0.05]).unwrap();
        assert_eq!(t.check(&[0.05], 0.01).unwrap().rule, Rule::Quiet);
        assert!(t.set_quiet_limit(f64::NAN).is_err() && t.set_quiet_limit(-1.0).is_err());
    }

    /// A trigger with a solve at ‖x − r*‖ = n, checked at j = 0 … N − 1 at n with no error, so
    /// that its next check is at the lapse.
    fn at_the_lapse(p: TriggerParams, n: f64) -> PaperTrigger {
        let mut t = PaperTrigger::new(p).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[n]).unwrap();
        for _ in 0..t.params().horizon() {
            t.check(&[n], 0.0).unwrap();
        }
        t
    }

    #[test]
    fn a_lapse_is_quiet_within_rho_n_capped_by_the_terminal_radius_and_the_box() {
        // ρ = 0.2, N = 3, L = 1.5: growth(3) = 4.75, ρ_N = 0.2 · 4.75^(1/2)
        let rho_n = 0.2 * 4.75f64.sqrt();
        let mut p = params(0.01, true);
        assert_eq!(p.lapse_radius(), 0.2, "no terminal radius known: the lapse keeps ρ(ε)");
        p.terminal_radius = f64::INFINITY;
        assert!((p.lapse_radius() - rho_n).abs() < 1e-15);
        p.terminal_radius = 0.3;
        assert_eq!(p.lapse_radius(), 0.3);
        p.quiet_limit = 0.25;
        assert_eq!(p.lapse_radius(), 0.25);
        p.terminal_radius = 0.1; // below ρ: ρ still holds
        assert_eq!(p.lapse_radius(), 0.2);
        // Before the lapse only ρ counts: at 0.24 (inside 0.25, outside ρ) the rules decide.
        let mut p = params(0.01, true);
        p.terminal_radius = 0.3;
        let mut t = PaperTrigger::new(p.clone()).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[0.24]).unwrap();
        assert_ne!(t.check(&[0.24], 0.0).unwrap().rule, Rule::Quiet);
        // At the lapse: quiet inside the cap, with the cap as the right side; forced outside it.
        let d = at_the_lapse(p.clone(), 0.24).check(&[0.24], 0.0).unwrap();
        assert_eq!((d.rule, d.solve, d.j, d.rhs), (Rule::Quiet, false, 3, 0.3));
        let d = at_the_lapse(p.clone(), 0.31).check(&[0.31], 0.0).unwrap();
        assert_eq!((d.rule, d.solve), (Rule::HorizonLapse, true));
        // An error beyond Lemma 1's growth(N + 1) ε forces it too.
        let over = growth(1.5, 4) * 0.01 * 1.01;
        let d = at_the_lapse(p.clone(), 0.24).check(&[0.24], over).unwrap();
        assert_eq!((d.rule, d.solve), (Rule::HorizonLapse, true));
        // The negative control: with no terminal radius the same state lapses.
        let d = at_the_lapse(params(0.01, true), 0.24).check(&[0.24], 0.0).unwrap();
        assert_eq!((d.rule, d.solve), (Rule::HorizonLapse, true));
        // With the quiet region off there is no quiet lapse either.
        let mut off = params(0.01, false);
        off.terminal_radius = 0.3;
        assert_eq!(off.lapse_radius(), 0.0);
        let mut t = PaperTrigger::new(p).unwrap();
        assert!(t.set_terminal_radius(f64::NAN).is_err() && t.set_terminal_radius(-0.1).is_err());
        assert_eq!(t.params().terminal_radius, 0.3, "a refused radius leaves the old one");
    }

    #[test]
    fn the_measured_error_rule_has_the_same_quiet_region() {
        let mut t = MeasuredErrorTrigger::new(params(0.01, true)).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[0.05]).unwrap();
        assert_eq!(t.check(&[0.05], 0.01).unwrap().rule, Rule::Quiet);
        let mut t = MeasuredErrorTrigger::new(params(0.01, false)).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[0.05]).unwrap();
        let d = t.check(&[0.05], 0.01).unwrap();
        assert_eq!((d.rule, d.solve), (Rule::MeasuredError, true));
    }

    #[test]
    fn rule_20_sums_the_weighted_norms_since_the_solve_and_21_takes_the_increment() {
        let mut t = PaperTrigger::new(params(0.1, false)).unwrap();
        t.check(&[0.0], 0.0).unwrap();
        t.solved(&[1.0]).unwrap();
        t.check(&[1.0], 0.0).unwrap();
        let d = t.check(&[2.0], 0.0).unwrap();
        // j = 1: L_Z1 (L − 1)/(L − 1)... growth(1.5, 1) = 1; Σ α‖x‖² = 2 (1 + 4) = 10
        let (lhs20, rhs20) = (3.0 * growth(1.5, 1) * 0.1, 0.5 * 10.0);
        let (lhs21, rhs21) = (3.0 * growth(1.5, 1) * 0.1 - 4.0 * growth(1.5, 0) * 0.1, 0.5 * 2.0);
        assert!(!d.solve);
        let tighter = if rhs20 - lhs20 <= rhs21 - lhs21 { (lhs20, rhs20) } else { (lhs21, rhs21) };
        assert!((d.lhs - tighter.0).abs() < 1e-15 && (d.rhs - tighter.1).abs() < 1e-15);
    }

    /// A trigger on `params(bound, false)` that has solved at ‖x_s‖ = `at_solve` and then seen
    /// the states of norms `before` (each with no error): the next check is at j = before.len().
    fn after_solve<R: BoundRule>(bound: f64, at_solve: f64, before: &[f64]) -> BoundTrigger<R> {
        let mut t = BoundTrigger::<R>::new(params(bound, false)).unwrap();
        assert_eq!(t.check(&[0.0], 0.0).unwrap().rule, Rule::Initial);
        t.solved(&[at_solve]).unwrap();
        for &n in before {
            t.check(&[n], 0.0).unwrap();
        }
        t
    }

    fn assert_sides(d: &Decision, rule: Rule, j: usize, lhs: f64, rhs: f64, solve: bool) {
        assert_eq!((d.rule, d.j, d.solve), (rule, j, solve), "{d:?}");
        assert!((d.lhs - lhs).abs() <= 1e-14 * lhs.abs().max(1.0) && (d.rhs - rhs).abs() <= 1e-14 * rhs.abs().max(1.0), "{d:?}");
    }

    // By hand with L_Z = (4, 3, 2), L_f̂ = 1.5, α = 2, w = 2, σ = 0.5: σα‖x‖^w = ‖x‖², and the
    // growth factors (L^j − 1)/(L − 1) are 0, 1, 2.5 at j = 0, 1, 2.

    #[test]
    fn rule_19_compares_the_one_step_error_with_the_norm_at_the_solve() {
        // L_Z₀ e vs σ α ‖x_s‖^w = 1 at ‖x_s‖ = 1: e = 0.24 gives 0.96 (quiet), e = 0.26 gives 1.04.
        let d = after_solve::<PaperRule>(0.1, 1.0, &[]).check(&[5.0], 0.24).unwrap();
        assert_sides(&d, Rule::Eq19, 0, 0.96, 1.0, false);
        let d = after_solve::<PaperRule>(0.1, 1.0, &[]).check(&[5.0], 0.26).unwrap();
        assert_sides(&d, Rule::Eq19, 0, 1.04, 1.0, true);
    }

    #[test]
    fn rule_20_fires_on_the_bound_against_the_sum_of_the_norms() {
        // j = 2, norms 1, 0.4, 0.2: (20) 2 · 2.5 ε vs 1 + 0.16 + 0.04 = 1.2, (21) (5 − 3) ε vs 1.
        // ε = 0.3: (20) 1.5 > 1.2 fires, (21) 0.6 ≤ 1 does not.
        let d = after_solve::<PaperRule>(0.3, 1.0, &[1.0, 0.4]).check(&[0.2], 0.0).unwrap();
        assert_sides(&d, Rule::Eq20, 2, 1.5, 1.2, true);
        // ε = 0.2: (20) 1.0 ≤ 1.2 and (21) 0.4 ≤ 1; the tighter, (20) (margin 0.2 < 0.6), is reported.
        let d = after_solve::<PaperRule>(0.2, 1.0, &[1.0, 0.4]).check(&[0.2], 0.0).unwrap();
        assert_sides(&d, Rule::Eq20, 2, 1.0, 1.2, false);
    }

    #[test]
    fn rule_21_fires_on_the_increment_of_the_bound_against_the_first_norm() {
        // j = 2, norms 0.1, 1, 1: (21) 2ε vs 0.01, (20) 5ε vs 2.01.
        // ε = 0.01: (21) 0.02 > 0.01 fires while (20) 0.05 ≤ 2.01 does not.
        let d = after_solve::<PaperRule>(0.01, 1.0, &[0.1, 1.0]).check(&[1.0], 0.0).unwrap();
        assert_sides(&d, Rule::Eq21, 2, 0.02, 0.01, true);
        // ε = 0.004: (21) 0.008 ≤ 0.01 (margin 0.002, the tighter) and (20) 0.02 ≤ 2.01.
        let d = after_solve::<PaperRule>(0.004, 1.0, &[0.1, 1.0]).check(&[1.0], 0.0).unwrap();
        assert_sides(&d, Rule::Eq21, 2, 0.008, 0.01, false);
    }

    #[test]
    fn the_horizon_lapses_at_j_equal_n_whatever_the_rules_say() {
        let mut t = after_solve::<PaperRule>(0.0, 1.0, &[1.0, 1.0, 1.0]);
        let d = t.check(&[1.0], 0.0).unwrap();
        assert_eq!((d.rule, d.j, d.solve), (Rule::HorizonLapse, 3, true));
        // With ε = 0 neither (20) nor (21) fires before the lapse.
        let mut t = after_solve::<PaperRule>(0.0, 1.0, &[1.0, 1.0]);
        assert!(!t.check(&[1.0], 0.0).unwrap().solve);
    }

    #[test]
    fn the_measured_error_rule_compares_l_z_j_e_with_the_sum_of_the_norms() {
        // j = 0, norm 1: 4e vs 1.
        let d = after_solve::<MeasuredErrorRule>(0.1, 1.0, &[]).check(&[1.0], 0.24).unwrap();
        assert_sides(&d, Rule::MeasuredError, 0, 0.96, 1.0, false);
        let d = after_solve::<MeasuredErrorRule>(0.1, 1.0, &[]).check(&[1.0], 0.26).unwrap();
        assert_sides(&d, Rule::MeasuredError, 0, 1.04, 1.0, true);
        // j = 1, norms 1, 1: 3e vs 2.
        let d = after_solve::<MeasuredErrorRule>(0.1, 1.0, &[1.0]).check(&[1.0], 0.6).unwrap();
        assert_sides(&d, Rule::MeasuredError, 1, 1.8, 2.0, false);
        let d = after_solve::<MeasuredErrorRule>(0.1, 1.0, &[1.0]).check(&[1.0], 0.7).unwrap();
        assert_sides(&d, Rule::MeasuredError, 1, 2.1, 2.0, true);
    }

    #[test]
    fn reset_forgets_the_solve_and_restores_the_bound() {
        let mut t = after_solve::<PaperRule>(0.1, 1.0, &[1.0]);
        t.set_bound(0.5).unwrap();
        t.reset();
        assert_eq!(t.params().bound, 0.1);
        assert_eq!(t.check(&[1.0], 0.0).unwrap().rule, Rule::Initial);
        assert!(t.set_bound(-1.0).is_err() && t.check(&[f64::NAN], 0.0).is_err() && t.check(&[1.0], -1.0).is_err());
    }

    #[test]
    fn periodic_solves_every_k_steps() {
        let mut t = PeriodicTrigger::new(3).unwrap();
        assert_eq!(t.check().rule, Rule::Initial);
        t.solved();
        let pattern: Vec<bool> = (0..6)
            .map(|_| {
                let d = t.check();
                if d.solve {
                    t.solved();
                }
                d.solve
            })
            .collect();
        assert_eq!(pattern, [false, false, true, false, false, true]);
        assert!(PeriodicTrigger::new(0).is_err());
    }
}
