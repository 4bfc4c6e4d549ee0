//! Test fixtures shared by the curvature and certificate tests: a small unicycle-shaped problem
//! (nx = 3, nu = 2, N = 6) with deterministic pseudo-random stage linearisations.

use super::problem::MpcProblem;

/// A deterministic uniform sequence in [−1, 1) (a 64-bit LCG).
pub(crate) struct Lcg(u64);

impl Lcg {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// Q = 2I, R = 0.5I, P = I, loose input bounds (inactive), no state bounds, N = 6.
pub(crate) fn unicycle_problem() -> MpcProblem {
    MpcProblem {
        nx: 3,
        nu: 2,
        horizon: 6,
        q: vec![2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0],
        r: vec![0.5, 0.0, 0.0, 0.5],
        p: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        u_min: vec![-1e3; 2],
        u_max: vec![1e3; 2],
        x_min: vec![f64::NEG_INFINITY; 3],
        x_max: vec![f64::INFINITY; 3],
        terminal_alpha: None,
    }
}

/// Per stage: blocks of row-major values (A, B or a curvature block).
pub(crate) type StageBlocks = Vec<Vec<f64>>;

/// Per stage of `pb` the unicycle's Jacobians (T = 0.2) at a random heading and speed, and its
/// (θ, v) curvature pattern scaled by `curvature`: (A, B, curvature blocks over (x, u)).
pub(crate) fn unicycle_stages(pb: &MpcProblem, rnd: &mut Lcg, curvature: f64) -> (StageBlocks, StageBlocks, StageBlocks) {
    let (t, d) = (0.2, pb.nx + pb.nu);
    let (mut a, mut b, mut curv) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..pb.horizon {
        let (th, v) = (3.0 * rnd.next(), 2.0 * rnd.next());
        let (s, c) = th.sin_cos();
        a.push(vec![1.0, 0.0, -t * v * s, 0.0, 1.0, t * v * c, 0.0, 0.0, 1.0]);
        b.push(vec![t * c, 0.0, t * s, 0.0, 0.0, t]);
        let mut m = vec![0.0; d * d];
        m[2 * d + 2] = curvature * rnd.next();
        let cross = curvature * rnd.next();
        m[2 * d + 3] = cross;
        m[3 * d + 2] = cross;
        curv.push(m);
    }
    (a, b, curv)
}
