//! The MPC of the paper's setting (unicycle, N = 20): one QP (a real-time iteration from the
//! converged plan) and a full cold-start SQP solve.

use criterion::{criterion_group, criterion_main, Criterion};
use etmpc::mpc::{Compensated, Mode, Mpc, MpcSettings, Reference, WarmStart};
use etmpc::systems::Unicycle;
use std::hint::black_box;

#[path = "../tests/common/mod.rs"]
mod common;
use common::paper_problem;

fn mpc(c: &mut Criterion) {
    let sys = Unicycle::new(0.2, 0.0).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let r = Reference::new(&paper_problem(), &[5.0, 8.0, std::f64::consts::PI], None).unwrap();
    let cold = WarmStart::default();
    let x0 = [0.0, 0.0, 0.0];
    let mut sqp = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    let plan = sqp.solve(&model, &x0, &r, &cold, None).unwrap();
    let from_plan = WarmStart { inputs: Some(&plan.inputs), ..Default::default() };
    let mut rti = Mpc::new(paper_problem(), MpcSettings { mode: Mode::Rti, ..Default::default() }).unwrap();
    // The same real-time iteration with its QP left to Clarabel (the Riccati recursion solves it
    // where it can certify the step; see `newton`).
    let mut rti_clarabel = Mpc::new(paper_problem(), MpcSettings { mode: Mode::Rti, riccati: false, ..Default::default() }).unwrap();
    let mut g = c.benchmark_group("mpc_unicycle_n20");
    g.bench_function("one_qp_rti", |b| b.iter(|| rti.solve(&model, black_box(&x0), &r, &from_plan, None).unwrap()));
    g.bench_function("one_qp_rti_clarabel", |b| b.iter(|| rti_clarabel.solve(&model, black_box(&x0), &r, &from_plan, None).unwrap()));
    g.bench_function("cold_sqp_from_origin", |b| b.iter(|| sqp.solve(&model, black_box(&x0), &r, &cold, None).unwrap()));
    g.bench_function("cold_sqp_from_4_7_3", |b| b.iter(|| sqp.solve(&model, black_box(&[4.0, 7.0, 3.0]), &r, &cold, None).unwrap()));
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(3));
    targets = mpc
}
criterion_main!(benches);
