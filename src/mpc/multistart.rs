//! The best plan from several starting points: the starts solved in parallel (one solver per
//! thread, rayon's pool) or one after the other, and a start dropped as soon as it cannot beat
//! the best plan finished so far (design note 22).

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;

use super::problem::{Reference, SolveOptions, WarmStart};
use super::sqp::{Ended, Mpc, Progress, Solution};
use super::tuning::{DROP_AFTER, DROP_MARGIN, DROP_SETTLED_CONTRACTION, DROP_SETTLED_MARGIN, DROP_SLOPE_FACTOR};
use crate::error::MpcError;
use crate::parallel::process_pool;
use crate::systems::Dynamics;

type Result<T> = std::result::Result<T, MpcError>;

/// When a start is dropped (design note 22), from the estimate of the cost it could still
/// reach by its own iterate's measure, J − μθ + F · min(∇J·Δ, 0): J − μθ is the iterate's
/// cost less what closing its violation θ could save at the merit's price μ, and a full step
/// lowers the convex J by at most −∇J·Δ, so F counts such steps. Two rules, either drops:
///
/// * *far above*: from the `after`-th QP on, the estimate with F = `slope_factor` lies above
///   the best finished successful cost by more than `margin` of it;
/// * *settled elsewhere*: the SQP is in its Newton phase (this QP's step at most
///   `settled_contraction` of the last one's, so the remaining steps are far smaller than
///   this one) and the estimate with F = 1 lies above the best by more than `settled_margin`
///   of it (the local minimum it converges to is about J + ∇J·Δ, and no lower than that).
///
/// The constants' reasons are in `tuning`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EarlyDrop {
    pub after: usize,
    pub slope_factor: f64,
    pub margin: f64,
    /// ≤ 0 switches the second rule off.
    pub settled_contraction: f64,
    pub settled_margin: f64,
}

impl Default for EarlyDrop {
    fn default() -> Self {
        Self {
            after: DROP_AFTER,
            slope_factor: DROP_SLOPE_FACTOR,
            margin: DROP_MARGIN,
            settled_contraction: DROP_SETTLED_CONTRACTION,
            settled_margin: DROP_SETTLED_MARGIN,
        }
    }
}

impl EarlyDrop {
    /// Whether a start at `p` cannot beat `best` (the best successful cost finished so far;
    /// +∞ before any).
    pub fn drops(&self, p: &Progress, best: f64) -> bool {
        if !best.is_finite() {
            return false;
        }
        let reachable = |factor: f64| p.cost - p.penalty * p.violation + factor * p.cost_slope.min(0.0);
        let far = p.iteration >= self.after && reachable(self.slope_factor) > best + self.margin * best.abs();
        let settled = p.contraction <= self.settled_contraction && reachable(1.0) > best + self.settled_margin * best.abs();
        far || settled
    }
}

/// How the starts are solved.
#[derive(Clone, Copy, Debug, Default)]
pub struct MultistartOptions {
    /// Solve the starts on rayon's threads (one solver each); false: one after the other on the
    /// calling thread (for a model that must not be called from two threads, e.g. one that needs
    /// Python's GIL).
    pub parallel: bool,
    /// Drop a start that cannot beat the best finished plan; None solves every start to its end.
    pub early_drop: Option<EarlyDrop>,
}

/// The best plan and how the search went.
#[derive(Clone, Debug)]
pub struct Multistart {
    pub solution: Solution,
    /// Its start's index.
    pub start: usize,
    /// Starts stopped by the early drop.
    pub dropped: usize,
    /// SQP iterations summed over every start (the dropped ones' included).
    pub iterations: usize,
}

/// Whether plan a beats plan b: success first, then the lower cost (among successes) or the
/// smaller (constraint violation, cost) (among failures). Python's `etmpc.mpc._better`.
pub fn better(a: &Solution, b: &Solution) -> bool {
    let (sa, sb) = (a.status.is_success(), b.status.is_success());
    if sa != sb {
        return sa;
    }
    if sa {
        return a.cost < b.cost;
    }
    (a.constraint_violation, a.cost) < (b.constraint_violation, b.cost)
}

/// What the workers share: the next start to take, the best successful cost finished so far,
/// and a stop flag (set when the caller's cancel check fires).
struct Shared {
    next: AtomicUsize,
    best: Mutex<f64>,
    stop: AtomicBool,
}

impl Shared {
    fn best(&self) -> f64 {
        *self.best.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn offer(&self, cost: f64) {
        let mut best = self.best.lock().unwrap_or_else(|p| p.into_inner());
        if cost < *best {
            *best = cost;
        }
    }
}

/// The inputs of one multistart search.
struct Search<'a> {
    model: &'a (dyn Dynamics + Sync),
    x0: &'a [f64],
    reference: &'a Reference,
    starts: &'a [WarmStart<'a>],
    radii: Option<&'a [f64]>,
    drop: Option<EarlyDrop>,
    options: &'a SolveOptions<'a>,
}

type Outcome = (usize, Result<Ended>);

impl Search<'_> {
    /// Takes starts until none is left: `caller` marks the calling thread, the only one that
    /// runs the caller's cancel check (Python's signal check works on its main thread only);
    /// the others stop on the shared flag.
    fn work(&self, mpc: &mut Mpc, shared: &Shared, caller: bool) -> Vec<Outcome> {
        let cancel = || {
            if shared.stop.load(Ordering::Relaxed) {
                return true;
            }
            let fired = caller && self.options.cancel.is_some_and(|c| c());
            if fired {
                shared.stop.store(true, Ordering::Relaxed);
            }
            fired
        };
        let options = SolveOptions { mode: self.options.mode, cancel: Some(&cancel) };
        let drop_check = self.drop.map(|rule| move |p: &Progress| rule.drops(p, shared.best()));
        let mut out = Vec::new();
        loop {
            let i = shared.next.fetch_add(1, Ordering::Relaxed);
            if i >= self.starts.len() || shared.stop.load(Ordering::Relaxed) {
                return out;
            }
            let check = drop_check.as_ref().map(|c| c as &dyn Fn(&Progress) -> bool);
            let ended = mpc.run(&options, check, self.model, self.x0, self.reference, &self.starts[i], self.radii);
            if let Ok(Ended::Solved(sol)) = &ended {
                if sol.status.is_success() {
                    shared.offer(sol.cost);
                }
            }
            out.push((i, ended));
        }
    }
}

impl Mpc {
    /// Solves (11) from each of `starts` and returns the best plan by [`better`] (the earliest
    /// start among equals), with starts that cannot beat the best finished plan dropped where
    /// `multistart.early_drop` says. Errors: an empty `starts`, an invalid argument (checked for
    /// every start before any is solved), else the error of the earliest start that failed
    /// (interrupted: `MpcError::Interrupted`).
    #[allow(clippy::too_many_arguments)]
    pub fn solve_multistart(
        &mut self,
        options: &SolveOptions<'_>,
        multistart: &MultistartOptions,
        model: &(dyn Dynamics + Sync),
        x0: &[f64],
        reference: &Reference,
        starts: &[WarmStart<'_>],
        radii: Option<&[f64]>,
    ) -> Result<Multistart> {
        if starts.is_empty() {
            return Err(MpcError::invalid("warm_starts", "give at least one starting point (None for the cold start)"));
        }
        for warm in starts {
            self.check_inputs(model, x0, reference, warm, radii)?;
        }
        let pool = if multistart.parallel { process_pool() } else { None };
        let threads = pool.map_or(1, |p| p.current_num_threads().min(starts.len()));
        let search = Search { model, x0, reference, starts, radii, drop: multistart.early_drop, options };
        let shared = Shared { next: AtomicUsize::new(0), best: Mutex::new(f64::INFINITY), stop: AtomicBool::new(false) };
        let mut helpers = self.take_helpers(threads - 1)?;
        let mut outcomes = Vec::with_capacity(starts.len());
        if let (Some(pool), false) = (pool, helpers.is_empty()) {
            let found = Mutex::new(Vec::new());
            // The helpers on the process's own pool (`crate::parallel`), this thread's share here,
            // where Ctrl-C can be seen.
            pool.in_place_scope(|scope| {
                for helper in helpers.iter_mut() {
                    let (search, shared, found) = (&search, &shared, &found);
                    scope.spawn(move |_| {
                        let mine = search.work(helper, shared, false);
                        found.lock().unwrap_or_else(|p| p.into_inner()).extend(mine);
                    });
                }
                outcomes = search.work(self, &shared, true);
            });
            outcomes.extend(found.into_inner().unwrap_or_else(|p| p.into_inner()));
        } else {
            outcomes = search.work(self, &shared, true);
        }
        self.return_helpers(helpers);
        outcomes.sort_by_key(|(i, _)| *i);
        if shared.stop.load(Ordering::Relaxed) {
            return Err(MpcError::Interrupted);
        }
        let mut best: Option<(usize, Solution)> = None;
        let (mut dropped, mut iterations) = (0, 0);
        for (i, ended) in outcomes {
            match ended? {
                Ended::Dropped(sol) => {
                    dropped += 1;
                    iterations += sol.iterations;
                }
                Ended::Solved(sol) => {
                    iterations += sol.iterations;
                    if best.as_ref().is_none_or(|(_, b)| better(&sol, b)) {
                        best = Some((i, sol));
                    }
                }
            }
        }
        // A start is dropped only against a finished successful one, which is kept.
        let (start, solution) = best.ok_or_else(|| MpcError::Model("multistart: every start was dropped".into()))?;
        Ok(Multistart { solution, start, dropped, iterations })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(cost: f64, violation: f64, cost_slope: f64, contraction: f64) -> Progress {
        Progress { iteration: 1, cost, violation, penalty: 1e3, cost_slope, contraction }
    }

    #[test]
    fn far_above_the_best_by_the_margin_after_the_steps_the_slope_allows() {
        let rule = EarlyDrop::default(); // F = 10, margin 0.1: against B = 100 the threshold is 110
        assert_eq!((rule.slope_factor, rule.margin), (10.0, 0.1));
        // J = 120, ten steps of slope −1 reach 110: not above 110
        assert!(!rule.drops(&at(120.0, 0.0, -1.0, 1.0), 100.0));
        // a shallower slope cannot reach it: dropped
        assert!(rule.drops(&at(120.0, 0.0, -0.9, 1.0), 100.0));
        // the same iterate with θ = 0.01 at μ = 1e3 could still save 10: kept
        assert!(!rule.drops(&at(120.0, 0.01, -0.9, 1.0), 100.0));
        // a positive slope counts as none
        assert!(rule.drops(&at(111.0, 0.0, 5.0, 1.0), 100.0));
        // no finished plan yet, or before the `after`-th QP: never
        assert!(!rule.drops(&at(1e9, 0.0, 0.0, 0.0), f64::INFINITY));
        let later = EarlyDrop { after: 3, ..rule };
        assert!(!later.drops(&at(1e9, 0.0, 0.0, 1.0), 100.0));
    }

    #[test]
    fn settled_elsewhere_only_in_the_newton_phase_and_above_the_settled_margin() {
        let rule = EarlyDrop::default(); // contraction 0.1, margin 1e-3: threshold 100.1
                                         // J + slope = 100.15 > 100.1 while the steps contract: dropped
        assert!(rule.drops(&at(100.2, 0.0, -0.05, 0.05), 100.0));
        // the same iterate while the steps do not contract: kept (far above needs 110)
        assert!(!rule.drops(&at(100.2, 0.0, -0.05, 0.5), 100.0));
        // converging to the best itself (J + slope = 100.05): kept
        assert!(!rule.drops(&at(100.1, 0.0, -0.05, 0.05), 100.0));
        // switched off
        let off = EarlyDrop { settled_contraction: 0.0, ..rule };
        assert!(!off.drops(&at(100.2, 0.0, -0.05, 0.05), 100.0));
    }
}
