//! The analysis of Sections III–IV: Lipschitz constants, the horizon constants L_Z_j of (17),
//! the tightening radii of (12), the feasibility bound (14), the cost-decrease bounds (15)–(16)
//! and the event-trigger rules (19)–(21), with the safety rule beside them.
//!
//! Where the paper writes L_f in (9), (12), (20) and (21) the prediction error propagates
//! through the prediction model f̂ = f + g (Lemma 1's recursion), so these functions take the
//! Lipschitz constant of f̂ (`lfhat` = L_f + L_g). Everything works in error coordinates
//! x − r*, since the experiment tracks r* rather than regulating to 0.

mod constants;
mod safety;
mod trigger;

pub use constants::*;
pub use safety::{SafetyRule, SafetyStep, Threshold};
pub use trigger::{
    BoundRule, BoundTrigger, Decision, MeasuredErrorRule, MeasuredErrorTrigger, PaperRule, PaperTrigger, PeriodicTrigger, Rule, SinceSolve,
    TriggerParams,
};

use crate::error::BoundsError;

pub type Result<T> = std::result::Result<T, BoundsError>;

pub(crate) fn check_lipschitz(arg: &'static str, l: f64) -> Result<()> {
    if l.is_finite() && l > 0.0 {
        Ok(())
    } else {
        Err(BoundsError::invalid(arg, format!("must be a finite Lipschitz constant > 0, got {l}")))
    }
}

pub(crate) fn check_nonnegative(arg: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(BoundsError::invalid(arg, format!("must be finite and >= 0, got {v}")))
    }
}

/// The longest horizon the bounds take: their outputs have N entries each.
pub const MAX_HORIZON: usize = 1_000_000;

pub(crate) fn check_horizon(n: usize) -> Result<()> {
    if n == 0 {
        Err(BoundsError::invalid("horizon", "must be at least 1"))
    } else if n > MAX_HORIZON {
        Err(BoundsError::invalid("horizon", format!("must be at most {MAX_HORIZON}, got {n}")))
    } else {
        Ok(())
    }
}
