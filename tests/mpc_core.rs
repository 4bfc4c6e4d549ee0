//! Core checks of the MPC on the paper's unicycle problem (no Python).

use etmpc::mpc::{Compensated, Mode, Mpc, MpcProblem, MpcSettings, Reference, Status, WarmStart};
use etmpc::systems::Unicycle;

mod common;
use common::paper_problem;

fn reference(pb: &MpcProblem, r: &[f64]) -> Reference {
    Reference::new(pb, r, None).unwrap()
}

#[test]
fn sqp_converges_on_the_paper_problem_and_the_plan_respects_the_boxes() {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let mut mpc = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    for x0 in [[0.0, 0.0, 0.0], [4.0, 7.0, 3.0], [-5.0, 2.0, -1.0]] {
        let sol =
            mpc.solve(&model, &x0, &reference(mpc.problem(), &[5.0, 8.0, std::f64::consts::PI]), &WarmStart::default(), None).unwrap();
        assert_eq!(sol.status, Status::Converged, "from {x0:?}: {:?} after {}", sol.status, sol.iterations);
        assert!(sol.inputs.iter().all(|v| v.abs() <= 2.0 + 1e-7));
        assert!(sol.states.chunks(3).all(|x| x[0].abs() <= 10.0 + 1e-6 && x[1].abs() <= 10.0 + 1e-6));
    }
}

#[test]
fn rti_takes_exactly_one_qp() {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let settings = MpcSettings { mode: Mode::Rti, ..Default::default() };
    let mut mpc = Mpc::new(paper_problem(), settings).unwrap();
    let sol = mpc
        .solve(&model, &[0.0, 0.0, 0.0], &reference(mpc.problem(), &[5.0, 8.0, std::f64::consts::PI]), &WarmStart::default(), None)
        .unwrap();
    assert_eq!((sol.status, sol.iterations), (Status::RealTimeIteration, 1));
}

#[test]
fn an_infeasible_problem_reports_and_leaves_the_mpc_usable() {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let mut pb = paper_problem();
    pb.horizon = 3;
    let mut mpc = Mpc::new(pb, MpcSettings::default()).unwrap();
    // x0 outside the state box: x₁ cannot get back inside with |v| ≤ 2 in one step, so the
    // QPs soften the box and the plan says by how much it leaves it (0.4 per step at best).
    let bad = mpc
        .solve(&model, &[15.0, 0.0, 0.0], &reference(mpc.problem(), &[5.0, 8.0, std::f64::consts::PI]), &WarmStart::default(), None)
        .unwrap();
    let Status::StateBoxViolated(v) = bad.status else { panic!("{:?}", bad.status) };
    assert!((v - bad.constraint_violation).abs() < 1e-12 && (v - (4.6 + 4.2 + 3.8)).abs() < 1e-4, "violation {v}");
    assert!(bad.inputs.iter().all(|v| v.is_finite() && v.abs() <= 2.0));
    let good = mpc.solve(&model, &[0.0, 0.0, 0.0], &reference(mpc.problem(), &[1.0, 1.0, 0.5]), &WarmStart::default(), None).unwrap();
    assert_eq!(good.status, Status::Converged);
}
