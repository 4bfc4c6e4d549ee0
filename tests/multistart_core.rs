//! The core's multistart (no Python): the parallel search against single solves, the early drop
//! against the full search (with a too aggressive drop as the negative control), the ordering of
//! plans and the errors.

use etmpc::mpc::{
    better, Compensated, EarlyDrop, Mpc, MpcSettings, Multistart, MultistartOptions, Reference, Solution, SolveOptions, Status, WarmStart,
};
use etmpc::systems::Unicycle;
use etmpc::MpcError;

mod common;
use common::paper_problem;

const R: [f64; 3] = [5.0, 8.0, std::f64::consts::PI];

/// The default starting points of `MPC.solve_multistart`: the cold start and the constant inputs
/// (±1, ±1) over the horizon (the midpoints towards the corners of |u| ≤ 2).
fn corner_inputs(n: usize) -> Vec<Vec<f64>> {
    [(-1.0, -1.0), (-1.0, 1.0), (1.0, -1.0), (1.0, 1.0)].iter().map(|&(a, b)| [a, b].repeat(n)).collect()
}

fn starts(inputs: &[Vec<f64>]) -> Vec<WarmStart<'_>> {
    std::iter::once(WarmStart::default()).chain(inputs.iter().map(|u| WarmStart { inputs: Some(u), ..Default::default() })).collect()
}

/// x, y ∈ [−9, 9], θ ∈ [−π, π] from a 64-bit LCG (deterministic).
fn random_x0s(count: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut s = seed;
    let mut next = move || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    (0..count).map(|_| [9.0 * next(), 9.0 * next(), std::f64::consts::PI * next()]).collect()
}

fn multistart(mpc: &mut Mpc, x0: &[f64], parallel: bool, early_drop: Option<EarlyDrop>) -> Multistart {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let reference = Reference::new(mpc.problem(), &R, None).unwrap();
    let inputs = corner_inputs(mpc.problem().horizon);
    let options = MultistartOptions { parallel, early_drop };
    mpc.solve_multistart(&SolveOptions::default(), &options, &model, x0, &reference, &starts(&inputs), None).unwrap()
}

/// Each start solved on its own, and the first best of them by `better` (Python's `_better`).
fn best_single(mpc: &mut Mpc, x0: &[f64]) -> (usize, Solution) {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let reference = Reference::new(mpc.problem(), &R, None).unwrap();
    let inputs = corner_inputs(mpc.problem().horizon);
    let mut best: Option<(usize, Solution)> = None;
    for (i, warm) in starts(&inputs).iter().enumerate() {
        let sol = mpc.solve(&model, x0, &reference, warm, None).unwrap();
        if best.as_ref().is_none_or(|(_, b)| better(&sol, b)) {
            best = Some((i, sol));
        }
    }
    best.unwrap()
}

fn same_plan(a: &Solution, b: &Solution, what: &str) {
    assert!((a.cost - b.cost).abs() <= 1e-12 * b.cost.abs().max(1.0), "{what}: cost {} vs {}", a.cost, b.cost);
    assert_eq!(a.status, b.status, "{what}");
}

#[test]
fn the_parallel_search_without_drop_is_the_best_of_the_single_solves() {
    let mut mpc = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    for x0 in [[0.0, 0.0, 0.0], [-5.0, 2.0, -1.0], [9.0, -9.0, 1.5], [-8.0, 8.0, -2.0], [4.0, 7.0, 3.0]] {
        let (index, single) = best_single(&mut mpc, &x0);
        for parallel in [true, false] {
            let found = multistart(&mut mpc, &x0, parallel, None);
            same_plan(&found.solution, &single, &format!("{x0:?}, parallel {parallel}"));
            assert_eq!((found.start, found.dropped), (index, 0), "{x0:?}");
            assert_eq!(found.solution.inputs, single.inputs, "{x0:?}: a start's solve does not depend on the thread");
        }
    }
    // From (−5, 2, −1) the cold start is not the best (3723.7 against 3502.4): the search matters.
    let found = multistart(&mut mpc, &[-5.0, 2.0, -1.0], true, None);
    assert!(found.start > 0 && (found.solution.cost - 3502.39).abs() < 0.01, "{} from start {}", found.solution.cost, found.start);
}

#[test]
fn the_early_drop_keeps_the_best_plan_and_a_too_aggressive_drop_loses_it() {
    let mut mpc = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    let (mut dropped, mut saved, mut lost_by_aggressive) = (0, 0i64, 0);
    // Drops whatever is above the best finished cost after one QP, however infeasible.
    let aggressive = EarlyDrop { after: 1, slope_factor: 0.0, margin: -0.5, settled_contraction: 0.0, settled_margin: 0.0 };
    for x0 in random_x0s(24, 3) {
        let full = multistart(&mut mpc, &x0, false, None);
        for parallel in [false, true] {
            let found = multistart(&mut mpc, &x0, parallel, Some(EarlyDrop::default()));
            same_plan(&found.solution, &full.solution, &format!("{x0:?}, parallel {parallel}"));
            dropped += found.dropped;
            saved += full.iterations as i64 - found.iterations as i64;
        }
        let rash = multistart(&mut mpc, &x0, false, Some(aggressive));
        lost_by_aggressive += usize::from(rash.solution.cost > full.solution.cost * (1.0 + 1e-9));
    }
    assert!(dropped > 0 && saved > 0, "the drop never fired: {dropped} drops, {saved} iterations saved");
    assert!(lost_by_aggressive > 0, "the negative control lost no minimum: the test cannot tell");
}

#[test]
fn plans_are_ordered_success_first_then_cost_or_violation() {
    let mut mpc = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    let (_, good) = best_single(&mut mpc, &[0.0, 0.0, 0.0]);
    let cheaper = Solution { cost: good.cost - 1.0, ..good.clone() };
    let failed = Solution { cost: 0.0, status: Status::StateBoxViolated(1.0), constraint_violation: 1.0, ..good.clone() };
    let less_violating = Solution { cost: 5.0, constraint_violation: 0.5, ..failed.clone() };
    assert!(better(&cheaper, &good) && !better(&good, &cheaper));
    assert!(better(&good, &failed) && !better(&failed, &good), "success beats any cost");
    assert!(better(&less_violating, &failed), "among failures the violation first");
    assert!(!better(&good, &good), "equals keep the earlier");
}

#[test]
fn a_multistart_names_its_bad_arguments() {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let mut mpc = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    let reference = Reference::new(mpc.problem(), &R, None).unwrap();
    let (opts, multi) = (SolveOptions::default(), MultistartOptions { parallel: true, early_drop: Some(EarlyDrop::default()) });
    let err = |r: Result<Multistart, MpcError>| match r {
        Err(MpcError::InvalidArgument { arg, .. }) => arg,
        other => panic!("{other:?}"),
    };
    assert_eq!(err(mpc.solve_multistart(&opts, &multi, &model, &[0.0; 3], &reference, &[], None)), "warm_starts");
    let short = [0.0; 3];
    let bad = [WarmStart::default(), WarmStart { inputs: Some(&short), ..Default::default() }];
    assert_eq!(err(mpc.solve_multistart(&opts, &multi, &model, &[0.0; 3], &reference, &bad, None)), "warm_start");
    assert_eq!(err(mpc.solve_multistart(&opts, &multi, &model, &[f64::NAN; 3], &reference, &bad[..1], None)), "x0");
    // Still usable afterwards.
    let ok = mpc.solve_multistart(&opts, &multi, &model, &[0.0; 3], &reference, &bad[..1], None).unwrap();
    assert_eq!(ok.solution.status, Status::Converged);
}

#[test]
fn a_cancelled_multistart_is_interrupted_on_every_thread() {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let mut mpc = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    let reference = Reference::new(mpc.problem(), &R, None).unwrap();
    let inputs = corner_inputs(20);
    let calls = std::sync::atomic::AtomicUsize::new(0);
    let cancel = || calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed) >= 3;
    let opts = SolveOptions { mode: None, cancel: Some(&cancel) };
    let multi = MultistartOptions { parallel: true, early_drop: None };
    let r = mpc.solve_multistart(&opts, &multi, &model, &[-5.0, 2.0, -1.0], &reference, &starts(&inputs), None);
    assert!(matches!(r, Err(MpcError::Interrupted)), "{r:?}");
}
