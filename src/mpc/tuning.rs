//! Every tuning constant of the SQP, its QPs and the convexification, with the reason for its
//! value. Measurements behind them are in README.md (Performance).

/// Armijo constant of the backtracking line search on the ℓ₁ merit.
pub(crate) const ARMIJO: f64 = 1e-4;
/// Step-length factor per backtracking trial.
pub(crate) const BACKTRACK: f64 = 0.5;
/// Smallest step length tried before the line search gives up (then the step is taken only if it
/// is above the QPs' accuracy floor; below it the SQP has converged).
pub(crate) const MIN_STEP_LENGTH: f64 = 1e-6;
/// The merit's penalty μ is kept above this factor times the largest QP multiplier (an exact
/// penalty needs μ above the multipliers; 2× leaves room for their change between iterations).
pub(crate) const PENALTY_FACTOR: f64 = 2.0;

/// A full exact Newton step can end the SQP (its predicted successor below tol, see
/// `Mpc::quadratic_stop`) only if it is at most this fraction of the previous step.
pub(crate) const QUADRATIC_CONTRACTION: f64 = 0.1;

/// The stopping certificate (see `newton`) is computed only after a step s below this times
/// √(tol·scale): the next step is about C·s², and from larger steps it is below tol·scale only
/// where C < 1/this² (it costs a Riccati sweep per iteration, 2–4 % of a cold start's time when
/// computed after every step).
pub(crate) const CERTIFY_BELOW: f64 = 10.0;

/// The QPs of the first SQP iteration are solved to this relative accuracy: early steps need no
/// more, and loose QPs need fewer interior-point iterations.
pub(crate) const QP_ACCURACY_START: f64 = 1e-4;
/// Later QPs are solved to this fraction of the last step (relative to the iterate's size).
pub(crate) const QP_ACCURACY_PER_STEP: f64 = 1e-3;
/// The finest QP accuracy asked of Clarabel: `tol` clamped into this range (below 1e-12 its
/// interior point stalls on these problems; above 1e-8 the final steps are inexact).
pub(crate) const QP_ACCURACY_FINEST: (f64, f64) = (1e-12, 1e-8);
/// A problem with affine dynamics is one QP, solved to this accuracy (its cost then matches an
/// exact QP solve to ~1e-10 relative).
pub(crate) const QP_ACCURACY_AFFINE: f64 = 1e-10;

/// The elastic slacks' price per unit of violation (terminal set; state bounds of an elastic
/// QP): this factor times the last QP's largest multiplier, within the range (an exact penalty
/// needs it above the constraints' multipliers; a fixed 1e6 loosened Clarabel's relative
/// tolerances for everything else).
pub(crate) const VIOLATION_PRICE_FACTOR: f64 = 10.0;
pub(crate) const VIOLATION_PRICE_RANGE: (f64, f64) = (1e2, 1e6);
pub(crate) const VIOLATION_PRICE_START: f64 = 1e3;
/// With softened boxes, a line search that finds no acceptable step restarts the SQP from the
/// rollout of its inputs at most this often per solve.
pub(crate) const MAX_ROLLOUT_RESTARTS: usize = 3;
/// A QP with slacks that fails is solved again at its price divided by this, which then caps the
/// price for the rest of the solve.
pub(crate) const PRICE_BACKOFF: f64 = 100.0;
/// A plan whose terminal violation (in the cone's terms) is below this, relative to 1 + √α,
/// counts as inside X_f; one whose state-box violation is below this, relative to 1 + the
/// largest finite state bound, counts as inside the boxes.
pub(crate) const VIOLATION_TOLERANCE: f64 = 1e-6;
/// Bounds of magnitude at or beyond this are left out of the QPs: Clarabel runs without
/// equilibration (see `qp`), and a bound of 1e8 next to data of order 1 stalled it
/// (InsufficientProgress). Inputs are still clipped to them and state violations still count in
/// the merit and the status.
pub(crate) const LOOSE_BOUND: f64 = 1e6;

/// An SQP solve starts with QPs without the state bounds (see `Mpc::solve_qp`) when its initial
/// states keep this fraction of each box's width clear of the bounds: closer, a relaxed QP's plan
/// is likely to cross one and be solved again with the bounds (a QP wasted).
pub(crate) const RELAX_MARGIN: f64 = 0.01;

/// A QP bound multiplier above this fraction of the largest multiplier marks the bound active.
pub(crate) const ACTIVE_DUAL: f64 = 1e-6;
/// An input counts as sitting at its bound within this relative distance (for pinning).
pub(crate) const AT_BOUND: f64 = 1e-6;
/// Weight of the pinning term on a bound-held input, relative to the largest diagonal of R̃
/// (large enough that the input's own curvature does not count, small enough for Clarabel).
pub(crate) const PIN_WEIGHT: f64 = 1e2;
/// A Cholesky pivot of R̃ below this fraction of its largest diagonal counts as not positive
/// definite (the reduced Hessian is then treated as indefinite).
pub(crate) const REDUCED_HESSIAN_FLOOR: f64 = 1e-8;
/// Iterations after which an indefinite reduced Hessian is mirrored inside the Riccati sweep
/// instead of clipping the stage blocks. 68 unicycle starts (median / max / mean iterations,
/// starts at the best minimum) and 30 bicycle starts (median / max / mean): clipping only
/// 10.5 / 100 / 22.0, 50 and 7 / 18 / 7.8; mirroring from the start 14 / 63 / 17.4, 51; after 4
/// 9 / 39 / 12.4, 50 and 7 / 26 / 8.1 (one fixed start found a worse minimum); after 5
/// 9 / 43 / 12.4, 51 and 7 / 38 / 8.4; after 8 10.5 / 38 / 13.0, 51 and 7 / 22 / 7.9.
pub(crate) const MIRROR_AFTER: usize = 5;
/// Smallest mirrored eigenvalue of R̃ₖ, relative to its largest diagonal entry (1e-1 … 1e-4
/// changed no iteration count).
pub(crate) const MIRROR_FLOOR: f64 = 1e-2;
/// Eigenvalue floor of the stage-wise clipping fallback, relative to the block's largest.
pub(crate) const CLIP_FLOOR: f64 = 1e-6;

/// The filter line search (Wächter & Biegler 2006, §2.3, their values): margins γ_θ and γ_J of
/// the filter's envelope, the switching exponents s_θ and s_J, and the violation's upper bound
/// and the "small violation" level relative to the first iterate's (at least 1).
pub(crate) const FILTER_GAMMA_THETA: f64 = 1e-5;
pub(crate) const FILTER_GAMMA_COST: f64 = 1e-5;
pub(crate) const FILTER_S_THETA: f64 = 1.1;
pub(crate) const FILTER_S_COST: f64 = 2.3;
pub(crate) const FILTER_THETA_MAX: f64 = 1e4;
pub(crate) const FILTER_THETA_MIN: f64 = 1e-4;
/// A point the filter accepts must not raise the ℓ₁ merit by more than this fraction, or by the
/// second right after a line search that shortened the step. Unbounded, the filter let far
/// unicycle starts detour into worse minima, a unicycle without input bounds diverge (J = 2e8)
/// and two of three starts against a binding state box crawl to 100 iterations; the first bound
/// alone cut the swing-up's full steps (θ rises tenfold while J falls) to an eighth, 58 SQP
/// iterations against full steps' 21. Suite medians (docs/performance-notes.md; swing-up /
/// unicycle / bicycle, full steps 21 / 9 / 7.5): 0.1 alone 58 / 9 / 8; 0.1 then 1 26 / 8.5 /
/// 7.5; 0.1 growing tenfold per shortened step 24 / 8.5 / 7.5 but the unbounded unicycle diverged.
pub(crate) const FILTER_MERIT_SLACK: f64 = 0.1;
pub(crate) const FILTER_MERIT_SLACK_AFTER_SHORTENED: f64 = 1.0;

/// The early drop of a multistart's start (design note 22; `multistart::EarlyDrop`), measured by
/// benches/multistart_drop.py on 990 SQP starts (the paper OCP's 68 cold starts, 100 more random
/// ones, 30 of them with the paper's compensator; 5 starts each) as the starts whose plan ends
/// above the full search's, against the SQP iterations saved. *Far above*, checked from the
/// first QP (the estimate J − μθ already discounts an infeasible iterate): slope factor 10,
/// margin 0.1 lost none and saved 16 % alone (19 % with the settled rule); its neighbours each
/// lost one compensated start (10 and 0.05: 2.5e-4 above; 3 and 0.1: 6.2e-4 above), 1 and 0
/// lost two of the 68 (up to 4.4e-3 above); 3 and 0.2 lost none but saved 12 %.
pub(crate) const DROP_AFTER: usize = 1;
pub(crate) const DROP_SLOPE_FACTOR: f64 = 10.0;
pub(crate) const DROP_MARGIN: f64 = 0.1;
/// *Settled elsewhere*: this QP's step at most 0.1 of the last (the contraction the quadratic
/// stop trusts, `QUADRATIC_CONTRACTION`); at 0.3 it lost one compensated start. The margin 1e-3
/// (1e-6 lost one start in parallel, none one after the other) saves 10 % alone.
pub(crate) const DROP_SETTLED_CONTRACTION: f64 = 0.1;
pub(crate) const DROP_SETTLED_MARGIN: f64 = 1e-3;

/// Weights whose largest entry lies in this range are used as given; outside it Q, R and P are
/// divided by that entry (and α likewise). The absolute parts of the tolerances (Clarabel's
/// absolute gap, the price range, the merit's +1) were tuned on weights of order 1–10²; weights
/// of 1e-12 otherwise gave zero inputs. Normalising every problem to 1 instead cost the cart-pole
/// (largest weight 200) 11 % and the bicycle 17 % more SQP iterations.
pub(crate) const COST_SCALE_RANGE: (f64, f64) = (1e-3, 1e4);

/// The relative step of the differenced compensator Hessian (`model::differenced_hessian`), ∛ε:
/// it balances the central difference's truncation error O(h²) against rounding O(ε/h).
pub(crate) const DIFFERENCE_STEP: f64 = 6.0554544523933395e-6;

#[cfg(test)]
mod tests {
    #[test]
    fn the_difference_step_is_the_cube_root_of_machine_epsilon() {
        assert_eq!(super::DIFFERENCE_STEP, f64::EPSILON.cbrt());
    }
}
