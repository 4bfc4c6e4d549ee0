//! The paper's unicycle problem (T = 0.2, N = 20, Q = 2I, R = 0.5I, P = I, |v|, |ω| ≤ 2,
//! |x|, |y| ≤ 10), shared by tests/mpc_core.rs and benches/mpc.rs.

use etmpc::mpc::MpcProblem;

pub fn eye(n: usize, s: f64) -> Vec<f64> {
    (0..n * n).map(|k| if k % (n + 1) == 0 { s } else { 0.0 }).collect()
}

pub fn paper_problem() -> MpcProblem {
    MpcProblem {
        nx: 3,
        nu: 2,
        horizon: 20,
        q: eye(3, 2.0),
        r: eye(2, 0.5),
        p: eye(3, 1.0),
        u_min: vec![-2.0, -2.0],
        u_max: vec![2.0, 2.0],
        x_min: vec![-10.0, -10.0, f64::NEG_INFINITY],
        x_max: vec![10.0, 10.0, f64::INFINITY],
        terminal_alpha: None,
    }
}
