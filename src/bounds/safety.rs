//! The safety rule (design note 10): solves forced where the paper's rules cannot see trouble,
//! decided beside the trigger at every step of a closed loop.
//!
//! The rules (19)–(21) relax as ‖x − r*‖ grows, so a plant running away from a stale plan can
//! pass them. The rule forces a solve ("left_box") when the state leaves the box the constants
//! hold on, and ("bound_exceeded") when a one-step error of the prediction model passed the bound
//! the rules assume, or the prediction error e = ‖x_t − x̂(t|s)‖ passed the threshold below.

use super::constants::growth;
use super::trigger::{Decision, Rule};
use super::{check_lipschitz, check_nonnegative, Result};
use crate::error::BoundsError;

/// What the rule allows the prediction error j steps after a solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Threshold {
    /// Lemma 1 for one step: ‖x⁺ − x̂⁺‖ ≤ L_f̂ e + b, so x⁺ stays in the box while e ≤ (m − b)/L_f̂,
    /// m the next planned state's distance to the box's boundary; away from r* (outside the
    /// amplification radius) no more than `Measured` either.
    Margin,
    /// The one-step errors measured since the solve, summed: to first order δᵢ₊₁ = Aᵢδᵢ + dᵢ, so
    /// dynamics that do not amplify the deviation keep ‖δ_j‖ ≤ Σ‖dᵢ‖.
    Measured,
    /// Radius j of (12) with the bound in force, (L_f̂ʲ − 1)/(L_f̂ − 1) b.
    Radii,
    /// j × the bound in force.
    Linear,
}

impl Threshold {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "margin" => Ok(Self::Margin),
            "measured" => Ok(Self::Measured),
            "radii" => Ok(Self::Radii),
            "linear" => Ok(Self::Linear),
            _ => Err(BoundsError::invalid("safety_threshold", format!("must be 'margin', 'measured', 'radii' or 'linear', got {name:?}"))),
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            Self::Margin => "margin",
            Self::Measured => "measured",
            Self::Radii => "radii",
            Self::Linear => "linear",
        }
    }
}

/// A run's state at one step, as the rule reads it.
#[derive(Clone, Copy, Debug)]
pub struct SafetyStep<'a> {
    /// The measured state x_t.
    pub x: &'a [f64],
    /// r*.
    pub reference: &'a [f64],
    /// e = ‖x_t − x̂(t|s)‖.
    pub e: f64,
    /// Steps since the solve at s (t − s).
    pub since: usize,
    /// x̂(t + 1|s), the plan's next state (f̂ run on with h once the plan is spent); None before
    /// the first plan.
    pub next_predicted: Option<&'a [f64]>,
    /// The last measured one-step error of f̂ and the bound it was measured against.
    pub model_error: f64,
    pub assumed_bound: f64,
    /// Σ of the one-step errors of f̂ measured since the solve.
    pub error_sum: f64,
    /// The trigger's bound in force (ε or γ; NaN for a trigger without one).
    pub bound: f64,
}

/// The safety rule's box and threshold, with the constants its threshold needs.
#[derive(Clone, Debug, PartialEq)]
pub struct SafetyRule {
    x_min: Vec<f64>,
    x_max: Vec<f64>,
    threshold: Threshold,
    /// L_f̂ (Margin, Radii; 1 where unused).
    lfhat: f64,
    /// N: Radii caps j there.
    horizon: usize,
    /// ν^{1/w}: the amplification radius is this fraction of r*'s distance to the box (Margin).
    amplification_fraction: f64,
}

impl SafetyRule {
    pub fn new(
        x_min: Vec<f64>,
        x_max: Vec<f64>,
        threshold: Threshold,
        lfhat: f64,
        horizon: usize,
        amplification_fraction: f64,
    ) -> Result<Self> {
        if x_min.len() != x_max.len() || x_min.iter().zip(&x_max).any(|(lo, hi)| lo.is_nan() || hi.is_nan() || lo > hi) {
            return Err(BoundsError::invalid("safety_box", "must be (x_min, x_max) of equal length with x_min <= x_max"));
        }
        check_lipschitz("lfhat", lfhat)?;
        check_nonnegative("amplification_fraction", amplification_fraction)?;
        Ok(Self { x_min, x_max, threshold, lfhat, horizon, amplification_fraction })
    }

    pub fn threshold(&self) -> Threshold {
        self.threshold
    }
    pub fn x_min(&self) -> &[f64] {
        &self.x_min
    }
    pub fn x_max(&self) -> &[f64] {
        &self.x_max
    }

    fn check_state(&self, arg: &'static str, x: &[f64]) -> Result<()> {
        if x.len() != self.x_min.len() || x.iter().any(|v| !v.is_finite()) {
            return Err(BoundsError::invalid(arg, format!("needs {} finite entries, got {x:?}", self.x_min.len())));
        }
        Ok(())
    }

    /// The distance from `reference` to the box's boundary (the triggers' `quiet_limit`).
    pub fn distance_inside(&self, reference: &[f64]) -> f64 {
        let gaps = reference.iter().zip(&self.x_min).zip(&self.x_max).map(|((r, lo), hi)| (r - lo).min(hi - r));
        gaps.fold(f64::INFINITY, f64::min)
    }

    /// How far `x` lies outside the box (0 inside).
    fn outside(&self, x: &[f64]) -> f64 {
        let over = x.iter().zip(&self.x_min).zip(&self.x_max).map(|((v, lo), hi)| (lo - v).max(v - hi));
        over.fold(0.0, f64::max)
    }

    /// The ball around r* inside which `Margin` leaves out the measured check: ν^{1/w}·D (design
    /// note 17's quiet region of the nominal bound), D the distance from r* to the box.
    pub fn amplification_radius(&self, reference: &[f64]) -> f64 {
        self.amplification_fraction * self.distance_inside(reference)
    }

    /// The prediction error allowed at this step (NaN where the trigger has no bound, and for
    /// Radii and Linear where the bound is 0).
    pub fn allowed_error(&self, s: &SafetyStep<'_>) -> Result<f64> {
        self.check_state("x", s.x)?;
        self.check_state("reference", s.reference)?;
        // rounding: a model without error predicts the plant to ~1e-15, not exactly
        let measured = s.error_sum + 1e-9 * (1.0 + s.x.iter().map(|v| v * v).sum::<f64>().sqrt());
        if s.bound.is_nan() {
            return Ok(f64::NAN); // a trigger without a bound (periodic) makes no claim about the error
        }
        Ok(match self.threshold {
            Threshold::Measured => measured,
            Threshold::Margin => {
                let Some(next) = s.next_predicted else { return Ok(f64::NAN) };
                self.check_state("next_predicted", next)?;
                let margin = self.distance_inside(next);
                let allowed = ((margin - s.bound) / self.lfhat).max(0.0);
                let dist = s.x.iter().zip(s.reference).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt();
                if dist > self.amplification_radius(s.reference) {
                    allowed.min(measured)
                } else {
                    allowed
                }
            }
            _ if s.bound <= 0.0 => f64::NAN, // NaN returned above
            Threshold::Radii => growth(self.lfhat, s.since.min(self.horizon)) * s.bound,
            Threshold::Linear => s.since as f64 * s.bound,
        })
    }

    /// A forced solve, or None: the state outside the box; then, with a plan in force and
    /// outside the quiet region, the one-step error above the bound assumed, then e above
    /// [`SafetyRule::allowed_error`] (from the second step after the solve: the first step's
    /// error is one step of the model's, which the bound check covers).
    pub fn check(&self, s: &SafetyStep<'_>, quiet: bool) -> Result<Option<Decision>> {
        self.check_state("x", s.x)?;
        let outside = self.outside(s.x);
        let forced = |rule, lhs, rhs, j| Some(Decision { solve: true, rule, j, lhs, rhs });
        if outside > 0.0 {
            return Ok(forced(Rule::LeftBox, outside, 0.0, s.since));
        }
        // In the quiet region the trigger has checked e against the radius Lemma 1 allows, and an
        // ε below the real error only shrinks that region: the error checks add nothing there.
        if s.next_predicted.is_none() || quiet {
            return Ok(None);
        }
        if s.model_error > s.assumed_bound && s.assumed_bound > 0.0 {
            return Ok(forced(Rule::BoundExceeded, s.model_error, s.assumed_bound, s.since));
        }
        let allowed = self.allowed_error(s)?;
        if s.since > 0 && s.e > allowed {
            return Ok(forced(Rule::BoundExceeded, s.e, allowed, s.since));
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rule(threshold: Threshold) -> SafetyRule {
        // the box [-1, 1]², L_f̂ = 2, N = 5, ν^{1/w} = 0.1
        SafetyRule::new(vec![-1.0, -1.0], vec![1.0, 1.0], threshold, 2.0, 5, 0.1).unwrap()
    }

    fn step<'a>(x: &'a [f64], next: Option<&'a [f64]>, since: usize, e: f64, error_sum: f64, bound: f64) -> SafetyStep<'a> {
        SafetyStep { x, reference: &[0.0, 0.0], e, since, next_predicted: next, model_error: 0.0, assumed_bound: 0.0, error_sum, bound }
    }

    #[test]
    fn the_margin_is_the_error_that_keeps_the_next_planned_state_in_the_box() {
        let r = rule(Threshold::Margin);
        // inside the amplification ball (0.1): (m − b)/L_f̂ with m = 0.3 from the face x0 = 1
        let s = step(&[0.05, 0.0], Some(&[0.7, 0.5]), 1, 0.0, 1e-6, 0.1);
        assert!((r.allowed_error(&s).unwrap() - 0.1).abs() < 1e-15);
        // a next state nearer the face than the bound: nothing allowed
        assert_eq!(r.allowed_error(&step(&[0.05, 0.0], Some(&[0.9, 0.0]), 1, 0.0, 0.0, 0.15)).unwrap(), 0.0);
        // outside the ball the measured sum applies too, where it is the smaller
        let far = step(&[0.5, 0.0], Some(&[0.7, 0.5]), 1, 0.0, 0.01, 0.1);
        assert!((r.allowed_error(&far).unwrap() - (0.01 + 1e-9 * 1.5)).abs() < 1e-15);
        // without a bound (a periodic trigger) no threshold makes a claim, and the rule does not fire
        for t in [Threshold::Margin, Threshold::Measured, Threshold::Radii, Threshold::Linear] {
            let s = step(&[0.0, 0.0], Some(&[0.0, 0.0]), 2, 1.0, 0.0, f64::NAN);
            assert!(rule(t).allowed_error(&s).unwrap().is_nan() && rule(t).check(&s, false).unwrap().is_none());
        }
    }

    #[test]
    fn radii_and_linear_grow_with_j_and_radii_stop_at_the_horizon() {
        let (radii, linear) = (rule(Threshold::Radii), rule(Threshold::Linear));
        for j in [0usize, 1, 3, 5, 9] {
            let s = step(&[0.0, 0.0], Some(&[0.0, 0.0]), j, 0.0, 0.0, 0.01);
            let want = (2f64.powi(j.min(5) as i32) - 1.0) * 0.01;
            assert!((radii.allowed_error(&s).unwrap() - want).abs() < 1e-15, "j = {j}");
            assert_eq!(linear.allowed_error(&s).unwrap(), j as f64 * 0.01);
        }
        assert!(radii.allowed_error(&step(&[0.0, 0.0], Some(&[0.0, 0.0]), 2, 0.0, 0.0, 0.0)).unwrap().is_nan());
    }

    #[test]
    fn the_rule_fires_on_the_box_the_bound_and_the_threshold_and_not_otherwise() {
        let r = rule(Threshold::Measured);
        // outside the box, even before a plan
        let d = r.check(&step(&[1.5, 0.0], None, 0, 0.0, 0.0, 0.1), false).unwrap().unwrap();
        assert_eq!((d.rule, d.lhs, d.rhs, d.solve), (Rule::LeftBox, 0.5, 0.0, true));
        // a one-step error above the bound assumed
        let mut s = step(&[0.0, 0.0], Some(&[0.0, 0.0]), 3, 0.0, 0.0, 0.1);
        s.model_error = 0.2;
        s.assumed_bound = 0.1;
        assert_eq!(r.check(&s, false).unwrap().unwrap().rule, Rule::BoundExceeded);
        // the prediction error above the measured sum, but not at j = 0, nor when quiet
        let over = step(&[0.0, 0.0], Some(&[0.0, 0.0]), 2, 0.02, 0.01, 0.1);
        let d = r.check(&over, false).unwrap().unwrap();
        assert_eq!((d.rule, d.lhs, d.j), (Rule::BoundExceeded, 0.02, 2));
        assert!(r.check(&over, true).unwrap().is_none());
        assert!(r.check(&step(&[0.0, 0.0], Some(&[0.0, 0.0]), 0, 0.02, 0.01, 0.1), false).unwrap().is_none());
        // the negative control: within the sum, in the box
        assert!(r.check(&step(&[0.0, 0.0], Some(&[0.0, 0.0]), 2, 0.009, 0.01, 0.1), false).unwrap().is_none());
    }

    #[test]
    fn bad_input_is_named() {
        assert!(SafetyRule::new(vec![1.0], vec![0.0], Threshold::Measured, 1.0, 5, 0.1).is_err());
        assert!(SafetyRule::new(vec![0.0], vec![1.0], Threshold::Measured, 0.0, 5, 0.1).is_err());
        let r = rule(Threshold::Measured);
        let err = r.check(&step(&[f64::NAN, 0.0], None, 0, 0.0, 0.0, 0.1), false).unwrap_err();
        assert!(err.to_string().contains("x"), "{err}");
        assert!(r.check(&step(&[0.0], None, 0, 0.0, 0.0, 0.1), false).is_err());
        assert!(Threshold::parse("auto").is_err());
        assert_eq!(Threshold::parse("radii").unwrap().name(), "radii");
    }
}
