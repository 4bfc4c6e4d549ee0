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

/// Row-major n × m times m × p.
fn matmul(a: &[f64], b: &[f64], n: usize, m: usize, p: usize) -> Vec<f64> {
    (0..n * p).map(|k| (0..m).map(|t| a[(k / p) * m + t] * b[t * p + k % p]).sum()).collect()
}

fn transpose(a: &[f64], n: usize, m: usize) -> Vec<f64> {
    (0..n * m).map(|k| a[(k % n) * m + k / n]).collect()
}

/// The finite-horizon LQR by the backward Riccati recursion (one input, so R + BᵀSB is a
/// scalar): the gains K_0 … K_{N−1} and S_0 with J* = x₀ᵀS₀x₀ for J = Σ xᵀQx + uᵀRu + x_NᵀPx_N.
fn riccati(a: &[f64], b: &[f64], q: &[f64], r: f64, p: &[f64], nx: usize, n: usize) -> (Vec<Vec<f64>>, Vec<f64>) {
    let (at, bt) = (transpose(a, nx, nx), transpose(b, nx, 1));
    let (mut s, mut gains) = (p.to_vec(), Vec::new());
    for _ in 0..n {
        let sb = matmul(&s, b, nx, nx, 1);
        let denom = r + matmul(&bt, &sb, 1, nx, 1)[0];
        let k: Vec<f64> = matmul(&transpose(&sb, nx, 1), a, 1, nx, nx).iter().map(|v| v / denom).collect();
        let a_bk: Vec<f64> = a.iter().zip(matmul(b, &k, nx, 1, nx)).map(|(x, y)| x - y).collect();
        let next = matmul(&at, &matmul(&s, &a_bk, nx, nx, nx), nx, nx, nx);
        s = q.iter().zip(next).map(|(x, y)| x + y).collect();
        gains.push(k);
    }
    gains.reverse();
    (gains, s)
}

#[test]
fn an_unconstrained_linear_problem_is_the_riccati_lqr() {
    // A double integrator with a lightly damped second state: J* = x₀ᵀS₀x₀ and u = −K_i x_i.
    let (nx, n) = (2, 15);
    let (a, b) = (vec![1.0, 0.1, 0.0, 1.0], vec![0.005, 0.1]);
    let (q, r, p) = (vec![1.0, 0.0, 0.0, 0.5], 0.1, vec![2.0, 0.0, 0.0, 1.0]);
    let sys = etmpc::systems::LinearSystem::new(a.clone(), nx, b.clone(), 1).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let pb = MpcProblem {
        nx,
        nu: 1,
        horizon: n,
        q: q.clone(),
        r: vec![r],
        p: p.clone(),
        u_min: vec![-100.0],
        u_max: vec![100.0],
        x_min: vec![f64::NEG_INFINITY; nx],
        x_max: vec![f64::INFINITY; nx],
        terminal_alpha: None,
    };
    let mut mpc = Mpc::new(pb, MpcSettings::default()).unwrap();
    let (gains, s0) = riccati(&a, &b, &q, r, &p, nx, n);
    for x0 in [[1.0, -0.5], [-3.0, 2.0], [0.2, 4.0]] {
        let sol = mpc.solve(&model, &x0, &reference(mpc.problem(), &[0.0, 0.0]), &WarmStart::default(), None).unwrap();
        assert_eq!(sol.status, Status::Converged);
        let value = (0..nx).map(|i| x0[i] * (0..nx).map(|j| s0[i * nx + j] * x0[j]).sum::<f64>()).sum::<f64>();
        assert!((sol.cost - value).abs() <= 1e-8 * value, "cost {} against the Riccati value {value}", sol.cost);
        let mut x = x0.to_vec();
        for (i, k) in gains.iter().enumerate() {
            let u = -(k[0] * x[0] + k[1] * x[1]);
            assert!((sol.inputs[i] - u).abs() <= 1e-7 * (1.0 + u.abs()), "u_{i}: {} against {u}", sol.inputs[i]);
            x = vec![a[0] * x[0] + a[1] * x[1] + b[0] * u, a[2] * x[0] + a[3] * x[1] + b[1] * u];
        }
    }
    // A negative control: the recursion with a wrong weight gives another value.
    let (_, wrong) = riccati(&a, &b, &q, 2.0 * r, &p, nx, n);
    assert!((wrong[0] - s0[0]).abs() > 1e-3 * s0[0]);
}

#[test]
fn qps_solved_by_the_riccati_recursion_give_the_plans_of_clarabel() {
    // The same solves with every QP left to Clarabel: the plans agree to the solver's tolerance
    // and the recursion solved some of the QPs (a warm-started solve near its optimum, and the
    // tail of cold solves), none where it is switched off.
    let sys = Unicycle::new(0.2, 0.4).unwrap();
    let model = Compensated::new(&sys, None).unwrap();
    let mut with = Mpc::new(paper_problem(), MpcSettings::default()).unwrap();
    let mut without = Mpc::new(paper_problem(), MpcSettings { riccati: false, ..Default::default() }).unwrap();
    let r = reference(with.problem(), &[5.0, 8.0, std::f64::consts::PI]);
    let mut by_riccati = 0;
    for x0 in [[0.0, 0.0, 0.0], [4.0, 7.0, 3.0], [1.0, 1.0, 1.0], [2.0, 3.0, 1.5], [4.5, 7.5, 3.0]] {
        let a = with.solve(&model, &x0, &r, &WarmStart::default(), None).unwrap();
        let b = without.solve(&model, &x0, &r, &WarmStart::default(), None).unwrap();
        assert_eq!((&a.status, &b.status), (&Status::Converged, &Status::Converged), "from {x0:?}");
        let gap = a.inputs.iter().zip(&b.inputs).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(gap <= 1e-6, "from {x0:?}: plans differ by {gap}");
        assert!((a.cost - b.cost).abs() <= 1e-9 * b.cost, "from {x0:?}: {} vs {}", a.cost, b.cost);
        assert_eq!(b.riccati_steps, 0);
        assert!(a.riccati_steps <= a.iterations);
        by_riccati += a.riccati_steps;
    }
    assert!(by_riccati > 0, "the recursion must solve some of these QPs");
}
